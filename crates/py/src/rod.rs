//! `RodSystem`: a handle over `rod::System` for the IPOPT stages in Python.
//!
//! cyipopt asks for the objective and the gradient in separate calls at the same x;
//! the energy and gradient come from one Rust pass, cached on the exact bits of x.

use std::ops::Range;
use std::sync::Mutex;

use ::rod::{
    ClampEnd, EnergyTerms, OverlapKind, RodError, RodSpec, Stiffness, System, TorsionModel,
};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays;
use crate::guard::{guarded, to_py_err};

struct Cache {
    x: Vec<f64>,
    terms: EnergyTerms,
    grad: Vec<f64>,
}

#[pyclass(name = "RodSystem", module = "interlace._core")]
pub struct PyRodSystem {
    inner: System,
    cache: Mutex<Option<Cache>>,
}

fn overlap_kind(kind: &str) -> PyResult<OverlapKind> {
    match kind {
        "stacked" => Ok(OverlapKind::Stacked),
        "vertical" => Ok(OverlapKind::Vertical),
        "proximity" => Ok(OverlapKind::Proximity),
        other => Err(pyo3::exceptions::PyValueError::new_err(format!(
            "overlap kind {other:?} is not one of \"stacked\", \"vertical\", \"proximity\""
        ))),
    }
}

fn terms_dict<'py>(py: Python<'py>, t: &EnergyTerms) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("bend", t.bend)?;
    d.set_item("twist", t.twist)?;
    d.set_item("stretch", t.stretch)?;
    d.set_item("load", t.load)?;
    d.set_item("total", t.total)?;
    Ok(d)
}

fn flat3<'py>(py: Python<'py>, v: &[[f64; 3]]) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let flat: Vec<f64> = v.iter().flatten().copied().collect();
    PyArray1::from_vec(py, flat).reshape([v.len(), 3])
}

fn flat4<'py>(py: Python<'py>, v: &[[f64; 4]]) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let flat: Vec<f64> = v.iter().flatten().copied().collect();
    PyArray1::from_vec(py, flat).reshape([v.len(), 4])
}

fn range_tuple(r: Range<usize>) -> (usize, usize) {
    (r.start, r.end)
}

impl PyRodSystem {
    fn check_len(&self, x: &[f64]) -> PyResult<()> {
        if x.len() != self.inner.n_vars() {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "x has {} entries, the system has {} variables",
                x.len(),
                self.inner.n_vars()
            )));
        }
        Ok(())
    }

    /// Energy terms and gradient at x, from the cache when x is bitwise the last one.
    fn evaluate<R>(
        &self,
        py: Python<'_>,
        x: &[f64],
        read: impl FnOnce(&EnergyTerms, &[f64]) -> R,
    ) -> PyResult<R> {
        self.check_len(x)?;
        let mut cache = self.cache.lock().unwrap_or_else(|p| p.into_inner());
        let hit = cache
            .as_ref()
            .is_some_and(|c| c.x.iter().zip(x).all(|(a, b)| a.to_bits() == b.to_bits()));
        if !hit {
            let sys = &self.inner;
            let (terms, grad) = py.detach(|| {
                guarded(|| {
                    let mut grad = vec![0.0; x.len()];
                    sys.energy_gradient(x, &mut grad).map(|t| (t, grad))
                })
            })?;
            *cache = Some(Cache {
                x: x.to_vec(),
                terms,
                grad,
            });
        }
        let c = cache.as_ref().expect("cache filled above");
        Ok(read(&c.terms, &c.grad))
    }

    fn invalidate(&self) {
        *self.cache.lock().unwrap_or_else(|p| p.into_inner()) = None;
    }
}

#[pymethods]
impl PyRodSystem {
    #[new]
    fn new() -> Self {
        PyRodSystem {
            inner: System::new(),
            cache: Mutex::new(None),
        }
    }

