//! Linear layers and MLPs over a flat parameter vector, with their backward
//! passes, and the dense matrix products (faer gemm) they run on.
//!
//! A [`Linear`] layer computes `Y = X Wᵀ + b` for a batch `X ∈ R^{n×in}`
//! (row-major), with `W ∈ R^{out×in}` row-major (PyTorch's `nn.Linear` layout)
//! and `b ∈ R^{out}`, both stored at offsets of one flat parameter vector so
//! that optimisers and checkpoints see a single slice. Its backward pass, given
//! `dY`, accumulates `dW += dYᵀ X`, `db += Σ_rows dY` and returns `dX = dY W`.

use d3fields_core::SimdLevel;
use faer::{Accum, MatMut, MatRef, Par};

/// A linear layer's place in the flat parameter vector.
#[derive(Clone, Debug, PartialEq)]
pub struct Linear {
    /// The PyTorch-style name prefix, e.g. `node_encoder.0`.
    pub name: String,
    /// Input width.
    pub in_dim: usize,
    /// Output width.
    pub out_dim: usize,
    /// Offset of `W` (`out × in`, row-major).
    pub weight: usize,
    /// Offset of `b` (`out`).
    pub bias: usize,
}

impl Linear {
    /// Places a layer at offset `*offset`, advancing it past the layer.
    pub(crate) fn place(name: String, in_dim: usize, out_dim: usize, offset: &mut usize) -> Self {
        let weight = *offset;
        let bias = weight + in_dim * out_dim;
        *offset = bias + out_dim;
        Self { name, in_dim, out_dim, weight, bias }
    }
    /// The number of parameters.
    pub fn len(&self) -> usize {
        self.in_dim * self.out_dim + self.out_dim
    }
    /// Whether the layer has no parameters.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// A block of columns `col0..col0 + cols` of `W`.
    pub(crate) fn block<'a>(&self, params: &'a [f32], col0: usize, cols: usize) -> Block<'a> {
        Block {
            w: &params[self.weight + col0..self.weight + self.in_dim * self.out_dim],
            stride: self.in_dim,
            rows: self.out_dim,
            cols,
        }
    }
    /// `Y = X Wᵀ + b` for `n` rows, followed by a ReLU when `relu`, the
    /// bias and ReLU at SIMD level `simd`.
    #[allow(clippy::too_many_arguments)] // The layer's inputs, output and how to run.
    pub(crate) fn forward(
        &self,
        params: &[f32],
        x: &[f32],
        n: usize,
        y: &mut [f32],
        relu: bool,
        par: Par,
        simd: SimdLevel,
    ) {
        let b = &params[self.bias..self.bias + self.out_dim];
        xwt(y, n, x, self.block(params, 0, self.in_dim), Accum::Replace, par);
        let y = &mut y[..n * self.out_dim];
        if relu { crate::kernels::bias_relu(simd, y, b) } else { crate::kernels::bias_add(simd, y, b) }
    }
    /// Accumulates `dW += dYᵀ X`, `db += Σ dY`, and writes `dX = dY W` when
    /// `dx` is given.
    #[allow(clippy::too_many_arguments)] // The layer's parameters, gradients, inputs and outputs.
    pub(crate) fn backward(
        &self,
        params: &[f32],
        grads: &mut [f32],
        x: &[f32],
        dy: &[f32],
        n: usize,
        dx: Option<&mut [f32]>,
        par: Par,
    ) {
        add_colsum(&mut grads[self.bias..self.bias + self.out_dim], dy, n);
        dw(grads, self, 0, self.in_dim, dy, x, n, par);
        if let Some(dx) = dx {
            dyw(dx, n, dy, self.block(params, 0, self.in_dim), Accum::Replace, par);
        }
    }
    /// `out·in` multiply-adds per row (the bias additions are not counted).
    pub fn multiply_adds(&self) -> u64 {
        (self.in_dim * self.out_dim) as u64
    }
}

/// A column block of a row-major weight matrix.
#[derive(Clone, Copy)]
pub(crate) struct Block<'a> {
    w: &'a [f32],
    stride: usize,
    rows: usize,
    cols: usize,
}

impl<'a> Block<'a> {
    fn view(&self) -> MatRef<'a, f32> {
        MatRef::from_row_major_slice_with_stride(self.w, self.rows, self.cols, self.stride)
    }
}

// The products below are handed to faer in their transposed, column-major
// form (a row-major `n × k` batch is a column-major `k × n` matrix), so that the
// long batch dimension is faer's column dimension and its microkernels store
// contiguous columns of the hidden width.

/// `Y (n × rows) ←/+= X (n × cols) · Bᵀ`, computed as `Yᵀ = B Xᵀ`.
pub(crate) fn xwt(y: &mut [f32], n: usize, x: &[f32], b: Block<'_>, accum: Accum, par: Par) {
    if n == 0 || b.rows == 0 {
        return;
    }
    let dst = MatMut::from_column_major_slice_mut(&mut y[..n * b.rows], b.rows, n);
    let rhs = MatRef::from_column_major_slice(&x[..n * b.cols], b.cols, n);
    faer::linalg::matmul::matmul(dst, accum, b.view(), rhs, 1.0f32, par);
}

