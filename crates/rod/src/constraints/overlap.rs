//! Overlap couplings "over > under" (physics.md §3, Stage III), with
//! v = x_over − x_under and offset d > 0:
//! - [`OverlapKind::Stacked`]: v − d·m₂ = 0 (3 rows), m₂ the panel normal of
//!   the over rod. This is the regular form of the paper's degenerate pair
//!   |v|² = d², v·m₂ = d.
//! - [`OverlapKind::Vertical`]: v − d·ẑ = 0 (3 rows).
//! - [`OverlapKind::Proximity`]: |v|² − d² = 0 (1 row).
//!
//! For Stacked, m₂ is taken at the over rod's edge e = vertex when
//! vertex < n, else e = n − 1 (the last edge): the edge starting at the
//! vertex, so m₂ depends on that vertex's own position and never averages.

use crate::frame::V3;
use crate::{RodError, System};

/// Kind of overlap coupling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum OverlapKind {
    Stacked,
    Vertical,
    Proximity,
}

#[derive(Clone, Debug)]
pub(crate) struct Overlap {
    kind: OverlapKind,
    over: (usize, usize),
    under: (usize, usize),
    offset: f64,
    /// Edge of the over rod whose m₂ is used (Stacked).
    edge: usize,
}

impl Overlap {
    pub fn new(
        sys: &System,
        kind: OverlapKind,
        over: (usize, usize),
        under: (usize, usize),
        offset: f64,
    ) -> Result<Self, RodError> {
        for (rod, v) in [over, under] {
            let n = sys.check_rod(rod)?.n;
            if v > n {
                return Err(RodError::VertexOutOfRange {
                    rod,
                    vertex: v,
                    n_vertices: n + 1,
                });
            }
        }
        if !(offset.is_finite() && offset > 0.0) {
            return Err(RodError::InvalidConstraint {
                message: format!("overlap offset must be finite and > 0, got {offset}"),
            });
        }
        if over == under {
            return Err(RodError::InvalidConstraint {
                message: format!(
                    "overlap couples vertex {} of rod {} with itself",
                    over.1, over.0
                ),
            });
        }
        let n = sys.n_edges(over.0);
        Ok(Self {
            kind,
            over,
            under,
            offset,
            edge: over.1.min(n - 1),
        })
    }

    pub fn n_rows(&self) -> usize {
        match self.kind {
            OverlapKind::Stacked | OverlapKind::Vertical => 3,
            OverlapKind::Proximity => 1,
        }
    }

    fn v(&self, sys: &System, x: &[f64]) -> V3 {
        sys.pos(x, self.over.0, self.over.1) - sys.pos(x, self.under.0, self.under.1)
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

    /// Stacked row k: over_k, under_k, x_{e+1} (3), x_e (3), θ_e.
    /// Vertical row k: over_k, under_k. Proximity: over (3), under (3).
    pub fn jac_cols(&self, sys: &System, push: &mut impl FnMut(usize, usize)) {
        let o = sys.position_index(self.over.0, self.over.1);
        let u = sys.position_index(self.under.0, self.under.1);
        match self.kind {
            OverlapKind::Stacked => {
                let b = sys.position_index(self.over.0, self.edge + 1);
                let a = sys.position_index(self.over.0, self.edge);
                let th = sys.theta_index(self.over.0, self.edge);
                for k in 0..3 {
                    push(k, o + k);
                    push(k, u + k);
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
                    push(k, o + k);
                    push(k, u + k);
                }
            }
            OverlapKind::Proximity => {
                for c in 0..3 {
                    push(0, o + c);
                }
                for c in 0..3 {
                    push(0, u + c);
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
                    push(1.0);
                    push(-1.0);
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
                    push(1.0);
                    push(-1.0);
                }
            }
            OverlapKind::Proximity => {
                let v = self.v(sys, x) * 2.0;
                for c in 0..3 {
                    push(v[c]);
                }
                for c in 0..3 {
                    push(-v[c]);
                }
            }
        }
        Ok(())
    }

    /// Proximity: ∂²|v|² over (over, under). Stacked: −d ∂²m₂ over the over
    /// edge's (x_{e+1}, x_e, θ_e), m₂ through the time-parallel transport.
    /// Vertical is linear.
    pub fn hess_cols(&self, sys: &System, push: &mut impl FnMut(usize, usize)) {
        match self.kind {
            OverlapKind::Proximity => {
                let o = sys.position_index(self.over.0, self.over.1);
                let u = sys.position_index(self.under.0, self.under.1);
                crate::constraints::difference_square_cols(o, u, push);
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
                crate::constraints::difference_square_values(lambda[0], push);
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
