//! `View`: one camera's observation — depth, descriptors, instance masks and
//! optional colour (binds [`d3fields_core::View`]).

use d3fields_core::{DescriptorMap, DescriptorStorage, InstanceMasks, View};
use numpy::prelude::*;
use pyo3::prelude::*;

use crate::camera::PyCamera;
use crate::convert::{self, Dim, Kinds};
use crate::error::{ToPyNamed, ToPyResult, compute, dtype_error, shape_error, type_error, value_error};

/// View(camera, depth, features, masks, color=None, num_instances=None)
///
/// One RGB-D observation with its foundation-model outputs.
///
/// * `camera`: the `Camera` (image size W × H).
/// * `depth`: (H, W) z-depth in metres along the optical axis; 0, negative or
///   non-finite = no reading.
/// * `features`: (h, w, C) descriptors (e.g. DINOv2 patch features) on a grid
///   of h ≤ H rows and w ≤ W columns that tiles the image; all finite.
///   float16 input is stored as f16 (half the memory traffic), anything else
///   as float32.
/// * `masks`: either an (H, W) integer label image (0 = background, ids
///   consistent across views), or (h, w, M) instance probabilities on a grid
///   that tiles the image.
/// * `color`: optional (H, W, 3) RGB, float (conventionally in [0, 1]).
/// * `num_instances`: the number of instance channels M for a label image
///   (default: its largest label + 1; give it so that all views of a field
///   agree). For probabilities it must equal M if given.
///
/// All arrays are copied once into the view (a `View` is immutable).
/// Raises `ValueError` for wrong shapes or non-finite descriptors, `TypeError`
/// for wrong dtypes (e.g. float labels).
#[pyclass(frozen, name = "View", module = "d3fields")]
#[derive(Debug, Clone)]
pub struct PyView {
    pub(crate) inner: View,
}

#[pymethods]
impl PyView {
    /// A view from a camera and its arrays.
    #[new]
    #[pyo3(signature = (camera, depth, features, masks, color = None, num_instances = None))]
    fn new(
        py: Python<'_>,
        camera: &Bound<'_, PyAny>,
        depth: &Bound<'_, PyAny>,
        features: &Bound<'_, PyAny>,
        masks: &Bound<'_, PyAny>,
        color: Option<&Bound<'_, PyAny>>,
        num_instances: Option<usize>,
    ) -> PyResult<Self> {
        let camera = camera
            .cast::<PyCamera>()
            .map_err(|_| type_error("camera", &format!("expected a d3fields.Camera, got {}", camera.get_type())))?
            .get()
            .inner
            .clone();
        let (h, w) = (camera.intrinsics().height, camera.intrinsics().width);

        let depth = convert::floats(depth, "depth", &[Dim::Is(h), Dim::Is(w)])?;

        let features = convert::floats(features, "features", &[Dim::Any("h"), Dim::Any("w"), Dim::Any("C")])?;
        let [fh, fw, fc] = [features.shape()[0], features.shape()[1], features.shape()[2]];
        if fh == 0 || fw == 0 || fc == 0 || fh > h || fw > w {
            return Err(shape_error(
                "features",
                &format!("(h, w, C) with 1 ≤ h ≤ {h}, 1 ≤ w ≤ {w}, C ≥ 1"),
                &convert::fmt_shape(features.shape()),
            ));
        }
        let half = features.source_dtype == "float16";
        let masks = instance_masks(masks, h, w, num_instances)?;
        let rgb = color.map(|c| convert::floats(c, "color", &[Dim::Is(h), Dim::Is(w), Dim::Is(3)])).transpose()?;
        let (depth, features) = (depth.as_slice()?, features.as_slice()?);
        let rgb = rgb.as_ref().map(|c| c.as_slice()).transpose()?;
        // Copies and finiteness checks of large arrays: without the GIL.
        let view = compute(py, move || -> d3fields_core::Result<View> {
            let descriptors = DescriptorMap::new(fh, fw, fc, features.to_vec())?;
            let mut view = View::new(camera, depth.to_vec(), descriptors, masks)?;
            if let Some(rgb) = rgb {
                view = view.with_color(rgb.to_vec())?;
            }
            Ok(if half { view.with_f16_descriptors() } else { view })
        })?
        .to_py_named(&[("descriptors", "features")])?;
        Ok(Self { inner: view })
    }

