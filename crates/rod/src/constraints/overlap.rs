//! Overlap couplings "over > under" (physics.md §3, Stage III) between a
//! point of each centreline, p = (1 − s) x_e + s x_{e+1} on an edge e at a
//! fixed fraction s ∈ [0, 1] (a vertex is s = 0, or s = 1 on the last edge),
//! with v = p_over − p_under and offset d > 0:
//! - [`OverlapKind::Stacked`]: v − d·m₂ = 0 (3 rows), m₂ the panel normal of
//!   the over rod. This is the regular form of the paper's degenerate pair
//!   |v|² = d², v·m₂ = d.
//! - [`OverlapKind::Vertical`]: v − d·ẑ = 0 (3 rows).
//! - [`OverlapKind::Proximity`]: |v|² − d² = 0 (1 row).
//!
//! For Stacked, m₂ is that of the over point's edge: the material frame is
//! constant along an edge, so the normal at any point of it is the edge's.
//! A vertex v < n is the point (v, 0), so its m₂ is that of the edge
//! starting there; the last vertex is (n − 1, 1).

use crate::frame::V3;
use crate::{RodError, System};

/// Kind of overlap coupling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum OverlapKind {
    Stacked,
    Vertical,
    Proximity,
}

/// A point on a rod's centreline: (rod, edge, s).
pub type RodPoint = (usize, usize, f64);

#[derive(Clone, Debug)]
pub(crate) struct Overlap {
    kind: OverlapKind,
    over: RodPoint,
    /// Over rod of the point, and (vertex, weight) of p_over; weight 0 left out.
    over_w: Vec<(usize, f64)>,
    under: RodPoint,
    under_w: Vec<(usize, f64)>,
    offset: f64,
    /// Edge of the over rod whose m₂ is used (Stacked).
    edge: usize,
}

fn weights(edge: usize, s: f64) -> Vec<(usize, f64)> {
    [(edge, 1.0 - s), (edge + 1, s)]
        .into_iter()
        .filter(|w| w.1 != 0.0)
        .collect()
}

impl Overlap {
    pub fn new(
        sys: &System,
        kind: OverlapKind,
        over: RodPoint,
        under: RodPoint,
        offset: f64,
    ) -> Result<Self, RodError> {
        for (rod, e, t) in [over, under] {
            let n = sys.check_rod(rod)?.n;
            if e >= n {
                return Err(RodError::InvalidConstraint {
                    message: format!("overlap point on edge {e} of rod {rod}, which has {n} edges"),
                });
            }
            if !(0.0..=1.0).contains(&t) {
                return Err(RodError::InvalidConstraint {
                    message: format!(
                        "overlap point at s = {t} along edge {e} of rod {rod}: s must be in [0, 1]"
                    ),
                });
            }
        }
        if !(offset.is_finite() && offset > 0.0) {
            return Err(RodError::InvalidConstraint {
                message: format!("overlap offset must be finite and > 0, got {offset}"),
            });
        }
        let (over_w, under_w) = (weights(over.1, over.2), weights(under.1, under.2));
        if over.0 == under.0
            && over_w.len() == 1
            && under_w.len() == 1
            && over_w[0].0 == under_w[0].0
        {
            return Err(RodError::InvalidConstraint {
                message: format!(
                    "overlap couples vertex {} of rod {} with itself",
                    over_w[0].0, over.0
                ),
            });
        }
        Ok(Self {
            kind,
            over,
            over_w,
            under,
            under_w,
            offset,
            edge: over.1,
        })
    }

    /// A vertex as a point: (v, 0), or (n − 1, 1) for the last vertex.
    pub fn vertex_point(sys: &System, rod: usize, vertex: usize) -> Result<RodPoint, RodError> {
        let n = sys.check_rod(rod)?.n;
        if vertex > n {
            return Err(RodError::VertexOutOfRange {
                rod,
                vertex,
                n_vertices: n + 1,
            });
        }
        Ok(if vertex < n {
            (rod, vertex, 0.0)
        } else {
            (rod, n - 1, 1.0)
        })
    }

