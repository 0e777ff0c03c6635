//! Intersections between and within panels.
//!
//! * [`broad`]: parry3d-f64 BVH over triangle boxes, traversed only when a
//!   vertex has moved more than a skin since the last traversal; the cached
//!   candidate list is filtered by the exact box tests every step.
//! * [`narrow`]: exact edge–triangle crossings (robust orientation signs).
//! * [`contour`]: the intersection-contour push (Volino & Magnenat-Thalmann
//!   2006 with the k = 2 correction), saturated, history-free.
//! * [`repulsion`]: thickness-aware vertex–triangle repulsion between panels
//!   whose mid-surfaces do not cross; its candidates come from the same BVH
//!   with boxes inflated for the proximity query
//!   ([`ContactModel::with_proximity`]).
//! * [`edge_pairs`], [`edge_repulsion`]: the static solve's edge–edge
//!   contact rows (boundary edges of different panels that the vertex–face
//!   rows do not hold) and the repulsion on the same pairs.
//! * [`order_push`]: near a stacked or vertical coupling, crossings pushed
//!   towards the coupling's order (where the contour length is flat).
//! * [`proximity`]: every (vertex, triangle of another panel) pair within a
//!   reach at any positions, with exact distances (the shell stage's face
//!   checks and contact rows).
//! * [`mollifier`]: the factor that fades edge–edge terms out as the edges
//!   turn parallel (IPC's edge–edge mollifier).
//!
//! Triangle pairs that share a vertex (neighbours within a panel) are
//! skipped; panels never share vertices, so every pair between panels is
//! tested. Each crossing (edge, triangle) is recorded once: by the pair of
//! the edge's *owner* (its lowest-id triangle), or by the pair of its other
//! triangle when the owner's pair is skipped for sharing a vertex.

pub mod barrier;
pub mod broad;
pub mod ccd;
pub mod contour;
pub mod edge_edge;
pub mod edge_pairs;
pub mod edge_repulsion;
pub mod mollifier;
pub mod narrow;
pub mod order_push;
pub mod point_triangle;
pub mod proximity;
pub mod repulsion;

use broad::overlap;
pub use broad::BroadPhase;
pub use contour::{saturate, ContourOptions};
pub use narrow::{edge_triangle_crossing, triangles_intersect, EdgeHit};
pub use repulsion::Repulsion;

use crate::error::ShellError;
use crate::mesh::{Topology, NO_TRIANGLE, V3};
use narrow::{boxes_overlap, edge_hit_with_sides, orient_face, share_vertex};

/// A triangle's extent along one axis: (lowest, highest, triangle).
type Span = (f64, f64, usize);

/// Default skin of the cached broad phase, in mean edge lengths ℓ (see
/// [`ContactModel::with_skin_margin`]). It trades the rebuilds (a BVH
/// traversal) against the stored list filtered every step, mostly the
/// non-neighbours within a panel whose boxes come within the skin, which
/// grows fast with it (bench scene, 10k triangles: 7k pairs at ℓ/10, 28k at
/// ℓ/4, 135k at ℓ/2). ℓ/4 is also five steps of the contour push's default
/// largest move per step (h₀ = ℓ/20). On the bench scene's relaxation it
/// rebuilds every 6–7 steps, and 0.2–0.3 ℓ are equally fast.
pub const SKIN_FRACTION: f64 = 0.25;

/// Edge `edge` = (p, q) of one surface crossing triangle `triangle`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing {
    /// Edge id (in [`Topology::edges`]).
    pub edge: usize,
    /// The edge's vertices in the order `hit.t` runs (p → q).
    pub p: usize,
    pub q: usize,
    /// Crossed triangle.
    pub triangle: usize,
    /// Where.
    pub hit: EdgeHit,
}

/// Two intersecting triangles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntersectionPair {
    pub triangles: [usize; 2],
    pub panels: [usize; 2],
    /// A crossing point of the pair.
    pub point: V3,
}

