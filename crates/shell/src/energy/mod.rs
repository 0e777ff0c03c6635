//! Elastic energies of the discrete shell (Grinspun et al. 2003), one term
//! per file, each with its exact gradient.
//!
//! Stiffness map (material.rs): the in-plane response is carried by the
//! constant-strain St-Venant–Kirchhoff membrane with plane-stress Lamé
//! constants times the thickness — that alone is the physical membrane
//! (E t, ν). The Grinspun edge-length and area terms are membranes too: on top
//! of StVK they double count, so their coefficients default to zero; the
//! coefficients that make them a membrane *on their own* are given by
//! [`Material::lattice_edge_coefficient`] and [`Material::area_coefficient`].
//! Bending is the hinge energy with k_B = D/6, D = E t³/(12(1−ν²)), plus
//! the Gaussian-curvature term that gives it the plate's twist stiffness
//! (gauss.rs).

pub mod area;
pub mod bending;
pub mod gauss;
pub mod membrane;
pub mod stretch;

pub use area::AreaEnergy;
pub use bending::{dihedral_angle, dihedral_angle_gradient, BendingEnergy};
pub use gauss::GaussCurvatureEnergy;
pub use membrane::MembraneEnergy;
pub use stretch::EdgeLengthEnergy;

use crate::error::ShellError;
use crate::hessian::HessianStructure;
use crate::material::Material;
use crate::mesh::{Topology, V3};
use crate::vec3::{add_from_raw, to_raw, P3};

/// One energy term: E(x) and ∂E/∂x. Implementations work on plain arrays
/// (`*_raw`); the nalgebra versions convert.
pub trait EnergyTerm {
    /// Short name for reports.
    fn name(&self) -> &'static str;
    /// E(x) (J).
    fn energy_raw(&self, x: &[P3]) -> f64;
    /// Adds ∂E/∂x to `grad` and returns E(x).
    fn add_gradient_raw(&self, x: &[P3], grad: &mut [P3]) -> f64;
    /// Adds, for every element, an upper bound of the largest eigenvalue of
    /// its Hessian at `x` to each of its vertices. The sum is a per-vertex
    /// bound k_i with K ⪯ diag(k_i), used to scale the pseudo-dynamic masses.
    fn add_stiffness_bound_raw(&self, x: &[P3], bound: &mut [f64]);
    /// Calls `f` with the vertices of every element (the Hessian's blocks).
    fn stencils(&self, f: &mut dyn FnMut(&[usize]));
    /// Adds ∂²E/∂x² at `x` into `values` laid out by `s` (which must hold
    /// [`EnergyTerm::stencils`]): each element's exact Hessian, the
    /// forward derivative of its analytic gradient.
    fn add_hessian_raw(&self, x: &[P3], s: &HessianStructure, values: &mut [f64]) {
        self.add_hessian_from(x, s, 0, values)
    }
    /// [`EnergyTerm::add_hessian_raw`] where `s` was built from this term's
    /// stencils from its stencil `first` on (in the order of
    /// [`EnergyTerm::stencils`]): the elements' slots are then read from its
    /// table ([`HessianStructure::add_element_at`]); any `first` gives the
    /// same values.
    fn add_hessian_from(&self, x: &[P3], s: &HessianStructure, first: usize, values: &mut [f64]);
    /// Number of elements ([`EnergyTerm::stencils`]).
    fn element_count(&self) -> usize {
        let mut n = 0;
        self.stencils(&mut |_| n += 1);
        n
    }

    /// E(x) (J).
    fn energy(&self, x: &[V3]) -> f64 {
        let mut xr = Vec::new();
        to_raw(x, &mut xr);
        self.energy_raw(&xr)
    }
    /// Adds ∂E/∂x to `grad` and returns E(x).
    fn add_gradient(&self, x: &[V3], grad: &mut [V3]) -> f64 {
        let mut xr = Vec::new();
        to_raw(x, &mut xr);
        let mut g = vec![[0.0; 3]; x.len()];
        let e = self.add_gradient_raw(&xr, &mut g);
        add_from_raw(&g, grad);
        e
    }
    /// See [`EnergyTerm::add_stiffness_bound_raw`].
    fn add_stiffness_bound(&self, x: &[V3], bound: &mut [f64]) {
        let mut xr = Vec::new();
        to_raw(x, &mut xr);
        self.add_stiffness_bound_raw(&xr, bound)
    }
}

