//! Many rods over one flat variable vector.
//!
//! Variable layout: rods are concatenated in the order they were added. Rod
//! r's block starts at [`System::rod_offset`] and holds 4n+3 variables
//! (n = its number of edges):
//! `[x₀, y₀, z₀, x₁, y₁, z₁, …, xₙ, yₙ, zₙ, θ₀, θ₁, …, θₙ₋₁]`.
//!
//! Energy and gradient come from one pass over each rod, a chunk of edges at
//! a time in SIMD lanes ([`crate::energy::chunk`]; one buffer per evaluation).

use crate::constraints::{self, Item};
use crate::energy::clamp::{self, Clamp, ClampEnd};
use crate::energy::stencil_chain::EdgeRot;
use crate::energy::{self, bend, chunk, load, twist};
use crate::frame::{self, EdgeFault, EdgeFrame, V3};
use crate::hyperdual::{Real, D1};
use crate::{RodError, Stiffness};

/// Input description of one rod. Lengths: n+1 positions, n edges (n ≥ 3).
#[derive(Clone, Debug, PartialEq)]
pub struct RodSpec {
    /// n+1 vertex positions (m).
    pub positions: Vec<[f64; 3]>,
    /// n edge angles (rad): material frame angle from the reference director.
    pub theta: Vec<f64>,
    /// n source reference directors d̂₁ (the source tangent is the edge's
    /// tangent at construction). Projected ⟂ the tangent and normalised.
    pub directors: Vec<[f64; 3]>,
    /// n rest edge lengths |ē| (> 0); l̄ᵢ = |ēⁱ⁻¹| + |ēⁱ|.
    pub rest_lengths: Vec<f64>,
    pub stiffness: Stiffness,
    /// n−1 rest curvatures of vertices 1..n−1 in the layout of
    /// [`RodFrames::curvature`]; the bending takes the mean of the two
    /// halves as the vertex frame's rest curvature; `None` = 0.
    pub rest_curvature: Option<Vec<[f64; 4]>>,
    /// n−1 rest twists m̄ᵢ; `None` = 0.
    pub rest_twist: Option<Vec<f64>>,
    /// n+1 external vertex forces (N), potential −Σ f·x; `None` = none.
    pub vertex_loads: Option<Vec<[f64; 3]>>,
    /// n−1 references the reference twist is unwrapped against (e.g. saved
    /// from an earlier System). `None` = computed in (−π, π] at construction.
    pub reference_twist: Option<Vec<f64>>,
}

/// Energies in joules.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EnergyTerms {
    pub bend: f64,
    pub twist: f64,
    pub stretch: f64,
    pub load: f64,
    pub total: f64,
}

impl EnergyTerms {
    fn add(&mut self, o: &EnergyTerms) {
        self.bend += o.bend;
        self.twist += o.twist;
        self.stretch += o.stretch;
        self.load += o.load;
    }
    fn finish(mut self) -> Self {
        self.total = self.bend + self.twist + self.stretch + self.load;
        self
    }
}

/// Frames and strains of one rod at a given x.
#[derive(Clone, Debug, PartialEq)]
pub struct RodFrames {
    /// n unit tangents.
    pub tangents: Vec<[f64; 3]>,
    /// n reference directors (time-parallel transported from the sources).
    pub d1: Vec<[f64; 3]>,
    pub d2: Vec<[f64; 3]>,
    /// n material frames: m1 = width direction, m2 = panel normal.
    pub m1: Vec<[f64; 3]>,
    pub m2: Vec<[f64; 3]>,
    /// n−1 reference twists (unwrapped).
    pub reference_twist: Vec<f64>,
    /// n−1 twists mᵢ = θᵢ − θᵢ₋₁ + m_ref,ᵢ.
    pub twist: Vec<f64>,
    /// n−1 material curvatures [ωᵢ(1), ωᵢ(2), ωᵢ(1), ωᵢ(2)] in the vertex
    /// frame (edge i−1's turned by mᵢ/2; the halves agree, the layout is the
    /// per-edge one of earlier versions), dimensionless, as in the energy.
    pub curvature: Vec<[f64; 4]>,
    /// n−1 Voronoi lengths l̄ᵢ (from the rest lengths).
    pub voronoi_lengths: Vec<f64>,
}