    /// The camera.
    #[getter]
    fn camera(&self) -> PyCamera {
        PyCamera { inner: self.inner.camera().clone() }
    }
    /// Image height H, pixels.
    #[getter]
    fn height(&self) -> usize {
        self.inner.camera().intrinsics().height
    }
    /// Image width W, pixels.
    #[getter]
    fn width(&self) -> usize {
        self.inner.camera().intrinsics().width
    }
    /// Descriptor channels C.
    #[getter]
    fn channels(&self) -> usize {
        self.inner.descriptors().channels()
    }
    /// Instance channels M.
    #[getter]
    fn num_instances(&self) -> usize {
        self.inner.masks().num_instances()
    }
    /// The descriptor grid size (h, w).
    #[getter]
    fn grid_shape(&self) -> (usize, usize) {
        (self.inner.descriptors().rows(), self.inner.descriptors().cols())
    }
    /// "float32" or "float16": how the descriptors are stored.
    #[getter]
    fn features_dtype(&self) -> &'static str {
        match self.inner.descriptors().storage() {
            DescriptorStorage::F32(_) => "float32",
            DescriptorStorage::F16(_) => "float16",
        }
    }
    /// Whether the view carries colour.
    #[getter]
    fn has_color(&self) -> bool {
        self.inner.color().is_some()
    }

    /// The (H, W) depth image, float32 metres (a copy).
    #[getter]
    fn depth<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        convert::owned(py, self.inner.depth_m().to_vec(), &[self.height(), self.width()])
    }

    /// The (h, w, C) descriptors as float32 (a copy; f16 storage is widened).
    #[getter]
    fn features<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        convert::descriptor_array(py, self.inner.descriptors())
    }

    /// The masks as given: an (H, W) uint16 label image or (h, w, M) float32
    /// probabilities (a copy).
    #[getter]
    fn masks<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        match self.inner.masks() {
            InstanceMasks::Labels { labels, .. } => convert::owned(py, labels.clone(), &[self.height(), self.width()]),
            InstanceMasks::Probabilities { rows, cols, num_instances, data } => {
                convert::owned(py, data.clone(), &[*rows, *cols, *num_instances])
            }
        }
    }

    /// The (H, W, 3) colour image, float32 (a copy), or None.
    #[getter]
    fn color<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.inner.color().map(|c| convert::owned(py, c.to_vec(), &[self.height(), self.width(), 3])).transpose()
    }

    fn __repr__(&self) -> String {
        let (gh, gw) = self.grid_shape();
        format!(
            "View(height={}, width={}, features=({gh}, {gw}, {}) {}, num_instances={}, color={})",
            self.height(),
            self.width(),
            self.channels(),
            self.features_dtype(),
            self.num_instances(),
            self.has_color()
        )
    }
}

/// `masks` as core instance masks: a 2-D integer label image of the image
/// size, or a 3-D float probability grid.
fn instance_masks(
    masks: &Bound<'_, PyAny>,
    h: usize,
    w: usize,
    num_instances: Option<usize>,
) -> PyResult<InstanceMasks> {
    let array = convert::as_ndarray(masks, "masks")?;
    match array.ndim() {
        2 => {
            convert::check_shape(&array, "masks", &[Dim::Is(h), Dim::Is(w)])?;
            if !matches!(array.dtype().kind(), b'i' | b'u') {
                let actual = array.dtype().str().map(|s| s.to_string()).unwrap_or_default();
                return Err(dtype_error(
                    "masks",
                    "an integer label image (uint16) for (H, W) masks; instance probabilities are (h, w, M) floats",
                    &actual,
                ));
            }
            let labels = convert::labels(&array, "masks")?;
            match num_instances {
                Some(m) => InstanceMasks::labels(labels, m).to_py(),
                None => InstanceMasks::labels_auto(labels).to_py(),
            }
        }
        3 => {
            let probs = convert::contiguous::<f32>(&array, "masks", Kinds::Real, "float32")?;
            let [mh, mw, m] = [probs.shape()[0], probs.shape()[1], probs.shape()[2]];
            if let Some(expected) = num_instances.filter(|&n| n != m) {
                return Err(value_error("num_instances", &format!("is {expected} but `masks` has {m} channels")));
            }
            if mh == 0 || mw == 0 || m == 0 || mh > h || mw > w {
                return Err(shape_error(
                    "masks",
                    &format!("(h, w, M) with 1 ≤ h ≤ {h}, 1 ≤ w ≤ {w}, M ≥ 1"),
                    &convert::fmt_shape(probs.shape()),
                ));
            }
            InstanceMasks::probabilities(mh, mw, m, probs.as_slice()?.to_vec()).to_py()
        }
        _ => Err(shape_error(
            "masks",
            &format!("({h}, {w}) labels or (h, w, M) probabilities"),
            &convert::fmt_shape(array.shape()),
        )),
    }
}

/// A sequence of `View`s (argument `views`) as core views (one copy each).
pub(crate) fn views_arg(views: &Bound<'_, PyAny>) -> PyResult<Vec<View>> {
    let iter = views.try_iter().map_err(|_| type_error("views", "expected a sequence of d3fields.View"))?;
    iter.enumerate()
        .map(|(i, v)| {
            let v = v?;
            let view = v.cast::<PyView>().map_err(|_| {
                type_error(&format!("views[{i}]"), &format!("expected a d3fields.View, got {}", v.get_type()))
            })?;
            Ok(view.get().inner.clone())
        })
        .collect()
}
