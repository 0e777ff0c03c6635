//! Array arguments of the bindings, read one way for every function.
//!
//! rust-numpy's typed arguments (`PyReadonlyArray2<f64>`) accept only C-ordered
//! float64 arrays and refuse a float32 or integer array with "'ndarray' object is
//! not an instance of 'ndarray'". Here any real array-like — a list, an integer,
//! boolean or float32 array, a Fortran-ordered or strided view — is read as float64
//! values (ids as int64) in row-major order, and anything else is one error naming
//! the argument, the dtype and the shape it must have: `TypeError` for the kind of
//! values (complex, strings, objects), `ValueError` for the shape.

use numpy::{
    PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyString;

/// The shape an argument must have: one axis (of any length, or exactly `len`),
/// or two with `cols` columns.
#[derive(Clone, Copy)]
enum Shape {
    Vector(Option<usize>),
    Rows(usize),
}

impl Shape {
    fn text(self) -> String {
        match self {
            Shape::Vector(None) => "(n,)".into(),
            Shape::Vector(Some(n)) => format!("({n},)"),
            Shape::Rows(c) => format!("(k, {c})"),
        }
    }

    fn fits(self, shape: &[usize]) -> bool {
        match (self, shape) {
            (Shape::Vector(None), [_]) => true,
            (Shape::Vector(Some(n)), [m]) => *m == n,
            (Shape::Rows(c), [_, m]) => *m == c,
            // An empty list reads as shape (0,): no rows.
            (Shape::Rows(_), [0]) => true,
            _ => false,
        }
    }
}

fn got_shape(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        s => format!(
            "({})",
            s.iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// `obj` as a numpy array (no copy when it is one), checked against `shape` and
/// for values of a kind in `kinds` (numpy's dtype kind characters).
fn checked<'py>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    shape: Shape,
    dtype: &str,
    kinds: &[u8],
) -> PyResult<Bound<'py, PyUntypedArray>> {
    let article = if dtype.starts_with('i') { "an" } else { "a" };
    let want = format!("{article} {dtype} array of shape {}", shape.text());
    if obj.is_instance_of::<PyString>() {
        return Err(PyTypeError::new_err(format!(
            "{name}: expected {want}, got a str"
        )));
    }
    let arr = match obj.cast::<PyUntypedArray>() {
        Ok(a) => a.clone(),
        Err(_) => {
            let np = obj.py().import("numpy")?;
            let a = np.call_method1("asarray", (obj,)).map_err(|e| {
                PyValueError::new_err(format!(
                    "{name}: expected {want}, got a {} that numpy cannot read as one ({e})",
                    obj.get_type()
                        .name()
                        .map_or("value".into(), |n| n.to_string())
                ))
            })?;
            a.cast_into::<PyUntypedArray>()?
        }
    };
    let got = arr.shape().to_vec();
    if !shape.fits(&got) {
        return Err(PyValueError::new_err(format!(
            "{name}: expected {want}, got shape {}",
            got_shape(&got)
        )));
    }
    // An empty list reads as float64: its dtype does not matter.
    let empty = got.contains(&0);
    if !kinds.contains(&arr.dtype().kind()) && !empty {
        let dt = arr.dtype().str().map_or("?".into(), |s| s.to_string());
        return Err(PyTypeError::new_err(format!(
            "{name}: expected {want}, got dtype {dt}"
        )));
    }
    Ok(arr)
}

/// The values of `arr` as type `T` in row-major order (a copy, any strides).
fn values<T: numpy::Element + Copy>(
    arr: &Bound<'_, PyUntypedArray>,
    dtype: &str,
) -> PyResult<Vec<T>> {
    let typed = match arr.cast::<PyArrayDyn<T>>() {
        Ok(a) => a.clone(),
        Err(_) => arr
            .call_method1("astype", (dtype,))?
            .cast_into::<PyArrayDyn<T>>()?,
    };
    let ro = typed.readonly();
    let view = ro.as_array();
    // A C-ordered array is one copy (iterating a dynamic-dimension view costs
    // ~10× more: a fifth of an energy+gradient evaluation of 8000 variables).
    if let Some(s) = view.as_slice() {
        return Ok(s.to_vec());
    }
    Ok(view.iter().copied().collect())
}

const REAL: &[u8] = b"fiub";
const INTEGER: &[u8] = b"iu";

/// A one-axis float64 argument (n,).
pub fn vector(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<f64>> {
    values(
        &checked(obj, name, Shape::Vector(None), "float64", REAL)?,
        "float64",
    )
}

/// A two-axis float64 argument (k, K), one `[f64; K]` per row.
pub fn rows<const K: usize>(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<[f64; K]>> {
    let flat: Vec<f64> = values(
        &checked(obj, name, Shape::Rows(K), "float64", REAL)?,
        "float64",
    )?;
    Ok(flat
        .chunks_exact(K)
        .map(|r| r.try_into().expect("K columns"))
        .collect())
}

/// A two-axis integer argument (k, K) of non-negative ids.
pub fn id_rows<const K: usize>(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<[usize; K]>> {
    let flat: Vec<i64> = values(
        &checked(obj, name, Shape::Rows(K), "int64", INTEGER)?,
        "int64",
    )?;
    flat.chunks_exact(K)
        .map(|r| {
            let mut out = [0usize; K];
            for (o, &v) in out.iter_mut().zip(r) {
                *o = usize::try_from(v).map_err(|_| {
                    PyValueError::new_err(format!("{name}: negative id {v} in {r:?}"))
                })?;
            }
            Ok(out)
        })
        .collect()
}

/// A point or direction (3,).
pub fn point(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<[f64; 3]> {
    let v: Vec<f64> = values(
        &checked(obj, name, Shape::Vector(Some(3)), "float64", REAL)?,
        "float64",
    )?;
    Ok(v.try_into().expect("checked: 3 entries"))
}
