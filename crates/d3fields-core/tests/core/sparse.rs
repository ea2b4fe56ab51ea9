//! Bounds from the data, the depth range, and the block-sparse path against
//! the dense one: the same mesh, bit for bit, up to vertex order.

use d3fields_core::mesh::{BlockMarchingCubes, Evaluation, MarchingCubes, Mesh, MeshParams, Surface, SurfaceParams};
use d3fields_core::synthetic::{w1_grid, w1_views};
use d3fields_core::{
    BlockGrid, BlockParams, Bounds, BoundsParams, Camera, DepthInterp, DescriptorMap, Field, FieldParams, Grid,
    InstanceMasks, Intrinsics, View,
};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::scenes::{random_scene, to_f64, with_noise_truncation};

/// A mesh with its vertices sorted by position bits and each triangle rotated
/// to start at its smallest index, triangles sorted: equal meshes compare equal.
fn canonical(mesh: &Mesh) -> (Vec<[u32; 3]>, Vec<[u32; 3]>) {
    let key = |p: &[f32; 3]| p.map(f32::to_bits);
    let mut order: Vec<usize> = (0..mesh.num_vertices()).collect();
    order.sort_by_key(|&i| key(&mesh.positions_in_world[i]));
    let mut rank = vec![0u32; order.len()];
    for (r, &i) in order.iter().enumerate() {
        rank[i] = r as u32;
    }
    let vertices = order.iter().map(|&i| key(&mesh.positions_in_world[i])).collect();
    let mut triangles: Vec<[u32; 3]> = mesh
        .triangles
        .iter()
        .map(|t| {
            let r = t.map(|v| rank[v as usize]);
            let k = (0..3).min_by_key(|&k| r[k]).unwrap_or(0);
            [r[k], r[(k + 1) % 3], r[(k + 2) % 3]]
        })
        .collect();
    triangles.sort_unstable();
    (vertices, triangles)
}

/// Panics with a short summary (not two whole meshes) unless `a` and `b` are the same mesh.
fn assert_same_mesh(a: &Mesh, b: &Mesh, what: &str) {
    let (ca, cb) = (canonical(a), canonical(b));
    if ca == cb {
        return;
    }
    let first_vertex = ca.0.iter().zip(&cb.0).position(|(x, y)| x != y);
    let first_triangle = ca.1.iter().zip(&cb.1).position(|(x, y)| x != y);
    panic!(
        "{what}: {} vs {} vertices, {} vs {} triangles; first different vertex {first_vertex:?} ({:?} vs {:?}), \
         first different triangle {first_triangle:?}",
        ca.0.len(),
        cb.0.len(),
        ca.1.len(),
        cb.1.len(),
        first_vertex.map(|k| ca.0[k].map(f32::from_bits)),
        first_vertex.map(|k| cb.0[k].map(f32::from_bits)),
    );
}

fn w1_bounds() -> Bounds {
    let g = w1_grid();
    let max = std::array::from_fn(|a| g.min[a] + g.dims[a] as f32 * g.step);
    Bounds::new(g.min, max).unwrap()
}

#[test]
fn sparse_mesh_equals_the_dense_mesh_on_w1() {
    let field = Field::new(w1_views(4, 0).unwrap(), FieldParams::default()).unwrap();
    let bounds = w1_bounds();
    assert_eq!(bounds.grid(0.004).unwrap(), w1_grid());
    let params = SurfaceParams { step_m: 0.004, bounds: Some(bounds), ..Default::default() };
    let sparse = Surface::extract(&field, &params).unwrap();
    let dense = Surface::extract(&field, &SurfaceParams { evaluation: Evaluation::Dense, ..params }).unwrap();
    assert!(dense.mesh.num_triangles() > 50_000, "{} triangles", dense.mesh.num_triangles());
    assert!(
        sparse.nodes_evaluated * 3 < dense.nodes_evaluated * 2,
        "{} vs {}",
        sparse.nodes_evaluated,
        dense.nodes_evaluated
    );
    assert_same_mesh(&sparse.mesh, &dense.mesh, "W1");
    // With iso ≠ 0 too (the band in front grows by iso).
    let iso = SurfaceParams { iso_m: 0.006, ..params };
    let sparse = Surface::extract(&field, &iso).unwrap();
    let dense = Surface::extract(&field, &SurfaceParams { evaluation: Evaluation::Dense, ..iso }).unwrap();
    assert_same_mesh(&sparse.mesh, &dense.mesh, "W1, iso 6 mm");
}

