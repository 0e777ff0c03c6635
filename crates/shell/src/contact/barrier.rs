//! Thickness-aware log-barrier contact energy of the static Newton solve
//! (IPC, Li et al. 2020, with the distance offset of their codimensional
//! variant): per vertex–triangle or edge–edge pair of different panels at
//! distance d,
//!
//!   E = κ b(d − ξ),  b(s) = −(s − d̂)² ln(s/d̂) for 0 < s < d̂, 0 for s ≥ d̂,
//!
//! +∞ for s ≤ 0. ξ is the pair's contact gap (t_a + t_b)/2 (faces touch at
//! d = ξ), so the energy is infinite where the faces would overlap and zero
//! once they are d̂ apart; b is C² at s = d̂ (b = b' = b'' = 0 there), so the
//! total energy stays smooth as pairs enter and leave the range.
//!
//! Derivatives, with the distance kernels' exact ∇d and ∇²d
//! ([`super::point_triangle`], [`super::edge_edge`]):
//!
//!   ∇E = κ b'(s) ∇d,   ∇²E = κ (b''(s) ∇d∇dᵀ + b'(s) ∇²d),
//!   b'(s)  = −2(s − d̂) ln(s/d̂) − (s − d̂)²/s,
//!   b''(s) = −2 ln(s/d̂) − 4(s − d̂)/s + (s − d̂)²/s².
//!
//! b'' > 0 and b' < 0 on (0, d̂), so the first part is positive
//! semi-definite and the second carries ∇²d's negative curvature (the
//! rotation of the contact normal). [`project_psd`] clamps an element
//! Hessian's negative eigenvalues to zero, as IPC does per contact, so a
//! Newton matrix assembled from projected elements stays positive
//! semi-definite where the elastic part is.
//!
//! **Edge–edge pairs are mollified** ([`super::mollifier`]): their energy
//! is m(c)·κ b(d − ξ), m fading the pair out as the edges turn parallel, so
//! that near-parallel pairs need no rule that leaves them out (which made
//! the energy jump at the rule's angle) and the 1/sin θ of ∇²d is cancelled.
//! Gradient and Hessian by the product rule ([`edge_pair_gradient`],
//! [`edge_pair_hessian`]); exactly parallel edges (m = 0) are held by the
//! vertex–face pairs, and every pair's distance stays above its offset by
//! the CCD step cap whatever m is, so the energy stays finite.
//!
//! Units: b is m², κ N/m, E J. The simulation takes κ = the repulsion
//! stiffness, the scale of the stiffness the faces already meet at contact.

use super::{edge_edge, mollifier, point_triangle};
use crate::vec3::P3;

/// b(s) with width d̂ (0 for s ≥ d̂, +∞ for s ≤ 0).
pub fn barrier(s: f64, dhat: f64) -> f64 {
    if s >= dhat {
        0.0
    } else if s > 0.0 {
        -(s - dhat).powi(2) * (s / dhat).ln()
    } else {
        f64::INFINITY
    }
}

/// (b, b', b'') at s ∈ (0, d̂); zeros for s ≥ d̂; `None` for s ≤ 0 (or NaN).
pub fn barrier_derivatives(s: f64, dhat: f64) -> Option<(f64, f64, f64)> {
    if s >= dhat {
        return Some((0.0, 0.0, 0.0));
    }
    if s.is_nan() || s <= 0.0 {
        return None;
    }
    let l = (s / dhat).ln();
    let r = s - dhat;
    Some((
        -r * r * l,
        -2.0 * r * l - r * r / s,
        -2.0 * l - 4.0 * r / s + r * r / (s * s),
    ))
}

/// Which distance a pair has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PairKind {
    /// (p, a, b, c): a vertex and a triangle.
    PointTriangle,
    /// (a₀, a₁, b₀, b₁): two edges.
    EdgeEdge,
}

impl PairKind {
    fn gradient(self, x: &[P3; 4]) -> Option<(f64, [P3; 4])> {
        match self {
            PairKind::PointTriangle => point_triangle::distance_gradient(x),
            PairKind::EdgeEdge => edge_edge::distance_gradient(x),
        }
    }

    fn hessian(self, x: &[P3; 4]) -> Option<[[f64; 12]; 12]> {
        match self {
            PairKind::PointTriangle => point_triangle::distance_hessian(x),
            PairKind::EdgeEdge => edge_edge::distance_hessian(x),
        }
    }

