//! Overlap couplings "over > under" (Stage III) between a point of each
//! centreline at a fixed fraction s ∈ [0, 1] along an edge e (a vertex is
//! s = 0, or s = 1 on the last edge), p = Σ wᵢ xᵢ on the cubic through the
//! vertices e − 1 … e + 2 ([`point_weights`]), with v = p_over − p_under and
//! offset d > 0:
//! - [`OverlapKind::Stacked`]: v − d·m₂ = 0 (3 rows), m₂ the panel normal of
//!   the over rod. This is the regular form of the paper's degenerate pair
//!   |v|² = d², v·m₂ = d.
//! - [`OverlapKind::Vertical`]: v − d·ẑ = 0 (3 rows).
//! - [`OverlapKind::Proximity`]: |v|² − d² = 0 (1 row).
//!
//! For Stacked, m₂ is the over rod's normal at the coupled point: the m₂ of
//! the two edges whose midpoints bracket the point, blended linearly along
//! the rod and normalised ([`normal_stencil`]). The edge's own m₂ (constant
//! along the edge) would turn the offset by half an edge's worth of the
//! frame's rotation at an edge end: first order in the edge length, and
//! 0.2 m offsets on panels twisting 1.3 rad/m moved by centimetres with the
//! edge count. A vertex v < n is the point (v, 0); the last vertex is
//! (n − 1, 1).

use crate::energy::stencil::edge_dual;
use crate::frame::V3;
use crate::hyperdual::{lift3, Real, D1, D2, R3};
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
    /// Stacked: the over rod's normal blends the m₂ of edges j and j + 1
    /// with weights 1 − a and a.
    normal: (usize, f64),
}

/// (j, a): the point at s along edge `edge` of a rod with n ≥ 2 edges lies
/// between the midpoints of edges j and j + 1, a of the way (clamped to the
/// first and last midpoints).
pub(crate) fn normal_stencil(n: usize, edge: usize, s: f64) -> (usize, f64) {
    let sigma = edge as f64 + s - 0.5;
    let j = (sigma.max(0.0).floor() as usize).min(n - 2);
    (j, (sigma - j as f64).clamp(0.0, 1.0))
}

/// Local variables of the normal: (e_j, θ_j, e_{j+1}, θ_{j+1}) → the 11
/// columns x_j, x_{j+1}, x_{j+2}, θ_j, θ_{j+1}: ∂/∂x_j = −∂/∂e_j,
/// ∂/∂x_{j+1} = ∂/∂e_j − ∂/∂e_{j+1}, ∂/∂x_{j+2} = ∂/∂e_{j+1}.
const NORMAL_COLS: usize = 11;

fn normal_chain(local: &[f64; 8]) -> [f64; NORMAL_COLS] {
    let mut out = [0.0; NORMAL_COLS];
    for c in 0..3 {
        out[c] = -local[c];
        out[3 + c] = local[c] - local[4 + c];
        out[6 + c] = local[4 + c];
    }
    out[9] = local[3];
    out[10] = local[7];
    out
}

/// (vertex, weight) of the point at fraction s along edge `edge` of a rod with
/// `n` edges: on the cubic through the four vertices edge−1 … edge+2 at equal
/// spacing (the edges are held at their equal rest lengths), one vertex fewer at
/// a rod's end edge. The chord (1 − s) x_e + s x_{e+1} is off the curve by
/// s(1 − s)h²κ/2, up to ~1 cm on the case studies' coarse meshes, and that
/// error moves with where s falls, so the couplings' offsets, and the shapes,
/// would converge unevenly with the edge count. Weights 0 are left out: at
/// s = 0 or 1 the point is the vertex.
pub(crate) fn point_weights(n: usize, edge: usize, s: f64) -> Vec<(usize, f64)> {
    // Lagrange weights of the nodes `first`, first + 1, … at t = s + edge − first.
    let first = edge.saturating_sub(1).min(n.saturating_sub(3));
    let last = (first + 3).min(n);
    let t = s + (edge - first) as f64;
    (first..=last)
        .map(|v| {
            let i = (v - first) as f64;
            let w = (first..=last)
                .filter(|&u| u != v)
                .map(|u| {
                    let j = (u - first) as f64;
                    (t - j) / (i - j)
                })
                .product::<f64>();
            (v, w)
        })
        .filter(|w| w.1 != 0.0)
        .collect()
}

/// The number types the stacked coupling's normal is evaluated in ([`Overlap::normal`]).
trait Normal: Real {
    fn normal(o: &Overlap, sys: &System, x: &[f64]) -> Result<R3<Self>, RodError>;
}

impl Normal for f64 {
    fn normal(o: &Overlap, sys: &System, x: &[f64]) -> Result<R3<f64>, RodError> {
        o.normal_from(|edge, first| o.edge_m2::<f64>(sys, x, edge, first))
    }
}

impl Normal for D1<8> {
    fn normal(o: &Overlap, sys: &System, x: &[f64]) -> Result<R3<Self>, RodError> {
        o.normal_from(|edge, first| o.edge_m2::<D1<8>>(sys, x, edge, first))
    }
}

