//! `ShellMesh` and `ShellSimulation`: thin handles over the `shell` kernel
//! (crates/shell). No physics here: numpy in/out, errors and panics become
//! Python exceptions, the GIL is released while the kernel steps.

use ::shell::{
    ContactOptions, Coupling, CouplingKind, EnergyBreakdown, EnergyOptions, HessianStructure,
    Material, NewmarkOptions, PairDistance, Point, RodStrip, ShellError, ShellMesh, Simulation,
    SimulationOptions, StepReport, StripOptions, V3,
};
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyList};

use crate::arrays;
use crate::guard::guarded_with;

pyo3::create_exception!(
    interlace._core,
    ShellNotConverged,
    PyRuntimeError,
    "The shell relaxation reached its step limit (or was stopped) with intersections left or not at rest."
);

/// ShellError → Python: non-convergence → `ShellNotConverged` (a
/// RuntimeError), everything else → ValueError; the Rust message either way.
/// (vertices (m, 4), u (m, 4, 3)) of `repulsion_gauss_newton`.
type GaussNewtonArrays<'py> = (Bound<'py, PyArray2<i64>>, Bound<'py, PyArray3<f64>>);
/// (d (m,), vertices (m, 4), ∇d (m, 4, 3)) of `pair_distances`.
type PairDistanceArrays<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<i64>>,
    Bound<'py, PyArray3<f64>>,
);

/// A coupling's point from Python: a vertex id, or one or two
/// (vertex, weight) pairs.
#[derive(FromPyObject)]
enum PointArg {
    Vertex(usize),
    Weighted(Vec<(usize, f64)>),
}

impl PointArg {
    fn point(self, name: &str) -> PyResult<Point> {
        match self {
            PointArg::Vertex(i) => Ok(Point::vertex(i)),
            PointArg::Weighted(t) => match t[..] {
                [(i, w)] => Ok(Point {
                    ids: [i, i],
                    weights: [w, 0.0],
                }),
                [(i, wi), (j, wj)] => Ok(Point {
                    ids: [i, j],
                    weights: [wi, wj],
                }),
                _ => Err(PyValueError::new_err(format!(
                    "add_coupling: {name} must be a vertex id or one or two (vertex, weight) pairs, got {} pairs",
                    t.len()
                ))),
            },
        }
    }
}

fn shell_err(e: ShellError) -> PyErr {
    match e {
        ShellError::NotConverged { .. } => ShellNotConverged::new_err(e.to_string()),
        other => PyValueError::new_err(other.to_string()),
    }
}

/// Runs kernel code; a panic becomes RuntimeError instead of unwinding into Python.
fn guard<T>(f: impl FnOnce() -> Result<T, ShellError>) -> PyResult<T> {
    guarded_with(f, shell_err)
}

fn points(a: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<V3>> {
    let rows = arrays::rows::<3>(a, what)?;
    Ok(rows.iter().map(|r| V3::new(r[0], r[1], r[2])).collect())
}

fn array3<'py>(py: Python<'py>, v: &[V3]) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let flat: Vec<f64> = v.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    PyArray1::from_vec(py, flat).reshape([v.len(), 3])
}

fn array_tris<'py>(py: Python<'py>, t: &[[usize; 3]]) -> PyResult<Bound<'py, PyArray2<i64>>> {
    let flat: Vec<i64> = t.iter().flatten().map(|&v| v as i64).collect();
    PyArray1::from_vec(py, flat).reshape([t.len(), 3])
}

fn ids<'py>(py: Python<'py>, v: &[usize]) -> Bound<'py, PyArray1<i64>> {
    PyArray1::from_vec(py, v.iter().map(|&i| i as i64).collect())
}

fn energy_dict<'py>(py: Python<'py>, e: &EnergyBreakdown) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("membrane", e.membrane)?;
    d.set_item("length", e.length)?;
    d.set_item("area", e.area)?;
    d.set_item("bending", e.bending)?;
    d.set_item("gauss", e.gauss)?;
    d.set_item("total", e.total())?;
    Ok(d)
}

fn report_dict<'py>(py: Python<'py>, r: &StepReport) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("step", r.step)?;
    d.set_item("crossing_pairs", r.crossing_pairs)?;
    d.set_item("crossings", r.crossings)?;
    d.set_item("candidate_pairs", r.candidate_pairs)?;
    d.set_item("residual", r.residual)?;
    d.set_item("kinetic_energy", r.kinetic_energy)?;
    d.set_item("max_displacement", r.max_displacement)?;
    d.set_item("max_push", r.max_push)?;
    d.set_item("energy", energy_dict(py, &r.energy)?)?;
    d.set_item("coupling_energy", r.coupling_energy)?;
    d.set_item("kinetic_reset", r.kinetic_reset)?;
    Ok(d)
}

/// Panel meshes of one shell simulation (concatenated vertex arrays, a panel
/// id per triangle).
#[pyclass(name = "ShellMesh", module = "interlace._core", from_py_object)]
#[derive(Clone)]
pub struct PyShellMesh {
    inner: ShellMesh,
}

#[pymethods]
impl PyShellMesh {
    #[new]
    fn new() -> Self {
        PyShellMesh {
            inner: ShellMesh::new(),
        }
    }

    /// Adds the mid-surface strip of a rod (centreline (n+1, 3), m1 (n, 3),
    /// width); returns the panel id.
    #[pyo3(signature = (centreline, m1, width, edge_length=None, rest_length=None, clamp_edges=1, min_rows=5, anchors=Vec::new()))]
    #[allow(clippy::too_many_arguments)]
    fn add_strip(
        &mut self,
        centreline: &Bound<'_, PyAny>,
        m1: &Bound<'_, PyAny>,
        width: f64,
        edge_length: Option<f64>,
        rest_length: Option<f64>,
        clamp_edges: usize,
        min_rows: usize,
        anchors: Vec<usize>,
    ) -> PyResult<usize> {
        let x = points(centreline, "centreline")?;
        let m = points(m1, "m1")?;
        let opts = StripOptions {
            edge_length,
            rest_length,
            clamp_edges,
            min_rows,
            anchors,
        };
        let mesh = &mut self.inner;
        guard(|| {
            mesh.add_strip(
                RodStrip {
                    centreline: &x,
                    m1: &m,
                    width,
                },
                &opts,
            )
        })
    }