#[derive(Clone, Debug)]
pub(crate) struct Rod {
    pub n: usize,
    pub offset: usize,
    pub stiffness: Stiffness,
    pub rest_len: Vec<f64>,
    pub inv_lbar: Vec<f64>,
    pub rest_curvature: Option<Vec<[f64; 4]>>,
    pub rest_twist: Option<Vec<f64>>,
    loads: Option<Vec<V3>>,
    pub src_t: Vec<V3>,
    pub src_d1: Vec<V3>,
    pub twist_ref: Vec<f64>,
    init_positions: Vec<[f64; 3]>,
    init_theta: Vec<f64>,
}

impl Rod {
    /// This rod's slice of `x` and its data, as the chunked energy pass reads them.
    pub(crate) fn input<'a>(&'a self, x: &'a [f64]) -> chunk::RodInput<'a> {
        chunk::RodInput {
            x: &x[self.offset..self.offset + 4 * self.n + 3],
            n: self.n,
            rest_len: &self.rest_len,
            inv_lbar: &self.inv_lbar,
            src_t: &self.src_t,
            src_d1: &self.src_d1,
            twist_ref: &self.twist_ref,
            rest_curvature: self.rest_curvature.as_deref(),
            rest_twist: self.rest_twist.as_deref(),
            stiffness: self.stiffness,
        }
    }

    /// Edge `j`'s frame and rotation data from this rod's slice `xr` of the
    /// variables (positions, then one angle per edge), with the checks of
    /// `EdgeFrame::new`.
    pub(crate) fn edge_rot(&self, xr: &[f64], j: usize) -> Result<EdgeRot, EdgeFault> {
        let p = &xr[3 * j..3 * j + 6];
        let e = V3::new(p[3] - p[0], p[4] - p[1], p[5] - p[2]);
        let theta = xr[3 * (self.n + 1) + j];
        EdgeRot::new(&e, self.rest_len[j], &self.src_t[j], &self.src_d1[j], theta)
    }
}

/// A set of rods, their energy, and the constraint rows posed on them.
#[derive(Clone, Debug, Default)]
pub struct System {
    pub(crate) rods: Vec<Rod>,
    n_vars: usize,
    pub(crate) items: Vec<Item>,
    n_rows: usize,
    jac_rows: Vec<usize>,
    jac_cols: Vec<usize>,
    /// Raw Jacobian entry k (in emission order) goes to entry `jac_map[k]`.
    jac_map: Vec<usize>,
    /// The Hessian's fixed sparsity (see [`crate::hessian`]).
    pub(crate) hess: crate::hessian::Pattern,
    /// Second-order clamps at end vertices (energy terms, see [`clamp`]).
    pub(crate) clamps: Vec<Clamp>,
}

#[inline]
fn v3(a: &[f64; 3]) -> V3 {
    V3::new(a[0], a[1], a[2])
}

#[inline]
fn add3(g: &mut [f64], v: usize, d: &V3) {
    g[3 * v] += d.x;
    g[3 * v + 1] += d.y;
    g[3 * v + 2] += d.z;
}

#[inline]
fn arr(v: &V3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

fn check_len(rod: usize, field: &'static str, expected: usize, got: usize) -> Result<(), RodError> {
    if expected == got {
        Ok(())
    } else {
        Err(RodError::LengthMismatch {
            rod,
            field,
            expected,
            got,
        })
    }
}

fn check_finite<'a>(
    rod: usize,
    field: &'static str,
    values: impl IntoIterator<Item = &'a f64>,
    per_entry: usize,
) -> Result<(), RodError> {
    for (k, &v) in values.into_iter().enumerate() {
        if !v.is_finite() {
            return Err(RodError::NonFiniteInput {
                rod,
                field,
                index: k / per_entry,
                value: v,
            });
        }
    }
    Ok(())
}

#[cold]
pub(crate) fn edge_error(rod: usize, edge: usize, fault: EdgeFault) -> RodError {
    match fault {
        EdgeFault::ZeroLength(length) => RodError::ZeroLengthEdge { rod, edge, length },
        EdgeFault::Reversed(opc) => RodError::TangentReversed {
            rod,
            edge,
            angle_deg: frame::reversed_angle_deg(opc),
        },
    }
}

impl System {
    pub fn new() -> Self {
        Self::default()
    }