impl Normal for D2<8, 36> {
    fn normal(o: &Overlap, sys: &System, x: &[f64]) -> Result<R3<Self>, RodError> {
        o.normal_from(|edge, first| Ok(lift3(&o.edge_m2::<D2<4, 10>>(sys, x, edge, 0)?, first)))
    }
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
        let n_of = |rod: usize| sys.rods[rod].n;
        let (over_w, under_w) = (
            point_weights(n_of(over.0), over.1, over.2),
            point_weights(n_of(under.0), under.1, under.2),
        );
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
        let n_over = n_of(over.0);
        if kind == OverlapKind::Stacked && n_over < 2 {
            return Err(RodError::InvalidConstraint {
                message: format!(
                    "a stacked overlap needs the over rod {} to have at least 2 edges, it has {n_over}",
                    over.0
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
            normal: if n_over >= 2 {
                normal_stencil(n_over, over.1, over.2)
            } else {
                (0, 0.0)
            },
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

    /// Global indices of the normal's 11 columns (see [`normal_chain`]).
    fn normal_cols(&self, sys: &System) -> [usize; NORMAL_COLS] {
        let (rod, j) = (self.over.0, self.normal.0);
        let mut out = [0; NORMAL_COLS];
        for v in 0..3 {
            let i = sys.position_index(rod, j + v);
            for c in 0..3 {
                out[3 * v + c] = i + c;
            }
        }
        out[9] = sys.theta_index(rod, j);
        out[10] = sys.theta_index(rod, j + 1);
        out
    }

    /// Edge `edge` of the over rod: its m₂ at x as `T`, its (e, θ) the
    /// variables `first`..`first` + 4 (f64: the value), the frame through the
    /// time-parallel transport from its source.
    fn edge_m2<T: Real>(
        &self,
        sys: &System,
        x: &[f64],
        edge: usize,
        first: usize,
    ) -> Result<R3<T>, RodError> {
        let rod = self.over.0;
        let r = &sys.rods[rod];
        // Fails like the values for an unusable edge.
        let f = sys.edge_frame(x, rod, edge)?;
        let e = f.t * f.len;
        let th = x[sys.theta_index(rod, edge)];
        let (_, [_, _, _, m2], _) = edge_dual::<T>(
            [e[0], e[1], e[2]],
            th,
            &r.src_t[edge],
            &r.src_d1[edge],
            first,
        );
        Ok(m2)
    }

    /// The over rod's unit normal at the coupled point from the m₂ of the two
    /// edges (j, j + 1) that bracket it, as `edge_m2(edge, first)` gives them:
    /// each over its own (e, θ) numbered from `first` (0 for j, 4 for j + 1).
    fn normal_from<T: Real>(
        &self,
        edge_m2: impl Fn(usize, usize) -> Result<R3<T>, RodError>,
    ) -> Result<R3<T>, RodError> {
        let (j, a) = self.normal;
        let (ma, mb) = (edge_m2(j, 0)?, edge_m2(j + 1, 4)?);
        let m: R3<T> = std::array::from_fn(|k| ma[k].scale(1.0 - a) + mb[k].scale(a));
        let inv = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt().recip();
        Ok(std::array::from_fn(|k| m[k] * inv))
    }

    /// The normal's value (f64), or as duals over (e_j, θ_j, e_{j+1}, θ_{j+1})
    /// of first order (`D1<8>`, for the Jacobian) or second (`D2<8, 36>`, for
    /// the Hessian: each edge's frame over its own four variables, then lifted).
    fn normal<T: Normal>(&self, sys: &System, x: &[f64]) -> Result<R3<T>, RodError> {
        T::normal(self, sys, x)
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
                let m = self.normal::<f64>(sys, x)?;
                for k in 0..3 {
                    out[k] = v[k] - d * m[k];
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

    /// Stacked row k: the point terms (k-th component), then the normal's 11
    /// columns. Vertical row k: the point terms. Proximity: the point terms (3
    /// each).
    pub fn jac_cols(&self, sys: &System, push: &mut impl FnMut(usize, usize)) {
        let terms: Vec<(usize, f64)> = self.terms(sys).collect();
        match self.kind {
            OverlapKind::Stacked => {
                let cols = self.normal_cols(sys);
                for k in 0..3 {
                    for &(i, _) in &terms {
                        push(k, i + k);
                    }
                    for &c in &cols {
                        push(k, c);
                    }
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
                let m = self.normal::<D1<8>>(sys, x)?;
                for mk in &m {
                    for (_, w) in self.terms(sys) {
                        push(w);
                    }
                    for g in normal_chain(&mk.g) {
                        push(-self.offset * g);
                    }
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
                let cols = self.normal_cols(sys);
                for p in 0..NORMAL_COLS {
                    for q in 0..=p {
                        push(cols[p], cols[q]);
                    }
                }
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
                // λ·(v − d m̂): only m̂ is not linear.
                let m = self.normal::<D2<8, 36>>(sys, x)?;
                let s = (m[0].scale(lambda[0]) + m[1].scale(lambda[1]) + m[2].scale(lambda[2]))
                    .scale(-self.offset);
                // H over the 11 columns = T H Tᵀ, T the chain of normal_chain.
                let rows: [[f64; NORMAL_COLS]; 8] =
                    std::array::from_fn(|a| normal_chain(&std::array::from_fn(|b| s.hess(a, b))));
                let full: [[f64; NORMAL_COLS]; NORMAL_COLS] =
                    std::array::from_fn(|q| normal_chain(&std::array::from_fn(|a| rows[a][q])));
                for (p, row) in full.iter().enumerate() {
                    for &v in &row[..=p] {
                        push(v);
                    }
                }
            }
            OverlapKind::Vertical => {}
        }
        Ok(())
    }
}
