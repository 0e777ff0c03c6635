//! The shell stage: meshes + energies + supports + couplings + gravity,
//! relaxed pseudo-dynamically with intersection-contour pushes until the
//! panels are intersection-free and at rest.
//!
//! One [`Simulation::step`]:
//! 1. Newmark step (newmark.rs) under the net force
//!    f = −∇(E_elastic + E_couplings) + m g (fixed vertices do not move);
//! 2. BVH refit, broad phase, exact narrow phase at the new positions;
//! 3. the contact push of every crossing, saturated per vertex and applied
//!    as a displacement of the free vertices (history-free, no velocity).
//!
//! With `ContactOptions::repulsion` (default on) the net force of step 1
//! also carries the thickness-aware repulsion between panels
//! (contact/repulsion.rs) over the vertex–triangle candidates of the last
//! broad phase (BVH boxes inflated by the repulsion range), except near the
//! crossings of the last narrow phase, which stay with the contour push.
//! Its stiffness enters the mass scaling like every other term.
//!
//! [`Simulation::run`] stops with `Ok` when a step found no crossing, the
//! exhaustive exact check over all triangle pairs finds none either, and the
//! panels are at rest (residual and step displacement under tolerance);
//! otherwise, at the step limit, it returns [`ShellError::NotConverged`]
//! with the remaining pairs and where they are. The simulation keeps its
//! partial geometry in both cases.

use crate::contact::barrier::Barrier;
use crate::contact::edge_edge;
use crate::contact::edge_pairs::{edge_contact_pairs, EdgePair};
use crate::contact::edge_repulsion::EdgeRepulsion;
use crate::contact::order_push::{add_order_push, order_sites, OrderSite};
use crate::contact::point_triangle::distance_hessian;
use crate::contact::repulsion::{distance_gradient, point_triangle_distance};
use crate::contact::{
    saturate, ContactModel, ContourOptions, Crossing, IntersectionPair, Repulsion,
};
use crate::coupling::{Coupling, CouplingKind};
use crate::energy::{EnergyBreakdown, EnergyOptions, ShellEnergy};
use crate::error::{IntersectionSite, ShellError};
use crate::hessian::HessianStructure;
use crate::material::Material;
use crate::mesh::{ShellMesh, Topology, V3};
use crate::newmark::{Newmark, NewmarkOptions};
use crate::vec3::{to_raw, P3};

/// Default repulsion stiffness as a multiple of the largest per-vertex
/// stiffness bound of the elastic energies (contact/repulsion.rs docs).
pub const REPULSION_STIFFNESS_FACTOR: f64 = 0.1;

/// Range of the proximity query and of the repulsion's mass bound, in units
/// of the largest δ: the slack over δ covers the motion between two broad
/// phases.
pub const PROXIMITY_RANGE: f64 = 1.5;

/// Contact handling.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactOptions {
    /// Detect and push intersections (default on).
    pub enabled: bool,
    /// Also within one panel (default on). Pairs sharing a vertex are
    /// always skipped.
    pub self_contact: bool,
    /// Largest push displacement per vertex and step, h₀ (m). Default:
    /// 5 % of the mean rest edge length.
    pub h0: Option<f64>,
    /// Saturation g₀ of the push (dimensionless; default 1).
    pub g0: f64,
    /// Thickness-aware repulsion between panels whose mid-surfaces do not
    /// cross (default on; see contact/repulsion.rs). Only with `enabled`.
    pub repulsion: bool,
    /// Repulsion stiffness k (N/m). Default: 0.1 × the largest vertex
    /// stiffness bound of the elastic energies at the start.
    pub repulsion_stiffness: Option<f64>,
    /// Margin added to (t_a + t_b)/2 (m). Default: 10 % of the larger
    /// thickness of each panel pair.
    pub repulsion_margin: Option<f64>,
    /// Push crossings near a stacked or vertical coupling towards the
    /// coupling's order (default on; see contact/order_push.rs).
    pub order_push: bool,
}

impl Default for ContactOptions {
    fn default() -> Self {
        ContactOptions {
            enabled: true,
            self_contact: true,
            h0: None,
            g0: 1.0,
            repulsion: true,
            repulsion_stiffness: None,
            repulsion_margin: None,
            order_push: true,
        }
    }
}

/// A framed coupling's default stiffness is the vector couplings' over this.
/// Its offset v turns with the frame, so against the frame's rotation it is
/// stiffer by (|v|/h)² (up to ~10 on the case studies, v their 0.2 m
/// offsets, h the mesh edge): at the vector couplings' stiffness the static
/// Newton solve took 102 / 27 / 53 iterations (gridshell / trefoil /
/// pentafoil), at a hundredth 34 / 16 / 37 to the same rest, the couplings
/// then held to within 2.3 µm (docs/shell-solver.md).
pub const FRAMED_SOFTER: f64 = 100.0;

/// Options of a [`Simulation`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimulationOptions {
    pub newmark: NewmarkOptions,
    pub energy: EnergyOptions,
    pub contact: ContactOptions,
    /// Gravity (m/s²), e.g. (0, 0, −9.81); default none.
    pub gravity: Option<V3>,
    /// Default coupling stiffness (N/m). Default: 100 × the largest vertex
    /// stiffness bound of the elastic energies at the start (stiff, while
    /// the mass scaling keeps it stable).
    pub coupling_stiffness: Option<f64>,
    /// Net-force tolerance on free vertices (N). Default:
    /// 1e-6·D/h̄ + 1e-3·(largest vertex weight).
    pub residual_tolerance: Option<f64>,
    /// Largest vertex displacement of a step counted as "at rest" (m).
    /// Default 1e-6·h̄.
    pub displacement_tolerance: Option<f64>,
    /// Whether `run` also waits for rest (default true); if false it stops
    /// as soon as the panels are intersection-free.
    pub require_rest: bool,
    /// Recompute the mass scaling every this many steps (0 = only when
    /// supports or couplings change; default 200).
    pub mass_update_interval: usize,
}

impl Default for SimulationOptions {
    fn default() -> Self {
        SimulationOptions {
            newmark: NewmarkOptions::default(),
            energy: EnergyOptions::default(),
            contact: ContactOptions::default(),
            gravity: None,
            coupling_stiffness: None,
            residual_tolerance: None,
            displacement_tolerance: None,
            require_rest: true,
            mass_update_interval: 200,
        }
    }
}

/// What one step did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepReport {
    /// Steps done so far (this one included).
    pub step: usize,
    /// Intersecting triangle pairs found at the start of the contact phase
    /// of this step (broad + narrow phase).
    pub crossing_pairs: usize,
    /// Edge–triangle crossings pushed.
    pub crossings: usize,
    /// Broad-phase candidate pairs.
    pub candidate_pairs: usize,
    /// Max norm of the net force on free vertices (N), at the last force
    /// evaluation.
    pub residual: f64,
    /// Kinetic energy (scaled masses, J).
    pub kinetic_energy: f64,
    /// Largest vertex displacement of the Newmark update (m).
    pub max_displacement: f64,
    /// Largest contact displacement (m).
    pub max_push: f64,
    /// Elastic energies by term (J).
    pub energy: EnergyBreakdown,
    /// Energy of the proximity repulsion (J).
    pub repulsion_energy: f64,
    /// Energy of the coupling springs (J).
    pub coupling_energy: f64,
    /// Kinetic damping reset the velocities in this step.
    pub kinetic_reset: bool,
}

/// Outcome of a successful [`Simulation::run`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunReport {
    /// Total steps done by the simulation.
    pub steps: usize,
    /// Intersecting pairs by the exhaustive check (0 on success).
    pub intersections: usize,
    /// The last step.
    pub last: StepReport,
}