#[test]
fn sparse_mesh_equals_the_dense_mesh_on_random_scenes() {
    for seed in 0..4 {
        let interp = if seed % 2 == 0 { DepthInterp::Nearest } else { DepthInterp::Bilinear };
        let scene = random_scene(seed, 2, interp, 1);
        let bounds = Bounds::new([-0.35, -0.35, -0.05], [0.35, 0.35, 0.2]).unwrap();
        let params = SurfaceParams { step_m: 0.005, bounds: Some(bounds), ..Default::default() };
        let sparse = Surface::extract(&scene.field, &params).unwrap();
        let dense = Surface::extract(&scene.field, &SurfaceParams { evaluation: Evaluation::Dense, ..params }).unwrap();
        assert!(dense.mesh.num_triangles() > 1000, "seed {seed}: {} triangles", dense.mesh.num_triangles());
        assert_same_mesh(&sparse.mesh, &dense.mesh, &format!("seed {seed} {interp:?}"));
    }
}

/// With a noise truncation the band behind a reading grows with its depth
/// (`FieldParams::band_behind_m`): the sparse blocks still hold every cell
/// of the dense mesh.
#[test]
fn sparse_mesh_equals_the_dense_mesh_with_a_noise_truncation() {
    for seed in 0..2 {
        let interp = if seed % 2 == 0 { DepthInterp::Nearest } else { DepthInterp::Bilinear };
        let field = with_noise_truncation(&random_scene(seed, 2, interp, 1).field);
        let bounds = Bounds::new([-0.35, -0.35, -0.05], [0.35, 0.35, 0.2]).unwrap();
        let params = SurfaceParams { step_m: 0.005, bounds: Some(bounds), ..Default::default() };
        let sparse = Surface::extract(&field, &params).unwrap();
        let dense = Surface::extract(&field, &SurfaceParams { evaluation: Evaluation::Dense, ..params }).unwrap();
        assert!(dense.mesh.num_triangles() > 1000, "seed {seed}: {} triangles", dense.mesh.num_triangles());
        assert_same_mesh(&sparse.mesh, &dense.mesh, &format!("noise truncation, seed {seed} {interp:?}"));
    }
}

/// A wall 10 m away, exact depth: 10 cm behind it a fixed μ = 12 mm sees
/// nothing, while the noise truncation μ_i = max(μ, 3·(0.5 mm + 0.5 mm·z²))
/// (15.2 cm at z = 10.1 m) sees it, with d = −0.1 m and the weight
/// exp(min(μ_i − 0.1, 0)/μ_i) = 1; 20 cm behind, beyond μ_i, it is unseen again.
#[test]
fn a_noise_truncation_sees_behind_a_far_reading_by_k_sigma() {
    let k = Intrinsics::new(8.0, 8.0, 3.5, 2.5, 8, 6).unwrap();
    let cam = Camera::look_at(k, Point3::new(0.0, 0.0, 0.0), Point3::new(0.0, 0.0, 1.0), Vector3::y()).unwrap();
    let view = View::new(
        cam,
        vec![10.0; 48],
        DescriptorMap::new(1, 1, 1, vec![0.0]).unwrap(),
        InstanceMasks::labels(vec![0; 48], 1).unwrap(),
    )
    .unwrap();
    let fixed = FieldParams { mu: 0.012, ..FieldParams::default() };
    let noisy = FieldParams { noise_truncation: Some(d3fields_core::NoiseTruncation::default()), ..fixed };
    let points = [[0.0f32, 0.0, 10.1], [0.0, 0.0, 10.2], [0.0, 0.0, 9.9]];
    let g_fixed = Field::new(vec![view.clone()], fixed).unwrap().geometry(&points).unwrap();
    let g_noisy = Field::new(vec![view], noisy).unwrap().geometry(&points).unwrap();
    assert_eq!(g_fixed.valid, vec![false, false, true]);
    assert_eq!(g_noisy.valid, vec![true, false, true]);
    let mu_i = 3.0 * (0.0005 + 0.0005 * 10.1f64 * 10.1);
    assert!((noisy.mu_at(10.1) - mu_i).abs() < 1e-12);
    // f32 points 10 m out: d to ~1e-6 m.
    assert!((f64::from(g_noisy.d[0]) + 0.1).abs() < 1e-5, "{}", g_noisy.d[0]);
    // In front: clamped to μ_i at 9.9 m (0.1485 m), not to μ.
    assert!((f64::from(g_noisy.d[2]) - 0.1).abs() < 1e-5 && (f64::from(g_fixed.d[2]) - 0.012).abs() < 1e-6);
    // The band behind a 10 m reading: where d_i = −b meets −μ_i(10 + b).
    let b = noisy.band_behind_m(10.0);
    assert!((b - noisy.mu_at(10.0 + b)).abs() < 1e-9 && b > 0.15 && b < 0.2, "{b}");
    // A negative or non-finite model is an error naming its field.
    for (bad, name) in [
        (d3fields_core::NoiseTruncation { k: -1.0, ..Default::default() }, "noise_truncation.k"),
        (
            d3fields_core::NoiseTruncation { sigma_per_m2: f64::NAN, ..Default::default() },
            "noise_truncation.sigma_per_m2",
        ),
    ] {
        let params = FieldParams { noise_truncation: Some(bad), ..fixed };
        let view = wall_view(1.0);
        match Field::new(vec![view], params) {
            Err(d3fields_core::Error::InvalidValue { argument, .. }) => assert_eq!(argument, name),
            other => panic!("{name}: {other:?}"),
        }
    }
}

