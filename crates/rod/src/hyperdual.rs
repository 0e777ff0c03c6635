//! Second-order forward-mode dual numbers over a fixed, small number of
//! variables: value, gradient and the packed lower triangle of the Hessian.
//!
//! Why our own rather than num-dual's `Dual2Vec`: that one is built on
//! nalgebra 0.33 (this crate is on 0.34, so a second nalgebra would be
//! compiled into the kernel) and carries the full N×N Hessian in an
//! `Option`; the stencils here only need the symmetric half, which is half
//! the work per operation. num-dual stays the independent oracle in tests.
//!
//! `N` variables, `M` = N(N+1)/2 packed entries, row-major lower triangle:
//! entry (i, j), i ≥ j, is at i(i+1)/2 + j. `M` = 0 ([`D1`]) carries value and
//! gradient only, for the evaluations that need no Hessian (the Hessian loops
//! are then compiled out).

use std::ops::{Add, Mul, Neg, Sub};

use crate::frame::V3;

/// The operations the generic stencils use, for `f64` and [`D2`].
pub(crate) trait Real:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Neg<Output = Self>
{
    fn cst(v: f64) -> Self;
    /// Variable number `i` with value `v` (for f64 the value alone).
    fn var(v: f64, i: usize) -> Self;
    fn scale(self, s: f64) -> Self;
    fn recip(self) -> Self;
    fn sqrt(self) -> Self;
    fn sin_cos(self) -> (Self, Self);
    /// atan2(self, x).
    fn atan2(self, x: Self) -> Self;
}

impl Real for f64 {
    #[inline]
    fn cst(v: f64) -> Self {
        v
    }
    #[inline]
    fn var(v: f64, _: usize) -> Self {
        v
    }
    #[inline]
    fn scale(self, s: f64) -> Self {
        self * s
    }
    #[inline]
    fn recip(self) -> Self {
        1.0 / self
    }
    #[inline]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline]
    fn sin_cos(self) -> (Self, Self) {
        f64::sin_cos(self)
    }
    #[inline]
    fn atan2(self, x: Self) -> Self {
        f64::atan2(self, x)
    }
}

/// Value, gradient and packed lower-triangular Hessian.
#[derive(Clone, Copy, Debug)]
pub(crate) struct D2<const N: usize, const M: usize> {
    pub v: f64,
    pub g: [f64; N],
    pub h: [f64; M],
}

/// Value and gradient over `N` variables.
pub(crate) type D1<const N: usize> = D2<N, 0>;

impl<const N: usize, const M: usize> D2<N, M> {
    /// Whether the Hessian is carried (M > 0).
    const SECOND: bool = M > 0;

    /// Variable number `i` with value `v`.
    pub fn var(v: f64, i: usize) -> Self {
        debug_assert!(M == 0 || M == N * (N + 1) / 2);
        let mut g = [0.0; N];
        g[i] = 1.0;
        Self { v, g, h: [0.0; M] }
    }

    /// Hessian entry (i, j) in either order.
    #[inline]
    pub fn hess(&self, i: usize, j: usize) -> f64 {
        let (a, b) = if i >= j { (i, j) } else { (j, i) };
        self.h[a * (a + 1) / 2 + b]
    }

    /// f(self) from f, f', f'' at the value (the univariate chain rule).
    #[inline]
    fn chain(&self, f: f64, df: f64, ddf: f64) -> Self {
        let mut out = Self {
            v: f,
            g: [0.0; N],
            h: [0.0; M],
        };
        for i in 0..N {
            out.g[i] = df * self.g[i];
        }
        if !Self::SECOND {
            return out;
        }
        let mut k = 0;
        for i in 0..N {
            let gi = ddf * self.g[i];
            for j in 0..=i {
                out.h[k] = df * self.h[k] + gi * self.g[j];
                k += 1;
            }
        }
        out
    }
}

