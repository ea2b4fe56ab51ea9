//! Random test scenes: the synthetic tabletop seen by 3–5 random cameras, with
//! depth holes (0, negative, NaN, ∞), and query points inside/outside the
//! images, near surfaces and behind cameras.

use d3fields_core::synthetic::{RenderSpec, Tabletop};
use d3fields_core::{Camera, DepthInterp, Field, FieldParams, Intrinsics, View};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub struct Scene {
    pub field: Field,
    pub points: Vec<[f32; 3]>,
}

pub fn random_camera(rng: &mut ChaCha8Rng) -> Camera {
    let (w, h) = (80, 60);
    let f = rng.random_range(60.0..90.0);
    let k = Intrinsics::new(
        f,
        f * rng.random_range(0.95..1.05),
        (w as f64 - 1.0) / 2.0 + rng.random_range(-3.0..3.0),
        (h as f64 - 1.0) / 2.0,
        w,
        h,
    )
    .unwrap();
    let az: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let el: f64 = rng.random_range(0.5..1.2);
    let dist = rng.random_range(0.6..1.2);
    let eye = Point3::new(dist * el.cos() * az.cos(), dist * el.cos() * az.sin(), dist * el.sin());
    let target = Point3::new(rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1), 0.0);
    Camera::look_at(k, eye, target, Vector3::z()).unwrap()
}

/// Punches holes of every kind into a view's depth.
pub fn with_holes(view: View, rng: &mut ChaCha8Rng) -> View {
    let mut depth = view.depth_m().to_vec();
    for d in depth.iter_mut() {
        let r: f64 = rng.random();
        if r < 0.02 {
            *d = 0.0;
        } else if r < 0.03 {
            *d = f32::NAN;
        } else if r < 0.035 {
            *d = f32::INFINITY;
        } else if r < 0.04 {
            *d = -0.5;
        }
    }
    let mut v = View::new(view.camera().clone(), depth, view.descriptors().clone(), view.masks().clone()).unwrap();
    if let Some(c) = view.color() {
        v = v.with_color(c.to_vec()).unwrap();
    }
    v
}

pub fn random_scene(seed: u64, channels: usize, interp: DepthInterp, n_points: usize) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let table = Tabletop::new(channels, seed);
    let n_views = rng.random_range(3..=5);
    let spec = RenderSpec { grid_rows: 6, grid_cols: 8, color: true };
    let views: Vec<View> =
        (0..n_views).map(|_| with_holes(table.render(&random_camera(&mut rng), &spec).unwrap(), &mut rng)).collect();
    let cams: Vec<Camera> = views.iter().map(|v| v.camera().clone()).collect();
    let field = Field::new(views, FieldParams { depth_interp: interp, ..FieldParams::default() }).unwrap();
    let mut points = Vec::with_capacity(n_points);
    while points.len() < n_points {
        let kind = points.len() % 4;
        let p = match kind {
            // Anywhere in and around the workspace.
            0 => [rng.random_range(-0.6..0.6), rng.random_range(-0.6..0.6), rng.random_range(-0.3..0.4)],
            // Behind some camera / far away.
            1 => {
                let c = cams[rng.random_range(0..cams.len())].center_in_world();
                let off = c.coords * rng.random_range(0.05..1.0);
                [c.x + off.x, c.y + off.y, c.z + off.z]
            }
            // Near a surface seen by a camera: hit point ± 3 cm along the ray.
            _ => {
                let cam = &cams[rng.random_range(0..cams.len())];
                let (dir, _) = cam.pixel_ray_in_world(rng.random_range(0.0..80.0), rng.random_range(0.0..60.0));
                let o = cam.center_in_world();
                match table.cast(o, dir) {
                    Some((s, _)) => {
                        let q = o + dir * (s + rng.random_range(-0.03..0.03));
                        [q.x, q.y, q.z]
                    }
                    None => continue,
                }
            }
        };
        points.push([p[0] as f32, p[1] as f32, p[2] as f32]);
    }
    Scene { field, points }
}

/// Whether the reference evaluation at `x` sits within `eps` of a
/// discontinuity of the equations in some view (pixel rounding, the
/// visibility threshold), where f32 and f64 may legitimately disagree.
pub fn near_discontinuity(field: &Field, x: [f64; 3], eps_px: f64, eps_m: f64) -> bool {
    use d3fields_core::field::reference::view_term;
    field.views().iter().any(|view| {
        let t = view_term(view, field.params(), x);
        if t.r <= 1e-4 - eps_m || !t.uv.iter().all(|c| c.is_finite()) {
            return t.r.abs() < 1e-3;
        }
        let k = view.camera().intrinsics();
        let frac_near = |c: f64, off: f64| ((c + off) - (c + off).round()).abs() < eps_px;
        let rounding = match field.params().depth_interp {
            DepthInterp::Nearest => frac_near(t.uv[0], 0.5) || frac_near(t.uv[1], 0.5),
            DepthInterp::Bilinear => frac_near(t.uv[0], 0.0) || frac_near(t.uv[1], 0.0),
        };
        let edge = (t.uv[0] + 0.5).abs() < eps_px
            || (t.uv[1] + 0.5).abs() < eps_px
            || (t.uv[0] - (k.width as f64 - 0.5)).abs() < eps_px
            || (t.uv[1] - (k.height as f64 - 0.5)).abs() < eps_px
            || t.uv[0].abs() < eps_px
            || t.uv[1].abs() < eps_px
            || (t.uv[0] - (k.width as f64 - 1.0)).abs() < eps_px
            || (t.uv[1] - (k.height as f64 - 1.0)).abs() < eps_px;
        let threshold = t.depth.is_some() && (t.d + t.mu).abs() < eps_m;
        rounding || edge || threshold
    })
}

/// The same field with a noise truncation that is active beyond 0.8 m of
/// depth, inside the random scenes' range (cameras 0.6–1.2 m from the
/// origin): μ_i = max(μ, 0.031·z²) with μ = 2 cm.
pub fn with_noise_truncation(field: &Field) -> Field {
    let noise = d3fields_core::NoiseTruncation { k: 1.0, sigma_0_m: 0.0, sigma_per_m2: 0.02 / 0.64 };
    let params = FieldParams { noise_truncation: Some(noise), ..*field.params() };
    Field::new(field.views().to_vec(), params).unwrap().with_simd(field.simd())
}

pub fn to_f64(p: [f32; 3]) -> [f64; 3] {
    [p[0] as f64, p[1] as f64, p[2] as f64]
}

/// Whether some view that sees `x` has its four bilinear depth neighbours
/// more than `step_m` apart (a depth edge).
pub fn near_depth_edge(field: &Field, x: [f64; 3], step_m: f64) -> bool {
    use d3fields_core::field::reference::view_term;
    field.views().iter().any(|view| {
        let t = view_term(view, field.params(), x);
        if t.depth.is_none() {
            return false;
        }
        let k = view.camera().intrinsics();
        let (u0, v0) = (t.uv[0].floor().max(0.0) as usize, t.uv[1].floor().max(0.0) as usize);
        let at = |u: usize, v: usize| view.depth_m()[v.min(k.height - 1) * k.width + u.min(k.width - 1)] as f64;
        let d = [at(u0, v0), at(u0 + 1, v0), at(u0, v0 + 1), at(u0 + 1, v0 + 1)];
        let (lo, hi) = d.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
        hi - lo > step_m
    })
}
