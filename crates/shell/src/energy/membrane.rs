//! In-plane response: constant-strain St-Venant–Kirchhoff membrane.
//!
//! Per triangle, with rest edge matrix Dₘ (2×2, in the triangle's own rest
//! plane) and current edge matrix Dₛ = [x₁−x₀, x₂−x₀] (3×2):
//!   F = Dₛ Dₘ⁻¹, E = ½(FᵀF − I),
//!   W = μ tr(E²) + ½ λ (tr E)²,   Ψ = t Ā W,
//! with the plane-stress λ = Eν/(1−ν²) and μ = E/(2(1+ν)). Multiplying by
//! the thickness turns the stress (Pa) into a membrane force (N/m), so small
//! strains give the plate's membrane stiffness E t/(1−ν²). StVK is
//! frame-invariant (large rotations cost nothing), which the pseudo-dynamic
//! relaxation of strongly bent panels needs.
//! Gradient: ∂Ψ/∂Dₛ = t Ā F S Dₘ⁻ᵀ, S = λ tr(E) I + 2μ E.

use super::EnergyTerm;
use crate::error::ShellError;
use crate::material::Material;
use crate::mesh::V3;
use crate::vec3::{add, axpy, dot, lin2, sub, P3};

/// StVK membrane of all triangles.
#[derive(Debug, Clone)]
pub struct MembraneEnergy {
    tris: Vec<[usize; 3]>,
    /// Dₘ⁻¹ row-major [i00, i01, i10, i11].
    dm_inv: Vec<[f64; 4]>,
    /// t·Ā (m³).
    vol: Vec<f64>,
    lambda: Vec<f64>,
    mu: Vec<f64>,
}

/// Dₘ⁻¹ (row-major) and the area of a rest triangle; `None` if degenerate.
pub(crate) fn rest_frame(x0: &V3, x1: &V3, x2: &V3) -> Option<([f64; 4], f64)> {
    let e1 = x1 - x0;
    let e2 = x2 - x0;
    let l1 = e1.norm();
    let cross = e1.cross(&e2).norm();
    let area = 0.5 * cross;
    let scale = e1.norm_squared().max(e2.norm_squared());
    if !(l1 > 0.0 && area.is_finite() && cross > 1e-12 * scale) {
        return None;
    }
    // Dₘ = [[l1, e1·e2/l1], [0, |e1×e2|/l1]] (upper triangular).
    let (a, b, d) = (l1, e1.dot(&e2) / l1, cross / l1);
    Some(([1.0 / a, -b / (a * d), 0.0, 1.0 / d], area))
}

/// Green strain (E00, E01, E11) and the columns of F.
#[inline(always)]
fn strain(x: &[P3], tri: &[usize; 3], inv: &[f64; 4]) -> (P3, P3, f64, f64, f64) {
    let x0 = x[tri[0]];
    let e1 = sub(x[tri[1]], x0);
    let e2 = sub(x[tri[2]], x0);
    let f0 = lin2(e1, inv[0], e2, inv[2]);
    let f1 = lin2(e1, inv[1], e2, inv[3]);
    let e00 = 0.5 * (dot(f0, f0) - 1.0);
    let e01 = 0.5 * dot(f0, f1);
    let e11 = 0.5 * (dot(f1, f1) - 1.0);
    (f0, f1, e00, e01, e11)
}

impl MembraneEnergy {
    /// Rest data from the rest positions.
    pub fn new(rest: &[V3], tris: &[[usize; 3]], mat: &[Material]) -> Result<Self, ShellError> {
        let mut dm_inv = Vec::with_capacity(tris.len());
        let mut vol = Vec::with_capacity(tris.len());
        for (t, tri) in tris.iter().enumerate() {
            let (inv, area) = rest_frame(&rest[tri[0]], &rest[tri[1]], &rest[tri[2]])
                .ok_or(ShellError::DegenerateTriangle { triangle: t })?;
            dm_inv.push(inv);
            vol.push(area * mat[t].thickness);
        }
        Ok(MembraneEnergy {
            tris: tris.to_vec(),
            dm_inv,
            vol,
            lambda: mat.iter().map(Material::lame_lambda).collect(),
            mu: mat.iter().map(Material::lame_mu).collect(),
        })
    }
}