    /// The pair's distance.
    pub fn distance(self, x: &[P3; 4]) -> f64 {
        match self {
            PairKind::PointTriangle => {
                let (w, _) = point_triangle::closest_weights(x[0], x[1], x[2], x[3]);
                let q = point_triangle::weighted(w, x[1], x[2], x[3]);
                crate::vec3::norm(crate::vec3::sub(x[0], q))
            }
            PairKind::EdgeEdge => edge_edge::segment_distance(x),
        }
    }
}

/// Parameters of one pair's barrier: offset ξ (m), width d̂ (m), κ (N/m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BarrierParams {
    pub offset: f64,
    pub width: f64,
    pub stiffness: f64,
}

/// Energy of one pair (+∞ at or inside the offset).
pub fn pair_energy(kind: PairKind, x: &[P3; 4], p: &BarrierParams) -> f64 {
    let d = kind.distance(x);
    p.stiffness * barrier(d - p.offset, p.width)
}

/// Energy and gradient over the pair's four points; `None` where the energy
/// is infinite (d ≤ ξ) or d = 0; a zero gradient out of range.
pub fn pair_gradient(kind: PairKind, x: &[P3; 4], p: &BarrierParams) -> Option<(f64, [P3; 4])> {
    let (d, g) = kind.gradient(x)?;
    let (b, db, _) = barrier_derivatives(d - p.offset, p.width)?;
    let c = p.stiffness * db;
    Some((p.stiffness * b, g.map(|v| [c * v[0], c * v[1], c * v[2]])))
}

/// Exact Hessian κ(b''∇d∇dᵀ + b'∇²d) of one pair (12 × 12), `None` where
/// the energy is infinite, out of range (zero) or d = 0.
pub fn pair_hessian(kind: PairKind, x: &[P3; 4], p: &BarrierParams) -> Option<[[f64; 12]; 12]> {
    pair_derivatives(kind, x, p).map(|(_, _, h)| h)
}

/// Energy, gradient and Hessian of one pair ([`pair_hessian`]'s cases).
fn pair_derivatives(
    kind: PairKind,
    x: &[P3; 4],
    p: &BarrierParams,
) -> Option<(f64, [f64; 12], [[f64; 12]; 12])> {
    let (d, g) = kind.gradient(x)?;
    let (b, db, ddb) = barrier_derivatives(d - p.offset, p.width)?;
    if db == 0.0 && ddb == 0.0 {
        return None;
    }
    let mut h = kind.hessian(x)?;
    let flat = flat12(&g);
    for (i, row) in h.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = p.stiffness * (db * *v + ddb * flat[i] * flat[j]);
        }
    }
    let k = p.stiffness;
    Some((k * b, flat.map(|v| k * db * v), h))
}

/// Energy m·κb of a mollified edge pair with mollifier threshold `eps`
/// ([`super::mollifier`]); +∞ at or inside the offset whatever m is.
pub fn edge_pair_energy(x: &[P3; 4], p: &BarrierParams, eps: f64) -> f64 {
    let e = pair_energy(PairKind::EdgeEdge, x, p);
    if e == 0.0 || e.is_infinite() {
        return e;
    }
    mollifier::value(x, eps) * e
}

/// Energy and gradient m∇f + f∇m (f = κb) of a mollified edge pair; `None`
/// where the energy is infinite or d = 0.
pub fn edge_pair_gradient(x: &[P3; 4], p: &BarrierParams, eps: f64) -> Option<(f64, [P3; 4])> {
    let (f, g) = pair_gradient(PairKind::EdgeEdge, x, p)?;
    if f == 0.0 {
        return Some((0.0, g)); // out of range: g is zero too
    }
    let (m, gm) = mollifier::gradient(x, eps);
    let gf = flat12(&g);
    let out = mollifier::product_gradient(m, &gm, f, &gf);
    Some((
        m * f,
        std::array::from_fn(|v| [out[3 * v], out[3 * v + 1], out[3 * v + 2]]),
    ))
}

/// Exact Hessian m∇²f + ∇m∇fᵀ + ∇f∇mᵀ + f∇²m (f = κb) of a mollified edge
/// pair (12 × 12); `None` where the energy is infinite, out of range (zero)
/// or d = 0.
pub fn edge_pair_hessian(x: &[P3; 4], p: &BarrierParams, eps: f64) -> Option<[[f64; 12]; 12]> {
    let (f, g, mut h) = pair_derivatives(PairKind::EdgeEdge, x, p)?;
    let (m, gm, hm) = mollifier::hessian(x, eps);
    mollifier::product((m, &gm, &hm), f, &g, &mut h);
    Some(h)
}

#[inline]
fn flat12(g: &[P3; 4]) -> [f64; 12] {
    std::array::from_fn(|i| g[i / 3][i % 3])
}

pub use crate::hessian::project_psd;

