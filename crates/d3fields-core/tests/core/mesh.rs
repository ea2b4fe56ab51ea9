//! Mesh extraction: marching cubes on exact signed distances and on the
//! fused field of analytic scenes (a sphere and a box seen by 4 views).

use d3fields_core::mesh::{MarchingCubes, Mesh, MeshParams, VertexAttributes, VertexOutputs};
use d3fields_core::synthetic::{AxisBox, RenderSpec, Sphere, Tabletop};
use d3fields_core::{Camera, Field, FieldParams, Grid, Intrinsics, View};
use nalgebra::{Point3, Vector3};

/// Four cameras at the vertices of a tetrahedron around the origin,
/// `distance` away, 640×480 at f = 1000 px per metre of distance (about 1 mm
/// pixels at the origin); scenes put a "room" sphere of radius 3 m around
/// them so that every ray has a background reading.
fn tetra_views(scene: &Tabletop, distance: f64) -> Vec<View> {
    let f = 1000.0 * distance;
    let k = Intrinsics::new(f, f, 319.5, 239.5, 640, 480).unwrap();
    let s = distance / 3f64.sqrt();
    let spec = RenderSpec { grid_rows: 12, grid_cols: 16, color: true };
    [(1.0, 1.0, 1.0), (1.0, -1.0, -1.0), (-1.0, 1.0, -1.0), (-1.0, -1.0, 1.0)]
        .iter()
        .map(|&(x, y, z)| {
            let cam = Camera::look_at(k, Point3::new(s * x, s * y, s * z), Point3::origin(), Vector3::z()).unwrap();
            scene.render(&cam, &spec).unwrap()
        })
        .collect()
}

fn room() -> Sphere {
    Sphere { center: [0.0; 3], radius: 3.0 }
}

struct Reconstruction {
    mesh: Mesh,
    attributes: VertexAttributes,
    step: f32,
}

/// The W1 step (4 mm) on a 0.32 m cube around the origin.
///
/// The truncation μ trades closure against accuracy: a node just inside the
/// surface is valid only if some view sees it less than μ behind the surface
/// along its ray (≈ step / cos θ at incidence θ), while projective distances
/// of views that see a point occluded (near box edges) or see past it (near
/// silhouettes) bias the zero crossing by a fraction of μ. Measured at
/// μ = 2 cm (the default): the sphere mesh is closed with 98.5 % of vertices
/// within step/2; the box mesh is closed with 78 % (10 cm box) or 87 % (20 cm).
fn reconstruct(scene: &Tabletop, distance: f64, mu: f64) -> Reconstruction {
    let field = Field::new(tetra_views(scene, distance), FieldParams { mu, ..FieldParams::default() }).unwrap();
    let step = 0.004;
    let grid = Grid::new([-0.16; 3], [0.16; 3], step).unwrap();
    let g = field.geometry(&grid.points()).unwrap();
    let mesh = MarchingCubes::new().extract(&grid, &g.d, &g.valid, &MeshParams::default()).unwrap();
    let attributes = VertexAttributes::evaluate(&field, &mesh, &VertexOutputs::default()).unwrap();
    Reconstruction { mesh, attributes, step }
}

fn fraction(values: impl Iterator<Item = bool>) -> f64 {
    let (mut yes, mut all) = (0usize, 0usize);
    for v in values {
        yes += usize::from(v);
        all += 1;
    }
    yes as f64 / all.max(1) as f64
}

#[test]
fn exact_sphere_sdf_gives_a_closed_accurate_mesh() {
    let grid = Grid::new([-0.5; 3], [0.5; 3], 0.02).unwrap();
    let r = 0.31f32;
    let d: Vec<f32> = grid.points().iter().map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - r).collect();
    let mesh = MarchingCubes::new().extract(&grid, &d, &vec![true; d.len()], &MeshParams::default()).unwrap();
    assert!(mesh.open_edges().is_empty());
    // Linear interpolation of an exact SDF: error ~ step² / r.
    for p in &mesh.positions_in_world {
        let e = ((p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - r).abs();
        assert!(e < 0.002, "{p:?}: {e}");
    }
    // Triangles face outwards (towards d > 0).
    for n in mesh.face_normals_at_vertices().iter().zip(&mesh.positions_in_world) {
        let (n, p) = n;
        assert!(n[0] * p[0] + n[1] * p[1] + n[2] * p[2] > 0.0);
    }
    // Euler characteristic of a sphere: V − E + F = 2 (E = 3F/2 when closed).
    let (v, f) = (mesh.num_vertices() as i64, mesh.num_triangles() as i64);
    assert_eq!(v - 3 * f / 2 + f, 2);
}

