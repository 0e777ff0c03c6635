//! Thickness-aware proximity repulsion between panels.
//!
//! The contour push (contour.rs) removes every crossing of the panels'
//! *mid-surfaces*, but two panels of thickness t_a, t_b still overlap within
//! their thickness while their mid-surfaces are closer than (t_a + t_b)/2,
//! and the elastic forces then pull them back towards crossing. This term
//! keeps the faces apart:
//!
//!   E = ½ k Σ_(v, T) (δ − d)²  over vertex–triangle pairs with d < δ,
//!
//! v a vertex of one panel, T a triangle of *another* panel (pairs within a
//! panel are not considered: its own triangles around a vertex are at rest
//! closer than δ on fine meshes), d = |x_v − q| the unsigned distance from
//! v to the closest point q of T (face, edge or vertex region) and
//! δ = (t_a + t_b)/2 + margin, margin 10 % of the larger thickness by
//! default. The pushes act along n = (x_v − q)/d, i.e. away from T on the
//! side v is on.
//!
//! **Gradient.** d(x_v, x_a, x_b, x_c) = min over barycentric w of
//! |x_v − Σ w_j x_j|; at the (unique) minimiser w* the derivative is that of
//! the objective with w frozen (Danskin), in every region alike:
//! ∂d/∂x_v = n, ∂d/∂x_j = −w*_j n, so
//!   ∂E/∂x_v = −k(δ − d) n,   ∂E/∂x_j = k(δ − d) w*_j n,
//! and the four forces sum to zero (Σ w*_j = 1). d is C¹ across the region
//! borders, so the gradient is continuous; at d = 0 (v on T) n is undefined
//! and the pair contributes no force.
//!
//! **Not fighting the contour push.** The repulsion is only for mid-surfaces
//! that do not cross. Vertex v is *excluded* against panel P when v lies on
//! a triangle of a crossing pair with P, or on a triangle next to one (one
//! ring more); a pair (v, T) is skipped when v is excluded against T's panel
//! or a corner of T is excluded against v's panel. Near a contour the side
//! a vertex is on is the wrong one for half of the vertices, and pushing
//! them apart there would hold the contour in place; those are left to the
//! contour method until the crossing is gone.
//!
//! **Stiffness and stability.** The simulation scales the lumped masses to
//! a per-vertex bound of the Hessian (newmark.rs). The Hessian of one pair is
//! k ∇d∇dᵀ − k(δ − d)∇²d, with ∇d = (n, −w_a n, −w_b n, −w_c n). Since
//! (Σ uᵢ·yᵢ)² ≤ (Σ|uᵢ|)(Σ|uᵢ||yᵢ|²) and Σ|uᵢ| = 1 + Σ w_j = 2, the first
//! term is bounded by diag(2k, 2k w_a, 2k w_b, 2k w_c). The second is
//! negative semi-definite in x_v (the distance to a convex set is convex)
//! and otherwise comes from the rotation of T's normal, of order
//! k(δ − d)/h_T (h_T the smallest altitude of T); it is bounded by adding
//! 2kδ/h_T to each of the four vertices. [`Repulsion::add_stiffness_bound`]
//! adds these bounds for every candidate pair within the candidate range,
//! and the simulation folds them into its mass scaling, so the step stays
//! at ω_max Δt ≤ c whatever k is. The default k is a tenth of the largest
//! per-vertex bound of the elastic energies at the start (membrane-
//! dominated, ~E t): far stiffer than bending, so the faces end apart
//! within the margin, while the extra mass at contact vertices stays of the
//! order of the elastic one (a pair adds ≤ ~2.8k per vertex, a vertex sees a
//! few triangles), and an unaccounted new contact (between two mass
//! updates) raises ω_max Δt by a few tens of percent at most, well inside
//! the limit 2. The simulation also refreshes the masses after a step that
//! met such a contact.

use std::collections::HashSet;

use super::point_triangle::{closest_weights, distance_hessian};
use super::Crossing;
use crate::hessian::HessianStructure;
use crate::mesh::{NO_TRIANGLE, V3};

pub use super::point_triangle::Region;

/// Closest point of triangle (a, b, c) to p.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Closest {
    /// The closest point q = Σ w_j x_j.
    pub point: V3,
    /// Its barycentric weights on a, b, c (non-negative, sum 1).
    pub weights: [f64; 3],
    /// Which region of the triangle it lies in.
    pub region: Region,
}

/// Closest point of triangle (a, b, c) to p
/// ([`super::point_triangle::closest_weights`]).
pub fn closest_point_triangle(p: &V3, a: &V3, b: &V3, c: &V3) -> Closest {
    let r = |v: &V3| [v.x, v.y, v.z];
    let (weights, region) = closest_weights(r(p), r(a), r(b), r(c));
    Closest {
        point: a * weights[0] + b * weights[1] + c * weights[2],
        weights,
        region,
    }
}