    /// Validates `spec` and appends the rod; returns its index.
    pub fn add_rod(&mut self, spec: RodSpec) -> Result<usize, RodError> {
        let r = self.rods.len();
        let nv = spec.positions.len();
        if nv < 4 {
            return Err(RodError::TooFewEdges {
                rod: r,
                edges: nv.saturating_sub(1),
            });
        }
        let n = nv - 1;
        check_len(r, "theta", n, spec.theta.len())?;
        check_len(r, "directors", n, spec.directors.len())?;
        check_len(r, "rest_lengths", n, spec.rest_lengths.len())?;
        if let Some(v) = &spec.rest_curvature {
            check_len(r, "rest_curvature", n - 1, v.len())?;
        }
        if let Some(v) = &spec.rest_twist {
            check_len(r, "rest_twist", n - 1, v.len())?;
        }
        if let Some(v) = &spec.vertex_loads {
            check_len(r, "vertex_loads", n + 1, v.len())?;
        }
        if let Some(v) = &spec.reference_twist {
            check_len(r, "reference_twist", n - 1, v.len())?;
        }
        check_finite(r, "positions", spec.positions.iter().flatten(), 3)?;
        check_finite(r, "theta", &spec.theta, 1)?;
        check_finite(r, "directors", spec.directors.iter().flatten(), 3)?;
        check_finite(r, "rest_lengths", &spec.rest_lengths, 1)?;
        if let Some(v) = &spec.rest_curvature {
            check_finite(r, "rest_curvature", v.iter().flatten(), 4)?;
        }
        if let Some(v) = &spec.rest_twist {
            check_finite(r, "rest_twist", v, 1)?;
        }
        if let Some(v) = &spec.vertex_loads {
            check_finite(r, "vertex_loads", v.iter().flatten(), 3)?;
        }
        if let Some(v) = &spec.reference_twist {
            check_finite(r, "reference_twist", v, 1)?;
        }
        for (j, &l) in spec.rest_lengths.iter().enumerate() {
            if l <= 0.0 {
                return Err(RodError::NonPositiveRestLength {
                    rod: r,
                    edge: j,
                    value: l,
                });
            }
        }
        spec.stiffness.validate(r)?;

        let mut src_t = Vec::with_capacity(n);
        let mut src_d1 = Vec::with_capacity(n);
        for j in 0..n {
            let e = v3(&spec.positions[j + 1]) - v3(&spec.positions[j]);
            let len = e.norm();
            if len.is_nan() || len <= frame::ZERO_LENGTH_FRACTION * spec.rest_lengths[j] {
                return Err(RodError::ZeroLengthEdge {
                    rod: r,
                    edge: j,
                    length: len,
                });
            }
            let t = e / len;
            let d = frame::orthonormal_director(&v3(&spec.directors[j]), &t)
                .ok_or(RodError::DirectorParallelToTangent { rod: r, edge: j })?;
            src_t.push(t);
            src_d1.push(d);
        }
        let twist_ref = match &spec.reference_twist {
            Some(v) => v.clone(),
            None => (1..n)
                .map(|i| {
                    let f0 =
                        EdgeFrame::new(&(src_t[i - 1]), 1.0, &src_t[i - 1], &src_d1[i - 1], 0.0);
                    let f1 = EdgeFrame::new(&(src_t[i]), 1.0, &src_t[i], &src_d1[i], 0.0);
                    match (f0, f1) {
                        (Ok(f0), Ok(f1)) => frame::raw_reference_twist(&f0, &f1),
                        _ => 0.0,
                    }
                })
                .collect(),
        };
        let inv_lbar = (1..n)
            .map(|i| 1.0 / (spec.rest_lengths[i - 1] + spec.rest_lengths[i]))
            .collect();
        let rod = Rod {
            n,
            offset: self.n_vars,
            stiffness: spec.stiffness,
            rest_len: spec.rest_lengths,
            inv_lbar,
            rest_curvature: spec.rest_curvature,
            rest_twist: spec.rest_twist,
            loads: spec
                .vertex_loads
                .map(|v| v.iter().map(v3).collect::<Vec<_>>()),
            src_t,
            src_d1,
            twist_ref,
            init_positions: spec.positions,
            init_theta: spec.theta,
        };
        self.n_vars += 4 * n + 3;
        self.rods.push(rod);
        self.register_rod_hessian(r);
        Ok(r)
    }

    pub fn n_rods(&self) -> usize {
        self.rods.len()
    }

    pub fn n_vars(&self) -> usize {
        self.n_vars
    }

