//! Edge-length (membrane stretch) term of Grinspun et al. 2003:
//!   E_L = k_L Σₑ (1 − |e|/|ē|)² |ē| = k_L Σₑ (|e| − |ē|)²/|ē|.
//! k_L has units of N. It is a membrane of its own: with the StVK membrane
//! on it double counts, so the default coefficient is 0; used alone,
//! k_L = (√3/4) E t h reproduces E t on an equilateral mesh of edge h
//! ([`crate::Material::lattice_edge_coefficient`]).

use super::EnergyTerm;
use crate::error::ShellError;
use crate::hessian::HessianStructure;
use crate::mesh::V3;
use crate::real::{element_hessian, Real};
use crate::vec3::{norm, scale, sub, P3};

/// E and ∂E/∂(x₀, x₁) of one edge spring; `None` at zero length.
#[inline(always)]
fn edge_gradient<S: Real>(x: &[[S; 3]; 2], l0: f64, k: f64) -> (S, Option<[[S; 3]; 2]>) {
    let v = sub(x[1], x[0]);
    let l = norm(v);
    let d = l - l0;
    let e = d * d * (k / l0);
    if l.val() <= 0.0 {
        return (e, None);
    }
    let g = scale(v, d * (2.0 * k / l0) / l);
    (e, Some([scale(g, S::cst(-1.0)), g]))
}

/// Edge-length springs of all edges.
#[derive(Debug, Clone)]
pub struct EdgeLengthEnergy {
    edges: Vec<[usize; 2]>,
    rest: Vec<f64>,
    k: f64,
}

impl EdgeLengthEnergy {
    /// Rest lengths from the rest positions; `k` = k_L (N).
    pub fn new(rest: &[V3], edges: &[[usize; 2]], k: f64) -> Result<Self, ShellError> {
        let mut lengths = Vec::with_capacity(edges.len());
        for e in edges {
            let l = (rest[e[1]] - rest[e[0]]).norm();
            if !(l.is_finite() && l > 0.0) {
                return Err(ShellError::InvalidInput(format!(
                    "edge ({}, {}) has zero rest length",
                    e[0], e[1]
                )));
            }
            lengths.push(l);
        }
        Ok(EdgeLengthEnergy {
            edges: edges.to_vec(),
            rest: lengths,
            k,
        })
    }
}

impl EnergyTerm for EdgeLengthEnergy {
    fn name(&self) -> &'static str {
        "length"
    }

    fn energy_raw(&self, x: &[P3]) -> f64 {
        self.edges
            .iter()
            .zip(&self.rest)
            .map(|(e, &l0)| {
                let d = norm(sub(x[e[1]], x[e[0]])) - l0;
                self.k * d * d / l0
            })
            .sum()
    }

    fn add_gradient_raw(&self, x: &[P3], grad: &mut [P3]) -> f64 {
        let mut total = 0.0;
        for (e, &l0) in self.edges.iter().zip(&self.rest) {
            let (en, g) = edge_gradient(&[x[e[0]], x[e[1]]], l0, self.k);
            total += en;
            if let Some(g) = g {
                for (j, gj) in e.iter().zip(g) {
                    crate::vec3::axpy(&mut grad[*j], gj, 1.0);
                }
            }
        }
        total
    }

    fn stencils(&self, f: &mut dyn FnMut(&[usize])) {
        self.edges.iter().for_each(|e| f(e));
    }

    fn add_hessian_from(&self, x: &[P3], s: &HessianStructure, first: usize, values: &mut [f64]) {
        for (i, (e, &l0)) in self.edges.iter().zip(&self.rest).enumerate() {
            let h =
                element_hessian::<2, 6>(&[x[e[0]], x[e[1]]], |y| edge_gradient(y, l0, self.k).1);
            if let Some(h) = h {
                s.add_element_at(first + i, e, &h, 1.0, values);
            }
        }
    }

    fn add_stiffness_bound_raw(&self, x: &[P3], bound: &mut [f64]) {
        // Hessian of k(l−l0)²/l0: 2k/l0 along ê, 2k(l−l0)/(l0 l) across;
        // the pair block doubles it.
        for (e, &l0) in self.edges.iter().zip(&self.rest) {
            let l = norm(sub(x[e[1]], x[e[0]]));
            let across = if l > 0.0 { ((l - l0) / l).abs() } else { 0.0 };
            let k = 4.0 * self.k / l0 * (1.0 + across);
            bound[e[0]] += k;
            bound[e[1]] += k;
        }
    }
}