impl<const N: usize, const M: usize> Add for D2<N, M> {
    type Output = Self;
    #[inline]
    fn add(mut self, o: Self) -> Self {
        self.v += o.v;
        for i in 0..N {
            self.g[i] += o.g[i];
        }
        for k in 0..M {
            self.h[k] += o.h[k];
        }
        self
    }
}

impl<const N: usize, const M: usize> Sub for D2<N, M> {
    type Output = Self;
    #[inline]
    fn sub(mut self, o: Self) -> Self {
        self.v -= o.v;
        for i in 0..N {
            self.g[i] -= o.g[i];
        }
        for k in 0..M {
            self.h[k] -= o.h[k];
        }
        self
    }
}

impl<const N: usize, const M: usize> Neg for D2<N, M> {
    type Output = Self;
    #[inline]
    fn neg(self) -> Self {
        self.scale(-1.0)
    }
}

impl<const N: usize, const M: usize> Mul for D2<N, M> {
    type Output = Self;
    #[inline]
    fn mul(self, o: Self) -> Self {
        let mut out = Self {
            v: self.v * o.v,
            g: [0.0; N],
            h: [0.0; M],
        };
        for i in 0..N {
            out.g[i] = self.v * o.g[i] + o.v * self.g[i];
        }
        if !Self::SECOND {
            return out;
        }
        let mut k = 0;
        for i in 0..N {
            for j in 0..=i {
                out.h[k] =
                    self.v * o.h[k] + o.v * self.h[k] + self.g[i] * o.g[j] + o.g[i] * self.g[j];
                k += 1;
            }
        }
        out
    }
}

impl<const N: usize, const M: usize> Real for D2<N, M> {
    #[inline]
    fn cst(v: f64) -> Self {
        Self {
            v,
            g: [0.0; N],
            h: [0.0; M],
        }
    }
    #[inline]
    fn var(v: f64, i: usize) -> Self {
        D2::var(v, i)
    }
    #[inline]
    fn scale(mut self, s: f64) -> Self {
        self.v *= s;
        for i in 0..N {
            self.g[i] *= s;
        }
        for k in 0..M {
            self.h[k] *= s;
        }
        self
    }
    #[inline]
    fn recip(self) -> Self {
        let r = 1.0 / self.v;
        self.chain(r, -r * r, 2.0 * r * r * r)
    }
    #[inline]
    fn sqrt(self) -> Self {
        let s = self.v.sqrt();
        self.chain(s, 0.5 / s, -0.25 / (s * self.v))
    }
    #[inline]
    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = self.v.sin_cos();
        (self.chain(s, c, -s), self.chain(c, -s, -c))
    }
    #[inline]
    fn atan2(self, x: Self) -> Self {
        // Binary chain rule for φ(y, x) = atan2(y, x).
        let (y, xv) = (self.v, x.v);
        let r2 = y * y + xv * xv;
        let (fy, fx) = (xv / r2, -y / r2);
        let r4 = r2 * r2;
        let (fyy, fxx, fxy) = (
            -2.0 * xv * y / r4,
            2.0 * xv * y / r4,
            (y * y - xv * xv) / r4,
        );
        let mut out = Self {
            v: y.atan2(xv),
            g: [0.0; N],
            h: [0.0; M],
        };
        for i in 0..N {
            out.g[i] = fy * self.g[i] + fx * x.g[i];
        }
        if !Self::SECOND {
            return out;
        }
        let mut k = 0;
        for i in 0..N {
            for j in 0..=i {
                out.h[k] = fy * self.h[k]
                    + fx * x.h[k]
                    + fyy * self.g[i] * self.g[j]
                    + fxx * x.g[i] * x.g[j]
                    + fxy * (self.g[i] * x.g[j] + x.g[i] * self.g[j]);
                k += 1;
            }
        }
        out
    }
}

/// A 3-vector of [`Real`]s and the few operations the stencils need.
pub(crate) type R3<T> = [T; 3];