    /// Number of edges of `rod` (panics if out of range, like indexing).
    pub fn n_edges(&self, rod: usize) -> usize {
        self.rods[rod].n
    }

    /// First variable of `rod`'s block.
    pub fn rod_offset(&self, rod: usize) -> usize {
        self.rods[rod].offset
    }

    /// Index of the x-coordinate of `vertex` (y and z follow).
    pub fn position_index(&self, rod: usize, vertex: usize) -> usize {
        self.rods[rod].offset + 3 * vertex
    }

    /// Index of θ of `edge`.
    pub fn theta_index(&self, rod: usize, edge: usize) -> usize {
        let r = &self.rods[rod];
        r.offset + 3 * (r.n + 1) + edge
    }

    /// The variable vector packed from the specs.
    pub fn initial_x(&self) -> Vec<f64> {
        let mut x = Vec::with_capacity(self.n_vars);
        for r in &self.rods {
            x.extend(r.init_positions.iter().flatten());
            x.extend(&r.init_theta);
        }
        x
    }

    /// Current unwrap references of the reference twist of `rod` (n−1),
    /// e.g. to pass as [`RodSpec::reference_twist`] of a new System.
    pub fn twist_references(&self, rod: usize) -> &[f64] {
        &self.rods[rod].twist_ref
    }

    /// Source tangents and directors of `rod` (n each).
    pub fn sources(&self, rod: usize) -> (Vec<[f64; 3]>, Vec<[f64; 3]>) {
        let r = &self.rods[rod];
        (
            r.src_t.iter().map(arr).collect(),
            r.src_d1.iter().map(arr).collect(),
        )
    }

    pub(crate) fn check_rod(&self, rod: usize) -> Result<&Rod, RodError> {
        self.rods.get(rod).ok_or(RodError::RodOutOfRange {
            rod,
            n_rods: self.rods.len(),
        })
    }

    pub(crate) fn check_x(&self, x: &[f64]) -> Result<(), RodError> {
        buffer_len("x", self.n_vars, x.len())?;
        // No early exit: the scan compiles to SIMD code.
        if x.iter().fold(true, |ok, v| ok & v.is_finite()) {
            return Ok(());
        }
        let k = x.iter().position(|v| !v.is_finite()).unwrap_or(0);
        Err(self.locate_nonfinite(k, x[k]))
    }

    fn locate_nonfinite(&self, k: usize, value: f64) -> RodError {
        let r = self.rods.iter().rposition(|r| r.offset <= k).unwrap_or(0);
        let rod = &self.rods[r];
        let local = k - rod.offset;
        let np = 3 * (rod.n + 1);
        if local < np {
            RodError::NonFiniteVariable {
                rod: r,
                what: "position of vertex",
                index: local / 3,
                value,
            }
        } else {
            RodError::NonFiniteVariable {
                rod: r,
                what: "theta of edge",
                index: local - np,
                value,
            }
        }
    }

    /// Position of `vertex` of `rod` in x (x already validated).
    #[inline]
    pub(crate) fn pos(&self, x: &[f64], rod: usize, vertex: usize) -> V3 {
        let i = self.rods[rod].offset + 3 * vertex;
        V3::new(x[i], x[i + 1], x[i + 2])
    }

    /// Frame of one edge at x (x already length-checked).
    pub(crate) fn edge_frame(
        &self,
        x: &[f64],
        rod: usize,
        edge: usize,
    ) -> Result<EdgeFrame, RodError> {
        let r = &self.rods[rod];
        let e = self.pos(x, rod, edge + 1) - self.pos(x, rod, edge);
        let th = x[self.theta_index(rod, edge)];
        if !(e.iter().all(|v| v.is_finite()) && th.is_finite()) {
            return Err(RodError::NonFiniteVariable {
                rod,
                what: "variables of edge",
                index: edge,
                value: f64::NAN,
            });
        }
        EdgeFrame::new(&e, r.rest_len[edge], &r.src_t[edge], &r.src_d1[edge], th)
            .map_err(|f| edge_error(rod, edge, f))
    }

    /// Total energy at x.
    pub fn energy(&self, x: &[f64]) -> Result<EnergyTerms, RodError> {
        self.check_x(x)?;
        let mut total = EnergyTerms::default();
        let sc = &mut chunk::Scratch::new();
        for r in 0..self.rods.len() {
            total.add(&self.eval_rod::<false>(r, x, &mut [], sc)?);
        }
        for k in 0..self.clamps.len() {
            total.add(&self.clamp_terms(k, x, None)?);
        }
        Ok(total.finish())
    }

