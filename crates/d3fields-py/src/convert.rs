//! numpy ⇄ Rust slices.
//!
//! Inputs: any array-like is accepted. A C-contiguous numpy array of the
//! target dtype is borrowed in place (no copy); anything else — float64,
//! integers, a non-contiguous view, a list — is converted once by
//! `numpy.ascontiguousarray(x, dtype=...)`. Shapes are checked here and
//! reported in numpy's notation (`(N, 3)`), naming the argument.
//!
//! Outputs: a Rust `Vec` is handed to numpy as the array's buffer
//! ([`owned`]): no copy.

use d3fields_core::DescriptorMap;
use numpy::ndarray::{ArrayD, IxDyn};
use numpy::prelude::*;
use numpy::{Element, PyArrayDyn, PyReadonlyArrayDyn, PyUntypedArray, dtype};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::PyDict;

use crate::error::{dtype_error, shape_error, type_error, value_error};

/// One expected axis length.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Dim {
    /// Any length, shown by this name (e.g. `N`).
    Any(&'static str),
    /// Exactly this length.
    Is(usize),
}

/// Which source dtypes an input accepts (numpy `dtype.kind` letters).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kinds {
    /// Floating point and integers (converted to the float target).
    Real,
    /// Integers only.
    Integer,
}

impl Kinds {
    fn accepts(self, kind: u8) -> bool {
        match self {
            Self::Real => matches!(kind, b'f' | b'i' | b'u'),
            Self::Integer => matches!(kind, b'i' | b'u'),
        }
    }
}

/// A borrowed or freshly converted C-contiguous array.
pub(crate) struct Input<'py, T: Element> {
    array: PyReadonlyArrayDyn<'py, T>,
    /// The source dtype's name, e.g. `float16`.
    pub(crate) source_dtype: String,
}

impl<T: Element> Input<'_, T> {
    /// The elements, row-major.
    pub(crate) fn as_slice(&self) -> PyResult<&[T]> {
        self.array
            .as_slice()
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(format!("d3fields internal error: {e}")))
    }

    /// The shape.
    pub(crate) fn shape(&self) -> &[usize] {
        self.array.shape()
    }
}

/// A shape in numpy's notation: `(5,)`, `(5, 2)`.
pub(crate) fn fmt_shape(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!("({})", shape.iter().map(|n| n.to_string()).collect::<Vec<_>>().join(", ")),
    }
}

fn fmt_expected(dims: &[Dim]) -> String {
    let parts: Vec<String> = dims
        .iter()
        .map(|d| match d {
            Dim::Any(name) => (*name).to_string(),
            Dim::Is(n) => n.to_string(),
        })
        .collect();
    match parts.as_slice() {
        [one] => format!("({one},)"),
        _ => format!("({})", parts.join(", ")),
    }
}

static ASARRAY: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
static ASCONTIGUOUSARRAY: PyOnceLock<Py<PyAny>> = PyOnceLock::new();

/// `obj` as a numpy array (itself if it is one), or `TypeError` naming `argument`.
pub(crate) fn as_ndarray<'py>(obj: &Bound<'py, PyAny>, argument: &str) -> PyResult<Bound<'py, PyUntypedArray>> {
    if let Ok(array) = obj.cast::<PyUntypedArray>() {
        return Ok(array.clone());
    }
    let py = obj.py();
    let converted = ASARRAY.import(py, "numpy", "asarray")?.call1((obj,)).map_err(|e| {
        let type_name = obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".into());
        type_error(argument, &format!("expected an array-like of numbers, got {type_name} ({e})"))
    })?;
    Ok(converted.cast_into::<PyUntypedArray>()?)
}

fn dtype_name(array: &Bound<'_, PyUntypedArray>) -> String {
    array.dtype().str().map(|s| s.to_string()).unwrap_or_else(|_| "?".into())
}

/// Checks `array`'s shape against `expected`.
pub(crate) fn check_shape(array: &Bound<'_, PyUntypedArray>, argument: &str, expected: &[Dim]) -> PyResult<()> {
    let shape = array.shape();
    let ok = shape.len() == expected.len()
        && shape.iter().zip(expected).all(|(&n, d)| match d {
            Dim::Any(_) => true,
            Dim::Is(m) => n == *m,
        });
    if ok { Ok(()) } else { Err(shape_error(argument, &fmt_expected(expected), &fmt_shape(shape))) }
}

/// Checks that `array`'s dtype is one of `kinds` (`TypeError` otherwise);
/// `target` names the dtype it is converted to.
pub(crate) fn check_kind(
    array: &Bound<'_, PyUntypedArray>,
    argument: &str,
    kinds: Kinds,
    target: &str,
) -> PyResult<()> {
    if kinds.accepts(array.dtype().kind()) {
        return Ok(());
    }
    let what = match kinds {
        Kinds::Real => format!("{target} (other float and integer dtypes are converted)"),
        Kinds::Integer => format!("{target} (other integer dtypes are converted)"),
    };
    Err(dtype_error(argument, &what, &dtype_name(array)))
}

/// `array` as a C-contiguous array of `T`: borrowed when it already is one,
/// converted (one copy) otherwise. `kinds` are the accepted source dtypes,
/// `target` names `T` in messages.
pub(crate) fn contiguous<'py, T: Element>(
    array: &Bound<'py, PyUntypedArray>,
    argument: &str,
    kinds: Kinds,
    target: &str,
) -> PyResult<Input<'py, T>> {
    check_kind(array, argument, kinds, target)?;
    let source_dtype = dtype_name(array);
    let py = array.py();
    let typed = match array.cast::<PyArrayDyn<T>>() {
        Ok(typed) if typed.is_c_contiguous() => typed.clone(),
        _ => {
            let kwargs = PyDict::new(py);
            kwargs.set_item("dtype", dtype::<T>(py))?;
            let converted =
                ASCONTIGUOUSARRAY.import(py, "numpy", "ascontiguousarray")?.call((array,), Some(&kwargs))?;
            converted.cast_into::<PyArrayDyn<T>>()?
        }
    };
    let array = typed
        .try_readonly()
        .map_err(|e| value_error(argument, &format!("cannot be read while it is borrowed mutably elsewhere ({e})")))?;
    Ok(Input { array, source_dtype })
}

