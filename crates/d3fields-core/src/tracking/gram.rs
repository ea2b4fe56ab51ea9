//! The tracking data terms at one keypoint, evaluated through small Gram
//! matrices instead of C-channel vectors.
//!
//! The fused descriptor at a point is a weighted sum of `S = 4K` descriptor
//! rows (four bilinear corners in each of K views): `f = Σ_s w_s F_s`. With
//! `G_st = F_s·F_t` and `r_s = F_s·f_src`,
//!
//! ```text
//! ‖f − f_src‖² = wᵀ G w − 2 wᵀ r + ‖f_src‖²
//! ∂‖f − f_src‖/∂w = (G w − r) / ‖f − f_src‖        (= g·F_s for g = ∂‖·‖/∂f)
//! ```
//!
//! so once `G` and `r` are known, each Adam iteration costs O(S²) per point
//! instead of O(S·C) (C = 1024 for DINOv2 ViT-L). The rows depend only on
//! which cells a point falls in; a view's block of `G` is recomputed when the
//! point moves into another cell of that view. The keypoints of one track
//! sit on one object and share most of their cells, so every row product
//! `F_s·F_t` is computed once per frame and kept by its pair of cells
//! (products are symmetric bit for bit: the kernels multiply elementwise in
//! channel order). The per-view chain rule is the
//! field's own ([`crate::field::backward`]). The result equals evaluating the
//! field and its backward pass (tested against them).

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use crate::field::accumulate::{Element, dot4};
use crate::field::backward::view_gradient;
use crate::field::describe::terms_at;
use crate::field::projection::{Consts, Corners, Term, ViewKernel, corners};
use crate::field::{Field, MAX_VIEWS};
use crate::simd::SimdLevel;

/// The data terms at one point.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct PointTerms {
    /// Fused signed distance d (μ where invalid).
    pub d: f32,
    /// Whether any view sees the point.
    pub valid: bool,
    /// `‖f − f_src‖`.
    pub descriptor_error: f32,
    /// `∂‖f − f_src‖/∂x`.
    pub grad_descriptor: [f32; 3],
    /// `∂|d|/∂x`.
    pub grad_abs_d: [f32; 3],
}

/// Cached Gram blocks of the keypoints of one track, for one field (frame).
pub(crate) struct GramLoss<'f, T> {
    kernels: &'f [ViewKernel],
    depths_rel: &'f [Vec<f32>],
    views: &'f [crate::view::View],
    data: Vec<&'f [T]>,
    consts: Consts,
    simd: SimdLevel,
    channels: usize,
    slots: usize,
    /// Per point and view, the four cells whose rows are in `gram`.
    cells: Vec<Option<[usize; 4]>>,
    gram: Vec<f32>,
    rhs: Vec<f32>,
    source: &'f [f32],
    source_norm2: Vec<f32>,
    terms: Vec<Term>,
    row_f32: Vec<f32>,
    /// `F_s·F_t` by the pair of (view, cell) ids, the smaller first.
    products: HashMap<(u64, u64), f32, BuildHasherDefault<CellPairHasher>>,
}

/// A multiplicative hash of (view, cell) pairs: the keys are small
/// integers, so SipHash's protection against chosen keys buys nothing here
/// and costs most of a lookup.
#[derive(Default)]
struct CellPairHasher(u64);

impl Hasher for CellPairHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }
    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(5) ^ x).wrapping_mul(0x517c_c1b7_2722_0a95);
    }
}

/// One id per (view, cell).
fn cell_id(view: usize, cell: usize) -> u64 {
    ((view as u64) << 32) | cell as u64
}

/// The key of a pair of rows, in canonical order.
fn pair_key(a: u64, b: u64) -> (u64, u64) {
    if a <= b { (a, b) } else { (b, a) }
}

impl<'f, T: Element> GramLoss<'f, T> {
    pub(crate) fn new(field: &'f Field, data: Vec<&'f [T]>, source: &'f [f32]) -> Self {
        let k = field.views().len();
        let c = field.channels();
        let n = source.len() / c.max(1);
        let slots = 4 * k;
        Self {
            kernels: field.kernels(),
            depths_rel: field.depths_rel(),
            views: field.views(),
            data,
            consts: field.consts(),
            simd: field.simd(),
            channels: c,
            slots,
            cells: vec![None; n * k],
            gram: vec![0.0; n * slots * slots],
            rhs: vec![0.0; n * slots],
            source,
            source_norm2: source.chunks(c.max(1)).map(|s| s.iter().map(|v| v * v).sum()).collect(),
            terms: vec![Term::default(); k],
            row_f32: vec![0.0; c],
            products: HashMap::default(),
        }
    }

