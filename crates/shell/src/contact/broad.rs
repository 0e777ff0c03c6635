//! Broad phase: a cached candidate list (a Verlet list with a skin) over
//! parry3d-f64 BVHs of triangle boxes, one tree per panel.
//!
//! Each panel's tree is built once (`Bvh::from_leaves`, binned SAH). A
//! *rebuild* sets the leaf boxes to the exact triangle boxes grown by the
//! `skin` (`insert_or_update_partially`), refits the internal boxes
//! (`Bvh::refit`, topology kept, O(n)) and stores, sorted, with the
//! positions:
//!
//! * pairs within a panel whose grown boxes overlap and that share no
//!   vertex (each panel's tree against itself, `traverse_bvtt_single_tree`),
//!   if asked for — these only ever meet the exact (ungrown) box test, so
//!   the `margin` is not spent on them: it would add every second ring of
//!   neighbours;
//! * pairs of different panels whose grown boxes overlap when grown by
//!   `margin` more (every two trees, `Bvh::leaf_pairs`).
//!
//! Every [`BroadPhase::update`] recomputes the exact triangle boxes and
//! rebuilds only if some vertex has moved, in any coordinate, more than the
//! skin since the last rebuild; otherwise the stored list is reused and the
//! caller filters it with its exact box tests ([`overlap`] on
//! [`BroadPhase::boxes`]).
//!
//! Why the reused list is complete: a box's bounds are minima and maxima of
//! its vertices' coordinates, so if every coordinate moved by d ≤ skin,
//! every bound moved by ≤ d, and a triangle's current box grown by g lies
//! inside its rebuild box grown by skin + g. Two boxes grown by g ≤ `margin`
//! (g = 0 within a panel) that overlap now therefore overlapped, so grown,
//! at the rebuild, and the pair was stored. Rounding is monotone, so the
//! stacked growths only need the skin itself to cover the round-off of the
//! displacement: the rebuild grows by skin·(1 + 10⁻⁹), whatever the size of
//! the coordinates. A displacement that is not finite (NaN, ±∞, e.g. after
//! a teleport to such positions) fails the test and rebuilds.

use super::narrow::share_vertex;
use crate::error::ShellError;
use crate::mesh::V3;
use nalgebra::Point3;
use parry3d_f64::bounding_volume::{Aabb, BoundingVolume};
use parry3d_f64::partitioning::{Bvh, BvhBuildStrategy, BvhNode, BvhWorkspace};

/// Relative slack of the rebuild boxes over the skin (see the module docs).
const ROUND_OFF_SLACK: f64 = 1.0 + 1e-9;

/// Most stored pairs per triangle. A rebuild that finds more fails with
/// [`ShellError::TooManyCandidates`] instead of growing the list without
/// bound (a relaxation that blows up makes every box overlap every other:
/// 76 k pairs grew to 148 M in five steps and the process died on a 4 GB
/// allocation). Meshes at rest store a few to ~10 per triangle.
pub const MAX_PAIRS_PER_TRIANGLE: usize = 256;
/// The limit never falls below this many pairs (8 MB), for small meshes.
pub const MIN_PAIR_LIMIT: usize = 1 << 20;

/// The tree of one panel.
#[derive(Clone, Default)]
struct PanelTree {
    bvh: Bvh,
    /// Triangle id of each leaf.
    tris: Vec<usize>,
    /// Corners of each leaf's triangle (read in leaf order while traversing).
    corners: Vec<[usize; 3]>,
}

/// Cached BVH broad phase over the triangles of a mesh.
#[derive(Clone, Default)]
pub struct BroadPhase {
    panels: Vec<PanelTree>,
    workspace: BvhWorkspace,
    /// Whether pairs within a panel are wanted.
    within: bool,
    /// Growth of the boxes the callers test between panels (m).
    margin: f64,
    /// Extra growth at a rebuild (m): the list stays complete while no
    /// vertex coordinate has moved farther.
    skin: f64,
    /// Positions at the last rebuild (empty: none yet).
    x_ref: Vec<V3>,
    /// Stored pairs (i < j) of the last rebuild, sorted (u32: as parry's
    /// leaf ids, half the memory to stream every step).
    pairs: Vec<(u32, u32)>,
    /// Exact triangle boxes at the last update.
    boxes: Vec<Aabb>,
    rebuilds: usize,
    /// Most pairs a rebuild may store.
    limit: usize,
}

