//! PCA colours: recovery of known principal directions, colours, save/load.

use d3fields_core::pca::{BACKGROUND_GREY, Pca, PcaParams};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Three orthonormal directions in R^c (Gram–Schmidt of random vectors).
fn basis(c: usize, rng: &mut ChaCha8Rng) -> Vec<Vec<f64>> {
    let mut q: Vec<Vec<f64>> = Vec::new();
    while q.len() < 3 {
        let mut v: Vec<f64> = (0..c).map(|_| rng.random_range(-1.0..1.0)).collect();
        for b in &q {
            let d: f64 = v.iter().zip(b).map(|(x, y)| x * y).sum();
            v.iter_mut().zip(b).for_each(|(x, y)| *x -= d * y);
        }
        let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        q.push(v.into_iter().map(|x| x / n).collect());
    }
    q
}

#[test]
fn recovers_known_principal_subspace() {
    let (c, n) = (48, 4000);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let q = basis(c, &mut rng);
    let mean: Vec<f64> = (0..c).map(|_| rng.random_range(-2.0..2.0)).collect();
    let sigma = [3.0, 2.0, 1.0];
    let noise = 1e-4;
    let mut features = Vec::with_capacity(n * c);
    for _ in 0..n {
        let a: [f64; 3] = std::array::from_fn(|j| sigma[j] * rng.random_range(-1.0..1.0f64));
        for i in 0..c {
            let x = mean[i] + (0..3).map(|j| a[j] * q[j][i]).sum::<f64>() + noise * rng.random_range(-1.0..1.0f64);
            features.push(x as f32);
        }
    }
    let pca = Pca::fit(&features, c, &PcaParams::default()).unwrap();
    // ‖(I − QQᵀ) U‖_F bounds the sine of every principal angle between span(U) and span(Q).
    let u = pca.components();
    let mut resid2 = 0.0;
    for j in 0..3 {
        let e: Vec<f64> = u[j * c..(j + 1) * c].iter().map(|&x| x as f64).collect();
        let mut r = e.clone();
        for b in &q {
            let d: f64 = e.iter().zip(b).map(|(x, y)| x * y).sum();
            r.iter_mut().zip(b).for_each(|(x, y)| *x -= d * y);
        }
        resid2 += r.iter().map(|x| x * x).sum::<f64>();
        // Unit components.
        let norm: f64 = e.iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!((norm - 1.0).abs() < 1e-5);
    }
    let max_angle = resid2.sqrt().asin();
    assert!(max_angle < 1e-3, "largest principal angle ≤ {max_angle:.2e} rad");
    // Ordered by variance: the first component is q0 (σ = 3) up to sign.
    let d0: f64 = u[..c].iter().zip(&q[0]).map(|(&x, y)| x as f64 * y).sum();
    assert!(d0.abs() > 0.99, "{d0}");
}

#[test]
fn colours_span_the_range_and_background_is_grey() {
    let c = 4;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let features: Vec<f32> = (0..200 * c).map(|_| rng.random_range(-1.0..1.0)).collect();
    let instances: Vec<u16> = (0..200).map(|k| (k % 3) as u16).collect();
    let pca = Pca::fit_foreground(&features, c, &instances, &PcaParams::default()).unwrap();
    let colors = pca.colors(&features, Some(&instances)).unwrap();
    let grey = (BACKGROUND_GREY * 255.0).round() as u8;
    for (k, col) in colors.iter().enumerate() {
        if instances[k] == 0 {
            assert_eq!(*col, [grey; 3]);
        }
    }
    // Per-channel min–max over the foreground: every channel reaches 0 and 255.
    for ch in 0..3 {
        let fg = colors.iter().zip(&instances).filter(|(_, i)| **i != 0).map(|(c, _)| c[ch]);
        let (lo, hi) = fg.fold((255u8, 0u8), |(a, b), v| (a.min(v), b.max(v)));
        assert_eq!((lo, hi), (0, 255));
    }
    // Errors, not panics.
    assert!(Pca::fit(&features[..3], c, &PcaParams::default()).is_err());
    assert!(pca.colors(&features, Some(&instances[1..])).is_err());
    assert!(Pca::fit_foreground(&features, c, &vec![0; 200], &PcaParams::default()).is_err());
}

#[test]
fn save_and_load_round_trip() {
    let c = 5;
    let features: Vec<f32> = (0..50 * c).map(|k| ((k * 37 % 101) as f32 * 0.1).sin()).collect();
    let pca = Pca::fit(&features, c, &PcaParams { max_samples: 30, seed: 9, ..PcaParams::default() }).unwrap();
    let path = std::env::temp_dir().join(format!("d3fields_pca_{}.bin", std::process::id()));
    pca.save(&path).unwrap();
    let back = Pca::load(&path).unwrap();
    assert_eq!(back, pca);
    std::fs::write(&path, b"not a pca").unwrap();
    let err = Pca::load(&path).unwrap_err().to_string();
    assert!(err.contains(&path.display().to_string()), "{err}");
    std::fs::remove_file(&path).ok();
}

/// A basis file whose header claims more channels than its bytes hold (up
/// to 2^64 − 1, whose byte count overflows) is an error, not an allocation.
#[test]
fn header_claiming_huge_channels_is_an_error() {
    let pca = Pca::from_parts(vec![0.0; 2], vec![1.0, 0.0, 0.0, 1.0, 0.0, 0.0], [[0.0, 1.0]; 3]).unwrap();
    let mut bytes = Vec::new();
    pca.write(&mut bytes).unwrap();
    assert_eq!(Pca::read(bytes.as_slice()).unwrap(), pca);
    for c in [3u64, 1 << 40, u64::MAX / 16, u64::MAX] {
        let mut b = bytes.clone();
        b[8..16].copy_from_slice(&c.to_le_bytes());
        let err = Pca::read(b.as_slice()).unwrap_err().to_string();
        assert!(err.contains(&format!("{} bytes for C = {c}", b.len())), "{err}");
    }
}
