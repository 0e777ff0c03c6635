//! Bending energy (Bergou 2008, per-edge material curvatures):
//! E = 1/(2 l̄ᵢ) Σ_{j ∈ {i−1, i}} (ωᵢʲ − ω̄ᵢʲ)ᵀ diag(b11, b22) (ωᵢʲ − ω̄ᵢʲ),
//! ωᵢʲ = (κb·m₂ʲ, −κb·m₁ʲ).

use crate::frame::{EdgeFrame, V3};

/// Energy of one interior vertex and its partial derivatives.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BendVertex {
    pub energy: f64,
    /// dE/dκb with the frames held fixed.
    pub gkb: V3,
    /// dE/d(rotation of edge i−1's material frame about its tangent).
    pub c0: f64,
    /// The same for edge i.
    pub c1: f64,
}

/// Material curvatures [ω^{i−1}(1), ω^{i−1}(2), ω^{i}(1), ω^{i}(2)].
#[inline]
pub(crate) fn curvatures(kb: &V3, f0: &EdgeFrame, f1: &EdgeFrame) -> [f64; 4] {
    [
        kb.dot(&f0.m2),
        -kb.dot(&f0.m1),
        kb.dot(&f1.m2),
        -kb.dot(&f1.m1),
    ]
}

/// `rest` = ω̄ in the layout of [`curvatures`]; `inv_lbar` = 1/l̄ᵢ.
#[inline]
pub(crate) fn vertex(
    kb: &V3,
    f0: &EdgeFrame,
    f1: &EdgeFrame,
    rest: &[f64; 4],
    inv_lbar: f64,
    b11: f64,
    b22: f64,
) -> BendVertex {
    let w = curvatures(kb, f0, f1);
    let d = [
        w[0] - rest[0],
        w[1] - rest[1],
        w[2] - rest[2],
        w[3] - rest[3],
    ];
    let energy =
        0.5 * inv_lbar * (b11 * (d[0] * d[0] + d[2] * d[2]) + b22 * (d[1] * d[1] + d[3] * d[3]));
    // dE/dω
    let a = [
        b11 * d[0] * inv_lbar,
        b22 * d[1] * inv_lbar,
        b11 * d[2] * inv_lbar,
        b22 * d[3] * inv_lbar,
    ];
    let gkb = f0.m2 * a[0] - f0.m1 * a[1] + f1.m2 * a[2] - f1.m1 * a[3];
    // Rotating a material frame by δφ about t maps ω ↦ ω + δφ (ω₂, −ω₁).
    BendVertex {
        energy,
        gkb,
        c0: a[0] * w[1] - a[1] * w[0],
        c1: a[2] * w[3] - a[3] * w[2],
    }
}

/// The vertex energy for any [`Real`](crate::hyperdual::Real) from its four
/// material curvatures (the layout of [`curvatures`]).
#[inline(always)]
pub(crate) fn energy_generic<T: crate::hyperdual::Real>(
    w: [T; 4],
    rest: &[f64; 4],
    inv_lbar: f64,
    b11: f64,
    b22: f64,
) -> T {
    let d: [T; 4] = std::array::from_fn(|k| w[k] - T::cst(rest[k]));
    ((d[0] * d[0] + d[2] * d[2]).scale(b11) + (d[1] * d[1] + d[3] * d[3]).scale(b22))
        .scale(0.5 * inv_lbar)
}
