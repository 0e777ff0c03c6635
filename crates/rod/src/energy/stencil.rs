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
use crate::hyperdual::{add3, cross3, dot3, lift3, material_frame, mul3, Real, D2, R3};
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

/// The vertex energy from its two edges (see [`material_frame`]).
#[inline(always)]
pub(crate) fn vertex_energy<T: Real>(f0: &EdgeDual<T>, f1: &EdgeDual<T>, c: &StencilConsts) -> T {
    let (len0, [t0, d10, m10, m20], th0) = *f0;
    let (len1, [t1, d11, _, _], th1) = *f1;
    let Stiffness {
        b11,
        b22,
        beta,
        stretch: ea,
    } = c.stiffness;
    let k = cross3(t0, t1);
    let opc = dot3(t0, t1) + T::cst(1.0);
    let inv_opc = opc.recip();
    let kb = mul3(k, inv_opc.scale(2.0));
    // The twist at the vertex: the signed angle about t¹ from P(t⁰ → t¹) d₁⁰ to
    // d₁¹, plus the angles. The bending's vertex frame needs it too.
    let u = add3(
        add3(mul3(d10, opc - T::cst(1.0)), cross3(k, d10)),
        mul3(k, dot3(k, d10) * inv_opc),
    );
    let raw = dot3(t1, cross3(u, d11)).atan2(dot3(u, d11));
    let m = th1 - th0 + raw + T::cst(c.twist_shift);
    let mut e = bend::energy_generic(kb, [m10, m20], m, c.rest_curvature, c.inv_lbar, b11, b22);
    if beta != 0.0 {
        e = e + twist::energy_generic(m, c.rest_twist, c.inv_lbar, beta);
    }
    if ea > 0.0 {
        e = e + stretch::edge_generic(len1, c.rest_len[1], ea);
        if c.stretch_first {
            e = e + stretch::edge_generic(len0, c.rest_len[0], ea);
        }
    }
    e
}

/// The dual frame of one edge over its own four variables (e, θ).
#[inline(always)]
pub(crate) fn edge_dual(e: [f64; 3], theta: f64, st: &V3, sd1: &V3) -> EdgeDual<D2<4, 10>> {
    let v: [D2<4, 10>; 4] = std::array::from_fn(|k| D2::var(if k < 3 { e[k] } else { theta }, k));
    let (len, f) = material_frame([v[0], v[1], v[2]], v[3], st, sd1);
    (len, f, v[3])
}

/// An edge's dual frame over the stencil's 8 variables, at `offset` (0 or 4).
#[inline(always)]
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
