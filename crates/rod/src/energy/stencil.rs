//! The energy of one interior vertex as a function of its two edges' local
//! variables (e⁰, θ⁰, e¹, θ¹) — each edge's frame over its own four, then
//! lifted to the stencil's eight — generic over [`Real`] so that second-order
//! dual numbers give its exact Hessian: bending, twisting, and the stretching
//! of edge i (and of edge 0 at vertex 1), so each edge's stretch is counted
//! once. The frames are time-parallel transported from fixed sources, so the
//! second derivatives of the transported director and of the reference twist
//! are included.

use crate::energy::{bend, stretch, twist};
use crate::frame::V3;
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
    let w = [dot3(kb, m20), -dot3(kb, m10)];
    // Signed angle about t¹ from P(t⁰ → t¹) d₁⁰ to d₁¹.
    let u = add3(
        add3(mul3(d10, opc - T::cst(1.0)), cross3(k, d10)),
        mul3(k, dot3(k, d10) * inv_opc),
    );
    let raw = dot3(t1, cross3(u, d11)).atan2(dot3(u, d11));
    finish(w, raw, [len0, len1], [th0, th1], c)
}

/// Bending, twisting and stretching from the strains: `w` edge i−1's material
/// curvature, `raw` the reference twist (the bending's vertex frame needs the
/// twist too).
#[inline(always)]
fn finish<T: Real>(w: [T; 2], raw: T, len: [T; 2], th: [T; 2], c: &StencilConsts) -> T {
    let Stiffness {
        b11,
        b22,
        beta,
        stretch: ea,
    } = c.stiffness;
    let m = th[1] - th[0] + raw + T::cst(c.twist_shift);
    let mut e = bend::energy_generic(w, m, c.rest_curvature, c.inv_lbar, b11, b22);
    if beta != 0.0 {
        e = e + twist::energy_generic(m, c.rest_twist, c.inv_lbar, beta);
    }
    if ea > 0.0 {
        e = e + stretch::edge_generic(len[1], c.rest_len[1], ea);
        if c.stretch_first {
            e = e + stretch::edge_generic(len[0], c.rest_len[0], ea);
        }
    }
    e
}

/// The same energy over the stencil's 8 variables from the two edges' own
/// 4-variable duals. Every strain is written through dot products of one
/// edge's vectors with the other's ([`mixed_dot`]), so only a few scalar
/// operations run over all 8 variables:
/// κb·m = 2 t¹·(m × t⁰)/(1 + c) for edge i−1's m (the bending's vertex frame is
/// edge i−1's turned by half the twist); with u = P(t⁰ → t¹) d₁⁰ (Lagrange's identity, dⱼ ⟂ tⱼ),
/// u·d₁¹ = c d₁⁰·d₁¹ − (t⁰·d₁¹)(t¹·d₁⁰) − (t¹·d₂⁰)(t⁰·d₂¹)/(1 + c),
/// u·d₂¹ = c d₁⁰·d₂¹ − (t⁰·d₂¹)(t¹·d₁⁰) + (t¹·d₂⁰)(t⁰·d₁¹)/(1 + c),
/// and the reference twist is atan2(−u·d₂¹, u·d₁¹).
#[inline(always)]
pub(crate) fn vertex_energy_d2(
    f0: &EdgeDual<D2<4, 10>>,
    f1: &EdgeDual<D2<4, 10>>,
    c: &StencilConsts,
) -> D2<8, 36> {
    let (len0, [t0, d10, m10, m20], th0) = f0;
    let (len1, [t1, d11, _, _], th1) = f1;
    let cs = mixed_dot(t0, t1);
    let inv_opc = (cs + D2::cst(1.0)).recip();
    let two = inv_opc.scale(2.0);
    let w = [
        mixed_dot(&cross3(*m20, *t0), t1) * two,
        -(mixed_dot(&cross3(*m10, *t0), t1) * two),
    ];
    let raw = {
        let d21 = cross3(*t1, *d11);
        let d20 = cross3(*t0, *d10);
        let (t0d11, t0d21) = (mixed_dot(t0, d11), mixed_dot(t0, &d21));
        let (t1d10, t1d20) = (mixed_dot(d10, t1), mixed_dot(&d20, t1));
        let ud11 = cs * mixed_dot(d10, d11) - t0d11 * t1d10 - t1d20 * t0d21 * inv_opc;
        let ud21 = cs * mixed_dot(d10, &d21) - t0d21 * t1d10 + t1d20 * t0d11 * inv_opc;
        (-ud21).atan2(ud11)
    };
    finish(
        w,
        raw,
        [len0.lift(0), len1.lift(4)],
        [th0.lift(0), th1.lift(4)],
        c,
    )
}

/// The dual frame of one edge over its own four variables (e, θ).
#[inline(always)]
pub(crate) fn edge_dual(e: [f64; 3], theta: f64, st: &V3, sd1: &V3) -> EdgeDual<D2<4, 10>> {
    let v: [D2<4, 10>; 4] = std::array::from_fn(|k| D2::var(if k < 3 { e[k] } else { theta }, k));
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::V3;

    /// The mixed-product form is the same function as the plain one, to rounding,
    /// with and without twist and stretch, far from the sources.
    #[test]
    fn mixed_products_give_the_plain_stencil() {
        let st = [
            V3::new(0.3, -0.8, 0.5).normalize(),
            V3::new(-0.2, 0.1, 1.0).normalize(),
        ];
        let raw_d = [V3::new(1.0, 0.4, 0.2), V3::new(0.5, -1.0, 0.3)];
        let sd: Vec<V3> = (0..2)
            .map(|k| (raw_d[k] - st[k] * st[k].dot(&raw_d[k])).normalize())
            .collect();
        let e = [[0.9, 0.35, -0.4], [0.2, 0.8, 0.7]];
        for (beta, ea) in [(0.0, 0.0), (0.7, 0.0), (0.7, 40.0)] {
            let c = StencilConsts {
                rest_len: [1.0, 1.1],
                rest_curvature: &[0.1, -0.2, 0.05, 0.3],
                rest_twist: 0.2,
                inv_lbar: 0.45,
                twist_shift: 0.0,
                stretch_first: true,
                stiffness: Stiffness {
                    b11: 5.0,
                    b22: 0.3,
                    beta,
                    stretch: ea,
                },
            };
            let f0 = edge_dual(e[0], 0.7, &st[0], &sd[0]);
            let f1 = edge_dual(e[1], -1.3, &st[1], &sd[1]);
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
        }
    }
}
