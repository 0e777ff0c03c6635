//! Broad phase: parry3d-f64's BVH over triangle AABBs, refit every step.
//!
//! The tree is built once (`Bvh::from_leaves`, binned SAH); each step the
//! leaf boxes are updated in place (`insert_or_update_partially`) and the
//! internal boxes refit (`Bvh::refit`) — topology stays, so a step costs
//! O(n). Candidate pairs come from the tree traversed against itself
//! (`traverse_bvtt_single_tree`, each unordered pair once), which covers
//! pairs between panels and within a panel in one pass.

use crate::mesh::V3;
use nalgebra::Point3;
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::partitioning::{Bvh, BvhBuildStrategy, BvhWorkspace};

/// BVH over the triangles of a mesh.
#[derive(Clone, Default)]
pub struct BroadPhase {
    bvh: Bvh,
    workspace: BvhWorkspace,
    margin: f64,
    leaves: usize,
}

impl std::fmt::Debug for BroadPhase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BroadPhase")
            .field("leaves", &self.leaves)
            .field("margin", &self.margin)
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

impl BroadPhase {
    /// Builds the tree over the triangles at positions `x`. `margin` grows
    /// every box (0 is exact for crossings; a small positive value guards
    /// against round-off in the box computation).
    pub fn new(x: &[V3], tris: &[[usize; 3]], margin: f64) -> Self {
        let boxes: Vec<Aabb> = tris.iter().map(|t| triangle_aabb(x, t, margin)).collect();
        BroadPhase {
            bvh: Bvh::from_leaves(BvhBuildStrategy::Binned, &boxes),
            workspace: BvhWorkspace::default(),
            margin,
            leaves: tris.len(),
        }
    }

    /// Updates the leaf boxes to positions `x` and refits the tree.
    pub fn refit(&mut self, x: &[V3], tris: &[[usize; 3]]) {
        for (i, t) in tris.iter().enumerate() {
            self.bvh
                .insert_or_update_partially(triangle_aabb(x, t, self.margin), i as u32, 0.0);
        }
        self.bvh.refit(&mut self.workspace);
    }

    /// Calls `f(i, j)` (i ≠ j) for every pair of triangles whose boxes overlap.
    pub fn for_each_pair(&mut self, mut f: impl FnMut(usize, usize)) {
        if self.leaves < 2 {
            return;
        }
        self.bvh
            .traverse_bvtt_single_tree::<false>(&mut self.workspace, &mut |a, b| {
                if a != b {
                    f(a as usize, b as usize)
                }
            });
    }
}
