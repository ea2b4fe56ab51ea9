//! The descriptor pass: fused descriptors `f`, instance probabilities `p` and
//! colour at the points asked for.
//!
//! Per point, the per-view terms give the weights `v_i w_i / (δ + Σ v)`; with
//! the four bilinear corner weights of each view that is at most `4K` rows of
//! the descriptor maps, summed with one register-blocked FMA kernel
//! ([`super::accumulate::weighted_sum`]).

use super::accumulate::{Element, MAX_ROWS, Store, weighted_sum};
use super::projection::{Consts, Term, ViewKernel, corners, term};
use crate::simd::SimdLevel;
use crate::view::{InstanceMasks, View};

/// What the descriptor and backward passes read, borrowed from the field's
/// views (`store` matters to the descriptor pass only).
pub(crate) struct Sources<'a, T> {
    pub kernels: &'a [ViewKernel],
    pub views: &'a [View],
    pub depths_rel: &'a [Vec<f32>],
    pub descriptor_data: Vec<&'a [T]>,
    pub consts: Consts,
    pub channels: usize,
    pub instances: usize,
    pub simd: SimdLevel,
    pub store: Store,
}

/// Outputs of one chunk of points; each slice holds `points.len()` rows or is empty.
pub(crate) struct Outputs<'o> {
    pub features: &'o mut [f32],
    pub masks: &'o mut [f32],
    pub color: &'o mut [f32],
}

/// The per-view terms at `x`, and `1 / (δ + Σ v)`, or `None` if no view sees `x`.
pub(crate) fn terms_at(
    kernels: &[ViewKernel],
    depths_rel: &[Vec<f32>],
    consts: &Consts,
    x: [f32; 3],
    out: &mut [Term],
) -> Option<f32> {
    let mut v_sum = 0.0f32;
    for ((t, k), depth) in out.iter_mut().zip(kernels).zip(depths_rel) {
        *t = term(k, depth, consts, x);
        if t.visible {
            v_sum += 1.0;
        }
    }
    (v_sum > 0.0).then(|| 1.0 / (consts.delta + v_sum))
}

impl<T: Element> Sources<'_, T> {
    pub(crate) fn describe_chunk(&self, points: &[[f32; 3]], out: Outputs<'_>) {
        let n_views = self.kernels.len();
        let mut terms = vec![Term::default(); n_views];
        let mut rows: Vec<&[T]> = Vec::with_capacity(MAX_ROWS);
        let mut weights: Vec<f32> = Vec::with_capacity(MAX_ROWS);
        let (c, m) = (self.channels, self.instances);
        for (n, &x) in points.iter().enumerate() {
            let feat = out.features.get_mut(n * c..(n + 1) * c);
            let mask = out.masks.get_mut(n * m..(n + 1) * m);
            let col = out.color.get_mut(n * 3..(n + 1) * 3);
            let Some(inv_norm) = terms_at(self.kernels, self.depths_rel, &self.consts, x, &mut terms) else {
                for out in [feat, mask, col].into_iter().flatten() {
                    out.fill(0.0);
                }
                continue;
            };
            if let Some(feat) = feat {
                rows.clear();
                weights.clear();
                for ((t, view), data) in terms.iter().zip(self.views).zip(&self.descriptor_data) {
                    if !t.visible {
                        continue;
                    }
                    let k = view.camera().intrinsics();
                    let desc = view.descriptors();
                    let cs = corners(desc.rows(), desc.cols(), k.height, k.width, t.uv);
                    for (idx, b) in cs.index.iter().zip(cs.weight) {
                        rows.push(&data[idx * c..(idx + 1) * c]);
                        weights.push(t.w * inv_norm * b);
                    }
                }
                weighted_sum(self.simd, feat, &rows, &weights, self.store);
            }
            if let Some(mask) = mask {
                mask.fill(0.0);
                for (t, view) in terms.iter().zip(self.views) {
                    if t.visible {
                        accumulate_masks(view, t, t.w * inv_norm, mask);
                    }
                }
            }
            if let Some(col) = col {
                col.fill(0.0);
                for (t, view) in terms.iter().zip(self.views) {
                    if let (true, Some(rgb)) = (t.visible, view.color()) {
                        let k = view.camera().intrinsics();
                        let cs = corners(k.height, k.width, k.height, k.width, t.uv);
                        for (idx, b) in cs.index.iter().zip(cs.weight) {
                            let wb = t.w * inv_norm * b;
                            for ch in 0..3 {
                                col[ch] += wb * rgb[idx * 3 + ch];
                            }
                        }
                    }
                }
            }
        }
    }
}

/// `p += weight · masks_i(u_i)` for one view.
pub(crate) fn accumulate_masks(view: &View, t: &Term, weight: f32, p: &mut [f32]) {
    let k = view.camera().intrinsics();
    match view.masks() {
        InstanceMasks::Labels { labels, .. } => {
            let cs = corners(k.height, k.width, k.height, k.width, t.uv);
            for (idx, b) in cs.index.iter().zip(cs.weight) {
                if let Some(slot) = p.get_mut(labels[*idx] as usize) {
                    *slot += weight * b;
                }
            }
        }
        InstanceMasks::Probabilities { rows, cols, num_instances, data } => {
            let cs = corners(*rows, *cols, k.height, k.width, t.uv);
            for (idx, b) in cs.index.iter().zip(cs.weight) {
                let row = &data[idx * num_instances..(idx + 1) * num_instances];
                for (slot, &x) in p.iter_mut().zip(row) {
                    *slot += weight * b * x;
                }
            }
        }
    }
}
