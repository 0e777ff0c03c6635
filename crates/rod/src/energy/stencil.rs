//! The energy of one interior vertex as a function of its two edges' local
//! variables (e⁰, θ⁰, e¹, θ¹) — each edge's frame over its own four, then
//! lifted to the stencil's eight — generic over [`Real`] so that second-order
//! dual numbers give its exact Hessian (the oracle of the kernel's chain rule,
//! [`super::stencil_chain`], and the clamp's term): bending, twisting, and the stretching
//! of edge i (and of edge 0 at vertex 1), so each edge's stretch is counted
//! once. The frames are time-parallel transported from fixed sources, so the
//! second derivatives of the transported director and of the reference twist
//! are included.

use crate::energy::{bend, stretch, twist};
use crate::frame::{self, V3};
use crate::hyperdual::{add3, cross3, dot3, lift3, material_frame, mixed_dot, mul3, Real, D2, R3};
use crate::Stiffness;

/// What the stencil needs besides its variables.
pub(crate) struct StencilConsts<'a> {
    pub rest_len: [f64; 2],
    pub rest_curvature: &'a [f64; 4],
    pub rest_twist: f64,
    pub inv_lbar: f64,
    /// The reference twist's 2π-multiple, from the unwrapping of the f64 pass.
    pub twist_shift: f64,
    pub stretch_first: bool,
    pub stiffness: Stiffness,
}

/// One edge's length, frame [t, d₁, m₁, m₂] and angle, as dual numbers.
pub(crate) type EdgeDual<T> = (T, [R3<T>; 4], T);

/// The strains of one vertex: edge i−1's material curvature ω⁰ =
/// (κb·m₂ⁱ⁻¹, −κb·m₁ⁱ⁻¹) and the twist m (the bending's vertex frame is edge
/// i−1's turned by m/2, so the bending needs m even without torsion stiffness).
pub(crate) struct Strains<T> {
    pub w0: [T; 2],
    pub m: T,
}

/// The vertex energy from its two edges (see [`material_frame`]), written with
/// the frames in any [`Real`]: the reference the fast form below is tested
/// against, and the clamp's term ([`crate::energy::clamp`]).
pub(crate) fn vertex_energy<T: Real>(f0: &EdgeDual<T>, f1: &EdgeDual<T>, c: &StencilConsts) -> T {
    let (len0, [t0, d10, m10, m20], th0) = *f0;
    let (len1, [t1, d11, _, _], th1) = *f1;
    let k = cross3(t0, t1);
    let opc = dot3(t0, t1) + T::cst(1.0);
    let inv_opc = opc.recip();
    let kb = mul3(k, inv_opc.scale(2.0));
    let w0 = [dot3(kb, m20), -dot3(kb, m10)];
    // Signed angle about t¹ from P(t⁰ → t¹) d₁⁰ to d₁¹.
    let u = add3(
        add3(mul3(d10, opc - T::cst(1.0)), cross3(k, d10)),
        mul3(k, dot3(k, d10) * inv_opc),
    );
    let raw = dot3(t1, cross3(u, d11)).atan2(dot3(u, d11));
    let m = th1 - th0 + raw + T::cst(c.twist_shift);
    finish(Strains { w0, m }, [len0, len1], c)
}

/// Bending, twisting and stretching from the strains.
#[inline(always)]
pub(crate) fn finish<T: Real>(s: Strains<T>, len: [T; 2], c: &StencilConsts) -> T {
    let Stiffness {
        b11,
        b22,
        beta,
        stretch: ea,
    } = c.stiffness;
    let mut e = bend::energy_generic(s.w0, s.m, c.rest_curvature, c.inv_lbar, b11, b22);
    if beta != 0.0 {
        e = e + twist::energy_generic(s.m, c.rest_twist, c.inv_lbar, beta);
    }
    if ea > 0.0 {
        e = e + stretch::edge_generic(len[1], c.rest_len[1], ea);
        if c.stretch_first {
            e = e + stretch::edge_generic(len[0], c.rest_len[0], ea);
        }
    }
    e
}

