//! The vector–Jacobian product of the field: `∂L/∂x` from `∂L/∂d`, `∂L/∂f`
//! and `∂L/∂p`.
//!
//! With `x_c = R x + t`, `u = fx x_c/z_c + cx`, `v = fy y_c/z_c + cy`:
//!
//! ```text
//! ∂u/∂x_c = (fx/z, 0, −fx x_c/z²),   ∂v/∂x_c = (0, fy/z, −fy y_c/z²),   ∂r/∂x_c = (0, 0, 1)
//! ∂d_i/∂x_c = ∂r'/∂u ∂u/∂x_c + ∂r'/∂v ∂v/∂x_c − ∂r/∂x_c      (∂r'/∂(u,v) = 0 for nearest depth)
//! ∂d/∂x   = Σ v_i [d_i < μ] ∂d_i/∂x / (δ + Σ v)
//! ∂w_i/∂x = −[|d_i| > μ] sign(d_i) (w_i/μ) ∂d_i/∂x
//! g·f_i   = Σ_k b_k s_k,  s_k = g·F(corner k);   ∂(g·f_i)/∂u = ∂(Σ b_k s_k)/∂a · ∂a/∂u  (likewise v)
//! ∂(g·f)/∂x = Σ v_i [(g·f_i) ∂w_i/∂x + w_i ∂(g·f_i)/∂x] / (δ + Σ v)
//! ∂L/∂x  = Rᵀ ∂L/∂x_c
//! ```
//!
//! `v_i` and `δ + Σ v` are piecewise constant and contribute nothing. The
//! bilinear fractions' derivatives vanish where a coordinate is clamped to the
//! edge cells.

use super::accumulate::{Element, dot4};
use super::describe::{Sources, terms_at};
use super::projection::{Corners, Term, ViewKernel, corners};
use crate::view::{InstanceMasks, View};

/// Upstream gradients for one chunk of points.
pub(crate) struct Upstream<'g> {
    pub grad_d: &'g [f32],
    /// `N × C`, or empty.
    pub grad_f: &'g [f32],
    /// `N × M`, or empty.
    pub grad_p: &'g [f32],
}

/// `∂(Σ_k b_k s_k)/∂(u, v)` for the bilinear corners `cs` and corner values `s`.
#[inline]
fn bilinear_duv(cs: &Corners, s: [f32; 4]) -> [f32; 2] {
    let [a, b] = cs.frac;
    let d_da = (1.0 - b) * (s[1] - s[0]) + b * (s[3] - s[2]);
    let d_db = (1.0 - a) * (s[2] - s[0]) + a * (s[3] - s[1]);
    [d_da * cs.dcell_duv[0], d_db * cs.dcell_duv[1]]
}

impl<T: Element> Sources<'_, T> {
    /// The vector–Jacobian product for one chunk of points.
    pub(crate) fn backward_chunk(&self, points: &[[f32; 3]], up: Upstream<'_>, out: &mut [[f32; 3]]) {
        let mut terms = vec![Term::default(); self.kernels.len()];
        let (c, m) = (self.channels, self.instances);
        for (n, (&x, g_out)) in points.iter().zip(out.iter_mut()).enumerate() {
            *g_out = [0.0; 3];
            let Some(inv_norm) = terms_at(self.kernels, self.depths_rel, &self.consts, x, &mut terms) else {
                continue;
            };
            let gd = up.grad_d[n];
            let gf = up.grad_f.get(n * c..(n + 1) * c);
            let gp = up.grad_p.get(n * m..(n + 1) * m);
            let mut samples: [Option<(Corners, [f32; 4])>; 2] = [None, None];
            for (((t, k), view), data) in terms.iter().zip(self.kernels).zip(self.views).zip(&self.descriptor_data) {
                if !t.visible {
                    continue;
                }
                let intr = view.camera().intrinsics();
                samples[0] = gf.map(|gf| {
                    let desc = view.descriptors();
                    let cs = corners(desc.rows(), desc.cols(), intr.height, intr.width, t.uv);
                    let rows = cs.index.map(|idx| &data[idx * c..(idx + 1) * c]);
                    (cs, dot4(self.simd, gf, rows))
                });
                samples[1] = gp.map(|gp| mask_corner_dots(view, t, gp));
                let g = view_gradient(k, t, inv_norm, gd, samples.iter().flatten());
                for a in 0..3 {
                    g_out[a] += g[a];
                }
            }
        }
    }
}

