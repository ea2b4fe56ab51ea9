//! Projected fields: fusing `P f_i` equals projecting the fused `f` (the
//! fusion is linear in the descriptors), at every SIMD level and with f16
//! maps; the subspace PCA solver against the exact one; PCA colours through
//! the projected field against the direct C-wide path.

use d3fields_core::mesh::{Surface, SurfaceParams, VertexAttributes, VertexOutputs, VertexPca, VertexPcaParams};
use d3fields_core::pca::{Pca, PcaParams, PcaSolver};
use d3fields_core::projection::Projection;
use d3fields_core::synthetic::w1_views;
use d3fields_core::{Bounds, DepthInterp, Field, FieldParams, QueryOutputs, SimdLevel};
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::scenes::random_scene;

fn random_projection(c: usize, k: usize, seed: u64) -> Projection {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Projection::from_matrix(c, k, (0..c * k).map(|_| rng.random_range(-1.0f32..1.0)).collect()).unwrap()
}

/// Max over points and outputs of `|fused(P f_i) − P fused(f_i)| / (Σ_c |P_jc f_c| + 1e-6)`.
fn check_projected(seed: u64, channels: usize, k: usize, level: SimdLevel, f16: bool, delta: f64) -> f64 {
    let scene = random_scene(seed, channels, DepthInterp::Nearest, 2000);
    let views: Vec<_> =
        scene.field.views().iter().map(|v| if f16 { v.clone().with_f16_descriptors() } else { v.clone() }).collect();
    let params = FieldParams { delta, ..*scene.field.params() };
    let field = Field::new(views, params).unwrap().with_simd(level);
    let p = random_projection(channels, k, seed + 100);
    let narrow = field.project(&p).unwrap();
    assert_eq!(narrow.channels(), k);
    let outputs = QueryOutputs { color: true, ..QueryOutputs::default() };
    let wide = field.query(&scene.points, None, outputs).unwrap();
    let proj = narrow.query(&scene.points, None, outputs).unwrap();
    // Geometry, masks and colour are the same data, bit for bit.
    assert_eq!(wide.d, proj.d);
    assert_eq!(wide.valid, proj.valid);
    assert_eq!(wide.masks, proj.masks);
    assert_eq!(wide.color, proj.color);
    let (fw, fp) = (wide.features.unwrap(), proj.features.unwrap());
    let mut worst = 0.0f64;
    let mut nonzero = 0;
    for n in 0..scene.points.len() {
        let f = &fw[n * channels..(n + 1) * channels];
        let expect = p.apply(f);
        for j in 0..k {
            let row = &p.matrix()[j * channels..(j + 1) * channels];
            let scale: f64 = row.iter().zip(f).map(|(a, b)| (*a as f64 * *b as f64).abs()).sum::<f64>() + 1e-6;
            let err = (fp[n * k + j] as f64 - expect[j] as f64).abs() / scale;
            worst = worst.max(err);
            if expect[j] != 0.0 {
                nonzero += 1;
            }
        }
    }
    assert!(nonzero > 1000, "only {nonzero} non-zero projected values: the scene does not exercise the field");
    eprintln!("seed {seed} C={channels} k={k} {level:?} f16={f16} δ={delta}: max rel err {worst:.2e}");
    worst
}

#[test]
fn fusing_projected_maps_equals_projecting_the_fused_descriptor() {
    for seed in 0..3 {
        for level in [SimdLevel::Scalar, SimdLevel::Avx2, SimdLevel::Avx512] {
            // δ = 1e-6 (the default) and δ = 0.5, where the weights sum well
            // below one and an offset applied to the maps would not pass through.
            for delta in [1e-6, 0.5] {
                let err = check_projected(seed, 37, 5, level, false, delta);
                assert!(err < 2e-6, "seed {seed} {level:?} δ {delta}: relative error {err:.2e}");
            }
        }
    }
    for level in [SimdLevel::Scalar, SimdLevel::Avx2, SimdLevel::Avx512] {
        let err = check_projected(7, 130, 3, level, true, 1e-6);
        assert!(err < 2e-6, "f16 {level:?}: relative error {err:.2e}");
    }
}

