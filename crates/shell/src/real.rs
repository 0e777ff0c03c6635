//! Scalars the element gradients are written over: `f64` for forces, and
//! [`Dual`] (forward-mode, N tangents) to differentiate those same gradients
//! once more into exact element Hessians.
//!
//! Why our own dual and not `num-dual`: the element stencils have at most 12
//! coordinates, and a plain `[f64; N]` tangent on the stack, with every
//! operation `#[inline(always)]`, keeps the Hessian of a hinge at a few
//! thousand flops; num-dual's `DualVec` keeps its derivative as an
//! `Option` of an nalgebra vector and pulls its own nalgebra version in.
//! What is needed here is five operations (the field ops, sqrt, atan2).

use std::ops::{Add, AddAssign, Div, Mul, Neg, Sub, SubAssign};

/// The arithmetic an element gradient uses. Branches compare
/// [`Real::val`], so a dual follows the branch its value takes (the
/// Hessian of the smooth piece the point lies on).
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
    + AddAssign
    + SubAssign
{
    /// A constant.
    fn cst(v: f64) -> Self;
    /// The value.
    fn val(self) -> f64;
    fn sqrt(self) -> Self;
    /// atan2(self, x).
    fn atan2(self, x: Self) -> Self;
    /// 1/self.
    #[inline(always)]
    fn recip(self) -> Self {
        Self::cst(1.0) / self
    }
}

impl Real for f64 {
    #[inline(always)]
    fn cst(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn val(self) -> f64 {
        self
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        f64::atan2(self, x)
    }
    #[inline(always)]
    fn recip(self) -> Self {
        1.0 / self
    }
}

/// v + Σ dᵢ εᵢ with εᵢεⱼ = 0: one value and its N directional derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dual<const N: usize> {
    pub v: f64,
    pub d: [f64; N],
}

impl<const N: usize> Dual<N> {
    /// The variable with tangent eᵢ.
    #[inline(always)]
    pub fn var(v: f64, i: usize) -> Self {
        let mut d = [0.0; N];
        d[i] = 1.0;
        Dual { v, d }
    }
    /// v with derivative factor f' at v: the chain rule.
    #[inline(always)]
    fn chain(self, v: f64, fp: f64) -> Self {
        let mut d = self.d;
        for x in &mut d {
            *x *= fp;
        }
        Dual { v, d }
    }
}

impl<const N: usize> Add for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn add(mut self, o: Self) -> Self {
        self.v += o.v;
        for i in 0..N {
            self.d[i] += o.d[i];
        }
        self
    }
}
impl<const N: usize> Sub for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn sub(mut self, o: Self) -> Self {
        self.v -= o.v;
        for i in 0..N {
            self.d[i] -= o.d[i];
        }
        self
    }
}
impl<const N: usize> Mul for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        let mut d = [0.0; N];
        for (i, di) in d.iter_mut().enumerate() {
            *di = self.d[i] * o.v + self.v * o.d[i];
        }
        Dual { v: self.v * o.v, d }
    }
}
impl<const N: usize> Div for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        let inv = 1.0 / o.v;
        let q = self.v * inv;
        let mut d = [0.0; N];
        for (i, di) in d.iter_mut().enumerate() {
            *di = (self.d[i] - q * o.d[i]) * inv;
        }
        Dual { v: q, d }
    }
}
impl<const N: usize> Neg for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.chain(-self.v, -1.0)
    }
}
impl<const N: usize> Add<f64> for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn add(mut self, o: f64) -> Self {
        self.v += o;
        self
    }
}
impl<const N: usize> Sub<f64> for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn sub(mut self, o: f64) -> Self {
        self.v -= o;
        self
    }
}
impl<const N: usize> Mul<f64> for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: f64) -> Self {
        self.chain(self.v * o, o)
    }
}
impl<const N: usize> Div<f64> for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: f64) -> Self {
        self * (1.0 / o)
    }
}
impl<const N: usize> AddAssign for Dual<N> {
    #[inline(always)]
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}
impl<const N: usize> SubAssign for Dual<N> {
    #[inline(always)]
    fn sub_assign(&mut self, o: Self) {
        *self = *self - o;
    }
}

impl<const N: usize> Real for Dual<N> {
    #[inline(always)]
    fn cst(v: f64) -> Self {
        Dual { v, d: [0.0; N] }
    }
    #[inline(always)]
    fn val(self) -> f64 {
        self.v
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        let s = self.v.sqrt();
        self.chain(s, 0.5 / s)
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        // d atan2(y, x) = (x dy − y dx)/(x² + y²).
        let (y, xv) = (self.v, x.v);
        let r = 1.0 / (xv * xv + y * y);
        let mut d = [0.0; N];
        for (i, di) in d.iter_mut().enumerate() {
            *di = (xv * self.d[i] - y * x.d[i]) * r;
        }
        Dual { v: y.atan2(xv), d }
    }
}

