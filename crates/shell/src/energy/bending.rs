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
use crate::hessian::HessianStructure;
use crate::mesh::{Topology, NO_TRIANGLE, V3};
use crate::real::{element_hessian_invariant, Real};
use crate::vec3::{axpy, cross, dot, lin2, norm, norm2, scale, sub, P3};

#[inline(always)]
fn raw(v: &V3) -> P3 {
    [v.x, v.y, v.z]
}

#[inline(always)]
fn angle_raw(x0: P3, x1: P3, x2: P3, x3: P3) -> f64 {
    let e0 = sub(x1, x0);
    let n0 = cross(sub(x2, x0), sub(x2, x1));
    let n1 = cross(sub(x3, x1), sub(x3, x0));
    let en = norm(e0);
    if en == 0.0 {
        return 0.0;
    }
    dot(cross(n0, n1), e0).atan2(dot(n0, n1) * en)
}

#[inline(always)]
fn angle_gradient_raw<S: Real>(
    x0: [S; 3],
    x1: [S; 3],
    x2: [S; 3],
    x3: [S; 3],
) -> Option<(S, [[S; 3]; 4])> {
    let g = angle_gradient_only(x0, x1, x2, x3)?;
    let e0 = sub(x1, x0);
    let n0 = cross(sub(x2, x0), sub(x2, x1));
    let n1 = cross(sub(x3, x1), sub(x3, x0));
    let theta = dot(cross(n0, n1), e0).atan2(dot(n0, n1) * norm(e0));
    Some((theta, g))
}

/// ∂θ/∂(x₀, x₁, x₂, x₃) alone (formulas at [`dihedral_angle_gradient`]):
/// what the Hessian differentiates, without θ's atan2.
#[inline(always)]
fn angle_gradient_only<S: Real>(
    x0: [S; 3],
    x1: [S; 3],
    x2: [S; 3],
    x3: [S; 3],
) -> Option<[[S; 3]; 4]> {
    let e0 = sub(x1, x0);
    let e1 = sub(x2, x0);
    let e2 = sub(x3, x0);
    let e3 = sub(x2, x1);
    let e4 = sub(x3, x1);
    let n0 = cross(e1, e3);
    let n1 = cross(e4, e2);
    let l0 = norm(e0);
    let a0 = norm2(n0);
    let a1 = norm2(n1);
    let sc = norm2(e1)
        .val()
        .max(norm2(e2).val())
        .max(l0.val() * l0.val());
    let tiny = 1e-24 * sc * sc;
    if !(l0.val() > 0.0 && a0.val() > tiny && a1.val() > tiny) {
        return None;
    }
    let u = scale(e0, l0.recip());
    let p0 = scale(n0, a0.recip());
    let p1 = scale(n1, a1.recip());
    let g2 = scale(p0, -l0);
    let g3 = scale(p1, -l0);
    let (u3, u4, u1, u2) = (dot(u, e3), dot(u, e4), dot(u, e1), dot(u, e2));
    let g0 = scale(lin2(p0, u3, p1, u4), S::cst(-1.0));
    let g1 = lin2(p0, u1, p1, u2);
    Some([g0, g1, g2, g3])
}

/// ∂²E/∂x² of one hinge, E = k(θ − θ̄)²: 2k ∇θ∇θᵀ + 2k(θ − θ̄)∇²θ, with θ
/// and ∇θ in plain arithmetic and ∇²θ the forward derivative of ∇θ
/// ([`element_hessian_invariant`]).
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn hinge_hessian(x: &[P3; 4], rest: f64, k: f64) -> Option<[[f64; 12]; 12]> {
    let (theta, g) = angle_gradient_raw(x[0], x[1], x[2], x[3])?;
    let mut h =
        element_hessian_invariant::<4, 12, 9>(x, |y| angle_gradient_only(y[0], y[1], y[2], y[3]))?;
    let c = 2.0 * k * angle_diff(theta, rest);
    let g: [f64; 12] = std::array::from_fn(|i| g[i / 3][i % 3]);
    for i in 0..12 {
        for j in 0..12 {
            h[i][j] = c * h[i][j] + 2.0 * k * g[i] * g[j];
        }
    }
    Some(h)
}