/// Contact data of one mesh.
#[derive(Debug, Clone)]
pub struct ContactModel {
    tris: Vec<[usize; 3]>,
    tri_panel: Vec<usize>,
    tri_edges: Vec<[usize; 3]>,
    edge_tris: Vec<[usize; 2]>,
    broad: BroadPhase,
    pairs: Vec<(usize, usize)>,
    self_contact: bool,
    /// Range of the proximity query (m; 0 = none).
    proximity_range: f64,
    /// Lowest-id triangle of every vertex (each vertex–triangle candidate
    /// is collected once, from the pair of the vertex's owner).
    vertex_owner: Vec<usize>,
    /// Vertex–triangle candidates of different panels (proximity query).
    proximity: Vec<(usize, usize)>,
    /// Triangle pairs (different panels) whose boxes are within the proximity
    /// range: where the edge–edge pairs within it are.
    proximity_triangles: Vec<(usize, usize)>,
}

impl ContactModel {
    /// Contact data for triangles `tris` (panel ids `tri_panel`) at `x`.
    /// `self_contact = false` ignores pairs within one panel everywhere
    /// (detection, push and the exhaustive check). The broad phase's skin
    /// defaults to [`SKIN_FRACTION`] of the mean edge length at `x`.
    pub fn new(
        x: &[V3],
        tris: &[[usize; 3]],
        tri_panel: &[usize],
        topo: &Topology,
        self_contact: bool,
    ) -> Self {
        ContactModel {
            tris: tris.to_vec(),
            tri_panel: tri_panel.to_vec(),
            tri_edges: topo.triangle_edges.clone(),
            edge_tris: topo.edge_triangles.clone(),
            broad: BroadPhase::new(
                x,
                tris,
                tri_panel,
                self_contact,
                0.0,
                SKIN_FRACTION * mean_edge(x, &topo.edges),
            ),
            pairs: Vec::new(),
            self_contact,
            proximity_range: 0.0,
            vertex_owner: Vec::new(),
            proximity: Vec::new(),
            proximity_triangles: Vec::new(),
        }
    }

    /// Also collects, in every broad phase, the vertex–triangle pairs of
    /// different panels whose boxes are within `range` (m) of each other
    /// ([`ContactModel::proximity_pairs`]). The BVH boxes are inflated by
    /// range/2 for this; the crossing candidates are still those whose exact
    /// (uninflated) boxes overlap, as without proximity. (`_x` is unused:
    /// the boxes are computed in every broad phase.)
    pub fn with_proximity(mut self, _x: &[V3], range: f64) -> Self {
        if !(range.is_finite() && range > 0.0) {
            return self;
        }
        self.proximity_range = range;
        let skin = self.broad.skin();
        self.broad.set_margins(0.5 * range, skin);
        let n = self
            .tris
            .iter()
            .flatten()
            .copied()
            .max()
            .map_or(0, |m| m + 1);
        let mut owner = vec![usize::MAX; n];
        for (t, tri) in self.tris.iter().enumerate() {
            for &v in tri {
                owner[v] = owner[v].min(t);
            }
        }
        self.vertex_owner = owner;
        self
    }

    /// Sets the skin of the cached broad phase (m; ≥ 0, other values count
    /// as 0 = a traversal whenever anything moved). Candidates do not depend
    /// on it, only the cost does: a larger skin traverses the tree less often
    /// but filters a longer list every step.
    pub fn with_skin_margin(mut self, skin: f64) -> Self {
        self.broad.set_margins(0.5 * self.proximity_range, skin);
        self
    }

    /// The skin of the cached broad phase (m).
    pub fn skin_margin(&self) -> f64 {
        self.broad.skin()
    }

    /// Number of BVH traversals (candidate list rebuilds) so far.
    pub fn rebuilds(&self) -> usize {
        self.broad.rebuilds()
    }

