//! Potential of constant external vertex forces: E = −Σ fᵢ·xᵢ (gradient −fᵢ).

use crate::frame::V3;

/// Energy of force `f` at position `x`.
#[inline]
pub(crate) fn vertex(x: &V3, f: &V3) -> f64 {
    -f.dot(x)
}
