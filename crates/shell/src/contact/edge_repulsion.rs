//! Thickness-aware edge–edge repulsion over a fixed list of edge pairs:
//! E = ½ k Σ (δ − d)² over the pairs with d < δ, d the segment distance
//! ([`super::edge_edge`]), δ = (t_a + t_b)/2 + margin as the vertex–face
//! repulsion's.
//!
//! Why: the static solve's edge–edge constraints ([`super::edge_pairs`])
//! stop Newton steps at the faces, but its polish and its at-rest check are
//! on the potential, and two strips resting edge on edge (the X-crossing)
//! are only in equilibrium if the potential carries a force there. The
//! vertex–face repulsion does not (no vertex need be near the crossing
//! point), so this term does, for the same pairs the constraints hold.
//! It is a static-solve term: the Newmark steps do not use it (their mass
//! scaling does not bound it), and the list is set per solve
//! (`Simulation::set_edge_repulsion`).
//!
//! Mollified as the edge–edge barrier is ([`super::mollifier`]): per pair
//! E = m(c)·½k(δ − d)², with the product rule for gradient and Hessian, so
//! that the near-parallel pairs, now in the list, are faded out smoothly
//! (the vertex–face repulsion holds those) instead of left out by a rule.
//!
//! Gradient m∇f + f∇m with ∇f = −k(δ − d)∇d; Hessian m∇²f + ∇m∇fᵀ +
//! ∇f∇mᵀ + f∇²m with ∇²f = k∇d∇dᵀ − k(δ − d)∇²d, the second part of ∇²f
//! only on request, as for the vertex–face repulsion.

use super::edge_edge::{distance_gradient, distance_hessian};
use super::mollifier;
use crate::hessian::HessianStructure;
use crate::mesh::V3;
use crate::vec3::P3;

/// One pair: the two edges' ends (a₀, a₁, b₀, b₁) and δ (m).
pub type EdgeRepulsionPair = ([usize; 4], f64);

/// Edge–edge repulsion of stiffness k over a fixed pair list.
#[derive(Debug, Clone, Default)]
pub struct EdgeRepulsion {
    k: f64,
    pairs: Vec<EdgeRepulsionPair>,
    /// Mollifier threshold ε per pair (rest lengths).
    eps: Vec<f64>,
}

#[inline]
fn raw(x: &[V3], ids: &[usize; 4]) -> [P3; 4] {
    ids.map(|i| [x[i].x, x[i].y, x[i].z])
}

#[inline]
fn flat(g: &[P3; 4]) -> [f64; 12] {
    std::array::from_fn(|i| g[i / 3][i % 3])
}

impl EdgeRepulsion {
    /// Stiffness `k` (N/m) over `pairs`, mollifier thresholds from the
    /// `rest` positions.
    pub fn new(k: f64, pairs: Vec<EdgeRepulsionPair>, rest: &[V3]) -> Self {
        let eps = pairs
            .iter()
            .map(|(ids, _)| mollifier::threshold(&raw(rest, ids)))
            .collect();
        EdgeRepulsion { k, pairs, eps }
    }

    /// The pairs.
    pub fn pairs(&self) -> &[EdgeRepulsionPair] {
        &self.pairs
    }

    /// Energy at `x` (J).
    pub fn energy(&self, x: &[V3]) -> f64 {
        self.pairs
            .iter()
            .zip(&self.eps)
            .map(|((ids, delta), &eps)| {
                let y = raw(x, ids);
                let d = super::edge_edge::segment_distance(&y);
                if d < *delta {
                    mollifier::value(&y, eps) * 0.5 * self.k * (delta - d).powi(2)
                } else {
                    0.0
                }
            })
            .sum()
    }

    /// Adds ∂E/∂x to `grad`; returns E.
    pub fn add_gradient(&self, x: &[V3], grad: &mut [V3]) -> f64 {
        let mut e = 0.0;
        for ((ids, delta), &eps) in self.pairs.iter().zip(&self.eps) {
            let y = raw(x, ids);
            let Some((d, g)) = distance_gradient(&y) else {
                continue;
            };
            if d >= *delta {
                continue;
            }
            let f = 0.5 * self.k * (delta - d).powi(2);
            let gf = flat(&g).map(|v| -self.k * (delta - d) * v);
            let (m, gm) = mollifier::gradient(&y, eps);
            e += m * f;
            let g = mollifier::product_gradient(m, &gm, f, &gf);
            for (v, i) in ids.iter().enumerate() {
                grad[*i] += V3::new(g[3 * v], g[3 * v + 1], g[3 * v + 2]);
            }
        }
        e
    }

    /// Adds the Hessian of every active pair (layout `s`) to `values`, with
    /// the −k(δ − d)∇²d part if `curvature`; returns how many active pairs
    /// were outside the structure (left out).
    pub fn add_hessian(
        &self,
        x: &[P3],
        curvature: bool,
        s: &HessianStructure,
        values: &mut [f64],
    ) -> usize {
        let mut dropped = 0;
        for ((ids, delta), &eps) in self.pairs.iter().zip(&self.eps) {
            let y = ids.map(|i| x[i]);
            let Some((d, g)) = distance_gradient(&y) else {
                continue;
            };
            if d >= *delta {
                continue;
            }
            let g = flat(&g);
            let mut h = [[0.0; 12]; 12];
            for (i, row) in h.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v = self.k * g[i] * g[j];
                }
            }
            if curvature {
                if let Some(c) = distance_hessian(&y) {
                    for (row, crow) in h.iter_mut().zip(c) {
                        for (v, cv) in row.iter_mut().zip(crow) {
                            *v -= self.k * (delta - d) * cv;
                        }
                    }
                }
            }
            let (m, gm, hm) = mollifier::hessian(&y, eps);
            if m < 1.0 {
                let f = 0.5 * self.k * (delta - d).powi(2);
                let gf = g.map(|v| -self.k * (delta - d) * v);
                mollifier::product((m, &gm, &hm), f, &gf, &mut h);
            }
            if !s.add_element(ids, &h, 1.0, values) {
                dropped += 1;
            }
        }
        dropped
    }
}
