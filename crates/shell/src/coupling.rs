//! Coupling springs between two points of the mesh: the Stage III overlap
//! couplings kept in the shell stage (without them the panels spring apart).
//! A point is a vertex or a weighted mean of two (a place along a mesh
//! edge), so that a coupling sits where the rod stages coupled, not at the
//! vertex that happens to be nearest.

use crate::error::ShellError;
use crate::framed_coupling::{self, Slots};
use crate::hessian::HessianStructure;
use crate::mesh::V3;
use crate::real::{element_hessian, Dual, Real};
use crate::vec3::{cst3, dot, norm, norm2, scale, sub};

/// What a coupling holds, for d = p_a − p_b.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CouplingKind {
    /// d = v (a fixed world vector, e.g. the Stage III offset of a
    /// *stacked* or *vertical* overlap): E = ½ k |d − v|².
    Vector(V3),
    /// |d| = δ (*proximity*): E = ½ k (|d| − δ)².
    Distance(f64),
    /// d = l₁ t̂ + l₂ b̂ + l₃ n̂: the offset `local` held in the frame of the
    /// over panel at the vertices `frame` = [P, Q, R, S]
    /// ([`crate::framed_coupling`]), turning with the panel as the rod's
    /// stacked coupling does. `vector` is the offset it was made with (world),
    /// for the order push. Made by [`Coupling::framed`].
    Framed {
        vector: V3,
        local: [f64; 3],
        frame: [usize; 4],
    },
}

/// Most distinct vertices of a framed coupling: two per point, four of the frame.
const FRAMED: usize = 8;

/// (stencil, slots, positions padded to [`FRAMED`], local offset) of a framed coupling.
type FramedInputs = (Vec<usize>, Slots, [[f64; 3]; FRAMED], [f64; 3]);

/// A point of the mesh: w₀ x_{i₀} + w₁ x_{i₁} (weights summing to one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    pub ids: [usize; 2],
    pub weights: [f64; 2],
}

impl Point {
    /// Vertex `i` itself.
    pub fn vertex(i: usize) -> Self {
        Point {
            ids: [i, i],
            weights: [1.0, 0.0],
        }
    }

    /// (1 − s) x_i + s x_j.
    pub fn between(i: usize, j: usize, s: f64) -> Self {
        Point {
            ids: [i, j],
            weights: [1.0 - s, s],
        }
    }

    /// The point's position.
    pub fn at(&self, x: &[V3]) -> V3 {
        x[self.ids[0]] * self.weights[0] + x[self.ids[1]] * self.weights[1]
    }

    /// The vertex of the larger weight.
    pub fn nearest(&self) -> usize {
        if self.weights[1] > self.weights[0] {
            self.ids[1]
        } else {
            self.ids[0]
        }
    }
}

/// A stiff spring between the points `a` and `b` (global vertex ids).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coupling {
    pub a: Point,
    pub b: Point,
    pub kind: CouplingKind,
    /// Spring stiffness k (N/m); `None` = the simulation's default.
    pub stiffness: Option<f64>,
}

/// d = Σ wᵢ x_{idᵢ} over distinct vertices (b's weights negated, a vertex in
/// both points counted once): at most four terms, `len` of them used.
#[derive(Debug, Clone, Copy)]
struct Terms {
    ids: [usize; 4],
    w: [f64; 4],
    len: usize,
}

impl Coupling {
    /// A coupling of the points `a` and `b` holding `kind`.
    pub fn new(a: Point, b: Point, kind: CouplingKind) -> Self {
        Coupling {
            a,
            b,
            kind,
            stiffness: None,
        }
    }

    /// A coupling of vertices a and b holding x_a − x_b = v.
    pub fn vector(a: usize, b: usize, v: V3) -> Self {
        Self::new(Point::vertex(a), Point::vertex(b), CouplingKind::Vector(v))
    }

    /// A coupling of vertices a and b holding |x_a − x_b| = d.
    pub fn distance(a: usize, b: usize, d: f64) -> Self {
        Self::new(
            Point::vertex(a),
            Point::vertex(b),
            CouplingKind::Distance(d),
        )
    }