    /// (position index, weight) of every vertex in v = p_over − p_under.
    fn terms<'a>(&'a self, sys: &'a System) -> impl Iterator<Item = (usize, f64)> + 'a {
        let o = self
            .over_w
            .iter()
            .map(|&(v, w)| (sys.position_index(self.over.0, v), w));
        let u = self
            .under_w
            .iter()
            .map(|&(v, w)| (sys.position_index(self.under.0, v), -w));
        o.chain(u)
    }

    pub fn n_rows(&self) -> usize {
        match self.kind {
            OverlapKind::Stacked | OverlapKind::Vertical => 3,
            OverlapKind::Proximity => 1,
        }
    }

    fn v(&self, sys: &System, x: &[f64]) -> V3 {
        let mut v = V3::zeros();
        for (i, w) in self.terms(sys) {
            v += V3::new(x[i], x[i + 1], x[i + 2]) * w;
        }
        v
    }

    pub fn values(&self, sys: &System, x: &[f64], out: &mut [f64]) -> Result<(), RodError> {
        let v = self.v(sys, x);
        let d = self.offset;
        match self.kind {
            OverlapKind::Stacked => {
                let f = sys.edge_frame(x, self.over.0, self.edge)?;
                for k in 0..3 {
                    out[k] = v[k] - d * f.m2[k];
                }
            }
            OverlapKind::Vertical => {
                out[0] = v.x;
                out[1] = v.y;
                out[2] = v.z - d;
            }
            OverlapKind::Proximity => out[0] = v.norm_squared() - d * d,
        }
        Ok(())
    }

    /// Stacked row k: the point terms (k-th component), x_{e+1} (3), x_e (3),
    /// θ_e. Vertical row k: the point terms. Proximity: the point terms (3 each).
    pub fn jac_cols(&self, sys: &System, push: &mut impl FnMut(usize, usize)) {
        let terms: Vec<(usize, f64)> = self.terms(sys).collect();
        match self.kind {
            OverlapKind::Stacked => {
                let b = sys.position_index(self.over.0, self.edge + 1);
                let a = sys.position_index(self.over.0, self.edge);
                let th = sys.theta_index(self.over.0, self.edge);
                for k in 0..3 {
                    for &(i, _) in &terms {
                        push(k, i + k);
                    }
                    for c in 0..3 {
                        push(k, b + c);
                    }
                    for c in 0..3 {
                        push(k, a + c);
                    }
                    push(k, th);
                }
            }
            OverlapKind::Vertical => {
                for k in 0..3 {
                    for &(i, _) in &terms {
                        push(k, i + k);
                    }
                }
            }
            OverlapKind::Proximity => {
                for &(i, _) in &terms {
                    for c in 0..3 {
                        push(0, i + c);
                    }
                }
            }
        }
    }

    pub fn jac_values(
        &self,
        sys: &System,
        x: &[f64],
        push: &mut impl FnMut(f64),
    ) -> Result<(), RodError> {
        match self.kind {
            OverlapKind::Stacked => {
                let f = sys.edge_frame(x, self.over.0, self.edge)?;
                let d = self.offset;
                for k in 0..3 {
                    for (_, w) in self.terms(sys) {
                        push(w);
                    }
                    // ∂m₂ₖ/∂e_c = −tₖ m₂_c/|e| − m₁ₖ g_c ; ∂m₂ₖ/∂θ = −m₁ₖ
                    let dm: [f64; 3] =
                        std::array::from_fn(|c| -f.t[k] * f.m2[c] / f.len - f.m1[k] * f.g[c]);
                    for v in dm {
                        push(-d * v);
                    }
                    for v in dm {
                        push(d * v);
                    }
                    push(d * f.m1[k]);
                }
            }
            OverlapKind::Vertical => {
                for _ in 0..3 {
                    for (_, w) in self.terms(sys) {
                        push(w);
                    }
                }
            }
            OverlapKind::Proximity => {
                let v = self.v(sys, x) * 2.0;
                for (_, w) in self.terms(sys) {
                    for c in 0..3 {
                        push(w * v[c]);
                    }
                }
            }
        }
        Ok(())
    }

