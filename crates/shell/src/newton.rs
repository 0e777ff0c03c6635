//! Static equilibrium by Newton's method on the shell's potential with the
//! log-barrier contact ([`crate::contact::barrier`]): every iterate
//! intersection-free and with the faces apart by construction.
//!
//! One iteration, from intersection-free positions x with forces f = −∇Π:
//!
//! 1. H = ∇²Π: the exact Hessians of the elastic terms and couplings, the
//!    repulsion's Gauss–Newton part k∇d∇dᵀ and each active barrier pair's
//!    exact Hessian projected to positive semi-definite
//!    ([`crate::contact::barrier::project_psd`]), over the free coordinates,
//!    in a sparse lower triangle.
//! 2. Direction p from H p = f by a sparse Cholesky factorisation (faer:
//!    AMD ordering, supernodal LLᵀ, symbolic part once per structure). Where
//!    H is not positive definite it is assembled again with the repulsion's
//!    Gauss–Newton part k∇d∇dᵀ (its −k(δ − d)∇²d is indefinite at every
//!    contact), and where that is not either (the elastic terms are not
//!    convex far from equilibrium: compressed membranes, strongly bent
//!    hinges) with every element Hessian projected to positive
//!    semi-definite (its negative eigenvalues clamped, IPC's projected
//!    Newton; the couplings, quadratic, exact), and only if that is still
//!    singular shifted by τ D, τ tenfold from 10⁻⁸, D = |diag| (each
//!    coordinate relative to its own stiffness: the couplings are ~10³
//!    stiffer than the bending). A positive definite matrix makes p a
//!    descent direction; at a stable equilibrium H itself is positive
//!    definite and the steps are Newton's (quadratic convergence).
//!
//!    **Contacts ahead** (with `contacts_ahead`). H only holds the repulsion
//!    pairs in range at x, so a long step of a soft mode (strips sliding
//!    through each other's width) runs into faces H knows nothing of: the
//!    time of impact caps it and Armijo halves it 4–6 times. Where the time
//!    of impact t* of x → x + p is below 1, the vertex–triangle candidates
//!    out of range at x (d ≥ δ) whose linearised distance d + t*∇d·p is in
//!    range enter the model with ½k(δ − d − ∇d·q)², the repulsion's own
//!    energy with d linearised at x, and the direction is solved again:
//!    (M + Σ k∇d∇dᵀ) q = f − Σ k(d − δ)∇d, M the matrix p came from (same
//!    shift). The model is convex and its gradient at q = 0 is −f, so q is
//!    a descent direction of Π, kept only if −f·q < 0; it goes through the
//!    same time of impact and line search as p (every iterate stays
//!    intersection-free with the faces apart), and the energy, forces and
//!    Hessian of Π are unchanged: the model changes the direction, not what
//!    is minimised. Near a solution the step is not capped and the
//!    iteration is Newton's.
//! 3. Line search: α₀ = min(1, t*), t* the conservative time of impact of
//!    the step x → x + p (additive CCD keeping every barrier pair outside its
//!    offset and every other pair of different panels from crossing), then
//!    halving until Armijo Π(x + αp) ≤ Π(x) + 10⁻⁴ α ∇Π·p holds. Where Π
//!    changes by less than its round-off (near the solution, where a step
//!    lowers Π by ~|f|²/k ≪ 10⁻¹² Π) a step is accepted if it lowers the
//!    residual instead.
//! 4. Stop when the residual (largest net force on a free vertex, barrier
//!    forces included) is at most the tolerance.
//! 5. Stop as stalled when [`STALL_WINDOW`] iterations in a row made no
//!    progress: the potential not below its lowest value by more than its
//!    round-off (cumulatively, from the last iterate that lowered it by
//!    more), and the residual not below its lowest value. The line search
//!    accepts steps that lower Π by less than its round-off, so a solve that
//!    is stuck (a residual floor above the tolerance, a contact it cannot
//!    balance) would otherwise go on to `max_iterations` with the residual
//!    wandering. The solve then ends at the iterate of lowest residual since
//!    the potential last fell.
//!
//! Bounded: at most `max_iterations` iterations, 12 shifts per iteration,
//! 40 halvings per line search, [`STALL_WINDOW`] iterations without
//! progress, and `poll` (called every iteration) may stop it.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
    SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};

use crate::contact::repulsion::distance_gradient;
use crate::error::ShellError;
use crate::hessian::HessianStructure;
use crate::mesh::V3;
use crate::simulation::Simulation;

/// Options of [`solve`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonOptions {
    /// Most iterations.
    pub max_iterations: usize,
    /// Residual (N) at which the solve stops.
    pub tolerance: f64,
    /// Whether the repulsion enters with its full Hessian
    /// k∇d∇dᵀ − k(δ − d)∇²d (else its Gauss–Newton part k∇d∇dᵀ).
    pub repulsion_curvature: bool,
    /// Whether a direction whose step the time of impact cuts short is solved
    /// again with the contacts that step reaches (module docs, 2.).
    pub contacts_ahead: bool,
}

/// Why [`solve`] stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NewtonStatus {
    /// Residual at most the tolerance.
    Converged,
    /// `max_iterations` reached.
    MaxIterations,
    /// No step length passed the line search.
    LineSearchFailed,
    /// No shift made the matrix positive definite.
    Factorisation,
    /// `poll` returned false.
    Stopped,
    /// [`STALL_WINDOW`] iterations without progress (module docs, 5.).
    Stalled,
}

