//! Pardiso's C entry points over `interlace-kkt`, for Ipopt's linear-solver loader.
//!
//! Debian's Ipopt 3.11 has MUMPS built in and, for `linear_solver pardiso`,
//! `dlopen("libpardiso.so")`s the Basel Pardiso ≥ 4 ABI (`pardisoinit`,
//! `pardiso`, marked by `pardiso_ipopt_newinterface`). This extension carries
//! the SONAME `libpardiso.so` (build.rs), and glibc's `dlopen` by name returns
//! an already loaded object with that SONAME: once Python has imported
//! `interlace._core`, Ipopt's Pardiso is the solver below. Only the parts of
//! the ABI that Ipopt's `PardisoSolverInterface` uses are implemented: matrix
//! type −2 (real symmetric indefinite), the upper triangle in 1-based
//! compressed rows, phases 11/12/13/22/23/33/0/−1, `IPARM(6)` (solution into
//! `B`), and on output `IPARM(7)` (refinement steps), `IPARM(14)` (perturbed
//! pivots), `IPARM(22)`/`IPARM(23)` (positive/negative pivots). No panic
//! crosses the C boundary: it becomes `ERROR = −5`.

use std::ffi::{c_int, c_void};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicU64, Ordering};

use kkt::{KktError, KktLdlt};
use pyo3::prelude::*;

static ANALYSES: AtomicU64 = AtomicU64::new(0);
static FACTORIZATIONS: AtomicU64 = AtomicU64::new(0);
static SOLVES: AtomicU64 = AtomicU64::new(0);

// Pardiso's error codes (its manual's table).
const ERR_INPUT: c_int = -1;
const ERR_ZERO_PIVOT: c_int = -4;
const ERR_INTERNAL: c_int = -5;

const PT_LEN: usize = 64;
const IPARM_LEN: usize = 64;

/// Present in the library so that Ipopt's loader picks the ≥ 4.0 signatures.
#[no_mangle]
pub extern "C" fn pardiso_ipopt_newinterface() {}

/// `pardisoinit(PT, MTYPE, SOLVER, IPARM, DPARM, ERROR)`: empties the handle
/// (Ipopt hands it uninitialised) and zeroes the parameters.
///
/// # Safety
/// `pt` must point to 64 pointers, `iparm` to 64 ints, `dparm` to 64 doubles,
/// `error` to an int (Pardiso's contract); null pointers are tolerated.
#[no_mangle]
pub unsafe extern "C" fn pardisoinit(
    pt: *mut *mut c_void,
    _mtype: *const c_int,
    _solver: *const c_int,
    iparm: *mut c_int,
    dparm: *mut f64,
    error: *mut c_int,
) {
    if !pt.is_null() {
        std::slice::from_raw_parts_mut(pt, PT_LEN).fill(std::ptr::null_mut());
    }
    if !iparm.is_null() {
        std::slice::from_raw_parts_mut(iparm, IPARM_LEN).fill(0);
    }
    if !dparm.is_null() {
        std::slice::from_raw_parts_mut(dparm, IPARM_LEN).fill(0.0);
    }
    if !error.is_null() {
        *error = 0;
    }
}