    /// Adds one rod; returns its index. Stiffness (b11, b22, beta, stretch) in N m², N.
    #[pyo3(signature = (positions, theta, directors, rest_lengths, b11, b22, beta, stretch=0.0,
                        rest_curvature=None, rest_twist=None, vertex_loads=None, reference_twist=None))]
    #[allow(clippy::too_many_arguments)]
    fn add_rod(
        &mut self,
        positions: &Bound<'_, PyAny>,
        theta: &Bound<'_, PyAny>,
        directors: &Bound<'_, PyAny>,
        rest_lengths: &Bound<'_, PyAny>,
        b11: f64,
        b22: f64,
        beta: f64,
        stretch: f64,
        rest_curvature: Option<&Bound<'_, PyAny>>,
        rest_twist: Option<&Bound<'_, PyAny>>,
        vertex_loads: Option<&Bound<'_, PyAny>>,
        reference_twist: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<usize> {
        let spec = RodSpec {
            positions: arrays::rows(positions, "positions")?,
            theta: arrays::vector(theta, "theta")?,
            directors: arrays::rows(directors, "directors")?,
            rest_lengths: arrays::vector(rest_lengths, "rest_lengths")?,
            stiffness: Stiffness {
                b11,
                b22,
                beta,
                stretch,
            },
            rest_curvature: rest_curvature
                .map(|a| arrays::rows(a, "rest_curvature"))
                .transpose()?,
            rest_twist: rest_twist
                .map(|a| arrays::vector(a, "rest_twist"))
                .transpose()?,
            vertex_loads: vertex_loads
                .map(|a| arrays::rows(a, "vertex_loads"))
                .transpose()?,
            reference_twist: reference_twist
                .map(|a| arrays::vector(a, "reference_twist"))
                .transpose()?,
        };
        self.invalidate();
        let sys = &mut self.inner;
        guarded(move || sys.add_rod(spec))
    }

    #[getter]
    fn n_vars(&self) -> usize {
        self.inner.n_vars()
    }
    #[getter]
    fn n_rods(&self) -> usize {
        self.inner.n_rods()
    }
    #[getter]
    fn n_constraints(&self) -> usize {
        self.inner.n_constraints()
    }
    fn n_edges(&self, rod: usize) -> PyResult<usize> {
        self.check_rod(rod)?;
        Ok(self.inner.n_edges(rod))
    }
    fn rod_offset(&self, rod: usize) -> PyResult<usize> {
        self.check_rod(rod)?;
        Ok(self.inner.rod_offset(rod))
    }
    fn position_index(&self, rod: usize, vertex: usize) -> PyResult<usize> {
        self.check_rod(rod)?;
        if vertex > self.inner.n_edges(rod) {
            return Err(pyo3::exceptions::PyIndexError::new_err(format!(
                "rod {rod} has no vertex {vertex}"
            )));
        }
        Ok(self.inner.position_index(rod, vertex))
    }
    fn theta_index(&self, rod: usize, edge: usize) -> PyResult<usize> {
        self.check_rod(rod)?;
        if edge >= self.inner.n_edges(rod) {
            return Err(pyo3::exceptions::PyIndexError::new_err(format!(
                "rod {rod} has no edge {edge}"
            )));
        }
        Ok(self.inner.theta_index(rod, edge))
    }

    fn initial_x<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.initial_x())
    }

    /// Total energy (J) at x.
    fn energy(&self, py: Python<'_>, x: &Bound<'_, PyAny>) -> PyResult<f64> {
        self.evaluate(py, &arrays::vector(x, "x")?, |t, _| t.total)
    }

    /// Gradient of the total energy at x (same cache as `energy`).
    fn gradient<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let g = self.evaluate(py, &arrays::vector(x, "x")?, |_, g| g.to_vec())?;
        Ok(PyArray1::from_vec(py, g))
    }

    /// Energy by term: {bend, twist, stretch, load, total} (J).
    fn energy_terms<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let t = self.evaluate(py, &arrays::vector(x, "x")?, |t, _| *t)?;
        terms_dict(py, &t)
    }

    fn rod_energy_terms<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'_, PyAny>,
        rod: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        self.check_rod(rod)?;
        let x = &arrays::vector(x, "x")?;
        self.check_len(x)?;
        let sys = &self.inner;
        let t = guarded(|| sys.rod_energy(x, rod))?;
        terms_dict(py, &t)
    }

    /// Frames and strains of one rod at x, as a dict of numpy arrays.
    fn frames<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'_, PyAny>,
        rod: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        self.check_rod(rod)?;
        let x = &arrays::vector(x, "x")?;
        self.check_len(x)?;
        let sys = &self.inner;
        let f = guarded(|| sys.frames(x, rod))?;
        let d = PyDict::new(py);
        d.set_item("tangents", flat3(py, &f.tangents)?)?;
        d.set_item("d1", flat3(py, &f.d1)?)?;
        d.set_item("d2", flat3(py, &f.d2)?)?;
        d.set_item("m1", flat3(py, &f.m1)?)?;
        d.set_item("m2", flat3(py, &f.m2)?)?;
        d.set_item("reference_twist", PyArray1::from_vec(py, f.reference_twist))?;
        d.set_item("twist", PyArray1::from_vec(py, f.twist))?;
        d.set_item("curvature", flat4(py, &f.curvature)?)?;
        d.set_item("voronoi_lengths", PyArray1::from_vec(py, f.voronoi_lengths))?;
        Ok(d)
    }

    /// Sources := current frames (energy and material frames unchanged).
    fn reanchor(&mut self, x: &Bound<'_, PyAny>) -> PyResult<()> {
        let x = &arrays::vector(x, "x")?;
        self.check_len(x)?;
        self.invalidate();
        let sys = &mut self.inner;
        guarded(move || sys.reanchor(x))
    }

    /// Largest angle (rad) between a tangent and its source frame's tangent.
    fn max_source_angle(&self, x: &Bound<'_, PyAny>) -> PyResult<f64> {
        let x = &arrays::vector(x, "x")?;
        self.check_len(x)?;
        let sys = &self.inner;
        guarded(|| Ok::<f64, RodError>(sys.max_source_angle(x)))
    }

    fn clear_constraints(&mut self) {
        self.inner.clear_constraints();
    }

    /// Clamps end "start" (vertex 0) or "end" (vertex n) of a rod to the frame
    /// (tangent, director, angle): a second-order clamp energy; the end vertex is
    /// held by the caller's bounds. Replaces that end's clamp; returns its index.
    fn add_clamp(
        &mut self,
        rod: usize,
        end: &str,
        tangent: [f64; 3],
        director: [f64; 3],
        angle: f64,
    ) -> PyResult<usize> {
        let end = match end {
            "start" => ClampEnd::Start,
            "end" => ClampEnd::End,
            other => {
                return Err(pyo3::exceptions::PyValueError::new_err(format!(
                    "clamp end {other:?} is not one of \"start\", \"end\""
                )))
            }
        };
        self.invalidate();
        let sys = &mut self.inner;
        guarded(move || sys.add_clamp(rod, end, tangent, director, angle))
    }

    fn clear_clamps(&mut self) {
        self.invalidate();
        self.inner.clear_clamps();
    }

    #[getter]
    fn n_clamps(&self) -> usize {
        self.inner.n_clamps()
    }

    /// Gradient of the clamp terms alone at x (minus the clamps' generalised forces).
    fn clamp_gradient<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = &arrays::vector(x, "x")?;
        self.check_len(x)?;
        let sys = &self.inner;
        let g = py.detach(|| {
            guarded(|| {
                let mut g = vec![0.0; x.len()];
                sys.clamp_gradient(x, &mut g).map(|_| g)
            })
        })?;
        Ok(PyArray1::from_vec(py, g))
    }

    /// Rows |e_j|² − |ē_j|² = 0 for edges start..stop of a rod; returns the row range.
    fn add_edge_lengths(
        &mut self,
        rod: usize,
        start: usize,
        stop: usize,
    ) -> PyResult<(usize, usize)> {
        let sys = &mut self.inner;
        guarded(move || sys.add_edge_lengths(rod, start..stop)).map(range_tuple)
    }

    /// Row normal·(x_b − x_a) = 0; returns the row.
    fn add_plane(
        &mut self,
        rod: usize,
        a: usize,
        b: usize,
        normal: &Bound<'_, PyAny>,
    ) -> PyResult<usize> {
        let normal = arrays::point(normal, "normal")?;
        let sys = &mut self.inner;
        guarded(move || sys.add_plane(rod, a, b, normal))
    }

    /// Overlap coupling of kind "stacked", "vertical" or "proximity"; returns the row range.
    fn add_overlap(
        &mut self,
        kind: &str,
        over_rod: usize,
        over_vertex: usize,
        under_rod: usize,
        under_vertex: usize,
        offset: f64,
    ) -> PyResult<(usize, usize)> {
        let kind = overlap_kind(kind)?;
        let sys = &mut self.inner;
        guarded(move || {
            sys.add_overlap(
                kind,
                (over_rod, over_vertex),
                (under_rod, under_vertex),
                offset,
            )
        })
        .map(range_tuple)
    }

    /// The same between points p = (1 − s) x_e + s x_{e+1} of the centrelines.
    #[allow(clippy::too_many_arguments)] // two points and an offset, as Python passes them
    fn add_overlap_at(
        &mut self,
        kind: &str,
        over_rod: usize,
        over_edge: usize,
        over_s: f64,
        under_rod: usize,
        under_edge: usize,
        under_s: f64,
        offset: f64,
    ) -> PyResult<(usize, usize)> {
        let kind = overlap_kind(kind)?;
        let sys = &mut self.inner;
        guarded(move || {
            sys.add_overlap_at(
                kind,
                (over_rod, over_edge, over_s),
                (under_rod, under_edge, under_s),
                offset,
            )
        })
        .map(range_tuple)
    }

    fn constraints<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = &arrays::vector(x, "x")?;
        self.check_len(x)?;
        let sys = &self.inner;
        let out = py.detach(|| {
            guarded(|| {
                let mut out = vec![0.0; sys.n_constraints()];
                sys.constraint_values(x, &mut out).map(|_| out)
            })
        })?;
        Ok(PyArray1::from_vec(py, out))
    }

    /// (rows, cols) of the constraint Jacobian's fixed sparsity structure.
    fn jacobian_structure<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<i64>>) {
        let (r, c) = self.inner.jacobian_structure();
        index_arrays(py, r, c)
    }

    /// Jacobian values in the order of `jacobian_structure`.
    fn jacobian<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = &arrays::vector(x, "x")?;
        self.check_len(x)?;
        let sys = &self.inner;
        let nnz = sys.jacobian_structure().0.len();
        let out = py.detach(|| {
            guarded(|| {
                let mut out = vec![0.0; nnz];
                sys.jacobian_values(x, &mut out).map(|_| out)
            })
        })?;
        Ok(PyArray1::from_vec(py, out))
    }

    /// (rows, cols) of the Lagrangian Hessian's lower triangle (row ≥ col),
    /// fixed once rods and constraint rows are added.
    fn hessian_structure<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<i64>>) {
        let (r, c) = self.inner.hessian_structure();
        index_arrays(py, r, c)
    }

    /// Exact Hessian of obj_factor·E + Σ λᵣ gᵣ at x, in the order of
    /// `hessian_structure`.
    fn hessian_values<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'_, PyAny>,
        obj_factor: f64,
        multipliers: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = &arrays::vector(x, "x")?;
        self.check_len(x)?;
        let lam = &arrays::vector(multipliers, "multipliers")?;
        if !obj_factor.is_finite() || lam.iter().any(|v| !v.is_finite()) {
            return Err(pyo3::exceptions::PyValueError::new_err(
                "hessian_values: obj_factor and multipliers must be finite",
            ));
        }
        let sys = &self.inner;
        let nnz = sys.hessian_nnz();
        let out = py.detach(|| {
            guarded(|| {
                let mut out = vec![0.0; nnz];
                sys.hessian_values(x, obj_factor, lam, &mut out)
                    .map(|_| out)
            })
        })?;
        Ok(PyArray1::from_vec(py, out))
    }
}

