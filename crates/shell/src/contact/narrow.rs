//! Exact narrow phase: edge–triangle crossings with robust orientation signs.
//!
//! Two triangles in general position intersect iff an edge of one crosses
//! the other; the crossing points are the ends of their intersection
//! segment. Edge pq crosses triangle abc iff p and q are strictly on
//! opposite sides of plane abc and the line pq passes inside abc, i.e.
//! orient(p,q,a,b), orient(p,q,b,c), orient(p,q,c,a) share one sign.
//!
//! Signs come from Shewchuk's adaptive exact `orient3d` (the `robust`
//! crate), so they are the true signs of the determinants of the f64
//! coordinates. Every predicate is evaluated on its four vertices sorted by
//! id, with the permutation parity applied afterwards, so the value never
//! depends on which triangle asked. An exact zero is replaced by the sign
//! the determinant takes when every vertex i moves by ε·dᵢ (dᵢ a fixed
//! pseudo-random direction per id): one perturbed geometry for all
//! predicates, so an edge passing exactly through a mesh edge or vertex is
//! counted in exactly one of the triangles around it and the crossings of a
//! contour chain up. (If the first-order term vanishes too — parallel
//! degenerate edges — the sign is taken as +.)
//!
//! Magnitudes (for the crossing point and its barycentric weights) are the
//! determinant values returned by the same calls: the crossing parameter is
//! t = s_p/(s_p − s_q) and the weights on a, b, c are proportional to
//! orient(p,q,b,c), orient(p,q,c,a), orient(p,q,a,b).

use crate::mesh::V3;
use robust::{orient3d, Coord3D};