impl NewtonStatus {
    /// A short name.
    pub fn name(self) -> &'static str {
        match self {
            NewtonStatus::Converged => "converged",
            NewtonStatus::MaxIterations => "max_iterations",
            NewtonStatus::LineSearchFailed => "line_search_failed",
            NewtonStatus::Factorisation => "factorisation_failed",
            NewtonStatus::Stopped => "stopped",
            NewtonStatus::Stalled => "stalled",
        }
    }
}

/// One iteration's state, for `poll`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct NewtonIteration {
    pub iteration: usize,
    /// Potential (J).
    pub energy: f64,
    /// Largest net force on a free vertex (N).
    pub residual: f64,
    /// Step length of the last accepted step.
    pub step: f64,
    /// Shift τ of the last factorisation.
    pub shift: f64,
    /// Which matrix the last step used: 0 exact, 1 with the repulsion's
    /// Gauss–Newton part, 3 that shifted by τ ≤ 10⁻², 2 projected.
    pub matrix: u8,
}

/// What [`solve`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonReport {
    pub status: NewtonStatus,
    pub iterations: usize,
    pub residual_before: f64,
    pub residual: f64,
    pub energy_before: f64,
    pub energy: f64,
    /// Potential evaluations in the line searches.
    pub evaluations: usize,
    /// Trial points rejected (Armijo or crossing).
    pub rejected: usize,
    /// Steps shortened by the time of impact.
    pub impact_limited: usize,
    /// Iterations whose exact Hessian was not positive definite (projected).
    pub projected: usize,
    /// Of them, iterations that needed a shift as well.
    pub shifted: usize,
    /// Iterations solved again with a larger shift after a failed line search
    /// ([`RESCUE_SHIFTS`]).
    pub rescued: usize,
    /// Numeric factorisations.
    pub factorisations: usize,
    /// Hessian structures built (1 + rebuilds for new contact pairs).
    pub structures: usize,
    /// Contact pairs ahead taken into the directions (module docs, 2.), summed
    /// over the iterations.
    pub ahead_pairs: usize,
    /// Stored lower-triangle entries of the last matrix (free coordinates).
    pub matrix_nonzeros: usize,
    /// Barrier pairs still below their gap at the end.
    pub lowered_pairs: usize,
    /// Contact pairs of the model at the end: vertex–triangle candidates
    /// and barrier edge pairs.
    pub contact_pairs: usize,
    /// Of them, barrier pairs in range (d < offset + d̂).
    pub active_pairs: usize,
    /// Wall seconds in the Hessian assembly (with structure builds), the
    /// factorisations and solves, the time-of-impact queries and the line
    /// searches' evaluations.
    pub seconds: [f64; 4],
}

/// The free-coordinate lower triangle of a [`HessianStructure`] in CSC,
/// with the symbolic Cholesky factorisation.
struct Matrix {
    structure: HessianStructure,
    symbolic: SymbolicSparseColMat<usize>,
    llt: SymbolicCholesky<usize>,
    /// CSC position of each structure slot (usize::MAX: a fixed coordinate).
    position: Vec<usize>,
    /// CSC position of each free coordinate's diagonal.
    diagonal: Vec<usize>,
    values: Vec<f64>,
    slot_values: Vec<f64>,
    /// The shifted values being factored.
    work: Vec<f64>,
    /// The last factorisation's values, and the kept factor's.
    trial: Vec<f64>,
    kept: Vec<f64>,
    scratch: MemBuffer,
}

fn shell_err(what: &str, e: impl std::fmt::Debug) -> ShellError {
    ShellError::InvalidInput(format!("static Newton solve: {what}: {e:?}"))
}