/// Marching cubes alone: on random subsets of the blocks of a lattice, the
/// block extractor equals the dense extractor whose nodes outside the
/// allocated blocks are marked invalid.
#[test]
fn block_marching_cubes_equals_dense_with_the_unallocated_nodes_invalid() {
    let lattice = Grid::new([-0.52, -0.5, -0.47], [0.5, 0.49, 0.5], 0.02).unwrap();
    let blocks_all = BlockGrid::from_blocks(lattice, &[]).unwrap();
    let total = blocks_all.block_dims().iter().map(|&n| n as u64).product::<u64>();
    let sdf = |p: [f32; 3]| {
        let sphere = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 0.35;
        let wobble = 0.05 * (9.0 * p[0]).sin() * (7.0 * p[1]).cos();
        sphere + wobble
    };
    for seed in 0..6u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let keep = [1.0, 0.8, 0.5][seed as usize % 3];
        let chosen: Vec<u64> = (0..total).filter(|_| rng.random_bool(keep)).collect();
        let blocks = BlockGrid::from_blocks(lattice, &chosen).unwrap();
        let points = blocks.points();
        let d: Vec<f32> = points.iter().map(|&p| sdf(p)).collect();
        // Some invalid nodes inside the blocks too.
        let valid: Vec<bool> = (0..blocks.len())
            .map(|k| blocks.in_lattice(blocks.node_index(k / 512, k % 512)) && rng.random_bool(0.97))
            .collect();
        let sparse = BlockMarchingCubes::new().extract(&blocks, &d, &valid, &MeshParams::default()).unwrap();

        let mut dense_d = vec![0.0f32; lattice.len()];
        let mut dense_valid = vec![false; lattice.len()];
        let [nx, ny, _] = lattice.dims;
        for k in 0..blocks.len() {
            let [ix, iy, iz] = blocks.node_index(k / 512, k % 512);
            if blocks.in_lattice([ix, iy, iz]) {
                let j = (iz * ny + iy) * nx + ix;
                dense_d[j] = d[k];
                dense_valid[j] = valid[k];
            }
        }
        let dense = MarchingCubes::new().extract(&lattice, &dense_d, &dense_valid, &MeshParams::default()).unwrap();
        assert!(dense.num_triangles() > 500, "seed {seed}");
        assert_same_mesh(&sparse, &dense, &format!("seed {seed} keep {keep}"));
        if keep == 1.0 && seed == 0 {
            // Nothing removed but 3 % of the nodes: still many closed pieces.
            assert!(sparse.num_triangles() > 2000);
        }
    }
}

/// One camera 1 m in front of a wall at z = 2 (world), 8 × 6 pixels.
fn wall_view(depth: f32) -> View {
    let k = Intrinsics::new(8.0, 8.0, 3.5, 2.5, 8, 6).unwrap();
    let cam = Camera::look_at(k, Point3::new(0.0, 0.0, 1.0), Point3::new(0.0, 0.0, 2.0), Vector3::y()).unwrap();
    let mut d = vec![depth; 48];
    d[0] = 0.0;
    d[1] = f32::NAN;
    View::new(cam, d, DescriptorMap::new(1, 1, 1, vec![0.0]).unwrap(), InstanceMasks::labels(vec![0; 48], 1).unwrap())
        .unwrap()
}

