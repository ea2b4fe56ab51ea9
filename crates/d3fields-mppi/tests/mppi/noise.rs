//! Tests of the noise samplers.

use d3fields_mppi::{Covariance, NoiseSampler, NoiseShape, PlannerRng, SimdLevel, standard_normals};
use rand::SeedableRng;

/// The fast Box–Muller draws have the moments of N(0, 1) and its CDF.
#[test]
fn standard_normals_have_normal_moments() {
    let n = 1 << 20;
    let mut bits = vec![0u64; n / 2];
    let mut z = vec![0.0f32; n];
    standard_normals(&mut PlannerRng::seed_from_u64(1), &mut bits, &mut z);
    let nf = n as f64;
    let m1 = z.iter().map(|&v| f64::from(v)).sum::<f64>() / nf;
    let m2 = z.iter().map(|&v| f64::from(v).powi(2)).sum::<f64>() / nf;
    let m4 = z.iter().map(|&v| f64::from(v).powi(4)).sum::<f64>() / nf;
    assert!(m1.abs() < 5e-3, "mean {m1}");
    assert!((m2 - 1.0).abs() < 5e-3, "variance {m2}");
    assert!((m4 - 3.0).abs() < 3e-2, "fourth moment {m4}");
    // P(z < 1) = 0.8413, P(z < -2) = 0.02275.
    let below = |x: f32| z.iter().filter(|&&v| v < x).count() as f64 / nf;
    assert!((below(1.0) - 0.841_345).abs() < 2e-3);
    assert!((below(-2.0) - 0.022_750).abs() < 1e-3);
    // Pairs are uncorrelated.
    let c = z[..n / 2].iter().zip(&z[n / 2..]).map(|(a, b)| f64::from(a * b)).sum::<f64>() / (nf / 2.0);
    assert!(c.abs() < 5e-3);
}

/// Full-covariance noise has the requested mean and covariance.
#[test]
fn full_covariance_samples_match() {
    let cov = [2.0, 0.8, 0.8, 1.0];
    let mean = [0.5, -1.0];
    let s = NoiseSampler::new(2, 4, &Covariance::Full(cov.to_vec()), Some(&mean), &NoiseShape::Independent)
        .expect("sampler");
    let seqs = 20_000;
    let mut scratch = s.scratch(seqs);
    let mut out = vec![0.0; seqs * 4 * 2];
    s.sample_batch(&mut PlannerRng::seed_from_u64(2), seqs, &mut scratch, &mut out);
    let n = (seqs * 4) as f64;
    let mu: Vec<f64> = (0..2).map(|i| out.chunks_exact(2).map(|r| f64::from(r[i])).sum::<f64>() / n).collect();
    for i in 0..2 {
        assert!((mu[i] - f64::from(mean[i])).abs() < 0.03, "mean {mu:?}");
        for j in 0..2 {
            let c = out.chunks_exact(2).map(|r| (f64::from(r[i]) - mu[i]) * (f64::from(r[j]) - mu[j])).sum::<f64>() / n;
            assert!((c - f64::from(cov[i * 2 + j])).abs() < 0.05, "cov[{i}{j}] = {c}");
        }
    }
    // Σ⁻¹ Σ = I.
    let p = s.precision();
    for i in 0..2 {
        for j in 0..2 {
            let v: f32 = (0..2).map(|k| p[i * 2 + k] * cov[k * 2 + j]).sum();
            assert!((v - if i == j { 1.0 } else { 0.0 }).abs() < 1e-5);
        }
    }
}

/// Kernel noise interpolates its support values and is smoother than
/// independent noise.
#[test]
fn kernel_noise_is_smooth() {
    let t = 15;
    let rough = |shape: NoiseShape| {
        let s = NoiseSampler::new(1, t, &Covariance::Isotropic(1.0), None, &shape).expect("sampler");
        let mut scratch = s.scratch(1000);
        let mut out = vec![0.0; 1000 * t];
        s.sample_batch(&mut PlannerRng::seed_from_u64(3), 1000, &mut scratch, &mut out);
        out.chunks_exact(t).map(|q| q.windows(2).map(|w| (w[1] - w[0]).powi(2)).sum::<f32>()).sum::<f32>() / 1000.0
    };
    let independent = rough(NoiseShape::Independent);
    let kernel = rough(NoiseShape::Kernel { support_points: 4, bandwidth: 3.0 });
    assert!(kernel < 0.2 * independent, "{kernel} vs {independent}");
}

/// Every SIMD level (clamped to what this CPU runs) draws the scalar level's
/// noise bit for bit (the transform is the same code compiled for more
/// instructions; Rust never contracts it into FMAs): independent noise with
/// an odd number of normals (through the scratch), diagonal and full
/// covariance, and kernel noise.
#[test]
fn every_simd_level_draws_the_scalar_noise() {
    let full = Covariance::Full(vec![2.0, 0.5, 0.1, 0.5, 1.0, 0.0, 0.1, 0.0, 1.5]);
    let kernel = NoiseShape::Kernel { support_points: 3, bandwidth: 1.5 };
    for (cov, shape, sequences) in [
        (Covariance::Diagonal(vec![1e-3, 2e-3, 3e-3]), NoiseShape::Independent, 33),
        (Covariance::Isotropic(0.5), NoiseShape::Independent, 32),
        (full, kernel, 17),
    ] {
        let sampler = NoiseSampler::new(3, 7, &cov, Some(&[0.1, 0.0, -0.1]), &shape).expect("sampler");
        let draw = |s: &NoiseSampler| {
            let mut scratch = s.scratch(sequences);
            let mut out = vec![0.0; sequences * 7 * 3];
            s.sample_batch(&mut PlannerRng::seed_from_u64(5), sequences, &mut scratch, &mut out);
            out.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        };
        let want = draw(&sampler.clone().with_simd(SimdLevel::Scalar));
        assert!(want.iter().all(|&b| f32::from_bits(b).is_finite()));
        for level in [SimdLevel::Scalar, SimdLevel::Avx2, SimdLevel::Avx512] {
            let s = sampler.clone().with_simd(level);
            assert_eq!(s.simd(), SimdLevel::at_most(level));
            assert_eq!(draw(&s), want, "{level:?}, {shape:?}");
        }
        assert_eq!(sampler.simd(), SimdLevel::detect());
    }
}