    /// Energy and its gradient (overwriting `grad`) in one pass.
    pub fn energy_gradient(&self, x: &[f64], grad: &mut [f64]) -> Result<EnergyTerms, RodError> {
        self.check_x(x)?;
        buffer_len("gradient buffer", self.n_vars, grad.len())?;
        let mut total = EnergyTerms::default();
        let sc = &mut chunk::Scratch::new();
        for r in 0..self.rods.len() {
            let rod = &self.rods[r];
            let g = &mut grad[rod.offset..rod.offset + 4 * rod.n + 3];
            total.add(&self.eval_rod::<true>(r, x, g, sc)?);
        }
        for k in 0..self.clamps.len() {
            total.add(&self.clamp_terms(k, x, Some(grad))?);
        }
        Ok(total.finish())
    }

    /// Energy of one rod's own vertices, for reports. Its clamps' half cells are
    /// left out (they are in [`energy`](Self::energy)): this is the energy of the
    /// rod's shape between its end vertices, which the shell stage's mesh of that
    /// shape is calibrated against.
    pub fn rod_energy(&self, x: &[f64], rod: usize) -> Result<EnergyTerms, RodError> {
        self.check_rod(rod)?;
        self.check_x(x)?;
        Ok(self
            .eval_rod::<false>(rod, x, &mut [], &mut chunk::Scratch::new())?
            .finish())
    }

    // ---- clamps --------------------------------------------------------------

    /// Clamps `end` of `rod` to the frame (`tangent`, `director`, `angle`): the
    /// clamp's material directors are c₁ = cos φ r + sin φ (d × r), c₂ = d × c₁,
    /// with d the normalised tangent and r the director projected ⟂ d and
    /// normalised. A second-order clamp acts at the end vertex, which the
    /// caller holds (bounds); the end edge and its angle stay free, coupled to
    /// the clamp frame through the end vertex's half Voronoi cell
    /// ([`clamp`]). Replaces an earlier clamp of the same end; returns the
    /// clamp's index.
    pub fn add_clamp(
        &mut self,
        rod: usize,
        end: ClampEnd,
        tangent: [f64; 3],
        director: [f64; 3],
        angle: f64,
    ) -> Result<usize, RodError> {
        self.check_rod(rod)?;
        let bad = |message: String| RodError::InvalidClamp { rod, message };
        let t = v3(&tangent);
        let tn = t.norm();
        if !(tn.is_finite() && tn > 0.0) {
            return Err(bad(format!(
                "tangent {tangent:?} must be finite and non-zero"
            )));
        }
        let t = t / tn;
        let d = frame::orthonormal_director(&v3(&director), &t).ok_or_else(|| {
            bad(format!(
                "director {director:?} must be finite, non-zero and not parallel to the tangent"
            ))
        })?;
        if !angle.is_finite() {
            return Err(bad(format!("angle {angle} must be finite")));
        }
        let c = Clamp {
            rod,
            end,
            tangent: t,
            director: d,
            angle,
        };
        let k = match self
            .clamps
            .iter()
            .position(|o| o.rod == rod && o.end == end)
        {
            // Same end, same edge: the Hessian pattern stands (the twist
            // continuation replaces every clamp at each step).
            Some(k) => {
                self.clamps[k] = c;
                k
            }
            None => {
                self.clamps.push(c);
                let k = self.clamps.len() - 1;
                self.register_clamp_hessian(k);
                k
            }
        };
        Ok(k)
    }

    /// Removes all clamps.
    pub fn clear_clamps(&mut self) {
        if self.clamps.is_empty() {
            return;
        }
        self.clamps.clear();
        self.rebuild_hessian_pattern();
    }

    pub fn n_clamps(&self) -> usize {
        self.clamps.len()
    }

    /// The gradient of the clamp terms alone (overwriting `grad`): minus the
    /// generalised forces the clamps exert, for support reactions.
    pub fn clamp_gradient(&self, x: &[f64], grad: &mut [f64]) -> Result<(), RodError> {
        self.check_x(x)?;
        buffer_len("gradient buffer", self.n_vars, grad.len())?;
        grad.fill(0.0);
        for k in 0..self.clamps.len() {
            self.clamp_terms(k, x, Some(grad))?;
        }
        Ok(())
    }

