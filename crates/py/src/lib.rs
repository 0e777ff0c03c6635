//! `interlace._core`: thin PyO3 bindings over the pure-Rust kernels. No physics here.

use pyo3::prelude::*;

mod arrays;
mod guard;
mod pardiso;
mod rod;
mod shell;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    rod::register(m)?;
    shell::register(m)?;
    pardiso::register(m)?;
    Ok(())
}