#[inline]
fn c3(v: &V3) -> Coord3D<f64> {
    Coord3D {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

/// A fixed pseudo-random direction per vertex id (splitmix64), components
/// in (−1, 1): the direction of the symbolic perturbation of that vertex.
#[inline]
fn perturbation(id: usize) -> V3 {
    let mut z = (id as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut next = || {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut v = z;
        v = (v ^ (v >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        v = (v ^ (v >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        v ^= v >> 31;
        (v >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    V3::new(next(), next(), next())
}

/// orient3d of four vertices given by id, evaluated in ascending id order
/// (so the value never depends on who asks), with an exact zero replaced by
/// the sign of the first-order change under the symbolic perturbation
/// xᵢ → xᵢ + ε dᵢ of every vertex. Sign flips with odd permutations.
#[inline]
fn orient_ids(x: &[V3], ids: [usize; 4]) -> f64 {
    let mut v = ids;
    let mut flip = false;
    // sorting network for 4, tracking parity
    for (i, j) in [(0, 1), (2, 3), (0, 2), (1, 3), (1, 2)] {
        if v[i] > v[j] {
            v.swap(i, j);
            flip = !flip;
        }
    }
    let (a, b, c, d) = (&x[v[0]], &x[v[1]], &x[v[2]], &x[v[3]]);
    let mut r = orient3d(c3(a), c3(b), c3(c), c3(d));
    if r == 0.0 {
        // det = (a−d)·((b−d)×(c−d)); ∇_a = (b−d)×(c−d), ∇_b = (c−d)×(a−d),
        // ∇_c = (a−d)×(b−d), ∇_d = −(∇_a + ∇_b + ∇_c).
        let (ad, bd, cd) = (a - d, b - d, c - d);
        let ga = bd.cross(&cd);
        let gb = cd.cross(&ad);
        let gc = ad.cross(&bd);
        let gd = -(ga + gb + gc);
        let s = perturbation(v[0]).dot(&ga)
            + perturbation(v[1]).dot(&gb)
            + perturbation(v[2]).dot(&gc)
            + perturbation(v[3]).dot(&gd);
        r = if s < 0.0 {
            -f64::MIN_POSITIVE
        } else {
            f64::MIN_POSITIVE
        };
    }
    if flip {
        -r
    } else {
        r
    }
}

/// Orientation of vertex `d` against the plane of triangle (a, b, c)
/// (symbolically perturbed, never zero). Sign flips with odd permutations
/// of (a, b, c).
#[inline]
pub fn orient_face(x: &[V3], tri: [usize; 3], d: usize) -> f64 {
    orient_ids(x, [tri[0], tri[1], tri[2], d])
}

/// Orientation of edge (p, q) against edge (a, b): the signed volume of
/// tetrahedron pqab (symbolically perturbed, never zero).
#[inline]
pub fn orient_edges(x: &[V3], p: usize, q: usize, a: usize, b: usize) -> f64 {
    orient_ids(x, [p, q, a, b])
}

/// Where an edge crosses a triangle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeHit {
    /// Parameter along the edge from its first to its second vertex.
    pub t: f64,
    /// Barycentric weights of the crossing point on the triangle's corners.
    pub bary: [f64; 3],
    /// The crossing point.
    pub point: V3,
}

/// Crossing of edge (p, q) with triangle `tri` given the plane orientations
/// `sp`, `sq` of p and q (from [`orient_face`]).
#[inline]
pub fn edge_hit_with_sides(
    x: &[V3],
    p: usize,
    q: usize,
    tri: [usize; 3],
    sp: f64,
    sq: f64,
) -> Option<EdgeHit> {
    if (sp > 0.0) == (sq > 0.0) {
        return None;
    }
    let [a, b, c] = tri;
    let wc = orient_edges(x, p, q, a, b);
    let wa = orient_edges(x, p, q, b, c);
    if (wa > 0.0) != (wc > 0.0) {
        return None;
    }
    let wb = orient_edges(x, p, q, c, a);
    if (wb > 0.0) != (wc > 0.0) {
        return None;
    }
    let t = (sp / (sp - sq)).clamp(0.0, 1.0);
    let (wa, wb, wc) = (wa.abs(), wb.abs(), wc.abs());
    let sum = wa + wb + wc;
    let bary = if sum > 0.0 && sum.is_finite() {
        [wa / sum, wb / sum, wc / sum]
    } else {
        [1.0 / 3.0; 3]
    };
    let point = x[p] + (x[q] - x[p]) * t;
    Some(EdgeHit { t, bary, point })
}

/// Crossing of edge (p, q) with triangle `tri`, if any.
pub fn edge_triangle_crossing(x: &[V3], p: usize, q: usize, tri: [usize; 3]) -> Option<EdgeHit> {
    let sp = orient_face(x, tri, p);
    let sq = orient_face(x, tri, q);
    edge_hit_with_sides(x, p, q, tri, sp, sq)
}

/// Whether triangles `t1` and `t2` (vertex-disjoint) intersect: some edge of
/// one crosses the other. Early exit when a plane separates them.
pub fn triangles_intersect(x: &[V3], t1: [usize; 3], t2: [usize; 3]) -> bool {
    let s1 = [
        orient_face(x, t2, t1[0]),
        orient_face(x, t2, t1[1]),
        orient_face(x, t2, t1[2]),
    ];
    let pos1 = s1.iter().filter(|v| **v > 0.0).count();
    if pos1 == 0 || pos1 == 3 {
        return false;
    }
    let s2 = [
        orient_face(x, t1, t2[0]),
        orient_face(x, t1, t2[1]),
        orient_face(x, t1, t2[2]),
    ];
    let pos2 = s2.iter().filter(|v| **v > 0.0).count();
    if pos2 == 0 || pos2 == 3 {
        return false;
    }
    for k in 0..3 {
        let (i, j) = (k, (k + 1) % 3);
        if edge_hit_with_sides(x, t1[i], t1[j], t2, s1[i], s1[j]).is_some() {
            return true;
        }
        if edge_hit_with_sides(x, t2[i], t2[j], t1, s2[i], s2[j]).is_some() {
            return true;
        }
    }
    false
}

/// Cheap AABB overlap of two triangles (closed boxes): a necessary
/// condition for intersection, exact in floating point.
#[inline]
#[allow(clippy::needless_range_loop)] // d indexes six points per axis
pub fn boxes_overlap(x: &[V3], t1: [usize; 3], t2: [usize; 3]) -> bool {
    for d in 0..3 {
        let (a0, a1, a2) = (x[t1[0]][d], x[t1[1]][d], x[t1[2]][d]);
        let (b0, b1, b2) = (x[t2[0]][d], x[t2[1]][d], x[t2[2]][d]);
        let amin = a0.min(a1).min(a2);
        let amax = a0.max(a1).max(a2);
        let bmin = b0.min(b1).min(b2);
        let bmax = b0.max(b1).max(b2);
        if amax < bmin || bmax < amin {
            return false;
        }
    }
    true
}

/// Whether two triangles share a vertex id.
#[inline]
pub fn share_vertex(t1: [usize; 3], t2: [usize; 3]) -> bool {
    t1.iter().any(|v| t2.contains(v))
}