    /// The clamped edge of clamp `k` and its end vertices (a, a + 1).
    pub(crate) fn clamp_edge(&self, k: usize) -> usize {
        let c = &self.clamps[k];
        match c.end {
            ClampEnd::Start => 0,
            ClampEnd::End => self.rods[c.rod].n - 1,
        }
    }

    /// Clamp `k`'s (bending, twisting) energy as `T` over its edge's (e, θ).
    pub(crate) fn clamp_energy<T: Real>(&self, k: usize, x: &[f64]) -> Result<(T, T), RodError> {
        let c = &self.clamps[k];
        let j = self.clamp_edge(k);
        let rod = &self.rods[c.rod];
        let e = self.pos(x, c.rod, j + 1) - self.pos(x, c.rod, j);
        // The edge's own checks (zero length, reversed tangent) first.
        self.edge_frame(x, c.rod, j)?;
        clamp::energy(
            c,
            [e.x, e.y, e.z],
            x[self.theta_index(c.rod, j)],
            &rod.src_t[j],
            &rod.src_d1[j],
            rod.rest_len[j],
            rod.stiffness,
        )
        .map_err(|_| RodError::FoldedBack {
            rod: c.rod,
            vertex: if c.end == ClampEnd::Start { 0 } else { j + 1 },
        })
    }

    /// Clamp `k`'s energy terms; adds its gradient to `grad` when given.
    fn clamp_terms(
        &self,
        k: usize,
        x: &[f64],
        grad: Option<&mut [f64]>,
    ) -> Result<EnergyTerms, RodError> {
        let (bend, twist) = match grad {
            None => self.clamp_energy::<f64>(k, x)?,
            Some(g) => {
                let (b, t) = self.clamp_energy::<D1<4>>(k, x)?;
                let c = &self.clamps[k];
                let j = self.clamp_edge(k);
                let (ia, ib) = (
                    self.position_index(c.rod, j),
                    self.position_index(c.rod, j + 1),
                );
                for a in 0..3 {
                    let d = b.g[a] + t.g[a];
                    g[ia + a] -= d;
                    g[ib + a] += d;
                }
                g[self.theta_index(c.rod, j)] += b.g[3] + t.g[3];
                (b.v, t.v)
            }
        };
        Ok(EnergyTerms {
            bend,
            twist,
            ..Default::default()
        })
    }

    /// One rod's energy; with GRAD, writes its gradient block `g` (4n+3).
    fn eval_rod<const GRAD: bool>(
        &self,
        r: usize,
        x: &[f64],
        g: &mut [f64],
        sc: &mut chunk::Scratch,
    ) -> Result<EnergyTerms, RodError> {
        let rod = &self.rods[r];
        let input = rod.input(x);
        let xr = input.x;
        let [bend, twist, stretch] =
            chunk::rod_terms(&input, if GRAD { Some(&mut *g) } else { None }, sc).map_err(|f| {
                match f {
                    chunk::Fault::Edge(j, f) => edge_error(r, j, f),
                    chunk::Fault::Folded(i) => RodError::FoldedBack { rod: r, vertex: i },
                }
            })?;
        let mut terms = EnergyTerms {
            bend,
            twist,
            stretch,
            ..Default::default()
        };
        if let Some(f) = &rod.loads {
            for (v, fv) in f.iter().enumerate() {
                let p = V3::new(xr[3 * v], xr[3 * v + 1], xr[3 * v + 2]);
                terms.load += load::vertex(&p, fv);
                if GRAD {
                    add3(g, v, &(-fv));
                }
            }
        }
        Ok(terms)
    }