    /// A coupling of the points `a` and `b` holding the offset `vector`
    /// (world, at positions `x`) in the over panel's frame at `frame` =
    /// [P, Q, R, S] (t = x_Q − x_P along the panel, x_S − x_R across it).
    pub fn framed(
        a: Point,
        b: Point,
        vector: V3,
        frame: [usize; 4],
        x: &[V3],
    ) -> Result<Self, ShellError> {
        if let Some(&i) = frame.iter().find(|&&i| i >= x.len()) {
            return Err(ShellError::IndexOutOfRange {
                index: i,
                len: x.len(),
            });
        }
        let at = |i: usize| [x[i].x, x[i].y, x[i].z];
        let Some(axes) =
            framed_coupling::axes(at(frame[0]), at(frame[1]), at(frame[2]), at(frame[3]))
        else {
            return Err(ShellError::InvalidInput(format!(
                "coupling frame {frame:?}: its vertices span no plane (t = x_Q - x_P or (x_Q - x_P) x (x_S - x_R) is zero)"
            )));
        };
        let v = [vector.x, vector.y, vector.z];
        let local = axes.map(|e| dot(e, v));
        Ok(Self::new(
            a,
            b,
            CouplingKind::Framed {
                vector,
                local,
                frame,
            },
        ))
    }

    /// The distinct vertices of a framed coupling and where its terms sit.
    fn framed_slots(&self, frame: &[usize; 4]) -> (Vec<usize>, Slots) {
        let t = self.terms();
        let mut ids: Vec<usize> = t.ids[..t.len].to_vec();
        let mut slot = |i: usize| match ids.iter().position(|&j| j == i) {
            Some(k) => k,
            None => {
                ids.push(i);
                ids.len() - 1
            }
        };
        let f = frame.map(&mut slot);
        let mut d = [(0, 0.0); 4];
        for (m, slot) in d.iter_mut().enumerate().take(t.len) {
            *slot = (m, t.w[m]);
        }
        (
            ids,
            Slots {
                d,
                d_len: t.len,
                frame: f,
            },
        )
    }

    /// A framed coupling's stencil, its slots, its points' positions (padded
    /// to [`FRAMED`]) and its local offset; `None` for the other kinds.
    fn framed_inputs(&self, x: &[V3]) -> Option<FramedInputs> {
        let CouplingKind::Framed { local, frame, .. } = self.kind else {
            return None;
        };
        let (ids, slots) = self.framed_slots(&frame);
        let mut y = [[0.0; 3]; FRAMED];
        for (m, &i) in ids.iter().enumerate() {
            y[m] = [x[i].x, x[i].y, x[i].z];
        }
        Some((ids, slots, y, local))
    }

    /// E and ∂E/∂x over the stencil of a framed coupling.
    fn framed_gradient(&self, x: &[V3], k: f64) -> Option<(f64, Vec<usize>, [[f64; 3]; FRAMED])> {
        let (ids, slots, y, local) = self.framed_inputs(x)?;
        let (e, g) = framed_coupling::energy_gradient(&y, &slots, local, k)?;
        Some((e, ids, g))
    }

    /// The framed coupling's Hessian over its stencil (3m × 3m).
    fn framed_hessian(&self, x: &[V3], k: f64) -> Option<Vec<Vec<f64>>> {
        let (ids, slots, y, local) = self.framed_inputs(x)?;
        let h = element_hessian::<FRAMED, { 3 * FRAMED }>(
            &y,
            |yd: &[[Dual<{ 3 * FRAMED }>; 3]; FRAMED]| {
                framed_coupling::energy_gradient(yd, &slots, local, k).map(|(_, g)| g)
            },
        )?;
        let m = 3 * ids.len();
        Some((0..m).map(|i| h[i][..m].to_vec()).collect())
    }

    fn terms(&self) -> Terms {
        let mut t = Terms {
            ids: [0; 4],
            w: [0.0; 4],
            len: 0,
        };
        let raw = [
            (self.a.ids[0], self.a.weights[0]),
            (self.a.ids[1], self.a.weights[1]),
            (self.b.ids[0], -self.b.weights[0]),
            (self.b.ids[1], -self.b.weights[1]),
        ];
        for (i, w) in raw {
            match t.ids[..t.len].iter().position(|&j| j == i) {
                Some(k) => t.w[k] += w,
                None => {
                    t.ids[t.len] = i;
                    t.w[t.len] = w;
                    t.len += 1;
                }
            }
        }
        t
    }

    /// The distinct vertices the coupling acts on (its Hessian stencil).
    pub fn stencil(&self) -> Vec<usize> {
        if let CouplingKind::Framed { frame, .. } = self.kind {
            return self.framed_slots(&frame).0;
        }
        let t = self.terms();
        t.ids[..t.len].to_vec()
    }

