//! Flexural hinge energy (Grinspun et al. 2003):
//!   E_B = Σₑ k_B (θₑ − θ̄ₑ)² · 3|ē|²/(Ā₁ + Ā₂),
//! i.e. |ē|/h̄ₑ with h̄ₑ = (Ā₁+Ā₂)/(3|ē|). With this weight k_B = D/6,
//! D = E t³/(12(1−ν²)), reproduces plate bending (see
//! [`crate::Material::hinge_stiffness`]; pinned by the cylinder test).
//!
//! Hinge (x₀, x₁) with opposite vertices x₂ (triangle x₀x₁x₂) and x₃
//! (triangle x₁x₀x₃); e₀ = x₁−x₀, e₁ = x₂−x₀, e₂ = x₃−x₀, e₃ = x₂−x₁,
//! e₄ = x₃−x₁, n₀ = e₁×e₃, n₁ = e₄×e₂ (both along the triangles'
//! counter-clockwise normals). θ = atan2((n₀×n₁)·ê₀, n₀·n₁) — never acos,
//! which loses all precision near flat and near folded hinges and has no
//! sign. θ is the signed angle from n₀ to n₁ about ê₀ (0 when flat); only
//! differences θ − θ̄ enter the energy.

use super::membrane::rest_frame;
use super::EnergyTerm;
use crate::error::ShellError;
use crate::mesh::V3;

/// Signed dihedral angle of hinge (x₀, x₁, x₂, x₃), in (−π, π].
pub fn dihedral_angle(x0: &V3, x1: &V3, x2: &V3, x3: &V3) -> f64 {
    let e0 = x1 - x0;
    let n0 = (x2 - x0).cross(&(x2 - x1));
    let n1 = (x3 - x1).cross(&(x3 - x0));
    let en = e0.norm();
    if en == 0.0 {
        return 0.0;
    }
    n0.cross(&n1).dot(&e0).atan2(n0.dot(&n1) * en)
}

/// θ and ∂θ/∂(x₀, x₁, x₂, x₃); `None` when a triangle is degenerate (the
/// angle is then undefined and so is its gradient).
pub fn dihedral_angle_gradient(x0: &V3, x1: &V3, x2: &V3, x3: &V3) -> Option<(f64, [V3; 4])> {
    let e0 = x1 - x0;
    let e1 = x2 - x0;
    let e2 = x3 - x0;
    let e3 = x2 - x1;
    let e4 = x3 - x1;
    let n0 = e1.cross(&e3);
    let n1 = e4.cross(&e2);
    let l0 = e0.norm();
    let a0 = n0.norm_squared();
    let a1 = n1.norm_squared();
    let scale = e1.norm_squared().max(e2.norm_squared()).max(l0 * l0);
    let tiny = 1e-24 * scale * scale;
    if !(l0 > 0.0 && a0 > tiny && a1 > tiny) {
        return None;
    }
    let theta = n0.cross(&n1).dot(&e0).atan2(n0.dot(&n1) * l0);
    let u = e0 / l0;
    let p0 = n0 / a0;
    let p1 = n1 / a1;
    let g2 = p0 * (-l0);
    let g3 = p1 * (-l0);
    let g0 = -(p0 * u.dot(&e3) + p1 * u.dot(&e4));
    let g1 = p0 * u.dot(&e1) + p1 * u.dot(&e2);
    Some((theta, [g0, g1, g2, g3]))
}

/// Hinge bending of all interior edges.
#[derive(Debug, Clone)]
pub struct BendingEnergy {
    hinges: Vec<[usize; 4]>,
    rest_angle: Vec<f64>,
    /// k_B · 3|ē|²/(Ā₁+Ā₂) per hinge (N·m).
    stiffness: Vec<f64>,
}