    /// Adds a caller mesh as one panel: vertices (k, 3), triangles (m, 3)
    /// with panel-local ids, rest (k, 3) defaulting to the vertices.
    #[pyo3(signature = (vertices, triangles, rest=None))]
    fn add_mesh(
        &mut self,
        vertices: &Bound<'_, PyAny>,
        triangles: &Bound<'_, PyAny>,
        rest: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<usize> {
        let v = points(vertices, "vertices")?;
        let t = arrays::id_rows::<3>(triangles, "triangles")?;
        let r = rest.map(|r| points(r, "rest")).transpose()?;
        let mesh = &mut self.inner;
        guard(|| mesh.add_mesh(&v, r.as_deref(), &t))
    }

    #[getter]
    fn n_panels(&self) -> usize {
        self.inner.panels().len()
    }
    #[getter]
    fn n_vertices(&self) -> usize {
        self.inner.vertex_count()
    }
    #[getter]
    fn n_triangles(&self) -> usize {
        self.inner.triangle_count()
    }
    #[getter]
    fn vertices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        array3(py, self.inner.positions())
    }
    #[getter]
    fn rest_vertices<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        array3(py, self.inner.rest_positions())
    }
    #[getter]
    fn triangles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<i64>>> {
        array_tris(py, self.inner.triangles())
    }
    #[getter]
    fn triangle_panels<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        ids(py, self.inner.triangle_panels())
    }
    #[getter]
    fn vertex_panels<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        ids(py, &self.inner.vertex_panels())
    }
    /// All support vertices of all strip panels.
    #[getter]
    fn supports<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        ids(py, &self.inner.support_vertices())
    }

    /// Bookkeeping of panel `panel`: vertex/triangle ranges, centreline and
    /// support vertex ids, and the strip layout (None for caller meshes).
    fn panel<'py>(&self, py: Python<'py>, panel: usize) -> PyResult<Bound<'py, PyDict>> {
        let p = self
            .inner
            .panels()
            .get(panel)
            .ok_or_else(|| PyValueError::new_err(format!("no panel {panel}")))?;
        let d = PyDict::new(py);
        d.set_item("vertex_offset", p.vertex_offset)?;
        d.set_item("vertex_count", p.vertex_count)?;
        d.set_item("triangle_offset", p.triangle_offset)?;
        d.set_item("triangle_count", p.triangle_count)?;
        d.set_item("centreline", ids(py, &p.centreline))?;
        d.set_item("supports", ids(py, &p.supports))?;
        match &p.strip {
            Some(s) => {
                let l = PyDict::new(py);
                l.set_item("rest_length", s.rest_length)?;
                l.set_item("width", s.width)?;
                l.set_item("rows", s.rows)?;
                l.set_item("segments", s.segments)?;
                l.set_item("edge_length", s.edge_length)?;
                l.set_item("rod_edges", s.rod_edges)?;
                l.set_item("rod_vertex_s", s.rod_vertex_s.clone())?;
                l.set_item("rod_s", s.rod_s.clone())?;
                l.set_item("min_aspect", s.min_aspect)?;
                l.set_item("max_aspect", s.max_aspect)?;
                d.set_item("strip", l)?;
            }
            None => d.set_item("strip", py.None())?,
        }
        Ok(d)
    }

    /// Mesh vertex (global id) nearest rod vertex `rod_vertex` of strip `panel`.
    fn centreline_vertex(&self, panel: usize, rod_vertex: usize) -> PyResult<usize> {
        guard(|| self.inner.centreline_vertex(panel, rod_vertex))
    }

    /// Vertex nearest `point` (restricted to `panel` if given).
    #[pyo3(signature = (point, panel=None))]
    fn nearest_vertex(&self, point: &Bound<'_, PyAny>, panel: Option<usize>) -> PyResult<usize> {
        let point = arrays::point(point, "point")?;
        self.inner
            .nearest_vertex(&V3::new(point[0], point[1], point[2]), panel)
            .ok_or_else(|| {
                PyValueError::new_err("no vertex to search (empty mesh or unknown panel)")
            })
    }
}

/// A shell relaxation: Newmark pseudo-dynamics with intersection-contour
/// pushes (see the `shell` crate docs).
/// (vertex, triangle) pairs from an (m, 2) array.
fn pair_list(pairs: &Bound<'_, PyAny>) -> PyResult<Vec<(usize, usize)>> {
    let rows = arrays::id_rows::<2>(pairs, "pairs")?;
    Ok(rows.into_iter().map(|[v, t]| (v, t)).collect())
}

/// A list of (vertex, triangle) or (edge, edge) pairs.
type PairList = Vec<(usize, usize)>;
/// (pairs (k, 2), gaps (k,)) of `edge_contact_pairs`.
type EdgePairArrays<'py> = (Bound<'py, PyArray2<i64>>, Bound<'py, PyArray1<f64>>);

/// The arrays of `pair_distances` / `edge_pair_distances`.
fn distance_arrays<'py>(
    py: Python<'py>,
    out: &[PairDistance],
) -> PyResult<PairDistanceArrays<'py>> {
    let m = out.len();
    let d: Vec<f64> = out.iter().map(|o| o.distance).collect();
    let ids: Vec<i64> = out
        .iter()
        .flat_map(|o| o.vertices.map(|i| i as i64))
        .collect();
    let g: Vec<f64> = out
        .iter()
        .flat_map(|o| o.gradient.iter().flat_map(|v| [v.x, v.y, v.z]))
        .collect();
    Ok((
        PyArray1::from_vec(py, d),
        PyArray1::from_vec(py, ids).reshape([m, 4])?,
        PyArray1::from_vec(py, g).reshape([m, 4, 3])?,
    ))
}

/// (rows (nnz,), cols (nnz,)) of `hessian_structure`.
type HessianEntries<'py> = (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<i64>>);

