//! The field equations, in plain scalar f64, written to be read and to test the
//! fast path against.
//!
//! For a query point `x` (world frame) and views `i = 1..K` with world→camera
//! transforms `T_i`:
//!
//! ```text
//! x_c  = T_i x,          r_i = z of x_c,         u_i = π(K_i x_c)
//! r'_i = depth_i(u_i)                            (no reading outside the image, or
//!                                                 outside [min_depth_m, max_depth_m])
//! d_i  = r'_i − r_i                              (> 0 in front of the surface)
//! v_i  = 1  iff  r'_i exists, r_i > 1e-4 and d_i > −μ_i,   else 0
//! w_i  = exp( min(μ_i − |d_i|, 0) / μ_i )
//! d'_i = clamp(d_i, −μ_i, μ_i)
//! μ_i  = μ, or max(μ, k·σ(r_i)) with a noise truncation   (crate::NoiseTruncation)
//!
//! d = Σ v_i d'_i      / (δ + Σ v_i)
//! f = Σ v_i w_i f_i   / (δ + Σ v_i)            f_i = descriptors_i(u_i), bilinear
//! p = Σ v_i w_i p_i   / (δ + Σ v_i)            p_i = masks_i(u_i), bilinear
//! c = Σ v_i w_i c_i   / (δ + Σ v_i)            c_i = colour_i(u_i), bilinear
//! valid = Σ v_i > 0;   invalid points return d = μ, f = 0, p = 0, c = 0.
//! ```
//!
//! With a fixed μ (the default) this is the paper's Eq. 3–6 with the sign of
//! d flipped, as the reference code does (TSDF convention: positive in free
//! space). Depth lookup is
//! [`DepthInterp::Nearest`] (the pixel whose centre is closest, round half up)
//! or [`DepthInterp::Bilinear`] (the four neighbours, no reading if any has
//! none). Descriptor, mask and colour lookups are bilinear between cell
//! centres of a grid that tiles the image (see [`crate::view`]) and clamp to
//! the edge cells.

use crate::params::{DepthInterp, FieldParams};
use crate::view::{InstanceMasks, View};

/// The field at one point, in f64.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceSample {
    /// Truncated signed distance d, metres.
    pub d: f64,
    /// Whether any view observes the point (Σ v_i > 0).
    pub valid: bool,
    /// Fused descriptor f (C values).
    pub features: Vec<f64>,
    /// Fused instance probabilities p (M values).
    pub masks: Vec<f64>,
    /// Fused colour, when every view has one.
    pub color: Option<[f64; 3]>,
    /// Σ v_i w_i / (δ + Σ v_i), the total weight given to the view samples.
    pub weight: f64,
}

/// Per-view quantities of the equations at one point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewTerm {
    /// z of the point in the camera frame, `r_i`.
    pub r: f64,
    /// Pixel coordinates `u_i` (meaningful when `r > 0`).
    pub uv: [f64; 2],
    /// The depth reading `r'_i`, if any.
    pub depth: Option<f64>,
    /// `d_i = r'_i − r_i` (0 without a reading).
    pub d: f64,
    /// `v_i`.
    pub visible: bool,
    /// `w_i`.
    pub w: f64,
    /// The truncation μ_i at this point ([`FieldParams::mu_at`] of `r`).
    pub mu: f64,
}

/// The per-view terms of the point `x` in `view`.
pub fn view_term(view: &View, params: &FieldParams, x: [f64; 3]) -> ViewTerm {
    let cam = view.camera();
    let r_mat = cam.rotation();
    let t = cam.translation();
    let xc = r_mat * nalgebra::Vector3::new(x[0], x[1], x[2]) + t;
    let k = cam.intrinsics();
    let r = xc.z;
    let uv = [k.fx * xc.x / r + k.cx, k.fy * xc.y / r + k.cy];
    let depth = if r > 1e-4 { read_depth(view, params, uv) } else { None };
    let d = depth.map_or(0.0, |dep| dep - r);
    let mu = params.mu_at(r);
    let visible = depth.is_some() && d > -mu;
    let w = (f64::min(mu - d.abs(), 0.0) / mu).exp();
    ViewTerm { r, uv, depth, d, visible, w, mu }
}

/// A depth reading: finite, positive and within the depth range.
fn reading(params: &FieldParams, depth_m: f32) -> Option<f64> {
    params.is_reading(depth_m).then_some(depth_m as f64)
}

