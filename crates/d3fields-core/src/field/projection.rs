//! Per-view f32 constants and the scalar per-view term of the field
//! equations (see [`super::reference`] for the maths), shared by the scalar
//! geometry fallback, the descriptor pass and the backward pass.
//!
//! # Depth relative to the world origin
//! In f32, `d_i = r'_i − r_i` is a difference of two numbers of about 1 m, and
//! `r_i = R₃·x + t_z` rounds at the scale of `t_z`: about 1e-7 m, which the
//! weight `w_i` amplifies by 1/μ. The kernels therefore read a per-view image
//! of `r' − t_z` (rounded once, from f64) and compute `d_i = (r' − t_z) − R₃·x`,
//! so rounding scales with the workspace size rather than the camera distance.
//! No reading is stored as NaN in that image.

use crate::params::{DepthInterp, FieldParams};
use crate::view::View;

/// A view's camera in f32, ready for the kernels.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ViewKernel {
    /// Row-major world→camera rotation.
    pub rot: [f32; 9],
    /// World→camera translation.
    pub trans: [f32; 3],
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    pub width: usize,
    pub height: usize,
}

impl ViewKernel {
    pub fn new(view: &View) -> Self {
        let cam = view.camera();
        let r = cam.rotation();
        let t = cam.translation();
        let k = cam.intrinsics();
        let mut rot = [0.0f32; 9];
        for i in 0..3 {
            for j in 0..3 {
                rot[3 * i + j] = r[(i, j)] as f32;
            }
        }
        Self {
            rot,
            trans: [t.x as f32, t.y as f32, t.z as f32],
            fx: k.fx as f32,
            fy: k.fy as f32,
            cx: k.cx as f32,
            cy: k.cy as f32,
            width: k.width,
            height: k.height,
        }
    }

    /// `x_c = R x + t`.
    #[inline]
    pub fn to_camera(self, x: [f32; 3]) -> [f32; 3] {
        let r = &self.rot;
        [
            r[0] * x[0] + r[1] * x[1] + r[2] * x[2] + self.trans[0],
            r[3] * x[0] + r[4] * x[1] + r[5] * x[2] + self.trans[1],
            r[6] * x[0] + r[7] * x[1] + r[8] * x[2] + self.trans[2],
        ]
    }
}

/// Scalars of the equations, in f32.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Consts {
    /// The base truncation μ (also the value of `d` where no view sees a point).
    pub mu: f32,
    /// `k·sigma_0_m` and `k·sigma_per_m2` of the noise truncation (both 0
    /// for a fixed μ): μ_i = max(μ, mu_0 + mu_2·z²).
    pub mu_0: f32,
    pub mu_2: f32,
    pub delta: f32,
    pub interp: DepthInterp,
}

impl Consts {
    pub fn new(params: &FieldParams) -> Self {
        let (mu_0, mu_2) = match &params.noise_truncation {
            Some(n) => ((n.k * n.sigma_0_m) as f32, (n.k * n.sigma_per_m2) as f32),
            None => (0.0, 0.0),
        };
        Self { mu: params.mu as f32, mu_0, mu_2, delta: params.delta as f32, interp: params.depth_interp }
    }

    /// μ_i at camera depth `z` and `∂μ_i/∂z` (0 where the base μ holds).
    #[inline]
    pub fn mu_at(&self, z: f32) -> (f32, f32) {
        let noise = self.mu_2.mul_add(z * z, self.mu_0);
        if noise > self.mu { (noise, 2.0 * self.mu_2 * z) } else { (self.mu, 0.0) }
    }
}

/// One view's term at one point.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Term {
    /// Point in the camera frame.
    pub xc: [f32; 3],
    /// Pixel coordinates.
    pub uv: [f32; 2],
    /// `d_i`.
    pub d: f32,
    /// `v_i`.
    pub visible: bool,
    /// `w_i`.
    pub w: f32,
    /// The truncation μ_i of this term (μ, or the noise truncation at the
    /// point's depth).
    pub mu: f32,
    /// `∂μ_i/∂z_c` (0 for a fixed μ).
    pub dmu_dz: f32,
    /// `∂r'_i/∂(u, v)` (zero for nearest depth).
    pub depth_grad_uv: [f32; 2],
}

/// The image of `r' − t_z` read by the kernels (NaN = no reading).
pub(crate) fn relative_depth(view: &View, params: &FieldParams) -> Vec<f32> {
    let t_z = view.camera().translation().z;
    view.depth_m().iter().map(|&d| if params.is_reading(d) { (d as f64 - t_z) as f32 } else { f32::NAN }).collect()
}

#[inline]
fn reading(depth_rel: f32) -> Option<f32> {
    (!depth_rel.is_nan()).then_some(depth_rel)
}