/// One visible view's contribution to `∂L/∂x` (world frame), given `∂L/∂d`
/// (`gd`) and, for each bilinearly sampled quantity (descriptors, masks), its
/// corners and the upstream gradient's dot product with each corner value
/// (`s_k = g·F(corner k)`). `inv_norm = 1/(δ + Σ v)`.
///
/// With a noise truncation μ_i depends on the point's depth `z_c`, so the
/// clamped `d'_i = μ_i` (for `d_i ≥ μ_i`) and the weight
/// `w_i = exp(1 − |d_i|/μ_i)` (for `|d_i| > μ_i`, where
/// `∂w_i/∂μ_i = w_i·|d_i|/μ_i²`) also vary with `z_c` through `∂μ_i/∂z_c`.
pub(crate) fn view_gradient<'s>(
    k: &ViewKernel,
    t: &Term,
    inv_norm: f32,
    gd: f32,
    samples: impl Iterator<Item = &'s (Corners, [f32; 4])>,
) -> [f32; 3] {
    let [xc, yc, zc] = t.xc;
    let inv = 1.0 / zc;
    let du_dxc = [k.fx * inv, 0.0, -k.fx * xc * inv * inv];
    let dv_dxc = [0.0, k.fy * inv, -k.fy * yc * inv * inv];
    let [ddu, ddv] = t.depth_grad_uv;
    let dd_dxc: [f32; 3] = std::array::from_fn(|a| ddu * du_dxc[a] + ddv * dv_dxc[a] - if a == 2 { 1.0 } else { 0.0 });
    // Coefficients of ∂d_i/∂x_c, ∂u/∂x_c and ∂v/∂x_c in this view's contribution.
    let mu = t.mu;
    let mut coef_d = if t.d < mu { gd } else { 0.0 };
    // The coefficient of ∂μ_i/∂z_c.
    let mut coef_mu = if t.d < mu { 0.0 } else { gd };
    let mut coef_u = 0.0f32;
    let mut coef_v = 0.0f32;
    let (dw_dd, dw_dmu) =
        if t.d.abs() > mu { (-t.d.signum() * t.w / mu, t.w * t.d.abs() / (mu * mu)) } else { (0.0, 0.0) };
    for (cs, s) in samples {
        let g_i: f32 = s.iter().zip(cs.weight).map(|(s, b)| s * b).sum();
        let [duv_u, duv_v] = bilinear_duv(cs, *s);
        coef_d += g_i * dw_dd;
        coef_mu += g_i * dw_dmu;
        coef_u += t.w * duv_u;
        coef_v += t.w * duv_v;
    }
    let g_cam: [f32; 3] = std::array::from_fn(|a| {
        let mu_term = if a == 2 { coef_mu * t.dmu_dz } else { 0.0 };
        inv_norm * (coef_d * dd_dxc[a] + coef_u * du_dxc[a] + coef_v * dv_dxc[a] + mu_term)
    });
    // Rotate back to the world: ∂L/∂x = Rᵀ ∂L/∂x_c.
    let r = &k.rot;
    std::array::from_fn(|a| r[a] * g_cam[0] + r[3 + a] * g_cam[1] + r[6 + a] * g_cam[2])
}

/// The mask grid's bilinear corners at `u_i` and `g·p(corner)` for each.
fn mask_corner_dots(view: &View, t: &Term, gp: &[f32]) -> (Corners, [f32; 4]) {
    let k = view.camera().intrinsics();
    match view.masks() {
        InstanceMasks::Labels { labels, .. } => {
            let cs = corners(k.height, k.width, k.height, k.width, t.uv);
            let s = cs.index.map(|idx| gp.get(labels[idx] as usize).copied().unwrap_or(0.0));
            (cs, s)
        }
        InstanceMasks::Probabilities { rows, cols, num_instances, data } => {
            let cs = corners(*rows, *cols, k.height, k.width, t.uv);
            let s = cs.index.map(|idx| {
                data[idx * num_instances..(idx + 1) * num_instances].iter().zip(gp).map(|(a, b)| a * b).sum()
            });
            (cs, s)
        }
    }
}
