//! Newmark (γ = ½, β = ¼) predictor–corrector for pseudo-dynamic relaxation
//! (Hughes 1979 form, lumped masses).
//!
//! Predictor:  d̃ = dₙ + Δt vₙ + Δt²(½ − β) aₙ,   ṽ = vₙ + (1 − γ) Δt aₙ.
//! Corrector, pass i (starting from a⁽⁰⁾ = 0, d⁽⁰⁾ = d̃):
//!   a⁽ⁱ⁺¹⁾ = (M⁻¹ f(d⁽ⁱ⁾) − α ṽ) / (1 + αγΔt),   d⁽ⁱ⁺¹⁾ = d̃ + βΔt² a⁽ⁱ⁺¹⁾,
//! then vₙ₊₁ = ṽ + γΔt aₙ₊₁. f is the net force (loads − ∇E); the damping
//! C = αM is diagonal and handled exactly in each pass.
//!
//! **What the corrector iterates.** It is the predictor–multicorrector with
//! the effective matrix M* = M + γΔtC (the stiffness part βΔt²K is left to
//! the iteration): a fixed-point iteration on aₙ₊₁ whose limit is the
//! implicit trapezoidal step. One pass (the default) is the explicit
//! predictor–corrector.
//!
//! **Why it is stable at our step.** With M* lacking K the scheme is stable
//! for ω_max Δt < 2, for any number of passes (and the passes contract by
//! βΔt²ω² = (ωΔt)²/4 < 1 towards the implicit step). We want the static
//! equilibrium, not real dynamics, so the masses are *scaled*: every vertex
//! gets mᵢ = max(ρtAᵢ/3, kᵢ Δt²/c²), where kᵢ = Σ over its elements of an
//! upper bound of each element Hessian's largest eigenvalue (so
//! K ⪯ diag(kᵢ) and ω_max ≤ c/Δt), and c (default 1) is the target ω_maxΔt:
//! half the stability limit, leaving room for the growth of the geometric
//! stiffness between mass updates. Gravity uses the physical masses ρtAᵢ/3.
//!
//! **Damping.** Kinetic damping (default): when the total kinetic energy
//! drops, a peak has been passed — velocities and accelerations are zeroed
//! (dynamic relaxation). Optionally viscous mass-proportional damping α.

use crate::error::ShellError;
use crate::mesh::V3;

/// Newmark γ.
pub const GAMMA: f64 = 0.5;
/// Newmark β.
pub const BETA: f64 = 0.25;

/// Integrator options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewmarkOptions {
    /// Pseudo time step Δt (s). Only the product with the scaled masses
    /// matters; the default 1 makes "per step" and "per second" the same.
    pub dt: f64,
    /// Target ω_max Δt for the mass scaling, in (0, 2); default 1.
    pub stability: f64,
    /// Corrector passes per step (≥ 1; default 1).
    pub corrector_iterations: usize,
    /// Stop the passes early when max|Δa| ≤ tol · max|a| (default 1e-3).
    pub corrector_tolerance: f64,
    /// Mass-proportional viscous damping α (1/s), C = αM; default 0.
    pub viscous_damping: f64,
    /// Kinetic damping (reset at kinetic-energy peaks); default on.
    pub kinetic_damping: bool,
}

impl Default for NewmarkOptions {
    fn default() -> Self {
        NewmarkOptions {
            dt: 1.0,
            stability: 1.0,
            corrector_iterations: 1,
            corrector_tolerance: 1e-3,
            viscous_damping: 0.0,
            kinetic_damping: true,
        }
    }
}

impl NewmarkOptions {
    /// Checks the ranges.
    pub fn validate(&self) -> Result<(), ShellError> {
        let ok = self.dt.is_finite()
            && self.dt > 0.0
            && self.stability.is_finite()
            && self.stability > 0.0
            && self.stability < 2.0
            && self.corrector_iterations >= 1
            && self.corrector_tolerance.is_finite()
            && self.corrector_tolerance >= 0.0
            && self.viscous_damping.is_finite()
            && self.viscous_damping >= 0.0;
        if ok {
            Ok(())
        } else {
            Err(ShellError::InvalidInput(format!(
                "Newmark options need dt > 0, 0 < stability < 2, corrector_iterations >= 1, \
                 tolerances and damping >= 0 (got {self:?})"
            )))
        }
    }
}

/// What one step did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct NewmarkStep {
    /// Corrector passes (force evaluations) used.
    pub passes: usize,
    /// Kinetic energy after the step (scaled masses, J).
    pub kinetic_energy: f64,
    /// Whether kinetic damping reset the velocities.
    pub reset: bool,
    /// Largest vertex displacement of the step (m).
    pub max_displacement: f64,
}

/// Newmark state: positions, velocities, accelerations and masses.
#[derive(Debug, Clone)]
pub struct Newmark {
    /// Positions dₙ.
    pub x: Vec<V3>,
    /// Velocities vₙ.
    pub v: Vec<V3>,
    /// Accelerations aₙ.
    pub a: Vec<V3>,
    mass: Vec<f64>,
    free: Vec<bool>,
    opts: NewmarkOptions,
    ke_prev: f64,
    // scratch
    pred: Vec<V3>,
    vpred: Vec<V3>,
    trial: Vec<V3>,
    anew: Vec<V3>,
}