/// The barrier over a mesh: vertex–triangle pairs from the caller's
/// candidates (the proximity pairs of the broad phase, which hold every
/// pair of different panels within the repulsion range ≥ ξ + d̂) and a
/// fixed list of edge pairs.
///
/// **Starts with faces overlapping.** A pair that is set up closer than its
/// gap would start at an infinite energy. Such a pair gets the offset
/// ξ = d₀ − d̂ instead (its barrier starts out of range, zero), and
/// [`Barrier::ratchet`] raises it after each accepted Newton step to
/// min(gap, d − d̂): the faces can open, never close again, and the pair
/// is back at ξ = gap once they are d̂ apart. The repulsion does the
/// opening.
#[derive(Debug, Clone, Default)]
pub struct Barrier {
    stiffness: f64,
    panels: usize,
    /// Gap (t_a + t_b)/2 and width d̂ per panel pair, row-major.
    gap: Vec<f64>,
    width: Vec<f64>,
    vertex_panel: Vec<usize>,
    tri_panel: Vec<usize>,
    tris: Vec<[usize; 3]>,
    /// Offsets below the gap of vertex–triangle pairs that started too close.
    lowered: std::collections::HashMap<(usize, usize), f64>,
    /// Edge pairs (a₀, a₁, b₀, b₁) with their parameters.
    edges: Vec<([usize; 4], BarrierParams)>,
    /// Mollifier threshold ε of each edge pair (from its rest lengths).
    edge_eps: Vec<f64>,
    /// Gap of each edge pair (its offset once the faces are apart).
    edge_gaps: Vec<f64>,
}

#[inline]
fn raw4(x: &[crate::mesh::V3], ids: &[usize; 4]) -> [P3; 4] {
    ids.map(|i| [x[i].x, x[i].y, x[i].z])
}

impl Barrier {
    /// A barrier of stiffness κ (N/m) for `tris` (panel ids `tri_panel`),
    /// panel thicknesses `thickness` (m) and width d̂ = `width` × the gap of
    /// each panel pair.
    pub fn new(
        vertex_count: usize,
        tris: &[[usize; 3]],
        tri_panel: &[usize],
        thickness: &[f64],
        stiffness: f64,
        width: f64,
    ) -> Self {
        let panels = thickness.len();
        let mut gap = vec![0.0; panels * panels];
        let mut w = vec![0.0; panels * panels];
        for a in 0..panels {
            for b in 0..panels {
                let g = 0.5 * (thickness[a] + thickness[b]);
                gap[a * panels + b] = g;
                w[a * panels + b] = width * g;
            }
        }
        let mut vertex_panel = vec![usize::MAX; vertex_count];
        for (t, tri) in tris.iter().enumerate() {
            for &v in tri {
                vertex_panel[v] = tri_panel[t];
            }
        }
        Barrier {
            stiffness,
            panels,
            gap,
            width: w,
            vertex_panel,
            tri_panel: tri_panel.to_vec(),
            tris: tris.to_vec(),
            ..Default::default()
        }
    }

    /// κ (N/m).
    pub fn stiffness(&self) -> f64 {
        self.stiffness
    }

    /// Largest ξ + d̂ of any panel pair (m): the range the candidates need.
    pub fn max_range(&self) -> f64 {
        self.gap
            .iter()
            .zip(&self.width)
            .map(|(g, w)| g + w)
            .fold(0.0, f64::max)
    }

    #[inline]
    fn panel_pair(&self, v: usize, t: usize) -> usize {
        self.vertex_panel[v] * self.panels + self.tri_panel[t]
    }

    /// The four points of a vertex–triangle pair.
    #[inline]
    pub fn pt_ids(&self, (v, t): (usize, usize)) -> [usize; 4] {
        let tri = self.tris[t];
        [v, tri[0], tri[1], tri[2]]
    }

    /// Parameters of vertex–triangle pair (v, t).
    #[inline]
    pub fn pt_params(&self, v: usize, t: usize) -> BarrierParams {
        let k = self.panel_pair(v, t);
        let offset = if self.lowered.is_empty() {
            self.gap[k]
        } else {
            self.lowered.get(&(v, t)).copied().unwrap_or(self.gap[k])
        };
        BarrierParams {
            offset,
            width: self.width[k],
            stiffness: self.stiffness,
        }
    }

    /// The edge pairs (a₀, a₁, b₀, b₁) and their parameters.
    pub fn edge_pairs(&self) -> &[([usize; 4], BarrierParams)] {
        &self.edges
    }

    /// The gap of each edge pair (its offset once the faces are apart), in
    /// [`Barrier::edge_pairs`]' order.
    pub fn edge_gaps(&self) -> &[f64] {
        &self.edge_gaps
    }