/// E = k(θ − θ̄)² of one hinge and its gradient.
#[inline(always)]
fn hinge_gradient<S: Real>(x: &[[S; 3]; 4], rest: f64, k: f64) -> Option<(S, [[S; 3]; 4])> {
    let (th, g) = angle_gradient_raw(x[0], x[1], x[2], x[3])?;
    let d = angle_diff(th, rest);
    let c = d * (2.0 * k);
    Some((d * d * k, g.map(|gj| scale(gj, c))))
}

/// Signed dihedral angle of hinge (x₀, x₁, x₂, x₃), in (−π, π].
pub fn dihedral_angle(x0: &V3, x1: &V3, x2: &V3, x3: &V3) -> f64 {
    angle_raw(raw(x0), raw(x1), raw(x2), raw(x3))
}

/// θ and ∂θ/∂(x₀, x₁, x₂, x₃):
///   ∂θ/∂x₂ = −|e₀| n₀/|n₀|², ∂θ/∂x₃ = −|e₀| n₁/|n₁|²,
///   ∂θ/∂x₀ = −[(ê₀·e₃) n₀/|n₀|² + (ê₀·e₄) n₁/|n₁|²],
///   ∂θ/∂x₁ = (ê₀·e₁) n₀/|n₀|² + (ê₀·e₂) n₁/|n₁|²;
/// `None` when a triangle is degenerate (the angle and its gradient are
/// then undefined).
pub fn dihedral_angle_gradient(x0: &V3, x1: &V3, x2: &V3, x3: &V3) -> Option<(f64, [V3; 4])> {
    angle_gradient_raw(raw(x0), raw(x1), raw(x2), raw(x3))
        .map(|(t, g)| (t, g.map(|v| V3::new(v[0], v[1], v[2]))))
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

    /// Gives the hinges the bending across a free edge. A hinge stands for
    /// a third of its two triangles, a third per edge; a triangle with an
    /// edge on a free boundary has no hinge there, so the curvature normal
    /// to that edge goes unmeasured over a third of the boundary band
    /// (a 5-row strip: across-bending 25 % too soft, and the strip's
    /// anticlastic bending then 12 % too soft). That third is handed to the
    /// hinges at the triangle's opposite vertex that run parallel to the
    /// free edge (within 18°), whose weights grow to match. Meshes without
    /// such hinges keep the plain weights.
    pub fn cover_free_edges(
        &mut self,
        rest: &[V3],
        tris: &[[usize; 3]],
        topology: &Topology,
    ) -> Result<(), ShellError> {
        let mut at_vertex: Vec<Vec<usize>> = vec![Vec::new(); rest.len()];
        for (h, hv) in self.hinges.iter().enumerate() {
            at_vertex[hv[0]].push(h);
            at_vertex[hv[1]].push(h);
        }
        let mut share = vec![0.0; self.hinges.len()];
        for (e, et) in topology.edges.iter().zip(&topology.edge_triangles) {
            if et[1] != NO_TRIANGLE {
                continue;
            }
            let tri = tris[et[0]];
            let apex = tri.iter().copied().find(|&v| v != e[0] && v != e[1]);
            let Some(apex) = apex else { continue };
            let (_, area) = rest_frame(&rest[tri[0]], &rest[tri[1]], &rest[tri[2]])
                .ok_or(ShellError::DegenerateTriangle { triangle: et[0] })?;
            let dir = (rest[e[1]] - rest[e[0]]).normalize();
            let parallel: Vec<usize> = at_vertex[apex]
                .iter()
                .copied()
                .filter(|&h| {
                    let hv = self.hinges[h];
                    let d = (rest[hv[1]] - rest[hv[0]]).normalize();
                    d.dot(&dir).abs() > 0.95
                })
                .collect();
            for &h in &parallel {
                share[h] += area / 3.0 / parallel.len() as f64;
            }
        }
        for (h, ht) in topology.hinge_triangles.iter().enumerate() {
            if share[h] == 0.0 {
                continue;
            }
            let mut own = 0.0;
            for &t in ht {
                let tri = tris[t];
                own += rest_frame(&rest[tri[0]], &rest[tri[1]], &rest[tri[2]])
                    .ok_or(ShellError::DegenerateTriangle { triangle: t })?
                    .1
                    / 3.0;
            }
            self.stiffness[h] *= (own + share[h]) / own;
        }
        Ok(())
    }
}