impl Matrix {
    fn new(structure: HessianStructure, free: &[usize], n_free: usize) -> Result<Self, ShellError> {
        let (rows, cols) = structure.entries();
        let mut entries: Vec<(usize, usize, usize)> = Vec::with_capacity(rows.len());
        for (slot, (&r, &c)) in rows.iter().zip(&cols).enumerate() {
            let (fr, fc) = (free[r], free[c]);
            if fr != usize::MAX && fc != usize::MAX {
                entries.push((fc, fr, slot));
            }
        }
        // by column, then row: two stable counting sorts (rows, then columns),
        // O(entries) where a comparison sort of the 10⁵ entries was a tenth of
        // the solve's one structure build
        let by_row = stable_order(&entries, n_free, |e| e.1, (0..entries.len()).collect());
        let order = stable_order(&entries, n_free, |e| e.0, by_row);
        let entries: Vec<(usize, usize, usize)> = order.into_iter().map(|k| entries[k]).collect();
        let mut col_ptr = vec![0usize; n_free + 1];
        let mut row_idx = Vec::with_capacity(entries.len());
        let mut position = vec![usize::MAX; rows.len()];
        let mut diagonal = vec![usize::MAX; n_free];
        for (k, &(c, r, slot)) in entries.iter().enumerate() {
            col_ptr[c + 1] += 1;
            row_idx.push(r);
            position[slot] = k;
            if r == c {
                diagonal[c] = k;
            }
        }
        for c in 0..n_free {
            col_ptr[c + 1] += col_ptr[c];
        }
        if diagonal.contains(&usize::MAX) {
            return Err(shell_err(
                "structure",
                "a free coordinate without a diagonal",
            ));
        }
        let symbolic = SymbolicSparseColMat::new_checked(n_free, n_free, col_ptr, None, row_idx);
        // Supernodal always: faer's flop-ratio rule picks the simplicial
        // factorisation for these meshes, 2.6-3.9x slower per factorisation
        // (gridshell: 7.5 against 29 ms; trefoil: 4.9 against 12.7 ms).
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
            ..Default::default()
        };
        let llt = factorize_symbolic_cholesky(
            symbolic.as_ref(),
            Side::Lower,
            SymmetricOrdering::Amd,
            params,
        )
        .map_err(|e| shell_err("symbolic factorisation", e))?;
        let nnz = entries.len();
        let slots = structure.nnz();
        let scratch = MemBuffer::new(
            llt.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default())
                .or(llt.solve_in_place_scratch::<f64>(1, Par::Seq)),
        );
        Ok(Matrix {
            structure,
            symbolic,
            llt,
            position,
            diagonal,
            values: vec![0.0; nnz],
            slot_values: vec![0.0; slots],
            work: Vec::new(),
            trial: Vec::new(),
            kept: Vec::new(),
            scratch,
        })
    }

    /// Loads the free part of `slot_values`.
    fn load(&mut self) {
        let Matrix {
            position,
            values,
            slot_values,
            ..
        } = self;
        free_values_into(position, slot_values, values);
    }

    /// |diagonal| of the loaded matrix (the shift's scale), kept positive.
    fn diagonal_scale(&self) -> Vec<f64> {
        self.diagonal
            .iter()
            .map(|&p| self.values[p].abs().max(f64::MIN_POSITIVE))
            .collect()
    }

    /// Cholesky of the loaded matrix + τ·scale into [`Matrix::trial`]; true
    /// if it is positive definite. [`Matrix::keep`] makes it the factor
    /// [`Matrix::solve`] uses.
    fn factor(&mut self, tau: f64, scale: &[f64]) -> bool {
        self.factor_shifted(None, tau, scale)
    }

    /// [`Matrix::factor`] of free values `v` (CSC) instead of the loaded ones.
    fn factor_values(&mut self, v: &[f64], tau: f64, scale: &[f64]) -> bool {
        self.factor_shifted(Some(v), tau, scale)
    }

    fn factor_shifted(&mut self, v: Option<&[f64]>, tau: f64, scale: &[f64]) -> bool {
        // The buffers (shifted values, the factor's values, faer's scratch) are
        // kept across factorisations: the factor alone is 10⁵-10⁶ values, and a
        // fresh zeroed allocation per factorisation cost as much as a tenth of it.
        let Matrix {
            symbolic,
            llt,
            diagonal,
            values,
            work,
            trial,
            scratch,
            ..
        } = self;
        work.clear();
        work.extend_from_slice(v.unwrap_or(values));
        if tau > 0.0 {
            for (&p, &d) in diagonal.iter().zip(scale) {
                work[p] += tau * d;
            }
        }
        let m = SparseColMatRef::new(symbolic.as_ref(), work);
        trial.resize(llt.len_val(), 0.0);
        llt.factorize_numeric_llt(
            trial,
            m,
            Side::Lower,
            Default::default(),
            Par::Seq,
            MemStack::new(scratch),
            Default::default(),
        )
        .is_ok()
    }

    /// Makes the last successful [`Matrix::factor`] the one solved with.
    fn keep(&mut self) {
        std::mem::swap(&mut self.trial, &mut self.kept);
    }

    /// Solves L Lᵀ p = b in place with the kept factor, or with the last
    /// trial factor (`trial`).
    fn solve(&mut self, trial: bool, b: &mut [f64]) {
        let Matrix {
            llt,
            trial: t,
            kept,
            scratch,
            ..
        } = self;
        let n = b.len();
        LltRef::new(llt, if trial { t } else { kept }).solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(b, n, 1),
            Par::Seq,
            MemStack::new(scratch),
        );
    }
}