    /// The thickness of each panel (the gap of a panel with itself).
    pub fn panel_thickness(&self) -> Vec<f64> {
        (0..self.panels)
            .map(|a| self.gap[a * self.panels + a])
            .collect()
    }

    /// The mollifier threshold ε of each edge pair, in [`Barrier::edge_pairs`]'
    /// order ([`mollifier::threshold`] of the rest positions).
    pub fn edge_thresholds(&self) -> &[f64] {
        &self.edge_eps
    }

    /// Sets the edge pairs (their four vertices and gap), lowering the
    /// offset of those closer than their gap at `x` (type docs); each
    /// pair's mollifier threshold comes from the `rest` positions.
    pub fn set_edges(
        &mut self,
        x: &[crate::mesh::V3],
        rest: &[crate::mesh::V3],
        pairs: &[([usize; 4], f64)],
    ) {
        self.edge_gaps = pairs.iter().map(|p| p.1).collect();
        self.edge_eps = pairs
            .iter()
            .map(|(ids, _)| mollifier::threshold(&raw4(rest, ids)))
            .collect();
        self.edges = pairs
            .iter()
            .map(|&(ids, gap)| {
                let width = self.width_for_gap(gap);
                let d = PairKind::EdgeEdge.distance(&raw4(x, &ids));
                // lowered only if closer than the gap, as the vertex–face pairs
                let offset = if d < gap + width * 1e-3 {
                    gap.min(d - width)
                } else {
                    gap
                };
                let p = BarrierParams {
                    offset,
                    width,
                    stiffness: self.stiffness,
                };
                (ids, p)
            })
            .collect();
    }

    /// Replaces the edge pairs by `pairs` (as [`Barrier::set_edges`]), keeping
    /// the offset of each pair already held (a lowered one stays lowered):
    /// the list follows the panels as they move. Returns how many pairs are
    /// new.
    pub fn update_edges(
        &mut self,
        x: &[crate::mesh::V3],
        rest: &[crate::mesh::V3],
        pairs: &[([usize; 4], f64)],
    ) -> usize {
        let held: std::collections::HashMap<[usize; 4], f64> =
            self.edges.iter().map(|(ids, p)| (*ids, p.offset)).collect();
        self.set_edges(x, rest, pairs);
        let mut added = 0;
        for (ids, p) in self.edges.iter_mut() {
            match held.get(ids) {
                Some(&offset) => p.offset = offset,
                None => added += 1,
            }
        }
        added
    }

    fn width_for_gap(&self, gap: f64) -> f64 {
        // d̂ is proportional to the gap (same factor for every panel pair)
        let k = (0..self.gap.len()).find(|&k| self.gap[k] > 0.0);
        k.map_or(0.0, |k| self.width[k] / self.gap[k] * gap)
    }

    /// Lowers the offset of the vertex–triangle pairs among `pairs` closer
    /// than their gap at `x` (type docs); replaces earlier lowerings.
    pub fn lower_overlapping(&mut self, x: &[crate::mesh::V3], pairs: &[(usize, usize)]) {
        self.lowered.clear();
        for &(v, t) in pairs {
            let k = self.panel_pair(v, t);
            let d = PairKind::PointTriangle.distance(&raw4(x, &self.pt_ids((v, t))));
            if d < self.gap[k] + self.width[k] * 1e-3 {
                self.lowered
                    .insert((v, t), (d - self.width[k]).min(self.gap[k]));
            }
        }
    }

    /// Raises each lowered offset to min(gap, d − d̂) at `x` (never lower);
    /// returns how many pairs are still below their gap.
    pub fn ratchet(&mut self, x: &[crate::mesh::V3]) -> usize {
        let mut done = Vec::new();
        for (&(v, t), xi) in self.lowered.iter_mut() {
            let tri = self.tris[t];
            let ids = [v, tri[0], tri[1], tri[2]];
            let kp = self.vertex_panel[v] * self.panels + self.tri_panel[t];
            let d = PairKind::PointTriangle.distance(&raw4(x, &ids));
            *xi = xi.max((d - self.width[kp]).min(self.gap[kp]));
            if *xi >= self.gap[kp] {
                done.push((v, t));
            }
        }
        for p in done {
            self.lowered.remove(&p);
        }
        let mut below = self.lowered.len();
        for ((ids, p), &gap) in self.edges.iter_mut().zip(&self.edge_gaps) {
            if p.offset < gap {
                let d = PairKind::EdgeEdge.distance(&raw4(x, ids));
                p.offset = p.offset.max((d - p.width).min(gap));
                below += usize::from(p.offset < gap);
            }
        }
        below
    }

