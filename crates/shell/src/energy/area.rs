//! Area term of Grinspun et al. 2003:
//!   E_A = k_A Σₜ (1 − Aₜ/Āₜ)² Āₜ = k_A Σₜ (Aₜ − Āₜ)²/Āₜ.
//! k_A has units of N/m. Like the edge-length term it is a membrane by
//! itself and double counts on top of StVK (default 0). Used alone,
//! k_A = E t/(4(1−ν)) reproduces the plane-stress bulk modulus
//! ([`crate::Material::area_coefficient`]).

use super::EnergyTerm;
use crate::error::ShellError;
use crate::hessian::HessianStructure;
use crate::mesh::V3;
use crate::real::{element_hessian, Real};
use crate::vec3::{axpy, cross, norm, norm2, scale, sub, P3};

/// Area springs of all triangles.
#[derive(Debug, Clone)]
pub struct AreaEnergy {
    tris: Vec<[usize; 3]>,
    rest: Vec<f64>,
    k: f64,
}

#[inline(always)]
fn area_normal<S: Real>(x0: [S; 3], x1: [S; 3], x2: [S; 3]) -> [S; 3] {
    cross(sub(x1, x0), sub(x2, x0))
}

/// E and ∂E/∂(x₀, x₁, x₂) of one triangle; no gradient when degenerate.
#[inline(always)]
fn triangle_gradient<S: Real>(x: &[[S; 3]; 3], a0: f64, k: f64) -> (S, Option<[[S; 3]; 3]>) {
    let n = area_normal(x[0], x[1], x[2]);
    let nn = norm(n);
    let d = nn * 0.5 - a0;
    let e = d * d * (k / a0);
    if nn.val() <= 0.0 {
        return (e, None);
    }
    // dA/dx_a = ½ n̂ × (opposite edge, counter-clockwise).
    let c = d * (k / a0) / nn; // 2k d/a0 · ½ · 1/|n|
    let g = [
        scale(cross(n, sub(x[2], x[1])), c),
        scale(cross(n, sub(x[0], x[2])), c),
        scale(cross(n, sub(x[1], x[0])), c),
    ];
    (e, Some(g))
}

impl AreaEnergy {
    /// Rest areas from the rest positions; `k` = k_A (N/m).
    pub fn new(rest: &[V3], tris: &[[usize; 3]], k: f64) -> Result<Self, ShellError> {
        let mut areas = Vec::with_capacity(tris.len());
        for (t, tri) in tris.iter().enumerate() {
            let a = 0.5
                * (rest[tri[1]] - rest[tri[0]])
                    .cross(&(rest[tri[2]] - rest[tri[0]]))
                    .norm();
            if !(a.is_finite() && a > 0.0) {
                return Err(ShellError::DegenerateTriangle { triangle: t });
            }
            areas.push(a);
        }
        Ok(AreaEnergy {
            tris: tris.to_vec(),
            rest: areas,
            k,
        })
    }
}

impl EnergyTerm for AreaEnergy {
    fn name(&self) -> &'static str {
        "area"
    }

    fn energy_raw(&self, x: &[P3]) -> f64 {
        self.tris
            .iter()
            .zip(&self.rest)
            .map(|(t, &a0)| {
                let d = 0.5 * norm(area_normal(x[t[0]], x[t[1]], x[t[2]])) - a0;
                self.k * d * d / a0
            })
            .sum()
    }

    fn add_gradient_raw(&self, x: &[P3], grad: &mut [P3]) -> f64 {
        let mut total = 0.0;
        for (t, &a0) in self.tris.iter().zip(&self.rest) {
            let (e, g) = triangle_gradient(&[x[t[0]], x[t[1]], x[t[2]]], a0, self.k);
            total += e;
            if let Some(g) = g {
                for (j, gj) in t.iter().zip(g) {
                    axpy(&mut grad[*j], gj, 1.0);
                }
            }
        }
        total
    }

    fn stencils(&self, f: &mut dyn FnMut(&[usize])) {
        self.tris.iter().for_each(|t| f(t));
    }

    fn add_hessian_from(&self, x: &[P3], s: &HessianStructure, first: usize, values: &mut [f64]) {
        for (i, (t, &a0)) in self.tris.iter().zip(&self.rest).enumerate() {
            let h = element_hessian::<3, 9>(&[x[t[0]], x[t[1]], x[t[2]]], |y| {
                triangle_gradient(y, a0, self.k).1
            });
            if let Some(h) = h {
                s.add_element_at(first + i, t, &h, 1.0, values);
            }
        }
    }

    fn add_stiffness_bound_raw(&self, x: &[P3], bound: &mut [f64]) {
        // 2k/Ā ∇A∇Aᵀ with |∇A|² = ¼ Σ l_a², plus (A−Ā) ∇²A, |∇²A| ≤ 1.
        for (t, &a0) in self.tris.iter().zip(&self.rest) {
            let (x0, x1, x2) = (x[t[0]], x[t[1]], x[t[2]]);
            let l2 = norm2(sub(x1, x0)) + norm2(sub(x2, x1)) + norm2(sub(x0, x2));
            let a = 0.5 * norm(area_normal(x0, x1, x2));
            let k = 2.0 * self.k / a0 * (0.25 * l2 + (a - a0).abs());
            for &v in t {
                bound[v] += k;
            }
        }
    }
}
