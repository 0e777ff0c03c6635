//! Continuous collision detection over a straight step x(t) = x₀ + t(x₁ − x₀),
//! t ∈ [0, 1], with a conservative time of impact: additive CCD (Li,
//! Kaufman and Jiang 2021, "Codimensional Incremental Potential Contact").
//!
//! Why our own and not ipctk: the test is ~100 lines over the distance
//! queries this crate already has (point_triangle.rs, edge_edge.rs) over
//! the triangles' swept boxes in a tree per panel, and it runs inside the
//! static solve's callbacks without copying the mesh into another library's types at every
//! trial point; ipctk would add a compiled dependency to CI for it.
//!
//! Additive CCD of one pair: with the displacements p made relative (their
//! mean removed), the distance can shrink at most at the rate
//! l_p = max|p_a| + max|p_b| over the two primitives, so advancing t by
//! 0.9·d(t)/l_p never passes a contact. It advances until the distance has
//! fallen below s·d(0) (s = 0.1) — then the returned t is a time before which
//! nothing came closer — or until t ≥ 1 (no impact on the step). It never
//! reports a later time than the true first contact: conservative.

use super::edge_edge::segment_distance;
use super::point_triangle::{closest_weights, weighted};
use crate::mesh::{Topology, V3};
use crate::vec3::{norm, sub, P3};
use nalgebra::Point3;
use parry3d_f64::bounding_volume::{Aabb, BoundingVolume};

/// A bounding-box tree over boxes in their given order: level 0 the boxes,
/// each level above the unions of consecutive pairs of the one below.
struct SequenceTree {
    levels: Vec<Vec<Aabb>>,
}

impl SequenceTree {
    fn new(boxes: Vec<Aabb>) -> Self {
        let mut levels = vec![boxes];
        while levels.last().is_some_and(|l| l.len() > 1) {
            let below = levels.last().map_or(&[][..], |l| &l[..]);
            let up = below
                .chunks(2)
                .map(|c| c.iter().skip(1).fold(c[0], |a, b| a.merged(b)))
                .collect();
            levels.push(up);
        }
        SequenceTree { levels }
    }

    /// The pairs (i, j) of a box of `self` and one of `other` that `overlap`.
    fn leaf_pairs<'a, F: Fn(&Aabb, &Aabb) -> bool>(
        &'a self,
        other: &'a SequenceTree,
        overlap: F,
    ) -> LeafPairs<'a, F> {
        let (ta, tb) = (self.levels.len() - 1, other.levels.len() - 1);
        let start = !self.levels[0].is_empty() && !other.levels[0].is_empty();
        LeafPairs {
            a: self,
            b: other,
            stack: if start {
                vec![(ta, 0, tb, 0)]
            } else {
                Vec::new()
            },
            overlap,
        }
    }
}

/// Depth-first traversal of two [`SequenceTree`]s (the larger node split first).
struct LeafPairs<'a, F> {
    a: &'a SequenceTree,
    b: &'a SequenceTree,
    /// (level, index) in a and in b of node pairs still to visit.
    stack: Vec<(usize, usize, usize, usize)>,
    overlap: F,
}

impl<F: Fn(&Aabb, &Aabb) -> bool> Iterator for LeafPairs<'_, F> {
    type Item = (usize, usize);
    fn next(&mut self) -> Option<(usize, usize)> {
        while let Some((la, ia, lb, ib)) = self.stack.pop() {
            let (a, b) = (&self.a.levels, &self.b.levels);
            if !(self.overlap)(&a[la][ia], &b[lb][ib]) {
                continue;
            }
            if la == 0 && lb == 0 {
                return Some((ia, ib));
            }
            if la >= lb && la > 0 {
                for c in [2 * ia, 2 * ia + 1] {
                    if c < a[la - 1].len() {
                        self.stack.push((la - 1, c, lb, ib));
                    }
                }
            } else {
                for c in [2 * ib, 2 * ib + 1] {
                    if c < b[lb - 1].len() {
                        self.stack.push((la, ia, lb - 1, c));
                    }
                }
            }
        }
        None
    }
}

/// Fraction of the start distance at which a pair counts as impacting.
const SEPARATION: f64 = 0.1;
/// Iterations per pair before giving up with the time reached (conservative).
const MAX_ITERATIONS: usize = 10_000;

fn point_triangle(x: &[P3; 4]) -> f64 {
    let (w, _) = closest_weights(x[0], x[1], x[2], x[3]);
    norm(sub(x[0], weighted(w, x[1], x[2], x[3])))
}

/// Additive CCD of one pair: points `x` (p, a, b, c for a vertex–triangle
/// pair; p₁, q₁, p₂, q₂ for two edges) moving by `p` over t ∈ [0, 1];
/// `split` = how many of the four belong to the first primitive (1 or 2).
/// Returns the conservative time of impact, 1 if none on the step.
pub fn additive_ccd(x: &[P3; 4], p: &[P3; 4], split: usize, dist: fn(&[P3; 4]) -> f64) -> f64 {
    additive_ccd_offset(x, p, split, dist, 0.0)
}