#[inline]
pub(crate) fn add3<T: Real>(a: R3<T>, b: R3<T>) -> R3<T> {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline]
pub(crate) fn sub3<T: Real>(a: R3<T>, b: R3<T>) -> R3<T> {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub(crate) fn mul3<T: Real>(a: R3<T>, s: T) -> R3<T> {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline]
pub(crate) fn dot3<T: Real>(a: R3<T>, b: R3<T>) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub(crate) fn cross3<T: Real>(a: R3<T>, b: R3<T>) -> R3<T> {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
/// c × b with a constant c (a scale per entry, not a full product).
#[inline]
fn cross_c<T: Real>(c: &V3, b: R3<T>) -> R3<T> {
    [
        b[2].scale(c.y) - b[1].scale(c.z),
        b[0].scale(c.z) - b[2].scale(c.x),
        b[1].scale(c.x) - b[0].scale(c.y),
    ]
}
#[inline]
fn dot_c<T: Real>(c: &V3, b: R3<T>) -> T {
    b[0].scale(c.x) + b[1].scale(c.y) + b[2].scale(c.z)
}
/// Constant vector times a scalar.
#[inline]
fn mul_c<T: Real>(c: &V3, s: T) -> R3<T> {
    [s.scale(c.x), s.scale(c.y), s.scale(c.z)]
}

/// Length and material frame [t, d₁, m₁, m₂] of edge vector `e` with angle
/// `theta`, the reference director time-parallel transported from the source
/// (`st`, `sd1`): d₁ = P(t̂ → t) d̂₁ (the transport's second derivatives come
/// with it).
#[inline]
pub(crate) fn material_frame<T: Real>(e: R3<T>, theta: T, st: &V3, sd1: &V3) -> (T, [R3<T>; 4]) {
    let (len, [t, d1, d2]) = reference_frame(e, st, sd1);
    let (s, co) = theta.sin_cos();
    let m1 = add3(mul3(d1, co), mul3(d2, s));
    let m2 = sub3(mul3(d2, co), mul3(d1, s));
    (len, [t, d1, m1, m2])
}

/// Length and reference frame [t, d₁, d₂] of edge vector `e` (see
/// [`material_frame`]).
#[inline]
pub(crate) fn reference_frame<T: Real>(e: R3<T>, st: &V3, sd1: &V3) -> (T, [R3<T>; 3]) {
    let len = dot3(e, e).sqrt();
    let t = mul3(e, len.recip());
    let k = cross_c(st, t);
    let c = dot_c(st, t);
    let d1 = transport_c(sd1, k, c, (c + T::cst(1.0)).recip());
    let d2 = cross3(t, d1);
    (len, [t, d1, d2])
}

/// P(t̂ → t) v of a constant v, given k = t̂ × t, c = t̂·t and 1/(1 + c).
#[inline(always)]
fn transport_c<T: Real>(v: &V3, k: R3<T>, c: T, inv_opc: T) -> R3<T> {
    add3(
        sub3(mul_c(v, c), cross_c(v, k)),
        mul3(k, dot_c(v, k) * inv_opc),
    )
}

impl D2<4, 10> {
    /// The same number over N ≥ 4 variables, its 4 at `offset`..`offset`+4.
    #[inline]
    pub fn lift<const N: usize, const M: usize>(&self, offset: usize) -> D2<N, M> {
        let mut out = D2::<N, M>::cst(self.v);
        for i in 0..4 {
            let a = offset + i;
            out.g[a] = self.g[i];
            for j in 0..=i {
                let b = offset + j;
                out.h[a * (a + 1) / 2 + b] = self.h[i * (i + 1) / 2 + j];
            }
        }
        out
    }
}

/// Σₖ aₖ bₖ of a 3-vector of edge i−1's 4-variable duals with one of edge i's,
/// as a dual over both edges' 8: the Hessian's blocks are b·a″, a·b″ and the
/// outer products of the gradients (a fraction of a full 8-variable product).
#[inline]
pub(crate) fn mixed_dot(a: &R3<D2<4, 10>>, b: &R3<D2<4, 10>>) -> D2<8, 36> {
    let mut out = D2::<8, 36>::cst(0.0);
    for k in 0..3 {
        let (x, y) = (&a[k], &b[k]);
        out.v += x.v * y.v;
        for i in 0..4 {
            out.g[i] += y.v * x.g[i];
            out.g[4 + i] += x.v * y.g[i];
        }
        for i in 0..4 {
            let r = i * (i + 1) / 2;
            for j in 0..=i {
                out.h[r + j] += y.v * x.h[r + j];
            }
        }
        for i in 0..4 {
            let r = (4 + i) * (5 + i) / 2;
            for j in 0..4 {
                out.h[r + j] += x.g[j] * y.g[i];
            }
            let q = i * (i + 1) / 2;
            for j in 0..=i {
                out.h[r + 4 + j] += x.v * y.h[q + j];
            }
        }
    }
    out
}

/// A lifted vector (see [`D2::lift`]).
#[inline]
pub(crate) fn lift3<const N: usize, const M: usize>(
    v: &R3<D2<4, 10>>,
    offset: usize,
) -> R3<D2<N, M>> {
    [v[0].lift(offset), v[1].lift(offset), v[2].lift(offset)]
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // index loops read like the formulas
mod tests {
    use super::*;

    /// f(x, y) = atan2(x·y, x − y²)·sqrt(x) + sin(y)/x, the test function below.
    fn f<T: Real>(x: T, y: T) -> T {
        (x * y).atan2(x - y * y) * x.sqrt() + y.sin_cos().0 * x.recip()
    }

    /// The first-order duals (no Hessian) give the second-order ones' value and
    /// gradient bit for bit, and f64 its value: the Hessian terms never feed back.
    #[test]
    fn first_order_duals_and_f64_agree_with_the_second_order_ones() {
        for (x0, y0) in [(0.7, 0.3), (1.9, -1.2), (0.4, 2.5)] {
            let d2 = f(D2::<2, 3>::var(x0, 0), D2::<2, 3>::var(y0, 1));
            let d1 = f(D1::<2>::var(x0, 0), D1::<2>::var(y0, 1));
            assert_eq!(d1.v.to_bits(), d2.v.to_bits());
            assert_eq!(d1.g.map(f64::to_bits), d2.g.map(f64::to_bits));
            assert_eq!(f(<f64 as Real>::var(x0, 0), y0).to_bits(), d2.v.to_bits());
        }
    }

    /// f checked against hand-written derivatives by a second dual at a few points.
    #[test]
    fn chain_rules_match_central_differences_of_the_gradient() {
        for (x0, y0) in [(0.7, 0.3), (1.9, -1.2), (0.4, 2.5)] {
            let d = f(D2::<2, 3>::var(x0, 0), D2::<2, 3>::var(y0, 1));
            assert!((d.v - f(x0, y0)).abs() < 1e-14);
            let h = 1e-5;
            let grad = |x: f64, y: f64| {
                let d = f(D2::<2, 3>::var(x, 0), D2::<2, 3>::var(y, 1));
                d.g
            };
            let (gxp, gxm) = (grad(x0 + h, y0), grad(x0 - h, y0));
            let (gyp, gym) = (grad(x0, y0 + h), grad(x0, y0 - h));
            let fd = [
                [(gxp[0] - gxm[0]) / (2.0 * h), (gyp[0] - gym[0]) / (2.0 * h)],
                [(gxp[1] - gxm[1]) / (2.0 * h), (gyp[1] - gym[1]) / (2.0 * h)],
            ];
            let fdg = [
                (f(x0 + h, y0) - f(x0 - h, y0)) / (2.0 * h),
                (f(x0, y0 + h) - f(x0, y0 - h)) / (2.0 * h),
            ];
            for i in 0..2 {
                assert!((d.g[i] - fdg[i]).abs() < 1e-8, "gradient {i}");
                for j in 0..2 {
                    assert!((d.hess(i, j) - fd[i][j]).abs() < 1e-7, "hessian {i}{j}");
                }
            }
        }
    }
}
