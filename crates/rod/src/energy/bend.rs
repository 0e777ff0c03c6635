//! Bending energy with one material frame per vertex:
//! E = (1/l̄ᵢ) (ωᵢ − ω̄ᵢ)ᵀ diag(b11, b22) (ωᵢ − ω̄ᵢ), ωᵢ = (κb·M₂, −κb·M₁),
//! where (M₁, M₂) is the vertex frame: edge i−1's material frame brought to a
//! common tangent by parallel transport and turned half-way, by mᵢ/2, towards
//! edge i's (mᵢ the twist at the vertex).
//!
//! Why not Bergou's per-edge curvatures ½ Σⱼ (ωᵢʲ − ω̄)ᵀB(ωᵢʲ − ω̄): each edge's
//! frame is turned ±mᵢ/2 from the vertex's, so with B11/B22 = 256 the strong
//! axis picks up ~(mᵢ/2)²(κb·m₂)² B11 per vertex, an error of first order in
//! the edge length on twisted strips. The vertex frame removes it.
//!
//! Transport about κb's axis leaves κb·v unchanged, so in edge i−1's terms
//! ωᵢ = R(mᵢ/2) ωᵢⁱ⁻¹ with ωᵢⁱ⁻¹ = (κb·m₂ⁱ⁻¹, −κb·m₁ⁱ⁻¹) and
//! R(φ) = [[cos φ, sin φ], [−sin φ, cos φ]].

use crate::frame::{EdgeFrame, V3};

/// Energy of one interior vertex and its partial derivatives.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BendVertex {
    pub energy: f64,
    /// dE/dκb with the frames held fixed.
    pub gkb: V3,
    /// dE/d(rotation of edge i−1's material frame about its tangent), m held fixed.
    pub c0: f64,
    /// dE/dm (the twist at the vertex), to be chained like the twist energy.
    pub dm: f64,
}

/// The vertex's material curvature (ω₁, ω₂) from κb, edge i−1's frame and
/// the twist m; (cos, sin) of m/2 are passed in.
#[inline]
pub(crate) fn vertex_curvature(kb: &V3, f0: &EdgeFrame, cs: (f64, f64)) -> [f64; 2] {
    let w = [kb.dot(&f0.m2), -kb.dot(&f0.m1)];
    let (c, s) = cs;
    [c * w[0] + s * w[1], c * w[1] - s * w[0]]
}

/// Material curvatures in the layout of the rest curvature,
/// [ω(1), ω(2), ω(1), ω(2)] (one vertex frame, so both halves agree).
#[inline]
pub(crate) fn curvatures(kb: &V3, f0: &EdgeFrame, m: f64) -> [f64; 4] {
    let (s, c) = (0.5 * m).sin_cos();
    let w = vertex_curvature(kb, f0, (c, s));
    [w[0], w[1], w[0], w[1]]
}

/// `rest` = ω̄ in the layout of [`curvatures`] (the two halves averaged);
/// `m` the twist at the vertex; `inv_lbar` = 1/l̄ᵢ.
#[inline]
pub(crate) fn vertex(
    kb: &V3,
    f0: &EdgeFrame,
    m: f64,
    rest: &[f64; 4],
    inv_lbar: f64,
    b11: f64,
    b22: f64,
) -> BendVertex {
    let w0 = [kb.dot(&f0.m2), -kb.dot(&f0.m1)];
    let (s, c) = (0.5 * m).sin_cos();
    let w = [c * w0[0] + s * w0[1], c * w0[1] - s * w0[0]];
    let d = [
        w[0] - 0.5 * (rest[0] + rest[2]),
        w[1] - 0.5 * (rest[1] + rest[3]),
    ];
    let energy = inv_lbar * (b11 * d[0] * d[0] + b22 * d[1] * d[1]);
    // dE/dω, then through R(m/2) to edge i−1's ω and to m.
    let a = [2.0 * b11 * d[0] * inv_lbar, 2.0 * b22 * d[1] * inv_lbar];
    let g = [c * a[0] - s * a[1], s * a[0] + c * a[1]];
    BendVertex {
        energy,
        gkb: f0.m2 * g[0] - f0.m1 * g[1],
        // Rotating a material frame by δφ about t maps ω ↦ ω + δφ (ω₂, −ω₁).
        c0: g[0] * w0[1] - g[1] * w0[0],
        dm: 0.5 * (a[0] * w[1] - a[1] * w[0]),
    }
}

/// The vertex energy for any [`Real`](crate::hyperdual::Real) (second derivatives
/// of the stencil) from edge i−1's material curvature `w0` = (κb·m₂ⁱ⁻¹, −κb·m₁ⁱ⁻¹)
/// and the twist `m` at the vertex.
#[inline(always)]
pub(crate) fn energy_generic<T: crate::hyperdual::Real>(
    w0: [T; 2],
    m: T,
    rest: &[f64; 4],
    inv_lbar: f64,
    b11: f64,
    b22: f64,
) -> T {
    let (s, c) = m.scale(0.5).sin_cos();
    let d = [
        c * w0[0] + s * w0[1] - T::cst(0.5 * (rest[0] + rest[2])),
        c * w0[1] - s * w0[0] - T::cst(0.5 * (rest[1] + rest[3])),
    ];
    ((d[0] * d[0]).scale(b11) + (d[1] * d[1]).scale(b22)).scale(inv_lbar)
}