/// `pardiso(PT, MAXFCT, MNUM, MTYPE, PHASE, N, A, IA, JA, PERM, NRHS, IPARM,
/// MSGLVL, B, X, ERROR, DPARM)`; the factor lives behind `PT[0]`.
///
/// # Safety
/// The pointers must satisfy Pardiso's contract for the phase (arrays of
/// `N + 1`, `IA[N] − 1`, `N · NRHS` elements).
#[no_mangle]
#[allow(clippy::too_many_arguments)]
pub unsafe extern "C" fn pardiso(
    pt: *mut *mut c_void,
    _maxfct: *const c_int,
    _mnum: *const c_int,
    mtype: *const c_int,
    phase: *const c_int,
    n: *const c_int,
    a: *const f64,
    ia: *const c_int,
    ja: *const c_int,
    _perm: *const c_int,
    nrhs: *const c_int,
    iparm: *mut c_int,
    _msglvl: *const c_int,
    b: *mut f64,
    x: *mut f64,
    error: *mut c_int,
    _dparm: *mut f64,
) {
    let call = Call {
        pt,
        mtype,
        phase,
        n,
        a,
        ia,
        ja,
        nrhs,
        iparm,
        b,
        x,
    };
    let code = match catch_unwind(AssertUnwindSafe(|| call.run())) {
        Ok(code) => code,
        Err(_) => ERR_INTERNAL,
    };
    if !error.is_null() {
        *error = code;
    }
}

/// The upper triangle, 0-based.
struct Matrix<'a> {
    row_ptr: Vec<usize>,
    col_idx: Vec<usize>,
    values: &'a [f64],
}

struct Call {
    pt: *mut *mut c_void,
    mtype: *const c_int,
    phase: *const c_int,
    n: *const c_int,
    a: *const f64,
    ia: *const c_int,
    ja: *const c_int,
    nrhs: *const c_int,
    iparm: *mut c_int,
    b: *mut f64,
    x: *mut f64,
}

impl Call {
    unsafe fn run(&self) -> c_int {
        if self.pt.is_null() || self.phase.is_null() {
            return ERR_INPUT;
        }
        let phase = *self.phase;
        if phase <= 0 {
            // 0: release the factor, −1: release everything; one object here.
            let handle = *self.pt as *mut KktLdlt;
            if !handle.is_null() {
                drop(Box::from_raw(handle));
                *self.pt = std::ptr::null_mut();
            }
            return 0;
        }
        if self.mtype.is_null()
            || !matches!(*self.mtype, -2 | 2)
            || self.n.is_null()
            || *self.n <= 0
        {
            return ERR_INPUT;
        }
        let n = *self.n as usize;
        let result = match phase {
            11..=13 => self.analyse(n).and_then(|()| {
                if phase == 11 {
                    Ok(())
                } else {
                    self.factorize(n)
                }
            }),
            22 | 23 => self.factorize(n),
            33 => Ok(()),
            _ => return ERR_INPUT,
        };
        let result = result.and_then(|()| {
            if phase % 10 == 3 {
                self.solve(n)
            } else {
                Ok(())
            }
        });
        match result {
            Ok(()) => 0,
            Err(KktError::NotFinite { .. }) => ERR_ZERO_PIVOT,
            Err(_) => ERR_INPUT,
        }
    }

    /// The factor behind `PT[0]` (Ipopt owns the handle array, not the factor).
    unsafe fn handle<'a>(&self) -> Result<&'a mut KktLdlt, KktError> {
        let handle = *self.pt as *mut KktLdlt;
        handle.as_mut().ok_or(KktError::NotFactorized)
    }

