//! Vertex–face distance: the closest point of a triangle to a point, the
//! distance d and its exact gradient and Hessian.
//!
//! Ericson (Real-Time Collision Detection §5.1.5): the Voronoi regions of
//! the corners, then the edges, then the face, each a closed form in the
//! coordinates. Written over [`Real`], the same code gives d's gradient
//! ∇d = (n, −w_a n, −w_b n, −w_c n) (n = (p − q)/d, w the closest point's
//! weights; Danskin: w frozen) and, run on duals, the Hessian of the region
//! the point is in, which moves w and n both. d is C¹ across region
//! borders; its Hessian jumps there (as the distance to a triangle's
//! edge and to its face differ in curvature).

use crate::real::{element_hessian, Real};
use crate::vec3::{dot, lin2, norm, scale, sub, P3};

/// Which feature of the triangle is closest to the point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Region {
    /// The interior of the face.
    Face,
    /// An edge, given by its corner indices (0..3) (i, j), i < j.
    Edge(usize, usize),
    /// A corner (0..3).
    Vertex(usize),
}

#[inline(always)]
fn corner<S: Real>(k: usize) -> ([S; 3], Region) {
    let mut w = [S::cst(0.0); 3];
    w[k] = S::cst(1.0);
    (w, Region::Vertex(k))
}

/// Barycentric weights (on a, b, c) of the closest point of triangle
/// (a, b, c) to p, and its region. Degenerate triangles fall back to their
/// closest edge.
#[inline(always)]
pub fn closest_weights<S: Real>(p: [S; 3], a: [S; 3], b: [S; 3], c: [S; 3]) -> ([S; 3], Region) {
    let one = S::cst(1.0);
    let zero = S::cst(0.0);
    let ab = sub(b, a);
    let ac = sub(c, a);
    let ap = sub(p, a);
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    if d1.val() <= 0.0 && d2.val() <= 0.0 {
        return corner(0);
    }
    let bp = sub(p, b);
    let d3 = dot(ab, bp);
    let d4 = dot(ac, bp);
    if d3.val() >= 0.0 && d4.val() <= d3.val() {
        return corner(1);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc.val() <= 0.0 && d1.val() >= 0.0 && d3.val() <= 0.0 {
        let v = d1 / (d1 - d3);
        return ([one - v, v, zero], Region::Edge(0, 1));
    }
    let cp = sub(p, c);
    let d5 = dot(ab, cp);
    let d6 = dot(ac, cp);
    if d6.val() >= 0.0 && d5.val() <= d6.val() {
        return corner(2);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb.val() <= 0.0 && d2.val() >= 0.0 && d6.val() <= 0.0 {
        let w = d2 / (d2 - d6);
        return ([one - w, zero, w], Region::Edge(0, 2));
    }
    let va = d3 * d6 - d5 * d4;
    if va.val() <= 0.0 && (d4 - d3).val() >= 0.0 && (d5 - d6).val() >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return ([zero, one - w, w], Region::Edge(1, 2));
    }
    let denom = va + vb + vc;
    if !(denom.val() > 0.0 && denom.val().is_finite()) {
        return degenerate(p, [a, b, c]);
    }
    let v = vb / denom;
    let w = vc / denom;
    ([one - v - w, v, w], Region::Face)
}

/// The best of a zero-area triangle's three edges.
fn degenerate<S: Real>(p: [S; 3], pts: [[S; 3]; 3]) -> ([S; 3], Region) {
    let mut best: Option<(f64, ([S; 3], Region))> = None;
    for (i, j) in [(0, 1), (0, 2), (1, 2)] {
        let e = sub(pts[j], pts[i]);
        let l2 = dot(e, e);
        let s = if l2.val() > 0.0 {
            let s = dot(sub(p, pts[i]), e) / l2;
            if s.val() < 0.0 {
                S::cst(0.0)
            } else if s.val() > 1.0 {
                S::cst(1.0)
            } else {
                s
            }
        } else {
            S::cst(0.0)
        };
        let q = lin2(pts[i], S::cst(1.0) - s, pts[j], s);
        let mut w = [S::cst(0.0); 3];
        w[i] = S::cst(1.0) - s;
        w[j] = s;
        let d = dot(sub(p, q), sub(p, q)).val();
        if best.as_ref().is_none_or(|(bd, _)| d < *bd) {
            best = Some((d, (w, Region::Edge(i, j))));
        }
    }
    best.map(|b| b.1).unwrap_or_else(|| corner(0))
}

/// The closest point Σ w_j x_j.
#[inline(always)]
pub fn weighted<S: Real>(w: [S; 3], a: [S; 3], b: [S; 3], c: [S; 3]) -> [S; 3] {
    let ab = lin2(a, w[0], b, w[1]);
    [
        ab[0] + c[0] * w[2],
        ab[1] + c[1] * w[2],
        ab[2] + c[2] * w[2],
    ]
}

/// d and ∇d over (p, a, b, c); `None` at d = 0 (n undefined).
#[inline(always)]
pub fn distance_gradient<S: Real>(x: &[[S; 3]; 4]) -> Option<(S, [[S; 3]; 4])> {
    let (w, _) = closest_weights(x[0], x[1], x[2], x[3]);
    let r = sub(x[0], weighted(w, x[1], x[2], x[3]));
    let d = norm(r);
    if !(d.val() > 0.0 && d.val().is_finite()) {
        return None;
    }
    let n = scale(r, d.recip());
    Some((d, [n, scale(n, -w[0]), scale(n, -w[1]), scale(n, -w[2])]))
}

/// ∇²d over (p, a, b, c) (12 × 12); `None` at d = 0.
pub fn distance_hessian(x: &[P3; 4]) -> Option<[[f64; 12]; 12]> {
    element_hessian::<4, 12>(x, |y| distance_gradient(y).map(|(_, g)| g))
}
