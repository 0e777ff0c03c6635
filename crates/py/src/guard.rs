//! Rust errors and panics become Python exceptions; nothing unwinds into Python.

use std::fmt::Display;
use std::panic::{catch_unwind, AssertUnwindSafe};

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::PyErr;

pub fn to_py_err(e: &impl Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Runs a kernel call; its `Err` becomes `ValueError`, a panic becomes `RuntimeError`.
pub fn guarded<T, E: Display>(f: impl FnOnce() -> Result<T, E>) -> Result<T, PyErr> {
    guarded_with(f, |e| to_py_err(&e))
}

/// As `guarded`, with the kernel's errors mapped by `map_err`.
pub fn guarded_with<T, E>(
    f: impl FnOnce() -> Result<T, E>,
    map_err: impl FnOnce(E) -> PyErr,
) -> Result<T, PyErr> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(map_err(e)),
        Err(panic) => {
            let msg = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(PyRuntimeError::new_err(format!(
                "internal error in the interlace kernel (please report): {msg}"
            )))
        }
    }
}