#[test]
fn cells_with_an_invalid_corner_are_skipped() {
    let grid = Grid::new([-0.5; 3], [0.5; 3], 0.05).unwrap();
    let points = grid.points();
    let d: Vec<f32> = points.iter().map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 0.3).collect();
    // Unobserved half-space x > 0.01 (and garbage values there).
    let valid: Vec<bool> = points.iter().map(|p| p[0] <= 0.01).collect();
    let d: Vec<f32> = d.iter().zip(&valid).map(|(&d, &v)| if v { d } else { f32::NAN }).collect();
    let mesh = MarchingCubes::new().extract(&grid, &d, &valid, &MeshParams::default()).unwrap();
    assert!(mesh.num_triangles() > 0);
    assert!(mesh.positions_in_world.iter().all(|p| p[0] <= 0.01 + 1e-6));
    assert!(!mesh.open_edges().is_empty(), "the cut leaves a boundary, not a wall");
    // Wrong lengths and non-finite valid values are errors, not panics.
    assert!(MarchingCubes::new().extract(&grid, &d[1..], &valid, &MeshParams::default()).is_err());
    let mut bad = d.clone();
    bad[0] = f32::INFINITY;
    assert!(MarchingCubes::new().extract(&grid, &bad, &vec![true; d.len()], &MeshParams::default()).is_err());
}

#[test]
fn sphere_seen_by_four_views() {
    let r = 0.07;
    let scene = Tabletop::with_boxes(f64::NAN, vec![], 8, 1)
        .with_spheres(vec![Sphere { center: [0.003, -0.002, 0.001], radius: r }, room()]);
    // Cameras 1.5 m away, μ = 1.6 cm.
    let rec = reconstruct(&scene, 1.5, 0.016);
    let c = [0.003f32, -0.002, 0.001];
    let dist = |p: &[f32; 3]| {
        (((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt() - r as f32).abs()
    };
    assert!(rec.mesh.num_vertices() > 1000, "{} vertices", rec.mesh.num_vertices());
    let within = fraction(rec.mesh.positions_in_world.iter().map(|p| dist(p) <= 0.5 * rec.step));
    assert!(within >= 0.99, "{:.4} of vertices within step/2", within);
    assert!(rec.mesh.open_edges().is_empty(), "{} open edges", rec.mesh.open_edges().len());
    // Normals along ∇d point out of the sphere.
    let aligned = fraction(rec.attributes.normals_in_world.iter().zip(&rec.mesh.positions_in_world).map(|(n, p)| {
        let o = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
        let l = (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt();
        (n[0] * o[0] + n[1] * o[1] + n[2] * o[2]) / l > 0.9
    }));
    assert!(aligned >= 0.95, "{aligned:.3} of normals within 25° of the true normal");
    // The sphere is label 1 (no boxes); most vertices carry it.
    let labelled = fraction(rec.attributes.instances.iter().map(|&l| l == 1));
    assert!(labelled >= 0.95, "{labelled:.3}");
    assert_eq!(rec.attributes.features.len(), rec.mesh.num_vertices() * 8);
    assert_eq!(rec.attributes.color.len(), rec.mesh.num_vertices() * 3);
}

#[test]
fn box_seen_by_four_views() {
    // A 20 cm box off the grid nodes, cameras 0.6 m away, μ = 1 cm.
    let b = AxisBox { min: [-0.103, -0.098, -0.0987], max: [0.097, 0.102, 0.1013] };
    let scene = Tabletop::with_boxes(f64::NAN, vec![b], 8, 2).with_spheres(vec![room()]);
    let rec = reconstruct(&scene, 0.6, 0.01);
    let dist = |p: &[f32; 3]| {
        let q: [f64; 3] = std::array::from_fn(|a| {
            let (c, h) = ((b.min[a] + b.max[a]) / 2.0, (b.max[a] - b.min[a]) / 2.0);
            (p[a] as f64 - c).abs() - h
        });
        let outside = q.iter().map(|v| v.max(0.0).powi(2)).sum::<f64>().sqrt();
        (outside + q.iter().cloned().fold(f64::NEG_INFINITY, f64::max).min(0.0)).abs()
    };
    let within = fraction(rec.mesh.positions_in_world.iter().map(|p| dist(p) <= 0.5 * rec.step as f64));
    assert!(within >= 0.99, "{:.4} of vertices within step/2", within);
    assert!(rec.mesh.open_edges().is_empty(), "{} open edges", rec.mesh.open_edges().len());
}

#[test]
fn degenerate_grids_are_errors_or_empty() {
    let grid = Grid { min: [0.0; 3], step: 0.1, dims: [0, 3, 3] };
    let mesh = MarchingCubes::new().extract(&grid, &[], &[], &MeshParams::default()).unwrap();
    assert_eq!(mesh.num_vertices(), 0);
    let grid = Grid { min: [0.0; 3], step: f32::NAN, dims: [2, 2, 2] };
    assert!(MarchingCubes::new().extract(&grid, &[0.0; 8], &[true; 8], &MeshParams::default()).is_err());
    // A single-layer grid has no cells.
    let grid = Grid { min: [0.0; 3], step: 0.1, dims: [4, 4, 1] };
    let d: Vec<f32> = (0..16).map(|k| k as f32 - 7.5).collect();
    assert_eq!(
        MarchingCubes::new().extract(&grid, &d, &[true; 16], &MeshParams::default()).unwrap().num_triangles(),
        0
    );
}
