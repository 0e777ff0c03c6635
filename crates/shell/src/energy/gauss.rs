//! Gaussian-curvature part of the plate bending energy, which the hinge
//! energy gets wrong.
//!
//! Plate bending is W = D/2 [(2H)² − 2(1−ν)K] per unit area. On a
//! near-equilateral mesh sampling a smooth surface, the hinge energy with
//! k_B = D/6 tends to 2DH² − (4/3)DK: right in H (the cylinder test) but
//! with the Gaussian modulus of ν = −1/3. A twisted strip (H = 0, K = −τ²)
//! then carries (4/3)Dτ² instead of (1−ν)Dτ², twice the torsion stiffness
//! of timber. This term adds the missing
//!   E_K = (ν + ⅓) D ∫(K − K̄) dA,
//! with ∫K over the dual cell of an interior vertex v the angle defect
//! 2π − Σθ_v (Gauss–Bonnet, exact for triangle meshes). K is intrinsic, so
//! E_K depends on the edge lengths only (on a flat-rest panel, by
//! Gauss–Bonnet, it is the free edges' geodesic turning), and triangles
//! whose three corners carry equal weights, as their angles sum to π,
//! drop out:
//!   E_K = −c Σᵥ sᵥ Σ_{corners i at v} (θᵢ − θ̄ᵢ),  c = 6 k_B (ν + ⅓),
//! over interior vertices v, sᵥ ≥ 1 taking in the free edge's cells.

use super::membrane::rest_frame;
use super::EnergyTerm;
use crate::error::ShellError;
use crate::hessian::HessianStructure;
use crate::mesh::{Topology, NO_TRIANGLE, V3};
use crate::real::{element_hessian_invariant, Real};
use crate::vec3::{add, axpy, cross, dot, norm, norm2, scale, sub, P3};

/// Interior angle at corner a of triangle (a, b, c).
#[inline(always)]
fn corner_angle(a: P3, b: P3, c: P3) -> f64 {
    let u = sub(b, a);
    let v = sub(c, a);
    norm(cross(u, v)).atan2(dot(u, v))
}

/// The angle at a and its gradient with respect to (a, b, c); `None` for a
/// degenerate corner. Moving b normal to u = b − a, in the plane and towards
/// c, closes the angle at the rate 1/|u|.
#[inline(always)]
fn corner_angle_gradient<S: Real>(a: [S; 3], b: [S; 3], c: [S; 3]) -> Option<(S, [[S; 3]; 3])> {
    let g = corner_gradient_only(a, b, c)?;
    let u = sub(b, a);
    let v = sub(c, a);
    Some((norm(cross(u, v)).atan2(dot(u, v)), g))
}

/// The gradient of [`corner_angle_gradient`] alone: what the Hessian
/// differentiates, without the angle's atan2.
#[inline(always)]
fn corner_gradient_only<S: Real>(a: [S; 3], b: [S; 3], c: [S; 3]) -> Option<[[S; 3]; 3]> {
    let u = sub(b, a);
    let v = sub(c, a);
    let (lu, lv) = (norm2(u), norm2(v));
    let s = norm(cross(u, v));
    if s.val().is_nan() || s.val() <= 1e-12 * lu.val().max(lv.val()) {
        return None;
    }
    let uv = dot(u, v);
    // v minus its part along u, and u minus its part along v.
    let pv = sub(v, scale(u, uv / lu));
    let pu = sub(u, scale(v, uv / lv));
    let gb = scale(pv, -(lu.sqrt() * norm(pv)).recip());
    let gc = scale(pu, -(lv.sqrt() * norm(pu)).recip());
    let ga = scale(add(gb, gc), S::cst(-1.0));
    Some([ga, gb, gc])
}

/// Free-edge flags and the weights sᵥ: the dual-cell area an interior
/// vertex stands for (its own plus its share of the free-edge neighbours'
/// cells) over its own; 0 on the boundary.
pub fn vertex_weights(
    rest: &[V3],
    tris: &[[usize; 3]],
    topology: &Topology,
) -> Result<(Vec<bool>, Vec<f64>), ShellError> {
    let n = rest.len();
    let mut boundary = vec![false; n];
    for (e, t) in topology.edges.iter().zip(&topology.edge_triangles) {
        if t[1] == NO_TRIANGLE {
            boundary[e[0]] = true;
            boundary[e[1]] = true;
        }
    }
    let mut cell = vec![0.0; n];
    for (t, tri) in tris.iter().enumerate() {
        let (_, a) = rest_frame(&rest[tri[0]], &rest[tri[1]], &rest[tri[2]])
            .ok_or(ShellError::DegenerateTriangle { triangle: t })?;
        for &v in tri {
            cell[v] += a / 3.0;
        }
    }
    let mut interior_neighbours = vec![0usize; n];
    for e in &topology.edges {
        for (a, b) in [(e[0], e[1]), (e[1], e[0])] {
            if boundary[a] && !boundary[b] {
                interior_neighbours[a] += 1;
            }
        }
    }
    let mut area = cell.clone();
    for e in &topology.edges {
        for (a, b) in [(e[0], e[1]), (e[1], e[0])] {
            if boundary[a] && !boundary[b] {
                area[b] += cell[a] / interior_neighbours[a] as f64;
            }
        }
    }
    let weight = (0..n)
        .map(|v| {
            if boundary[v] || cell[v] == 0.0 {
                0.0
            } else {
                area[v] / cell[v]
            }
        })
        .collect();
    Ok((boundary, weight))
}

