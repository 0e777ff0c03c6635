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
//! 3. Line search: α₀ = min(1, t*), t* the conservative time of impact of
//!    the step x → x + p (additive CCD keeping every barrier pair outside its
//!    offset and every other pair of different panels from crossing), then
//!    halving until Armijo Π(x + αp) ≤ Π(x) + 10⁻⁴ α ∇Π·p holds. Where Π
//!    changes by less than its round-off (near the solution, where a step
//!    lowers Π by ~|f|²/k ≪ 10⁻¹² Π) a step is accepted if it lowers the
//!    residual instead.
//! 4. Stop when the residual (largest net force on a free vertex, barrier
//!    forces included) is at most the tolerance.
//!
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

use faer::linalg::solvers::SolveCore;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Side};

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
    /// Numeric factorisations.
    pub factorisations: usize,
    /// Hessian structures built (1 + rebuilds for new contact pairs).
    pub structures: usize,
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
    llt: SymbolicLlt<usize>,
    /// CSC position of each structure slot (usize::MAX: a fixed coordinate).
    position: Vec<usize>,
    /// CSC position of each free coordinate's diagonal.
    diagonal: Vec<usize>,
    values: Vec<f64>,
    slot_values: Vec<f64>,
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
        entries.sort_unstable();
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
        let llt = SymbolicLlt::try_new(symbolic.as_ref(), Side::Lower)
            .map_err(|e| shell_err("symbolic factorisation", e))?;
        let nnz = entries.len();
        let slots = structure.nnz();
        Ok(Matrix {
            structure,
            symbolic,
            llt,
            position,
            diagonal,
            values: vec![0.0; nnz],
            slot_values: vec![0.0; slots],
        })
    }

    /// Loads the free part of `slot_values`.
    fn load(&mut self) {
        self.values.iter_mut().for_each(|v| *v = 0.0);
        for (&p, &v) in self.position.iter().zip(&self.slot_values) {
            if p != usize::MAX {
                self.values[p] += v;
            }
        }
    }

    /// |diagonal| of the loaded matrix (the shift's scale), kept positive.
    fn diagonal_scale(&self) -> Vec<f64> {
        self.diagonal
            .iter()
            .map(|&p| self.values[p].abs().max(f64::MIN_POSITIVE))
            .collect()
    }

    /// Cholesky of the loaded matrix + τ·diag (of the loaded matrix).
    fn factor(&self, tau: f64, scale: &[f64]) -> Option<Llt<usize, f64>> {
        let mut v = self.values.clone();
        if tau > 0.0 {
            for (&p, &d) in self.diagonal.iter().zip(scale) {
                v[p] += tau * d;
            }
        }
        let m = SparseColMatRef::new(self.symbolic.as_ref(), &v);
        Llt::try_new_with_symbolic(self.llt.clone(), m, Side::Lower).ok()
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
        factorisations: 0,
        structures: 0,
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
    let mut last_shift: f64 = 0.0;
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
        let resume = 0.1 * last_shift >= FIRST_SHIFT;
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
        let mut llt = None;
        if !resume {
            report.factorisations += 1;
            llt = m.factor(0.0, &m.diagonal_scale());
        }
        let mut tau = 0.0;
        let mut kind = 0;
        if llt.is_none() && options.repulsion_curvature && !resume {
            kind = 1;
            // the repulsion's Gauss–Newton part (its −k(δ − d)∇²d is what is
            // indefinite at contacts), elastic terms exact
            assemble(sim, &x, &mut m, false, &free, n_free, &mut report)?;
            report.factorisations += 1;
            llt = m.factor(0.0, &m.diagonal_scale());
        }
        if llt.is_none() {
            // a small shift of the (Gauss–Newton) matrix, from a tenth of the last
            // one that worked, keeps the elastic terms' curvature where it is only
            // slightly indefinite (projection clamps it, and crawls there)
            let scale = m.diagonal_scale();
            let mut t = (0.1 * last_shift).max(FIRST_SHIFT);
            while t <= MAX_SMALL_SHIFT {
                report.factorisations += 1;
                if let Some(l) = m.factor(t, &scale) {
                    llt = Some(l);
                    kind = 3;
                    tau = t;
                    break;
                }
                t *= 10.0;
            }
        }
        last_shift = tau;
        if llt.is_none() {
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
                if let Some(l) = m.factor(tau, &scale) {
                    llt = Some(l);
                    break;
                }
                tau = if tau == 0.0 { FIRST_SHIFT } else { 10.0 * tau };
            }
        }
        let Some(llt) = llt else {
            report.status = NewtonStatus::Factorisation;
            break;
        };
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
        let mut p = rhs.clone();
        llt.solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(&mut p, n_free, 1),
        );
        matrix = Some(m);
        lap(1, &mut report);
        // ∇Π·p = −f·p < 0 for a positive definite matrix
        let slope: f64 = -rhs.iter().zip(&p).map(|(a, b)| a * b).sum::<f64>();
        if !(slope < 0.0 && slope.is_finite()) {
            report.status = NewtonStatus::LineSearchFailed;
            break;
        }
        let mut dx = vec![V3::zeros(); x.len()];
        for (i, d) in dx.iter_mut().enumerate() {
            for c in 0..3 {
                let k = free[3 * i + c];
                if k != usize::MAX {
                    d[c] = p[k];
                }
            }
        }
        let full: Vec<V3> = x.iter().zip(&dx).map(|(a, d)| a + d).collect();
        // 3. the line search, from the time of impact
        let toi = sim.barrier_time_of_impact(&x, &full)?;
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
            report.status = NewtonStatus::LineSearchFailed;
            break;
        };
        x = trial;
        sim.ratchet_barrier();
        energy = sim.potential();
        f = sim.forces();
        r = residual(&f);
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
