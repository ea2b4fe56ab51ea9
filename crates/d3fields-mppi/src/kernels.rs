//! Element-wise and gather/scatter kernels of the network, compiled for
//! AVX-512 and AVX2+FMA and chosen at run time (the crate itself is built for
//! baseline x86-64; other targets use the portable version).

/// Defines `pub(crate) fn $name` that runs its body compiled with the best
/// instruction set the CPU has.
macro_rules! dispatch {
    ($(#[$doc:meta])* fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $body:block) => {
        $(#[$doc])*
        #[allow(clippy::too_many_arguments)]
        pub(crate) fn $name($($arg: $ty),*) {
            #[inline(always)]
            #[allow(clippy::too_many_arguments)]
            fn portable($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                #[allow(clippy::too_many_arguments)]
                fn avx512($($arg: $ty),*) { portable($($arg),*) }
                #[target_feature(enable = "avx2,fma")]
                #[allow(clippy::too_many_arguments)]
                fn avx2($($arg: $ty),*) { portable($($arg),*) }
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU supports AVX-512F, checked just above.
                    return unsafe { avx512($($arg),*) };
                }
                if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                    // SAFETY: the CPU supports AVX2 and FMA, checked just above.
                    return unsafe { avx2($($arg),*) };
                }
            }
            portable($($arg),*)
        }
    };
}

dispatch! {
    /// `y_row ← max(y_row + b, 0)` for every row of `y` (row width `b.len()`).
    fn bias_relu(y: &mut [f32], b: &[f32]) {
        for row in y.chunks_exact_mut(b.len()) {
            for (v, bi) in row.iter_mut().zip(b) {
                *v = (*v + bi).max(0.0);
            }
        }
    }
}

dispatch! {
    /// `y_row ← y_row + b` for every row of `y`.
    fn bias_add(y: &mut [f32], b: &[f32]) {
        for row in y.chunks_exact_mut(b.len()) {
            for (v, bi) in row.iter_mut().zip(b) {
                *v += bi;
            }
        }
    }
}

dispatch! {
    /// The particle update: `q ← max(q + c, 0)`, `h_out ← q + h_prev`.
    fn residual_relu(q: &mut [f32], c: &[f32], h_prev: &[f32], h_out: &mut [f32]) {
        for (((qv, cv), hp), ho) in q.iter_mut().zip(c).zip(h_prev).zip(h_out.iter_mut()) {
            let v = (*qv + cv).max(0.0);
            *qv = v;
            *ho = v + hp;
        }
    }
}

dispatch! {
    /// For receivers `first..first + out.len()/h`:
    /// `out_i = Σ_{e: recv e = i} max(a_e + R_i + S_{send e}, 0)`, storing each
    /// message in `r` (indexed by global edge) when `r` is non-empty.
    fn edge_messages(
        first: usize,
        recv_start: &[u32],
        senders: &[u32],
        a_rel: &[f32],
        proj_r: &[f32],
        proj_s: &[f32],
        h: usize,
        out: &mut [f32],
        r: &mut [f32],
    ) {
        let store = !r.is_empty();
        for (j, acc) in out.chunks_exact_mut(h).enumerate() {
            let i = first + j;
            acc.fill(0.0);
            let (e0, e1) = (recv_start[i] as usize, recv_start[i + 1] as usize);
            let ri = &proj_r[i * h..(i + 1) * h];
            for e in e0..e1 {
                let s = senders[e] as usize;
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
}
