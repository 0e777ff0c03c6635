//! Sparse symmetric indefinite LDLᵀ with inertia, for IPOPT's KKT systems.
//!
//! IPOPT's search direction solves the augmented system
//! `[W + δₓI, Jᵀ; J, −δ_c I]` and needs, besides the solution, the matrix's
//! inertia: it accepts the factorisation only with as many negative pivots as
//! constraint rows and otherwise raises δₓ. By Sylvester's law of inertia the
//! signs of `D` in any `A = L D Lᵀ` (unit `L`, diagonal `D` without zeros)
//! count `A`'s positive and negative eigenvalues, so 1×1 pivots in a fixed
//! order suffice for the inertia; what pivoting would buy is stability, and
//! the ordering supplies that instead:
//!
//! * [`ordering`]: faer's approximate minimum degree, with every row whose
//!   diagonal is zero (the constraint rows at δ_c = 0) held back until one of
//!   its neighbours has been eliminated, so that its pivot is the Schur
//!   complement `−J²/h`, not the zero it starts with.
//! * [`ldlt`]: an up-looking simplicial factorisation (the rods are chains:
//!   ~4 pivots per front, where a multifrontal code spends its time on the
//!   fronts' bookkeeping). A pivot that is round-off of its own column
//!   (below [`PIVOT_TOLERANCE`] times the magnitudes that were summed into it)
//!   is replaced by ± that bound and counted, as Pardiso's static pivoting
//!   does; the solves refine against the unperturbed matrix.
//!
//! `crates/py` exposes this to IPOPT through Pardiso's C entry points
//! (`docs/rod-speed.md`).

pub mod ldlt;
pub mod ordering;

pub use ldlt::{Inertia, KktLdlt};

/// A pivot `d` with `|d| <= PIVOT_TOLERANCE · (|a_kk| + Σ|l_kj·y_j|)` (the
/// magnitudes whose sum it is) carries no significant digit: it is perturbed.
pub const PIVOT_TOLERANCE: f64 = 1e-12;

/// Orders tried at an analysis when the trial factorisation of its values
/// perturbs pivots.
pub const ORDER_RETRIES: usize = 2;

/// A solve refines until its componentwise backward error is this small
/// (a few units of round-off)…
pub const BACKWARD_ERROR: f64 = 1e-15;

/// …or it stops halving, or after this many steps.
pub const MAX_REFINEMENT: usize = 10;

/// Why an analysis, factorisation or solve was refused.
#[derive(Clone, Debug, PartialEq)]
pub enum KktError {
    /// The pattern is not the upper triangle in compressed rows: the message
    /// names the offending entry.
    Pattern(String),
    /// A value array or right-hand side has the wrong length.
    Length {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    /// A matrix entry (or a pivot computed from them) is NaN or infinite.
    NotFinite { row: usize },
    /// `solve` before a successful `factorize`.
    NotFactorized,
}

impl std::fmt::Display for KktError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            KktError::Pattern(msg) => write!(f, "KKT pattern: {msg}"),
            KktError::Length {
                what,
                expected,
                got,
            } => {
                write!(f, "{what}: expected {expected} values, got {got}")
            }
            KktError::NotFinite { row } => write!(f, "non-finite value in row {row}"),
            KktError::NotFactorized => write!(f, "solve before a successful factorisation"),
        }
    }
}

impl std::error::Error for KktError {}