/// Distance of a (vertex, triangle) pair and its gradient
/// ([`Simulation::pair_distances`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairDistance {
    /// Distance from the vertex to the triangle (m).
    pub distance: f64,
    /// The vertex and the triangle's three corners.
    pub vertices: [usize; 4],
    /// ∇d with respect to those four points (zero at d = 0).
    pub gradient: [V3; 4],
}

/// A shell relaxation.
#[derive(Debug, Clone)]
pub struct Simulation {
    mesh: ShellMesh,
    topology: Topology,
    energy: ShellEnergy,
    contact: ContactModel,
    repulsion: Option<Repulsion>,
    /// Edge–edge repulsion of the static solve (its pairs set per solve).
    edge_repulsion: EdgeRepulsion,
    /// Log-barrier contact of the static Newton solve (set per solve).
    barrier: Option<Barrier>,
    /// Whether its edge pairs follow the panels
    /// ([`Simulation::follow_barrier_edges`]), and the pairs given to it.
    barrier_edges_follow: bool,
    barrier_edges_given: Vec<([usize; 4], f64)>,
    /// The contact candidates were not computed at the current positions.
    contact_stale: bool,
    integrator: Newmark,
    options: SimulationOptions,
    h0: f64,
    mean_edge: f64,
    physical_mass: Vec<f64>,
    fixed: Vec<bool>,
    couplings: Vec<Coupling>,
    coupling_k: Vec<f64>,
    default_coupling_k: f64,
    residual_tol: f64,
    displacement_tol: f64,
    masses_dirty: bool,
    steps_since_masses: usize,
    steps: usize,
    last: StepReport,
    crossings: Vec<Crossing>,
    push: Vec<V3>,
    /// The couplings that fix a side, for the order push.
    order_sites: Vec<OrderSite>,
    vertex_panel: Vec<usize>,
    force: Vec<V3>,
    scratch: Scratch,
}

/// Scratch buffers of the force evaluation (plain arrays).
#[derive(Debug, Clone, Default)]
struct Scratch {
    x: Vec<P3>,
    g: Vec<P3>,
}

/// The repulsion and its candidate pairs, for [`net_force`].
type RepulsionTerm<'a> = Option<(&'a Repulsion, &'a [(usize, usize)])>;

/// What [`net_force`] found besides the force.
#[derive(Debug, Clone, Copy, Default)]
struct ForceInfo {
    energy: EnergyBreakdown,
    coupling: f64,
    repulsion: f64,
    residual: f64,
    /// An active repulsion pair met a vertex whose mass lacks its bound.
    uncovered: bool,
}

/// Net force at `x`: −∇E − ∇E_c − ∇E_r + weights, zero on fixed vertices.
#[allow(clippy::too_many_arguments)]
fn net_force(
    energy: &ShellEnergy,
    couplings: &[Coupling],
    coupling_k: &[f64],
    repulsion: RepulsionTerm<'_>,
    weight: Option<(&[f64], V3)>,
    fixed: &[bool],
    x: &[V3],
    f: &mut [V3],
    scratch: &mut Scratch,
) -> ForceInfo {
    to_raw(x, &mut scratch.x);
    scratch.g.clear();
    scratch.g.resize(x.len(), [0.0; 3]);
    let e = energy.add_gradient_raw(&scratch.x, &mut scratch.g);
    for (fi, g) in f.iter_mut().zip(&scratch.g) {
        *fi = V3::new(g[0], g[1], g[2]);
    }
    let mut ec = 0.0;
    for (c, &k) in couplings.iter().zip(coupling_k) {
        ec += c.add_gradient(x, k, f);
    }
    let (er, uncovered) = repulsion.map_or((0.0, false), |(r, pairs)| r.add_gradient(x, pairs, f));
    let mut residual: f64 = 0.0;
    for i in 0..x.len() {
        if fixed[i] {
            f[i] = V3::zeros();
            continue;
        }
        f[i] = -f[i];
        if let Some((m, g)) = weight {
            f[i] += g * m[i];
        }
        residual = residual.max(f[i].norm());
    }
    if !residual.is_finite() {
        residual = f64::INFINITY;
    }
    ForceInfo {
        energy: e,
        coupling: ec,
        repulsion: er,
        residual,
        uncovered,
    }
}

