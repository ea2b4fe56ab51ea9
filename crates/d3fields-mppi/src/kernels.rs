//! Element-wise and gather/scatter kernels of the network, compiled for
//! AVX-512 and AVX2+FMA beside their scalar fallback (the crate itself is
//! built for baseline x86-64). Every kernel is chosen by one `match` on the
//! [`SimdLevel`] its caller holds ([`crate::PropNet::with_simd`]), detected
//! once and clamped to what the CPU supports ([`SimdLevel::at_most`]); other
//! targets always run the scalar fallback.
//!
//! The levels give the same results bit for bit: the element-wise kernels are
//! the same scalar code compiled with more instructions (Rust never contracts
//! `a·b + c` into a fused multiply-add), and the fused edge pipeline's
//! intrinsics compute the same in-order FMA chains as its scalar fallback's
//! `mul_add`.

use d3fields_core::SimdLevel;

/// Defines, beside the scalar kernel `$scalar` (an `#[inline(always)]`
/// function, returning `$ret` where the call names one), `$avx2` and
/// `$avx512`: the same body compiled with AVX2+FMA and
/// with AVX-512F enabled (only the compiler's vectorisation changes, not the
/// arithmetic). The kernel itself, `pub(crate) fn` with one `match` on a
/// [`SimdLevel`], is written out beside them.
macro_rules! compiled_for_simd {
    ($scalar:ident => $avx2:ident, $avx512:ident ($($arg:ident: $ty:ty),* $(,)?)) => {
        compiled_for_simd!($scalar => $avx2, $avx512 ($($arg: $ty),*) -> ());
    };
    ($scalar:ident => $avx2:ident, $avx512:ident ($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty) => {
        /// The scalar kernel compiled with AVX2 and FMA enabled.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,fma")]
        #[allow(clippy::too_many_arguments)] // The kernel's own arguments.
        fn $avx2($($arg: $ty),*) -> $ret {
            $scalar($($arg),*)
        }
        /// The scalar kernel compiled with AVX-512F enabled.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx512f")]
        #[allow(clippy::too_many_arguments)] // The kernel's own arguments.
        fn $avx512($($arg: $ty),*) -> $ret {
            $scalar($($arg),*)
        }
    };
}

/// `y_row ← max(y_row + b, 0)` for every row of `y` (row width `b.len()`).
pub(crate) fn bias_relu(simd: SimdLevel, y: &mut [f32], b: &[f32]) {
    match simd {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: a level above `Scalar` was detected on this CPU (every level
        // that reaches a kernel went through `SimdLevel::at_most`).
        SimdLevel::Avx512 => unsafe { bias_relu_avx512(y, b) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        SimdLevel::Avx2 => unsafe { bias_relu_avx2(y, b) },
        _ => bias_relu_scalar(y, b),
    }
}

/// [`bias_relu`] in portable code, the body of every level's build.
#[inline(always)]
fn bias_relu_scalar(y: &mut [f32], b: &[f32]) {
    for row in y.chunks_exact_mut(b.len()) {
        for (v, bi) in row.iter_mut().zip(b) {
            *v = (*v + bi).max(0.0);
        }
    }
}

compiled_for_simd!(bias_relu_scalar => bias_relu_avx2, bias_relu_avx512(y: &mut [f32], b: &[f32]));

/// `y_row ← y_row + b` for every row of `y`.
pub(crate) fn bias_add(simd: SimdLevel, y: &mut [f32], b: &[f32]) {
    match simd {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: a level above `Scalar` was detected on this CPU (every level
        // that reaches a kernel went through `SimdLevel::at_most`).
        SimdLevel::Avx512 => unsafe { bias_add_avx512(y, b) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        SimdLevel::Avx2 => unsafe { bias_add_avx2(y, b) },
        _ => bias_add_scalar(y, b),
    }
}

/// [`bias_add`] in portable code, the body of every level's build.
#[inline(always)]
fn bias_add_scalar(y: &mut [f32], b: &[f32]) {
    for row in y.chunks_exact_mut(b.len()) {
        for (v, bi) in row.iter_mut().zip(b) {
            *v += bi;
        }
    }
}

compiled_for_simd!(bias_add_scalar => bias_add_avx2, bias_add_avx512(y: &mut [f32], b: &[f32]));

/// The particle update: `q ← max(q + c, 0)`, `h_out ← q + h_prev`.
pub(crate) fn residual_relu(simd: SimdLevel, q: &mut [f32], c: &[f32], h_prev: &[f32], h_out: &mut [f32]) {
    match simd {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: a level above `Scalar` was detected on this CPU (every level
        // that reaches a kernel went through `SimdLevel::at_most`).
        SimdLevel::Avx512 => unsafe { residual_relu_avx512(q, c, h_prev, h_out) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        SimdLevel::Avx2 => unsafe { residual_relu_avx2(q, c, h_prev, h_out) },
        _ => residual_relu_scalar(q, c, h_prev, h_out),
    }
}

/// [`residual_relu`] in portable code, the body of every level's build.
#[inline(always)]
fn residual_relu_scalar(q: &mut [f32], c: &[f32], h_prev: &[f32], h_out: &mut [f32]) {
    for (((qv, cv), hp), ho) in q.iter_mut().zip(c).zip(h_prev).zip(h_out.iter_mut()) {
        let v = (*qv + cv).max(0.0);
        *qv = v;
        *ho = v + hp;
    }
}

compiled_for_simd!(residual_relu_scalar => residual_relu_avx2, residual_relu_avx512(q: &mut [f32], c: &[f32], h_prev: &[f32], h_out: &mut [f32]));

/// The graph builder's distance test of one receiver at `p` against the
/// points `(xs[j], ys[j], zs[j])`, `j = 0..d2.len()`: writes
/// `d2[j] = ((p_x − x_j)² + (p_y − y_j)²) + (p_z − z_j)²` (each square one
/// rounded product, summed left to right: the bits of the scalar
/// `Σ_d (p_d − q_d)²` the spatial hash computes), then writes the `j` with
/// `d2[j] < r2`, ascending, to the front of `near` (at least `d2.len()`
/// long) and returns how many there are.
pub(crate) fn within_radius(
    simd: SimdLevel,
    p: [f32; 3],
    (xs, ys, zs): (&[f32], &[f32], &[f32]),
    r2: f32,
    d2: &mut [f32],
    near: &mut [u32],
) -> usize {
    match simd {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: a level above `Scalar` was detected on this CPU (every level
        // that reaches a kernel went through `SimdLevel::at_most`).
        SimdLevel::Avx512 => unsafe { within_radius_avx512(p, xs, ys, zs, r2, d2, near) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        SimdLevel::Avx2 => unsafe { within_radius_avx2(p, xs, ys, zs, r2, d2, near) },
        _ => within_radius_scalar(p, xs, ys, zs, r2, d2, near),
    }
}

/// [`within_radius`] in portable code, the body of every level's build: the
/// distances in one branch-free loop (which the compiler vectorises), then a
/// branch-free compaction of the indices within the radius.
#[inline(always)]
fn within_radius_scalar(
    p: [f32; 3],
    xs: &[f32],
    ys: &[f32],
    zs: &[f32],
    r2: f32,
    d2: &mut [f32],
    near: &mut [u32],
) -> usize {
    for (((d, &x), &y), &z) in d2.iter_mut().zip(xs).zip(ys).zip(zs) {
        let (dx, dy, dz) = (p[0] - x, p[1] - y, p[2] - z);
        *d = dx * dx + dy * dy + dz * dz;
    }
    let mut count = 0;
    for (j, &d) in d2.iter().enumerate() {
        // `count ≤ j < near.len()` whenever `near` is long enough.
        if let Some(slot) = near.get_mut(count) {
            *slot = j as u32;
        }
        count += usize::from(d < r2);
    }
    count.min(near.len())
}

compiled_for_simd!(within_radius_scalar => within_radius_avx2, within_radius_avx512(p: [f32; 3], xs: &[f32], ys: &[f32], zs: &[f32], r2: f32, d2: &mut [f32], near: &mut [u32]) -> usize);

/// For the receivers `j = 0..out.len()/h` of a range of nodes:
/// `out_j = Σ_{e ∈ recv_start[j]..recv_start[j+1]} max(a_e + R_j + S_{send e}, 0)`,
/// storing each message in `r` when `r` is non-empty. Edge `e` (a value of
/// `recv_start`) is entry `e − edge_base` of `senders`, `a_rel` and `r`;
/// sender `s` is row `s − node_base` of `proj_s`; `proj_r` has one row per
/// receiver. (A whole batch: `edge_base = node_base = 0`; one chunk of
/// whole scenes: its own slices, based at its first edge and node.)
#[allow(clippy::too_many_arguments)] // One kernel, its inputs and outputs as slices.
pub(crate) fn edge_messages(
    simd: SimdLevel,
    recv_start: &[u32],
    edge_base: usize,
    senders: &[u32],
    node_base: usize,
    a_rel: &[f32],
    proj_r: &[f32],
    proj_s: &[f32],
    h: usize,
    out: &mut [f32],
    r: &mut [f32],
) {
    match simd {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: a level above `Scalar` was detected on this CPU (every level
        // that reaches a kernel went through `SimdLevel::at_most`).
        SimdLevel::Avx512 => unsafe {
            edge_messages_avx512(recv_start, edge_base, senders, node_base, a_rel, proj_r, proj_s, h, out, r)
        },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        SimdLevel::Avx2 => unsafe {
            edge_messages_avx2(recv_start, edge_base, senders, node_base, a_rel, proj_r, proj_s, h, out, r)
        },
        _ => edge_messages_scalar(recv_start, edge_base, senders, node_base, a_rel, proj_r, proj_s, h, out, r),
    }
}

/// [`edge_messages`] in portable code, the body of every level's build.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // One kernel, its inputs and outputs as slices.
fn edge_messages_scalar(
    recv_start: &[u32],
    edge_base: usize,
    senders: &[u32],
    node_base: usize,
    a_rel: &[f32],
    proj_r: &[f32],
    proj_s: &[f32],
    h: usize,
    out: &mut [f32],
    r: &mut [f32],
) {
    let store = !r.is_empty();
    if !store && h.is_multiple_of(MESSAGE_BLOCK) {
        edge_messages_blocked(recv_start, edge_base, senders, node_base, a_rel, proj_r, proj_s, h, out);
        return;
    }
    for (j, acc) in out.chunks_exact_mut(h).enumerate() {
        acc.fill(0.0);
        let (e0, e1) = (recv_start[j] as usize - edge_base, recv_start[j + 1] as usize - edge_base);
        let ri = &proj_r[j * h..(j + 1) * h];
        for e in e0..e1 {
            let s = senders[e] as usize - node_base;
            let sj = &proj_s[s * h..(s + 1) * h];
            let ae = &a_rel[e * h..(e + 1) * h];
            if store {
                let re = &mut r[e * h..(e + 1) * h];
                for k in 0..h {
                    let v = (ae[k] + ri[k] + sj[k]).max(0.0);
                    re[k] = v;
                    acc[k] += v;
                }
            } else {
                for k in 0..h {
                    acc[k] += (ae[k] + ri[k] + sj[k]).max(0.0);
                }
            }
        }
    }
}

compiled_for_simd!(edge_messages_scalar => edge_messages_avx2, edge_messages_avx512(recv_start: &[u32], edge_base: usize, senders: &[u32], node_base: usize, a_rel: &[f32], proj_r: &[f32], proj_s: &[f32], h: usize, out: &mut [f32], r: &mut [f32]));

/// How many edges ahead [`edge_messages_blocked`] prefetches `a_rel` (read
/// once per round, it streams from the last-level cache or memory).
const PREFETCH_EDGES: usize = 6;

/// A hint to fetch the 64 floats from `p` into the cache (a no-op elsewhere
/// than x86-64; never faults, whatever the address).
#[inline(always)]
fn prefetch(p: *const f32) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        for line in 0..4 {
            // SAFETY: prefetching is a hint that never faults, whatever the address.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(16 * line).cast::<i8>()) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

/// The hidden-width block of [`edge_messages_blocked`]: 64 floats, four
/// AVX-512 (eight AVX2) registers of running sums.
const MESSAGE_BLOCK: usize = 64;

/// [`edge_messages`] without stored messages for `h` a multiple of
/// [`MESSAGE_BLOCK`]: each receiver's sums over its edges are kept in a
/// fixed-size block (registers) instead of being re-read and re-written in
/// `out` per edge. Every entry gets the same additions in the same edge order,
/// so the result is bit-identical to the plain loop.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // One kernel, its inputs and outputs as slices.
fn edge_messages_blocked(
    recv_start: &[u32],
    edge_base: usize,
    senders: &[u32],
    node_base: usize,
    a_rel: &[f32],
    proj_r: &[f32],
    proj_s: &[f32],
    h: usize,
    out: &mut [f32],
) {
    const B: usize = MESSAGE_BLOCK;
    for (j, out_row) in out.chunks_exact_mut(h).enumerate() {
        let (e0, e1) = (recv_start[j] as usize - edge_base, recv_start[j + 1] as usize - edge_base);
        let ri = &proj_r[j * h..(j + 1) * h];
        for (k0, (out_block, r_block)) in
            out_row.as_chunks_mut::<B>().0.iter_mut().zip(ri.as_chunks::<B>().0).enumerate()
        {
            let k0 = k0 * B;
            let mut acc = [0.0f32; B];
            for e in e0..e1 {
                prefetch(a_rel.as_ptr().wrapping_add((e + PREFETCH_EDGES) * h + k0));
                let s = senders[e] as usize - node_base;
                let (Some(sj), Some(ae)) =
                    (proj_s[s * h + k0..].first_chunk::<B>(), a_rel[e * h + k0..].first_chunk::<B>())
                else {
                    continue;
                };
                for k in 0..B {
                    acc[k] += (ae[k] + r_block[k] + sj[k]).max(0.0);
                }
            }
            *out_block = acc;
        }
    }
}

/// The hidden width of the fused inference edge pipeline.
pub(crate) const FUSED_WIDTH: usize = 64;
/// Edges the fused pipeline carries through all its layers together.
const FUSED_ROWS: usize = 4;

/// One dense layer of the fused pipeline, `y = x Wᵀ (+ b, ReLU)`, with `W`
/// given transposed (`wt`: `in_dim × 64`, row-major).
#[derive(Clone, Copy)]
pub(crate) struct DenseT<'a> {
    /// `Wᵀ`, row-major `in_dim × 64`.
    pub wt: &'a [f32],
    /// The bias (64), followed by a ReLU; empty for a plain product.
    pub bias: &'a [f32],
    /// The input width.
    pub in_dim: usize,
}

/// Whether [`edge_pipeline_fused`] is worth running at `simd` in place of
/// faer's products: it needs hardware FMA to give faer's results fast
/// (faer's f32 products are in-order fused multiply-add chains), which every
/// level above [`SimdLevel::Scalar`] has.
pub(crate) fn fused_available(simd: SimdLevel) -> bool {
    simd >= SimdLevel::Avx2
}

/// The inference edge pipeline for hidden width 64: every row of `x` (row
/// width `layers[0].in_dim`) through all `layers` in turn, kept in registers
/// and a small stack buffer, written to `out` (`rows × 64`). Each output is
/// `Σ_k x_k w_k` as one in-order FMA chain from zero, then `+ b` and the ReLU:
/// the same operations as faer's gemm followed by `bias_relu`, so the results
/// are bit-identical (checked in the tests). AVX-512 and AVX2+FMA run 6
/// rows at a time with explicit intrinsics, [`SimdLevel::Scalar`]
/// [`edge_pipeline_rows`].
pub(crate) fn edge_pipeline_fused(simd: SimdLevel, x: &[f32], layers: &[DenseT<'_>], out: &mut [f32]) {
    match simd {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: a level above `Scalar` was detected on this CPU (every level
        // that reaches a kernel went through `SimdLevel::at_most`).
        SimdLevel::Avx512 => unsafe { edge_pipeline_avx512(x, layers, out) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        SimdLevel::Avx2 => unsafe { edge_pipeline_avx2(x, layers, out) },
        _ => edge_pipeline_rows(x, layers, out),
    }
}

/// [`edge_pipeline_fused`] with `AVX2_ROWS` rows at a time, the products by
/// [`dense_rows_avx2`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn edge_pipeline_avx2(x: &[f32], layers: &[DenseT<'_>], out: &mut [f32]) {
    in_row_blocks::<AVX2_ROWS>(
        x,
        layers,
        out,
        |x, l, acc| dense_rows_avx2(x, l, acc),
        |x, l, acc| dense_rows_avx2(x, l, acc),
    );
}

/// Rows the AVX2 pipeline carries together: for each 16-column block of the
/// output, 6 × 2 accumulator registers, 2 of weights and 1 broadcast, 15 of
/// the 16 `ymm` registers, so each weight load serves 6 FMAs (the 6 × 16
/// micro-kernel shape of BLIS's Haswell kernels).
const AVX2_ROWS: usize = 6;

/// `acc[r] = Σ_k x[r][k] · Wᵀ[k]` with AVX2+FMA intrinsics, one 16-column
/// block at a time: the same in-order FMA chain per entry as [`dense_rows`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn dense_rows_avx2<const R: usize>(x: &[f32], l: &DenseT<'_>, out: &mut [[f32; FUSED_WIDTH]; R]) {
    use std::arch::x86_64::{
        __m256, _mm256_fmadd_ps, _mm256_loadu_ps, _mm256_set1_ps, _mm256_setzero_ps, _mm256_storeu_ps,
    };
    const BLOCK: usize = 16;
    let n = l.in_dim;
    let x = &x[..R * n];
    let wt = l.wt.as_chunks::<FUSED_WIDTH>().0;
    for c0 in (0..FUSED_WIDTH).step_by(BLOCK) {
        let mut acc: [[__m256; 2]; R] = [[_mm256_setzero_ps(); 2]; R];
        for (k, w) in wt.iter().enumerate().take(n) {
            // SAFETY: `w` holds 64 floats and `c0 + 16 ≤ 64`: two 8-float vectors.
            let wv: [__m256; 2] = std::array::from_fn(|q| unsafe { _mm256_loadu_ps(w.as_ptr().add(c0 + 8 * q)) });
            for (r, acc_r) in acc.iter_mut().enumerate() {
                let xv = _mm256_set1_ps(x[r * n + k]);
                for (a, wq) in acc_r.iter_mut().zip(&wv) {
                    *a = _mm256_fmadd_ps(xv, *wq, *a);
                }
            }
        }
        for (o, a) in out.iter_mut().zip(&acc) {
            for (q, v) in a.iter().enumerate() {
                // SAFETY: `o` holds 64 floats and `c0 + 16 ≤ 64`: two 8-float vectors.
                unsafe { _mm256_storeu_ps(o.as_mut_ptr().add(c0 + 8 * q), *v) };
            }
        }
    }
}

/// [`edge_pipeline_fused`] with `AVX512_ROWS` rows at a time, the products by
/// [`dense_rows_avx512`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn edge_pipeline_avx512(x: &[f32], layers: &[DenseT<'_>], out: &mut [f32]) {
    in_row_blocks::<AVX512_ROWS>(
        x,
        layers,
        out,
        |x, l, acc| dense_rows_avx512(x, l, acc),
        |x, l, acc| dense_rows_avx512(x, l, acc),
    );
}

/// Rows the AVX-512 pipeline carries together: 6 × 4 accumulator registers
/// and 4 of weights, so each weight load serves 6 FMAs.
const AVX512_ROWS: usize = 6;

/// `acc[r] = Σ_k x[r][k] · Wᵀ[k]` with AVX-512 intrinsics: the same in-order
/// FMA chain per entry as [`dense_rows`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[inline]
fn dense_rows_avx512<const R: usize>(x: &[f32], l: &DenseT<'_>, out: &mut [[f32; FUSED_WIDTH]; R]) {
    use std::arch::x86_64::{
        __m512, _mm512_fmadd_ps, _mm512_loadu_ps, _mm512_set1_ps, _mm512_setzero_ps, _mm512_storeu_ps,
    };
    let n = l.in_dim;
    let mut acc: [[__m512; 4]; R] = [[_mm512_setzero_ps(); 4]; R];
    let x = &x[..R * n];
    for (k, w) in l.wt.as_chunks::<FUSED_WIDTH>().0.iter().enumerate().take(n) {
        // SAFETY: `w` holds 64 floats, read as four 16-float vectors.
        let wv: [__m512; 4] = std::array::from_fn(|q| unsafe { _mm512_loadu_ps(w.as_ptr().add(16 * q)) });
        for (r, acc_r) in acc.iter_mut().enumerate() {
            let xv = _mm512_set1_ps(x[r * n + k]);
            for (a, wq) in acc_r.iter_mut().zip(&wv) {
                *a = _mm512_fmadd_ps(xv, *wq, *a);
            }
        }
    }
    for (o, a) in out.iter_mut().zip(&acc) {
        for (q, v) in a.iter().enumerate() {
            // SAFETY: `o` holds 64 floats, written as four 16-float vectors.
            unsafe { _mm512_storeu_ps(o.as_mut_ptr().add(16 * q), *v) };
        }
    }
}

/// [`edge_pipeline_fused`] in portable code, 4 rows at a time.
fn edge_pipeline_rows(x: &[f32], layers: &[DenseT<'_>], out: &mut [f32]) {
    in_row_blocks::<FUSED_ROWS>(x, layers, out, dense_rows::<FUSED_ROWS>, dense_rows::<1>);
}

/// The driver of every build of [`edge_pipeline_fused`]: the rows of `x`
/// through [`fused_rows`] `R` at a time with the products by `block`, the
/// last `rows mod R` one at a time by `row`. Inlined into its caller, so it
/// and the two closures compile with the caller's instruction set.
#[inline(always)]
fn in_row_blocks<const R: usize>(
    x: &[f32],
    layers: &[DenseT<'_>],
    out: &mut [f32],
    block: impl Fn(&[f32], &DenseT<'_>, &mut [[f32; FUSED_WIDTH]; R]),
    row: impl Fn(&[f32], &DenseT<'_>, &mut [[f32; FUSED_WIDTH]; 1]),
) {
    const H: usize = FUSED_WIDTH;
    let Some(in0) = layers.first().map(|l| l.in_dim) else { return };
    let rows = out.len() / H;
    let mut bufs = Rows([[[0.0f32; H]; R]; 3]);
    let mut one = Rows([[[0.0f32; H]; 1]; 3]);
    let mut r0 = 0;
    while r0 < rows {
        if r0 + R <= rows {
            fused_rows(&x[r0 * in0..(r0 + R) * in0], layers, &mut bufs.0, &mut out[r0 * H..(r0 + R) * H], &block);
            r0 += R;
        } else {
            fused_rows(&x[r0 * in0..(r0 + 1) * in0], layers, &mut one.0, &mut out[r0 * H..(r0 + 1) * H], &row);
            r0 += 1;
        }
    }
}

/// Intermediate rows of the fused pipeline, on whole cache lines.
#[repr(align(64))]
struct Rows<const R: usize>([[[f32; FUSED_WIDTH]; R]; 3]);

/// `R` rows through every layer of the fused pipeline, the products by
/// `dense` into `acc` (the first `R` rows of `bufs[2]`), the layers' outputs
/// alternately in `bufs[0]` and `bufs[1]`, the last in `out`.
#[inline(always)]
fn fused_rows<const R: usize>(
    x: &[f32],
    layers: &[DenseT<'_>],
    bufs: &mut [[[f32; FUSED_WIDTH]; R]; 3],
    out: &mut [f32],
    dense: impl Fn(&[f32], &DenseT<'_>, &mut [[f32; FUSED_WIDTH]; R]),
) {
    let last = layers.len() - 1;
    let [ping, pong, acc] = bufs;
    for (i, l) in layers.iter().enumerate() {
        let (src, dst) = if i % 2 == 0 { (&*pong, &mut *ping) } else { (&*ping, &mut *pong) };
        let input: &[f32] = if i == 0 { x } else { src.as_flattened() };
        dense(input, l, acc);
        let dst: &mut [f32] = if i == last { &mut *out } else { dst.as_flattened_mut() };
        if l.bias.len() == FUSED_WIDTH {
            for (d, row) in dst.chunks_exact_mut(FUSED_WIDTH).zip(acc.iter()) {
                for ((d, v), bi) in d.iter_mut().zip(row).zip(l.bias) {
                    *d = (*v + bi).max(0.0);
                }
            }
        } else {
            for (d, row) in dst.chunks_exact_mut(FUSED_WIDTH).zip(acc.iter()) {
                d.copy_from_slice(row);
            }
        }
    }
}

/// `acc[r] = Σ_k x[r][k] · Wᵀ[k]` for `R` rows of width `l.in_dim`, each
/// entry one FMA chain over `k = 0, 1, …` from zero.
#[inline(always)]
fn dense_rows<const R: usize>(x: &[f32], l: &DenseT<'_>, acc: &mut [[f32; FUSED_WIDTH]; R]) {
    for row in acc.iter_mut() {
        row.fill(0.0);
    }
    let n = l.in_dim;
    for (k, w) in l.wt.as_chunks::<FUSED_WIDTH>().0.iter().enumerate().take(n) {
        for (r, acc_r) in acc.iter_mut().enumerate() {
            let xv = x[r * n + k];
            for (a, wj) in acc_r.iter_mut().zip(w) {
                *a = xv.mul_add(*wj, *a);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every level, clamped to what this CPU runs (so the test runs anywhere;
    /// the levels above the CPU's repeat its best one).
    const LEVELS: [SimdLevel; 3] = [SimdLevel::Scalar, SimdLevel::Avx2, SimdLevel::Avx512];

    fn bits(v: &[f32]) -> Vec<u32> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// The element-wise kernels at every level against their scalar
    /// fallback, bit for bit (the same operations compiled for more
    /// instructions; Rust never contracts them into FMAs), on lengths with
    /// partial vectors and on negative inputs that the ReLUs clip.
    #[test]
    fn elementwise_kernels_match_scalar_at_every_level() {
        let mut seed = 11u64;
        let mut rnd = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 40) as f32 / (1u64 << 24) as f32) - 0.5
        };
        for width in [1usize, 7, 16, 64, 67] {
            let rows = 13;
            let y: Vec<f32> = (0..rows * width).map(|_| rnd()).collect();
            let b: Vec<f32> = (0..width).map(|_| rnd()).collect();
            let c: Vec<f32> = (0..rows * width).map(|_| rnd()).collect();
            let hp: Vec<f32> = (0..rows * width).map(|_| rnd()).collect();
            let (mut relu_want, mut add_want, mut q_want, mut h_want) =
                (y.clone(), y.clone(), y.clone(), vec![f32::NAN; rows * width]);
            bias_relu_scalar(&mut relu_want, &b);
            bias_add_scalar(&mut add_want, &b);
            residual_relu_scalar(&mut q_want, &c, &hp, &mut h_want);
            assert!(relu_want.contains(&0.0) && relu_want.iter().any(|&v| v > 0.0));
            for level in LEVELS.map(SimdLevel::at_most) {
                let (mut relu, mut add, mut q, mut h_out) =
                    (y.clone(), y.clone(), y.clone(), vec![f32::NAN; rows * width]);
                bias_relu(level, &mut relu, &b);
                bias_add(level, &mut add, &b);
                residual_relu(level, &mut q, &c, &hp, &mut h_out);
                assert_eq!(bits(&relu), bits(&relu_want), "bias_relu {level:?} width {width}");
                assert_eq!(bits(&add), bits(&add_want), "bias_add {level:?} width {width}");
                assert_eq!(bits(&q), bits(&q_want), "residual_relu q {level:?} width {width}");
                assert_eq!(bits(&h_out), bits(&h_want), "residual_relu h {level:?} width {width}");
            }
        }
    }

    /// The graph builder's distance kernel at every level against its scalar
    /// fallback and against the spatial hash's `Σ_d (p_d − q_d)²`, bit for
    /// bit, with the indices within the radius in order, on lengths with
    /// partial vectors and points exactly at the radius.
    #[test]
    fn within_radius_matches_scalar_at_every_level() {
        let mut seed = 3u64;
        let mut rnd = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 40) as f32 / (1u64 << 24) as f32) - 0.5
        };
        let r2 = 0.0625f32;
        for n in [0usize, 1, 5, 16, 17, 33, 130] {
            let xyz: [Vec<f32>; 3] = std::array::from_fn(|_| (0..n).map(|_| rnd()).collect());
            let mut xyz = xyz;
            let p = [0.125f32, -0.0625, 0.0];
            if n > 3 {
                // Exactly 0.25 from p: d² = r2, not within.
                (xyz[0][3], xyz[1][3], xyz[2][3]) = (p[0] + 0.25, p[1], p[2]);
            }
            let want_d2: Vec<f32> = (0..n)
                .map(|j| [xyz[0][j], xyz[1][j], xyz[2][j]].iter().zip(&p).map(|(q, c)| (c - q).powi(2)).sum::<f32>())
                .collect();
            let want_near: Vec<u32> = (0..n as u32).filter(|&j| want_d2[j as usize] < r2).collect();
            assert!(n < 17 || (!want_near.is_empty() && want_near.len() < n), "{n}: {} near", want_near.len());
            for level in LEVELS.map(SimdLevel::at_most) {
                let (mut d2, mut near) = (vec![f32::NAN; n], vec![u32::MAX; n]);
                let count = within_radius(level, p, (&xyz[0], &xyz[1], &xyz[2]), r2, &mut d2, &mut near);
                assert_eq!(bits(&d2), bits(&want_d2), "d² {level:?}, {n} points");
                assert_eq!(&near[..count], &want_near[..], "near {level:?}, {n} points");
            }
        }
    }

    /// The blocked no-store path against the plain per-edge loop (the store
    /// path), bit for bit, for widths with and without whole blocks, at every
    /// level.
    #[test]
    fn blocked_edge_messages_match_plain_loop() {
        for level in LEVELS.map(SimdLevel::at_most) {
            blocked_edge_messages_match_plain_loop_at(level);
        }
    }

    fn blocked_edge_messages_match_plain_loop_at(level: SimdLevel) {
        let mut seed = 7u64;
        let mut rnd = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 40) as f32 / (1u64 << 24) as f32) - 0.5
        };
        for &h in &[64usize, 128, 16, 40] {
            let n = 37;
            // Receiver i has i % 5 edges (some none), senders spread over all nodes.
            let mut recv_start = vec![0u32];
            let mut senders = Vec::new();
            for i in 0..n {
                for k in 0..i % 5 {
                    senders.push(((i * 7 + k * 11) % n) as u32);
                }
                recv_start.push(senders.len() as u32);
            }
            let e = senders.len();
            let a_rel: Vec<f32> = (0..e * h).map(|_| rnd()).collect();
            let proj_r: Vec<f32> = (0..n * h).map(|_| rnd()).collect();
            let proj_s: Vec<f32> = (0..n * h).map(|_| rnd()).collect();
            let mut plain = vec![f32::NAN; n * h];
            let mut r = vec![0.0; e * h];
            edge_messages(level, &recv_start, 0, &senders, 0, &a_rel, &proj_r, &proj_s, h, &mut plain, &mut r);
            // The whole range at once and a sub-range starting at receiver 5.
            let mut fast = vec![f32::NAN; n * h];
            edge_messages(level, &recv_start, 0, &senders, 0, &a_rel, &proj_r, &proj_s, h, &mut fast, &mut []);
            let mut part = vec![f32::NAN; (n - 5) * h];
            edge_messages(
                level,
                &recv_start[5..],
                0,
                &senders,
                0,
                &a_rel,
                &proj_r[5 * h..],
                &proj_s,
                h,
                &mut part,
                &mut [],
            );
            assert_eq!(bits(&fast), bits(&plain), "h {h} {level:?}");
            assert_eq!(bits(&part), bits(&plain[5 * h..]), "h {h} {level:?}");
            // Local slices based at edge `e5` and node 3 (every sender ≥ 3
            // after shifting them up: the shifted graph's messages are the same).
            let shifted: Vec<u32> = senders.iter().map(|&s| s + 3).collect();
            let e5 = recv_start[5] as usize;
            let mut local = vec![f32::NAN; (n - 5) * h];
            let mut r_local = vec![0.0; (e - e5) * h];
            edge_messages(
                level,
                &recv_start[5..],
                e5,
                &shifted[e5..],
                3,
                &a_rel[e5 * h..],
                &proj_r[5 * h..],
                &proj_s,
                h,
                &mut local,
                &mut [],
            );
            assert_eq!(bits(&local), bits(&plain[5 * h..]), "h {h} {level:?}");
            edge_messages(
                level,
                &recv_start[5..],
                e5,
                &shifted[e5..],
                3,
                &a_rel[e5 * h..],
                &proj_r[5 * h..],
                &proj_s,
                h,
                &mut local,
                &mut r_local,
            );
            assert_eq!(bits(&local), bits(&plain[5 * h..]), "h {h} {level:?}");
            assert_eq!(bits(&r_local), bits(&r[e5 * h..]), "h {h} {level:?}");
            // An independent slow loop.
            let mut slow = vec![0.0; n * h];
            for i in 0..n {
                for e in recv_start[i] as usize..recv_start[i + 1] as usize {
                    let s = senders[e] as usize;
                    for k in 0..h {
                        slow[i * h + k] += (a_rel[e * h + k] + proj_r[i * h + k] + proj_s[s * h + k]).max(0.0);
                    }
                }
            }
            assert_eq!(bits(&slow), bits(&plain), "h {h} {level:?}");
        }
    }

    /// The fused edge pipeline against in-order FMA chains (faer's order,
    /// see `layers.rs`) plus bias and ReLU, bit for bit, with a row count
    /// that leaves a partial block.
    #[test]
    fn fused_edge_pipeline_matches_fma_chains() {
        const H: usize = FUSED_WIDTH;
        let mut seed = 3u64;
        let mut rnd = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 40) as f32 / (1u64 << 24) as f32) - 0.5
        };
        let (rows, in0) = (23usize, 8usize);
        let x: Vec<f32> = (0..rows * in0).map(|_| rnd()).collect();
        // Three layers: 8 → 64 (bias, ReLU), 64 → 64 (bias, ReLU), 64 → 64 (plain).
        let dims = [in0, H, H];
        let wts: Vec<Vec<f32>> = dims.iter().map(|&d| (0..d * H).map(|_| rnd()).collect()).collect();
        let biases: Vec<Vec<f32>> = (0..2).map(|_| (0..H).map(|_| rnd()).collect()).collect();
        let layers = [
            DenseT { wt: &wts[0], bias: &biases[0], in_dim: in0 },
            DenseT { wt: &wts[1], bias: &biases[1], in_dim: H },
            DenseT { wt: &wts[2], bias: &[], in_dim: H },
        ];
        let mut portable = vec![f32::NAN; rows * H];
        edge_pipeline_fused(SimdLevel::Scalar, &x, &layers, &mut portable);
        // Each explicit-SIMD kernel this CPU can run, not only the detected
        // one (an AVX-512 machine would otherwise never test AVX2's).
        for level in LEVELS.map(SimdLevel::at_most) {
            let mut got = vec![f32::NAN; rows * H];
            edge_pipeline_fused(level, &x, &layers, &mut got);
            assert_eq!(bits(&got), bits(&portable), "{level:?}");
        }
        let out = portable;
        for r in 0..rows {
            let mut v: Vec<f32> = x[r * in0..(r + 1) * in0].to_vec();
            for l in &layers {
                let mut y = vec![0.0f32; H];
                for (j, yj) in y.iter_mut().enumerate() {
                    let mut acc = 0.0f32;
                    for k in 0..l.in_dim {
                        acc = v[k].mul_add(l.wt[k * H + j], acc);
                    }
                    *yj = if l.bias.is_empty() { acc } else { (acc + l.bias[j]).max(0.0) };
                }
                v = y;
            }
            let got: Vec<u32> = out[r * H..(r + 1) * H].iter().map(|x| x.to_bits()).collect();
            let want: Vec<u32> = v.iter().map(|x| x.to_bits()).collect();
            assert_eq!(got, want, "row {r}");
        }
    }
}