    /// The pattern (1-based, as Ipopt's converter gives it) and the values.
    unsafe fn matrix(&self, n: usize) -> Result<Matrix<'_>, KktError> {
        if self.ia.is_null() || self.ja.is_null() || self.a.is_null() {
            return Err(KktError::Pattern("null IA, JA or A".into()));
        }
        let ia = std::slice::from_raw_parts(self.ia, n + 1);
        let nnz = ia[n] - 1;
        if ia[0] != 1 || nnz < 0 {
            return Err(KktError::Pattern(format!(
                "IA runs from {} to {}",
                ia[0], ia[n]
            )));
        }
        let ja = std::slice::from_raw_parts(self.ja, nnz as usize);
        let to0 = |v: c_int| (v as i64 - 1).max(-1) as usize;
        let row_ptr: Vec<usize> = ia.iter().map(|&v| to0(v)).collect();
        let col_idx: Vec<usize> = ja.iter().map(|&v| to0(v)).collect();
        let values = std::slice::from_raw_parts(self.a, nnz as usize);
        Ok(Matrix {
            row_ptr,
            col_idx,
            values,
        })
    }

    unsafe fn analyse(&self, n: usize) -> Result<(), KktError> {
        let m = self.matrix(n)?;
        let solver = KktLdlt::analyse(n, &m.row_ptr, &m.col_idx, m.values)?;
        let old = *self.pt as *mut KktLdlt;
        if !old.is_null() {
            drop(Box::from_raw(old));
        }
        *self.pt = Box::into_raw(Box::new(solver)) as *mut c_void;
        ANALYSES.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    unsafe fn factorize(&self, n: usize) -> Result<(), KktError> {
        let solver = self.handle()?;
        if solver.n() != n || self.a.is_null() {
            return Err(KktError::Length {
                what: "matrix dimension",
                expected: solver.n(),
                got: n,
            });
        }
        let values = std::slice::from_raw_parts(self.a, solver_nnz(self, n)?);
        let inertia = solver.factorize(values)?;
        FACTORIZATIONS.fetch_add(1, Ordering::Relaxed);
        if !self.iparm.is_null() {
            let iparm = std::slice::from_raw_parts_mut(self.iparm, IPARM_LEN);
            iparm[13] = inertia.perturbed as c_int;
            iparm[21] = inertia.positive as c_int;
            iparm[22] = inertia.negative as c_int;
        }
        Ok(())
    }

    unsafe fn solve(&self, n: usize) -> Result<(), KktError> {
        let solver = self.handle()?;
        if solver.n() != n || self.b.is_null() || self.nrhs.is_null() || *self.nrhs < 0 {
            return Err(KktError::Length {
                what: "right-hand side",
                expected: solver.n(),
                got: n,
            });
        }
        let nrhs = *self.nrhs as usize;
        let iparm = if self.iparm.is_null() {
            None
        } else {
            Some(std::slice::from_raw_parts_mut(self.iparm, IPARM_LEN))
        };
        // IPARM(6) = 1: the solution overwrites B; otherwise it goes to X.
        let into_b = iparm.as_ref().is_some_and(|p| p[5] == 1);
        let b = std::slice::from_raw_parts_mut(self.b, n * nrhs);
        let mut steps = 0;
        if into_b {
            for column in b.chunks_mut(n) {
                steps = steps.max(solver.solve_in_place(column)?);
            }
        } else {
            if self.x.is_null() {
                return Err(KktError::Pattern("null X with IPARM(6) = 0".into()));
            }
            let x = std::slice::from_raw_parts_mut(self.x, n * nrhs);
            x.copy_from_slice(b);
            for column in x.chunks_mut(n) {
                steps = steps.max(solver.solve_in_place(column)?);
            }
        }
        SOLVES.fetch_add(nrhs as u64, Ordering::Relaxed);
        if let Some(iparm) = iparm {
            iparm[6] = steps as c_int;
        }
        Ok(())
    }
}

/// Entries of the analysed pattern, from `IA` (checked against the analysis).
unsafe fn solver_nnz(call: &Call, n: usize) -> Result<usize, KktError> {
    if call.ia.is_null() {
        return Err(KktError::Pattern("null IA".into()));
    }
    let last = *call.ia.add(n) - 1;
    usize::try_from(last).map_err(|_| KktError::Pattern(format!("IA[N] = {}", last + 1)))
}

/// (analyses, factorisations, right-hand sides solved) by the Pardiso entry
/// points in this process: how a caller sees that Ipopt used this solver.
#[pyfunction]
fn pardiso_calls() -> (u64, u64, u64) {
    (
        ANALYSES.load(Ordering::Relaxed),
        FACTORIZATIONS.load(Ordering::Relaxed),
        SOLVES.load(Ordering::Relaxed),
    )
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(pardiso_calls, m)?)?;
    Ok(())
}