/// Which terms to build and with what coefficients.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnergyOptions {
    /// StVK membrane (default on: the physical membrane).
    pub membrane: bool,
    /// Hinge bending (default on).
    pub bending: bool,
    /// k_L (N) of the edge-length term; 0 (default) leaves it out.
    pub length_coefficient: f64,
    /// k_A (N/m) of the area term; 0 (default) leaves it out.
    pub area_coefficient: f64,
    /// k_B (N·m) override; default D/6.
    pub bending_coefficient: Option<f64>,
    /// The Gaussian-curvature term 6 k_B (ν + ⅓) ∫K (default on with
    /// bending): without it the hinges are twice too stiff in twist.
    pub gauss_curvature: bool,
}

impl Default for EnergyOptions {
    fn default() -> Self {
        EnergyOptions {
            membrane: true,
            bending: true,
            length_coefficient: 0.0,
            area_coefficient: 0.0,
            bending_coefficient: None,
            gauss_curvature: true,
        }
    }
}

/// Energies by term (J).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EnergyBreakdown {
    pub membrane: f64,
    pub length: f64,
    pub area: f64,
    pub bending: f64,
    /// Gaussian-curvature part of bending (J); negative where K < 0.
    pub gauss: f64,
}

impl EnergyBreakdown {
    /// Sum of the terms.
    pub fn total(&self) -> f64 {
        self.membrane + self.length + self.area + self.bending + self.gauss
    }
}

/// All elastic terms of one mesh.
#[derive(Debug, Clone)]
pub struct ShellEnergy {
    pub membrane: Option<MembraneEnergy>,
    pub length: Option<EdgeLengthEnergy>,
    pub area: Option<AreaEnergy>,
    pub bending: Option<BendingEnergy>,
    pub gauss: Option<GaussCurvatureEnergy>,
}

impl ShellEnergy {
    /// Builds the terms from the rest state. Per-triangle materials are
    /// given as one material per panel via `triangle_panel`.
    pub fn new(
        rest: &[V3],
        triangles: &[[usize; 3]],
        topology: &Topology,
        triangle_material: &[Material],
        opts: &EnergyOptions,
    ) -> Result<Self, ShellError> {
        if triangle_material.len() != triangles.len() {
            return Err(ShellError::InvalidInput(
                "one material per triangle needed".into(),
            ));
        }
        for m in triangle_material {
            m.validate()?;
        }
        for c in [opts.length_coefficient, opts.area_coefficient] {
            if !(c.is_finite() && c >= 0.0) {
                return Err(ShellError::InvalidInput(format!(
                    "energy coefficients must be finite and >= 0, got {c}"
                )));
            }
        }
        if let Some(k) = opts.bending_coefficient {
            if !(k.is_finite() && k >= 0.0) {
                return Err(ShellError::InvalidInput(format!(
                    "bending coefficient must be finite and >= 0, got {k}"
                )));
            }
        }
        let membrane = if opts.membrane {
            Some(MembraneEnergy::new(rest, triangles, triangle_material)?)
        } else {
            None
        };
        let length = if opts.length_coefficient > 0.0 {
            Some(EdgeLengthEnergy::new(
                rest,
                &topology.edges,
                opts.length_coefficient,
            )?)
        } else {
            None
        };
        let area = if opts.area_coefficient > 0.0 {
            Some(AreaEnergy::new(rest, triangles, opts.area_coefficient)?)
        } else {
            None
        };
        let triangle_kb: Vec<f64> = triangle_material
            .iter()
            .map(|m| {
                opts.bending_coefficient
                    .unwrap_or_else(|| m.hinge_stiffness())
            })
            .collect();
        let bending = if opts.bending {
            let kb: Vec<f64> = topology
                .hinge_triangles
                .iter()
                .map(|t| 0.5 * (triangle_kb[t[0]] + triangle_kb[t[1]]))
                .collect();
            let mut b = BendingEnergy::new(
                rest,
                triangles,
                &topology.hinges,
                &topology.hinge_triangles,
                &kb,
            )?;
            b.cover_free_edges(rest, triangles, topology)?;
            Some(b)
        } else {
            None
        };
        let gauss = if opts.bending && opts.gauss_curvature {
            let c: Vec<f64> = triangle_kb
                .iter()
                .zip(triangle_material)
                .map(|(kb, m)| 6.0 * kb * (m.poisson + 1.0 / 3.0))
                .collect();
            Some(GaussCurvatureEnergy::new(rest, triangles, topology, &c)?)
        } else {
            None
        };
        Ok(ShellEnergy {
            membrane,
            length,
            area,
            bending,
            gauss,
        })
    }