/// `order` (indices into `items`) stably sorted by `key` (< `n`).
fn stable_order<T>(
    items: &[T],
    n: usize,
    key: impl Fn(&T) -> usize,
    order: Vec<usize>,
) -> Vec<usize> {
    let mut start = vec![0usize; n + 1];
    for &k in &order {
        start[key(&items[k]) + 1] += 1;
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    let mut out = vec![0; order.len()];
    for k in order {
        let c = &mut start[key(&items[k])];
        out[*c] = k;
        *c += 1;
    }
    out
}

/// The free part of structure values `slots`, in CSC, into `out`.
fn free_values_into(position: &[usize], slots: &[f64], out: &mut [f64]) {
    out.iter_mut().for_each(|v| *v = 0.0);
    for (&p, &v) in position.iter().zip(slots) {
        if p != usize::MAX {
            out[p] += v;
        }
    }
}

/// The Hessian at `x` into `m` (rebuilding its structure if an active pair
/// lies outside it), loaded on the free coordinates.
fn assemble(
    sim: &Simulation,
    x: &[V3],
    m: &mut Matrix,
    repulsion_curvature: bool,
    free: &[usize],
    n_free: usize,
    report: &mut NewtonReport,
) -> Result<(), ShellError> {
    for attempt in 0..2 {
        let dropped = sim.hessian_values(
            x,
            &m.structure,
            1.0,
            &[],
            &[],
            &[],
            repulsion_curvature,
            &mut m.slot_values,
        )?;
        if dropped == 0 {
            m.load();
            report.matrix_nonzeros = m.values.len();
            return Ok(());
        }
        if attempt == 0 {
            report.structures += 1;
            *m = Matrix::new(sim.hessian_structure(&[], &[])?, free, n_free)?;
        }
    }
    Err(shell_err(
        "structure",
        "active pairs outside a fresh structure",
    ))
}

/// A vertex–triangle pair out of the repulsion's range at the iterate that
/// the direction's linearised distance puts into it (module docs, 2.).
struct Ahead {
    ids: [usize; 4],
    /// d − δ > 0 at the iterate.
    clearance: f64,
    /// ∇d at the iterate.
    grad: [V3; 4],
}

/// The vertex–triangle candidates of the repulsion out of its range at `x`:
/// each with d − δ and ∇d.
fn out_of_range(sim: &Simulation, x: &[V3], vertex_panel: &[usize]) -> Vec<Ahead> {
    let Some(r) = sim.repulsion() else {
        return Vec::new();
    };
    let tris = sim.mesh().triangles();
    let tp = sim.mesh().triangle_panels();
    sim.proximity_pairs()
        .iter()
        .filter(|&&(v, t)| !r.is_excluded(v, t))
        .filter_map(|&(v, t)| {
            let tri = tris[t];
            let (d, grad, _) = distance_gradient(&x[v], [&x[tri[0]], &x[tri[1]], &x[tri[2]]])?;
            let clearance = d - r.delta(vertex_panel[v], tp[t]);
            (clearance >= 0.0).then_some(Ahead {
                ids: [v, tri[0], tri[1], tri[2]],
                clearance,
                grad,
            })
        })
        .collect()
}

/// Whether the linearised distance d + ∇d·p of pair `a` along the step
/// `dx` is inside the repulsion's range.
fn enters(a: &Ahead, dx: &[V3]) -> bool {
    let along: f64 = a.ids.iter().zip(&a.grad).map(|(&i, g)| g.dot(&dx[i])).sum();
    a.clearance + along < 0.0
}

/// k∇d∇dᵀ over a pair's 12 coordinates.
fn gauss_newton_block(k: f64, g: &[V3; 4]) -> [[f64; 12]; 12] {
    std::array::from_fn(|i| std::array::from_fn(|j| k * g[i / 3][i % 3] * g[j / 3][j % 3]))
}

/// Free coordinate index of each of the 3n coordinates (usize::MAX: fixed).
fn free_map(fixed: &[bool]) -> (Vec<usize>, usize) {
    let mut map = vec![usize::MAX; 3 * fixed.len()];
    let mut k = 0;
    for (i, &f) in fixed.iter().enumerate() {
        if !f {
            for c in 0..3 {
                map[3 * i + c] = k;
                k += 1;
            }
        }
    }
    (map, k)
}

/// The smallest τ of first, 10·first, … ≤ max(first, [`MAX_SMALL_SHIFT`]) for
/// which `m` + τ·scale factors, its factor kept in `m`; `None` if none does.
/// `first` is tried first (after a shifted step it is a tenth of that shift and
/// mostly factors), the rest by bisection: adding τ·scale (a positive diagonal)
/// to a positive definite matrix keeps it so, so the τ that factor are the ones
/// from the smallest up, and bisection finds the one the tenfold search from
/// `first` would, in ⌈log₂⌉ of its factorisations (7 → 4 on the trefoil's first
/// iteration).
fn smallest_shift(
    m: &mut Matrix,
    first: f64,
    scale: &[f64],
    report: &mut NewtonReport,
) -> Option<f64> {
    let mut grid = Vec::new();
    let mut t = first;
    while t <= MAX_SMALL_SHIFT.max(first) {
        grid.push(t);
        t *= 10.0;
    }
    first_that(&grid, |t| {
        report.factorisations += 1;
        let ok = m.factor(t, scale);
        if ok {
            m.keep();
        }
        ok
    })
    .map(|k| grid[k])
}

/// The index of the first of `grid` that passes `test`, for a test that fails
/// below some point of the grid and passes from there on: `grid[0]` first,
/// then bisection. The last passing call is at the returned index.
fn first_that(grid: &[f64], mut test: impl FnMut(f64) -> bool) -> Option<usize> {
    if grid.is_empty() {
        return None;
    }
    if test(grid[0]) {
        return Some(0);
    }
    // grid[..lo] fail; hi the smallest index known to pass
    let (mut lo, mut hi) = (1, None::<usize>);
    let mut top = grid.len();
    while lo < top {
        let mid = lo + (top - lo) / 2;
        if test(grid[mid]) {
            hi = Some(mid);
            top = mid;
        } else {
            lo = mid + 1;
        }
    }
    hi
}

fn residual(f: &[V3]) -> f64 {
    let r = f.iter().map(|v| v.norm()).fold(0.0, f64::max);
    if r.is_finite() {
        r
    } else {
        f64::INFINITY
    }
}

/// Relative round-off allowance of the potential in the line search.
const ENERGY_ROUND_OFF: f64 = 1e-11;
const ARMIJO: f64 = 1e-4;
const MAX_HALVINGS: usize = 40;
const MAX_SHIFTS: usize = 12;
const FIRST_SHIFT: f64 = 1e-8;
/// Largest shift τ tried on the unprojected matrix before projecting.
const MAX_SMALL_SHIFT: f64 = 1e-2;
/// Shifts τ (relative to the diagonal) with which an iteration whose line
/// search failed is solved again, in turn, before the solve gives up: a
/// larger shift turns the direction towards the forces and shortens it, so
/// that a step along it lowers the potential before it meets a contact or
/// the round-off. On the braided strips 0.22 m apart an ill-conditioned
/// Newton direction (every trial point rose or crossed, down to 2⁻⁴⁰ of it)
/// ended the solve at 10⁴ N from a steady descent.
const RESCUE_SHIFTS: [f64; 4] = [1e-1, 1e0, 1e1, 1e2];
/// Iterations in a row without progress (module docs, 5.) after which the
/// solve stops as [`NewtonStatus::Stalled`]. What carries over from one
/// iteration to the next besides the positions is the Levenberg–Marquardt
/// shift: after a step shifted by the largest small shift (10⁻²) the next
/// ones start from a tenth of the last, down to 10⁻⁸, and then the exact
/// matrix again: log₁₀(10⁻²/10⁻⁸) + 1 = 7 iterations. A window that long has
/// been through every matrix the fallback chain would use from where the
/// progress stopped.
pub const STALL_WINDOW: usize = 7;

/// Progress of the iterates (module docs, 5.).
struct Progress {
    /// Potential at the last iterate that lowered it by more than its round-off.
    energy: f64,
    /// Lowest residual so far.
    residual: f64,
    /// Last iteration with progress.
    at: usize,
    /// Lowest residual since the potential last fell, and its iterate.
    window_residual: f64,
    window_x: Vec<V3>,
}

impl Progress {
    fn new(energy: f64, residual: f64, x: &[V3]) -> Self {
        Progress {
            energy,
            residual,
            at: 0,
            window_residual: residual,
            window_x: x.to_vec(),
        }
    }

    /// Records iterate `it`; true if it made progress.
    fn update(&mut self, it: usize, energy: f64, residual: f64, x: &[V3]) -> bool {
        let mut made = false;
        if energy < self.energy - ENERGY_ROUND_OFF * self.energy.abs() {
            self.energy = energy;
            self.window_residual = f64::INFINITY;
            made = true;
        }
        if residual < self.residual {
            self.residual = residual;
            made = true;
        }
        if residual < self.window_residual {
            self.window_residual = residual;
            self.window_x.clear();
            self.window_x.extend_from_slice(x);
        }
        if made {
            self.at = it;
        }
        made
    }
}

/// Minimises the potential of `sim` (with its barrier, if set) from the
/// current positions, which must be intersection-free (module docs). Leaves
/// `sim` at the last accepted iterate. `poll` is called before every
/// iteration; returning false stops with [`NewtonStatus::Stopped`].
pub fn solve(
    sim: &mut Simulation,
    options: NewtonOptions,
    mut poll: impl FnMut(&NewtonIteration) -> bool,
) -> Result<NewtonReport, ShellError> {
    if !(options.tolerance.is_finite() && options.tolerance >= 0.0) {
        return Err(ShellError::InvalidInput(format!(
            "static Newton solve: tolerance must be finite and >= 0, got {}",
            options.tolerance
        )));
    }
    if sim.refresh_contact()? > 0 {
        return Err(ShellError::InvalidInput(
            "static Newton solve: the start has crossing panels (it needs intersection-free positions)"
                .into(),
        ));
    }
    let fixed = sim.fixed().to_vec();
    let (free, n_free) = free_map(&fixed);
    let mut x: Vec<V3> = sim.positions().to_vec();
    let mut energy = sim.potential();
    if !energy.is_finite() {
        return Err(ShellError::InvalidInput(format!(
            "static Newton solve: the start's potential is {energy} (a barrier pair at or inside its offset)"
        )));
    }
    let mut f = sim.forces();
    let mut r = residual(&f);
    let mut report = NewtonReport {
        status: NewtonStatus::MaxIterations,
        iterations: 0,
        residual_before: r,
        residual: r,
        energy_before: energy,
        energy,
        evaluations: 0,
        rejected: 0,
        impact_limited: 0,
        projected: 0,
        shifted: 0,
        rescued: 0,
        factorisations: 0,
        structures: 0,
        ahead_pairs: 0,
        matrix_nonzeros: 0,
        lowered_pairs: 0,
        contact_pairs: 0,
        active_pairs: 0,
        seconds: [0.0; 4],
    };
    let mut clock = std::time::Instant::now();
    let mut lap = |k: usize, report: &mut NewtonReport| {
        let now = std::time::Instant::now();
        report.seconds[k] += (now - clock).as_secs_f64();
        clock = now;
    };
    let mut matrix: Option<Matrix> = None;
    let vertex_panel = sim.mesh().vertex_panels();
    let mut last_shift: f64 = 0.0;
    // the shift forced on this iteration after a failed line search, as an index
    // into RESCUE_SHIFTS (0: none)
    let mut rescue = 0usize;
    let mut last = NewtonIteration {
        energy,
        residual: r,
        ..Default::default()
    };
    let mut progress = Progress::new(energy, r, &x);
    for it in 0..=options.max_iterations {
        last.iteration = it;
        report.iterations = it;
        if r <= options.tolerance {
            report.status = NewtonStatus::Converged;
            break;
        }
        if it == options.max_iterations {
            break;
        }
        if it - progress.at >= STALL_WINDOW {
            report.status = NewtonStatus::Stalled;
            if progress.window_residual < r {
                // back to the iterate of lowest residual, unless the ratchet has
                // since raised an offset past it (its potential infinite)
                let back = std::mem::take(&mut progress.window_x);
                sim.set_positions(&back)?;
                if sim.refresh_contact()? > 0 || !sim.potential().is_finite() {
                    sim.set_positions(&x)?;
                    sim.refresh_contact()?;
                }
                energy = sim.potential();
                f = sim.forces();
                r = residual(&f);
            }
            break;
        }
        if !poll(&last) {
            report.status = NewtonStatus::Stopped;
            break;
        }
        lap(3, &mut report);
        // 1. the Hessian, on a structure that holds every active pair; with the
        // repulsion's full Hessian first, where that factors unshifted, else with
        // its Gauss–Newton part (shifted as needed)
        let mut m = match matrix.take() {
            Some(m) => m,
            None => {
                report.structures += 1;
                Matrix::new(sim.hessian_structure(&[], &[])?, &free, n_free)?
            }
        };
        // exact first (module docs for the fallbacks); right after a shifted step
        // (a Levenberg–Marquardt schedule: τ falls tenfold per step) straight to
        // the shifted Gauss–Newton matrix, until τ/10 is below 10⁻⁸
        let floor = rescue.checked_sub(1).map_or(0.0, |k| RESCUE_SHIFTS[k]);
        let resume = 0.1 * last_shift >= FIRST_SHIFT || floor > 0.0;
        m.structure.set_projection(false);
        assemble(
            sim,
            &x,
            &mut m,
            options.repulsion_curvature && !resume,
            &free,
            n_free,
            &mut report,
        )?;
        lap(0, &mut report);
        // 2. the direction
        let mut ok = false;
        if !resume {
            report.factorisations += 1;
            let scale = m.diagonal_scale();
            ok = m.factor(0.0, &scale);
        }
        let mut tau = 0.0;
        let mut kind = 0;
        if !ok && options.repulsion_curvature && !resume {
            kind = 1;
            // the repulsion's Gauss–Newton part (its −k(δ − d)∇²d is what is
            // indefinite at contacts), elastic terms exact
            assemble(sim, &x, &mut m, false, &free, n_free, &mut report)?;
            report.factorisations += 1;
            let scale = m.diagonal_scale();
            ok = m.factor(0.0, &scale);
        }
        if ok {
            m.keep();
        } else {
            // a small shift of the (Gauss–Newton) matrix, from a tenth of the last
            // one that worked, keeps the elastic terms' curvature where it is only
            // slightly indefinite (projection clamps it, and crawls there)
            let scale = m.diagonal_scale();
            let first = (0.1 * last_shift).max(FIRST_SHIFT).max(floor);
            if let Some(t) = smallest_shift(&mut m, first, &scale, &mut report) {
                ok = true;
                kind = 3;
                tau = t;
            }
        }
        last_shift = tau;
        if !ok {
            kind = 2;
            report.projected += 1;
            m.structure.set_projection(true);
            assemble(
                sim,
                &x,
                &mut m,
                options.repulsion_curvature,
                &free,
                n_free,
                &mut report,
            )?;
            let scale = m.diagonal_scale();
            for _ in 0..MAX_SHIFTS {
                report.factorisations += 1;
                if m.factor(tau, &scale) {
                    m.keep();
                    ok = true;
                    break;
                }
                tau = if tau == 0.0 { FIRST_SHIFT } else { 10.0 * tau };
            }
        }
        if !ok {
            report.status = NewtonStatus::Factorisation;
            break;
        }
        if tau > 0.0 {
            report.shifted += 1;
        }
        let mut rhs = vec![0.0; n_free];
        for (i, fi) in f.iter().enumerate() {
            for c in 0..3 {
                if free[3 * i + c] != usize::MAX {
                    rhs[free[3 * i + c]] = fi[c];
                }
            }
        }
        let solve_with = |m: &mut Matrix, trial: bool, b: &[f64]| {
            let mut p = b.to_vec();
            m.solve(trial, &mut p);
            let mut dx = vec![V3::zeros(); x.len()];
            for (i, d) in dx.iter_mut().enumerate() {
                for c in 0..3 {
                    let k = free[3 * i + c];
                    if k != usize::MAX {
                        d[c] = p[k];
                    }
                }
            }
            // ∇Π·p = −f·p < 0 for a positive definite matrix
            let slope: f64 = -rhs.iter().zip(&p).map(|(a, b)| a * b).sum::<f64>();
            (dx, slope)
        };
        let (mut dx, mut slope) = solve_with(&mut m, false, &rhs);
        lap(1, &mut report);
        // contacts ahead (module docs, 2.): where the time of impact cuts the step
        // short, the pairs its linearised distance puts into the repulsion's range
        // enter the model with their ½k(δ − d − ∇d·q)², and the direction is
        // solved again
        let capped = {
            let full: Vec<V3> = x.iter().zip(&dx).map(|(a, d)| a + d).collect();
            sim.barrier_time_of_impact(&x, &full)?
        };
        let mut toi = Some(capped);
        lap(2, &mut report);
        let ahead = (options.contacts_ahead && capped < 1.0)
            .then(|| {
                sim.repulsion()
                    .map(|r| (r.stiffness(), out_of_range(sim, &x, &vertex_panel)))
            })
            .flatten();
        if let Some((k, ahead)) = ahead {
            let scale = m.diagonal_scale();
            let reach: Vec<V3> = dx.iter().map(|d| d * capped).collect();
            let set: Vec<&Ahead> = ahead.iter().filter(|a| enters(a, &reach)).collect();
            if !set.is_empty() {
                let mut slots = m.slot_values.clone();
                let mut b = rhs.clone();
                let mut taken = 0;
                for a in set {
                    let h = gauss_newton_block(k, &a.grad);
                    if !m
                        .structure
                        .add_element_unprojected(&a.ids, &h, 1.0, &mut slots)
                    {
                        continue; // not in the structure: left out of the model
                    }
                    taken += 1;
                    for (&v, g) in a.ids.iter().zip(&a.grad) {
                        for c in 0..3 {
                            let j = free[3 * v + c];
                            if j != usize::MAX {
                                b[j] -= k * a.clearance * g[c];
                            }
                        }
                    }
                }
                report.factorisations += 1;
                let mut v = vec![0.0; m.values.len()];
                free_values_into(&m.position, &slots, &mut v);
                if m.factor_values(&v, tau, &scale) {
                    let (dx2, slope2) = solve_with(&mut m, true, &b);
                    if slope2 < 0.0 && slope2.is_finite() {
                        report.ahead_pairs += taken;
                        dx = dx2;
                        slope = slope2;
                        toi = None;
                    }
                }
            }
        }
        matrix = Some(m);
        lap(1, &mut report);
        if !(slope < 0.0 && slope.is_finite()) {
            if rescue < RESCUE_SHIFTS.len() {
                rescue += 1;
                report.rescued += 1;
                continue;
            }
            report.status = NewtonStatus::LineSearchFailed;
            break;
        }
        let full: Vec<V3> = x.iter().zip(&dx).map(|(a, d)| a + d).collect();
        // 3. the line search, from the time of impact
        let toi = match toi {
            Some(t) => t,
            None => sim.barrier_time_of_impact(&x, &full)?,
        };
        lap(2, &mut report);
        let mut alpha = toi.min(1.0);
        if alpha < 1.0 {
            report.impact_limited += 1;
        }
        let mut accepted = None;
        for _ in 0..MAX_HALVINGS {
            if alpha <= 0.0 {
                break;
            }
            let trial: Vec<V3> = x.iter().zip(&dx).map(|(a, d)| a + d * alpha).collect();
            report.evaluations += 1;
            sim.set_positions(&trial)?;
            let crossing = sim.refresh_contact().map_or(true, |n| n > 0);
            let e = if crossing {
                f64::INFINITY
            } else {
                sim.potential()
            };
            let round_off = ENERGY_ROUND_OFF * energy.abs().max(e.abs());
            if e.is_finite() && e <= energy + ARMIJO * alpha * slope {
                accepted = Some((trial, e, None::<()>));
                break;
            }
            if e.is_finite() && (e - energy).abs() <= round_off {
                let ft = sim.forces();
                if residual(&ft) < r {
                    accepted = Some((trial, e, Some(())));
                    break;
                }
            }
            report.rejected += 1;
            alpha *= 0.5;
        }
        let Some((trial, _, _)) = accepted else {
            sim.set_positions(&x)?;
            sim.refresh_contact()?;
            if rescue < RESCUE_SHIFTS.len() {
                rescue += 1;
                report.rescued += 1;
                continue;
            }
            report.status = NewtonStatus::LineSearchFailed;
            break;
        };
        rescue = 0;
        x = trial;
        sim.ratchet_barrier();
        // edge pairs that came within range of the barrier (where they follow
        // the panels): a new potential, so progress is measured from here
        let added = sim.refresh_barrier_edges()?;
        energy = sim.potential();
        f = sim.forces();
        r = residual(&f);
        if added > 0 {
            let at = progress.at;
            progress = Progress::new(energy, r.min(progress.residual), &x);
            progress.at = at.max(it + 1);
        }
        progress.update(it + 1, energy, r, &x);
        last = NewtonIteration {
            iteration: it + 1,
            energy,
            residual: r,
            step: alpha,
            shift: tau,
            matrix: kind,
        };
    }
    lap(3, &mut report);
    report.residual = r;
    report.energy = energy;
    report.lowered_pairs = sim.ratchet_barrier();
    report.contact_pairs =
        sim.proximity_pairs().len() + sim.barrier().map_or(0, |b| b.edge_pairs().len());
    report.active_pairs = sim.active_barrier_pairs();
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A vertex 12 mm over a triangle's interior, the repulsion's range 10 mm.
    fn pair() -> (Vec<V3>, [usize; 4], f64) {
        let x = vec![
            V3::new(0.2, 0.3, 0.012),
            V3::new(0.0, 0.0, 0.0),
            V3::new(1.0, 0.1, 0.0),
            V3::new(0.1, 1.0, 0.0),
        ];
        (x, [0, 1, 2, 3], 0.01)
    }

    #[test]
    fn the_contact_ahead_block_is_the_repulsions_gauss_newton_part_once_in_range() {
        use crate::contact::repulsion::pair_hessian;
        let (x, _, delta) = pair();
        let k = 3.0e5;
        let (d, g, _) = distance_gradient(&x[0], [&x[1], &x[2], &x[3]]).unwrap();
        // the repulsion's own Hessian (without its −k(δ − d)∇²d) just inside its range
        let h = pair_hessian(&x[0], [&x[1], &x[2], &x[3]], k, d * (1.0 + 1e-12), false).unwrap();
        let b = gauss_newton_block(k, &g);
        let err = (0..12)
            .flat_map(|i| (0..12).map(move |j| (i, j)))
            .map(|(i, j)| (b[i][j] - h[i][j]).abs())
            .fold(0.0, f64::max);
        assert!(err <= 1e-9 * k, "{err:.3e}");
        assert!(d > delta && b[2][2] > 0.5 * k); // out of range at x, the normal ~z
    }

    #[test]
    fn a_contact_ahead_enters_where_its_linearised_distance_is_in_range() {
        let (x, ids, delta) = pair();
        let (d, grad, _) = distance_gradient(&x[0], [&x[1], &x[2], &x[3]]).unwrap();
        let a = Ahead {
            ids,
            clearance: d - delta,
            grad,
        };
        let down = |s: f64| {
            let mut dx = vec![V3::zeros(); 4];
            dx[0] = V3::new(0.01, 0.0, -s);
            dx
        };
        // 2 mm clearance: a 1 mm step down stays out, 3 mm enters
        assert!(!enters(&a, &down(0.001)) && enters(&a, &down(0.003)));
        // the linearisation against the distance itself, to second order
        for s in [1e-3, 1e-4] {
            let dx = down(s);
            let lin: f64 = a.clearance
                + ids
                    .iter()
                    .zip(&grad)
                    .map(|(&i, g)| g.dot(&dx[i]))
                    .sum::<f64>();
            let y: Vec<V3> = x.iter().zip(&dx).map(|(p, q)| p + q).collect();
            let (dy, _, _) = distance_gradient(&y[0], [&y[1], &y[2], &y[3]]).unwrap();
            assert!(
                ((dy - delta) - lin).abs() < 10.0 * (0.01f64.hypot(s)).powi(2),
                "{s}"
            );
        }
    }

    #[test]
    fn two_counting_sorts_order_the_entries_as_a_sort_by_column_then_row() {
        let mut s = 7u64;
        let mut next = move |n: u64| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 33) % n) as usize
        };
        let n = 40;
        let mut seen = std::collections::HashSet::new();
        let entries: Vec<(usize, usize, usize)> = (0..600)
            .map(|slot| (next(n as u64), next(n as u64), slot))
            .filter(|&(c, r, _)| seen.insert((c, r)))
            .collect();
        let by_row = stable_order(&entries, n, |e| e.1, (0..entries.len()).collect());
        let order = stable_order(&entries, n, |e| e.0, by_row);
        let got: Vec<_> = order.iter().map(|&k| entries[k]).collect();
        let mut want = entries.clone();
        want.sort_unstable();
        assert_eq!(got, want);
        // by columns alone, the rows come in the input's order: not sorted
        let cols_only: Vec<_> = stable_order(&entries, n, |e| e.0, (0..entries.len()).collect())
            .into_iter()
            .map(|k| entries[k])
            .collect();
        assert_ne!(cols_only, want);
    }

    #[test]
    fn the_bisection_finds_the_shift_the_tenfold_search_finds() {
        for len in 0..9 {
            let grid: Vec<f64> = (0..len).map(|k| 1e-8 * 10f64.powi(k)).collect();
            // every threshold: the grid factors from index `from` on (len: never)
            for from in 0..=len as usize {
                let mut calls = Vec::new();
                let got = first_that(&grid, |t| {
                    let ok = grid.iter().position(|&g| g == t).unwrap() >= from;
                    calls.push((t, ok));
                    ok
                });
                let linear = grid
                    .iter()
                    .position(|&g| grid.iter().position(|&h| h == g).unwrap() >= from);
                assert_eq!(got, linear, "len {len} from {from}");
                // the factor kept is the last one that passed: the one returned
                if let Some(k) = got {
                    assert_eq!(calls.iter().rev().find(|c| c.1).unwrap().0, grid[k]);
                }
                let bound = 1 + (len.max(2) as f64 - 1.0).log2().ceil() as usize + 1;
                assert!(
                    calls.len() <= bound,
                    "len {len} from {from}: {} calls",
                    calls.len()
                );
            }
        }
        // a test that is not monotone is not what this is for: a pass below a
        // failure may be missed (so the grid must be of growing shifts)
        let grid = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(first_that(&grid, |t| t == 2.0), None);
    }

    #[test]
    fn the_stall_window_spans_the_shift_schedule() {
        let steps = (MAX_SMALL_SHIFT / FIRST_SHIFT).log10().round() as usize;
        assert_eq!(STALL_WINDOW, steps + 1);
    }

    #[test]
    fn progress_is_a_fall_of_the_potential_beyond_round_off_or_a_new_lowest_residual() {
        let x = vec![V3::zeros(); 2];
        let mut p = Progress::new(100.0, 1.0, &x);
        // the potential lower by less than its round-off, the residual higher
        assert!(!p.update(1, 100.0 - 1e-10, 2.0, &x));
        // the falls add up from the last progress: 2·10⁻⁹ > 10⁻¹¹·100
        assert!(p.update(2, 100.0 - 2e-9, 2.0, &x));
        assert_eq!(p.at, 2);
        assert!(!p.update(3, 100.0, 1.5, &x));
        assert_eq!(p.window_residual, 1.5);
        assert!(p.update(4, 100.0, 0.5, &x));
    }
}