/// The strains over the stencil's 8 variables from the two edges' own
/// 4-variable duals. Every strain is written through dot products of one
/// edge's vectors with the other's ([`mixed_dot`]), so only a few scalar
/// operations run over all 8 variables. With c = t⁰·t¹ and bⱼ the components
/// of each tangent in the other edge's material frame, b = (m₁⁰·t¹, m₂⁰·t¹,
/// m₁¹·t⁰, m₂¹·t⁰) (t¹ = c t⁰ + b₀ m₁⁰ + b₁ m₂⁰ gives κb = 2(b₀ m₂⁰ − b₁ m₁⁰)/(1 + c)),
/// ω⁰ = 2(b₀, b₁)/(1 + c); the twist θ¹ − θ⁰ + m_ref is the angle of the turn
/// (cos m, sin m) = [`bend::turn`] of b and m₁⁰·m₁¹, m₁⁰·m₂¹ (the angle about t¹
/// from u = P(t⁰ → t¹) m₁⁰ to m₁¹) + the 2π multiple of the f64 reference twist.
#[cfg_attr(not(test), allow(dead_code))]
#[inline(always)]
pub(crate) fn strains_d2(
    f0: &EdgeDual<D2<4, 10>>,
    f1: &EdgeDual<D2<4, 10>>,
    c: &StencilConsts,
) -> Strains<D2<8, 36>> {
    let (_, [t0, d10, m10, m20], th0) = f0;
    let (_, [t1, d11, m11, m21], th1) = f1;
    let cs = mixed_dot(t0, t1);
    let inv_opc = (cs + D2::cst(1.0)).recip();
    let two = inv_opc.scale(2.0);
    let b = [
        mixed_dot(m10, t1),
        mixed_dot(m20, t1),
        mixed_dot(t0, m11),
        mixed_dot(t0, m21),
    ];
    let w0 = [b[0] * two, b[1] * two];
    let (cm, sm) = bend::turn(cs, inv_opc, &b, mixed_dot(m10, m11), mixed_dot(m10, m21));
    let raw_m = sm.atan2(cm);
    // The value the f64 pass unwraps: θ¹ − θ⁰ + the reference twist of the
    // directors, whose 2π multiple the material angle takes over.
    let v = |a: &R3<D2<4, 10>>| V3::new(a[0].v, a[1].v, a[2].v);
    let (t0v, t1v) = (v(t0), v(t1));
    let u = frame::transport_with(&t0v.cross(&t1v), t0v.dot(&t1v), &v(d10));
    let target = th1.v - th0.v + frame::signed_angle(&u, &v(d11), &t1v) + c.twist_shift;
    let m = raw_m + D2::cst(frame::unwrap_near(raw_m.v, target) - raw_m.v);
    Strains { w0, m }
}

/// The vertex energy over the stencil's 8 variables ([`strains_d2`], [`finish`]).
/// The kernel's Hessian comes from [`super::stencil_chain`]; this is its oracle.
#[cfg_attr(not(test), allow(dead_code))]
#[inline(always)]
pub(crate) fn vertex_energy_d2(
    f0: &EdgeDual<D2<4, 10>>,
    f1: &EdgeDual<D2<4, 10>>,
    c: &StencilConsts,
) -> D2<8, 36> {
    finish(strains_d2(f0, f1, c), [f0.0.lift(0), f1.0.lift(4)], c)
}

/// The frame of one edge, as `T` over its own four variables (e, θ) (numbered
/// from `first`; f64: the values).
#[inline(always)]
pub(crate) fn edge_dual<T: Real>(
    e: [f64; 3],
    theta: f64,
    st: &V3,
    sd1: &V3,
    first: usize,
) -> EdgeDual<T> {
    let v: [T; 4] = std::array::from_fn(|k| T::var(if k < 3 { e[k] } else { theta }, first + k));
    let (len, f) = material_frame([v[0], v[1], v[2]], v[3], st, sd1);
    (len, f, v[3])
}

