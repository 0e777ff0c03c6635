//! Twisting energy: E = β (mᵢ − m̄ᵢ)² / l̄ᵢ with mᵢ = θᵢ − θᵢ₋₁ + m_ref,ᵢ.
//!
//! The twist grows with the rotation of edge i's material frame about its
//! tangent and shrinks with edge i−1's (rate coefficients +τ and −τ), and
//! depends on κb through the transport between the two tangents:
//! δm_ref ∋ κb·(δe⁰/(2|e⁰|) + δe¹/(2|e¹|)).

/// Twist mᵢ from the edge angles and the (unwrapped) reference twist.
#[inline]
pub(crate) fn twist(theta0: f64, theta1: f64, reference_twist: f64) -> f64 {
    theta1 - theta0 + reference_twist
}

/// (energy, τ = dE/dm) of one interior vertex; `inv_lbar` = 1/l̄ᵢ.
#[inline]
pub(crate) fn vertex(m: f64, rest: f64, inv_lbar: f64, beta: f64) -> (f64, f64) {
    let d = m - rest;
    (beta * d * d * inv_lbar, 2.0 * beta * d * inv_lbar)
}

/// The vertex energy for any [`Real`](crate::hyperdual::Real).
#[inline(always)]
pub(crate) fn energy_generic<T: crate::hyperdual::Real>(
    m: T,
    rest: f64,
    inv_lbar: f64,
    beta: f64,
) -> T {
    let d = m - T::cst(rest);
    (d * d).scale(beta * inv_lbar)
}

/// (energy, dE/dm, d²E/dm²) of one interior vertex.
#[inline(always)]
pub(crate) fn strain_derivatives(m: f64, rest: f64, inv_lbar: f64, beta: f64) -> (f64, f64, f64) {
    let (e, d) = vertex(m, rest, inv_lbar, beta);
    (e, d, 2.0 * beta * inv_lbar)
}