/// Unsigned distance from p to triangle (a, b, c).
pub fn point_triangle_distance(p: &V3, a: &V3, b: &V3, c: &V3) -> f64 {
    (p - closest_point_triangle(p, a, b, c).point).norm()
}

/// Energy ½k(δ − d)² of one vertex–triangle pair (0 for d ≥ δ).
pub fn pair_energy(p: &V3, tri: [&V3; 3], k: f64, delta: f64) -> f64 {
    let d = point_triangle_distance(p, tri[0], tri[1], tri[2]);
    if d >= delta {
        0.0
    } else {
        0.5 * k * (delta - d) * (delta - d)
    }
}

/// Distance d from p to triangle (a, b, c) and its gradient with respect
/// to (p, a, b, c): ∇d = (n, −w_a n, −w_b n, −w_c n), n = (p − q)/d, w
/// the closest point's weights (module docs); `None` at d = 0, where n is
/// undefined. Also the gradient of a contact constraint d ≥ gap.
pub fn distance_gradient(p: &V3, tri: [&V3; 3]) -> Option<(f64, [V3; 4], Closest)> {
    let cl = closest_point_triangle(p, tri[0], tri[1], tri[2]);
    let r = p - cl.point;
    let d = r.norm();
    if d <= 0.0 || !d.is_finite() {
        return None;
    }
    let n = r / d;
    let w = cl.weights;
    Some((d, [n, -n * w[0], -n * w[1], -n * w[2]], cl))
}

/// Energy and gradient of one pair: returns (E, ∂E/∂p, [∂E/∂a, ∂E/∂b,
/// ∂E/∂c], closest point data), or `None` when d ≥ δ.
pub fn pair_gradient(
    p: &V3,
    tri: [&V3; 3],
    k: f64,
    delta: f64,
) -> Option<(f64, V3, [V3; 3], Closest)> {
    let Some((d, grad, cl)) = distance_gradient(p, tri) else {
        // v on T (d = 0): energy but no direction to push in; NaN: nothing.
        let cl = closest_point_triangle(p, tri[0], tri[1], tri[2]);
        let on = (p - cl.point).norm() == 0.0;
        return on.then(|| (0.5 * k * delta * delta, V3::zeros(), [V3::zeros(); 3], cl));
    };
    if d >= delta {
        return None;
    }
    let gap = delta - d;
    let s = -k * gap;
    Some((
        0.5 * k * gap * gap,
        grad[0] * s,
        [grad[1] * s, grad[2] * s, grad[3] * s],
        cl,
    ))
}

/// Gauss–Newton factor of one pair: the four vertices (p, a, b, c) and
/// u = √k ∇d = √k (n, −w_a n, −w_b n, −w_c n), so that u uᵀ = k ∇d∇dᵀ is
/// the pair's Hessian without its −k(δ − d)∇²d part; `None` when d ≥ δ or
/// d = 0. That dropped part is negative semi-definite in p and of order
/// k(δ − d)/h elsewhere: it is what makes a Newton step on the full
/// Hessian indefinite at every contact, and leaving it out keeps the model
/// convex along the contact normals, where the stiffness is.
pub fn pair_gauss_newton(p: &V3, tri: [&V3; 3], k: f64, delta: f64) -> Option<[V3; 4]> {
    let (d, grad, _) = distance_gradient(p, tri)?;
    (d < delta).then(|| grad.map(|g| g * k.sqrt()))
}

/// Hessian of one pair's ½k(δ − d)² over (p, a, b, c):
/// k ∇d∇dᵀ − k(δ − d)∇²d, the second part only with `curvature`; `None`
/// when d ≥ δ or d = 0.
pub fn pair_hessian(
    p: &V3,
    tri: [&V3; 3],
    k: f64,
    delta: f64,
    curvature: bool,
) -> Option<[[f64; 12]; 12]> {
    let (d, g, _) = distance_gradient(p, tri)?;
    if d >= delta {
        return None;
    }
    let mut h = if curvature {
        let r = |v: &V3| [v.x, v.y, v.z];
        let mut h = distance_hessian(&[r(p), r(tri[0]), r(tri[1]), r(tri[2])])?;
        h.iter_mut().flatten().for_each(|v| *v *= -k * (delta - d));
        h
    } else {
        [[0.0; 12]; 12]
    };
    for i in 0..12 {
        for j in 0..12 {
            h[i][j] += k * g[i / 3][i % 3] * g[j / 3][j % 3];
        }
    }
    Some(h)
}