/// Angle-defect energy of the interior vertices.
#[derive(Debug, Clone)]
pub struct GaussCurvatureEnergy {
    /// (a, b, c) with a an interior vertex: the corner at a.
    corners: Vec<[usize; 3]>,
    rest_angle: Vec<f64>,
    /// c sᵥ of the corner (N·m).
    coefficient: Vec<f64>,
}

impl GaussCurvatureEnergy {
    /// `coefficient[t]` = c of triangle t.
    ///
    /// Interior vertices carry the K of their dual cells; a free-edge
    /// vertex has no angle defect of its own (its angle sum is geodesic
    /// turning), so its cell's share is given to its interior neighbours,
    /// whose K it shares to first order. Without that, a strip of r rows
    /// misses 1/(r−1) of the correction (7 rows: 19 % too stiff in twist).
    pub fn new(
        rest: &[V3],
        tris: &[[usize; 3]],
        topology: &Topology,
        coefficient: &[f64],
    ) -> Result<Self, ShellError> {
        let (boundary, weight) = vertex_weights(rest, tris, topology)?;
        let raw = |v: usize| [rest[v].x, rest[v].y, rest[v].z];
        let mut out = GaussCurvatureEnergy {
            corners: Vec::new(),
            rest_angle: Vec::new(),
            coefficient: Vec::new(),
        };
        for (t, tri) in tris.iter().enumerate() {
            if coefficient[t] == 0.0 {
                continue;
            }
            // Three interior corners of equal weight sum to π: no energy.
            let interior = tri.iter().all(|&v| !boundary[v]);
            if interior && tri.iter().all(|&v| weight[v] == weight[tri[0]]) {
                continue;
            }
            for k in 0..3 {
                let corner = [tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]];
                if boundary[corner[0]] {
                    continue;
                }
                let (theta, _) =
                    corner_angle_gradient(raw(corner[0]), raw(corner[1]), raw(corner[2]))
                        .ok_or(ShellError::DegenerateTriangle { triangle: t })?;
                out.corners.push(corner);
                out.rest_angle.push(theta);
                out.coefficient.push(coefficient[t] * weight[corner[0]]);
            }
        }
        Ok(out)
    }

    /// Number of corners that carry the term.
    pub fn corner_count(&self) -> usize {
        self.corners.len()
    }
}

impl EnergyTerm for GaussCurvatureEnergy {
    fn name(&self) -> &'static str {
        "gauss"
    }

    fn energy_raw(&self, x: &[P3]) -> f64 {
        let mut total = 0.0;
        for (i, c) in self.corners.iter().enumerate() {
            let theta = corner_angle(x[c[0]], x[c[1]], x[c[2]]);
            total -= self.coefficient[i] * (theta - self.rest_angle[i]);
        }
        total
    }

    fn add_gradient_raw(&self, x: &[P3], grad: &mut [P3]) -> f64 {
        let mut total = 0.0;
        for (i, c) in self.corners.iter().enumerate() {
            let k = self.coefficient[i];
            match corner_angle_gradient(x[c[0]], x[c[1]], x[c[2]]) {
                Some((theta, g)) => {
                    total -= k * (theta - self.rest_angle[i]);
                    for j in 0..3 {
                        axpy(&mut grad[c[j]], g[j], -k);
                    }
                }
                // A collapsed corner has angle 0 or π; no direction to push.
                None => total -= k * (corner_angle(x[c[0]], x[c[1]], x[c[2]]) - self.rest_angle[i]),
            }
        }
        total
    }

    fn stencils(&self, f: &mut dyn FnMut(&[usize])) {
        self.corners.iter().for_each(|c| f(c));
    }

    fn add_hessian_from(&self, x: &[P3], s: &HessianStructure, first: usize, values: &mut [f64]) {
        for (i, c) in self.corners.iter().enumerate() {
            let h = element_hessian_invariant::<3, 9, 6>(&[x[c[0]], x[c[1]], x[c[2]]], |y| {
                corner_gradient_only(y[0], y[1], y[2])
            });
            // E = −k(θ − θ̄): the Hessian is −k ∇²θ.
            if let Some(h) = h {
                s.add_element_at(first + i, c, &h, -self.coefficient[i], values);
            }
        }
    }

    fn add_stiffness_bound_raw(&self, x: &[P3], bound: &mut [f64]) {
        // |∇²θ| ≤ 2/(|u||v| sin θ) + 1/|u|² + 1/|v|² up to a constant; bound
        // it by 4/(min(|u|,|v|)² sin θ).
        for (i, c) in self.corners.iter().enumerate() {
            let u = sub(x[c[1]], x[c[0]]);
            let v = sub(x[c[2]], x[c[0]]);
            let (lu, lv) = (norm2(u), norm2(v));
            let sin = norm(cross(u, v)) / (lu * lv).sqrt();
            if sin.is_nan() || sin <= 1e-6 {
                continue;
            }
            let b = 4.0 * self.coefficient[i].abs() / (lu.min(lv) * sin);
            for &v in c {
                bound[v] += b;
            }
        }
    }
}
