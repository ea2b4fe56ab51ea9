//! `associate`: consensus instance ids across views (binds
//! [`d3fields_core::association::associate`]).

use d3fields_core::Camera;
use d3fields_core::association::{AssociationParams, ViewSegmentation, associate as core_associate};
use pyo3::prelude::*;

use crate::camera::PyCamera;
use crate::convert::{self, Dim};
use crate::error::{ToPyNamed, compute, type_error};

/// One view's owned inputs.
struct Segmentation {
    camera: Camera,
    depth: Vec<f32>,
    labels: Vec<u16>,
    classes: Vec<u32>,
}

fn segmentation(i: usize, item: &Bound<'_, PyAny>) -> PyResult<Segmentation> {
    let name = format!("segmentations[{i}]");
    let parts: Vec<Bound<'_, PyAny>> =
        item.try_iter().and_then(|it| it.collect::<PyResult<Vec<_>>>()).map_err(|_| {
            type_error(&name, &format!("expected a tuple (camera, depth, labels[, classes]), got {}", item.get_type()))
        })?;
    if !(3..=4).contains(&parts.len()) {
        return Err(type_error(
            &name,
            &format!("expected a tuple (camera, depth, labels[, classes]), got {} items", parts.len()),
        ));
    }
    let camera = parts[0]
        .cast::<PyCamera>()
        .map_err(|_| {
            type_error(&format!("{name}[0]"), &format!("expected a d3fields.Camera, got {}", parts[0].get_type()))
        })?
        .get()
        .inner
        .clone();
    let (w, h) = (camera.intrinsics().width, camera.intrinsics().height);
    let depth = convert::floats(&parts[1], &format!("{name}.depth"), &[Dim::Is(h), Dim::Is(w)])?.as_slice()?.to_vec();
    let labels_arg = format!("{name}.labels");
    let array = convert::as_ndarray(&parts[2], &labels_arg)?;
    convert::check_kind(&array, &labels_arg, convert::Kinds::Integer, "uint16")?;
    convert::check_shape(&array, &labels_arg, &[Dim::Is(h), Dim::Is(w)])?;
    let labels = convert::labels(&array, &labels_arg)?;
    let classes = match parts.get(3).filter(|c| !c.is_none()) {
        None => Vec::new(),
        Some(c) => {
            let classes_arg = format!("{name}.classes");
            let array = convert::as_ndarray(c, &classes_arg)?;
            convert::check_shape(&array, &classes_arg, &[Dim::Any("L")])?;
            convert::contiguous::<u32>(&array, &classes_arg, convert::Kinds::Integer, "uint32")?.as_slice()?.to_vec()
        }
    };
    Ok(Segmentation { camera, depth, labels, classes })
}

/// associate(segmentations, voxel_m=..., iou=...) -> list[(H, W) uint16]
///
/// Consensus instance ids for per-view segmentations numbered
/// independently. `segmentations` is a sequence of `(camera, depth,
/// labels)` or `(camera, depth, labels, classes)`: depth (H, W) metres (0 or
/// non-finite = no reading), labels (H, W) integer local ids (0 =
/// background), classes (L,) integer class of each local id (default: one
/// class). Labelled pixels are back-projected and voxelised at `voxel_m`
/// metres; instances of different views with the same class and voxel IoU
/// above `iou` are merged; ids 1..K follow each group's first member (view,
/// then local id). Returns each view's relabelled mask. Runs with the GIL
/// released; `ValueError`/`TypeError` name the bad argument.
#[pyfunction]
#[pyo3(signature = (segmentations, voxel_m = None, iou = None))]
pub fn associate<'py>(
    py: Python<'py>,
    segmentations: &Bound<'py, PyAny>,
    voxel_m: Option<f64>,
    iou: Option<f64>,
) -> PyResult<Vec<Bound<'py, PyAny>>> {
    let iter = segmentations.try_iter().map_err(|_| {
        type_error(
            "segmentations",
            &format!("expected a sequence of (camera, depth, labels) tuples, got {}", segmentations.get_type()),
        )
    })?;
    let mut segs = Vec::new();
    for (i, item) in iter.enumerate() {
        segs.push(segmentation(i, &item?)?);
    }
    let d = AssociationParams::default();
    let params =
        AssociationParams { voxel_m: voxel_m.unwrap_or(d.voxel_m), iou_threshold: iou.unwrap_or(d.iou_threshold) };
    let result = compute(py, || {
        let views: Vec<ViewSegmentation<'_>> = segs
            .iter()
            .map(|s| ViewSegmentation { camera: &s.camera, depth_m: &s.depth, labels: &s.labels, classes: &s.classes })
            .collect();
        core_associate(&views, &params)
    })?
    .to_py_named(&[("iou_threshold", "iou")])?;
    result
        .labels
        .into_iter()
        .zip(&segs)
        .map(|(l, s)| convert::owned(py, l, &[s.camera.intrinsics().height, s.camera.intrinsics().width]))
        .collect()
}