#[test]
fn bounds_are_the_box_of_the_back_projected_readings() {
    let view = wall_view(1.0);
    let b =
        Bounds::from_views(std::slice::from_ref(&view), &BoundsParams { margin_m: 0.0, ..Default::default() }).unwrap();
    // Brute force: back-project every reading.
    let cam = view.camera();
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for (i, &z) in view.depth_m().iter().enumerate() {
        if !(z.is_finite() && z > 0.0) {
            continue;
        }
        let (u, v) = ((i % 8) as f64, (i / 8) as f64);
        let (dir, s) = cam.pixel_ray_in_world(u, v);
        let p = cam.center_in_world() + dir * (z as f64 * s);
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    for a in 0..3 {
        // 1 mm of padding on every side (a flat wall still gives a box).
        assert!((b.min_m[a] as f64 - (lo[a] - 1e-3)).abs() < 1e-5, "axis {a}: {b:?} vs {lo:?}");
        assert!((b.max_m[a] as f64 - (hi[a] + 1e-3)).abs() < 1e-5, "axis {a}: {b:?} vs {hi:?}");
    }
    let with_margin = Bounds::from_views(std::slice::from_ref(&view), &BoundsParams::default()).unwrap();
    assert!((with_margin.min_m[0] - (lo[0] as f32 - 0.02)).abs() < 1e-5);
    // A depth cap below the wall leaves nothing: an error that says so.
    let none =
        Bounds::from_views(std::slice::from_ref(&view), &BoundsParams { max_depth_m: 0.9, ..Default::default() });
    let message = none.unwrap_err().to_string();
    assert!(message.contains("no depth readings within [0, 0.9] m"), "{message}");
    assert!(Bounds::from_views(&[view], &BoundsParams { margin_m: -1.0, ..Default::default() }).is_err());
}

#[test]
fn readings_outside_the_depth_range_are_no_readings() {
    let view = wall_view(1.0);
    let x = [[0.0f32, 0.0, 1.99]];
    let base = Field::new(vec![view.clone()], FieldParams::default()).unwrap().geometry(&x).unwrap();
    assert!(base.valid[0] && (base.d[0] - 0.01).abs() < 1e-5);
    for (min, max, seen) in [(0.0, 1.0, true), (1.0, 2.0, true), (0.0, 0.99, false), (1.01, f64::INFINITY, false)] {
        let p = FieldParams { min_depth_m: min, max_depth_m: max, ..FieldParams::default() };
        let field = Field::new(vec![view.clone()], p).unwrap();
        assert_eq!(field.geometry(&x).unwrap().valid[0], seen, "range [{min}, {max}]");
        assert_eq!(field.reference(&[[0.0, 0.0, 1.99]])[0].valid, seen, "reference, range [{min}, {max}]");
    }
    for (min, max) in [(-1.0, 2.0), (2.0, 1.0), (1.0, 1.0), (f64::NAN, 2.0), (0.0, f64::NAN)] {
        let p = FieldParams { min_depth_m: min, max_depth_m: max, ..FieldParams::default() };
        let e = Field::new(vec![view.clone()], p).unwrap_err().to_string();
        assert!(e.contains("max_depth_m") && e.contains("min_depth_m"), "{e}");
    }
}

/// With a depth range, the fast path still equals the reference, and the
/// range does change the answer somewhere.
#[test]
fn depth_range_fast_path_equals_the_reference() {
    let scene = random_scene(11, 3, DepthInterp::Bilinear, 3000);
    let mut depths: Vec<f32> = scene
        .field
        .views()
        .iter()
        .flat_map(|v| v.depth_m().iter().copied())
        .filter(|d| d.is_finite() && *d > 0.0)
        .collect();
    depths.sort_by(f32::total_cmp);
    let (lo, hi) = (depths[depths.len() / 10] as f64, depths[depths.len() * 8 / 10] as f64);
    let params = FieldParams { min_depth_m: lo, max_depth_m: hi, ..*scene.field.params() };
    let field = Field::new(scene.field.views().to_vec(), params).unwrap();
    let fast = field.geometry(&scene.points).unwrap();
    let full = scene.field.geometry(&scene.points).unwrap();
    let pts: Vec<[f64; 3]> = scene.points.iter().map(|&p| to_f64(p)).collect();
    let reference = field.reference(&pts);
    let mut changed = 0;
    for (n, r) in reference.iter().enumerate() {
        assert_eq!(fast.valid[n], r.valid, "point {n}");
        if r.valid {
            assert!((fast.d[n] as f64 - r.d).abs() < 1e-5, "point {n}: {} vs {}", fast.d[n], r.d);
        }
        changed += usize::from(fast.valid[n] != full.valid[n] || fast.d[n] != full.d[n]);
    }
    assert!(changed > 100, "the range changed only {changed} points");
}

#[test]
fn sizes_beyond_the_budgets_are_errors_that_say_what_they_would_need() {
    // Dense: 5 × 5 × 3 m at 1 mm is 7.5·10¹⁰ nodes.
    let e = Grid::new([0.0; 3], [5.0, 5.0, 3.0], 0.001).unwrap_err().to_string();
    assert!(e.contains("`step`") && e.contains("5000 × 5000 × 3000") && e.contains("BlockGrid"), "{e}");
    // Sparse: a budget of 10 blocks.
    let field = Field::new(w1_views(2, 0).unwrap(), FieldParams::default()).unwrap();
    let params = BlockParams { max_blocks: 10, ..Default::default() };
    let e = BlockGrid::around_readings(&field, &w1_bounds(), &params).unwrap_err().to_string();
    assert!(e.contains("`max_blocks`") && e.contains("budget of 10"), "{e}");
    // The block lattice itself: 1 km³ at 1 mm.
    let huge = Bounds::new([0.0; 3], [99.0, 99.0, 99.0]).unwrap();
    let e = BlockGrid::around_readings(&field, &huge, &BlockParams { step_m: 0.001, ..Default::default() })
        .unwrap_err()
        .to_string();
    assert!(e.contains("`step`") && e.contains("blocks"), "{e}");
    for bad in [0.0, -1.0, f32::NAN] {
        assert!(
            BlockGrid::around_readings(&field, &w1_bounds(), &BlockParams { step_m: bad, ..Default::default() })
                .is_err()
        );
    }
}

/// Every block the readings need is allocated: the allocation equals a brute
/// force over every node of the dense lattice that could hold `d < 0`.
#[test]
fn allocated_blocks_cover_every_node_inside_the_surface() {
    covered_nodes_inside(&Field::new(w1_views(2, 0).unwrap(), FieldParams::default()).unwrap(), 0.008);
    // With a noise truncation μ_i = max(μ, 0.1·z²): about 10 cm at 1 m, so
    // nodes up to ~10 cm behind a reading (three 4 mm blocks) are seen and
    // need their blocks.
    let noise = d3fields_core::NoiseTruncation { k: 1.0, sigma_0_m: 0.0, sigma_per_m2: 0.1 };
    let params = FieldParams { noise_truncation: Some(noise), ..FieldParams::default() };
    covered_nodes_inside(&Field::new(w1_views(2, 0).unwrap(), params).unwrap(), 0.004);
}

fn covered_nodes_inside(field: &Field, step_m: f32) {
    let bounds = w1_bounds();
    let blocks = BlockGrid::around_readings(field, &bounds, &BlockParams { step_m, ..Default::default() }).unwrap();
    let grid = bounds.grid(step_m).unwrap();
    let g = field.geometry(&grid.points()).unwrap();
    let [nx, ny, _] = grid.dims;
    let mut inside = 0;
    for (k, (&d, &v)) in g.d.iter().zip(&g.valid).enumerate() {
        if v && d < 0.0 {
            inside += 1;
            let (ix, iy, iz) = (k % nx, k / nx % ny, k / (nx * ny));
            let c = [ix / 8, iy / 8, iz / 8].map(|c| c as u32);
            assert!(blocks.find(c).is_some(), "node {:?} (d = {d}) is in no allocated block", grid.node(ix, iy, iz));
        }
    }
    assert!(inside > 1000, "{inside}");
    eprintln!("{inside} nodes inside, noise truncation {:?}", field.params().noise_truncation.is_some());
}

mod room {
    use d3fields_core::mesh::{Evaluation, Surface, SurfaceParams};
    use d3fields_core::room::{DepthNoise, Room, RoomParams};
    use d3fields_core::{Bounds, Field, FieldParams};

    use super::assert_same_mesh;

    fn room_field(noise: &DepthNoise, mu: f64) -> (Room, Vec<d3fields_core::Camera>, Field) {
        let room = Room::new(&RoomParams { channels: 2, ..RoomParams::default() }).unwrap();
        let cameras = room.cameras(640, 480).unwrap();
        let views = room.views(&cameras, noise, 3).unwrap();
        (room, cameras, Field::new(views, FieldParams { mu, ..FieldParams::default() }).unwrap())
    }

    /// On a 1 × 1 × 1 m crop of the noisy room around the table's corner,
    /// the sparse mesh is the dense mesh.
    #[test]
    fn sparse_equals_dense_on_a_crop_of_the_noisy_room() {
        let (_, _, field) = room_field(&DepthNoise::default(), 0.018);
        let bounds = Bounds::new([-0.9, -0.6, 0.0], [0.1, 0.4, 1.0]).unwrap();
        let params = SurfaceParams { step_m: 0.006, bounds: Some(bounds), ..SurfaceParams::default() };
        let sparse = Surface::extract(&field, &params).unwrap();
        let dense = Surface::extract(&field, &SurfaceParams { evaluation: Evaluation::Dense, ..params }).unwrap();
        assert!(dense.mesh.num_triangles() > 20_000, "{} triangles", dense.mesh.num_triangles());
        assert!(sparse.nodes_evaluated < dense.nodes_evaluated / 2, "{} nodes", sparse.nodes_evaluated);
        assert_same_mesh(&sparse.mesh, &dense.mesh, "room crop");
    }

    /// The whole room at 8 mm from its own bounds: vertices on the true
    /// surfaces (median within half a step, 95 % within a step) and the
    /// observed surface covered (99 % of samples within 1 cm of a vertex).
    #[test]
    fn room_mesh_lies_on_and_covers_the_true_surfaces() {
        let step = 0.008f32;
        let (room, cameras, field) = room_field(&DepthNoise::none(), 3.0 * f64::from(step));
        let s = Surface::extract(&field, &SurfaceParams { step_m: step, ..SurfaceParams::default() }).unwrap();
        let (lo, hi) = room.bounds_m();
        for a in 0..3 {
            // The data's bounds: the room's outer box seen from inside, within μ + step + 1 mm.
            assert!(f64::from(s.bounds.min_m[a]) >= lo[a] - 0.04 && f64::from(s.bounds.max_m[a]) <= hi[a] + 0.04);
        }
        let mut dist: Vec<f64> =
            s.mesh.positions_in_world.iter().map(|p| room.distance_to_surface(p.map(f64::from))).collect();
        dist.sort_by(f64::total_cmp);
        let (median, p95) = (dist[dist.len() / 2], dist[dist.len() * 95 / 100]);
        eprintln!("{} vertices: median {:.2} mm, p95 {:.2} mm", dist.len(), median * 1e3, p95 * 1e3);
        assert!(median <= f64::from(step) / 2.0 && p95 <= f64::from(step), "median {median}, p95 {p95}");

        // Coverage: nearest vertex of each true sample, by hashing vertices into 1 cm cells.
        let cell = 0.01;
        let key = |p: [f64; 3]| p.map(|v| (v / cell).floor() as i64);
        let mut cells: std::collections::HashMap<[i64; 3], Vec<[f64; 3]>> = std::collections::HashMap::new();
        for p in &s.mesh.positions_in_world {
            let p = p.map(f64::from);
            cells.entry(key(p)).or_default().push(p);
        }
        let samples = room.sample_observed_surface(&cameras, 20_000, 9).unwrap();
        let covered = samples
            .iter()
            .filter(|q| {
                let k = key(**q);
                (-1..=1).any(|dx| {
                    (-1..=1).any(|dy| {
                        (-1..=1).any(|dz| {
                            cells.get(&[k[0] + dx, k[1] + dy, k[2] + dz]).is_some_and(|ps| {
                                ps.iter().any(|p| (0..3).map(|a| (p[a] - q[a]).powi(2)).sum::<f64>() <= cell * cell)
                            })
                        })
                    })
                })
            })
            .count();
        let fraction = covered as f64 / samples.len() as f64;
        eprintln!("coverage within 1 cm: {:.2} %", fraction * 100.0);
        assert!(fraction >= 0.99, "{fraction}");
    }
}

#[test]
fn block_marching_cubes_rejects_bad_inputs_naming_them() {
    let lattice = Grid::new([0.0; 3], [0.2; 3], 0.01).unwrap();
    let blocks = BlockGrid::from_blocks(lattice, &[0, 1]).unwrap();
    let mut d = vec![0.5f32; blocks.len()];
    let valid = vec![true; blocks.len()];
    d[700] = f32::NAN;
    let e = BlockMarchingCubes::new().extract(&blocks, &d, &valid, &MeshParams::default()).unwrap_err().to_string();
    assert!(e.contains("node 700") && e.contains("`d`"), "{e}");
    let e = BlockMarchingCubes::new().extract(&blocks, &d[..10], &valid, &MeshParams::default()).unwrap_err();
    assert!(e.to_string().contains("`d`"), "{e}");
    let e = BlockMarchingCubes::new().extract(&blocks, &d, &valid, &MeshParams { iso_m: f32::NAN }).unwrap_err();
    assert!(e.to_string().contains("iso_m"), "{e}");
    assert!(BlockGrid::from_blocks(lattice, &[27]).unwrap_err().to_string().contains("outside the lattice"));
}

/// Bilinear depth mixes a near plate's edge readings with a background beyond
/// the bounds: the mixed depths behind the edge lie inside the bounds, so the
/// blocks there are needed although some of the four readings are outside.
#[test]
fn bilinear_edges_against_a_far_background_are_allocated() {
    use d3fields_core::synthetic::{AxisBox, RenderSpec, Tabletop};
    // A 0.3 m plate 1 m from a camera looking down −z, and a background wall 1.6 m away.
    let plate = AxisBox { min: [-0.15, -0.15, -0.02], max: [0.15, 0.15, 0.0] };
    let wall = AxisBox { min: [-5.0, -5.0, -0.7], max: [5.0, 5.0, -0.6] };
    let scene = Tabletop::with_boxes(f64::NAN, vec![plate, wall], 1, 0);
    let k = Intrinsics::new(200.0, 200.0, 79.5, 59.5, 160, 120).unwrap();
    let cam = Camera::look_at(k, Point3::new(0.0, 0.0, 1.0), Point3::origin(), Vector3::y()).unwrap();
    let view = scene.render(&cam, &RenderSpec { grid_rows: 3, grid_cols: 4, color: false }).unwrap();
    let params = FieldParams { depth_interp: DepthInterp::Bilinear, mu: 0.05, ..FieldParams::default() };
    let field = Field::new(vec![view], params).unwrap();
    // The bounds end 0.4 m behind the plate, 0.2 m in front of the wall.
    let bounds = Bounds::new([-0.3, -0.3, -0.4], [0.3, 0.3, 0.05]).unwrap();
    let surface = SurfaceParams { step_m: 0.01, bounds: Some(bounds), ..SurfaceParams::default() };
    let sparse = Surface::extract(&field, &surface).unwrap();
    let dense = Surface::extract(&field, &SurfaceParams { evaluation: Evaluation::Dense, ..surface }).unwrap();
    assert!(dense.mesh.num_triangles() > 500, "{} triangles", dense.mesh.num_triangles());
    assert_same_mesh(&sparse.mesh, &dense.mesh, "plate against a far wall, bilinear");
    // Every node the field puts inside the surface is in an allocated block.
    let blocks =
        BlockGrid::around_readings(&field, &bounds, &BlockParams { step_m: 0.01, ..Default::default() }).unwrap();
    let grid = bounds.grid(0.01).unwrap();
    let g = field.geometry(&grid.points()).unwrap();
    let [nx, ny, _] = grid.dims;
    let mut behind_the_edge = 0;
    for (k, (&d, &v)) in g.d.iter().zip(&g.valid).enumerate() {
        let (ix, iy, iz) = (k % nx, k / nx % ny, k / (nx * ny));
        if v && d < 0.0 {
            let p = grid.node(ix, iy, iz);
            behind_the_edge += usize::from(p[2] < -0.1);
            let c = [ix / 8, iy / 8, iz / 8].map(|c| c as u32);
            assert!(blocks.find(c).is_some(), "node {p:?} (d = {d}) is in no allocated block");
        }
    }
    assert!(behind_the_edge > 0, "no mixed depths behind the plate's edge: the scene does not test them");
}