/// An edge's dual frame over the stencil's 8 variables, at `offset` (0 or 4).
#[cfg_attr(not(test), allow(dead_code))]
pub(crate) fn lift_edge(f: &EdgeDual<D2<4, 10>>, offset: usize) -> EdgeDual<D2<8, 36>> {
    (
        f.0.lift(offset),
        [
            lift3(&f.1[0], offset),
            lift3(&f.1[1], offset),
            lift3(&f.1[2], offset),
            lift3(&f.1[3], offset),
        ],
        f.2.lift(offset),
    )
}

/// The two edges' source tangents and directors (unit, orthogonal) the stencil tests
/// start from.
#[cfg(test)]
pub(crate) fn test_sources() -> ([V3; 2], [V3; 2]) {
    let st = [
        V3::new(0.3, -0.8, 0.5).normalize(),
        V3::new(-0.2, 0.1, 1.0).normalize(),
    ];
    let sd = [V3::new(1.0, 0.4, 0.2), V3::new(0.5, -1.0, 0.3)];
    let sd = [0, 1].map(|i| (sd[i] - st[i] * st[i].dot(&sd[i])).normalize());
    (st, sd)
}

/// A vertex with a strong axis 256× the weak one, rest curvature `rest`, twist
/// and no stretch: the configuration the stencil tests check their derivatives at.
#[cfg(test)]
pub(crate) fn strong_axis_test_consts(rest: &[f64; 4]) -> StencilConsts<'_> {
    StencilConsts {
        rest_len: [1.0, 1.1],
        rest_curvature: rest,
        rest_twist: 0.2,
        inv_lbar: 0.45,
        twist_shift: 0.0,
        stretch_first: false,
        stiffness: Stiffness {
            b11: 256.0,
            b22: 1.0,
            beta: 0.7,
            stretch: 0.0,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::V3;

    /// The stencil's Hessian against central differences of its gradient over
    /// the 8 local variables, with B11/B22 = 256, twist and a rest curvature,
    /// the tangents 60–110° from their sources; the same check of the bending
    /// alone fails where its twist is held at its value (the vertex frame's
    /// turn dropped from the derivatives) and where the frame turns the wrong way.
    #[test]
    fn vertex_frame_hessian_matches_differences_and_the_check_can_fail() {
        let (st, sd) = test_sources();
        let x0 = [0.9, 0.35, -0.4, 0.7, 0.9, 0.8, -0.2, 1.6];
        for i in 0..2 {
            let e = V3::new(x0[4 * i], x0[4 * i + 1], x0[4 * i + 2]).normalize();
            let a = st[i].dot(&e).acos().to_degrees();
            assert!(a > 60.0 && a < 110.0, "turned {a}°");
        }
        for rest in [[0.0; 4], [0.1, -0.2, 0.05, 0.3]] {
            let c = strong_axis_test_consts(&rest);
            // variant 0: right; 1: the twist held in the bending; 2: the bending's
            // frame turned the wrong way (1 and 2 without torsion stiffness, so
            // that only the bending sees them)
            let bend_only = StencilConsts {
                stiffness: Stiffness {
                    beta: 0.0,
                    ..c.stiffness
                },
                ..c
            };
            let eval = |x: &[f64; 8], variant: u8| {
                let f0 = edge_dual::<D2<4, 10>>([x[0], x[1], x[2]], x[3], &st[0], &sd[0], 0);
                let f1 = edge_dual::<D2<4, 10>>([x[4], x[5], x[6]], x[7], &st[1], &sd[1], 0);
                let k = if variant == 0 { &c } else { &bend_only };
                let mut s = strains_d2(&f0, &f1, k);
                match variant {
                    1 => s.m = D2::cst(s.m.v),
                    2 => s.m = -s.m,
                    _ => {}
                }
                finish(s, [f0.0.lift(0), f1.0.lift(4)], k)
            };
            // best relative errors of (Hessian, gradient) of `variant` over the steps,
            // against differences of the right function (3: the right bending alone)
            let err = |variant: u8| {
                let r = if variant == 0 { 0 } else { 3 };
                let right = eval(&x0, r);
                let hn = right.h.iter().map(|v| v * v).sum::<f64>().sqrt();
                let gn = right.g.iter().map(|v| v * v).sum::<f64>().sqrt();
                let test = eval(&x0, variant);
                let (mut best_h, mut best_g) = (f64::INFINITY, f64::INFINITY);
                for step in [1e-4, 1e-5, 1e-6] {
                    let (mut eh, mut eg) = (0.0, 0.0);
                    for j in 0..8 {
                        let (mut xp, mut xm) = (x0, x0);
                        xp[j] += step;
                        xm[j] -= step;
                        let (p, m) = (eval(&xp, r), eval(&xm, r));
                        let d = (p.v - m.v) / (2.0 * step) - test.g[j];
                        eg += d * d;
                        for i in 0..8 {
                            let d = (p.g[i] - m.g[i]) / (2.0 * step) - test.hess(i, j);
                            eh += d * d;
                        }
                    }
                    best_h = best_h.min(eh.sqrt() / hn);
                    best_g = best_g.min(eg.sqrt() / gn);
                }
                (best_h, best_g)
            };
            let (h, g) = err(0);
            eprintln!(
                "rest {rest:?}: Hessian {h:.1e}, gradient {g:.1e}; twist held {:.1e}, reversed {:?}",
                err(1).0,
                err(2)
            );
            assert!(h < 1e-7 && g < 1e-8, "Hessian {h:e}, gradient {g:e}");
            let (h, _) = err(1);
            assert!(h > 1e-3, "a held twist went unnoticed: {h:e}");
            let (h, g) = err(2);
            assert!(
                h > 1e-3 && g > 1e-3,
                "a reversed turn went unnoticed: {h:e} {g:e}"
            );
        }
    }

    /// The mixed-product form is the same function as the plain one, to rounding,
    /// with and without twist and stretch, far from the sources, and with the
    /// reference twist unwrapped by ±2π multiples (the twist, so the energy, differs).
    #[test]
    fn mixed_products_give_the_plain_stencil() {
        let (st, sd) = test_sources();
        let e = [[0.9, 0.35, -0.4], [0.2, 0.8, 0.7]];
        let tau = std::f64::consts::TAU;
        for (beta, ea, shift) in [
            (0.0, 0.0, 0.0),
            (0.7, 0.0, 0.0),
            (0.7, 40.0, 0.0),
            (0.7, 0.0, tau),
            (0.7, 40.0, -2.0 * tau),
        ] {
            let c = StencilConsts {
                rest_len: [1.0, 1.1],
                rest_curvature: &[0.1, -0.2, 0.05, 0.3],
                rest_twist: 0.2,
                inv_lbar: 0.45,
                twist_shift: shift,
                stretch_first: true,
                stiffness: Stiffness {
                    b11: 5.0,
                    b22: 0.3,
                    beta,
                    stretch: ea,
                },
            };
            let f0 = edge_dual::<D2<4, 10>>(e[0], 0.7, &st[0], &sd[0], 0);
            let f1 = edge_dual::<D2<4, 10>>(e[1], -1.3, &st[1], &sd[1], 0);
            let fast = vertex_energy_d2(&f0, &f1, &c);
            let plain = vertex_energy(&lift_edge(&f0, 0), &lift_edge(&f1, 4), &c);
            let scale = plain.h.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!((fast.v - plain.v).abs() < 1e-13 * plain.v.abs().max(1.0));
            for k in 0..36 {
                assert!((fast.h[k] - plain.h[k]).abs() < 1e-12 * scale, "entry {k}");
            }
            for k in 0..8 {
                assert!((fast.g[k] - plain.g[k]).abs() < 1e-12 * scale);
            }
            if beta != 0.0 {
                // The check sees a lost 2π multiple: the twist's gradient moves.
                let lost = StencilConsts {
                    twist_shift: shift + tau,
                    ..c
                };
                let wrong = vertex_energy(&lift_edge(&f0, 0), &lift_edge(&f1, 4), &lost);
                assert!((fast.g[7] - wrong.g[7]).abs() > 1e-3 * scale);
            }
        }
    }
}