impl EnergyTerm for MembraneEnergy {
    fn name(&self) -> &'static str {
        "membrane"
    }

    fn energy_raw(&self, x: &[P3]) -> f64 {
        let mut total = 0.0;
        for t in 0..self.tris.len() {
            let (_, _, e00, e01, e11) = strain(x, &self.tris[t], &self.dm_inv[t]);
            let tr = e00 + e11;
            let ee = e00 * e00 + 2.0 * e01 * e01 + e11 * e11;
            total += self.vol[t] * (self.mu[t] * ee + 0.5 * self.lambda[t] * tr * tr);
        }
        total
    }

    fn add_gradient_raw(&self, x: &[P3], grad: &mut [P3]) -> f64 {
        let mut total = 0.0;
        for t in 0..self.tris.len() {
            let inv = &self.dm_inv[t];
            let tri = &self.tris[t];
            let (f0, f1, e00, e01, e11) = strain(x, tri, inv);
            let (lam, mu, vol) = (self.lambda[t], self.mu[t], self.vol[t]);
            let tr = e00 + e11;
            let ee = e00 * e00 + 2.0 * e01 * e01 + e11 * e11;
            total += vol * (mu * ee + 0.5 * lam * tr * tr);
            // S = 2μE + λ tr(E) I, P = F S, H = tĀ P Dₘ⁻ᵀ.
            let s00 = 2.0 * mu * e00 + lam * tr;
            let s01 = 2.0 * mu * e01;
            let s11 = 2.0 * mu * e11 + lam * tr;
            let p0 = lin2(f0, s00, f1, s01);
            let p1 = lin2(f0, s01, f1, s11);
            let g1 = lin2(p0, inv[0] * vol, p1, inv[1] * vol);
            let g2 = lin2(p0, inv[2] * vol, p1, inv[3] * vol);
            axpy(&mut grad[tri[1]], g1, 1.0);
            axpy(&mut grad[tri[2]], g2, 1.0);
            axpy(&mut grad[tri[0]], add(g1, g2), -1.0);
        }
        total
    }

    fn add_stiffness_bound_raw(&self, x: &[P3], bound: &mut [f64]) {
        // At rest K_e = tĀ Bᵀ C B with nodal gradients g_a = rows of Dₘ⁻¹
        // (g₀ = −g₁ − g₂); its trace tĀ (λ+3μ) Σ|g_a|² bounds λ_max.
        // Stretch adds the geometric stiffness tĀ |S| Σ|g_a|², counted with
        // the current strain.
        for t in 0..self.tris.len() {
            let inv = &self.dm_inv[t];
            let g1 = inv[0] * inv[0] + inv[1] * inv[1];
            let g2 = inv[2] * inv[2] + inv[3] * inv[3];
            let g0 = (inv[0] + inv[2]).powi(2) + (inv[1] + inv[3]).powi(2);
            let (_, _, e00, e01, e11) = strain(x, &self.tris[t], inv);
            let (lam, mu) = (self.lambda[t], self.mu[t]);
            let tr = e00 + e11;
            let s00 = 2.0 * mu * e00 + lam * tr;
            let s11 = 2.0 * mu * e11 + lam * tr;
            let s01 = 2.0 * mu * e01;
            let s = (s00 * s00 + 2.0 * s01 * s01 + s11 * s11).sqrt();
            let k = self.vol[t] * (lam + 3.0 * mu + s) * (g0 + g1 + g2);
            for &v in &self.tris[t] {
                bound[v] += k;
            }
        }
    }
}