    fn terms(&self) -> [Option<&dyn EnergyTerm>; 5] {
        [
            self.membrane.as_ref().map(|t| t as &dyn EnergyTerm),
            self.length.as_ref().map(|t| t as &dyn EnergyTerm),
            self.area.as_ref().map(|t| t as &dyn EnergyTerm),
            self.bending.as_ref().map(|t| t as &dyn EnergyTerm),
            self.gauss.as_ref().map(|t| t as &dyn EnergyTerm),
        ]
    }

    /// Energies by term.
    pub fn energy(&self, x: &[V3]) -> EnergyBreakdown {
        let mut xr = Vec::new();
        to_raw(x, &mut xr);
        self.energy_raw(&xr)
    }

    /// Energies by term, plain arrays.
    pub fn energy_raw(&self, x: &[P3]) -> EnergyBreakdown {
        let e = |t: Option<&dyn EnergyTerm>| t.map_or(0.0, |t| t.energy_raw(x));
        let [m, l, a, b, k] = self.terms();
        EnergyBreakdown {
            membrane: e(m),
            length: e(l),
            area: e(a),
            bending: e(b),
            gauss: e(k),
        }
    }

    /// Adds ∂E/∂x of all terms to `grad`; returns the energies.
    pub fn add_gradient(&self, x: &[V3], grad: &mut [V3]) -> EnergyBreakdown {
        let mut xr = Vec::new();
        to_raw(x, &mut xr);
        let mut g = vec![[0.0; 3]; x.len()];
        let e = self.add_gradient_raw(&xr, &mut g);
        add_from_raw(&g, grad);
        e
    }

    /// Adds ∂E/∂x of all terms to `grad` (plain arrays); returns the energies.
    pub fn add_gradient_raw(&self, x: &[P3], grad: &mut [P3]) -> EnergyBreakdown {
        let mut g = |t: Option<&dyn EnergyTerm>| t.map_or(0.0, |t| t.add_gradient_raw(x, grad));
        let [m, l, a, b, k] = self.terms();
        EnergyBreakdown {
            membrane: g(m),
            length: g(l),
            area: g(a),
            bending: g(b),
            gauss: g(k),
        }
    }

    /// Calls `f` with every element's vertices, all terms.
    pub fn stencils(&self, f: &mut dyn FnMut(&[usize])) {
        for t in self.terms().into_iter().flatten() {
            t.stencils(f);
        }
    }

    /// Adds the exact Hessian of all terms at `x` into `values` (layout `s`,
    /// fastest where it was built from [`ShellEnergy::stencils`] first).
    pub fn add_hessian_raw(&self, x: &[P3], s: &HessianStructure, values: &mut [f64]) {
        let mut first = 0;
        for t in self.terms().into_iter().flatten() {
            t.add_hessian_from(x, s, first, values);
            first += t.element_count();
        }
    }

    /// Per-vertex Hessian bound of all terms.
    pub fn add_stiffness_bound(&self, x: &[V3], bound: &mut [f64]) {
        let mut xr = Vec::new();
        to_raw(x, &mut xr);
        for t in self.terms().into_iter().flatten() {
            t.add_stiffness_bound_raw(&xr, bound);
        }
    }
}
