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
use nalgebra::{Matrix2, Matrix3x2};

/// StVK membrane of all triangles.
#[derive(Debug, Clone)]
pub struct MembraneEnergy {
    tris: Vec<[usize; 3]>,
    dm_inv: Vec<Matrix2<f64>>,
    /// t·Ā (m³).
    vol: Vec<f64>,
    lambda: Vec<f64>,
    mu: Vec<f64>,
}

/// 2-D rest edge matrix of a triangle in its own plane; `None` if degenerate.
pub(crate) fn rest_frame(x0: &V3, x1: &V3, x2: &V3) -> Option<(Matrix2<f64>, f64)> {
    let e1 = x1 - x0;
    let e2 = x2 - x0;
    let l1 = e1.norm();
    let cross = e1.cross(&e2).norm();
    let area = 0.5 * cross;
    let scale = e1.norm_squared().max(e2.norm_squared());
    if !(l1 > 0.0 && area.is_finite() && cross > 1e-12 * scale) {
        return None;
    }
    let dm = Matrix2::new(l1, e1.dot(&e2) / l1, 0.0, cross / l1);
    dm.try_inverse().map(|inv| (inv, area))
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

    #[inline]
    fn deformation(&self, t: usize, x: &[V3]) -> Matrix3x2<f64> {
        let [a, b, c] = self.tris[t];
        let ds = Matrix3x2::from_columns(&[x[b] - x[a], x[c] - x[a]]);
        ds * self.dm_inv[t]
    }

    #[inline]
    fn strain(f: &Matrix3x2<f64>) -> Matrix2<f64> {
        (f.transpose() * f - Matrix2::identity()) * 0.5
    }
}

impl EnergyTerm for MembraneEnergy {
    fn name(&self) -> &'static str {
        "membrane"
    }

    fn energy(&self, x: &[V3]) -> f64 {
        (0..self.tris.len())
            .map(|t| {
                let e = Self::strain(&self.deformation(t, x));
                let tr = e.trace();
                self.vol[t] * (self.mu[t] * (e * e).trace() + 0.5 * self.lambda[t] * tr * tr)
            })
            .sum()
    }

    fn add_gradient(&self, x: &[V3], grad: &mut [V3]) -> f64 {
        let mut total = 0.0;
        for t in 0..self.tris.len() {
            let f = self.deformation(t, x);
            let e = Self::strain(&f);
            let tr = e.trace();
            let (lam, mu, vol) = (self.lambda[t], self.mu[t], self.vol[t]);
            total += vol * (mu * (e * e).trace() + 0.5 * lam * tr * tr);
            let s = e * (2.0 * mu) + Matrix2::identity() * (lam * tr);
            let h = (f * s * self.dm_inv[t].transpose()) * vol;
            let g1 = h.column(0).into_owned();
            let g2 = h.column(1).into_owned();
            let [a, b, c] = self.tris[t];
            grad[b] += g1;
            grad[c] += g2;
            grad[a] -= g1 + g2;
        }
        total
    }

    fn add_stiffness_bound(&self, x: &[V3], bound: &mut [f64]) {
        // At rest K_e = tĀ Bᵀ C B with nodal gradients g_a = Dₘ⁻ᵀ rows; its
        // trace tĀ (λ+3μ) Σ|g_a|² bounds λ_max. Stretch adds the geometric
        // stiffness tĀ |S| Σ|g_a|², counted with the current strain.
        for t in 0..self.tris.len() {
            let inv = self.dm_inv[t];
            let g1 = inv.row(0).norm_squared();
            let g2 = inv.row(1).norm_squared();
            let g0 = (inv.row(0) + inv.row(1)).norm_squared();
            let e = Self::strain(&self.deformation(t, x));
            let s = (e * (2.0 * self.mu[t]) + Matrix2::identity() * (self.lambda[t] * e.trace())).norm();
            let k = self.vol[t] * (self.lambda[t] + 3.0 * self.mu[t] + s) * (g0 + g1 + g2);
            for &v in &self.tris[t] {
                bound[v] += k;
            }
        }
    }
}