impl PyRodSystem {
    fn check_rod(&self, rod: usize) -> PyResult<()> {
        if rod >= self.inner.n_rods() {
            return Err(pyo3::exceptions::PyIndexError::new_err(format!(
                "rod index {rod} out of range (the system has {} rods)",
                self.inner.n_rods()
            )));
        }
        Ok(())
    }
}

/// Bending and torsion stiffness of a w × t rectangular section:
/// returns (b11 strong axis, b22 weak axis, beta, EA or 0).
#[pyfunction]
#[pyo3(signature = (young, poisson, width, thickness, torsion="thin_strip", stretch=false))]
pub fn section_stiffness(
    young: f64,
    poisson: f64,
    width: f64,
    thickness: f64,
    torsion: &str,
    stretch: bool,
) -> PyResult<(f64, f64, f64, f64)> {
    let model = match torsion {
        "thin_strip" => TorsionModel::ThinStrip,
        "saint_venant" => TorsionModel::SaintVenant,
        other => {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "torsion model {other:?} is not one of \"thin_strip\", \"saint_venant\""
            )))
        }
    };
    let s = Stiffness::from_section(young, poisson, width, thickness, model, stretch)
        .map_err(|e: RodError| to_py_err(&e))?;
    Ok((s.b11, s.b22, s.beta, s.stretch))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyRodSystem>()?;
    m.add_function(wrap_pyfunction!(section_stiffness, m)?)?;
    Ok(())
}

/// (rows, cols) of a sparsity structure as two int64 arrays.
fn index_arrays(
    py: Python<'_>,
    rows: Vec<usize>,
    cols: Vec<usize>,
) -> (Bound<'_, PyArray1<i64>>, Bound<'_, PyArray1<i64>>) {
    let to = |v: Vec<usize>| PyArray1::from_vec(py, v.into_iter().map(|i| i as i64).collect());
    (to(rows), to(cols))
}