/// The depth of `view` at pixel coordinates `uv`, if there is a reading
/// (with `params.depth_interp`, within `params`' depth range).
pub fn read_depth(view: &View, params: &FieldParams, uv: [f64; 2]) -> Option<f64> {
    let k = view.camera().intrinsics();
    let (w, h) = (k.width as f64, k.height as f64);
    let depth = view.depth_m();
    let [u, v] = uv;
    if !(u.is_finite() && v.is_finite()) {
        return None;
    }
    match params.depth_interp {
        DepthInterp::Nearest => {
            let (pu, pv) = ((u + 0.5).floor(), (v + 0.5).floor());
            if pu < 0.0 || pv < 0.0 || pu > w - 1.0 || pv > h - 1.0 {
                return None;
            }
            reading(params, depth[pv as usize * k.width + pu as usize])
        }
        DepthInterp::Bilinear => {
            if u < 0.0 || v < 0.0 || u > w - 1.0 || v > h - 1.0 {
                return None;
            }
            let (u0, a) = cell_floor(u, k.width);
            let (v0, b) = cell_floor(v, k.height);
            let (u1, v1) = ((u0 + 1).min(k.width - 1), (v0 + 1).min(k.height - 1));
            let d00 = reading(params, depth[v0 * k.width + u0])?;
            let d01 = reading(params, depth[v0 * k.width + u1])?;
            let d10 = reading(params, depth[v1 * k.width + u0])?;
            let d11 = reading(params, depth[v1 * k.width + u1])?;
            Some((1.0 - b) * ((1.0 - a) * d00 + a * d01) + b * ((1.0 - a) * d10 + a * d11))
        }
    }
}

/// For a continuous coordinate `c ∈ [0, n − 1]`, the lower neighbour index
/// `c0 ≤ n − 2` (0 when n = 1) and the fraction `c − c0`.
fn cell_floor(c: f64, n: usize) -> (usize, f64) {
    if n < 2 {
        return (0, 0.0);
    }
    let c0 = c.floor().clamp(0.0, (n - 2) as f64);
    (c0 as usize, c - c0)
}

/// Bilinear weights of a grid of `rows × cols` cells tiling a `height × width`
/// image at pixel `uv`: the four `(row, col, weight)` corners, clamped to the
/// edge cells.
pub fn grid_corners(rows: usize, cols: usize, height: usize, width: usize, uv: [f64; 2]) -> [(usize, usize, f64); 4] {
    let j = ((uv[0] + 0.5) * cols as f64 / width as f64 - 0.5).clamp(0.0, (cols - 1) as f64);
    let i = ((uv[1] + 0.5) * rows as f64 / height as f64 - 0.5).clamp(0.0, (rows - 1) as f64);
    let (j0, a) = cell_floor(j, cols);
    let (i0, b) = cell_floor(i, rows);
    let (j1, i1) = ((j0 + 1).min(cols - 1), (i0 + 1).min(rows - 1));
    [(i0, j0, (1.0 - a) * (1.0 - b)), (i0, j1, a * (1.0 - b)), (i1, j0, (1.0 - a) * b), (i1, j1, a * b)]
}

/// The field at `x` from `views`, every quantity in f64.
pub fn evaluate(views: &[View], params: &FieldParams, x: [f64; 3]) -> ReferenceSample {
    let channels = views.first().map_or(0, |v| v.descriptors().channels());
    let instances = views.first().map_or(0, |v| v.masks().num_instances());
    let with_color = !views.is_empty() && views.iter().all(|v| v.color().is_some());
    let mut d_sum = 0.0;
    let mut v_sum = 0.0;
    let mut features = vec![0.0; channels];
    let mut masks = vec![0.0; instances];
    let mut color = [0.0; 3];
    let mut weight = 0.0;
    for view in views {
        let term = view_term(view, params, x);
        if !term.visible {
            continue;
        }
        v_sum += 1.0;
        d_sum += term.d.clamp(-term.mu, term.mu);
        weight += term.w;
        let k = view.camera().intrinsics();
        let desc = view.descriptors();
        for (i, j, b) in grid_corners(desc.rows(), desc.cols(), k.height, k.width, term.uv) {
            for (c, f) in features.iter_mut().enumerate() {
                *f += term.w * b * desc.get(i, j, c) as f64;
            }
        }
        match view.masks() {
            InstanceMasks::Labels { labels, .. } => {
                for (i, j, b) in grid_corners(k.height, k.width, k.height, k.width, term.uv) {
                    masks[labels[i * k.width + j] as usize] += term.w * b;
                }
            }
            InstanceMasks::Probabilities { rows, cols, num_instances, data } => {
                for (i, j, b) in grid_corners(*rows, *cols, k.height, k.width, term.uv) {
                    for (m, p) in masks.iter_mut().enumerate() {
                        *p += term.w * b * data[(i * cols + j) * num_instances + m] as f64;
                    }
                }
            }
        }
        if let Some(rgb) = view.color() {
            for (i, j, b) in grid_corners(k.height, k.width, k.height, k.width, term.uv) {
                for (c, out) in color.iter_mut().enumerate() {
                    *out += term.w * b * rgb[(i * k.width + j) * 3 + c] as f64;
                }
            }
        }
    }
    let norm = params.delta + v_sum;
    let valid = v_sum > 0.0;
    if !valid {
        return ReferenceSample {
            d: params.mu,
            valid,
            features,
            masks,
            color: with_color.then_some([0.0; 3]),
            weight: 0.0,
        };
    }
    features.iter_mut().for_each(|f| *f /= norm);
    masks.iter_mut().for_each(|p| *p /= norm);
    ReferenceSample {
        d: d_sum / norm,
        valid,
        features,
        masks,
        color: with_color.then(|| color.map(|c| c / norm)),
        weight: weight / norm,
    }
}
