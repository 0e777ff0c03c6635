//! Energy terms, one per file, written as per-stencil kernels that the
//! [`System`](crate::System) loop chains together in a single pass.
//!
//! Shared chain rule: bending and twisting both depend on the positions
//! through the curvature binormal κb, and on each edge's frame rotation
//! rate (ψ + δθ) about its tangent. A term reports dE/dκb and the
//! coefficients of those rates; the loop does the rest.

pub mod bend;
pub(crate) mod chunk;
pub mod clamp;
pub(crate) mod lanes;
pub mod load;
pub(crate) mod stencil;
pub(crate) mod stencil_chain;
pub mod stretch;
pub mod twist;

use crate::frame::V3;

/// κb = 2 t⁰ × t¹ / (1 + t⁰·t¹), identical to 2 e⁰ × e¹ / (|e⁰||e¹| + e⁰·e¹)
/// (current lengths). `k` = t⁰ × t¹ and `inv_opc` = 1/(1 + t⁰·t¹).
#[inline]
pub(crate) fn curvature_binormal(k: &V3, inv_opc: f64) -> V3 {
    k * (2.0 * inv_opc)
}

/// Pulls dE/dκb = `gk` back to the two edge vectors: (dE/de⁰, dE/de¹), from
/// the tangents, the inverse lengths `il` and `inv_opc` = 1/(1 + t⁰·t¹).
#[inline(always)]
pub(crate) fn kb_pullback(
    (t0, t1): (&V3, &V3),
    il: [f64; 2],
    kb: &V3,
    inv_opc: f64,
    gk: &V3,
) -> (V3, V3) {
    let kg = kb.dot(gk);
    let s = (t0 + t1) * kg;
    let ge0 = (t1.cross(gk) * 2.0 - s) * (il[0] * inv_opc);
    let ge1 = (gk.cross(t0) * 2.0 - s) * (il[1] * inv_opc);
    (ge0, ge1)
}