impl std::fmt::Debug for BroadPhase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BroadPhase")
            .field("panels", &self.panels.len())
            .field("within", &self.within)
            .field("margin", &self.margin)
            .field("skin", &self.skin)
            .field("stored_pairs", &self.pairs.len())
            .field("rebuilds", &self.rebuilds)
            .finish()
    }
}

/// Box of a triangle, grown by `margin`.
#[inline]
pub fn triangle_aabb(x: &[V3], t: &[usize; 3], margin: f64) -> Aabb {
    let (a, b, c) = (x[t[0]], x[t[1]], x[t[2]]);
    let lo = a.inf(&b).inf(&c).add_scalar(-margin);
    let hi = a.sup(&b).sup(&c).add_scalar(margin);
    Aabb::new(Point3::from(lo), Point3::from(hi))
}

/// Whether boxes `a` and `b`, both grown by `grow`, overlap (touching
/// counts; NaN never overlaps): the same values and test as boxes from
/// [`triangle_aabb`] with margin `grow` and `Aabb::intersects`.
#[inline]
pub fn overlap(a: &Aabb, b: &Aabb, grow: f64) -> bool {
    (0..3).all(|d| a.mins[d] - grow <= b.maxs[d] + grow && b.mins[d] - grow <= a.maxs[d] + grow)
}

impl BroadPhase {
    /// Trees over the triangles `tris` (panel ids `tri_panel`) at positions
    /// `x`. `within`: also pairs within a panel. Callers test boxes grown by
    /// up to `margin` between panels and exact boxes within one; `skin` is
    /// the motion a stored list survives. Invalid margins count as 0.
    pub fn new(
        x: &[V3],
        tris: &[[usize; 3]],
        tri_panel: &[usize],
        within: bool,
        margin: f64,
        skin: f64,
    ) -> Self {
        let mut order: Vec<usize> = (0..tris.len()).collect();
        order.sort_by_key(|&t| tri_panel[t]);
        let panels = order
            .chunk_by(|&a, &b| tri_panel[a] == tri_panel[b])
            .map(|members| {
                let boxes: Vec<Aabb> = members
                    .iter()
                    .map(|&t| triangle_aabb(x, &tris[t], 0.0))
                    .collect();
                PanelTree {
                    bvh: Bvh::from_leaves(BvhBuildStrategy::Binned, &boxes),
                    tris: members.to_vec(),
                    corners: members.iter().map(|&t| tris[t]).collect(),
                }
            })
            .collect();
        BroadPhase {
            panels,
            within,
            margin: non_negative(margin),
            skin: non_negative(skin),
            limit: MIN_PAIR_LIMIT.max(MAX_PAIRS_PER_TRIANGLE.saturating_mul(tris.len())),
            ..Default::default()
        }
    }

    /// Sets `margin` and `skin` (as in [`BroadPhase::new`]); the next
    /// update rebuilds.
    pub fn set_margins(&mut self, margin: f64, skin: f64) {
        self.margin = non_negative(margin);
        self.skin = non_negative(skin);
        self.x_ref.clear();
    }

    /// The skin (m).
    pub fn skin(&self) -> f64 {
        self.skin
    }

    /// Number of rebuilds so far.
    pub fn rebuilds(&self) -> usize {
        self.rebuilds
    }

    /// Exact triangle boxes at the positions of the last update.
    pub fn boxes(&self) -> &[Aabb] {
        &self.boxes
    }

    /// Stored pairs (i < j, sorted), a superset of: the pairs of different
    /// panels whose boxes grown by `margin` overlap at the positions of the
    /// last update, and (with `within`) the pairs within a panel that share
    /// no vertex and whose exact boxes overlap there.
    pub fn pairs(&self) -> &[(u32, u32)] {
        &self.pairs
    }

    /// Most pairs a rebuild may store ([`MAX_PAIRS_PER_TRIANGLE`]).
    pub fn pair_limit(&self) -> usize {
        self.limit
    }

