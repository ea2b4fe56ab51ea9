//! `correspondence_pck`: [`sim_rapier::correspondence_pck`]'s SPair-style
//! figure on the simulator's renders, for its own descriptors at a realism
//! level or for a Python features callable (a real model's).

use pyo3::prelude::*;
use pyo3::types::PyDict;
use sim_rapier::{
    DescriptorRealism, PCK_THRESHOLDS, PckProtocol, PckReport, REALISM_LEVEL_NAMES, RenderParams, measure_pck_with,
    rendered_descriptors,
};

use d3fields_core::descriptor_provider::ColorImage;

use crate::descriptor_provider::{self, Pending};
use crate::error::{ToPyResult, compute_long, value_error};

/// The most pairs per category one call renders.
const MAX_PAIRS: usize = 10_000;

/// correspondence_pck(features=None, descriptors=None, pairs=None, seed=None) -> dict
///
/// Cross-instance correspondence accuracy in SPair-71k's protocol
/// (docs/descriptor_realism.md): `pairs` pairs of different instances per
/// category (box, t_block, mug, shoe), each instance in its own random view
/// (144 × 192), the source's foreground cells matched to the target's by
/// cosine nearest neighbour, scored as PCK@0.05/0.1/0.15 of the target's
/// bounding box (`pairs` 16 and `seed` 71 by default). The descriptors are
/// the renderer's at the realism level `descriptors` ("exact", the
/// default, "dinov2-like", "harsh" or a number), or, with
/// `features`, what `features(rgb: (H, W, 3) uint8) -> (h, w, C)` returns
/// for each view (a real model's, on its own grid; e.g. a
/// `d3fields.models.Dinov2Features`). Deterministic in `seed`.
///
/// Returns {"thresholds": (0.05, 0.1, 0.15), "mean": (3,) percent over
/// categories, "categories": [{"category", "pairs", "points", "pck": (3,)
/// percent, "pair_pck01": per-pair PCK@0.1}]}. Raises `ValueError` naming
/// `pairs` or `descriptors`; an exception `features` raises propagates.
/// Runs without the GIL (Ctrl-C stops it), taking it back for each call of
/// `features`.
#[pyfunction]
#[pyo3(signature = (features = None, descriptors = None, pairs = None, seed = None))]
pub fn correspondence_pck<'py>(
    py: Python<'py>,
    features: Option<&Bound<'py, PyAny>>,
    descriptors: Option<&str>,
    pairs: Option<usize>,
    seed: Option<u64>,
) -> PyResult<Bound<'py, PyDict>> {
    let defaults = PckProtocol::default();
    let pairs = pairs.unwrap_or(defaults.pairs_per_category);
    if pairs == 0 || pairs > MAX_PAIRS {
        return Err(value_error("pairs", &format!("must be in 1..={MAX_PAIRS}, got {pairs}")));
    }
    let features = descriptor_provider::callable(features, "features")?;
    let realism = DescriptorRealism::named(descriptors.unwrap_or(REALISM_LEVEL_NAMES[0])).to_py()?;
    let seed = seed.unwrap_or(defaults.seed);
    let protocol = PckProtocol { pairs_per_category: pairs, seed, ..defaults };
    let params = RenderParams { descriptor_realism: realism, ..RenderParams::default() };
    let pending = Pending::default();
    let result = compute_long(py, || {
        measure_pck_with(&protocol, &params, |view| match &features {
            None => rendered_descriptors(view),
            Some(f) => {
                let r = &view.rendering;
                let image = ColorImage { width: r.width, height: r.height, rgb: &r.rgb };
                Ok(descriptor_provider::descriptors(Some(f), &pending, image)?)
            }
        })
    })?;
    let report = pending.finish(result)?;
    report_dict(py, &report)
}

fn report_dict<'py>(py: Python<'py>, report: &PckReport) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("thresholds", PCK_THRESHOLDS)?;
    out.set_item("mean", report.mean_pck_percent())?;
    let mut categories = Vec::with_capacity(report.categories.len());
    for c in &report.categories {
        let d = PyDict::new(py);
        d.set_item("category", c.category.name())?;
        d.set_item("pairs", c.pairs)?;
        d.set_item("points", c.counts.points)?;
        d.set_item("pck", c.counts.pck_percent())?;
        d.set_item("pair_pck01", c.pair_pck01_percent.clone())?;
        categories.push(d);
    }
    out.set_item("categories", categories)?;
    Ok(out)
}
