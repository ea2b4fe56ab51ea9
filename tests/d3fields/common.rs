//! Helpers shared by the simulator-based tests.

use d3fields_core::{Field, FieldParams};
use sim_rapier::{CameraRig, CornerRigParams, RenderParams, Scene};

/// The default corner rig (480×640, f = 600 px): at quarter resolution (10 px patches
/// covering twice the surface) tracking drifts past 5 mm.
pub fn rig() -> CameraRig {
    CameraRig::corners(&CornerRigParams::default()).unwrap()
}

/// Default render parameters (48×64 patch grid, 64 channels) with optional depth noise.
pub fn render_params(noise_sigma_m: f64, seed: u64) -> RenderParams {
    let mut params = RenderParams::default();
    params.depth_noise.sigma_m = noise_sigma_m;
    params.depth_noise.seed = seed;
    params
}

/// The field of every rig camera's view.
pub fn field_of(scene: &Scene, rig: &CameraRig, params: &RenderParams) -> Field {
    let views = rig
        .cameras()
        .iter()
        .map(|c| scene.render(&c.camera, params).unwrap().to_view(&c.camera, scene.num_labels()).unwrap())
        .collect();
    Field::new(views, FieldParams::default()).unwrap()
}

/// Median and 95th percentile.
pub fn median_p95(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(|a, b| a.total_cmp(b));
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.95))
}