#[pyclass(name = "ShellSimulation", module = "interlace._core")]
pub struct PyShellSimulation {
    inner: Simulation,
    /// The structure of `hessian_structure` and its constraint pairs
    /// (vertex–face, edge–edge).
    hessian: Option<(HessianStructure, PairList, PairList)>,
}

impl PyShellSimulation {
    /// Optional (n, 3) positions of a call, checked against the mesh.
    fn positions_arg(&self, a: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Vec<V3>>> {
        self.positions_named(a, "positions")
    }

    /// As `positions_arg`, for an argument called `name`.
    fn positions_named(
        &self,
        a: Option<&Bound<'_, PyAny>>,
        name: &str,
    ) -> PyResult<Option<Vec<V3>>> {
        let Some(a) = a else { return Ok(None) };
        let x = points(a, name)?;
        let n = self.inner.positions().len();
        if x.len() != n {
            return Err(PyValueError::new_err(format!(
                "{name}: expected {n} rows, got {}",
                x.len()
            )));
        }
        if !x.iter().all(|v| v.iter().all(|c| c.is_finite())) {
            return Err(PyValueError::new_err(format!("{name}: non-finite value")));
        }
        Ok(Some(x))
    }
}

#[pymethods]
impl PyShellSimulation {
    /// `materials`: one (E, nu, t, rho) per panel, or a single one for all.
    #[new]
    #[pyo3(signature = (mesh, materials, *, dt=1.0, stability=1.0, corrector_iterations=1,
        corrector_tolerance=1e-3, viscous_damping=0.0, kinetic_damping=true, gravity=None,
        contact=true, self_contact=true, h0=None, g0=1.0, repulsion=true, coupling_stiffness=None,
        residual_tolerance=None, displacement_tolerance=None, require_rest=true,
        mass_update_interval=200, membrane=true, bending=true, length_coefficient=0.0,
        area_coefficient=0.0, bending_coefficient=None, gauss_curvature=true))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        mesh: &PyShellMesh,
        materials: Vec<(f64, f64, f64, f64)>,
        dt: f64,
        stability: f64,
        corrector_iterations: usize,
        corrector_tolerance: f64,
        viscous_damping: f64,
        kinetic_damping: bool,
        gravity: Option<&Bound<'_, PyAny>>,
        contact: bool,
        self_contact: bool,
        h0: Option<f64>,
        g0: f64,
        repulsion: bool,
        coupling_stiffness: Option<f64>,
        residual_tolerance: Option<f64>,
        displacement_tolerance: Option<f64>,
        require_rest: bool,
        mass_update_interval: usize,
        membrane: bool,
        bending: bool,
        length_coefficient: f64,
        area_coefficient: f64,
        bending_coefficient: Option<f64>,
        gauss_curvature: bool,
    ) -> PyResult<Self> {
        let gravity = gravity.map(|g| arrays::point(g, "gravity")).transpose()?;
        let panels = mesh.inner.panels().len();
        let mats: Vec<Material> = materials
            .iter()
            .map(|&(young, poisson, thickness, density)| Material {
                young,
                poisson,
                thickness,
                density,
            })
            .collect();
        let mats = match mats.len() {
            1 => vec![mats[0]; panels],
            n if n == panels => mats,
            n => {
                return Err(PyValueError::new_err(format!(
                    "materials: {n} given for {panels} panels (give one per panel or one for all)"
                )))
            }
        };
        let options = SimulationOptions {
            newmark: NewmarkOptions {
                dt,
                stability,
                corrector_iterations,
                corrector_tolerance,
                viscous_damping,
                kinetic_damping,
            },
            energy: EnergyOptions {
                membrane,
                bending,
                length_coefficient,
                area_coefficient,
                bending_coefficient,
                gauss_curvature,
            },
            contact: ContactOptions {
                enabled: contact,
                self_contact,
                h0,
                g0,
                repulsion,
                ..ContactOptions::default()
            },
            gravity: gravity.map(|g| V3::new(g[0], g[1], g[2])),
            coupling_stiffness,
            residual_tolerance,
            displacement_tolerance,
            require_rest,
            mass_update_interval,
        };
        let m = mesh.inner.clone();
        let inner = py.detach(|| guard(|| Simulation::new(m, &mats, options)))?;
        Ok(PyShellSimulation {
            inner,
            hessian: None,
        })
    }

    /// Fixes vertices (global ids) where they are.
    fn fix_vertices(&mut self, vertices: Vec<usize>) -> PyResult<()> {
        guard(|| self.inner.fix_vertices(&vertices))
    }

    /// Fixes the support vertices of every strip panel.
    fn fix_supports(&mut self) -> PyResult<()> {
        guard(|| self.inner.fix_supports())
    }

    /// Frees every vertex.
    fn release_all(&mut self) {
        self.inner.release_all()
    }

    /// Adds a coupling spring between the points a and b holding either the
    /// vector p_a − p_b = vector or the distance |p_a − p_b| = distance;
    /// returns its index. A point is a vertex id or one or two
    /// (vertex, weight) pairs with weights summing to 1 (a place along a
    /// mesh edge).
    /// With `frame` = [P, Q, R, S] (vertex ids of the over panel, t = x_Q −
    /// x_P along it, x_S − x_R across it) the vector is held in that frame
    /// at the current positions and turns with the panel.
    #[pyo3(signature = (a, b, *, vector=None, distance=None, stiffness=None, frame=None))]
    fn add_coupling(
        &mut self,
        a: PointArg,
        b: PointArg,
        vector: Option<&Bound<'_, PyAny>>,
        distance: Option<f64>,
        stiffness: Option<f64>,
        frame: Option<[usize; 4]>,
    ) -> PyResult<usize> {
        let vector = vector.map(|v| arrays::point(v, "vector")).transpose()?;
        let (a, b) = (a.point("a")?, b.point("b")?);
        let coupling = match (vector, distance, frame) {
            (Some(v), None, None) => {
                Coupling::new(a, b, CouplingKind::Vector(V3::new(v[0], v[1], v[2])))
            }
            (Some(v), None, Some(f)) => guard(|| {
                Coupling::framed(a, b, V3::new(v[0], v[1], v[2]), f, self.inner.positions())
            })?,
            (None, Some(d), None) => Coupling::new(a, b, CouplingKind::Distance(d)),
            _ => return Err(PyValueError::new_err(
                "add_coupling: give exactly one of vector= or distance= (frame= only with vector=)",
            )),
        };
        guard(|| {
            self.inner.add_coupling(Coupling {
                stiffness,
                ..coupling
            })
        })
    }

    /// One step; returns its report.
    fn step<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let sim = &mut self.inner;
        let r = py.detach(|| guard(|| sim.step()))?;
        report_dict(py, &r)
    }

    /// Steps until intersection-free (exhaustive check) and at rest, or
    /// `max_steps` more steps. `callback(report)` is called every
    /// `progress_every` steps with the GIL held; returning False stops the
    /// run. Raises ShellNotConverged at the limit (the geometry reached is
    /// kept: read `positions`).
    #[pyo3(signature = (max_steps, progress_every=0, callback=None))]
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        max_steps: usize,
        progress_every: usize,
        callback: Option<Py<PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let sim = &mut self.inner;
        let mut cb_err: Option<PyErr> = None;
        let every = if callback.is_some() {
            progress_every
        } else {
            0
        };
        let result = py.detach(|| {
            guard(|| {
                // Called every step so that Ctrl-C (Python's signal handlers) is seen
                // within a step; the callback itself only every `every` steps.
                sim.run(max_steps, 1, |r| {
                    Python::attach(|py| {
                        if let Err(e) = py.check_signals() {
                            cb_err = Some(e);
                            return false;
                        }
                        let Some(cb) = callback
                            .as_ref()
                            .filter(|_| every > 0 && r.step % every == 0)
                        else {
                            return true;
                        };
                        let out = report_dict(py, r).and_then(|d| cb.call1(py, (d,)));
                        match out {
                            Ok(v) => v.bind(py).cast::<PyBool>().map_or(true, |b| b.is_true()),
                            Err(e) => {
                                cb_err = Some(e);
                                false
                            }
                        }
                    })
                })
            })
        });
        if let Some(e) = cb_err {
            return Err(e);
        }
        let rep = result?;
        let d = PyDict::new(py);
        d.set_item("steps", rep.steps)?;
        d.set_item("intersections", rep.intersections)?;
        d.set_item("last", report_dict(py, &rep.last)?)?;
        Ok(d)
    }

    /// Every intersecting triangle pair (exhaustive exact check): a list of
    /// dicts {triangles: (i, j), panels: (a, b), point: (x, y, z)}.
    fn intersections<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let sim = &self.inner;
        let pairs = py.detach(|| guard(|| Ok(sim.intersections())))?;
        let out = PyList::empty(py);
        for p in pairs {
            let d = PyDict::new(py);
            d.set_item("triangles", (p.triangles[0], p.triangles[1]))?;
            d.set_item("panels", (p.panels[0], p.panels[1]))?;
            d.set_item("point", (p.point.x, p.point.y, p.point.z))?;
            out.append(d)?;
        }
        Ok(out)
    }

    /// Number of intersecting triangle pairs (exhaustive exact check).
    fn intersection_count(&self, py: Python<'_>) -> PyResult<usize> {
        let sim = &self.inner;
        py.detach(|| guard(|| Ok(sim.intersections().len())))
    }

    /// Elastic energies by term (J).
    fn energy<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let e = guard(|| Ok(self.inner.energy()))?;
        energy_dict(py, &e)
    }

    /// Max norm of the net force on free vertices (N).
    fn residual(&self) -> PyResult<f64> {
        guard(|| Ok(self.inner.residual()))
    }

    /// Net force (n, 3), zero on fixed vertices (N).
    fn forces<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let f = guard(|| Ok(self.inner.forces()))?;
        array3(py, &f)
    }

    /// Total potential (J): elastic + coupling springs + repulsion − Σ m g·x,
    /// at `positions` (n, 3) if given, else at the current positions, over
    /// the current repulsion candidates (see `refresh_contact`).
    #[pyo3(signature = (positions=None))]
    fn potential(&self, py: Python<'_>, positions: Option<&Bound<'_, PyAny>>) -> PyResult<f64> {
        let x = self.positions_arg(positions)?;
        let sim = &self.inner;
        py.detach(|| {
            guard(|| {
                Ok(match &x {
                    Some(x) => sim.potential_at(x),
                    None => sim.potential(),
                })
            })
        })
    }

    /// Gradient of `potential` (n, 3) = −forces, zero on fixed vertices (N),
    /// at `positions` if given, else at the current positions; without the
    /// proximity repulsion's part if `repulsion` is false.
    #[pyo3(signature = (positions=None, repulsion=true))]
    fn gradient<'py>(
        &self,
        py: Python<'py>,
        positions: Option<&Bound<'_, PyAny>>,
        repulsion: bool,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let x = self.positions_arg(positions)?;
        let sim = &self.inner;
        let g = py.detach(|| {
            guard(|| {
                let x = x.as_deref().unwrap_or(sim.positions());
                let f = if repulsion {
                    sim.forces_at(x)
                } else {
                    sim.forces_without_repulsion_at(x)
                };
                Ok(f.iter().map(|v| -v).collect::<Vec<V3>>())
            })
        })?;
        array3(py, &g)
    }

    /// Broad + narrow phase at the current positions: refreshes the repulsion
    /// candidates used by `potential`, `gradient`, `forces`, `residual`;
    /// returns the number of intersecting triangle pairs it found. Raises
    /// ValueError ("contact broad phase: more than N candidate triangle
    /// pairs ...") where the broad phase's bounded list overflows.
    fn refresh_contact(&mut self, py: Python<'_>) -> PyResult<usize> {
        let sim = &mut self.inner;
        py.detach(|| guard(|| sim.refresh_contact()))
    }

    /// Conservative time of impact in [0, 1] of the straight step from
    /// `start` to `end` (n, 3), over every vertex–triangle and edge–edge pair
    /// of different panels (additive CCD); 1.0 if nothing comes into contact.
    fn time_of_impact(
        &self,
        py: Python<'_>,
        start: &Bound<'_, PyAny>,
        end: &Bound<'_, PyAny>,
    ) -> PyResult<f64> {
        let a = self
            .positions_named(Some(start), "start")?
            .unwrap_or_default();
        let b = self.positions_named(Some(end), "end")?.unwrap_or_default();
        let sim = &self.inner;
        py.detach(|| guard(|| sim.time_of_impact(&a, &b)))
    }

    /// Sets the most candidate triangle pairs the broad phase may store
    /// (default 256 per triangle, at least 2²⁰); beyond it a step or
    /// `refresh_contact` fails with a clear error instead of exhausting memory.
    fn set_candidate_limit(&mut self, limit: usize) {
        self.inner.set_candidate_limit(limit);
    }

    /// Active repulsion pairs (k, 2): (vertex, triangle) closer than δ among
    /// the current candidates.
    fn active_repulsion_pairs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<i64>>> {
        let p = self.inner.active_repulsion_pairs();
        let flat: Vec<i64> = p.iter().flat_map(|&(v, t)| [v as i64, t as i64]).collect();
        PyArray1::from_vec(py, flat).reshape([p.len(), 2])
    }

    /// Gauss–Newton factors of the repulsion at the current positions:
    /// (vertices (m, 4), u (m, 4, 3)) with u = √k∇d of each active pair, so
    /// that Σ u uᵀ is the repulsion's Hessian without its −k(δ − d)∇²d part.
    fn repulsion_gauss_newton<'py>(&self, py: Python<'py>) -> PyResult<GaussNewtonArrays<'py>> {
        let gn = guard(|| Ok(self.inner.repulsion_gauss_newton()))?;
        let m = gn.len();
        let ids: Vec<i64> = gn.iter().flat_map(|(v, _)| v.map(|i| i as i64)).collect();
        let u: Vec<f64> = gn
            .iter()
            .flat_map(|(_, u)| u.iter().flat_map(|v| [v.x, v.y, v.z]).collect::<Vec<_>>())
            .collect();
        Ok((
            PyArray1::from_vec(py, ids).reshape([m, 4])?,
            PyArray1::from_vec(py, u).reshape([m, 4, 3])?,
        ))
    }

    /// Distances of (vertex, triangle) pairs (m, 2) at `positions` (default:
    /// the current ones) and their gradients: (d (m,), vertices (m, 4) = the
    /// vertex and the triangle's corners, ∇d (m, 4, 3)); zero gradient at d = 0.
    #[pyo3(signature = (pairs, positions=None))]
    fn pair_distances<'py>(
        &self,
        py: Python<'py>,
        pairs: &Bound<'_, PyAny>,
        positions: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PairDistanceArrays<'py>> {
        let list = pair_list(pairs)?;
        let x = self.positions_arg(positions)?;
        let sim = &self.inner;
        let out = py.detach(|| {
            guard(|| sim.pair_distances(x.as_deref().unwrap_or(sim.positions()), &list))
        })?;
        distance_arrays(py, &out)
    }

    /// Distances of (edge, edge) pairs (m, 2) (edge ids of the mesh's
    /// topology) at `positions` (default: the current ones) and their
    /// gradients: (d (m,), vertices (m, 4) = the two edges' ends, ∇d (m, 4, 3));
    /// zero gradient at d = 0.
    #[pyo3(signature = (pairs, positions=None))]
    fn edge_pair_distances<'py>(
        &self,
        py: Python<'py>,
        pairs: &Bound<'_, PyAny>,
        positions: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PairDistanceArrays<'py>> {
        let list = pair_list(pairs)?;
        let x = self.positions_arg(positions)?;
        let sim = &self.inner;
        let out = py.detach(|| {
            guard(|| sim.edge_pair_distances(x.as_deref().unwrap_or(sim.positions()), &list))
        })?;
        distance_arrays(py, &out)
    }

    /// Edge–edge contact constraints at the current positions: the
    /// boundary-edge pairs of different panels within `reach` (m) that the
    /// vertex–face constraints do not hold already (near-parallel pairs
    /// dropped; see the `shell` crate's `contact::edge_pairs`). Returns
    /// (pairs (k, 2) of edge ids, gaps (k,) = (t_a + t_b)/2 from `thickness`,
    /// one per panel).
    #[pyo3(signature = (thickness, reach, interior=false))]
    fn edge_contact_pairs<'py>(
        &self,
        py: Python<'py>,
        thickness: Vec<f64>,
        reach: f64,
        interior: bool,
    ) -> PyResult<EdgePairArrays<'py>> {
        if !thickness.iter().all(|t| t.is_finite() && *t >= 0.0) {
            return Err(PyValueError::new_err(format!(
                "thickness: expected finite values >= 0, got {thickness:?}"
            )));
        }
        let sim = &self.inner;
        let out = py.detach(|| guard(|| sim.edge_contact_pairs(&thickness, reach, interior)))?;
        let k = out.len();
        let ids: Vec<i64> = out.iter().flat_map(|p| p.edges.map(|e| e as i64)).collect();
        let gaps: Vec<f64> = out.iter().map(|p| p.gap).collect();
        Ok((
            PyArray1::from_vec(py, ids).reshape([k, 2])?,
            PyArray1::from_vec(py, gaps),
        ))
    }

    /// Sets the edge pairs (k, 2) (edge ids) of the edge–edge repulsion
    /// ½k(δ − d)² of the static solve, replacing the previous ones (δ and k
    /// the vertex–face repulsion's): part of `potential`, `gradient`,
    /// `forces`, `residual` and `hessian_values`, not of the Newmark steps.
    /// Call before `hessian_structure`.
    fn set_edge_repulsion(&mut self, pairs: &Bound<'_, PyAny>) -> PyResult<()> {
        let list = pair_list(pairs)?;
        guard(|| self.inner.set_edge_repulsion(&list))
    }

    // -- static Newton solve with the contact barrier ---------------------

    /// Sets the log-barrier contact (see `static_newton`): gaps (t_a + t_b)/2
    /// from `thickness` (one per panel), width d̂ = `width` × gap, stiffness
    /// κ (N/m; default the repulsion's), over the repulsion's vertex–triangle
    /// candidates and the edge pairs `edge_pairs` (k, 2) (edge ids); with
    /// `follow_edges` also every edge pair of different panels within the
    /// candidates' range, taken anew every iteration of `static_newton`. Part
    /// of `potential`, `gradient`, `forces`, `residual`, `reactions` and
    /// `hessian_values` until `clear_barrier`.
    #[pyo3(signature = (thickness, width, stiffness=None, edge_pairs=None, follow_edges=false))]
    fn set_barrier(
        &mut self,
        thickness: Vec<f64>,
        width: f64,
        stiffness: Option<f64>,
        edge_pairs: Option<&Bound<'_, PyAny>>,
        follow_edges: bool,
    ) -> PyResult<()> {
        let edges = match edge_pairs {
            Some(p) => pair_list(p)?,
            None => Vec::new(),
        };
        guard(|| {
            self.inner
                .set_barrier(&thickness, width, stiffness, &edges)?;
            if follow_edges {
                self.inner.follow_barrier_edges()?;
            }
            Ok(())
        })
    }

    /// Removes the contact barrier.
    fn clear_barrier(&mut self) {
        self.inner.clear_barrier();
    }

    /// Static equilibrium by Newton's method (the `shell` crate's `newton`
    /// module) on the potential with the contact barrier set by
    /// `set_barrier`: sparse Cholesky of the Hessian (diagonal shift where
    /// it is not positive definite), steps capped by a conservative time of
    /// impact that keeps the faces apart, Armijo backtracking, stop at
    /// residual <= `tolerance` (N) or after `max_iterations`. Needs
    /// intersection-free positions; leaves the last accepted iterate.
    /// `callback(report)` is called every iteration with {"iteration",
    /// "energy", "residual", "step", "shift"}; returning False stops (as do
    /// Python's signal handlers, polled every iteration). Returns {"status",
    /// "iterations", "residual_before", "residual", "energy_before",
    /// "energy", "evaluations", "rejected", "impact_limited", "shifted",
    /// "factorisations", "structures", "ahead_pairs", "matrix_nonzeros",
    /// "lowered_pairs", "stall_window"}; status "stalled" after
    /// `stall_window` iterations without progress. `contacts_ahead`: a
    /// direction cut short by the time of impact is solved again with the
    /// contacts its step reaches (crates/shell/src/newton.rs).
    #[pyo3(signature = (max_iterations, tolerance, callback=None, repulsion_curvature=true, contacts_ahead=true))]
    fn static_newton<'py>(
        &mut self,
        py: Python<'py>,
        max_iterations: usize,
        tolerance: f64,
        callback: Option<Py<PyAny>>,
        repulsion_curvature: bool,
        contacts_ahead: bool,
    ) -> PyResult<Bound<'py, PyDict>> {
        let sim = &mut self.inner;
        let mut cb_err: Option<PyErr> = None;
        let options = ::shell::newton::NewtonOptions {
            max_iterations,
            tolerance,
            repulsion_curvature,
            contacts_ahead,
        };
        let result = py.detach(|| {
            guard(|| {
                ::shell::newton::solve(sim, options, |it| {
                    Python::attach(|py| {
                        if let Err(e) = py.check_signals() {
                            cb_err = Some(e);
                            return false;
                        }
                        let Some(cb) = callback.as_ref() else {
                            return true;
                        };
                        let d = PyDict::new(py);
                        let out = (|| -> PyResult<bool> {
                            d.set_item("iteration", it.iteration)?;
                            d.set_item("energy", it.energy)?;
                            d.set_item("residual", it.residual)?;
                            d.set_item("step", it.step)?;
                            d.set_item("shift", it.shift)?;
                            d.set_item("matrix", it.matrix)?;
                            let v = cb.call1(py, (d,))?;
                            Ok(v.bind(py).cast::<PyBool>().map_or(true, |b| b.is_true()))
                        })();
                        match out {
                            Ok(v) => v,
                            Err(e) => {
                                cb_err = Some(e);
                                false
                            }
                        }
                    })
                })
            })
        });
        if let Some(e) = cb_err {
            return Err(e);
        }
        let r = result?;
        let d = PyDict::new(py);
        d.set_item("status", r.status.name())?;
        d.set_item("iterations", r.iterations)?;
        d.set_item("residual_before", r.residual_before)?;
        d.set_item("residual", r.residual)?;
        d.set_item("energy_before", r.energy_before)?;
        d.set_item("energy", r.energy)?;
        d.set_item("evaluations", r.evaluations)?;
        d.set_item("rejected", r.rejected)?;
        d.set_item("impact_limited", r.impact_limited)?;
        d.set_item("projected", r.projected)?;
        d.set_item("shifted", r.shifted)?;
        d.set_item("rescued", r.rescued)?;
        d.set_item("factorisations", r.factorisations)?;
        d.set_item("structures", r.structures)?;
        d.set_item("ahead_pairs", r.ahead_pairs)?;
        d.set_item("matrix_nonzeros", r.matrix_nonzeros)?;
        d.set_item("lowered_pairs", r.lowered_pairs)?;
        d.set_item("contact_pairs", r.contact_pairs)?;
        d.set_item("active_pairs", r.active_pairs)?;
        d.set_item("stall_window", ::shell::newton::STALL_WINDOW)?;
        let [a, f, c, l] = r.seconds;
        let t = PyDict::new(py);
        t.set_item("hessian", a)?;
        t.set_item("factorisation", f)?;
        t.set_item("time_of_impact", c)?;
        t.set_item("line_search", l)?;
        d.set_item("seconds", t)?;
        Ok(d)
    }

    // -- exact Hessian (static solve) ------------------------------------

    /// Builds the fixed sparsity structure of `hessian_values` and keeps it:
    /// the elastic elements, the couplings, the current repulsion candidates
    /// and the constraint pairs `pairs` (m, 2) (vertex, triangle) and
    /// `edge_pairs` (k, 2) (edge, edge), whose multipliers (m + k, in that
    /// order) `hessian_values` takes. Returns (rows, cols) (nnz,) of the
    /// lower triangle over the 3n coordinates (row ≥ col).
    #[pyo3(signature = (pairs=None, edge_pairs=None))]
    fn hessian_structure<'py>(
        &mut self,
        py: Python<'py>,
        pairs: Option<&Bound<'_, PyAny>>,
        edge_pairs: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<HessianEntries<'py>> {
        let list = pairs.map(pair_list).transpose()?.unwrap_or_default();
        let edges = edge_pairs.map(pair_list).transpose()?.unwrap_or_default();
        let sim = &self.inner;
        let s = py.detach(|| guard(|| sim.hessian_structure(&list, &edges)))?;
        let (r, c) = s.entries();
        self.hessian = Some((s, list, edges));
        let to = |v: Vec<usize>| PyArray1::from_vec(py, v.into_iter().map(|i| i as i64).collect());
        Ok((to(r), to(c)))
    }

    /// Values (nnz,) on the structure of the last `hessian_structure` of the
    /// Lagrangian's Hessian obj_factor·∇²Π + Σ λᵢ∇²dᵢ at `positions`
    /// (default: the current ones): Π the potential (elastic terms, couplings,
    /// repulsion over the current candidates), dᵢ the distance of constraint
    /// pair i with multiplier `lagrange[i]` (default 0). The repulsion's
    /// −k(δ − d)∇²d part only if `repulsion_curvature`. Returns (values, the
    /// number of active repulsion pairs left out as outside the structure).
    #[pyo3(signature = (positions=None, lagrange=None, obj_factor=1.0, repulsion_curvature=true))]
    fn hessian_values<'py>(
        &self,
        py: Python<'py>,
        positions: Option<&Bound<'_, PyAny>>,
        lagrange: Option<&Bound<'_, PyAny>>,
        obj_factor: f64,
        repulsion_curvature: bool,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, usize)> {
        let Some((s, pairs, edges)) = self.hessian.as_ref() else {
            return Err(PyValueError::new_err(
                "hessian_values: call hessian_structure first",
            ));
        };
        let lambda: Vec<f64> = match lagrange {
            Some(l) => arrays::vector(l, "lagrange")?,
            None => vec![0.0; pairs.len() + edges.len()],
        };
        if lambda.len() != pairs.len() + edges.len() || !lambda.iter().all(|l| l.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "lagrange: expected {} finite multipliers, got {}",
                pairs.len() + edges.len(),
                lambda.len()
            )));
        }
        if !obj_factor.is_finite() {
            return Err(PyValueError::new_err(format!(
                "obj_factor must be finite, got {obj_factor}"
            )));
        }
        let x = self.positions_arg(positions)?;
        let sim = &self.inner;
        let (values, dropped) = py.detach(|| {
            guard(|| {
                let mut v = vec![0.0; s.nnz()];
                let d = sim.hessian_values(
                    x.as_deref().unwrap_or(sim.positions()),
                    s,
                    obj_factor,
                    pairs,
                    edges,
                    &lambda,
                    repulsion_curvature,
                    &mut v,
                )?;
                Ok((v, d))
            })
        })?;
        Ok((PyArray1::from_vec(py, values), dropped))
    }

    /// Support reactions (n, 3): force of the supports on each fixed vertex (N).
    fn reactions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let f = guard(|| Ok(self.inner.reactions()))?;
        array3(py, &f)
    }

    /// The vertex pairs (a, b) of the couplings (k, 2): for a point between
    /// two vertices, the one of the larger weight.
    fn coupling_pairs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<i64>>> {
        let c = self.inner.couplings();
        let flat: Vec<i64> = c
            .iter()
            .flat_map(|c| [c.a.nearest() as i64, c.b.nearest() as i64])
            .collect();
        PyArray1::from_vec(py, flat).reshape([c.len(), 2])
    }

    /// The points of the couplings: ids (k, 2, 2) and weights (k, 2, 2),
    /// [coupling, a or b, term]; a vertex is (i, i) with weights (1, 0).
    #[allow(clippy::type_complexity)]
    fn coupling_points<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyArray3<i64>>, Bound<'py, PyArray3<f64>>)> {
        let c = self.inner.couplings();
        let ids: Vec<i64> = c
            .iter()
            .flat_map(|c| [c.a.ids, c.b.ids])
            .flatten()
            .map(|i| i as i64)
            .collect();
        let w: Vec<f64> = c
            .iter()
            .flat_map(|c| [c.a.weights, c.b.weights])
            .flatten()
            .collect();
        Ok((
            PyArray1::from_vec(py, ids).reshape([c.len(), 2, 2])?,
            PyArray1::from_vec(py, w).reshape([c.len(), 2, 2])?,
        ))
    }

    /// Energy of the couplings (J), each at its own stiffness.
    fn coupling_energy(&self) -> f64 {
        self.inner.coupling_energy()
    }

    /// Violation of every coupling (m).
    fn coupling_violations<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.coupling_violations())
    }

    /// Current centreline (middle row) of strip `panel` (k, 3).
    fn centreline<'py>(
        &self,
        py: Python<'py>,
        panel: usize,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let c = guard(|| self.inner.centreline(panel))?;
        array3(py, &c)
    }

    /// Replaces the positions (velocities reset).
    fn set_positions(&mut self, positions: &Bound<'_, PyAny>) -> PyResult<()> {
        let x = points(positions, "positions")?;
        guard(|| self.inner.set_positions(&x))
    }

    /// The mesh with the current positions.
    fn current_mesh(&self) -> PyShellMesh {
        PyShellMesh {
            inner: self.inner.current_mesh(),
        }
    }

    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        array3(py, self.inner.positions())
    }
    #[getter]
    fn velocities<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        array3(py, self.inner.velocities())
    }
    #[getter]
    fn triangles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<i64>>> {
        array_tris(py, self.inner.mesh().triangles())
    }
    #[getter]
    fn triangle_panels<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        ids(py, self.inner.mesh().triangle_panels())
    }
    #[getter]
    fn fixed<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        PyArray1::from_vec(py, self.inner.fixed().to_vec())
    }
    #[getter]
    fn steps(&self) -> usize {
        self.inner.steps()
    }
    #[getter]
    fn n_vertices(&self) -> usize {
        self.inner.mesh().vertex_count()
    }
    #[getter]
    fn n_triangles(&self) -> usize {
        self.inner.mesh().triangle_count()
    }
    #[getter]
    fn last_report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        report_dict(py, self.inner.last_report())
    }
    #[getter]
    fn physical_masses<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.physical_masses().to_vec())
    }
    #[getter]
    fn residual_tolerance(&self) -> f64 {
        self.inner.residual_tolerance()
    }
    #[getter]
    fn displacement_tolerance(&self) -> f64 {
        self.inner.displacement_tolerance()
    }
    #[getter]
    fn push_limit(&self) -> f64 {
        self.inner.push_limit()
    }
    #[getter]
    fn mean_edge_length(&self) -> f64 {
        self.inner.mean_edge_length()
    }
    #[getter]
    fn default_coupling_stiffness(&self) -> f64 {
        self.inner.default_coupling_stiffness()
    }
}