impl Newmark {
    /// At rest at `x0`, unit masses, all vertices free.
    pub fn new(x0: &[V3], opts: NewmarkOptions) -> Result<Self, ShellError> {
        opts.validate()?;
        let n = x0.len();
        Ok(Newmark {
            x: x0.to_vec(),
            v: vec![V3::zeros(); n],
            a: vec![V3::zeros(); n],
            mass: vec![1.0; n],
            free: vec![true; n],
            opts,
            ke_prev: 0.0,
            pred: vec![V3::zeros(); n],
            vpred: vec![V3::zeros(); n],
            trial: x0.to_vec(),
            anew: vec![V3::zeros(); n],
        })
    }

    /// Options.
    pub fn options(&self) -> &NewmarkOptions {
        &self.opts
    }

    /// Sets the (scaled) masses; non-positive entries become 1.
    pub fn set_masses(&mut self, m: &[f64]) {
        for (dst, &src) in self.mass.iter_mut().zip(m) {
            *dst = if src > 0.0 && src.is_finite() {
                src
            } else {
                1.0
            };
        }
    }

    /// Masses in use.
    pub fn masses(&self) -> &[f64] {
        &self.mass
    }

    /// Marks which vertices move; fixed ones get zero velocity.
    pub fn set_free(&mut self, free: &[bool]) {
        self.free.copy_from_slice(free);
        for i in 0..self.x.len() {
            if !self.free[i] {
                self.v[i] = V3::zeros();
                self.a[i] = V3::zeros();
            }
        }
    }

    /// Stops all motion (velocities and accelerations to zero).
    pub fn halt(&mut self) {
        self.v.iter_mut().for_each(|v| *v = V3::zeros());
        self.a.iter_mut().for_each(|a| *a = V3::zeros());
        self.ke_prev = 0.0;
    }

    /// Kinetic energy ½ Σ mᵢ|vᵢ|² (scaled masses).
    pub fn kinetic_energy(&self) -> f64 {
        0.5 * self
            .v
            .iter()
            .zip(&self.mass)
            .map(|(v, m)| m * v.norm_squared())
            .sum::<f64>()
    }

    /// One step. `force(x, f)` must overwrite `f` with the net force at `x`.
    #[allow(clippy::needless_range_loop)] // i indexes seven per-vertex arrays
    pub fn step<F>(&mut self, f_buf: &mut [V3], mut force: F) -> Result<NewmarkStep, ShellError>
    where
        F: FnMut(&[V3], &mut [V3]) -> Result<(), ShellError>,
    {
        let dt = self.opts.dt;
        let alpha = self.opts.viscous_damping;
        let n = self.x.len();
        for i in 0..n {
            if self.free[i] {
                self.pred[i] = self.x[i] + self.v[i] * dt + self.a[i] * (dt * dt * (0.5 - BETA));
                self.vpred[i] = self.v[i] + self.a[i] * ((1.0 - GAMMA) * dt);
            } else {
                self.pred[i] = self.x[i];
                self.vpred[i] = V3::zeros();
            }
            self.trial[i] = self.pred[i];
            self.anew[i] = V3::zeros();
        }
        let denom = 1.0 + alpha * GAMMA * dt;
        let b = BETA * dt * dt;
        let mut passes = 0;
        for pass in 0..self.opts.corrector_iterations {
            force(&self.trial, f_buf)?;
            passes += 1;
            let mut change: f64 = 0.0;
            let mut amax: f64 = 0.0;
            for i in 0..n {
                if !self.free[i] {
                    continue;
                }
                let ai = (f_buf[i] / self.mass[i] - self.vpred[i] * alpha) / denom;
                change = change.max((ai - self.anew[i]).norm());
                amax = amax.max(ai.norm());
                self.anew[i] = ai;
                self.trial[i] = self.pred[i] + ai * b;
            }
            if !(change.is_finite() && amax.is_finite()) {
                return Err(ShellError::NonFinite {
                    what: "accelerations (the relaxation diverged)".into(),
                });
            }
            if pass > 0 && change <= self.opts.corrector_tolerance * amax {
                break;
            }
        }
        let mut max_disp: f64 = 0.0;
        for i in 0..n {
            if self.free[i] {
                max_disp = max_disp.max((self.trial[i] - self.x[i]).norm());
                self.x[i] = self.trial[i];
                self.v[i] = self.vpred[i] + self.anew[i] * (GAMMA * dt);
                self.a[i] = self.anew[i];
            }
        }
        let mut ke = self.kinetic_energy();
        let mut reset = false;
        if self.opts.kinetic_damping {
            if ke < self.ke_prev {
                self.halt();
                ke = 0.0;
                reset = true;
            } else {
                self.ke_prev = ke;
            }
        }
        Ok(NewmarkStep {
            passes,
            kinetic_energy: ke,
            reset,
            max_displacement: max_disp,
        })
    }
}