    /// Energy over the vertex–triangle pairs `pairs` and the edge pairs
    /// (+∞ if a pair is at or inside its offset).
    pub fn energy(&self, x: &[crate::mesh::V3], pairs: &[(usize, usize)]) -> f64 {
        let mut e = 0.0;
        for &(v, t) in pairs {
            e += pair_energy(
                PairKind::PointTriangle,
                &raw4(x, &self.pt_ids((v, t))),
                &self.pt_params(v, t),
            );
        }
        for ((ids, p), &eps) in self.edges.iter().zip(&self.edge_eps) {
            e += edge_pair_energy(&raw4(x, ids), p, eps);
        }
        e
    }

    /// Adds ∇E to `grad`; returns E (+∞, adding nothing for that pair, if a
    /// pair is at or inside its offset).
    pub fn add_gradient(
        &self,
        x: &[crate::mesh::V3],
        pairs: &[(usize, usize)],
        grad: &mut [crate::mesh::V3],
    ) -> f64 {
        let mut e = 0.0;
        let mut add = |ids: [usize; 4], p: &BarrierParams, eps: Option<f64>| {
            let y = raw4(x, &ids);
            let g = match eps {
                None => pair_gradient(PairKind::PointTriangle, &y, p),
                Some(eps) => edge_pair_gradient(&y, p, eps),
            };
            match g {
                Some((ei, g)) => {
                    e += ei;
                    for (i, gi) in ids.iter().zip(g) {
                        grad[*i] += crate::mesh::V3::new(gi[0], gi[1], gi[2]);
                    }
                }
                None => {
                    e += match eps {
                        None => pair_energy(PairKind::PointTriangle, &y, p),
                        Some(eps) => edge_pair_energy(&y, p, eps),
                    }
                }
            }
        };
        for &(v, t) in pairs {
            add(self.pt_ids((v, t)), &self.pt_params(v, t), None);
        }
        for ((ids, p), &eps) in self.edges.iter().zip(&self.edge_eps) {
            add(*ids, p, Some(eps));
        }
        e
    }

    /// The active pairs (in range, finite) at `x`: kind, vertices, params
    /// and, for edge pairs, the mollifier threshold ε.
    pub fn active(
        &self,
        x: &[crate::mesh::V3],
        pairs: &[(usize, usize)],
    ) -> Vec<(PairKind, [usize; 4], BarrierParams, Option<f64>)> {
        let mut out = Vec::new();
        for &(v, t) in pairs {
            let ids = self.pt_ids((v, t));
            let p = self.pt_params(v, t);
            let d = PairKind::PointTriangle.distance(&raw4(x, &ids));
            if d < p.offset + p.width {
                out.push((PairKind::PointTriangle, ids, p, None));
            }
        }
        for ((ids, p), &eps) in self.edges.iter().zip(&self.edge_eps) {
            if PairKind::EdgeEdge.distance(&raw4(x, ids)) < p.offset + p.width {
                out.push((PairKind::EdgeEdge, *ids, *p, Some(eps)));
            }
        }
        out
    }

    /// Adds the Hessian of every active pair (projected to positive
    /// semi-definite with `project`) into `values` (layout `s`); returns
    /// how many active pairs were outside the structure (left out).
    pub fn add_hessian(
        &self,
        x: &[crate::mesh::V3],
        pairs: &[(usize, usize)],
        project: bool,
        s: &crate::hessian::HessianStructure,
        values: &mut [f64],
    ) -> usize {
        let mut dropped = 0;
        for (kind, ids, p, eps) in self.active(x, pairs) {
            let y = raw4(x, &ids);
            let h = match eps {
                None => pair_hessian(kind, &y, &p),
                Some(eps) => edge_pair_hessian(&y, &p, eps),
            };
            let Some(mut h) = h else {
                continue;
            };
            if project {
                project_psd(&mut h);
            }
            if !s.add_element(&ids, &h, 1.0, values) {
                dropped += 1;
            }
        }
        dropped
    }

    /// The contact gap (t_a + t_b)/2 of an edge pair (a₀, a₁, b₀, b₁) of
    /// different panels: what the CCD keeps for a pair not in the list.
    #[inline]
    pub fn ee_gap(&self, ids: &[usize; 4]) -> f64 {
        self.gap[self.vertex_panel[ids[0]] * self.panels + self.vertex_panel[ids[2]]]
    }

    /// Smallest distance the CCD must keep for vertex–triangle pair (v, t).
    #[inline]
    pub fn pt_min_distance(&self, v: usize, t: usize) -> f64 {
        self.pt_params(v, t).offset
    }
}