/// Vertices (n, 3), triangles (m, 3) and one panel per triangle, read for the
/// proximity queries.
type MeshArrays = (Vec<[f64; 3]>, Vec<[usize; 3]>, Vec<usize>);

fn mesh_arrays(
    vertices: &Bound<'_, PyAny>,
    triangles: &Bound<'_, PyAny>,
    triangle_panels: &Bound<'_, PyAny>,
) -> PyResult<MeshArrays> {
    let x = arrays::rows::<3>(vertices, "vertices")?;
    let tris = arrays::id_rows::<3>(triangles, "triangles")?;
    let panels = arrays::id_rows::<1>(
        &triangle_panels.call_method1("reshape", ((-1i64, 1i64),))?,
        "triangle_panels",
    )?
    .into_iter()
    .map(|r| r[0])
    .collect();
    Ok((x, tris, panels))
}

/// (pairs (k, 2) or (k, 4), distances (k,)) of `near_pairs` and `near_edge_pairs`.
type NearPairArrays<'py> = (Bound<'py, PyArray2<i64>>, Bound<'py, PyArray1<f64>>);

/// Every (vertex, triangle) pair of different panels closer than `reach`
/// (m) at `vertices` (n, 3), with `triangles` (m, 3) and one panel per
/// triangle; `vertex_mask` (n,) / `triangle_mask` (m,) keep the pairs of a
/// selected vertex and a selected triangle. Returns (pairs (k, 2) sorted,
/// exact distances (k,)).
#[pyfunction]
#[pyo3(signature = (vertices, triangles, triangle_panels, reach, vertex_mask=None, triangle_mask=None))]
fn near_pairs<'py>(
    py: Python<'py>,
    vertices: &Bound<'_, PyAny>,
    triangles: &Bound<'_, PyAny>,
    triangle_panels: &Bound<'_, PyAny>,
    reach: f64,
    vertex_mask: Option<&Bound<'_, PyAny>>,
    triangle_mask: Option<&Bound<'_, PyAny>>,
) -> PyResult<NearPairArrays<'py>> {
    let (x, tris, panels) = mesh_arrays(vertices, triangles, triangle_panels)?;
    let mask = |m: Option<&Bound<'_, PyAny>>, name: &str| -> PyResult<Option<Vec<bool>>> {
        m.map(|m| {
            Ok(arrays::vector(m, name)?
                .into_iter()
                .map(|v| v != 0.0)
                .collect())
        })
        .transpose()
    };
    let (vm, tm) = (
        mask(vertex_mask, "vertex_mask")?,
        mask(triangle_mask, "triangle_mask")?,
    );
    let (pairs, d) = py.detach(|| {
        guard(|| {
            ::shell::contact::proximity::near_pairs(
                &x,
                &tris,
                &panels,
                reach,
                vm.as_deref(),
                tm.as_deref(),
            )
        })
    })?;
    let k = pairs.len();
    let flat: Vec<i64> = pairs.iter().flat_map(|p| p.map(|i| i as i64)).collect();
    Ok((
        PyArray1::from_vec(py, flat).reshape([k, 2])?,
        PyArray1::from_vec(py, d),
    ))
}

