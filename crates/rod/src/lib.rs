//! interlace-rod: the Discrete Elastic Rod kernel of interlace (pure Rust).
//!
//! Bergou et al. 2008 rods with time-parallel reference frames, anisotropic
//! bending, twist, optional stretching and vertex loads; many rods over one
//! flat variable vector with exact analytic gradients; constraint rows with
//! a fixed sparse Jacobian for the IPOPT stages. See `physics.md` §2–3.

pub mod constraints;
pub mod energy;
pub mod error;
pub mod frame;
pub mod hessian;
pub(crate) mod hyperdual;
pub mod stiffness;
pub mod system;

pub use constraints::overlap::{OverlapKind, RodPoint};
pub use energy::clamp::ClampEnd;
pub use error::RodError;
pub use stiffness::{Stiffness, TorsionModel};
pub use system::{EnergyTerms, RodFrames, RodSpec, System};
