//! Python callables as the core's descriptor and label providers
//! ([`d3fields_core::descriptor_provider`], [`d3fields_core::dataset::LabelProvider`])
//! for views loaded from recordings and datasets.
//!
//! A loader runs with the GIL released; each provider call takes the GIL
//! back, hands the callable the colour image as (H, W, 3) uint8 RGB and
//! converts what it returns. A Python exception raised by the callable (or a
//! wrong return shape) is kept and re-raised as it is once the loader
//! returns.

use std::sync::Mutex;

use d3fields_core::descriptor_provider::{ColorImage, color_descriptor};
use d3fields_core::{DescriptorMap, Error, limits};
use numpy::PyUntypedArrayMethods;
use pyo3::prelude::*;

use crate::convert::{self, Dim};
use crate::error::{ToPyResult, shape_error, type_error, value_error};

/// The most descriptor channels a `features(rgb)` callable may return
/// (DINOv2 ViT-g has 1536); checked before its values are copied.
pub(crate) const MAX_FEATURE_CHANNELS: usize = 4096;

/// The first Python error raised by a provider during one load.
#[derive(Default)]
pub(crate) struct Pending(Mutex<Option<PyErr>>);

impl Pending {
    /// Keeps `err` (if none is kept yet) and returns a core error that stops
    /// the loader.
    fn keep(&self, argument: &'static str, err: PyErr) -> Error {
        let reason = err.to_string();
        if let Ok(mut slot) = self.0.lock() {
            slot.get_or_insert(err);
        }
        Error::InvalidValue { location: String::new(), argument, reason }
    }

    /// The loader's result, or the kept Python error if there is one.
    pub(crate) fn finish<T>(self, result: impl crate::error::ToPyResult<T>) -> PyResult<T> {
        if let Some(err) = self.0.into_inner().ok().flatten() {
            return Err(err);
        }
        crate::error::ToPyResult::to_py(result)
    }
}

/// A callable argument, checked to be callable (or None).
pub(crate) fn callable(obj: Option<&Bound<'_, PyAny>>, argument: &str) -> PyResult<Option<Py<PyAny>>> {
    match obj.filter(|o| !o.is_none()) {
        None => Ok(None),
        Some(o) if o.is_callable() => Ok(Some(o.clone().unbind())),
        Some(o) => Err(type_error(argument, &format!("expected a callable, got {}", o.get_type()))),
    }
}

/// The image as (H, W, 3) uint8 (the loaders' values are bytes / 255).
fn rgb_u8<'py>(py: Python<'py>, image: &ColorImage<'_>) -> PyResult<Bound<'py, PyAny>> {
    let bytes: Vec<u8> = image.rgb.iter().map(|&v| (v.clamp(0.0, 1.0) * 255.0).round() as u8).collect();
    convert::owned(py, bytes, &[image.height, image.width, 3])
}

/// A `labels` callable with its `num_instances` (required with it, at least
/// 1, and only with it), as `load_reference_frame` and `Ros2Bag.frames` take them.
pub(crate) fn labels_with_count(
    labels: Option<Py<PyAny>>,
    num_instances: Option<usize>,
) -> PyResult<Option<(Py<PyAny>, usize)>> {
    match (labels, num_instances) {
        (Some(_), Some(0)) => Err(value_error("num_instances", "must be at least 1")),
        (Some(f), Some(m)) => Ok(Some((f, m))),
        (Some(_), None) => Err(type_error(
            "num_instances",
            "is required with `labels` (so that every view has the same instance channels)",
        )),
        (None, Some(_)) => Err(type_error("num_instances", "is only used with `labels`")),
        (None, None) => Ok(None),
    }
}