/// The Hessian of one element, the forward derivative of its gradient:
/// `grad` maps the K points of the stencil to (E, ∂E/∂x), and the result is
/// ∂²E/∂x∂x (N = 3K, row-major by point then coordinate).
#[inline(always)]
pub fn element_hessian<const K: usize, const N: usize>(
    x: &[[f64; 3]; K],
    grad: impl Fn(&[[Dual<N>; 3]; K]) -> Option<[[Dual<N>; 3]; K]>,
) -> Option<[[f64; N]; N]> {
    debug_assert_eq!(N, 3 * K);
    let mut xd = [[Dual::<N>::cst(0.0); 3]; K];
    for a in 0..K {
        for c in 0..3 {
            xd[a][c] = Dual::var(x[a][c], 3 * a + c);
        }
    }
    let g = grad(&xd)?;
    let mut h = [[0.0; N]; N];
    for a in 0..K {
        for c in 0..3 {
            h[3 * a + c] = g[a][c].d;
        }
    }
    symmetrise(&mut h);
    Some(h)
}

/// Averages the round-off out of an element Hessian (the exact one is symmetric).
#[inline(always)]
fn symmetrise<const N: usize>(h: &mut [[f64; N]; N]) {
    #[allow(clippy::needless_range_loop)]
    for i in 0..N {
        for j in 0..i {
            let s = 0.5 * (h[i][j] + h[j][i]);
            h[i][j] = s;
            h[j][i] = s;
        }
    }
}

/// [`element_hessian`] of a translation-invariant element (its gradient a
/// function of the differences x_a − x₀ only: every elastic term here), with
/// M = N − 3 tangents instead of N. The tangents are those of x₁ … x_{K−1},
/// x₀ held fixed; translation invariance makes every row of the Hessian sum
/// to zero over the points (Σ_b ∂g/∂x_b = 0), which gives the columns of x₀
/// as minus the sum of the others. Same Hessian in exact arithmetic, a
/// quarter (hinge, K = 4) to a third (triangle, K = 3) fewer operations.
#[inline(always)]
pub fn element_hessian_invariant<const K: usize, const N: usize, const M: usize>(
    x: &[[f64; 3]; K],
    grad: impl Fn(&[[Dual<M>; 3]; K]) -> Option<[[Dual<M>; 3]; K]>,
) -> Option<[[f64; N]; N]> {
    debug_assert_eq!(N, 3 * K);
    debug_assert_eq!(M + 3, N);
    let mut xd = [[Dual::<M>::cst(0.0); 3]; K];
    for c in 0..3 {
        xd[0][c] = Dual::cst(x[0][c]);
    }
    for a in 1..K {
        for c in 0..3 {
            xd[a][c] = Dual::var(x[a][c], 3 * (a - 1) + c);
        }
    }
    let g = grad(&xd)?;
    let mut h = [[0.0; N]; N];
    for a in 0..K {
        for c in 0..3 {
            let row = &mut h[3 * a + c];
            row[3..].copy_from_slice(&g[a][c].d);
            for q in 0..3 {
                row[q] = -(1..K).map(|b| row[3 * b + q]).sum::<f64>();
            }
        }
    }
    symmetrise(&mut h);
    Some(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ∇ of Σ_{a<b} |x_a − x_b|⁴ (translation invariant) or, with `anchored`,
    /// of Σ_a |x_a|⁴ (not).
    fn quartic<S: Real>(x: &[[S; 3]; 3], anchored: bool) -> [[S; 3]; 3] {
        let mut g = [[S::cst(0.0); 3]; 3];
        for a in 0..3 {
            for b in 0..3 {
                // the pairs a ≠ b, or (anchored) each point once, against the origin
                if (a == b) != anchored {
                    continue;
                }
                let d: [S; 3] = if anchored {
                    x[a]
                } else {
                    std::array::from_fn(|c| x[a][c] - x[b][c])
                };
                let n2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                for c in 0..3 {
                    g[a][c] += d[c] * n2 * 4.0;
                }
            }
        }
        g
    }

    #[test]
    fn the_invariant_element_hessian_is_the_full_one_for_invariant_elements_only() {
        let x = [[0.3, -0.1, 0.7], [1.1, 0.4, -0.2], [-0.5, 0.9, 0.25]];
        let diff = |anchored: bool| {
            let full = element_hessian::<3, 9>(&x, |y| Some(quartic(y, anchored))).unwrap();
            let inv =
                element_hessian_invariant::<3, 9, 6>(&x, |y| Some(quartic(y, anchored))).unwrap();
            let scale = full.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
            let err = (0..9)
                .flat_map(|i| (0..9).map(move |j| (i, j)))
                .map(|(i, j)| (full[i][j] - inv[i][j]).abs())
                .fold(0.0, f64::max);
            err / scale
        };
        assert!(diff(false) < 1e-13, "{:e}", diff(false));
        // an element that is not translation invariant gets x₀'s columns wrong
        assert!(diff(true) > 1e-2, "{:e}", diff(true));
    }
}