/// An f32 input of shape `expected` (floats or integers accepted).
pub(crate) fn floats<'py>(obj: &Bound<'py, PyAny>, argument: &str, expected: &[Dim]) -> PyResult<Input<'py, f32>> {
    let array = as_ndarray(obj, argument)?;
    check_kind(&array, argument, Kinds::Real, "float32")?;
    check_shape(&array, argument, expected)?;
    contiguous(&array, argument, Kinds::Real, "float32")
}

/// An f64 input of shape `expected` (floats or integers accepted).
pub(crate) fn floats64<'py>(obj: &Bound<'py, PyAny>, argument: &str, expected: &[Dim]) -> PyResult<Input<'py, f64>> {
    let array = as_ndarray(obj, argument)?;
    check_kind(&array, argument, Kinds::Real, "float64")?;
    check_shape(&array, argument, expected)?;
    contiguous(&array, argument, Kinds::Real, "float64")
}

/// An `(N, 3)` f32 point array, borrowed when it is C-contiguous float32.
pub(crate) fn points<'py>(obj: &Bound<'py, PyAny>, argument: &str) -> PyResult<Input<'py, f32>> {
    floats(obj, argument, &[Dim::Any("N"), Dim::Is(3)])
}

/// Rows of three: `&[x0, y0, z0, x1, …]` as `&[[x0, y0, z0], …]` (no copy).
pub(crate) fn rows3<T>(flat: &[T]) -> &[[T; 3]] {
    // Inputs come from (N, 3) arrays, so nothing is left over.
    flat.as_chunks::<3>().0
}

/// Integer labels as u16, checking the range (one copy, which the core's
/// owned label image needs anyway).
pub(crate) fn labels(array: &Bound<'_, PyUntypedArray>, argument: &str) -> PyResult<Vec<u16>> {
    if array.cast::<PyArrayDyn<u16>>().is_ok() {
        let input = contiguous::<u16>(array, argument, Kinds::Integer, "uint16")?;
        return Ok(input.as_slice()?.to_vec());
    }
    let input = contiguous::<i64>(array, argument, Kinds::Integer, "uint16")?;
    let wide = input.as_slice()?;
    match wide.iter().position(|&l| !(0..=i64::from(u16::MAX)).contains(&l)) {
        Some(k) => Err(value_error(argument, &format!("label {} at flat index {k} is outside 0..=65535", wide[k]))),
        None => Ok(wide.iter().map(|&l| l as u16).collect()),
    }
}

/// Non-negative integer indices.
pub(crate) fn indices(obj: &Bound<'_, PyAny>, argument: &str) -> PyResult<Vec<usize>> {
    let array = as_ndarray(obj, argument)?;
    check_kind(&array, argument, Kinds::Integer, "int64")?;
    check_shape(&array, argument, &[Dim::Any("K")])?;
    let input = contiguous::<i64>(&array, argument, Kinds::Integer, "int64")?;
    let wide = input.as_slice()?;
    wide.iter()
        .enumerate()
        .map(|(k, &i)| {
            usize::try_from(i).map_err(|_| value_error(argument, &format!("index {i} at position {k} is negative")))
        })
        .collect()
}

/// A Rust buffer as a numpy array of `shape`, owning the buffer (no copy).
pub(crate) fn owned<'py, T: Element>(py: Python<'py>, data: Vec<T>, shape: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    let array = ArrayD::from_shape_vec(IxDyn(shape), data).map_err(|e| {
        pyo3::exceptions::PyRuntimeError::new_err(format!("d3fields internal error: output shape {shape:?}: {e}"))
    })?;
    Ok(array.into_pyarray(py).into_any())
}

/// A descriptor map as an (h, w, C) float32 array (a copy; f16 storage is
/// widened).
pub(crate) fn descriptor_array<'py>(py: Python<'py>, map: &DescriptorMap) -> PyResult<Bound<'py, PyAny>> {
    owned(py, map.values_f32().into_owned(), &[map.rows(), map.cols(), map.channels()])
}

/// Integer colour bytes as u8, checking the range: a C-contiguous uint8
/// array is read in place, other integer arrays are converted once.
pub(crate) fn bytes<'py>(obj: &Bound<'py, PyAny>, argument: &str, expected: &[Dim]) -> PyResult<Vec<u8>> {
    let array = as_ndarray(obj, argument)?;
    check_kind(&array, argument, Kinds::Integer, "uint8")?;
    check_shape(&array, argument, expected)?;
    if array.cast::<PyArrayDyn<u8>>().is_ok() {
        let input = contiguous::<u8>(&array, argument, Kinds::Integer, "uint8")?;
        return Ok(input.as_slice()?.to_vec());
    }
    let input = contiguous::<i64>(&array, argument, Kinds::Integer, "uint8")?;
    let wide = input.as_slice()?;
    match wide.iter().position(|&v| !(0..=255).contains(&v)) {
        Some(k) => Err(value_error(argument, &format!("value {} at flat index {k} is outside 0..=255", wide[k]))),
        None => Ok(wide.iter().map(|&v| v as u8).collect()),
    }
}