    /// Proximity: ∂²|v|² over the point terms. Stacked: −d ∂²m₂ over the over
    /// edge's (x_{e+1}, x_e, θ_e), m₂ through the time-parallel transport.
    /// Vertical is linear.
    pub fn hess_cols(&self, sys: &System, push: &mut impl FnMut(usize, usize)) {
        match self.kind {
            OverlapKind::Proximity => {
                // ∂²|Σ wᵢ xᵢ|² = 2 wᵢ wⱼ I: every ordered pair with gᵢ ≥ gⱼ, so
                // that two terms on one vertex (both orders) add up right.
                let terms: Vec<(usize, f64)> = self.terms(sys).collect();
                for c in 0..3 {
                    for &(i, _) in &terms {
                        for &(j, _) in &terms {
                            if i >= j {
                                push(i + c, j + c);
                            }
                        }
                    }
                }
            }
            OverlapKind::Stacked => {
                let b = sys.position_index(self.over.0, self.edge + 1);
                let a = sys.position_index(self.over.0, self.edge);
                let th = sys.theta_index(self.over.0, self.edge);
                for i in 0..3 {
                    for j in 0..=i {
                        push(b + i, b + j);
                        push(a + i, a + j);
                    }
                }
                for i in 0..3 {
                    for j in 0..3 {
                        push(b + i, a + j);
                    }
                }
                for i in 0..3 {
                    push(th, b + i);
                    push(th, a + i);
                }
                push(th, th);
            }
            OverlapKind::Vertical => {}
        }
    }

    pub fn hess_values(
        &self,
        sys: &System,
        x: &[f64],
        lambda: &[f64],
        push: &mut impl FnMut(f64),
    ) -> Result<(), RodError> {
        match self.kind {
            OverlapKind::Proximity => {
                let terms: Vec<(usize, f64)> = self.terms(sys).collect();
                for _ in 0..3 {
                    for &(i, wi) in &terms {
                        for &(j, wj) in &terms {
                            if i >= j {
                                push(2.0 * lambda[0] * wi * wj);
                            }
                        }
                    }
                }
            }
            OverlapKind::Stacked => {
                use crate::hyperdual::{material_frame, Real, D2};
                let r = &sys.rods[self.over.0];
                // Fails like the Jacobian for an unusable edge.
                let f = sys.edge_frame(x, self.over.0, self.edge)?;
                let e = f.t * f.len;
                let th = x[sys.theta_index(self.over.0, self.edge)];
                let v: [D2<4, 10>; 4] =
                    std::array::from_fn(|k| D2::var(if k < 3 { e[k] } else { th }, k));
                let (_, [_, _, _, m2]) = material_frame(
                    [v[0], v[1], v[2]],
                    v[3],
                    &r.src_t[self.edge],
                    &r.src_d1[self.edge],
                );
                // λ·(v − d m₂): only m₂ is not linear.
                let s = (m2[0].scale(lambda[0]) + m2[1].scale(lambda[1]) + m2[2].scale(lambda[2]))
                    .scale(-self.offset);
                for i in 0..3 {
                    for j in 0..=i {
                        push(s.hess(i, j));
                        push(s.hess(i, j));
                    }
                }
                for i in 0..3 {
                    for j in 0..3 {
                        push(-s.hess(i, j));
                    }
                }
                for i in 0..3 {
                    push(s.hess(3, i));
                    push(-s.hess(3, i));
                }
                push(s.hess(3, 3));
            }
            OverlapKind::Vertical => {}
        }
        Ok(())
    }
}