/// Every pair of edges of different panels closer than `reach` (m) at
/// `vertices` (n, 3), with `triangles` (m, 3) and one panel per triangle.
/// Returns (pairs (k, 4): the two edges' vertices (a₀, a₁, b₀, b₁), sorted;
/// exact segment distances (k,)).
#[pyfunction]
fn near_edge_pairs<'py>(
    py: Python<'py>,
    vertices: &Bound<'_, PyAny>,
    triangles: &Bound<'_, PyAny>,
    triangle_panels: &Bound<'_, PyAny>,
    reach: f64,
) -> PyResult<NearPairArrays<'py>> {
    let (x, tris, panels) = mesh_arrays(vertices, triangles, triangle_panels)?;
    let (pairs, d) = py.detach(|| {
        guard(|| ::shell::contact::proximity::near_edge_pairs(&x, &tris, &panels, reach))
    })?;
    let k = pairs.len();
    let flat: Vec<i64> = pairs.iter().flat_map(|p| p.map(|i| i as i64)).collect();
    Ok((
        PyArray1::from_vec(py, flat).reshape([k, 4])?,
        PyArray1::from_vec(py, d),
    ))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(near_pairs, m)?)?;
    m.add_function(wrap_pyfunction!(near_edge_pairs, m)?)?;
    m.add_class::<PyShellMesh>()?;
    m.add_class::<PyShellSimulation>()?;
    m.add("ShellNotConverged", m.py().get_type::<ShellNotConverged>())?;
    Ok(())
}
