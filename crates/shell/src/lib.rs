//! Discrete Shell kernel of interlace (paper §2.3, physics.md §4–5).
//!
//! Pure Rust: nalgebra for the small linear algebra, parry3d-f64's BVH for
//! the broad phase. The pipeline:
//!
//! 1. [`mesh`] — panel mid-surface strips from rod results (or caller meshes),
//!    several panels in one [`ShellMesh`].
//! 2. [`energy`] — membrane (StVK, plus optional Grinspun length/area terms)
//!    and hinge bending, with exact gradients.
//! 3. [`newmark`] — Newmark (γ = ½, β = ¼) predictor–corrector pseudo-dynamics
//!    with lumped, stability-scaled masses and damping.
//! 4. [`contact`] — BVH broad phase, exact edge–triangle crossings, and the
//!    intersection-contour push (Volino & Magnenat-Thalmann 2006, k = 2).
//! 5. [`simulation`] — supports, couplings, gravity, and the run loop that
//!    ends when the panels are intersection-free (exhaustive exact check)
//!    and at rest.

pub mod contact;
pub mod coupling;
pub mod energy;
pub mod error;
pub mod framed_coupling;
pub mod hessian;
pub mod material;
pub mod mesh;
pub mod newmark;
pub mod newton;
pub mod real;
pub mod simulation;
pub mod vec3;

pub use contact::{Crossing, IntersectionPair};
pub use coupling::{Coupling, CouplingKind, Point};
pub use energy::{EnergyBreakdown, EnergyOptions, EnergyTerm, ShellEnergy};
pub use error::{IntersectionSite, ShellError};
pub use hessian::HessianStructure;
pub use material::Material;
pub use mesh::{PanelInfo, RodStrip, ShellMesh, StripLayout, StripOptions, Topology, V3};
pub use newmark::NewmarkOptions;
pub use simulation::{
    ContactOptions, PairDistance, RunReport, Simulation, SimulationOptions, StepReport,
};