    fn row(&self, view: usize, cell: usize) -> &'f [T] {
        let c = self.channels;
        &self.data[view][cell * c..(cell + 1) * c]
    }

    /// Recomputes point `j`'s Gram rows of `view`, now at `cells`.
    fn refresh(&mut self, j: usize, view: usize, cells: [usize; 4]) {
        let k = self.views.len();
        let s = self.slots;
        self.cells[j * k + view] = Some(cells);
        let c = self.channels;
        let src = &self.source[j * c..(j + 1) * c];
        let rows_i = cells.map(|cell| self.row(view, cell));
        let r = dot4(self.simd, src, rows_i);
        self.rhs[j * s + 4 * view..j * s + 4 * view + 4].copy_from_slice(&r);
        for (a, row) in rows_i.iter().enumerate() {
            let id_a = cell_id(view, cells[a]);
            let mut converted = false;
            for t in 0..k {
                let Some(cells_t) = self.cells[j * k + t] else { continue };
                let keys = cells_t.map(|cell| pair_key(id_a, cell_id(t, cell)));
                let cached = keys.map(|key| self.products.get(&key).copied());
                let dots = if let [Some(g0), Some(g1), Some(g2), Some(g3)] = cached {
                    [g0, g1, g2, g3]
                } else {
                    if !converted {
                        for (dst, v) in self.row_f32.iter_mut().zip(row.iter()) {
                            *dst = v.to_f32();
                        }
                        converted = true;
                    }
                    let dots = dot4(self.simd, &self.row_f32, cells_t.map(|cell| self.row(t, cell)));
                    for (key, &g) in keys.iter().zip(&dots) {
                        self.products.insert(*key, g);
                    }
                    dots
                };
                for (b, &g) in dots.iter().enumerate() {
                    let (p, q) = (4 * view + a, 4 * t + b);
                    self.gram[j * s * s + p * s + q] = g;
                    self.gram[j * s * s + q * s + p] = g;
                }
            }
        }
    }

    /// `‖f_src‖` of keypoint `j` (precomputed: the error of a point no view sees).
    pub(crate) fn source_norm(&self, j: usize) -> f32 {
        self.source_norm2[j].sqrt()
    }

    /// The data terms of keypoint `j` (whose source descriptor is row `j` of
    /// the sources) at position `x`.
    pub(crate) fn evaluate(&mut self, j: usize, x: [f32; 3]) -> PointTerms {
        let mut terms = std::mem::take(&mut self.terms);
        let out = self.evaluate_with(j, x, &mut terms);
        self.terms = terms;
        out
    }

    fn evaluate_with(&mut self, j: usize, x: [f32; 3], terms: &mut [Term]) -> PointTerms {
        let mu = self.consts.mu;
        let Some(inv_norm) = terms_at(self.kernels, self.depths_rel, &self.consts, x, terms) else {
            return PointTerms { d: mu, ..PointTerms::default() };
        };
        let k = self.views.len();
        let s = self.slots;
        let mut cs: [Option<Corners>; MAX_VIEWS] = [None; MAX_VIEWS];
        let mut w = [0.0f32; 4 * MAX_VIEWS];
        let mut d = 0.0;
        for (i, t) in terms.iter().enumerate() {
            if !t.visible {
                continue;
            }
            d += t.d.clamp(-t.mu, t.mu) * inv_norm;
            let intr = self.views[i].camera().intrinsics();
            let desc = self.views[i].descriptors();
            let c = corners(desc.rows(), desc.cols(), intr.height, intr.width, t.uv);
            if self.cells[j * k + i] != Some(c.index) {
                self.refresh(j, i, c.index);
            }
            for q in 0..4 {
                w[4 * i + q] = t.w * inv_norm * c.weight[q];
            }
            cs[i] = Some(c);
        }
        let g = &self.gram[j * s * s..(j + 1) * s * s];
        let r = &self.rhs[j * s..(j + 1) * s];
        let w = &w[..s];
        let mut gw = [0.0f32; 4 * MAX_VIEWS];
        for (p, out) in gw[..s].iter_mut().enumerate() {
            *out = g[p * s..(p + 1) * s].iter().zip(w).map(|(a, b)| a * b).sum::<f32>();
        }
        let q2 = w.iter().zip(&gw).map(|(a, b)| a * b).sum::<f32>()
            - 2.0 * w.iter().zip(r).map(|(a, b)| a * b).sum::<f32>()
            + self.source_norm2[j];
        let e = q2.max(0.0).sqrt();
        let mut grad_descriptor = [0.0f32; 3];
        let mut grad_abs_d = [0.0f32; 3];
        let inv_e = if e > 1e-12 { 1.0 / e } else { 0.0 };
        for (i, t) in terms.iter().enumerate() {
            let Some(c) = cs[i] else { continue };
            let sk: [f32; 4] = std::array::from_fn(|q| (gw[4 * i + q] - r[4 * i + q]) * inv_e);
            let gdesc = view_gradient(&self.kernels[i], t, inv_norm, 0.0, [(c, sk)].iter());
            let gdist = view_gradient(&self.kernels[i], t, inv_norm, d.signum(), std::iter::empty());
            for a in 0..3 {
                grad_descriptor[a] += gdesc[a];
                grad_abs_d[a] += gdist[a];
            }
        }
        PointTerms { d, valid: true, descriptor_error: e, grad_descriptor, grad_abs_d }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::FieldParams;
    use crate::field::{Cotangents, QueryOutputs, Storage};
    use crate::synthetic::{RenderSpec, w1_cameras, w1_scene};

    #[test]
    fn gram_terms_equal_the_field_and_its_backward_pass() {
        let scene = w1_scene(40, 2);
        let spec = RenderSpec { grid_rows: 12, grid_cols: 16, color: false };
        let views = w1_cameras(160, 120, 150.0).unwrap().iter().map(|c| scene.render(c, &spec).unwrap()).collect();
        let field = Field::new(views, FieldParams::default()).unwrap();
        // Points on and around box 2's top face, and their "source" descriptors from elsewhere.
        let points: Vec<[f32; 3]> =
            (0..30).map(|i| [0.06 + 0.005 * i as f32, 0.03 + 0.003 * i as f32, -0.09 + 0.0004 * i as f32]).collect();
        let source = field
            .query(
                &points.iter().map(|p| [p[0] + 0.01, p[1] - 0.01, p[2]]).collect::<Vec<_>>(),
                None,
                QueryOutputs::default(),
            )
            .unwrap()
            .features
            .unwrap();
        let Storage::F32(data) = field.storage() else { unreachable!() };
        let mut loss = GramLoss::new(&field, data, &source);
        let c = field.channels();
        // Twice: fresh cache, then moved points (some change cells, some reuse them).
        for shift in [0.0f32, 0.004] {
            let pts: Vec<[f32; 3]> = points.iter().map(|p| [p[0] + shift, p[1], p[2] - shift / 4.0]).collect();
            let s = field.query(&pts, None, QueryOutputs::default()).unwrap();
            let f = s.features.unwrap();
            let mut grad_f = vec![0.0; pts.len() * c];
            let mut grad_d = vec![0.0; pts.len()];
            let mut errors = vec![0.0; pts.len()];
            for j in 0..pts.len() {
                let e: Vec<f32> = (0..c).map(|k| f[j * c + k] - source[j * c + k]).collect();
                errors[j] = e.iter().map(|v| v * v).sum::<f32>().sqrt();
                for k in 0..c {
                    grad_f[j * c + k] = e[k] / errors[j];
                }
                grad_d[j] = s.d[j].signum();
            }
            let gf = field.backward(&pts, Cotangents { grad_f: &grad_f, ..Default::default() }).unwrap();
            let gd = field.backward(&pts, Cotangents { grad_d: &grad_d, ..Default::default() }).unwrap();
            let mut n_valid = 0;
            for (j, p) in pts.iter().enumerate() {
                let t = loss.evaluate(j, *p);
                assert_eq!(t.valid, s.valid[j]);
                if !t.valid {
                    continue;
                }
                n_valid += 1;
                assert!((t.d - s.d[j]).abs() < 1e-6, "d {} vs {}", t.d, s.d[j]);
                assert!(
                    (t.descriptor_error - errors[j]).abs() < 1e-3 * (1.0 + errors[j]),
                    "point {j}: error {} vs {}",
                    t.descriptor_error,
                    errors[j]
                );
                for a in 0..3 {
                    assert!(
                        (t.grad_descriptor[a] - gf[j][a]).abs() < 1e-2 * (1.0 + gf[j][a].abs()),
                        "point {j} axis {a}: {} vs {}",
                        t.grad_descriptor[a],
                        gf[j][a]
                    );
                    assert!((t.grad_abs_d[a] - gd[j][a]).abs() < 1e-4 * (1.0 + gd[j][a].abs()));
                }
            }
            assert!(n_valid > 20);
        }
    }
}