#[test]
fn projection_errors_name_the_argument() {
    let e = Projection::from_matrix(3, 2, vec![0.0; 5]).unwrap_err().to_string();
    assert!(e.contains("matrix") && e.contains("[2, 3]"), "{e}");
    let e = Projection::from_matrix(2, 1, vec![0.0, f32::NAN]).unwrap_err().to_string();
    assert!(e.contains("matrix") && e.contains("element 1"), "{e}");
    let e = Projection::similarity(&[1.0; 5], 2).unwrap_err().to_string();
    assert!(e.contains("references"), "{e}");
    let field =
        Field::new(random_scene(1, 6, DepthInterp::Nearest, 1).field.views().to_vec(), FieldParams::default()).unwrap();
    let e = field.project(&random_projection(5, 2, 0)).unwrap_err().to_string();
    assert!(e.contains("projection") && e.contains("6-channel"), "{e}");
}

/// Sines of the principal angles between the row spaces of two row-major
/// `3 × C` bases with orthonormal rows (singular values of `(I − AᵀA) Bᵀ`).
fn principal_angle_sines(a: &[f32], b: &[f32], c: usize) -> Vec<f64> {
    let am = DMatrix::from_row_slice(3, c, &a.iter().map(|&x| x as f64).collect::<Vec<_>>());
    let bm = DMatrix::from_row_slice(3, c, &b.iter().map(|&x| x as f64).collect::<Vec<_>>());
    let residual = &bm.transpose() - am.transpose() * (&am * bm.transpose());
    let mut s: Vec<f64> = residual.svd(false, false).singular_values.iter().copied().collect();
    s.sort_by(f64::total_cmp);
    s
}

/// The W1 scene (C channels) meshed at 8 mm in a box around three boxes.
fn w1_mesh(channels: usize) -> (Field, d3fields_core::mesh::Mesh) {
    let field = Field::new(w1_views(channels, 0).unwrap(), FieldParams::default()).unwrap();
    let bounds = Bounds::new([-0.3, -0.36, -0.2], [0.3, 0.2, 0.0]).unwrap();
    let params = SurfaceParams { step_m: 0.008, bounds: Some(bounds), ..SurfaceParams::default() };
    let surface = Surface::extract(&field, &params).unwrap();
    assert!(surface.mesh.num_vertices() > 5000, "{} vertices", surface.mesh.num_vertices());
    (field, surface.mesh)
}

#[test]
fn subspace_solver_finds_the_exact_components() {
    let (field, mesh) = w1_mesh(96);
    let a = VertexAttributes::evaluate(&field, &mesh, &VertexOutputs::default()).unwrap();
    let exact = Pca::fit_foreground(&a.features, a.channels, &a.instances, &PcaParams::default()).unwrap();
    let fast = Pca::fit_foreground(
        &a.features,
        a.channels,
        &a.instances,
        &PcaParams { solver: PcaSolver::FAST, ..PcaParams::default() },
    )
    .unwrap();
    assert_eq!(exact.mean(), fast.mean());
    let s = principal_angle_sines(exact.components(), fast.components(), a.channels);
    eprintln!("subspace vs exact on {} vertices: principal angle sines {s:?}", mesh.num_vertices());
    // W1's spectrum is flat (top eigenvalues 3.96, 3.19, 2.99, 2.81, 2.50,
    // 2.27, 1.90, 1.81 …), so with l = 8 columns and q = 6 the third
    // direction converges slowest, as (λ_9 / λ_3)^q: measured sines
    // 1.5e-3, 6.2e-3, 4.7e-2.
    assert!(s[0] < 3e-3 && s[1] < 1.2e-2 && s[2] < 0.08, "principal angle sines {s:?}");
    // The leading direction component by component, with the same sign.
    let c = a.channels;
    let dot: f64 = (0..c).map(|i| exact.components()[i] as f64 * fast.components()[i] as f64).sum();
    assert!(dot > 0.9999, "first component: cos {dot}");
}

