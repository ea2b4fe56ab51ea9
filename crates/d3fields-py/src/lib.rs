//! Python bindings of d3fields (module `d3fields._core`): numpy in, numpy
//! out. Module registration only; each bound core module has its own file,
//! conversions live in [`convert`] and the one error adapter in [`error`].

mod camera;
mod convert;
mod error;
mod field;
mod grid;
mod synthetic;
mod view;

pub use camera::PyCamera;
pub use field::PyField;
pub use grid::PyGrid;
pub use synthetic::PyTabletop;
pub use view::PyView;

use pyo3::prelude::*;

/// The compiled core of the `d3fields` package; import `d3fields` instead.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("MAX_VIEWS", d3fields_core::field::MAX_VIEWS)?;
    m.add_class::<PyCamera>()?;
    m.add_class::<PyView>()?;
    m.add_class::<PyField>()?;
    m.add_class::<PyGrid>()?;
    m.add_class::<PyTabletop>()?;
    m.add_function(wrap_pyfunction!(synthetic::corner_cameras, m)?)?;
    Ok(())
}
