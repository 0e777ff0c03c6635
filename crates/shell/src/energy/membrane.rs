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
use crate::hessian::HessianStructure;
use crate::material::Material;
use crate::mesh::V3;
use crate::real::{element_hessian_invariant, Real};
use crate::vec3::{add, axpy, dot, lin2, scale, sub, P3};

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
fn strain<S: Real>(x: &[[S; 3]; 3], inv: &[f64; 4]) -> ([S; 3], [S; 3], S, S, S) {
    let e1 = sub(x[1], x[0]);
    let e2 = sub(x[2], x[0]);
    let (i0, i1, i2, i3) = (
        S::cst(inv[0]),
        S::cst(inv[1]),
        S::cst(inv[2]),
        S::cst(inv[3]),
    );
    let f0 = lin2(e1, i0, e2, i2);
    let f1 = lin2(e1, i1, e2, i3);
    let e00 = (dot(f0, f0) - 1.0) * 0.5;
    let e01 = dot(f0, f1) * 0.5;
    let e11 = (dot(f1, f1) - 1.0) * 0.5;
    (f0, f1, e00, e01, e11)
}

/// Ψ and ∂Ψ/∂(x₀, x₁, x₂) of one triangle.
#[inline(always)]
fn triangle_gradient<S: Real>(
    x: &[[S; 3]; 3],
    inv: &[f64; 4],
    lam: f64,
    mu: f64,
    vol: f64,
) -> (S, [[S; 3]; 3]) {
    let (f0, f1, e00, e01, e11) = strain(x, inv);
    let tr = e00 + e11;
    let ee = e00 * e00 + e01 * e01 * 2.0 + e11 * e11;
    let energy = (ee * mu + tr * tr * (0.5 * lam)) * vol;
    // S = 2μE + λ tr(E) I, P = F S, H = tĀ P Dₘ⁻ᵀ.
    let s00 = e00 * (2.0 * mu) + tr * lam;
    let s01 = e01 * (2.0 * mu);
    let s11 = e11 * (2.0 * mu) + tr * lam;
    let p0 = lin2(f0, s00, f1, s01);
    let p1 = lin2(f0, s01, f1, s11);
    let g1 = lin2(p0, S::cst(inv[0] * vol), p1, S::cst(inv[1] * vol));
    let g2 = lin2(p0, S::cst(inv[2] * vol), p1, S::cst(inv[3] * vol));
    (energy, [scale(add(g1, g2), S::cst(-1.0)), g1, g2])
}

impl MembraneEnergy {
    #[inline(always)]
    fn points(&self, x: &[P3], t: usize) -> [P3; 3] {
        let tri = &self.tris[t];
        [x[tri[0]], x[tri[1]], x[tri[2]]]
    }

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
            let (_, _, e00, e01, e11) = strain(&self.points(x, t), &self.dm_inv[t]);
            let tr = e00 + e11;
            let ee = e00 * e00 + 2.0 * e01 * e01 + e11 * e11;
            total += self.vol[t] * (self.mu[t] * ee + 0.5 * self.lambda[t] * tr * tr);
        }
        total
    }

    fn add_gradient_raw(&self, x: &[P3], grad: &mut [P3]) -> f64 {
        let mut total = 0.0;
        for t in 0..self.tris.len() {
            let (e, g) = triangle_gradient(
                &self.points(x, t),
                &self.dm_inv[t],
                self.lambda[t],
                self.mu[t],
                self.vol[t],
            );
            total += e;
            for (j, gj) in self.tris[t].iter().zip(g) {
                axpy(&mut grad[*j], gj, 1.0);
            }
        }
        total
    }

    fn stencils(&self, f: &mut dyn FnMut(&[usize])) {
        self.tris.iter().for_each(|t| f(t));
    }

    fn add_hessian_from(&self, x: &[P3], s: &HessianStructure, first: usize, values: &mut [f64]) {
        for t in 0..self.tris.len() {
            let (inv, lam, mu, vol) = (&self.dm_inv[t], self.lambda[t], self.mu[t], self.vol[t]);
            let h = element_hessian_invariant::<3, 9, 6>(&self.points(x, t), |y| {
                Some(triangle_gradient(y, inv, lam, mu, vol).1)
            });
            if let Some(h) = h {
                s.add_element_at(first + t, &self.tris[t], &h, 1.0, values);
            }
        }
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
            let (_, _, e00, e01, e11) = strain(&self.points(x, t), inv);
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