#[test]
fn vertex_pca_equals_the_wide_path_on_its_subset() {
    let (field, mesh) = w1_mesh(96);
    let outputs = VertexOutputs::default();
    // The direct path: every vertex's 96 channels.
    let a = VertexAttributes::evaluate(&field, &mesh, &outputs).unwrap();
    let params = VertexPcaParams { fit_rows: 1500, solver: PcaSolver::Exact, ..VertexPcaParams::default() };
    let fast = VertexPca::evaluate(&field, &mesh, &outputs, &params).unwrap();
    assert_eq!(fast.fit_vertices.len(), 1500);
    assert!(fast.fit_vertices.iter().all(|&k| a.instances[k] != 0), "the subset is foreground");
    // Normals, masks and colour come from the same depth, masks and colour.
    assert_eq!(fast.attributes.normals_in_world, a.normals_in_world);
    assert_eq!(fast.attributes.masks, a.masks);
    assert_eq!(fast.attributes.instances, a.instances);
    assert_eq!(fast.attributes.color, a.color);
    assert_eq!(fast.attributes.channels, 3);
    // The wide path's exact PCA on the same rows is the same basis, bit for bit.
    let rows: Vec<f32> = fast.fit_vertices.iter().flat_map(|&k| a.features[k * 96..(k + 1) * 96].to_vec()).collect();
    let wide = Pca::fit(&rows, 96, &PcaParams::default()).unwrap();
    assert_eq!(wide.components(), fast.pca.components());
    assert_eq!(wide.mean(), fast.pca.mean());
    // The projected descriptors are U f of the wide ones.
    let u = Projection::pca(&fast.pca);
    for (n, y) in fast.attributes.features.chunks_exact(3).enumerate() {
        let expect = u.apply(&a.features[n * 96..(n + 1) * 96]);
        for j in 0..3 {
            assert!((y[j] - expect[j]).abs() < 1e-4, "vertex {n} channel {j}: {} vs {}", y[j], expect[j]);
        }
    }
    // With ranges over every foreground vertex, as fit_foreground takes them.
    let fg: Vec<usize> = (0..a.instances.len()).filter(|&k| a.instances[k] != 0).collect();
    let mut ranges = [[f32::INFINITY, f32::NEG_INFINITY]; 3];
    for &k in &fg {
        let y = wide.project(&a.features[k * 96..(k + 1) * 96]);
        for j in 0..3 {
            ranges[j] = [ranges[j][0].min(y[j]), ranges[j][1].max(y[j])];
        }
    }
    let wide = Pca::from_parts(wide.mean().to_vec(), wide.components().to_vec(), ranges).unwrap();
    let wide_colors = wide.colors(&a.features, Some(&a.instances)).unwrap();
    let worst = wide_colors
        .iter()
        .zip(&fast.colors)
        .flat_map(|(a, b)| (0..3).map(move |j| (a[j] as i32 - b[j] as i32).abs()))
        .max()
        .unwrap();
    assert!(worst <= 1, "colours differ by up to {worst} of 255");
    // A saved basis colours the same mesh identically.
    let again = VertexPca::with_basis(&field, &mesh, &outputs, &fast.pca).unwrap();
    assert_eq!(again.colors, fast.colors);
    assert!(again.fit_vertices.is_empty());
}