/// θ − θ̄ wrapped to (−π, π] so a hinge folded through ±π stays continuous.
#[inline(always)]
fn angle_diff<S: Real>(theta: S, rest: f64) -> S {
    let d = theta - rest;
    if d.val() > std::f64::consts::PI {
        d - 2.0 * std::f64::consts::PI
    } else if d.val() <= -std::f64::consts::PI {
        d + 2.0 * std::f64::consts::PI
    } else {
        d
    }
}

impl BendingEnergy {
    #[inline(always)]
    fn points(&self, x: &[P3], i: usize) -> [P3; 4] {
        let h = &self.hinges[i];
        [x[h[0]], x[h[1]], x[h[2]], x[h[3]]]
    }
}

impl EnergyTerm for BendingEnergy {
    fn name(&self) -> &'static str {
        "bending"
    }

    fn energy_raw(&self, x: &[P3]) -> f64 {
        let mut total = 0.0;
        for (i, h) in self.hinges.iter().enumerate() {
            let th = angle_raw(x[h[0]], x[h[1]], x[h[2]], x[h[3]]);
            let d = angle_diff(th, self.rest_angle[i]);
            total += self.stiffness[i] * d * d;
        }
        total
    }

    fn add_gradient_raw(&self, x: &[P3], grad: &mut [P3]) -> f64 {
        let mut total = 0.0;
        for (i, h) in self.hinges.iter().enumerate() {
            let g = hinge_gradient(&self.points(x, i), self.rest_angle[i], self.stiffness[i]);
            if let Some((e, g)) = g {
                total += e;
                for (j, gj) in h.iter().zip(g) {
                    axpy(&mut grad[*j], gj, 1.0);
                }
            }
        }
        total
    }

    fn stencils(&self, f: &mut dyn FnMut(&[usize])) {
        self.hinges.iter().for_each(|h| f(h));
    }

    fn add_hessian_from(&self, x: &[P3], s: &HessianStructure, first: usize, values: &mut [f64]) {
        for (i, hv) in self.hinges.iter().enumerate() {
            let (rest, k) = (self.rest_angle[i], self.stiffness[i]);
            let h = hinge_hessian(&self.points(x, i), rest, k);
            if let Some(h) = h {
                s.add_element_at(first + i, hv, &h, 1.0, values);
            }
        }
    }

    fn add_stiffness_bound_raw(&self, x: &[P3], bound: &mut [f64]) {
        // Hessian 2k ∇θ∇θᵀ + 2k(θ−θ̄)∇²θ; the first has λ = 2k|∇θ|², and
        // |∇²θ| is of the same order |∇θ|², so (2 + 2|θ−θ̄|) k |∇θ|² bounds it.
        for (i, h) in self.hinges.iter().enumerate() {
            if let Some((th, g)) = angle_gradient_raw(x[h[0]], x[h[1]], x[h[2]], x[h[3]]) {
                let n2: f64 = g.iter().map(|v| norm2(*v)).sum();
                let d = angle_diff(th, self.rest_angle[i]).abs();
                let b = (2.0 + 2.0 * d) * self.stiffness[i] * n2;
                for &v in h {
                    bound[v] += b;
                }
            }
        }
    }
}