/// The descriptor map of `image`: `features(rgb)` → (h, w, C) when a
/// callable is given, the core's colour stand-in otherwise.
pub(crate) fn descriptors(
    features: Option<&Py<PyAny>>,
    pending: &Pending,
    image: ColorImage<'_>,
) -> d3fields_core::Result<DescriptorMap> {
    let Some(f) = features else { return color_descriptor(image) };
    Python::attach(|py| -> PyResult<DescriptorMap> {
        let out = f.bind(py).call1((rgb_u8(py, &image)?,))?;
        let name = "features(rgb)";
        // The shape is checked before the values are converted (a zero-stride
        // view can claim terabytes that a copy would then allocate).
        let array = convert::as_ndarray(&out, name)?;
        convert::check_shape(&array, name, &[Dim::Any("h"), Dim::Any("w"), Dim::Any("C")])?;
        let [h, w, c] = [array.shape()[0], array.shape()[1], array.shape()[2]];
        if h == 0 || w == 0 || c == 0 || h > image.height || w > image.width || c > MAX_FEATURE_CHANNELS {
            let expected = format!(
                "(h, w, C) with 1 ≤ h ≤ {}, 1 ≤ w ≤ {}, 1 ≤ C ≤ {MAX_FEATURE_CHANNELS}",
                image.height, image.width
            );
            return Err(shape_error(name, &expected, &convert::fmt_shape(array.shape())));
        }
        // The documented buffer cap (`limits::MAX_BUFFER_BYTES`) before any
        // conversion or copy: 480 × 640 × 4096 f32 is 5 GB, which the copy
        // below would otherwise try to allocate (an abort, not an exception).
        let len =
            limits::buffer_len("features", "the map features(rgb) returned", &[h, w, c], size_of::<f32>()).to_py()?;
        let a = convert::floats(array.as_any(), name, &[Dim::Any("h"), Dim::Any("w"), Dim::Any("C")])?;
        let mut data = limits::try_filled("features", len, 0.0f32).to_py()?;
        data.copy_from_slice(a.as_slice()?);
        DescriptorMap::new(h, w, c, data).to_py()
    })
    .map_err(|e| pending.keep("features", e))
}

/// The labels of camera `camera`: `labels(camera, rgb)` → (H, W) integers,
/// with `num_instances` channels.
pub(crate) fn labels(
    labels: &Py<PyAny>,
    num_instances: usize,
    pending: &Pending,
    camera: usize,
    image: ColorImage<'_>,
) -> d3fields_core::Result<(Vec<u16>, usize)> {
    Python::attach(|py| -> PyResult<(Vec<u16>, usize)> {
        let out = labels.bind(py).call1((camera, rgb_u8(py, &image)?))?;
        let name = "labels(camera, rgb)";
        let a = convert::as_ndarray(&out, name)?;
        convert::check_kind(&a, name, convert::Kinds::Integer, "uint16")?;
        convert::check_shape(&a, name, &[Dim::Is(image.height), Dim::Is(image.width)])?;
        Ok((convert::labels(&a, name)?, num_instances))
    })
    .map_err(|e| pending.keep("labels", e))
}

/// color_features(rgb) -> (h, w, 3) float32
///
/// The core's colour stand-in descriptor of `rgb`, an (H, W, 3) uint8 RGB
/// image: the mean colour of each 10 × 10-pixel cell (values / 255),
/// centred to [−0.5, 0.5], on ⌈H/10⌉ × ⌈W/10⌉ cells that tile the image.
/// It is what the loaders give when no `features` callable is passed, so a
/// goal image described with it matches views loaded without one. Not
/// semantic: it separates objects by colour only. Raises `ValueError` or
/// `TypeError` naming `rgb` for another shape, dtype or an empty image.
#[pyfunction]
pub fn color_features<'py>(py: Python<'py>, rgb: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let expected = [Dim::Any("H"), Dim::Any("W"), Dim::Is(3)];
    // One conversion of a list or other array-like, then its bytes.
    let array = convert::as_ndarray(rgb, "rgb")?;
    let bytes = convert::bytes(array.as_any(), "rgb", &expected)?;
    let shape = array.shape().to_vec();
    let [height, width] = [shape[0], shape[1]];
    if height == 0 || width == 0 {
        return Err(shape_error("rgb", "(H, W, 3) with H, W ≥ 1", &convert::fmt_shape(&shape)));
    }
    let len = limits::buffer_len("rgb", "the image as floats", &[height, width, 3], size_of::<f32>()).to_py()?;
    let map = crate::error::compute(py, move || {
        let mut floats = limits::try_filled("rgb", len, 0.0f32)?;
        for (f, &b) in floats.iter_mut().zip(&bytes) {
            *f = f32::from(b) / 255.0;
        }
        color_descriptor(ColorImage { width, height, rgb: &floats })
    })?
    .to_py()?;
    convert::descriptor_array(py, &map)
}