#[test]
fn vertex_pca_subset_moves_the_basis_little() {
    // W1's synthetic descriptors have a flat spectrum (the top eigenvalues
    // of the foreground covariance are 3.96, 3.19, 2.99, 2.81, 2.50), the
    // hard case for a subset: measured for the default 4 096 rows (of 5 003
    // foreground vertices), seeds 0–2, the principal angle sines against the
    // fit on every foreground vertex (subset and solver error together) were
    // 0.025 / 0.041 / 0.085, 0.025 / 0.046 / 0.110 and 0.026 / 0.030 / 0.060
    // (with the exact solver on 1 024 rows: up to 0.13 / 0.25 / 0.99).
    let (field, mesh) = w1_mesh(96);
    let outputs = VertexOutputs::default();
    let a = VertexAttributes::evaluate(&field, &mesh, &outputs).unwrap();
    let full = Pca::fit_foreground(&a.features, a.channels, &a.instances, &PcaParams::default()).unwrap();
    for seed in 0..3 {
        let fast =
            VertexPca::evaluate(&field, &mesh, &outputs, &VertexPcaParams { seed, ..VertexPcaParams::default() })
                .unwrap();
        let s = principal_angle_sines(full.components(), fast.pca.components(), 96);
        eprintln!("seed {seed}: principal angle sines {s:.3?}");
        assert!(s[0] < 0.04 && s[1] < 0.07 && s[2] < 0.17, "seed {seed}: sines {s:?}");
    }
}

#[test]
fn projected_colour_equals_the_direct_colour() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let c = 20;
    let rows: Vec<f32> = (0..300 * c).map(|_| rng.random_range(-1.0f32..1.0)).collect();
    let pca = Pca::fit(&rows, c, &PcaParams::default()).unwrap();
    let p = Projection::pca(&pca);
    let uf: Vec<f32> = rows.chunks_exact(c).flat_map(|f| p.apply(f)).collect();
    // With ranges over the same rows the projected path reproduces fit()'s.
    let again = pca.clone().with_ranges_of_projected(&uf, None).unwrap();
    for (r0, r1) in pca.ranges().iter().zip(again.ranges()) {
        assert!((r0[0] - r1[0]).abs() < 1e-5 && (r0[1] - r1[1]).abs() < 1e-5, "{r0:?} vs {r1:?}");
    }
    for (f, y) in rows.chunks_exact(c).zip(uf.chunks_exact(3)) {
        let (a, b) = (pca.color(f), pca.color_of_projected(y));
        for j in 0..3 {
            assert!((a[j] - b[j]).abs() < 1e-5, "{a:?} vs {b:?}");
        }
    }
    assert!(pca.colors_of_projected(&uf[..5], None).is_err());
}

#[test]
fn subspace_kernels_agree_bit_for_bit() {
    use d3fields_core::subspace::top_eigenvectors;
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    // 701 rows: the last block of four is partial.
    let (n, c) = (701, 101);
    let x: Vec<f32> = (0..n * c).map(|_| rng.random_range(-1.0f32..1.0)).collect();
    let scalar = top_eigenvectors(&x, c, 3, 5, 1, SimdLevel::Scalar).unwrap();
    for level in [SimdLevel::Avx2, SimdLevel::Avx512] {
        assert_eq!(top_eigenvectors(&x, c, 3, 5, 1, SimdLevel::at_most(level)).unwrap(), scalar, "{level:?}");
    }
    assert!(top_eigenvectors(&x, c, 9, 5, 1, SimdLevel::Scalar).is_err());
    assert!(top_eigenvectors(&x[..50], c, 3, 5, 1, SimdLevel::Scalar).is_err());
}

#[test]
fn subspace_solver_on_few_channels_or_rows() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for (n, c) in [(200, 4), (6, 40), (30, 9)] {
        let rows: Vec<f32> = (0..n * c).map(|k| rng.random_range(-1.0f32..1.0) * (1.0 + (k % c) as f32)).collect();
        let exact = Pca::fit(&rows, c, &PcaParams::default()).unwrap();
        let fast = Pca::fit(&rows, c, &PcaParams { solver: PcaSolver::FAST, ..PcaParams::default() }).unwrap();
        let s = principal_angle_sines(exact.components(), fast.components(), c);
        assert!(s.iter().all(|x| x.is_finite()) && s[2] < 0.05, "N = {n}, C = {c}: sines {s:?}");
    }
}