impl BendingEnergy {
    /// Rest angles and weights from the rest positions; `kb` per hinge.
    pub fn new(
        rest: &[V3],
        tris: &[[usize; 3]],
        hinges: &[[usize; 4]],
        hinge_tris: &[[usize; 2]],
        kb: &[f64],
    ) -> Result<Self, ShellError> {
        let mut rest_angle = Vec::with_capacity(hinges.len());
        let mut stiffness = Vec::with_capacity(hinges.len());
        for (h, (hv, ht)) in hinges.iter().zip(hinge_tris).enumerate() {
            let mut area = 0.0;
            for &t in ht {
                let tri = tris[t];
                let (_, a) = rest_frame(&rest[tri[0]], &rest[tri[1]], &rest[tri[2]])
                    .ok_or(ShellError::DegenerateTriangle { triangle: t })?;
                area += a;
            }
            let l2 = (rest[hv[1]] - rest[hv[0]]).norm_squared();
            rest_angle.push(dihedral_angle(
                &rest[hv[0]],
                &rest[hv[1]],
                &rest[hv[2]],
                &rest[hv[3]],
            ));
            stiffness.push(kb[h] * 3.0 * l2 / area);
        }
        Ok(BendingEnergy {
            hinges: hinges.to_vec(),
            rest_angle,
            stiffness,
        })
    }

    /// Rest dihedral angles θ̄.
    pub fn rest_angles(&self) -> &[f64] {
        &self.rest_angle
    }
}

/// θ − θ̄ wrapped to (−π, π] so a hinge folded through ±π stays continuous.
#[inline]
fn angle_diff(theta: f64, rest: f64) -> f64 {
    let mut d = theta - rest;
    if d > std::f64::consts::PI {
        d -= 2.0 * std::f64::consts::PI;
    } else if d <= -std::f64::consts::PI {
        d += 2.0 * std::f64::consts::PI;
    }
    d
}

impl EnergyTerm for BendingEnergy {
    fn name(&self) -> &'static str {
        "bending"
    }

    fn energy(&self, x: &[V3]) -> f64 {
        self.hinges
            .iter()
            .zip(self.rest_angle.iter().zip(&self.stiffness))
            .map(|(h, (&t0, &k))| {
                let th = dihedral_angle(&x[h[0]], &x[h[1]], &x[h[2]], &x[h[3]]);
                let d = angle_diff(th, t0);
                k * d * d
            })
            .sum()
    }

    fn add_gradient(&self, x: &[V3], grad: &mut [V3]) -> f64 {
        let mut total = 0.0;
        for (h, (&t0, &k)) in self
            .hinges
            .iter()
            .zip(self.rest_angle.iter().zip(&self.stiffness))
        {
            if let Some((th, g)) = dihedral_angle_gradient(&x[h[0]], &x[h[1]], &x[h[2]], &x[h[3]]) {
                let d = angle_diff(th, t0);
                total += k * d * d;
                let c = 2.0 * k * d;
                for (v, gv) in h.iter().zip(g.iter()) {
                    grad[*v] += gv * c;
                }
            }
        }
        total
    }

    fn add_stiffness_bound(&self, x: &[V3], bound: &mut [f64]) {
        // Hessian 2k ∇θ∇θᵀ + 2k(θ−θ̄)∇²θ; the first has λ = 2k|∇θ|², and
        // |∇²θ| is of the same order |∇θ|², so (2 + 2|θ−θ̄|) k |∇θ|² bounds it.
        for (h, (&t0, &k)) in self
            .hinges
            .iter()
            .zip(self.rest_angle.iter().zip(&self.stiffness))
        {
            if let Some((th, g)) = dihedral_angle_gradient(&x[h[0]], &x[h[1]], &x[h[2]], &x[h[3]]) {
                let n2: f64 = g.iter().map(|v| v.norm_squared()).sum();
                let b = (2.0 + 2.0 * angle_diff(th, t0).abs()) * k * n2;
                for &v in h {
                    bound[v] += b;
                }
            }
        }
    }
}