/// [`additive_ccd`] for a pair that must stay `min_distance` ≥ 0 apart (the
/// faces of two panels: the gap (t_a + t_b)/2 of their mid-surfaces):
/// the same advance on d − min_distance, which also shrinks at most at the
/// rate l_p. 0 if the pair starts at or inside `min_distance`.
pub fn additive_ccd_offset(
    x: &[P3; 4],
    p: &[P3; 4],
    split: usize,
    dist: fn(&[P3; 4]) -> f64,
    min_distance: f64,
) -> f64 {
    additive_ccd_from(x, p, split, dist, min_distance, dist(x))
}

/// [`additive_ccd_offset`] with the pair's distance at the start, `start` =
/// `dist(x)`, already known.
fn additive_ccd_from(
    x: &[P3; 4],
    p: &[P3; 4],
    split: usize,
    dist: fn(&[P3; 4]) -> f64,
    min_distance: f64,
    start: f64,
) -> f64 {
    let mut mean = [0.0; 3];
    for v in p {
        for k in 0..3 {
            mean[k] += 0.25 * v[k];
        }
    }
    let rel: [P3; 4] = std::array::from_fn(|i| sub(p[i], mean));
    let la = rel[..split].iter().map(|v| norm(*v)).fold(0.0, f64::max);
    let lb = rel[split..].iter().map(|v| norm(*v)).fold(0.0, f64::max);
    let lp = la + lb;
    let d0 = start - min_distance;
    if d0.is_nan() || d0 <= 0.0 {
        return 0.0;
    }
    if lp == 0.0 {
        return 1.0;
    }
    let at = |t: f64| -> [P3; 4] {
        std::array::from_fn(|i| {
            [
                x[i][0] + t * p[i][0],
                x[i][1] + t * p[i][1],
                x[i][2] + t * p[i][2],
            ]
        })
    };
    let g = SEPARATION * d0;
    let mut t = 0.0;
    let mut step = (1.0 - SEPARATION) * d0 / lp;
    for _ in 0..MAX_ITERATIONS {
        let d = dist(&at(t + step)) - min_distance;
        if t > 0.0 && d < g {
            return t;
        }
        t += step;
        if t >= 1.0 {
            return 1.0;
        }
        step = 0.9 * d / lp;
        if step.is_nan() || step <= 0.0 {
            return t;
        }
    }
    t
}

/// Vertex–triangle time of impact.
pub fn point_triangle_ccd(x: &[P3; 4], p: &[P3; 4]) -> f64 {
    additive_ccd(x, p, 1, point_triangle)
}

/// Edge–edge time of impact.
pub fn edge_edge_ccd(x: &[P3; 4], p: &[P3; 4]) -> f64 {
    additive_ccd(x, p, 2, segment_distance)
}

fn swept_box(x0: &[V3], x1: &[V3], t: &[usize; 3]) -> Aabb {
    let mut lo = x0[t[0]];
    let mut hi = lo;
    for &v in t {
        for y in [x0[v], x1[v]] {
            lo = lo.inf(&y);
            hi = hi.sup(&y);
        }
    }
    Aabb::new(Point3::from(lo), Point3::from(hi))
}

/// Smallest conservative time of impact in [0, 1] over every vertex–triangle
/// and edge–edge pair of different panels on the straight step from `x0` to
/// `x1` (1: nothing comes into contact). Triangle pairs are those whose swept
/// boxes overlap (a parry BVH per panel); past `limit` of them the step
/// counts as impacting (0), so the work stays bounded.
pub fn time_of_impact(
    x0: &[V3],
    x1: &[V3],
    tris: &[[usize; 3]],
    topology: &Topology,
    tri_panel: &[usize],
    limit: usize,
) -> f64 {
    time_of_impact_offset(
        x0,
        x1,
        tris,
        topology,
        tri_panel,
        limit,
        0.0,
        &|_, _| 0.0,
        &|_, _| 0.0,
    )
}

