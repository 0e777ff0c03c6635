//! Intersection-contour push (Volino & Magnenat-Thalmann 2006, with the
//! k = 2 correction of physics.md §5).
//!
//! For a crossing of edge E (unit ê, vertices p→q) through triangle T (unit
//! normal N) and for each face F adjacent to E (unit normal M):
//!   R = normalize(N × M), oriented into F (towards F's side of E),
//!   G_F = R − 2 (ê·R)/(ê·N) N.
//! R is the direction in which the contour leaves the crossing point X
//! inside F ∩ T. Translating E's surface by δ moves X by δ − ê(N·δ)/(N·ê),
//! and the contour segment in F shortens by R·dX; summing over all
//! crossings of both surfaces (a crossing of the other surface's edge through
//! one of ours enters with the opposite sign) gives exactly
//!   Σ_own G − Σ_other G = −2 ∂L/∂δ
//! for the total contour length L. With k = 1 the R terms of mixed segments
//! (one end on each surface) do not cancel and the sum is no gradient.
//! G = Σ_F G_F is added to E's vertices with weights (1−t, t) and
//! subtracted from T's corners with their barycentric weights, so the pushes
//! of one crossing sum to zero. Nothing is remembered between steps, and a
//! contour that leaves a panel across its boundary (open contour) needs no
//! special case: boundary edges simply have one face.
//!
//! The per-vertex push G_i is turned into a displacement by the saturation
//! Δx_i = h₀ G_i / √(|G_i|² + g₀²): linear (h₀/g₀ per unit push) for small
//! pushes and never longer than h₀.

use super::Crossing;
use crate::mesh::{NO_TRIANGLE, V3};

/// Saturation of the contour push.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContourOptions {
    /// Largest displacement of a vertex per step (m).
    pub h0: f64,
    /// Push magnitude at which saturation sets in (dimensionless, G is a
    /// sum of unit-scale vectors).
    pub g0: f64,
}

/// Δx = h₀ G/√(|G|² + g₀²).
#[inline]
pub fn saturate(g: &V3, opts: &ContourOptions) -> V3 {
    let n2 = g.norm_squared();
    if !n2.is_finite() {
        // An infinite push (edge in T's plane): full step along its direction.
        let d = V3::new(
            g.x.clamp(-1.0, 1.0),
            g.y.clamp(-1.0, 1.0),
            g.z.clamp(-1.0, 1.0),
        );
        let dn = d.norm();
        return if dn > 0.0 && dn.is_finite() {
            d * (opts.h0 / dn)
        } else {
            V3::zeros()
        };
    }
    g * (opts.h0 / (n2 + opts.g0 * opts.g0).sqrt())
}

/// The push G of one crossing (summed over the faces of its edge), or
/// `None` if a normal is undefined.
pub fn crossing_push(x: &[V3], tris: &[[usize; 3]], c: &Crossing, faces: [usize; 2]) -> Option<V3> {
    crossing_push_with_k(x, tris, c, faces, 2.0)
}

/// G = Σ_F R − k (ê·R)/(ê·N) N for any k (k = 1 is Volino's original,
/// kept to show in tests that it is not a gradient; use k = 2).
pub fn crossing_push_with_k(
    x: &[V3],
    tris: &[[usize; 3]],
    c: &Crossing,
    faces: [usize; 2],
    k: f64,
) -> Option<V3> {
    let t = tris[c.triangle];
    let n = (x[t[1]] - x[t[0]]).cross(&(x[t[2]] - x[t[0]]));
    let nn = n.norm();
    let e = x[c.q] - x[c.p];
    let en = e.norm();
    if !(nn > 0.0 && en > 0.0) {
        return None;
    }
    let n = n / nn;
    let e = e / en;
    let e_n = e.dot(&n);
    if e_n == 0.0 {
        return None;
    }
    let mut g = V3::zeros();
    for &f in faces.iter().filter(|&&f| f != NO_TRIANGLE) {
        let tf = tris[f];
        let r_vertex = tf.iter().copied().find(|&v| v != c.p && v != c.q)?;
        let m = (x[tf[1]] - x[tf[0]]).cross(&(x[tf[2]] - x[tf[0]]));
        let mn = m.norm();
        if mn == 0.0 {
            continue;
        }
        let m = m / mn;
        let r = n.cross(&m);
        let rn = r.norm();
        if rn < 1e-12 {
            continue; // F parallel to T: no contour direction
        }
        let mut r = r / rn;
        // Side of E on which F lies, within F's plane.
        let w = m.cross(&e);
        if r.dot(&w) * (x[r_vertex] - x[c.p]).dot(&w) < 0.0 {
            r = -r;
        }
        g += r - n * (k * e.dot(&r) / e_n);
    }
    Some(g)
}

/// Adds the push of crossing `c` to its edge (+) and triangle (−) vertices.
pub fn add_crossing_push(
    x: &[V3],
    tris: &[[usize; 3]],
    c: &Crossing,
    faces: [usize; 2],
    push: &mut [V3],
) {
    if let Some(g) = crossing_push(x, tris, c, faces) {
        let t = c.hit.t;
        push[c.p] += g * (1.0 - t);
        push[c.q] += g * t;
        let tri = tris[c.triangle];
        for (v, w) in tri.iter().zip(c.hit.bary) {
            push[*v] -= g * w;
        }
    }
}