/// `r'` and `∂r'/∂(u, v)` at `uv`.
#[inline]
fn read_depth(depth_rel: &[f32], kernel: &ViewKernel, interp: DepthInterp, uv: [f32; 2]) -> Option<(f32, [f32; 2])> {
    let [u, v] = uv;
    let (wm1, hm1) = ((kernel.width - 1) as f32, (kernel.height - 1) as f32);
    match interp {
        DepthInterp::Nearest => {
            let (pu, pv) = ((u + 0.5).floor(), (v + 0.5).floor());
            // NaN fails every comparison and lands here too.
            if !(pu >= 0.0 && pv >= 0.0 && pu <= wm1 && pv <= hm1) {
                return None;
            }
            reading(depth_rel[pv as usize * kernel.width + pu as usize]).map(|d| (d, [0.0, 0.0]))
        }
        DepthInterp::Bilinear => {
            if !(u >= 0.0 && v >= 0.0 && u <= wm1 && v <= hm1) {
                return None;
            }
            let (u0, a) = lower(u, kernel.width);
            let (v0, b) = lower(v, kernel.height);
            let (u1, v1) = ((u0 + 1).min(kernel.width - 1), (v0 + 1).min(kernel.height - 1));
            let w = kernel.width;
            let d00 = reading(depth_rel[v0 * w + u0])?;
            let d01 = reading(depth_rel[v0 * w + u1])?;
            let d10 = reading(depth_rel[v1 * w + u0])?;
            let d11 = reading(depth_rel[v1 * w + u1])?;
            // Written around d00 so rounding scales with the depth differences, not the depth.
            let (e01, e10, e11) = (d01 - d00, d10 - d00, d11 - d00);
            let cross = e11 - e10 - e01;
            let depth = d00 + (a * e01 + b * (e10 + a * cross));
            let du = e01 + b * cross;
            let dv = e10 + a * cross;
            Some((depth, [du, dv]))
        }
    }
}

/// Lower neighbour (≤ n − 2, or 0 when n = 1) and fraction of a coordinate in `[0, n − 1]`.
#[inline]
pub(crate) fn lower(c: f32, n: usize) -> (usize, f32) {
    if n < 2 {
        return (0, 0.0);
    }
    let c0 = c.floor().clamp(0.0, (n - 2) as f32);
    (c0 as usize, c - c0)
}

/// The view's term at `x`.
#[inline]
pub(crate) fn term(kernel: &ViewKernel, depth_rel: &[f32], consts: &Consts, x: [f32; 3]) -> Term {
    let xc = kernel.to_camera(x);
    let r = xc[2];
    let r_rel = kernel.rot[6] * x[0] + kernel.rot[7] * x[1] + kernel.rot[8] * x[2];
    let mut t = Term { xc, ..Term::default() };
    // Also rejects NaN.
    if r.partial_cmp(&1e-4) != Some(std::cmp::Ordering::Greater) {
        return t;
    }
    let inv = 1.0 / r;
    t.uv = [kernel.fx * (xc[0] * inv) + kernel.cx, kernel.fy * (xc[1] * inv) + kernel.cy];
    if let Some((depth_rel, grad)) = read_depth(depth_rel, kernel, consts.interp, t.uv) {
        let (mu, dmu_dz) = consts.mu_at(r);
        t.d = depth_rel - r_rel;
        t.visible = t.d > -mu;
        t.w = ((mu - t.d.abs()).min(0.0) / mu).exp();
        t.mu = mu;
        t.dmu_dz = dmu_dz;
        t.depth_grad_uv = grad;
    }
    t
}

/// Bilinear corners of a `rows × cols` grid tiling a `height × width` image at
/// `uv`: `(cell index, weight)` ×4, and `(∂j/∂u, ∂i/∂v)` — zero where the
/// coordinate is clamped to the edge — with the fractions `(a, b)` for the
/// weights' derivatives.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Corners {
    pub index: [usize; 4],
    pub weight: [f32; 4],
    pub frac: [f32; 2],
    pub dcell_duv: [f32; 2],
}

#[inline]
pub(crate) fn corners(rows: usize, cols: usize, height: usize, width: usize, uv: [f32; 2]) -> Corners {
    let sj = cols as f32 / width as f32;
    let si = rows as f32 / height as f32;
    let j_raw = (uv[0] + 0.5) * sj - 0.5;
    let i_raw = (uv[1] + 0.5) * si - 0.5;
    let (jmax, imax) = ((cols - 1) as f32, (rows - 1) as f32);
    let j = j_raw.clamp(0.0, jmax);
    let i = i_raw.clamp(0.0, imax);
    let dj = if j_raw > 0.0 && j_raw < jmax { sj } else { 0.0 };
    let di = if i_raw > 0.0 && i_raw < imax { si } else { 0.0 };
    let (j0, a) = lower(j, cols);
    let (i0, b) = lower(i, rows);
    let (j1, i1) = ((j0 + 1).min(cols - 1), (i0 + 1).min(rows - 1));
    Corners {
        index: [i0 * cols + j0, i0 * cols + j1, i1 * cols + j0, i1 * cols + j1],
        weight: [(1.0 - a) * (1.0 - b), a * (1.0 - b), (1.0 - a) * b, a * b],
        frac: [a, b],
        dcell_duv: [dj, di],
    }
}