/// [`time_of_impact`] where vertex v and triangle t must stay
/// `pt_min(v, t)` apart and edges (a₀, a₁), (b₀, b₁) `ee_min([a₀, a₁, b₀,
/// b₁], d)` apart (d: their distance at `x0`; 0: only not crossing); swept
/// boxes are grown by `reach`/2 each (at least the largest of those
/// distances).
///
/// Each vertex–triangle and edge–edge pair is tested once, from the triangle
/// pair of its vertex's and its edges' first triangles (their owners in
/// `topology`): a vertex lies in ~6 triangles and an edge in 2, so the triangle
/// pairs met each pair up to 6 and 4 times. The owners' swept boxes hold the
/// vertex's and the edge's, so a pair whose owners' grown boxes do not overlap
/// stays more than `reach` apart over the step and cannot come within its
/// distance: nothing that can impact is left out.
#[allow(clippy::too_many_arguments)]
pub fn time_of_impact_offset(
    x0: &[V3],
    x1: &[V3],
    tris: &[[usize; 3]],
    topology: &Topology,
    tri_panel: &[usize],
    limit: usize,
    reach: f64,
    pt_min: &dyn Fn(usize, usize) -> f64,
    ee_min: &dyn Fn([usize; 4], f64) -> f64,
) -> f64 {
    let mut vertex_owner = vec![usize::MAX; x0.len()];
    for (t, tri) in tris.iter().enumerate().rev() {
        for &v in tri {
            vertex_owner[v] = t; // the last written, going down, is the smallest
        }
    }
    let owns_edge =
        |t: usize, k: usize| topology.edge_triangles[topology.triangle_edges[t][k]][0] == t;
    let grow = 0.5 * reach.max(0.0);
    let boxes: Vec<Aabb> = tris
        .iter()
        .map(|t| {
            let b = swept_box(x0, x1, t);
            Aabb::new(b.mins.map(|v| v - grow), b.maxs.map(|v| v + grow))
        })
        .collect();
    let panels = tri_panel.iter().copied().max().map_or(0, |m| m + 1);
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); panels];
    for (t, &p) in tri_panel.iter().enumerate() {
        members[p].push(t);
    }
    // One tree per panel over its triangles in mesh order (the strips are
    // meshed along their length, so neighbours in the order are neighbours on
    // the panel): O(n) box unions per query. parry's SAH-binned build of the
    // same boxes cost half of the query on the trefoil, its PLOC build more;
    // the pairs found are the same, any tree being exact on the leaves.
    let trees: Vec<SequenceTree> = members
        .iter()
        .map(|m| SequenceTree::new(m.iter().map(|&t| boxes[t]).collect()))
        .collect();
    let raw = |v: V3| -> P3 { [v.x, v.y, v.z] };
    let x = |i: usize| raw(x0[i]);
    let d = |i: usize| raw(x1[i] - x0[i]);
    let mut toi: f64 = 1.0;
    let mut pairs = 0usize;
    let overlap =
        |a: &Aabb, b: &Aabb| (0..3).all(|k| a.mins[k] <= b.maxs[k] && b.mins[k] <= a.maxs[k]);
    for pa in 0..panels {
        for pb in pa + 1..panels {
            for (la, lb) in trees[pa].leaf_pairs(&trees[pb], overlap) {
                let (ta, tb) = (members[pa][la], members[pb][lb]);
                pairs += 1;
                if pairs > limit {
                    return 0.0;
                }
                let (a, b) = (tris[ta], tris[tb]);
                let vt = a
                    .iter()
                    .filter(|&&v| vertex_owner[v] == ta)
                    .map(|&v| (v, tb))
                    .chain(
                        b.iter()
                            .filter(|&&v| vertex_owner[v] == tb)
                            .map(|&v| (v, ta)),
                    );
                for (v, t) in vt {
                    let tri = tris[t];
                    let ids = [v, tri[0], tri[1], tri[2]];
                    let c = additive_ccd_offset(
                        &ids.map(x),
                        &ids.map(d),
                        1,
                        point_triangle,
                        pt_min(v, t),
                    );
                    toi = toi.min(c);
                }
                for i in (0..3).filter(|&i| owns_edge(ta, i)) {
                    for j in (0..3).filter(|&j| owns_edge(tb, j)) {
                        let ids = [a[i], a[(i + 1) % 3], b[j], b[(j + 1) % 3]];
                        let start = ids.map(x);
                        let d0 = segment_distance(&start);
                        let c = additive_ccd_from(
                            &start,
                            &ids.map(d),
                            2,
                            segment_distance,
                            ee_min(ids, d0),
                            d0,
                        );
                        toi = toi.min(c);
                    }
                }
                if toi == 0.0 {
                    return 0.0;
                }
            }
        }
    }
    toi
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random_boxes(seed: u64, n: usize) -> Vec<Aabb> {
        // a small LCG: no dev-dependency needed inside the crate
        let mut s = seed;
        let mut next = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        (0..n)
            .map(|_| {
                let c = [next(), next(), next()];
                let h = 0.05 * next();
                Aabb::new(
                    Point3::new(c[0] - h, c[1] - h, c[2] - h),
                    Point3::new(c[0] + h, c[1] + h, c[2] + h),
                )
            })
            .collect()
    }

    #[test]
    fn the_sequence_trees_find_exactly_the_overlapping_pairs() {
        let overlap =
            |a: &Aabb, b: &Aabb| (0..3).all(|k| a.mins[k] <= b.maxs[k] && b.mins[k] <= a.maxs[k]);
        for (na, nb) in [(0, 5), (1, 1), (7, 300), (257, 129), (500, 500)] {
            let (a, b) = (
                random_boxes(na as u64 + 1, na),
                random_boxes(nb as u64 + 99, nb),
            );
            let (ta, tb) = (SequenceTree::new(a.clone()), SequenceTree::new(b.clone()));
            let mut found: Vec<(usize, usize)> = ta.leaf_pairs(&tb, overlap).collect();
            found.sort_unstable();
            let mut brute = Vec::new();
            for (i, x) in a.iter().enumerate() {
                for (j, y) in b.iter().enumerate() {
                    if overlap(x, y) {
                        brute.push((i, j));
                    }
                }
            }
            assert_eq!(found, brute, "{na} x {nb}");
            assert!(
                na < 100 || !brute.is_empty(),
                "a test with no pairs checks nothing"
            );
        }
    }
}