    /// Frames, twists and curvatures of one rod at x.
    pub fn frames(&self, x: &[f64], rod: usize) -> Result<RodFrames, RodError> {
        self.check_rod(rod)?;
        self.check_x(x)?;
        let rd = &self.rods[rod];
        let n = rd.n;
        let fr = (0..n)
            .map(|j| self.edge_frame(x, rod, j))
            .collect::<Result<Vec<_>, _>>()?;
        let mut out = RodFrames {
            tangents: fr.iter().map(|f| arr(&f.t)).collect(),
            d1: fr.iter().map(|f| arr(&f.d1)).collect(),
            d2: fr.iter().map(|f| arr(&f.d2)).collect(),
            m1: fr.iter().map(|f| arr(&f.m1)).collect(),
            m2: fr.iter().map(|f| arr(&f.m2)).collect(),
            reference_twist: Vec::with_capacity(n - 1),
            twist: Vec::with_capacity(n - 1),
            curvature: Vec::with_capacity(n - 1),
            voronoi_lengths: rd.inv_lbar.iter().map(|v| 1.0 / v).collect(),
        };
        for i in 1..n {
            let (f0, f1) = (&fr[i - 1], &fr[i]);
            let opc = 1.0 + f0.t.dot(&f1.t);
            if opc.is_nan() || opc <= frame::FOLD_TOLERANCE {
                return Err(RodError::FoldedBack { rod, vertex: i });
            }
            let kb = energy::curvature_binormal(&f0.t.cross(&f1.t), 1.0 / opc);
            let mref = frame::unwrap_near(frame::raw_reference_twist(f0, f1), rd.twist_ref[i - 1]);
            let th0 = x[self.theta_index(rod, i - 1)];
            let th1 = x[self.theta_index(rod, i)];
            out.reference_twist.push(mref);
            out.twist.push(twist::twist(th0, th1, mref));
            out.curvature
                .push(bend::curvatures(&kb, f0, out.twist[i - 1]));
        }
        Ok(out)
    }

    /// Sources := current (t, d₁); unwrap references := current reference
    /// twists. θ is unchanged, so energy and material frames are unchanged.
    pub fn reanchor(&mut self, x: &[f64]) -> Result<(), RodError> {
        self.check_x(x)?;
        let all = (0..self.rods.len())
            .map(|r| self.frames(x, r))
            .collect::<Result<Vec<_>, _>>()?;
        for (rod, f) in self.rods.iter_mut().zip(all) {
            rod.src_t = f.tangents.iter().map(v3).collect();
            rod.src_d1 = f.d1.iter().map(v3).collect();
            rod.twist_ref = f.reference_twist;
        }
        Ok(())
    }

    /// Largest angle (rad) between any tangent and its source; NaN if x is
    /// not finite or has the wrong length.
    pub fn max_source_angle(&self, x: &[f64]) -> f64 {
        if x.len() != self.n_vars {
            return f64::NAN;
        }
        let mut worst: f64 = 0.0;
        for (r, rod) in self.rods.iter().enumerate() {
            for j in 0..rod.n {
                let e = self.pos(x, r, j + 1) - self.pos(x, r, j);
                let c = rod.src_t[j].dot(&e) / e.norm(); // NaN for a zero-length edge
                                                         // atan2 form stays accurate near 0° and 180°.
                let a = rod.src_t[j].cross(&e).norm().atan2(rod.src_t[j].dot(&e));
                if c.is_nan() || a.is_nan() {
                    return f64::NAN;
                }
                worst = worst.max(a);
            }
        }
        worst
    }

    // ---- constraints -------------------------------------------------------

    /// Removes all constraint rows.
    pub fn clear_constraints(&mut self) {
        self.items.clear();
        self.n_rows = 0;
        self.jac_rows.clear();
        self.jac_cols.clear();
        self.jac_map.clear();
        self.clear_item_hessian();
    }

    fn push_item(&mut self, item: Item) -> std::ops::Range<usize> {
        let start = self.n_rows;
        let rows = item.n_rows();
        let mut raw: Vec<(usize, usize)> = Vec::new();
        item.jac_cols(self, &mut |row, col| raw.push((row, col)));
        // Merge duplicate (row, col) entries of this item, first appearance first.
        let mut uniq: Vec<(usize, usize)> = Vec::new();
        for &rc in &raw {
            let k = match uniq.iter().position(|u| *u == rc) {
                Some(k) => k,
                None => {
                    uniq.push(rc);
                    uniq.len() - 1
                }
            };
            self.jac_map.push(self.jac_rows.len() + k);
        }
        for (row, col) in uniq {
            self.jac_rows.push(start + row);
            self.jac_cols.push(col);
        }
        self.n_rows += rows;
        self.register_item_hessian(&item);
        self.items.push(item);
        start..start + rows
    }