    /// Candidate triangle pairs (i < j, sorted) of the last broad phase.
    pub fn candidate_pairs(&self) -> &[(usize, usize)] {
        &self.pairs
    }

    /// Triangle pairs (i, j) of different panels whose boxes are within the
    /// proximity range, of the last broad phase; empty without
    /// [`ContactModel::with_proximity`].
    pub fn proximity_triangle_pairs(&self) -> &[(usize, usize)] {
        &self.proximity_triangles
    }

    /// Vertex–triangle candidates (different panels) of the last broad
    /// phase, each once; empty without [`ContactModel::with_proximity`].
    pub fn proximity_pairs(&self) -> &[(usize, usize)] {
        &self.proximity
    }

    /// Edge → its triangles (second `NO_TRIANGLE` on the boundary).
    pub fn edge_triangles(&self) -> &[[usize; 2]] {
        &self.edge_tris
    }

    /// Triangles.
    pub fn triangles(&self) -> &[[usize; 3]] {
        &self.tris
    }

    /// Candidate pairs at `x` (exact boxes overlap, no shared vertex, and
    /// different panels unless self contact). Returns their number. With
    /// proximity, also the vertex–triangle candidates. The BVH is traversed
    /// only when the cached list may be stale (see [`broad`]); the
    /// candidates are the same either way, sorted.
    pub fn broad_phase(&mut self, x: &[V3]) -> Result<usize, ShellError> {
        if let Err(e) = self.broad.update(x, &self.tris) {
            self.pairs.clear();
            self.proximity.clear();
            self.proximity_triangles.clear();
            return Err(e);
        }
        let tris = &self.tris;
        let panel = &self.tri_panel;
        let self_contact = self.self_contact;
        let boxes = self.broad.boxes();
        let owner = &self.vertex_owner;
        let inflated = self.proximity_range > 0.0;
        let grow = 0.5 * self.proximity_range;
        self.pairs.clear();
        self.proximity.clear();
        self.proximity_triangles.clear();
        for &(i, j) in self.broad.pairs() {
            let (i, j) = (i as usize, j as usize);
            let between = panel[i] != panel[j];
            if inflated && between && overlap(&boxes[i], &boxes[j], grow) {
                self.proximity_triangles.push((i, j));
                for (a, b) in [(i, j), (j, i)] {
                    for &v in &tris[a] {
                        if owner[v] == a {
                            self.proximity.push((v, b));
                        }
                    }
                }
            }
            if (self_contact || between)
                && overlap(&boxes[i], &boxes[j], 0.0)
                && !share_vertex(tris[i], tris[j])
            {
                self.pairs.push((i, j));
            }
        }
        Ok(self.pairs.len())
    }

    /// Narrow phase on the last broad phase's candidates: appends the
    /// crossings (each once) to `out` and returns the number of
    /// intersecting triangle pairs.
    pub fn narrow_phase(&self, x: &[V3], out: &mut Vec<Crossing>) -> usize {
        let mut count = 0;
        for &(i, j) in &self.pairs {
            if self.pair_crossings(x, i, j, Some(out)) {
                count += 1;
            }
        }
        count
    }

    /// Broad + narrow phase: crossings into `out` (cleared), returns the
    /// number of intersecting pairs.
    pub fn detect(&mut self, x: &[V3], out: &mut Vec<Crossing>) -> Result<usize, ShellError> {
        out.clear();
        self.broad_phase(x)?;
        Ok(self.narrow_phase(x, out))
    }

    /// The broad phase's limit on stored pairs (see [`broad::MAX_PAIRS_PER_TRIANGLE`]).
    pub fn set_pair_limit(&mut self, limit: usize) {
        self.broad.set_pair_limit(limit);
    }

    /// Pairs never tested: sharing a vertex, or within a panel without self contact.
    #[inline]
    fn skipped(&self, i: usize, j: usize) -> bool {
        share_vertex(self.tris[i], self.tris[j])
            || (!self.self_contact && self.tri_panel[i] == self.tri_panel[j])
    }