/// `dX (n × cols) ←/+= dY (n × rows) · B`, computed as `dXᵀ = Bᵀ dYᵀ`.
pub(crate) fn dyw(dx: &mut [f32], n: usize, dy: &[f32], b: Block<'_>, accum: Accum, par: Par) {
    if n == 0 || b.cols == 0 {
        return;
    }
    let dst = MatMut::from_column_major_slice_mut(&mut dx[..n * b.cols], b.cols, n);
    let rhs = MatRef::from_column_major_slice(&dy[..n * b.rows], b.rows, n);
    faer::linalg::matmul::matmul(dst, accum, b.view().transpose(), rhs, 1.0f32, par);
}

/// `dW[:, col0..col0+cols] += dYᵀ (rows × n) · X (n × cols)`, computed as
/// `dWᵀ += Xᵀ dY` on the column-major view of the row-major weight block.
#[allow(clippy::too_many_arguments)] // The product's operands and outputs as slices.
pub(crate) fn dw(
    grads: &mut [f32],
    layer: &Linear,
    col0: usize,
    cols: usize,
    dy: &[f32],
    x: &[f32],
    n: usize,
    par: Par,
) {
    if n == 0 {
        return;
    }
    let end = layer.weight + layer.in_dim * layer.out_dim;
    // A row-major `out × in` block with row stride `in_dim` is a column-major
    // `cols × out` matrix with column stride `in_dim`. (faer 0.24.4's
    // `MatMut::from_row_major_slice_with_stride_mut` lays its view out
    // column-major, so it is not used here.)
    let dst = MatMut::from_column_major_slice_with_stride_mut(
        &mut grads[layer.weight + col0..end],
        cols,
        layer.out_dim,
        layer.in_dim,
    );
    let lhs = MatRef::from_column_major_slice(&x[..n * cols], cols, n);
    let rhs = MatRef::from_row_major_slice(&dy[..n * layer.out_dim], n, layer.out_dim);
    faer::linalg::matmul::matmul(dst, Accum::Add, lhs, rhs, 1.0f32, par);
}

/// `acc += Σ_rows m` for a row-major `n × acc.len()` matrix.
pub(crate) fn add_colsum(acc: &mut [f32], m: &[f32], n: usize) {
    let w = acc.len();
    for row in m[..n * w].chunks_exact(w) {
        for (a, v) in acc.iter_mut().zip(row) {
            *a += v;
        }
    }
}

/// `g ← g ⊙ [y > 0]` (ReLU backward from its output `y`).
pub(crate) fn relu_backward(g: &mut [f32], y: &[f32]) {
    for (g, y) in g.iter_mut().zip(y) {
        if *y <= 0.0 {
            *g = 0.0;
        }
    }
}

/// A multilayer perceptron: linear layers with ReLU between them, and after the
/// last one too when `relu_last` (encoders) — not for decoders.
#[derive(Clone, Debug, PartialEq)]
pub struct Mlp {
    /// The layers; PyTorch names `prefix.0`, `prefix.2`, … (an `nn.Sequential`
    /// of `Linear, ReLU, Linear, …`).
    pub layers: Vec<Linear>,
    /// Whether a ReLU follows the last layer.
    pub relu_last: bool,
}