    /// Rows |eⱼ|² − |ēⱼ|² = 0 for `edges` of `rod`; returns the row range.
    pub fn add_edge_lengths(
        &mut self,
        rod: usize,
        edges: std::ops::Range<usize>,
    ) -> Result<std::ops::Range<usize>, RodError> {
        let n = self.check_rod(rod)?.n;
        if edges.start > edges.end || edges.end > n {
            return Err(RodError::EdgeRangeInvalid {
                rod,
                start: edges.start,
                end: edges.end,
                n_edges: n,
            });
        }
        let start = self.n_rows;
        for j in edges {
            let rest = self.rods[rod].rest_len[j];
            self.push_item(Item::EdgeLength(constraints::edge_length::EdgeLength {
                rod,
                edge: j,
                rest_sq: rest * rest,
            }));
        }
        Ok(start..self.n_rows)
    }

    /// Row normal·(x_b − x_a) = 0 (normal normalised); returns the row.
    pub fn add_plane(
        &mut self,
        rod: usize,
        a: usize,
        b: usize,
        normal: [f64; 3],
    ) -> Result<usize, RodError> {
        let item = constraints::plane::Plane::new(self, rod, a, b, normal)?;
        Ok(self.push_item(Item::Plane(item)).start)
    }

    /// Overlap coupling between (rod, vertex) `over` and `under`, with
    /// v = x_over − x_under and offset d > 0: Stacked gives 3 rows
    /// v − d·m₂ with m₂ the panel normal of the over rod at edge
    /// e = vertex (e = n − 1 for the last vertex), Vertical 3 rows v − d·ẑ,
    /// Proximity 1 row |v|² − d². Errors for a bad index, d ≤ 0 or a vertex
    /// coupled with itself.
    pub fn add_overlap(
        &mut self,
        kind: crate::OverlapKind,
        over: (usize, usize),
        under: (usize, usize),
        offset: f64,
    ) -> Result<std::ops::Range<usize>, RodError> {
        use constraints::overlap::Overlap;
        let o = Overlap::vertex_point(self, over.0, over.1)?;
        let u = Overlap::vertex_point(self, under.0, under.1)?;
        self.add_overlap_at(kind, o, u, offset)
    }

    /// The same between points (rod, edge, s) of the centrelines,
    /// p = (1 − s) x_e + s x_{e+1}, s ∈ [0, 1]; Stacked uses m₂ of the over
    /// point's edge.
    pub fn add_overlap_at(
        &mut self,
        kind: crate::OverlapKind,
        over: constraints::overlap::RodPoint,
        under: constraints::overlap::RodPoint,
        offset: f64,
    ) -> Result<std::ops::Range<usize>, RodError> {
        let item = constraints::overlap::Overlap::new(self, kind, over, under, offset)?;
        Ok(self.push_item(Item::Overlap(item)))
    }

    pub fn n_constraints(&self) -> usize {
        self.n_rows
    }

    /// Constraint values at x into `out` (length [`n_constraints`](Self::n_constraints)).
    pub fn constraint_values(&self, x: &[f64], out: &mut [f64]) -> Result<(), RodError> {
        self.check_x(x)?;
        buffer_len("constraint buffer", self.n_rows, out.len())?;
        let mut row = 0;
        for item in &self.items {
            let k = item.n_rows();
            item.values(self, x, &mut out[row..row + k])?;
            row += k;
        }
        Ok(())
    }

    /// (rows, cols) of the Jacobian's nonzeros; fixed when constraints are added.
    pub fn jacobian_structure(&self) -> (Vec<usize>, Vec<usize>) {
        (self.jac_rows.clone(), self.jac_cols.clone())
    }

    /// Number of Jacobian nonzeros.
    pub fn jacobian_nnz(&self) -> usize {
        self.jac_rows.len()
    }

    /// Jacobian values at x, in the order of [`jacobian_structure`](Self::jacobian_structure).
    pub fn jacobian_values(&self, x: &[f64], out: &mut [f64]) -> Result<(), RodError> {
        self.check_x(x)?;
        buffer_len("Jacobian buffer", self.jac_rows.len(), out.len())?;
        out.fill(0.0);
        let mut k = 0;
        for item in &self.items {
            item.jac_values(self, x, &mut |v| {
                out[self.jac_map[k]] += v;
                k += 1;
            })?;
        }
        Ok(())
    }
}

/// A caller's buffer `what` must hold `expected` values.
fn buffer_len(what: &'static str, expected: usize, got: usize) -> Result<(), RodError> {
    if got != expected {
        return Err(RodError::WrongVectorLength {
            what,
            expected,
            got,
        });
    }
    Ok(())
}