impl Simulation {
    /// A simulation of `mesh` with one material per panel.
    pub fn new(
        mesh: ShellMesh,
        materials: &[Material],
        options: SimulationOptions,
    ) -> Result<Self, ShellError> {
        if mesh.vertex_count() == 0 || mesh.triangle_count() == 0 {
            return Err(ShellError::EmptyMesh);
        }
        if materials.len() != mesh.panels().len() {
            return Err(ShellError::InvalidInput(format!(
                "{} materials for {} panels",
                materials.len(),
                mesh.panels().len()
            )));
        }
        options.newmark.validate()?;
        if let Some(g) = options.gravity {
            if !(g.x.is_finite() && g.y.is_finite() && g.z.is_finite()) {
                return Err(ShellError::NonFinite {
                    what: "gravity".into(),
                });
            }
        }
        for (name, v) in [
            ("coupling_stiffness", options.coupling_stiffness),
            ("residual_tolerance", options.residual_tolerance),
            ("displacement_tolerance", options.displacement_tolerance),
            ("contact h0", options.contact.h0),
        ] {
            if let Some(v) = v {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(ShellError::InvalidInput(format!(
                        "{name} must be finite and >= 0, got {v}"
                    )));
                }
            }
        }
        for (name, v) in [
            ("repulsion_stiffness", options.contact.repulsion_stiffness),
            ("repulsion_margin", options.contact.repulsion_margin),
        ] {
            if let Some(v) = v {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(ShellError::InvalidInput(format!(
                        "{name} must be finite and >= 0, got {v}"
                    )));
                }
            }
        }
        if !(options.contact.g0.is_finite() && options.contact.g0 > 0.0) {
            return Err(ShellError::InvalidInput(format!(
                "contact g0 must be positive, got {}",
                options.contact.g0
            )));
        }
        let topology = Topology::build(mesh.vertex_count(), mesh.triangles())?;
        let tri_mat: Vec<Material> = mesh
            .triangle_panels()
            .iter()
            .map(|&p| materials[p])
            .collect();
        let energy = ShellEnergy::new(
            mesh.rest_positions(),
            mesh.triangles(),
            &topology,
            &tri_mat,
            &options.energy,
        )?;
        let rest = mesh.rest_positions();
        let mean_edge = topology
            .edges
            .iter()
            .map(|e| (rest[e[1]] - rest[e[0]]).norm())
            .sum::<f64>()
            / topology.edges.len().max(1) as f64;
        let mut physical_mass = vec![0.0; mesh.vertex_count()];
        let mut referenced = vec![false; mesh.vertex_count()];
        for (t, tri) in mesh.triangles().iter().enumerate() {
            let a = 0.5
                * (rest[tri[1]] - rest[tri[0]])
                    .cross(&(rest[tri[2]] - rest[tri[0]]))
                    .norm();
            let m = tri_mat[t].areal_density() * a / 3.0;
            for &v in tri {
                physical_mass[v] += m;
                referenced[v] = true;
            }
        }
        let d_max = materials
            .iter()
            .map(Material::flexural_rigidity)
            .fold(0.0, f64::max);
        let w_max = options.gravity.map_or(0.0, |g| {
            g.norm() * physical_mass.iter().copied().fold(0.0, f64::max)
        });
        let residual_tol = options
            .residual_tolerance
            .unwrap_or(1e-6 * d_max / mean_edge + 1e-3 * w_max);
        let displacement_tol = options.displacement_tolerance.unwrap_or(1e-6 * mean_edge);
        let h0 = options.contact.h0.unwrap_or(0.05 * mean_edge);
        let contact = ContactModel::new(
            mesh.positions(),
            mesh.triangles(),
            mesh.triangle_panels(),
            &topology,
            options.contact.self_contact,
        );
        let mut integrator = Newmark::new(mesh.positions(), options.newmark)?;
        // Vertices in no triangle never move.
        let fixed: Vec<bool> = referenced.iter().map(|r| !r).collect();
        integrator.set_free(&fixed.iter().map(|f| !f).collect::<Vec<_>>());
        let mut bound = vec![0.0; mesh.vertex_count()];
        energy.add_stiffness_bound(mesh.positions(), &mut bound);
        let bound_max = bound.iter().copied().fold(0.0, f64::max);
        let default_coupling_k = options.coupling_stiffness.unwrap_or(100.0 * bound_max);
        let repulsion = (options.contact.enabled && options.contact.repulsion).then(|| {
            let thickness: Vec<f64> = materials.iter().map(|m| m.thickness).collect();
            Repulsion::new(
                mesh.vertex_count(),
                mesh.triangles(),
                mesh.triangle_panels(),
                &thickness,
                options
                    .contact
                    .repulsion_stiffness
                    .unwrap_or(REPULSION_STIFFNESS_FACTOR * bound_max),
                options.contact.repulsion_margin,
            )
        });
        let contact = match &repulsion {
            Some(r) => contact.with_proximity(mesh.positions(), PROXIMITY_RANGE * r.max_delta()),
            None => contact,
        };
        let n = mesh.vertex_count();
        let vertex_panel = mesh.vertex_panels();
        Ok(Simulation {
            mesh,
            topology,
            energy,
            contact,
            repulsion,
            edge_repulsion: EdgeRepulsion::default(),
            barrier: None,
            barrier_edges_follow: false,
            barrier_edges_given: Vec::new(),
            contact_stale: true,
            integrator,
            options,
            h0,
            mean_edge,
            physical_mass,
            fixed,
            couplings: Vec::new(),
            coupling_k: Vec::new(),
            default_coupling_k,
            residual_tol,
            displacement_tol,
            masses_dirty: true,
            steps_since_masses: 0,
            steps: 0,
            last: StepReport::default(),
            crossings: Vec::new(),
            push: vec![V3::zeros(); n],
            order_sites: Vec::new(),
            vertex_panel,
            force: vec![V3::zeros(); n],
            scratch: Scratch::default(),
        })
    }

    /// A simulation with one material for every panel.
    pub fn with_material(
        mesh: ShellMesh,
        material: Material,
        options: SimulationOptions,
    ) -> Result<Self, ShellError> {
        let m = vec![material; mesh.panels().len()];
        Self::new(mesh, &m, options)
    }

    /// The mesh as built (initial positions; see [`Simulation::positions`]).
    pub fn mesh(&self) -> &ShellMesh {
        &self.mesh
    }
    /// The connectivity.
    pub fn topology(&self) -> &Topology {
        &self.topology
    }
    /// The energies.
    pub fn energy_terms(&self) -> &ShellEnergy {
        &self.energy
    }
    /// The options.
    pub fn options(&self) -> &SimulationOptions {
        &self.options
    }
    /// Current positions.
    pub fn positions(&self) -> &[V3] {
        &self.integrator.x
    }
    /// Current velocities (pseudo-dynamic).
    pub fn velocities(&self) -> &[V3] {
        &self.integrator.v
    }
    /// Steps done.
    pub fn steps(&self) -> usize {
        self.steps
    }
    /// The last step's report.
    pub fn last_report(&self) -> &StepReport {
        &self.last
    }
    /// Which vertices are fixed.
    pub fn fixed(&self) -> &[bool] {
        &self.fixed
    }
    /// Couplings.
    pub fn couplings(&self) -> &[Coupling] {
        &self.couplings
    }
    /// Physical lumped masses ρtA/3 (kg).
    pub fn physical_masses(&self) -> &[f64] {
        &self.physical_mass
    }
    /// Scaled (inertial) masses in use.
    pub fn inertial_masses(&self) -> &[f64] {
        self.integrator.masses()
    }
    /// Residual tolerance in use (N).
    pub fn residual_tolerance(&self) -> f64 {
        self.residual_tol
    }
    /// Displacement tolerance in use (m).
    pub fn displacement_tolerance(&self) -> f64 {
        self.displacement_tol
    }
    /// Contact push limit h₀ in use (m).
    pub fn push_limit(&self) -> f64 {
        self.h0
    }
    /// Mean rest edge length h̄ (m).
    pub fn mean_edge_length(&self) -> f64 {
        self.mean_edge
    }
    /// Default coupling stiffness (N/m).
    pub fn default_coupling_stiffness(&self) -> f64 {
        self.default_coupling_k
    }

    /// A copy of the mesh with the current positions.
    pub fn current_mesh(&self) -> ShellMesh {
        let mut m = self.mesh.clone();
        // Positions are finite (checked every step).
        let _ = m.set_positions(&self.integrator.x);
        m
    }

    /// Current centreline (middle row) of strip panel `panel`.
    pub fn centreline(&self, panel: usize) -> Result<Vec<V3>, ShellError> {
        let p = self
            .mesh
            .panels()
            .get(panel)
            .ok_or_else(|| ShellError::InvalidInput(format!("no panel {panel}")))?;
        Ok(p.centreline.iter().map(|&v| self.integrator.x[v]).collect())
    }

    fn check_vertex(&self, v: usize) -> Result<(), ShellError> {
        if v < self.mesh.vertex_count() {
            Ok(())
        } else {
            Err(ShellError::IndexOutOfRange {
                index: v,
                len: self.mesh.vertex_count(),
            })
        }
    }

    /// Fixes vertices at their current positions.
    pub fn fix_vertices(&mut self, ids: &[usize]) -> Result<(), ShellError> {
        for &v in ids {
            self.check_vertex(v)?;
        }
        for &v in ids {
            self.fixed[v] = true;
        }
        let free: Vec<bool> = self.fixed.iter().map(|f| !f).collect();
        self.integrator.set_free(&free);
        self.masses_dirty = true;
        Ok(())
    }

    /// Fixes the support vertices of every strip panel.
    pub fn fix_supports(&mut self) -> Result<(), ShellError> {
        let s = self.mesh.support_vertices();
        self.fix_vertices(&s)
    }

    /// Frees every vertex that belongs to a triangle.
    pub fn release_all(&mut self) {
        let mut referenced = vec![false; self.fixed.len()];
        for t in self.mesh.triangles() {
            for &v in t {
                referenced[v] = true;
            }
        }
        self.fixed = referenced.iter().map(|r| !r).collect();
        self.integrator.set_free(&referenced);
        self.masses_dirty = true;
    }

    /// Adds a coupling spring; returns its index.
    pub fn add_coupling(&mut self, c: Coupling) -> Result<usize, ShellError> {
        c.validate(self.integrator.x.len())?;
        let default = match c.kind {
            CouplingKind::Framed { .. } => self.default_coupling_k / FRAMED_SOFTER,
            _ => self.default_coupling_k,
        };
        let k = c.stiffness.unwrap_or(default);
        if !(k.is_finite() && k >= 0.0) {
            return Err(ShellError::InvalidInput(format!(
                "coupling stiffness must be >= 0, got {k}"
            )));
        }
        self.couplings.push(c);
        self.coupling_k.push(k);
        self.order_sites = order_sites(&self.couplings, &self.vertex_panel, self.mesh.panels());
        self.masses_dirty = true;
        Ok(self.couplings.len() - 1)
    }

    /// Energy of the couplings (J), each at its own stiffness.
    pub fn coupling_energy(&self) -> f64 {
        self.couplings
            .iter()
            .zip(&self.coupling_k)
            .map(|(c, &k)| c.energy(&self.integrator.x, k))
            .sum()
    }

    /// Violation of every coupling (m).
    pub fn coupling_violations(&self) -> Vec<f64> {
        self.couplings
            .iter()
            .map(|c| c.violation(&self.integrator.x))
            .collect()
    }

    /// Replaces the current positions (velocities reset).
    pub fn set_positions(&mut self, x: &[V3]) -> Result<(), ShellError> {
        if x.len() != self.integrator.x.len() {
            return Err(ShellError::InvalidInput(format!(
                "expected {} positions, got {}",
                self.integrator.x.len(),
                x.len()
            )));
        }
        if !x
            .iter()
            .all(|v| v.x.is_finite() && v.y.is_finite() && v.z.is_finite())
        {
            return Err(ShellError::NonFinite {
                what: "positions".into(),
            });
        }
        self.integrator.x.copy_from_slice(x);
        self.integrator.halt();
        self.masses_dirty = true;
        self.contact_stale = true;
        Ok(())
    }

    /// Recomputes the scaled masses mᵢ = max(ρtAᵢ/3, kᵢΔt²/c²).
    fn update_masses(&mut self) {
        let x = &self.integrator.x;
        let mut bound = vec![0.0; x.len()];
        self.energy.add_stiffness_bound(x, &mut bound);
        for (c, &k) in self.couplings.iter().zip(&self.coupling_k) {
            c.add_stiffness_bound(x, k, &mut bound);
        }
        if let Some(r) = self.repulsion.as_mut() {
            r.add_stiffness_bound(
                x,
                self.contact.proximity_pairs(),
                PROXIMITY_RANGE,
                &mut bound,
            );
        }
        let opts = self.integrator.options();
        let s = opts.dt * opts.dt / (opts.stability * opts.stability);
        let m: Vec<f64> = bound
            .iter()
            .zip(&self.physical_mass)
            .map(|(&k, &mp)| (k * s).max(mp))
            .collect();
        self.integrator.set_masses(&m);
        self.masses_dirty = false;
        self.steps_since_masses = 0;
    }

    /// The repulsion and its current candidates.
    fn repulsion_term(&self) -> RepulsionTerm<'_> {
        self.repulsion
            .as_ref()
            .map(|r| (r, self.contact.proximity_pairs()))
    }

    /// The proximity repulsion, if on.
    pub fn repulsion(&self) -> Option<&Repulsion> {
        self.repulsion.as_ref()
    }

    /// Energy of the proximity repulsion at the current positions, over the
    /// candidates of the last broad phase (J).
    pub fn repulsion_energy(&self) -> f64 {
        self.repulsion_term().map_or(0.0, |(r, p)| {
            r.energy(&self.integrator.x, p) + self.edge_repulsion.energy(&self.integrator.x)
        })
    }

    /// Sets the edge pairs (e_a, e_b) of the edge–edge repulsion
    /// ([`crate::contact::edge_repulsion`]), replacing the previous ones; δ
    /// and k are the vertex–face repulsion's (nothing is set without it).
    /// Part of [`Simulation::potential`], [`Simulation::forces`] and
    /// [`Simulation::hessian_values`], not of the Newmark steps.
    pub fn set_edge_repulsion(&mut self, pairs: &[(usize, usize)]) -> Result<(), ShellError> {
        let Some(r) = self.repulsion.as_ref() else {
            self.edge_repulsion = EdgeRepulsion::default();
            return Ok(());
        };
        let vp = self.mesh.vertex_panels();
        let list = pairs
            .iter()
            .map(|&p| {
                let ids = self.edge_pair_vertices(p)?;
                Ok((ids, r.delta(vp[ids[0]], vp[ids[2]])))
            })
            .collect::<Result<Vec<_>, ShellError>>()?;
        self.edge_repulsion = EdgeRepulsion::new(r.stiffness(), list, self.mesh.rest_positions());
        Ok(())
    }

    /// Sets the log-barrier contact of a static Newton solve
    /// ([`crate::contact::barrier`]): over the repulsion's vertex–triangle
    /// candidates and the edge pairs `edge_pairs` (edge ids), gaps
    /// (t_a + t_b)/2 from `thickness` (one per panel), width d̂ = `width` ×
    /// gap, stiffness κ (N/m; default the repulsion's). Pairs closer than
    /// their gap at the current positions get a lowered offset
    /// ([`Barrier::lower_overlapping`]). Part of the potential, forces,
    /// residual, reactions and Hessian (projected per pair), not of the
    /// Newmark steps; [`Simulation::clear_barrier`] removes it. Needs the
    /// repulsion (its candidates cover the barrier's range).
    pub fn set_barrier(
        &mut self,
        thickness: &[f64],
        width: f64,
        stiffness: Option<f64>,
        edge_pairs: &[(usize, usize)],
    ) -> Result<(), ShellError> {
        let Some(r) = self.repulsion.as_ref() else {
            return Err(ShellError::InvalidInput(
                "the contact barrier needs the repulsion's candidates (contact and repulsion on)"
                    .into(),
            ));
        };
        if thickness.len() != self.mesh.panels().len()
            || !thickness.iter().all(|t| t.is_finite() && *t >= 0.0)
        {
            return Err(ShellError::InvalidInput(format!(
                "barrier thickness: expected {} finite values >= 0, got {thickness:?}",
                self.mesh.panels().len()
            )));
        }
        let k = stiffness.unwrap_or(r.stiffness());
        if !(k.is_finite() && k > 0.0) {
            return Err(ShellError::InvalidInput(format!(
                "barrier stiffness must be positive and finite, got {k}"
            )));
        }
        let mut b = Barrier::new(
            self.mesh.vertex_count(),
            self.mesh.triangles(),
            self.mesh.triangle_panels(),
            thickness,
            k,
            width,
        );
        let range = PROXIMITY_RANGE * r.max_delta();
        if !(width.is_finite() && width > 0.0) || b.max_range() > range {
            return Err(ShellError::InvalidInput(format!(
                "barrier width must be positive with gap + width within the repulsion's candidate \
                 range {range:.3e} m, got width {width} (gap + width up to {:.3e} m)",
                b.max_range()
            )));
        }
        if self.contact_stale {
            self.detect()?;
        }
        let vp = self.mesh.vertex_panels();
        let edges = edge_pairs
            .iter()
            .map(|&p| {
                let ids = self.edge_pair_vertices(p)?;
                Ok((ids, 0.5 * (thickness[vp[ids[0]]] + thickness[vp[ids[2]]])))
            })
            .collect::<Result<Vec<_>, ShellError>>()?;
        let x = &self.integrator.x;
        b.set_edges(x, self.mesh.rest_positions(), &edges);
        b.lower_overlapping(x, self.contact.proximity_pairs());
        self.barrier = Some(b);
        self.barrier_edges_follow = false;
        self.barrier_edges_given.clear();
        Ok(())
    }

    /// The vertex–triangle candidates of different panels of the last
    /// broad phase (the repulsion's and the barrier's pairs).
    pub fn proximity_pairs(&self) -> &[(usize, usize)] {
        self.contact.proximity_pairs()
    }

    /// Barrier pairs in range (d < offset + d̂) at the current positions.
    pub fn active_barrier_pairs(&self) -> usize {
        self.barrier.as_ref().map_or(0, |b| {
            b.active(&self.integrator.x, self.contact.proximity_pairs())
                .len()
        })
    }

    /// Makes the barrier's edge pairs every edge pair of different panels
    /// (boundary and interior) within the repulsion's candidate range, beside
    /// the `edge_pairs` given to [`Simulation::set_barrier`], taken anew by
    /// [`Simulation::refresh_barrier_edges`] (the static Newton solve does
    /// so every iteration). The vertex–face pairs alone do not hold two
    /// panels' faces apart where an edge crosses over another panel's
    /// ridge: along a long edge the faces come closer than at its ends by
    /// the sag of the dihedral angle, which on a coarse mesh is a good part
    /// of the gap.
    pub fn follow_barrier_edges(&mut self) -> Result<usize, ShellError> {
        if self.barrier.is_none() {
            return Err(ShellError::InvalidInput(
                "follow_barrier_edges needs a barrier (set_barrier first)".into(),
            ));
        }
        let given: Vec<([usize; 4], f64)> = self
            .barrier
            .as_ref()
            .map(|b| {
                b.edge_pairs()
                    .iter()
                    .zip(b.edge_gaps())
                    .map(|((ids, _), &g)| (*ids, g))
                    .collect()
            })
            .unwrap_or_default();
        self.barrier_edges_given = given;
        self.barrier_edges_follow = true;
        self.refresh_barrier_edges()
    }

    /// Takes the barrier's edge pairs anew at the current positions where
    /// they follow the panels ([`Simulation::follow_barrier_edges`]): the
    /// edge pairs of the last broad phase's triangle pairs within the
    /// candidates' range, closer than it; returns how many pairs are new
    /// (0 otherwise).
    pub fn refresh_barrier_edges(&mut self) -> Result<usize, ShellError> {
        if !self.barrier_edges_follow {
            return Ok(0);
        }
        if self.contact_stale {
            self.detect()?;
        }
        let (Some(r), Some(b)) = (self.repulsion.as_ref(), self.barrier.as_ref()) else {
            return Ok(0);
        };
        let reach = PROXIMITY_RANGE * r.max_delta();
        let thickness = b.panel_thickness();
        let (x, topo, vp) = (
            &self.integrator.x,
            &self.topology,
            self.mesh.vertex_panels(),
        );
        let mut found: Vec<([usize; 2], [usize; 4])> = Vec::new();
        for &(i, j) in self.contact.proximity_triangle_pairs() {
            for &ea in &topo.triangle_edges[i] {
                for &eb in &topo.triangle_edges[j] {
                    let ([a0, a1], [b0, b1]) = (topo.edges[ea], topo.edges[eb]);
                    let ids = [a0, a1, b0, b1];
                    if ids.iter().all(|&v| self.fixed[v]) {
                        continue;
                    }
                    let p = ids.map(|k| [x[k].x, x[k].y, x[k].z]);
                    if crate::contact::edge_edge::segment_distance(&p) < reach {
                        found.push(([ea.min(eb), ea.max(eb)], ids));
                    }
                }
            }
        }
        found.sort_unstable_by_key(|f| f.0);
        found.dedup_by_key(|f| f.0);
        let mut pairs = self.barrier_edges_given.clone();
        let mut seen: std::collections::HashSet<[usize; 4]> = pairs.iter().map(|p| p.0).collect();
        for (_, ids) in found {
            if seen.insert(ids) {
                pairs.push((ids, 0.5 * (thickness[vp[ids[0]]] + thickness[vp[ids[2]]])));
            }
        }
        let rest = self.mesh.rest_positions();
        Ok(self
            .barrier
            .as_mut()
            .map_or(0, |b| b.update_edges(x, rest, &pairs)))
    }

    /// Removes the contact barrier.
    pub fn clear_barrier(&mut self) {
        self.barrier = None;
        self.barrier_edges_follow = false;
        self.barrier_edges_given.clear();
    }

    /// The contact barrier, if set.
    pub fn barrier(&self) -> Option<&Barrier> {
        self.barrier.as_ref()
    }

    /// Raises the lowered barrier offsets at the current positions
    /// ([`Barrier::ratchet`]); returns how many pairs are still below their
    /// gap (0 without a barrier).
    pub fn ratchet_barrier(&mut self) -> usize {
        let x = &self.integrator.x;
        self.barrier.as_mut().map_or(0, |b| b.ratchet(x))
    }

    /// Conservative time of impact of the straight step `x0` → `x1` that
    /// keeps every barrier pair outside its offset (the faces apart) and
    /// every other pair of different panels from crossing
    /// ([`crate::contact::ccd::time_of_impact_offset`]).
    pub fn barrier_time_of_impact(&self, x0: &[V3], x1: &[V3]) -> Result<f64, ShellError> {
        let Some(b) = &self.barrier else {
            return self.time_of_impact(x0, x1);
        };
        self.check_step(x0, x1)?;
        let key = |a: usize, b: usize, c: usize, d: usize| {
            let (e, f) = ((a.min(b), a.max(b)), (c.min(d), c.max(d)));
            (e.min(f), e.max(f))
        };
        let edge_min: std::collections::HashMap<_, f64> = b
            .edge_pairs()
            .iter()
            .map(|(i, p)| (key(i[0], i[1], i[2], i[3]), p.offset))
            .collect();
        let tris = self.mesh.triangles();
        let limit = swept_pair_limit(tris.len());
        Ok(crate::contact::ccd::time_of_impact_offset(
            x0,
            x1,
            tris,
            &self.topology,
            self.mesh.triangle_panels(),
            limit,
            b.max_range(),
            &|v, t| b.pt_min_distance(v, t),
            &|i, d| {
                edge_min
                    .get(&key(i[0], i[1], i[2], i[3]))
                    .copied()
                    // A pair not in the list is kept its gap apart too (the faces,
                    // not the mid-surfaces); one that starts closer (no barrier
                    // of its own) goes at most half-way in per step.
                    .unwrap_or_else(|| {
                        let gap = b.ee_gap(&i);
                        if d > gap {
                            gap
                        } else {
                            0.5 * d
                        }
                    })
            },
        ))
    }

    /// Net force at the current positions (zero on fixed vertices).
    pub fn forces(&self) -> Vec<V3> {
        self.forces_at(&self.integrator.x)
    }

    /// Total potential at the current positions (J): elastic energies +
    /// coupling springs + proximity repulsion (over the current contact
    /// candidates) − Σ mᵢ g·xᵢ. [`Simulation::forces`] is exactly −∇ of it
    /// on the free vertices (for the same candidates; call
    /// [`Simulation::refresh_contact`] after moving the vertices).
    pub fn potential(&self) -> f64 {
        self.potential_at(&self.integrator.x)
    }

    /// [`Simulation::potential`] at positions `x` (same length as
    /// [`Simulation::positions`]), with the current contact candidates.
    ///
    /// # Panics
    /// If `x` has the wrong length.
    pub fn potential_at(&self, x: &[V3]) -> f64 {
        assert_eq!(x.len(), self.integrator.x.len(), "positions length");
        let mut e = self.energy.energy(x).total();
        for (c, &k) in self.couplings.iter().zip(&self.coupling_k) {
            e += c.energy(x, k);
        }
        if let Some((r, p)) = self.repulsion_term() {
            e += r.energy(x, p) + self.edge_repulsion.energy(x);
            if let Some(b) = &self.barrier {
                e += b.energy(x, p);
            }
        }
        if let Some(g) = self.options.gravity {
            e -= x
                .iter()
                .zip(&self.physical_mass)
                .map(|(xi, &m)| m * g.dot(xi))
                .sum::<f64>();
        }
        e
    }

    /// [`Simulation::forces`] at positions `x`, with the current contact
    /// candidates (zero on fixed vertices).
    ///
    /// # Panics
    /// If `x` has the wrong length.
    pub fn forces_at(&self, x: &[V3]) -> Vec<V3> {
        self.forces_at_with(x, self.repulsion_term())
    }

    /// [`Simulation::forces_at`] without the proximity repulsion: the
    /// forces a Newton solve differentiates numerically, its repulsion
    /// Hessian coming from [`Simulation::repulsion_gauss_newton`] instead.
    ///
    /// # Panics
    /// If `x` has the wrong length.
    pub fn forces_without_repulsion_at(&self, x: &[V3]) -> Vec<V3> {
        self.forces_at_with(x, None)
    }

    fn forces_at_with(&self, x: &[V3], repulsion: RepulsionTerm<'_>) -> Vec<V3> {
        assert_eq!(x.len(), self.integrator.x.len(), "positions length");
        let mut f = vec![V3::zeros(); x.len()];
        let g = self.options.gravity.map(|g| (&self.physical_mass[..], g));
        net_force(
            &self.energy,
            &self.couplings,
            &self.coupling_k,
            repulsion,
            g,
            &self.fixed,
            x,
            &mut f,
            &mut Scratch::default(),
        );
        if let Some((_, pairs)) =
            repulsion.filter(|_| !self.edge_repulsion.pairs().is_empty() || self.barrier.is_some())
        {
            let mut g = vec![V3::zeros(); x.len()];
            self.edge_repulsion.add_gradient(x, &mut g);
            if let Some(b) = &self.barrier {
                b.add_gradient(x, pairs, &mut g);
            }
            for ((fi, gi), &fixed) in f.iter_mut().zip(&g).zip(&self.fixed) {
                if !fixed {
                    *fi -= gi;
                }
            }
        }
        f
    }

    /// Gauss–Newton factors of the repulsion at the current positions over
    /// the current candidates: per active pair its four vertices and
    /// u = √k∇d, the pair's Hessian being u uᵀ without the −k(δ − d)∇²d
    /// part ([`crate::contact::repulsion::pair_gauss_newton`]).
    pub fn repulsion_gauss_newton(&self) -> Vec<([usize; 4], [V3; 4])> {
        self.repulsion_term()
            .map_or_else(Vec::new, |(r, p)| r.gauss_newton(&self.integrator.x, p))
    }

    /// The structure of [`Simulation::add_hessian`] for this mesh: the
    /// elastic elements, the couplings, the current repulsion candidates,
    /// the (vertex, triangle) pairs `pairs` and the (edge, edge) pairs
    /// `edge_pairs` (e.g. contact constraints).
    pub fn hessian_structure(
        &self,
        pairs: &[(usize, usize)],
        edge_pairs: &[(usize, usize)],
    ) -> Result<HessianStructure, ShellError> {
        let tris = self.mesh.triangles();
        let n = self.integrator.x.len();
        let mut stencils: Vec<Vec<usize>> = Vec::new();
        self.energy.stencils(&mut |s| stencils.push(s.to_vec()));
        stencils.extend(self.couplings.iter().map(|c| c.stencil()));
        let candidates = self.repulsion_term().map_or(&[][..], |(_, p)| p);
        for &(v, t) in pairs.iter().chain(candidates) {
            let tri = *tris.get(t).ok_or_else(|| {
                ShellError::InvalidInput(format!(
                    "triangle {t} out of range (mesh has {} triangles)",
                    tris.len()
                ))
            })?;
            stencils.push(vec![v, tri[0], tri[1], tri[2]]);
        }
        for &p in edge_pairs {
            stencils.push(self.edge_pair_vertices(p)?.to_vec());
        }
        stencils.extend(
            self.edge_repulsion
                .pairs()
                .iter()
                .map(|(ids, _)| ids.to_vec()),
        );
        if let Some(b) = &self.barrier {
            stencils.extend(b.edge_pairs().iter().map(|(ids, _)| ids.to_vec()));
        }
        HessianStructure::new(n, stencils.iter().map(|s| &s[..]))
    }

    /// The four vertices (a₀, a₁, b₀, b₁) of edge pair (e_a, e_b).
    fn edge_pair_vertices(&self, (ea, eb): (usize, usize)) -> Result<[usize; 4], ShellError> {
        let edges = &self.topology.edges;
        let get = |e: usize| {
            edges.get(e).copied().ok_or_else(|| {
                ShellError::InvalidInput(format!(
                    "edge {e} out of range (mesh has {} edges)",
                    edges.len()
                ))
            })
        };
        let ([a0, a1], [b0, b1]) = (get(ea)?, get(eb)?);
        Ok([a0, a1, b0, b1])
    }

    /// Edge–edge contact constraints of a static solve at the current
    /// positions ([`crate::contact::edge_pairs`]): boundary-edge pairs of
    /// different panels within `reach` (m) that the vertex–face rows do not
    /// already hold, with their gaps (t_a + t_b)/2 from `thickness` (one
    /// per panel).
    pub fn edge_contact_pairs(
        &self,
        thickness: &[f64],
        reach: f64,
        interior: bool,
    ) -> Result<Vec<EdgePair>, ShellError> {
        if thickness.len() != self.mesh.panels().len() {
            return Err(ShellError::InvalidInput(format!(
                "thickness: {} values for {} panels",
                thickness.len(),
                self.mesh.panels().len()
            )));
        }
        edge_contact_pairs(
            &self.integrator.x,
            self.mesh.triangles(),
            self.mesh.triangle_panels(),
            &self.topology,
            thickness,
            &self.fixed,
            reach,
            interior,
        )
    }

    /// `x` must hold one position per vertex.
    fn check_positions(&self, x: &[V3]) -> Result<(), ShellError> {
        let n = self.integrator.x.len();
        if x.len() != n {
            return Err(ShellError::InvalidInput(format!(
                "positions: {} rows for {n} vertices",
                x.len()
            )));
        }
        Ok(())
    }

    /// Distance and gradient ([`crate::contact::edge_edge::distance_gradient`])
    /// of each edge pair (e_a, e_b) at positions `x`: (d, the vertices
    /// (a₀, a₁, b₀, b₁), ∇d over them); a zero gradient at d = 0.
    pub fn edge_pair_distances(
        &self,
        x: &[V3],
        pairs: &[(usize, usize)],
    ) -> Result<Vec<PairDistance>, ShellError> {
        self.check_positions(x)?;
        pairs
            .iter()
            .map(|&p| {
                let ids = self.edge_pair_vertices(p)?;
                let y: [P3; 4] = ids.map(|i| [x[i].x, x[i].y, x[i].z]);
                Ok(match edge_edge::distance_gradient(&y) {
                    Some((distance, g)) => PairDistance {
                        distance,
                        vertices: ids,
                        gradient: g.map(|v| V3::new(v[0], v[1], v[2])),
                    },
                    None => PairDistance {
                        distance: edge_edge::segment_distance(&y),
                        vertices: ids,
                        gradient: [V3::zeros(); 4],
                    },
                })
            })
            .collect()
    }

    /// Writes into `values` (laid out by `s`, from
    /// [`Simulation::hessian_structure`]) the Hessian of the Lagrangian
    /// `obj_factor`·∇²Π(x) + Σᵢ λᵢ ∇²dᵢ(x): Π the potential of
    /// [`Simulation::potential_at`] (elastic terms, couplings, repulsion over
    /// the current candidates; gravity is linear), dᵢ the distance of
    /// constraint pair i of `constraints` and then of `edge_constraints`
    /// (edge pairs) with multiplier λᵢ. The repulsion
    /// enters with its full Hessian k∇d∇dᵀ − k(δ − d)∇²d, or without the
    /// second part if `repulsion_curvature` is false. Rows of fixed vertices
    /// are included (a solver holding them fixed ignores them). Returns the
    /// number of active repulsion pairs outside the structure (left out).
    #[allow(clippy::too_many_arguments)]
    pub fn hessian_values(
        &self,
        x: &[V3],
        s: &HessianStructure,
        obj_factor: f64,
        constraints: &[(usize, usize)],
        edge_constraints: &[(usize, usize)],
        lambda: &[f64],
        repulsion_curvature: bool,
        values: &mut [f64],
    ) -> Result<usize, ShellError> {
        let n = self.integrator.x.len();
        if x.len() != n || s.vertex_count() != n {
            return Err(ShellError::InvalidInput(format!(
                "positions: {} rows, structure for {} vertices, mesh has {n}",
                x.len(),
                s.vertex_count()
            )));
        }
        let m = constraints.len() + edge_constraints.len();
        if values.len() != s.nnz() || m != lambda.len() {
            return Err(ShellError::InvalidInput(format!(
                "hessian values: {} slots for {} entries, {} multipliers for {m} pairs",
                values.len(),
                s.nnz(),
                lambda.len(),
            )));
        }
        values.iter_mut().for_each(|v| *v = 0.0);
        let mut xr = Vec::new();
        to_raw(x, &mut xr);
        self.energy.add_hessian_raw(&xr, s, values);
        for (c, &k) in self.couplings.iter().zip(&self.coupling_k) {
            c.add_hessian(x, k, s, values);
        }
        let dropped = self.repulsion_term().map_or(0, |(r, p)| {
            r.add_hessian(x, p, repulsion_curvature, s, values)
                + self
                    .edge_repulsion
                    .add_hessian(&xr, repulsion_curvature, s, values)
                + self
                    .barrier
                    .as_ref()
                    .map_or(0, |b| b.add_hessian(x, p, true, s, values))
        });
        if obj_factor != 1.0 {
            values.iter_mut().for_each(|v| *v *= obj_factor);
        }
        let tris = self.mesh.triangles();
        for (&(v, t), &l) in constraints.iter().zip(lambda) {
            if l == 0.0 {
                continue;
            }
            let tri = *tris
                .get(t)
                .ok_or_else(|| ShellError::InvalidInput(format!("triangle {t} out of range")))?;
            if v >= n {
                return Err(ShellError::IndexOutOfRange { index: v, len: n });
            }
            let ids = [v, tri[0], tri[1], tri[2]];
            if let Some(h) = distance_hessian(&ids.map(|i| xr[i])) {
                if !s.add_element(&ids, &h, l, values) {
                    return Err(ShellError::InvalidInput(format!(
                        "constraint pair ({v}, {t}) is not in the Hessian structure"
                    )));
                }
            }
        }
        let edge_lambda = &lambda[constraints.len()..];
        for (&p, &l) in edge_constraints.iter().zip(edge_lambda) {
            if l == 0.0 {
                continue;
            }
            let ids = self.edge_pair_vertices(p)?;
            if let Some(h) = edge_edge::distance_hessian(&ids.map(|i| xr[i])) {
                if !s.add_element(&ids, &h, l, values) {
                    return Err(ShellError::InvalidInput(format!(
                        "edge constraint pair {p:?} is not in the Hessian structure"
                    )));
                }
            }
        }
        Ok(dropped)
    }

    /// Distance and its gradient ([`crate::contact::repulsion::distance_gradient`])
    /// of each (vertex, triangle) pair at positions `x`: (d, the vertex and
    /// the triangle's corners, ∇d over them). A pair at d = 0 gets a zero
    /// gradient. For contact constraints d ≥ gap in a static solve.
    pub fn pair_distances(
        &self,
        x: &[V3],
        pairs: &[(usize, usize)],
    ) -> Result<Vec<PairDistance>, ShellError> {
        self.check_positions(x)?;
        let n = x.len();
        let tris = self.mesh.triangles();
        pairs
            .iter()
            .map(|&(v, t)| {
                if v >= n {
                    return Err(ShellError::IndexOutOfRange { index: v, len: n });
                }
                let tri = *tris.get(t).ok_or_else(|| {
                    ShellError::InvalidInput(format!(
                        "triangle {t} out of range (mesh has {} triangles)",
                        tris.len()
                    ))
                })?;
                let ids = [v, tri[0], tri[1], tri[2]];
                let corners = [&x[tri[0]], &x[tri[1]], &x[tri[2]]];
                Ok(match distance_gradient(&x[v], corners) {
                    Some((distance, gradient, _)) => PairDistance {
                        distance,
                        vertices: ids,
                        gradient,
                    },
                    None => PairDistance {
                        distance: point_triangle_distance(
                            &x[v], corners[0], corners[1], corners[2],
                        ),
                        vertices: ids,
                        gradient: [V3::zeros(); 4],
                    },
                })
            })
            .collect()
    }

    /// The repulsion pairs (vertex, triangle) among the current candidates
    /// that are active (closer than δ, not left to the contour push) at the
    /// current positions.
    pub fn active_repulsion_pairs(&self) -> Vec<(usize, usize)> {
        let x = &self.integrator.x;
        self.repulsion_term().map_or_else(Vec::new, |(r, pairs)| {
            pairs
                .iter()
                .copied()
                .filter(|&p| r.energy(x, &[p]) > 0.0)
                .collect()
        })
    }

    /// Broad + narrow phase at the current positions (e.g. after
    /// [`Simulation::set_positions`]), so that the repulsion candidates of
    /// [`Simulation::potential`] and [`Simulation::forces`] belong to them.
    /// Returns the number of intersecting pairs of that broad + narrow
    /// phase (0 with contact off), or [`ShellError::TooManyCandidates`].
    pub fn refresh_contact(&mut self) -> Result<usize, ShellError> {
        if !self.options.contact.enabled {
            return Ok(0);
        }
        self.detect()
    }

    /// Conservative time of impact in [0, 1] of the straight step from `x0`
    /// to `x1` over every vertex–triangle and edge–edge pair of different
    /// panels ([`crate::contact::ccd::time_of_impact`]); 1 if nothing comes
    /// into contact. Past the broad phase's per-triangle limit of swept
    /// pairs the step counts as impacting (0).
    pub fn time_of_impact(&self, x0: &[V3], x1: &[V3]) -> Result<f64, ShellError> {
        self.check_step(x0, x1)?;
        let tris = self.mesh.triangles();
        let limit = swept_pair_limit(tris.len());
        Ok(crate::contact::ccd::time_of_impact(
            x0,
            x1,
            tris,
            &self.topology,
            self.mesh.triangle_panels(),
            limit,
        ))
    }

    /// A step's two position arrays must each hold one point per vertex.
    fn check_step(&self, x0: &[V3], x1: &[V3]) -> Result<(), ShellError> {
        let n = self.integrator.x.len();
        if x0.len() != n || x1.len() != n {
            return Err(ShellError::InvalidInput(format!(
                "time_of_impact: {} and {} positions for {n} vertices",
                x0.len(),
                x1.len()
            )));
        }
        Ok(())
    }

    /// Sets the broad phase's limit on stored candidate pairs (default
    /// [`crate::contact::broad::MAX_PAIRS_PER_TRIANGLE`] per triangle).
    pub fn set_candidate_limit(&mut self, limit: usize) {
        self.contact.set_pair_limit(limit);
    }

    /// Max norm of the net force on free vertices at the current positions (N).
    pub fn residual(&self) -> f64 {
        self.forces().iter().map(|f| f.norm()).fold(0.0, f64::max)
    }

    /// Support reactions: the force the supports exert on each fixed vertex
    /// (= ∇E − weight there), N; zero on free vertices.
    pub fn reactions(&self) -> Vec<V3> {
        let n = self.integrator.x.len();
        let mut grad = vec![V3::zeros(); n];
        self.energy.add_gradient(&self.integrator.x, &mut grad);
        for (c, &k) in self.couplings.iter().zip(&self.coupling_k) {
            c.add_gradient(&self.integrator.x, k, &mut grad);
        }
        if let Some((r, p)) = self.repulsion_term() {
            r.add_gradient(&self.integrator.x, p, &mut grad);
            self.edge_repulsion
                .add_gradient(&self.integrator.x, &mut grad);
            if let Some(b) = &self.barrier {
                b.add_gradient(&self.integrator.x, p, &mut grad);
            }
        }
        (0..n)
            .map(|i| {
                if self.fixed[i] {
                    let w = self
                        .options
                        .gravity
                        .map_or(V3::zeros(), |g| g * self.physical_mass[i]);
                    grad[i] - w
                } else {
                    V3::zeros()
                }
            })
            .collect()
    }

    /// Elastic energies at the current positions.
    pub fn energy(&self) -> EnergyBreakdown {
        self.energy.energy(&self.integrator.x)
    }

    /// Every intersecting triangle pair, by the exhaustive exact check
    /// (independent of the BVH).
    pub fn intersections(&self) -> Vec<IntersectionPair> {
        self.contact.exhaustive_pairs(&self.integrator.x)
    }

    /// Crossings found by the last step's contact phase.
    pub fn last_crossings(&self) -> &[Crossing] {
        &self.crossings
    }

    /// Broad + narrow phase at the current positions (no push): number of
    /// intersecting pairs; the crossings replace [`Simulation::last_crossings`].
    pub fn detect(&mut self) -> Result<usize, ShellError> {
        let n = self.contact.detect(&self.integrator.x, &mut self.crossings);
        if let Some(r) = self.repulsion.as_mut() {
            r.set_crossings(&self.crossings, self.contact.edge_triangles());
        }
        self.contact_stale = n.is_err();
        n
    }

    /// One step (see the module docs).
    pub fn step(&mut self) -> Result<StepReport, ShellError> {
        if self.contact_stale && self.repulsion.is_some() {
            // The repulsion needs candidates at the current positions.
            self.detect()?;
        }
        if self.masses_dirty
            || (self.options.mass_update_interval > 0
                && self.steps_since_masses >= self.options.mass_update_interval)
        {
            self.update_masses();
        }
        let energy = &self.energy;
        let couplings = &self.couplings;
        let coupling_k = &self.coupling_k;
        let fixed = &self.fixed;
        let weight = self.options.gravity.map(|g| (&self.physical_mass[..], g));
        let repulsion = self
            .repulsion
            .as_ref()
            .map(|r| (r, self.contact.proximity_pairs()));
        let scratch = &mut self.scratch;
        let mut out = ForceInfo::default();
        let mut uncovered = false;
        let nm = self.integrator.step(&mut self.force, |x, f| {
            out = net_force(
                energy, couplings, coupling_k, repulsion, weight, fixed, x, f, scratch,
            );
            uncovered |= out.uncovered;
            Ok(())
        })?;
        if uncovered {
            // A new contact: fold its stiffness into the masses next step.
            self.masses_dirty = true;
        }
        self.steps += 1;
        self.steps_since_masses += 1;
        let mut report = StepReport {
            step: self.steps,
            residual: out.residual,
            energy: out.energy,
            coupling_energy: out.coupling,
            repulsion_energy: out.repulsion,
            kinetic_energy: nm.kinetic_energy,
            kinetic_reset: nm.reset,
            max_displacement: nm.max_displacement,
            ..Default::default()
        };
        if !self
            .integrator
            .x
            .iter()
            .all(|v| v.x.is_finite() && v.y.is_finite() && v.z.is_finite())
        {
            return Err(ShellError::NonFinite {
                what: "positions (the relaxation diverged)".into(),
            });
        }
        if self.options.contact.enabled {
            report.candidate_pairs = self.contact.broad_phase(&self.integrator.x)?;
            self.crossings.clear();
            report.crossing_pairs = self
                .contact
                .narrow_phase(&self.integrator.x, &mut self.crossings);
            report.crossings = self.crossings.len();
            if let Some(r) = self.repulsion.as_mut() {
                r.set_crossings(&self.crossings, self.contact.edge_triangles());
            }
            self.contact_stale = false;
            if !self.crossings.is_empty() {
                report.max_push = self.apply_push();
            }
        }
        self.last = report;
        Ok(report)
    }

    /// Saturated contour push of the current crossings, applied to free
    /// vertices. Returns the largest displacement.
    fn apply_push(&mut self) -> f64 {
        self.push.iter_mut().for_each(|p| *p = V3::zeros());
        self.contact
            .accumulate_push(&self.integrator.x, &self.crossings, &mut self.push);
        if self.options.contact.order_push {
            for c in &self.crossings {
                add_order_push(
                    &self.integrator.x,
                    self.mesh.triangles(),
                    self.mesh.triangle_panels(),
                    &self.vertex_panel,
                    &self.order_sites,
                    c,
                    &mut self.push,
                );
            }
        }
        let opts = ContourOptions {
            h0: self.h0,
            g0: self.options.contact.g0,
        };
        let mut max: f64 = 0.0;
        for i in 0..self.push.len() {
            if self.fixed[i] || self.push[i] == V3::zeros() {
                continue;
            }
            let dx = saturate(&self.push[i], &opts);
            max = max.max(dx.norm());
            self.integrator.x[i] += dx;
        }
        max
    }

    fn at_rest(&self, r: &StepReport) -> bool {
        r.residual <= self.residual_tol && r.max_displacement <= self.displacement_tol
    }

    /// Steps until the panels are intersection-free (exhaustive check) and
    /// — if `require_rest` — at rest, or until `max_steps` more steps are
    /// done. `progress` is called every `progress_every` steps (0 = never)
    /// and may return `false` to stop early (then the result is
    /// `NotConverged` as at the step limit).
    pub fn run(
        &mut self,
        max_steps: usize,
        progress_every: usize,
        mut progress: impl FnMut(&StepReport) -> bool,
    ) -> Result<RunReport, ShellError> {
        let require_rest = self.options.require_rest;
        let contact = self.options.contact.enabled;
        for _ in 0..max_steps {
            let r = self.step()?;
            if progress_every > 0 && r.step % progress_every == 0 && !progress(&r) {
                break;
            }
            if r.crossing_pairs == 0 && (!require_rest || self.at_rest(&r)) {
                let remaining = if contact {
                    self.intersections().len()
                } else {
                    0
                };
                if remaining == 0 {
                    return Ok(RunReport {
                        steps: self.steps,
                        intersections: 0,
                        last: r,
                    });
                }
            }
        }
        let pairs = if contact {
            self.intersections()
        } else {
            Vec::new()
        };
        let r = self.last;
        if pairs.is_empty() && (!require_rest || self.at_rest(&r)) && self.steps > 0 {
            return Ok(RunReport {
                steps: self.steps,
                intersections: 0,
                last: r,
            });
        }
        Err(ShellError::NotConverged {
            steps: self.steps,
            remaining_pairs: pairs.len(),
            sites: pairs
                .iter()
                .take(5)
                .map(|p| IntersectionSite {
                    panel_a: p.panels[0],
                    panel_b: p.panels[1],
                    triangles: p.triangles,
                    point: [p.point.x, p.point.y, p.point.z],
                })
                .collect(),
            residual: r.residual,
            kinetic_energy: r.kinetic_energy,
        })
    }
}

/// The CCD's bound on swept candidate pairs: the broad phase's per-triangle
/// limit (past it a step counts as impacting).
fn swept_pair_limit(triangles: usize) -> usize {
    crate::contact::broad::MIN_PAIR_LIMIT
        .max(crate::contact::broad::MAX_PAIRS_PER_TRIANGLE.saturating_mul(triangles))
}