/// Repulsion between the panels of one mesh.
#[derive(Debug, Clone)]
pub struct Repulsion {
    /// Stiffness k (N/m).
    k: f64,
    /// δ of every panel pair, row-major `panels × panels`.
    delta: Vec<f64>,
    panels: usize,
    vertex_panel: Vec<usize>,
    tri_panel: Vec<usize>,
    tris: Vec<[usize; 3]>,
    /// Vertex → triangles around it (CSR).
    ring_start: Vec<usize>,
    ring: Vec<usize>,
    /// (vertex, panel) pairs near a crossing: left to the contour push.
    excluded: HashSet<(usize, usize)>,
    /// Vertices whose masses include the repulsion bound.
    covered: Vec<bool>,
}

impl Repulsion {
    /// Repulsion of stiffness `k` (N/m) for triangles `tris` with panel ids
    /// `tri_panel`, panel thicknesses `thickness` (m) and margin `margin`
    /// (m; `None`: 10 % of the larger thickness of each pair).
    pub fn new(
        vertex_count: usize,
        tris: &[[usize; 3]],
        tri_panel: &[usize],
        thickness: &[f64],
        k: f64,
        margin: Option<f64>,
    ) -> Self {
        let panels = thickness.len();
        let mut delta = vec![0.0; panels * panels];
        for a in 0..panels {
            for b in 0..panels {
                let (ta, tb) = (thickness[a], thickness[b]);
                let m = margin.unwrap_or(0.1 * ta.max(tb));
                delta[a * panels + b] = 0.5 * (ta + tb) + m;
            }
        }
        let mut vertex_panel = vec![usize::MAX; vertex_count];
        let mut count = vec![0usize; vertex_count + 1];
        for (t, tri) in tris.iter().enumerate() {
            for &v in tri {
                vertex_panel[v] = tri_panel[t];
                count[v + 1] += 1;
            }
        }
        for i in 0..vertex_count {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut ring = vec![0; count[vertex_count]];
        for (t, tri) in tris.iter().enumerate() {
            for &v in tri {
                ring[fill[v]] = t;
                fill[v] += 1;
            }
        }
        Repulsion {
            k,
            delta,
            panels,
            vertex_panel,
            tri_panel: tri_panel.to_vec(),
            tris: tris.to_vec(),
            ring_start: count,
            ring,
            excluded: HashSet::new(),
            covered: vec![false; vertex_count],
        }
    }

    /// Stiffness k (N/m).
    pub fn stiffness(&self) -> f64 {
        self.k
    }

    /// δ between panels a and b (m).
    pub fn delta(&self, a: usize, b: usize) -> f64 {
        self.delta[a * self.panels + b]
    }

    /// Largest δ of any panel pair (m): the range of the candidate query.
    pub fn max_delta(&self) -> f64 {
        self.delta.iter().copied().fold(0.0, f64::max)
    }

    /// Marks the vertices near the crossings `crossings` (of edges whose
    /// faces are `edge_tris`) as left to the contour push; replaces the
    /// previous marks.
    pub fn set_crossings(&mut self, crossings: &[Crossing], edge_tris: &[[usize; 2]]) {
        self.excluded.clear();
        let mut seeds: Vec<(usize, usize)> = Vec::new(); // (triangle, other panel)
        for c in crossings {
            let pt = self.tri_panel[c.triangle];
            for &f in edge_tris[c.edge].iter().filter(|&&f| f != NO_TRIANGLE) {
                let pf = self.tri_panel[f];
                seeds.push((f, pt));
                seeds.push((c.triangle, pf));
            }
        }
        for (t, other) in seeds {
            for &v in &self.tris[t] {
                // v and the vertices of the triangles around v (one ring more).
                for &t2 in &self.ring[self.ring_start[v]..self.ring_start[v + 1]] {
                    for &u in &self.tris[t2] {
                        self.excluded.insert((u, other));
                    }
                }
            }
        }
    }

    /// Whether pair (vertex v, triangle t) is left to the contour push.
    #[inline]
    pub fn is_excluded(&self, v: usize, t: usize) -> bool {
        if self.excluded.is_empty() {
            return false;
        }
        let (pv, pt) = (self.vertex_panel[v], self.tri_panel[t]);
        self.excluded.contains(&(v, pt))
            || self.tris[t]
                .iter()
                .any(|&u| self.excluded.contains(&(u, pv)))
    }

    #[inline]
    fn pair_delta(&self, v: usize, t: usize) -> f64 {
        self.delta(self.vertex_panel[v], self.tri_panel[t])
    }

    /// Total energy over the candidate pairs `pairs` (vertex, triangle).
    pub fn energy(&self, x: &[V3], pairs: &[(usize, usize)]) -> f64 {
        let mut e = 0.0;
        for &(v, t) in pairs {
            if self.is_excluded(v, t) {
                continue;
            }
            let tri = self.tris[t];
            e += pair_energy(
                &x[v],
                [&x[tri[0]], &x[tri[1]], &x[tri[2]]],
                self.k,
                self.pair_delta(v, t),
            );
        }
        e
    }

    /// Adds ∂E/∂x over `pairs` to `grad`; returns (E, whether an active pair
    /// touched a vertex whose mass does not include the repulsion bound).
    pub fn add_gradient(&self, x: &[V3], pairs: &[(usize, usize)], grad: &mut [V3]) -> (f64, bool) {
        let mut e = 0.0;
        let mut uncovered = false;
        for &(v, t) in pairs {
            if self.is_excluded(v, t) {
                continue;
            }
            let tri = self.tris[t];
            if let Some((ep, gp, gt, _)) = pair_gradient(
                &x[v],
                [&x[tri[0]], &x[tri[1]], &x[tri[2]]],
                self.k,
                self.pair_delta(v, t),
            ) {
                e += ep;
                grad[v] += gp;
                for (j, g) in tri.iter().zip(gt) {
                    grad[*j] += g;
                }
                uncovered |= !self.covered[v] || tri.iter().any(|&j| !self.covered[j]);
            }
        }
        (e, uncovered)
    }

    /// Gauss–Newton factors ([`pair_gauss_newton`]) of the active,
    /// non-excluded pairs of `pairs`: (vertex, triangle's corners) and u.
    pub fn gauss_newton(&self, x: &[V3], pairs: &[(usize, usize)]) -> Vec<([usize; 4], [V3; 4])> {
        pairs
            .iter()
            .filter(|&&(v, t)| !self.is_excluded(v, t))
            .filter_map(|&(v, t)| {
                let tri = self.tris[t];
                pair_gauss_newton(
                    &x[v],
                    [&x[tri[0]], &x[tri[1]], &x[tri[2]]],
                    self.k,
                    self.pair_delta(v, t),
                )
                .map(|u| ([v, tri[0], tri[1], tri[2]], u))
            })
            .collect()
    }

    /// Adds the Hessian ([`pair_hessian`]) of every active, non-excluded
    /// pair of `pairs` into `values` (layout `s`); returns how many active
    /// pairs had a block outside the structure and were left out.
    pub fn add_hessian(
        &self,
        x: &[V3],
        pairs: &[(usize, usize)],
        curvature: bool,
        s: &HessianStructure,
        values: &mut [f64],
    ) -> usize {
        let mut dropped = 0;
        for &(v, t) in pairs {
            if self.is_excluded(v, t) {
                continue;
            }
            let tri = self.tris[t];
            let h = pair_hessian(
                &x[v],
                [&x[tri[0]], &x[tri[1]], &x[tri[2]]],
                self.k,
                self.pair_delta(v, t),
                curvature,
            );
            if let Some(h) = h {
                if !s.add_element(&[v, tri[0], tri[1], tri[2]], &h, 1.0, values) {
                    dropped += 1;
                }
            }
        }
        dropped
    }

    /// Adds the per-vertex Hessian bound (module docs) of every
    /// non-excluded pair of `pairs` closer than `range_factor`·δ to `bound`,
    /// and remembers those vertices as covered.
    pub fn add_stiffness_bound(
        &mut self,
        x: &[V3],
        pairs: &[(usize, usize)],
        range_factor: f64,
        bound: &mut [f64],
    ) {
        self.covered.iter_mut().for_each(|c| *c = false);
        for &(v, t) in pairs {
            if self.is_excluded(v, t) {
                continue;
            }
            let tri = self.tris[t];
            let (a, b, c) = (&x[tri[0]], &x[tri[1]], &x[tri[2]]);
            let delta = self.pair_delta(v, t);
            let cl = closest_point_triangle(&x[v], a, b, c);
            if (x[v] - cl.point).norm() >= range_factor * delta {
                continue;
            }
            let area2 = (b - a).cross(&(c - a)).norm();
            let longest = (b - a).norm().max((c - a).norm()).max((c - b).norm());
            let h = if longest > 0.0 { area2 / longest } else { 0.0 };
            let geo = if h > 0.0 {
                (2.0 * self.k * delta / h).min(1e3 * self.k)
            } else {
                1e3 * self.k
            };
            bound[v] += 2.0 * self.k + geo;
            self.covered[v] = true;
            for (j, w) in tri.iter().zip(cl.weights) {
                bound[*j] += 2.0 * self.k * w + geo;
                self.covered[*j] = true;
            }
        }
    }
}
