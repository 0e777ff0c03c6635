//! Order push: near a coupling that holds two panels a known way round, a
//! crossing of the two is pushed towards that order.
//!
//! The contour push moves the panels along the gradient of the contour
//! length under a relative translation. Where one panel passes through
//! the other's whole width (a woven crossing where Stage III leaves the
//! strips inclined to each other by more than the offset can clear over a
//! half-width), the contour runs from boundary to boundary and its length
//! does not change under small relative translations: the pushes sum to zero
//! over each panel and only dent it locally, against the membrane stiffness.
//! Near a coupling the design says which panel lies on which side (a
//! stacked or vertical coupling holds p_a − p_b = v, v pointing from the
//! under panel to the over panel), so each crossing edge there has one
//! vertex on the wrong side of the crossed triangle: it is pushed along the
//! triangle's normal towards its side, and the triangle the other way
//! (split by the crossing's barycentric weights, so the pushes of one
//! crossing sum to zero). Like the contour push it is history-free and goes
//! through the same per-vertex saturation.

use super::Crossing;
use crate::coupling::{Coupling, CouplingKind, Point};
use crate::mesh::{PanelInfo, V3};

/// A coupling between two panels that fixes which one lies on which side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrderSite {
    /// Panels of the points `a` and `b`.
    pub panels: [usize; 2],
    pub a: Point,
    pub b: Point,
    /// p_a − p_b the coupling holds: from panel b's side to panel a's.
    pub vector: V3,
    /// Crossings within this distance of the coupling are pushed (m).
    pub radius: f64,
}

/// The order sites of `couplings`: the fixed-vector ones (stacked,
/// vertical) between two strip panels, with the larger of the two widths as
/// their radius (a crossing further from the coupling than a width is not
/// the coupling's own). Distance (proximity) couplings fix no side, and
/// caller meshes have no width: neither gives a site.
pub fn order_sites(
    couplings: &[Coupling],
    vertex_panel: &[usize],
    panels: &[PanelInfo],
) -> Vec<OrderSite> {
    couplings
        .iter()
        .filter_map(|c| {
            let (CouplingKind::Vector(vector) | CouplingKind::Framed { vector, .. }) = c.kind
            else {
                return None;
            };
            let pa = vertex_panel[c.a.nearest()];
            let pb = vertex_panel[c.b.nearest()];
            let wa = panels[pa].strip.as_ref()?.width;
            let wb = panels[pb].strip.as_ref()?.width;
            (pa != pb).then_some(OrderSite {
                panels: [pa, pb],
                a: c.a,
                b: c.b,
                vector,
                radius: wa.max(wb),
            })
        })
        .collect()
}

/// The side (±1) of triangle normal `n` on which panel `edge_panel` must
/// lie near crossing point `at`, from the nearest site coupling it to
/// `tri_panel` within its radius; `None` if no site applies or the coupling
/// lies in the triangle's plane (it fixes no side there).
fn wanted_side(
    x: &[V3],
    sites: &[OrderSite],
    edge_panel: usize,
    tri_panel: usize,
    at: &V3,
    n: &V3,
) -> Option<f64> {
    let mut best: Option<(f64, V3)> = None;
    for s in sites {
        let from_tri = if s.panels == [edge_panel, tri_panel] {
            s.vector
        } else if s.panels == [tri_panel, edge_panel] {
            -s.vector
        } else {
            continue;
        };
        let mid = (s.a.at(x) + s.b.at(x)) * 0.5;
        let dist = (mid - at).norm();
        if dist <= s.radius && best.is_none_or(|(d, _)| dist < d) {
            best = Some((dist, from_tri));
        }
    }
    let (_, v) = best?;
    let along = v.dot(n);
    // An offset within a few degrees of the triangle's plane says nothing
    // about sides.
    (along.abs() > 0.05 * v.norm()).then(|| along.signum())
}

/// Adds the order push of crossing `c` to `push` (+ on the edge's wrong-side
/// vertex, − on the triangle's corners); returns whether a site applied.
pub fn add_order_push(
    x: &[V3],
    tris: &[[usize; 3]],
    tri_panel: &[usize],
    vertex_panel: &[usize],
    sites: &[OrderSite],
    c: &Crossing,
    push: &mut [V3],
) -> bool {
    let tri = tris[c.triangle];
    let n = (x[tri[1]] - x[tri[0]]).cross(&(x[tri[2]] - x[tri[0]]));
    let nn = n.norm();
    if nn <= 0.0 || !nn.is_finite() {
        return false;
    }
    let n = n / nn;
    let Some(side) = wanted_side(
        x,
        sites,
        vertex_panel[c.p],
        tri_panel[c.triangle],
        &c.hit.point,
        &n,
    ) else {
        return false;
    };
    // The edge crosses the triangle's plane: exactly one end is on the wrong side.
    let wrong = if (x[c.p] - x[tri[0]]).dot(&n) * side < 0.0 {
        c.p
    } else {
        c.q
    };
    let g = n * side;
    push[wrong] += g;
    for (v, w) in tri.iter().zip(c.hit.bary) {
        push[*v] -= g * w;
    }
    true
}
