//! Edge–edge distance: the closest points of two segments, the distance d
//! and its exact gradient and Hessian.
//!
//! Ericson (Real-Time Collision Detection §5.1.9): the unclamped closest
//! parameters (s, t) of the two lines, clamped to the segments. Written over
//! [`Real`], so the gradient (Danskin: s, t frozen)
//! ∇d = ((1 − s) n, s n, −(1 − t) n, −t n), n = (c₁ − c₂)/d, run on duals,
//! gives the Hessian of the piece the pair is on (interior, or an end
//! clamped). Near-parallel segments (|d₁ × d₂|² ≤ 10⁻¹²|d₁|²|d₂|²) take
//! s = 0, where d is not smooth anyway (the contact terms built on d are
//! multiplied by [`super::mollifier`], which vanishes there).

use crate::real::{element_hessian, Real};
use crate::vec3::{dot, lin2, norm, scale, sub, P3};

#[inline(always)]
fn clamp01<S: Real>(v: S) -> S {
    if v.val() < 0.0 {
        S::cst(0.0)
    } else if v.val() > 1.0 {
        S::cst(1.0)
    } else {
        v
    }
}

/// Closest parameters (s on p₁q₁, t on p₂q₂), each in [0, 1].
#[inline(always)]
pub fn closest_parameters<S: Real>(x: &[[S; 3]; 4]) -> (S, S) {
    let d1 = sub(x[1], x[0]);
    let d2 = sub(x[3], x[2]);
    let r = sub(x[0], x[2]);
    let (a, e, f) = (dot(d1, d1), dot(d2, d2), dot(d2, r));
    if a.val() <= 0.0 && e.val() <= 0.0 {
        return (S::cst(0.0), S::cst(0.0));
    }
    if a.val() <= 0.0 {
        return (S::cst(0.0), clamp01(f / e));
    }
    let c = dot(d1, r);
    if e.val() <= 0.0 {
        return (clamp01(-c / a), S::cst(0.0));
    }
    let b = dot(d1, d2);
    let denom = a * e - b * b;
    let mut s = if denom.val() > 1e-12 * a.val() * e.val() {
        clamp01((b * f - c * e) / denom)
    } else {
        S::cst(0.0)
    };
    let mut t = (b * s + f) / e;
    if t.val() < 0.0 {
        t = S::cst(0.0);
        s = clamp01(-c / a);
    } else if t.val() > 1.0 {
        t = S::cst(1.0);
        s = clamp01((b - c) / a);
    }
    (s, t)
}

/// Distance between segments p₁q₁ = (x₀, x₁) and p₂q₂ = (x₂, x₃).
pub fn segment_distance(x: &[P3; 4]) -> f64 {
    let (s, t) = closest_parameters(x);
    norm(sub(
        lin2(x[0], 1.0 - s, x[1], s),
        lin2(x[2], 1.0 - t, x[3], t),
    ))
}

/// d and ∇d over (x₀, x₁, x₂, x₃); `None` at d = 0.
#[inline(always)]
pub fn distance_gradient<S: Real>(x: &[[S; 3]; 4]) -> Option<(S, [[S; 3]; 4])> {
    let (s, t) = closest_parameters(x);
    let one = S::cst(1.0);
    let r = sub(lin2(x[0], one - s, x[1], s), lin2(x[2], one - t, x[3], t));
    let d = norm(r);
    if !(d.val() > 0.0 && d.val().is_finite()) {
        return None;
    }
    let n = scale(r, d.recip());
    Some((
        d,
        [
            scale(n, one - s),
            scale(n, s),
            scale(n, t - 1.0),
            scale(n, -t),
        ],
    ))
}

/// ∇²d over (x₀, x₁, x₂, x₃) (12 × 12); `None` at d = 0.
pub fn distance_hessian(x: &[P3; 4]) -> Option<[[f64; 12]; 12]> {
    element_hessian::<4, 12>(x, |y| distance_gradient(y).map(|(_, g)| g))
}
