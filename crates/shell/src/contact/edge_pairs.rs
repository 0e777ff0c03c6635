//! Which edge–edge pairs the static solve holds a thickness apart.
//!
//! The vertex–face rows d(v, T) ≥ g already bound most edge–edge distances,
//! so only the pairs they miss become constraints (the distance itself, its
//! gradient and Hessian are in [`super::edge_edge`]):
//!
//! * An edge pair whose closest points sit at an end of one edge is a
//!   vertex–edge distance, and a vertex's distance to an edge is at least
//!   its distance to either triangle of that edge: a vertex–face row.
//! * An edge in the interior of a panel has the panel on both sides. The
//!   other panel's edge, if its ends keep a gap g from those faces, keeps it
//!   along its length up to the sag of the dihedral angle between the two
//!   triangles (the distance to a plane is affine along a segment). The
//!   same holds with the roles swapped. What is left are pairs of two
//!   *boundary* edges, e.g. two strips crossing edge over edge (the
//!   X-crossing), where no vertex need be near the crossing point.
//! * Nearly parallel boundary edges are kept, and faded out by the
//!   mollifier ([`super::mollifier`]) that multiplies their barrier and
//!   repulsion: m(c) = 1 for c = |e_a × e_b|² ≥ ε = 10⁻³|e_a|²|e_b|² at rest
//!   (sin θ ≥ 0.032), falling to 0 at parallel. There an end of one edge,
//!   at most the longer edge length L from the closest points, is within
//!   √(d² + (L sin θ)²) of the other edge and is held by a vertex–face
//!   pair; with sin θ < 0.032 and L ≤ 6.3 g (every shipped case) that keeps
//!   the edges at ≥ 0.98 g, and the CCD keeps the pair itself outside its
//!   offset whatever m is. The pair list no longer depends on the angle, so
//!   the contact energy is C¹ as a pair turns through parallel. (This
//!   replaces a rule that dropped pairs with sin θ < 0.15·g/L, under which a
//!   pair left the list with a finite barrier value.) Exactly parallel
//!   edges need no filter: m = 0 there, ∇m = 0, and the distance, its
//!   gradient and the product m·∇²d stay finite.
//!
//! Candidates are the boundary triangles of different panels whose boxes
//! come within `reach` ([`super::broad::BroadPhase`] with margin reach/2),
//! then their boundary edges closer than `reach` by the exact segment
//! distance. The list is built once per solve.

use super::broad::BroadPhase;
use super::edge_edge::segment_distance;
use crate::error::ShellError;
use crate::mesh::{Topology, NO_TRIANGLE, V3};
use crate::vec3::P3;

/// An edge–edge contact constraint d(e_a, e_b) ≥ gap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgePair {
    /// Edge ids (in [`Topology::edges`]), e_a < e_b.
    pub edges: [usize; 2],
    /// (t_a + t_b)/2 (m).
    pub gap: f64,
}

/// Boundary-edge pairs of different panels closer than `reach` (m) at `x`
/// at any angle (module docs), or with `interior` every edge pair of
/// different panels (the barrier's list where it follows the panels:
/// `Simulation::follow_barrier_edges`), each once, sorted; `thickness`
/// per panel gives each pair's gap; pairs whose four vertices are all
/// `fixed` are left out (a constant). Fails with
/// [`ShellError::TooManyCandidates`] past the broad phase's bound.
// the mesh's arrays, its topology, the panels' data and the query: all needed
#[allow(clippy::too_many_arguments)]
pub fn edge_contact_pairs(
    x: &[V3],
    tris: &[[usize; 3]],
    tri_panel: &[usize],
    topo: &Topology,
    thickness: &[f64],
    fixed: &[bool],
    reach: f64,
    interior: bool,
) -> Result<Vec<EdgePair>, ShellError> {
    if thickness.len() <= tri_panel.iter().copied().max().unwrap_or(0) && !tri_panel.is_empty() {
        return Err(ShellError::InvalidInput(format!(
            "thickness: {} values for {} panels",
            thickness.len(),
            tri_panel.iter().copied().max().map_or(0, |m| m + 1)
        )));
    }
    if !(reach.is_finite() && reach > 0.0) {
        return Err(ShellError::InvalidInput(format!(
            "edge contact reach must be positive and finite, got {reach}"
        )));
    }
    // The boundary edges of each triangle that has any.
    let mut owner: Vec<usize> = Vec::new();
    let mut edges_of: Vec<Vec<usize>> = Vec::new();
    let mut slot = vec![usize::MAX; tris.len()];
    for (e, ts) in topo.edge_triangles.iter().enumerate() {
        if ts[1] != NO_TRIANGLE && !interior {
            continue;
        }
        // each edge filed under its first triangle only (a pair found once per
        // pair of owning triangles)
        if slot[ts[0]] == usize::MAX {
            slot[ts[0]] = owner.len();
            owner.push(ts[0]);
            edges_of.push(Vec::new());
        }
        edges_of[slot[ts[0]]].push(e);
    }
    let sub_tris: Vec<[usize; 3]> = owner.iter().map(|&t| tris[t]).collect();
    let sub_panel: Vec<usize> = owner.iter().map(|&t| tri_panel[t]).collect();
    let mut broad = BroadPhase::new(x, &sub_tris, &sub_panel, false, 0.5 * reach, 0.0);
    broad.set_pair_limit(
        super::broad::MIN_PAIR_LIMIT
            .max(super::broad::MAX_PAIRS_PER_TRIANGLE.saturating_mul(tris.len())),
    );
    broad.update(x, &sub_tris)?;
    let raw = |i: usize| -> P3 { [x[i].x, x[i].y, x[i].z] };
    let mut out: Vec<EdgePair> = Vec::new();
    for &(i, j) in broad.pairs() {
        let (i, j) = (i as usize, j as usize);
        let gap = 0.5 * (thickness[sub_panel[i]] + thickness[sub_panel[j]]);
        for &ea in &edges_of[i] {
            for &eb in &edges_of[j] {
                let [a0, a1] = topo.edges[ea];
                let [b0, b1] = topo.edges[eb];
                if [a0, a1, b0, b1].iter().all(|&v| fixed[v]) {
                    continue;
                }
                let p = [raw(a0), raw(a1), raw(b0), raw(b1)];
                if segment_distance(&p) >= reach {
                    continue;
                }
                out.push(EdgePair {
                    edges: [ea.min(eb), ea.max(eb)],
                    gap,
                });
            }
        }
    }
    out.sort_by_key(|p| p.edges);
    out.dedup_by_key(|p| p.edges);
    Ok(out)
}