    /// Checks the ids against `n` vertices, the weights and the kind.
    pub fn validate(&self, n: usize) -> Result<(), ShellError> {
        for p in [&self.a, &self.b] {
            for &i in &p.ids {
                if i >= n {
                    return Err(ShellError::IndexOutOfRange { index: i, len: n });
                }
            }
            let sum = p.weights[0] + p.weights[1];
            if !(p.weights.iter().all(|w| w.is_finite()) && (sum - 1.0).abs() <= 1e-9) {
                return Err(ShellError::InvalidInput(format!(
                    "coupling point weights must be finite and sum to 1, got {:?}",
                    p.weights
                )));
            }
        }
        let t = self.terms();
        if t.w[..t.len].iter().all(|w| w.abs() <= 1e-12) {
            return Err(ShellError::InvalidInput(format!(
                "coupling of a point with itself (vertices {:?})",
                self.a.ids
            )));
        }
        match self.kind {
            CouplingKind::Vector(v) if !(v.x.is_finite() && v.y.is_finite() && v.z.is_finite()) => {
                Err(ShellError::NonFinite {
                    what: "coupling vector".into(),
                })
            }
            CouplingKind::Distance(d) if !(d.is_finite() && d >= 0.0) => Err(
                ShellError::InvalidInput(format!("coupling distance must be >= 0, got {d}")),
            ),
            CouplingKind::Framed {
                vector,
                local,
                frame,
            } => {
                if let Some(&i) = frame.iter().find(|&&i| i >= n) {
                    return Err(ShellError::IndexOutOfRange { index: i, len: n });
                }
                if !(vector.iter().chain(&local).all(|v| v.is_finite())) {
                    return Err(ShellError::NonFinite {
                        what: "coupling vector".into(),
                    });
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }

    /// d = p_a − p_b.
    fn difference(&self, x: &[V3]) -> V3 {
        self.a.at(x) - self.b.at(x)
    }

    /// E and ∂E/∂d with stiffness `k`, d as a plain array.
    #[inline(always)]
    fn gradient_raw<S: Real>(&self, v: [S; 3], k: f64) -> (S, [S; 3]) {
        match self.kind {
            // framed couplings go through framed_gradient; their meshed vector here
            CouplingKind::Vector(r) | CouplingKind::Framed { vector: r, .. } => {
                let d = sub(v, cst3([r.x, r.y, r.z]));
                (norm2(d) * (0.5 * k), scale(d, S::cst(k)))
            }
            CouplingKind::Distance(d) => {
                let l = norm(v);
                let s = l - d;
                let g = if l.val() > 0.0 {
                    scale(v, s * k / l)
                } else {
                    [S::cst(0.0); 3]
                };
                (s * s * (0.5 * k), g)
            }
        }
    }

    /// Energy with stiffness `k`.
    pub fn energy(&self, x: &[V3], k: f64) -> f64 {
        if matches!(self.kind, CouplingKind::Framed { .. }) {
            return self.framed_gradient(x, k).map_or(f64::INFINITY, |g| g.0);
        }
        let d = self.difference(x);
        self.gradient_raw([d.x, d.y, d.z], k).0
    }

    /// Adds ∂E/∂x with stiffness `k` (∂E/∂x_i = wᵢ ∂E/∂d); returns E.
    pub fn add_gradient(&self, x: &[V3], k: f64, grad: &mut [V3]) -> f64 {
        if matches!(self.kind, CouplingKind::Framed { .. }) {
            let Some((e, ids, g)) = self.framed_gradient(x, k) else {
                return f64::INFINITY; // a collapsed frame: no valid state
            };
            for (m, &i) in ids.iter().enumerate() {
                grad[i] += V3::new(g[m][0], g[m][1], g[m][2]);
            }
            return e;
        }
        let d = self.difference(x);
        let (e, g) = self.gradient_raw([d.x, d.y, d.z], k);
        let g = V3::new(g[0], g[1], g[2]);
        let t = self.terms();
        for m in 0..t.len {
            grad[t.ids[m]] += g * t.w[m];
        }
        e
    }

    /// ∂²E/∂d² (3 × 3) with stiffness `k`; `None` for a distance coupling
    /// at zero length.
    fn hessian_d(&self, x: &[V3], k: f64) -> Option<[[f64; 3]; 3]> {
        let d = self.difference(x);
        if matches!(self.kind, CouplingKind::Distance(_)) && d.norm() == 0.0 {
            return None;
        }
        element_hessian::<1, 3>(&[[d.x, d.y, d.z]], |y| Some([self.gradient_raw(y[0], k).1]))
    }

    /// The Hessian over the distinct vertices of [`Coupling::stencil`]
    /// (blocks wᵢ wⱼ ∂²E/∂d², row-major 3·len × 3·len); `None` as
    /// [`Coupling::hessian_d`].
    pub fn hessian(&self, x: &[V3], k: f64) -> Option<Vec<Vec<f64>>> {
        if matches!(self.kind, CouplingKind::Framed { .. }) {
            return self.framed_hessian(x, k);
        }
        let h = self.hessian_d(x, k)?;
        let t = self.terms();
        let mut out = vec![vec![0.0; 3 * t.len]; 3 * t.len];
        for a in 0..t.len {
            for b in 0..t.len {
                for p in 0..3 {
                    for q in 0..3 {
                        out[3 * a + p][3 * b + q] = t.w[a] * t.w[b] * h[p][q];
                    }
                }
            }
        }
        Some(out)
    }

    /// Adds the Hessian into `values` laid out by `s`; false when a block of
    /// the stencil is not in the structure.
    pub fn add_hessian(&self, x: &[V3], k: f64, s: &HessianStructure, values: &mut [f64]) -> bool {
        if matches!(self.kind, CouplingKind::Framed { .. }) {
            let Some(h) = self.framed_hessian(x, k) else {
                return true;
            };
            let ids = self.stencil();
            return add_blocks(&ids, |a, b, p, q| h[3 * a + p][3 * b + q], s, values);
        }
        let Some(h) = self.hessian_d(x, k) else {
            return true;
        };
        let t = self.terms();
        add_blocks(
            &t.ids[..t.len],
            |a, b, p, q| t.w[a] * t.w[b] * h[p][q],
            s,
            values,
        )
    }

    /// Adds a bound of the coupling's stiffness per vertex (the Hessian rows'
    /// absolute sums: k (1 + |1 − δ/|d||) |wᵢ| Σⱼ |wⱼ|) into `bound`.
    pub fn add_stiffness_bound(&self, x: &[V3], k: f64, bound: &mut [f64]) {
        if matches!(self.kind, CouplingKind::Framed { .. }) {
            // the Hessian's rows' absolute sums themselves (its frame terms
            // scale with the offset over the frame's edges)
            if let Some(h) = self.framed_hessian(x, k) {
                for (m, &i) in self.stencil().iter().enumerate() {
                    let row = (0..3).map(|p| h[3 * m + p].iter().map(|v| v.abs()).sum::<f64>());
                    bound[i] += row.fold(0.0, f64::max);
                }
            }
            return;
        }
        let extra = match self.kind {
            CouplingKind::Vector(_) | CouplingKind::Framed { .. } => 0.0,
            CouplingKind::Distance(d) => {
                let l = self.difference(x).norm();
                if l > 0.0 {
                    ((l - d) / l).abs()
                } else {
                    1.0
                }
            }
        };
        let t = self.terms();
        let total: f64 = t.w[..t.len].iter().map(|w| w.abs()).sum();
        for m in 0..t.len {
            bound[t.ids[m]] += k * (1.0 + extra) * t.w[m].abs() * total;
        }
    }

    /// Constraint violation (m): |d − v| or ||d| − δ|.
    pub fn violation(&self, x: &[V3]) -> f64 {
        let v = self.difference(x);
        match self.kind {
            CouplingKind::Vector(r) => (v - r).norm(),
            CouplingKind::Distance(d) => (v.norm() - d).abs(),
            CouplingKind::Framed { .. } => self
                .framed_gradient(x, 2.0)
                .map_or(f64::INFINITY, |(e, _, _)| e.sqrt()),
        }
    }
}

/// Adds the blocks h(a, b, p, q) of a stencil `ids` into `values`: one
/// element per block pair (a vertex block alone, or an off-diagonal pair
/// with zero diagonal blocks), so any stencil size goes through the one
/// fixed-size `add_element`; false when a block is not in the structure.
#[allow(clippy::needless_range_loop)] // fills (p, 3 + q) and (3 + q, p) together
fn add_blocks(
    ids: &[usize],
    h: impl Fn(usize, usize, usize, usize) -> f64,
    s: &HessianStructure,
    values: &mut [f64],
) -> bool {
    for a in 0..ids.len() {
        let diag: [[f64; 3]; 3] = std::array::from_fn(|p| std::array::from_fn(|q| h(a, a, p, q)));
        if !s.add_element_unprojected(&[ids[a]], &diag, 1.0, values) {
            return false;
        }
        for b in 0..a {
            let mut off = [[0.0; 6]; 6];
            for p in 0..3 {
                for q in 0..3 {
                    let v = h(a, b, p, q);
                    off[p][3 + q] = v;
                    off[3 + q][p] = v;
                }
            }
            if !s.add_element_unprojected(&[ids[a], ids[b]], &off, 1.0, values) {
                return false;
            }
        }
    }
    true
}