    /// Whether edge `e` of triangle `t` is recorded in the pair (t, other).
    #[inline]
    fn records(&self, e: usize, t: usize, other: usize) -> bool {
        let [t0, t1] = self.edge_tris[e];
        let owner = if t1 == NO_TRIANGLE { t0 } else { t0.min(t1) };
        owner == t || share_vertex(self.tris[owner], self.tris[other])
    }

    /// Tests pair (i, j); pushes recorded crossings into `out` if given.
    fn pair_crossings(
        &self,
        x: &[V3],
        i: usize,
        j: usize,
        mut out: Option<&mut Vec<Crossing>>,
    ) -> bool {
        let (ti, tj) = (self.tris[i], self.tris[j]);
        let si = [
            orient_face(x, tj, ti[0]),
            orient_face(x, tj, ti[1]),
            orient_face(x, tj, ti[2]),
        ];
        let pi = si.iter().filter(|v| **v > 0.0).count();
        if pi == 0 || pi == 3 {
            return false;
        }
        let sj = [
            orient_face(x, ti, tj[0]),
            orient_face(x, ti, tj[1]),
            orient_face(x, ti, tj[2]),
        ];
        let pj = sj.iter().filter(|v| **v > 0.0).count();
        if pj == 0 || pj == 3 {
            return false;
        }
        let mut any = false;
        for (a, b, ta, sa) in [(i, j, ti, si), (j, i, tj, sj)] {
            let tb = self.tris[b];
            for k in 0..3 {
                let (p, q) = (ta[k], ta[(k + 1) % 3]);
                if let Some(hit) = edge_hit_with_sides(x, p, q, tb, sa[k], sa[(k + 1) % 3]) {
                    any = true;
                    let e = self.tri_edges[a][k];
                    match out.as_deref_mut() {
                        Some(out) if self.records(e, a, b) => out.push(Crossing {
                            edge: e,
                            p,
                            q,
                            triangle: b,
                            hit,
                        }),
                        Some(_) => {}
                        None => return true,
                    }
                }
            }
        }
        any
    }

    fn pair_report(&self, x: &[V3], i: usize, j: usize) -> IntersectionPair {
        let mut pts = Vec::new();
        self.all_hits(x, i, j, &mut pts);
        IntersectionPair {
            triangles: [i, j],
            panels: [self.tri_panel[i], self.tri_panel[j]],
            point: pts.first().copied().unwrap_or_else(|| {
                let t = self.tris[i];
                (x[t[0]] + x[t[1]] + x[t[2]]) / 3.0
            }),
        }
    }

    /// All crossing points of pair (i, j), every edge counted.
    fn all_hits(&self, x: &[V3], i: usize, j: usize, pts: &mut Vec<V3>) {
        for (ta, tb) in [(self.tris[i], self.tris[j]), (self.tris[j], self.tris[i])] {
            for k in 0..3 {
                if let Some(h) = edge_triangle_crossing(x, ta[k], ta[(k + 1) % 3], tb) {
                    pts.push(h.point);
                }
            }
        }
    }

    /// Exhaustive exact check, independent of the BVH: every pair of
    /// triangles is considered; a sort-and-sweep along one axis skips
    /// exactly the pairs whose extents along it are disjoint (they cannot
    /// intersect), then the remaining boxes and the exact test decide.
    /// Returns every intersecting pair. The axis is the one along which the
    /// fewest pairs overlap ([`Self::sweep_spans`]).
    pub fn exhaustive_pairs(&self, x: &[V3]) -> Vec<IntersectionPair> {
        let n = self.tris.len();
        let Some(spans) = self.sweep_spans(x) else {
            // Non-finite coordinates would sort anywhere: check those by brute force.
            return self.brute_force_pairs(x);
        };
        let mut out = Vec::new();
        for s in 0..n {
            let (_, hi, i) = spans[s];
            for &(lo2, _, j) in &spans[s + 1..] {
                if lo2 > hi {
                    break;
                }
                let (ti, tj) = (self.tris[i], self.tris[j]);
                if self.skipped(i, j) || !boxes_overlap(x, ti, tj) {
                    continue;
                }
                if triangles_intersect(x, ti, tj) {
                    out.push(self.pair_report(x, i.min(j), i.max(j)));
                }
            }
        }
        out.sort_by_key(|p| p.triangles);
        out
    }