impl Mlp {
    /// Places an MLP of widths `dims[0] → dims[1] → …` at `*offset`.
    pub(crate) fn place(prefix: &str, dims: &[usize], relu_last: bool, offset: &mut usize) -> Self {
        let layers = dims
            .windows(2)
            .enumerate()
            .map(|(i, w)| Linear::place(format!("{prefix}.{}", 2 * i), w[0], w[1], offset))
            .collect();
        Self { layers, relu_last }
    }
    /// The output width.
    pub fn out_dim(&self) -> usize {
        self.layers.last().map_or(0, |l| l.out_dim)
    }
    /// Multiply-adds per row.
    pub fn multiply_adds(&self) -> u64 {
        self.layers.iter().map(Linear::multiply_adds).sum()
    }
    /// Runs `n` rows of `x`, keeping every layer's output in `acts` (resized),
    /// the biases and ReLUs at SIMD level `simd`.
    pub(crate) fn forward(
        &self,
        params: &[f32],
        x: &[f32],
        n: usize,
        acts: &mut Vec<Vec<f32>>,
        par: Par,
        simd: SimdLevel,
    ) {
        acts.resize_with(self.layers.len(), Vec::new);
        for (i, layer) in self.layers.iter().enumerate() {
            let (before, rest) = acts.split_at_mut(i);
            let y = &mut rest[0];
            y.resize(n * layer.out_dim, 0.0);
            let input: &[f32] = if i == 0 { x } else { &before[i - 1] };
            layer.forward(params, input, n, y, i + 1 < self.layers.len() || self.relu_last, par, simd);
        }
    }
    /// Backward from `dy` (the gradient of the last output, consumed), writing
    /// `dX` into `dx` when given. `scratch` holds intermediate gradients.
    #[allow(clippy::too_many_arguments)] // The parameters, gradients, activations and scratch.
    pub(crate) fn backward(
        &self,
        params: &[f32],
        grads: &mut [f32],
        x: &[f32],
        acts: &[Vec<f32>],
        dy: &mut Vec<f32>,
        n: usize,
        dx: Option<&mut Vec<f32>>,
        scratch: &mut Vec<f32>,
        par: Par,
    ) {
        let last = self.layers.len() - 1;
        let mut dx = dx;
        for i in (0..self.layers.len()).rev() {
            let layer = &self.layers[i];
            if i < last || self.relu_last {
                relu_backward(&mut dy[..n * layer.out_dim], &acts[i]);
            }
            let input: &[f32] = if i == 0 { x } else { &acts[i - 1] };
            if i > 0 {
                scratch.resize(n * layer.in_dim, 0.0);
                layer.backward(params, grads, input, dy, n, Some(scratch), par);
                std::mem::swap(dy, scratch);
            } else if let Some(d) = dx.as_deref_mut() {
                d.resize(n * layer.in_dim, 0.0);
                layer.backward(params, grads, input, dy, n, Some(d), par);
            } else {
                layer.backward(params, grads, input, dy, n, None, par);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn dw_matches_naive() {
        // Guards against faer's strided mutable row-major view (see `dw`).
        for &(n, out, inp) in &[(10usize, 6usize, 5usize), (63, 6, 8), (10, 3, 6), (10, 6, 6), (40, 6, 6)] {
            let layer = Linear { name: "x".into(), in_dim: inp, out_dim: out, weight: 0, bias: inp * out };
            let dy: Vec<f32> = (0..n * out).map(|i| ((i * 7 % 13) as f32) - 6.0).collect();
            let x: Vec<f32> = (0..n * inp).map(|i| ((i * 5 % 11) as f32) - 5.0).collect();
            let mut g = vec![0.0; layer.len()];
            dw(&mut g, &layer, 0, inp, &dy, &x, n, Par::Seq);
            for r in 0..out {
                for c in 0..inp {
                    let want: f32 = (0..n).map(|k| dy[k * out + r] * x[k * inp + c]).sum();
                    assert_eq!(g[r * inp + c], want, "n {n} out {out} in {inp} r {r} c {c}");
                }
            }
        }
    }

    /// What the chunked inference forward relies on (see `network.rs`): each
    /// row of [`xwt`] is the in-order FMA chain `Σ_k x_k w_k` from zero
    /// whatever the row count `n ≥ 2` and the offset of the rows, sequential
    /// or parallel, for the network's shapes (`out × in`). (One row goes
    /// through faer's matrix-vector path, which sums in another order: the
    /// network never makes such a call for part of a batch.)
    #[test]
    fn xwt_rows_do_not_depend_on_row_count() {
        let mut seed = 5u64;
        let mut rnd = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 40) as f32 / (1u64 << 24) as f32) - 0.5
        };
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let big = 2100;
        for &(m, k) in
            &[(64usize, 5usize), (64, 8), (64, 64), (3, 64), (16, 16), (3, 16), (40, 40), (40, 8), (3, 40), (64, 128)]
        {
            let w: Vec<f32> = (0..m * k).map(|_| rnd()).collect();
            let x: Vec<f32> = (0..big * k).map(|_| rnd()).collect();
            let b = Block { w: &w, stride: k, rows: m, cols: k };
            let mut full = vec![0.0f32; big * m];
            xwt(&mut full, big, &x, b, Accum::Replace, Par::rayon(2));
            let mut seq = vec![0.0f32; big * m];
            xwt(&mut seq, big, &x, b, Accum::Replace, Par::Seq);
            assert_eq!(bits(&full), bits(&seq), "{m} × {k}: sequential vs parallel");
            for r in 0..big {
                for j in 0..m {
                    let chain = (0..k).fold(0.0f32, |acc, kk| x[r * k + kk].mul_add(w[j * k + kk], acc));
                    assert_eq!(chain.to_bits(), full[r * m + j].to_bits(), "{m} × {k}: row {r}, entry {j}");
                }
            }
            for n in (2..=140).chain([255, 511, 512, 513, 1000]) {
                for off in [0usize, 7, 100] {
                    let mut y = vec![f32::NAN; n * m];
                    xwt(&mut y, n, &x[off * k..], b, Accum::Replace, Par::Seq);
                    assert_eq!(bits(&y), bits(&full[off * m..(off + n) * m]), "{m} × {k}: {n} rows from {off}");
                }
            }
        }
    }
}
