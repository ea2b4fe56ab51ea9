//! The geometry pass: `d` and `valid` for every query point (no descriptors).
//!
//! Per point and view this is a rigid transform, a projection, one (nearest)
//! or four (bilinear) depth reads and a few compares — see
//! [`super::reference`] for the equations. The AVX-512 kernel does 16 points
//! at a time (points de-interleaved with two permutes per coordinate, masked
//! gathers for the depth reads), the AVX2 kernel 8 (gathers for both), the
//! scalar fallback one. One explicit `match` on [`SimdLevel`] chooses.

use super::projection::{Consts, ViewKernel, term};
use crate::params::DepthInterp;
use crate::simd::SimdLevel;

/// `d` and `valid` for `points` into the output slices (same length).
pub(crate) fn geometry_chunk(
    simd: SimdLevel,
    kernels: &[ViewKernel],
    depths_rel: &[&[f32]],
    consts: &Consts,
    points: &[[f32; 3]],
    out_d: &mut [f32],
    out_valid: &mut [bool],
) {
    match simd {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the level was detected on this CPU.
        SimdLevel::Avx512 => unsafe { geometry_avx512(kernels, depths_rel, consts, points, out_d, out_valid) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        SimdLevel::Avx2 => unsafe { geometry_avx2(kernels, depths_rel, consts, points, out_d, out_valid) },
        _ => geometry_scalar(kernels, depths_rel, consts, points, out_d, out_valid),
    }
}

pub(crate) fn geometry_scalar(
    kernels: &[ViewKernel],
    depths_rel: &[&[f32]],
    consts: &Consts,
    points: &[[f32; 3]],
    out_d: &mut [f32],
    out_valid: &mut [bool],
) {
    for ((x, d), valid) in points.iter().zip(out_d.iter_mut()).zip(out_valid.iter_mut()) {
        let mut d_sum = 0.0f32;
        let mut v_sum = 0.0f32;
        for (kernel, depth) in kernels.iter().zip(depths_rel) {
            let t = term(kernel, depth, consts, *x);
            if t.visible {
                d_sum += t.d.clamp(-t.mu, t.mu);
                v_sum += 1.0;
            }
        }
        *valid = v_sum > 0.0;
        *d = if *valid { d_sum / (consts.delta + v_sum) } else { consts.mu };
    }
}

/// Eight points `x₀ y₀ z₀ x₁ … z₇` (24 f32 from `p`) as three registers of
/// x, y and z: three loads and in-register permutes and blends, in place of
/// three strided gathers (which cost several times as much on AVX2 parts).
///
/// # Safety
/// AVX2 must be available and `p` valid for 24 f32 reads.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,f16c")]
unsafe fn deinterleave_xyz(
    p: *const f32,
) -> (std::arch::x86_64::__m256, std::arch::x86_64::__m256, std::arch::x86_64::__m256) {
    use std::arch::x86_64::*;
    // SAFETY: the caller guarantees 24 readable f32.
    let (m0, m1, m2) = unsafe { (_mm256_loadu_ps(p), _mm256_loadu_ps(p.add(8)), _mm256_loadu_ps(p.add(16))) };
    // Element 3i + c of the 24 sits in register (3i + c) / 8, lane (3i + c) % 8.
    macro_rules! pick {
        ($m:expr, [$($l:expr),*]) => {
            _mm256_permutevar8x32_ps($m, _mm256_setr_epi32($($l),*))
        };
    }
    let x = _mm256_blend_ps::<0b1100_0000>(
        _mm256_blend_ps::<0b0011_1000>(pick!(m0, [0, 3, 6, 0, 0, 0, 0, 0]), pick!(m1, [0, 0, 0, 1, 4, 7, 0, 0])),
        pick!(m2, [0, 0, 0, 0, 0, 0, 2, 5]),
    );
    let y = _mm256_blend_ps::<0b1110_0000>(
        _mm256_blend_ps::<0b0001_1000>(pick!(m0, [1, 4, 7, 0, 0, 0, 0, 0]), pick!(m1, [0, 0, 0, 2, 5, 0, 0, 0])),
        pick!(m2, [0, 0, 0, 0, 0, 0, 3, 6]),
    );
    let z = _mm256_blend_ps::<0b1110_0000>(
        _mm256_blend_ps::<0b0001_1100>(pick!(m0, [2, 5, 0, 0, 0, 0, 0, 0]), pick!(m1, [0, 0, 0, 3, 6, 0, 0, 0])),
        pick!(m2, [0, 0, 0, 0, 0, 1, 4, 7]),
    );
    (x, y, z)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn geometry_avx2(
    kernels: &[ViewKernel],
    depths_rel: &[&[f32]],
    consts: &Consts,
    points: &[[f32; 3]],
    out_d: &mut [f32],
    out_valid: &mut [bool],
) {
    use std::arch::x86_64::*;
    let n = points.len().min(out_d.len()).min(out_valid.len());
    let full = n / 8 * 8;
    if full < n {
        // The tail goes through the same 8-lane body, padded, so a point's
        // result does not depend on its position in the batch.
        let mut p = [points[full]; 8];
        p[..n - full].copy_from_slice(&points[full..n]);
        let (mut d, mut v) = ([0.0f32; 8], [false; 8]);
        // SAFETY: same CPU features as this function; 8 points in the buffers.
        unsafe { geometry_avx2(kernels, depths_rel, consts, &p, &mut d, &mut v) };
        out_d[full..n].copy_from_slice(&d[..n - full]);
        out_valid[full..n].copy_from_slice(&v[..n - full]);
    }
    let zero = _mm256_setzero_ps();
    let one = _mm256_set1_ps(1.0);
    let half = _mm256_set1_ps(0.5);
    let mu = _mm256_set1_ps(consts.mu);
    let (mu_0, mu_2) = (_mm256_set1_ps(consts.mu_0), _mm256_set1_ps(consts.mu_2));
    let min_z = _mm256_set1_ps(1e-4);
    let delta = _mm256_set1_ps(consts.delta);
    let bilinear = consts.interp == DepthInterp::Bilinear;
    let mut base = 0;
    while base < full {
        // SAFETY: points[base..base + 8] is in bounds: 24 contiguous f32 from its start.
        let (x, y, z) = unsafe { deinterleave_xyz(points.as_ptr().add(base) as *const f32) };
        let mut d_sum = zero;
        let mut v_sum = zero;
        for (k, depth) in kernels.iter().zip(depths_rel) {
            let r = &k.rot;
            let xc = _mm256_fmadd_ps(
                _mm256_set1_ps(r[0]),
                x,
                _mm256_fmadd_ps(
                    _mm256_set1_ps(r[1]),
                    y,
                    _mm256_fmadd_ps(_mm256_set1_ps(r[2]), z, _mm256_set1_ps(k.trans[0])),
                ),
            );
            let yc = _mm256_fmadd_ps(
                _mm256_set1_ps(r[3]),
                x,
                _mm256_fmadd_ps(
                    _mm256_set1_ps(r[4]),
                    y,
                    _mm256_fmadd_ps(_mm256_set1_ps(r[5]), z, _mm256_set1_ps(k.trans[1])),
                ),
            );
            let zc = _mm256_fmadd_ps(
                _mm256_set1_ps(r[6]),
                x,
                _mm256_fmadd_ps(
                    _mm256_set1_ps(r[7]),
                    y,
                    _mm256_fmadd_ps(_mm256_set1_ps(r[8]), z, _mm256_set1_ps(k.trans[2])),
                ),
            );
            let in_front = _mm256_cmp_ps::<_CMP_GT_OQ>(zc, min_z);
            let inv = _mm256_div_ps(one, zc);
            let u = _mm256_fmadd_ps(_mm256_set1_ps(k.fx), _mm256_mul_ps(xc, inv), _mm256_set1_ps(k.cx));
            let v = _mm256_fmadd_ps(_mm256_set1_ps(k.fy), _mm256_mul_ps(yc, inv), _mm256_set1_ps(k.cy));
            let wm1 = _mm256_set1_ps((k.width - 1) as f32);
            let hm1 = _mm256_set1_ps((k.height - 1) as f32);
            let width = _mm256_set1_epi32(k.width as i32);
            let dp = depth.as_ptr();
            let (reading, dep) = if !bilinear {
                let pu = _mm256_floor_ps(_mm256_add_ps(u, half));
                let pv = _mm256_floor_ps(_mm256_add_ps(v, half));
                let inside = _mm256_and_ps(
                    _mm256_and_ps(
                        in_front,
                        _mm256_and_ps(_mm256_cmp_ps::<_CMP_GE_OQ>(pu, zero), _mm256_cmp_ps::<_CMP_LE_OQ>(pu, wm1)),
                    ),
                    _mm256_and_ps(_mm256_cmp_ps::<_CMP_GE_OQ>(pv, zero), _mm256_cmp_ps::<_CMP_LE_OQ>(pv, hm1)),
                );
                let iu = _mm256_cvttps_epi32(_mm256_and_ps(pu, inside));
                let iv = _mm256_cvttps_epi32(_mm256_and_ps(pv, inside));
                let idx = _mm256_add_epi32(_mm256_mullo_epi32(iv, width), iu);
                // SAFETY: lanes outside `inside` are not read; the others index the depth image.
                let dep = unsafe { _mm256_mask_i32gather_ps::<4>(zero, dp, idx, inside) };
                (reading_ok(inside, dep), dep)
            } else {
                let inside = _mm256_and_ps(
                    _mm256_and_ps(
                        in_front,
                        _mm256_and_ps(_mm256_cmp_ps::<_CMP_GE_OQ>(u, zero), _mm256_cmp_ps::<_CMP_LE_OQ>(u, wm1)),
                    ),
                    _mm256_and_ps(_mm256_cmp_ps::<_CMP_GE_OQ>(v, zero), _mm256_cmp_ps::<_CMP_LE_OQ>(v, hm1)),
                );
                let u_in = _mm256_and_ps(u, inside);
                let v_in = _mm256_and_ps(v, inside);
                let wm2 = _mm256_set1_ps(k.width.saturating_sub(2) as f32);
                let hm2 = _mm256_set1_ps(k.height.saturating_sub(2) as f32);
                let u0 = _mm256_min_ps(_mm256_floor_ps(u_in), wm2);
                let v0 = _mm256_min_ps(_mm256_floor_ps(v_in), hm2);
                let a = _mm256_sub_ps(u_in, u0);
                let b = _mm256_sub_ps(v_in, v0);
                let iu0 = _mm256_cvttps_epi32(u0);
                let iv0 = _mm256_cvttps_epi32(v0);
                let du = _mm256_set1_epi32(i32::from(k.width > 1));
                let dv = _mm256_set1_epi32(if k.height > 1 { k.width as i32 } else { 0 });
                let i00 = _mm256_add_epi32(_mm256_mullo_epi32(iv0, width), iu0);
                let i01 = _mm256_add_epi32(i00, du);
                let i10 = _mm256_add_epi32(i00, dv);
                let i11 = _mm256_add_epi32(i10, du);
                // SAFETY: masked lanes are not read; the others index pixels of the image.
                let (d00, d01, d10, d11) = unsafe {
                    (
                        _mm256_mask_i32gather_ps::<4>(zero, dp, i00, inside),
                        _mm256_mask_i32gather_ps::<4>(zero, dp, i01, inside),
                        _mm256_mask_i32gather_ps::<4>(zero, dp, i10, inside),
                        _mm256_mask_i32gather_ps::<4>(zero, dp, i11, inside),
                    )
                };
                let ok = reading_ok(reading_ok(reading_ok(reading_ok(inside, d00), d01), d10), d11);
                // d00 + a·e01 + b·(e10 + a·(e11 − e10 − e01)), as the scalar path.
                let e01 = _mm256_sub_ps(d01, d00);
                let e10 = _mm256_sub_ps(d10, d00);
                let e11 = _mm256_sub_ps(d11, d00);
                let cross = _mm256_sub_ps(_mm256_sub_ps(e11, e10), e01);
                let dep = _mm256_add_ps(d00, _mm256_fmadd_ps(a, e01, _mm256_mul_ps(b, _mm256_fmadd_ps(a, cross, e10))));
                (ok, dep)
            };
            // d = (r' − t_z) − R₃·x (see projection.rs: depth relative to the world origin).
            let r_rel = _mm256_fmadd_ps(
                _mm256_set1_ps(r[6]),
                x,
                _mm256_fmadd_ps(_mm256_set1_ps(r[7]), y, _mm256_mul_ps(_mm256_set1_ps(r[8]), z)),
            );
            let di = _mm256_sub_ps(dep, r_rel);
            // μ_i = max(μ, mu_0 + mu_2·z²) (projection.rs: Consts::mu_at).
            let mu_i = _mm256_max_ps(_mm256_fmadd_ps(mu_2, _mm256_mul_ps(zc, zc), mu_0), mu);
            let neg_mu_i = _mm256_sub_ps(zero, mu_i);
            let vis = _mm256_and_ps(reading, _mm256_cmp_ps::<_CMP_GT_OQ>(di, neg_mu_i));
            let dcl = _mm256_min_ps(_mm256_max_ps(di, neg_mu_i), mu_i);
            d_sum = _mm256_add_ps(d_sum, _mm256_and_ps(vis, dcl));
            v_sum = _mm256_add_ps(v_sum, _mm256_and_ps(vis, one));
        }
        let valid = _mm256_cmp_ps::<_CMP_GT_OQ>(v_sum, zero);
        let d = _mm256_blendv_ps(mu, _mm256_div_ps(d_sum, _mm256_add_ps(delta, v_sum)), valid);
        // SAFETY: base + 8 <= n.
        unsafe { _mm256_storeu_ps(out_d.as_mut_ptr().add(base), d) };
        let bits = _mm256_movemask_ps(valid);
        for (lane, out) in out_valid[base..base + 8].iter_mut().enumerate() {
            *out = (bits >> lane) & 1 == 1;
        }
        base += 8;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn geometry_avx512(
    kernels: &[ViewKernel],
    depths_rel: &[&[f32]],
    consts: &Consts,
    points: &[[f32; 3]],
    out_d: &mut [f32],
    out_valid: &mut [bool],
) {
    use std::arch::x86_64::*;
    let n = points.len().min(out_d.len()).min(out_valid.len());
    let full = n / 16 * 16;
    if full < n {
        // The tail goes through the same 16-lane body, padded, so a point's
        // result does not depend on its position in the batch.
        let mut p = [points[full]; 16];
        p[..n - full].copy_from_slice(&points[full..n]);
        let (mut d, mut v) = ([0.0f32; 16], [false; 16]);
        // SAFETY: same CPU features as this function; 16 points in the buffers.
        unsafe { geometry_avx512(kernels, depths_rel, consts, &p, &mut d, &mut v) };
        out_d[full..n].copy_from_slice(&d[..n - full]);
        out_valid[full..n].copy_from_slice(&v[..n - full]);
    }
    // De-interleave 16 xyz triples (48 floats in registers a, b, c): coordinate
    // k of lane j is element g = 3j + k; the first permute takes g < 32 from
    // (a, b), the second replaces the rest from c.
    let perm = |k: usize| -> (__m512i, __m512i) {
        let mut first = [0i32; 16];
        let mut second = [0i32; 16];
        for j in 0..16 {
            let g = 3 * j + k;
            first[j] = if g < 32 { g as i32 } else { 0 };
            second[j] = if g < 32 { j as i32 } else { 16 + (g - 32) as i32 };
        }
        // SAFETY: 16 i32 = 64 bytes each.
        unsafe { (_mm512_loadu_si512(first.as_ptr() as *const _), _mm512_loadu_si512(second.as_ptr() as *const _)) }
    };
    let (px1, px2) = perm(0);
    let (py1, py2) = perm(1);
    let (pz1, pz2) = perm(2);
    let zero = _mm512_setzero_ps();
    let one = _mm512_set1_ps(1.0);
    let half = _mm512_set1_ps(0.5);
    let mu = _mm512_set1_ps(consts.mu);
    let (mu_0, mu_2) = (_mm512_set1_ps(consts.mu_0), _mm512_set1_ps(consts.mu_2));
    let min_z = _mm512_set1_ps(1e-4);
    let delta = _mm512_set1_ps(consts.delta);
    let bilinear = consts.interp == DepthInterp::Bilinear;
    const FLOOR: i32 = _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC;
    let mut base = 0;
    while base < full {
        // SAFETY: points[base..base + 16] is in bounds: 48 f32 from its start.
        let (x, y, z) = unsafe {
            let p = points.as_ptr().add(base) as *const f32;
            let (a, b, c) = (_mm512_loadu_ps(p), _mm512_loadu_ps(p.add(16)), _mm512_loadu_ps(p.add(32)));
            (
                _mm512_permutex2var_ps(_mm512_permutex2var_ps(a, px1, b), px2, c),
                _mm512_permutex2var_ps(_mm512_permutex2var_ps(a, py1, b), py2, c),
                _mm512_permutex2var_ps(_mm512_permutex2var_ps(a, pz1, b), pz2, c),
            )
        };
        let mut d_sum = zero;
        let mut v_sum = zero;
        for (k, depth) in kernels.iter().zip(depths_rel) {
            let r = &k.rot;
            let s = _mm512_set1_ps;
            let xc =
                _mm512_fmadd_ps(s(r[0]), x, _mm512_fmadd_ps(s(r[1]), y, _mm512_fmadd_ps(s(r[2]), z, s(k.trans[0]))));
            let yc =
                _mm512_fmadd_ps(s(r[3]), x, _mm512_fmadd_ps(s(r[4]), y, _mm512_fmadd_ps(s(r[5]), z, s(k.trans[1]))));
            let r_rel = _mm512_fmadd_ps(s(r[6]), x, _mm512_fmadd_ps(s(r[7]), y, _mm512_mul_ps(s(r[8]), z)));
            let zc = _mm512_add_ps(r_rel, s(k.trans[2]));
            let in_front = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(zc, min_z);
            let inv = _mm512_div_ps(one, zc);
            let u = _mm512_fmadd_ps(s(k.fx), _mm512_mul_ps(xc, inv), s(k.cx));
            let v = _mm512_fmadd_ps(s(k.fy), _mm512_mul_ps(yc, inv), s(k.cy));
            let wm1 = s((k.width - 1) as f32);
            let hm1 = s((k.height - 1) as f32);
            let width = _mm512_set1_epi32(k.width as i32);
            let dp = depth.as_ptr();
            let within = |m: __mmask16, a: __m512, b: __m512| -> __mmask16 {
                let m = _mm512_mask_cmp_ps_mask::<_CMP_GE_OQ>(m, a, zero);
                let m = _mm512_mask_cmp_ps_mask::<_CMP_LE_OQ>(m, a, wm1);
                let m = _mm512_mask_cmp_ps_mask::<_CMP_GE_OQ>(m, b, zero);
                _mm512_mask_cmp_ps_mask::<_CMP_LE_OQ>(m, b, hm1)
            };
            let (reading, dep) = if !bilinear {
                let pu = _mm512_roundscale_ps::<FLOOR>(_mm512_add_ps(u, half));
                let pv = _mm512_roundscale_ps::<FLOOR>(_mm512_add_ps(v, half));
                let inside = within(in_front, pu, pv);
                let idx = _mm512_add_epi32(_mm512_mullo_epi32(_mm512_cvttps_epi32(pv), width), _mm512_cvttps_epi32(pu));
                // SAFETY: lanes outside `inside` are not read; the others index the depth image.
                let dep = unsafe { _mm512_mask_i32gather_ps::<4>(zero, inside, idx, dp) };
                (_mm512_mask_cmp_ps_mask::<_CMP_ORD_Q>(inside, dep, dep), dep)
            } else {
                let inside = within(in_front, u, v);
                let wm2 = s(k.width.saturating_sub(2) as f32);
                let hm2 = s(k.height.saturating_sub(2) as f32);
                let u0 = _mm512_min_ps(_mm512_roundscale_ps::<FLOOR>(u), wm2);
                let v0 = _mm512_min_ps(_mm512_roundscale_ps::<FLOOR>(v), hm2);
                let a = _mm512_sub_ps(u, u0);
                let b = _mm512_sub_ps(v, v0);
                let du = _mm512_set1_epi32(i32::from(k.width > 1));
                let dv = _mm512_set1_epi32(if k.height > 1 { k.width as i32 } else { 0 });
                let i00 = _mm512_add_epi32(_mm512_mullo_epi32(_mm512_cvttps_epi32(v0), width), _mm512_cvttps_epi32(u0));
                let i01 = _mm512_add_epi32(i00, du);
                let i10 = _mm512_add_epi32(i00, dv);
                let i11 = _mm512_add_epi32(i10, du);
                // SAFETY: masked lanes are not read; the others index pixels of the image.
                let (d00, d01, d10, d11) = unsafe {
                    (
                        _mm512_mask_i32gather_ps::<4>(zero, inside, i00, dp),
                        _mm512_mask_i32gather_ps::<4>(zero, inside, i01, dp),
                        _mm512_mask_i32gather_ps::<4>(zero, inside, i10, dp),
                        _mm512_mask_i32gather_ps::<4>(zero, inside, i11, dp),
                    )
                };
                let mut ok = _mm512_mask_cmp_ps_mask::<_CMP_ORD_Q>(inside, d00, d01);
                ok = _mm512_mask_cmp_ps_mask::<_CMP_ORD_Q>(ok, d10, d11);
                // d00 + a·e01 + b·(e10 + a·(e11 − e10 − e01)), as the scalar path.
                let e01 = _mm512_sub_ps(d01, d00);
                let e10 = _mm512_sub_ps(d10, d00);
                let e11 = _mm512_sub_ps(d11, d00);
                let cross = _mm512_sub_ps(_mm512_sub_ps(e11, e10), e01);
                let dep = _mm512_add_ps(d00, _mm512_fmadd_ps(a, e01, _mm512_mul_ps(b, _mm512_fmadd_ps(a, cross, e10))));
                (ok, dep)
            };
            // d = (r' − t_z) − R₃·x (see projection.rs: depth relative to the world origin).
            let di = _mm512_sub_ps(dep, r_rel);
            // μ_i = max(μ, mu_0 + mu_2·z²) (projection.rs: Consts::mu_at).
            let mu_i = _mm512_max_ps(_mm512_fmadd_ps(mu_2, _mm512_mul_ps(zc, zc), mu_0), mu);
            let neg_mu_i = _mm512_sub_ps(zero, mu_i);
            let vis = _mm512_mask_cmp_ps_mask::<_CMP_GT_OQ>(reading, di, neg_mu_i);
            let dcl = _mm512_min_ps(_mm512_max_ps(di, neg_mu_i), mu_i);
            d_sum = _mm512_mask_add_ps(d_sum, vis, d_sum, dcl);
            v_sum = _mm512_mask_add_ps(v_sum, vis, v_sum, one);
        }
        let valid = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(v_sum, zero);
        let d = _mm512_mask_blend_ps(valid, mu, _mm512_div_ps(d_sum, _mm512_add_ps(delta, v_sum)));
        // SAFETY: base + 16 <= n.
        unsafe { _mm512_storeu_ps(out_d.as_mut_ptr().add(base), d) };
        for (lane, out) in out_valid[base..base + 16].iter_mut().enumerate() {
            *out = (valid >> lane) & 1 == 1;
        }
        base += 16;
    }
}

/// `mask & (depth is not NaN)` (NaN marks no reading in the relative-depth image).
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2,fma")]
fn reading_ok(mask: std::arch::x86_64::__m256, depth_rel: std::arch::x86_64::__m256) -> std::arch::x86_64::__m256 {
    use std::arch::x86_64::*;
    _mm256_and_ps(mask, _mm256_cmp_ps::<_CMP_ORD_Q>(depth_rel, depth_rel))
}