    /// Each triangle's extent [`Span`] along the sweep axis, sorted
    /// by lo; None if a coordinate is not finite. The axis is the one with the
    /// fewest overlapping extents (counted in O(n log n)): a strip running
    /// along y has all its triangles in one narrow band of x, and a sweep on x
    /// would test every pair of them (on the trefoil's shell mesh, 8 % of the
    /// whole run went into the sweep on x).
    fn sweep_spans(&self, x: &[V3]) -> Option<Vec<Span>> {
        let mut best: Option<(usize, Vec<Span>)> = None;
        #[allow(clippy::needless_range_loop)] // the axis indexes each vertex's coordinates
        for axis in 0..3 {
            let mut spans: Vec<Span> = self
                .tris
                .iter()
                .enumerate()
                .map(|(i, t)| {
                    let (a, b, c) = (x[t[0]][axis], x[t[1]][axis], x[t[2]][axis]);
                    (a.min(b).min(c), a.max(b).max(c), i)
                })
                .collect();
            if spans.iter().any(|s| !(s.0.is_finite() && s.1.is_finite())) {
                return None;
            }
            spans.sort_by(|a, b| a.0.total_cmp(&b.0));
            // Pairs the sweep visits: for each span, the later ones starting
            // at or before its end.
            let overlaps: usize = (0..spans.len())
                .map(|s| spans[s + 1..].partition_point(|t| t.0 <= spans[s].1))
                .sum();
            if best.as_ref().is_none_or(|b| overlaps < b.0) {
                best = Some((overlaps, spans));
            }
        }
        best.map(|b| b.1)
    }

    /// O(n²) check of every pair (for tests and small meshes).
    pub fn brute_force_pairs(&self, x: &[V3]) -> Vec<IntersectionPair> {
        let n = self.tris.len();
        let mut out = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                let (ti, tj) = (self.tris[i], self.tris[j]);
                if !self.skipped(i, j) && triangles_intersect(x, ti, tj) {
                    out.push(self.pair_report(x, i, j));
                }
            }
        }
        out
    }

    /// Total length of the intersection contour: Σ over intersecting pairs
    /// (found exhaustively) of the length of their intersection segment.
    pub fn contour_length(&self, x: &[V3]) -> f64 {
        let mut total = 0.0;
        let mut pts = Vec::new();
        for pair in self.exhaustive_pairs(x) {
            pts.clear();
            self.all_hits(x, pair.triangles[0], pair.triangles[1], &mut pts);
            let mut best: f64 = 0.0;
            for a in 0..pts.len() {
                for b in a + 1..pts.len() {
                    best = best.max((pts[a] - pts[b]).norm());
                }
            }
            total += best;
        }
        total
    }

    /// Accumulates the k = 2 contour push of every crossing into `push`
    /// (see [`contour`]).
    pub fn accumulate_push(&self, x: &[V3], crossings: &[Crossing], push: &mut [V3]) {
        for c in crossings {
            let faces = self.edge_tris[c.edge];
            contour::add_crossing_push(x, &self.tris, c, faces, push);
        }
    }
}

/// Mean length of `edges` at `x` (0 without edges).
fn mean_edge(x: &[V3], edges: &[[usize; 2]]) -> f64 {
    let total: f64 = edges.iter().map(|&[a, b]| (x[a] - x[b]).norm()).sum();
    total / edges.len().max(1) as f64
}