    /// Sets the most pairs a rebuild may store (at least 1).
    pub fn set_pair_limit(&mut self, limit: usize) {
        self.limit = limit.max(1);
    }

    /// Brings the boxes to positions `x` and rebuilds the stored pairs if
    /// they may have gone stale. Returns whether it rebuilt, or
    /// [`ShellError::TooManyCandidates`] (storing nothing, the next update
    /// rebuilds) when more pairs than [`BroadPhase::pair_limit`] overlap.
    pub fn update(&mut self, x: &[V3], tris: &[[usize; 3]]) -> Result<bool, ShellError> {
        self.boxes.clear();
        self.boxes
            .extend(tris.iter().map(|t| triangle_aabb(x, t, 0.0)));
        if self.is_valid_at(x) {
            return Ok(false);
        }
        let grow = self.skin * ROUND_OFF_SLACK;
        for panel in &mut self.panels {
            for (leaf, &t) in panel.tris.iter().enumerate() {
                let b = self.boxes[t].loosened(grow);
                panel.bvh.insert_or_update_partially(b, leaf as u32, 0.0);
            }
            panel.bvh.refit(&mut self.workspace);
        }
        self.pairs.clear();
        self.x_ref.clear();
        let limit = self.limit;
        let pairs = &mut self.pairs;
        let full = std::cell::Cell::new(false);
        let mut push = |i: usize, j: usize| {
            if pairs.len() >= limit {
                full.set(true);
            } else {
                pairs.push((i.min(j) as u32, i.max(j) as u32));
            }
        };
        if self.within {
            for panel in &self.panels {
                let (ids, corners) = (&panel.tris, &panel.corners);
                panel
                    .bvh
                    .traverse_bvtt_single_tree::<false>(&mut self.workspace, &mut |a, b| {
                        let (a, b) = (a as usize, b as usize);
                        if a != b && !share_vertex(corners[a], corners[b]) {
                            push(ids[a], ids[b]);
                        }
                    });
            }
        }
        let margin = self.margin;
        let check = |a: &BvhNode, b: &BvhNode| overlap(&node_aabb(a), &node_aabb(b), margin);
        'panels: for (k, p) in self.panels.iter().enumerate() {
            for q in &self.panels[k + 1..] {
                for (a, b) in p.bvh.leaf_pairs(&q.bvh, check) {
                    if full.get() {
                        break 'panels;
                    }
                    // `leaf_pairs` does not check the roots' children.
                    let (na, nb) = (p.bvh.leaf_node(a), q.bvh.leaf_node(b));
                    if na.zip(nb).is_some_and(|(na, nb)| check(na, nb)) {
                        push(p.tris[a as usize], q.tris[b as usize]);
                    }
                }
            }
        }
        if full.get() {
            self.pairs = Vec::new();
            let span = self.boxes.iter().fold(0.0f64, |m, b| {
                let e = b.maxs - b.mins;
                m.max(e.x.max(e.y).max(e.z))
            });
            return Err(ShellError::TooManyCandidates {
                limit,
                triangles: tris.len(),
                largest_triangle_box: span,
            });
        }
        self.pairs
            .sort_unstable_by_key(|&(i, j)| (u64::from(i) << 32) | u64::from(j));
        self.x_ref.extend_from_slice(x);
        self.rebuilds += 1;
        Ok(true)
    }

    /// Whether no coordinate has moved more than the skin since the last
    /// rebuild (false without one, or if a displacement is not finite).
    fn is_valid_at(&self, x: &[V3]) -> bool {
        let skin = self.skin;
        self.x_ref.len() == x.len()
            && !x.is_empty()
            && x.iter().zip(&self.x_ref).all(|(a, b)| {
                let d = a - b;
                // written out so that NaN fails
                d.x.abs() <= skin && d.y.abs() <= skin && d.z.abs() <= skin
            })
    }
}

#[inline]
fn node_aabb(n: &BvhNode) -> Aabb {
    Aabb::new(n.mins(), n.maxs())
}

fn non_negative(v: f64) -> f64 {
    if v.is_finite() && v > 0.0 {
        v
    } else {
        0.0
    }
}
