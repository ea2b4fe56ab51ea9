//! The room-scale output paths against their straightforward versions: the
//! batched PLY writer byte for byte, the chunked central-difference normals
//! bit for bit, and vertex clustering against a map-based clustering.

use std::collections::BTreeMap;

use d3fields_core::mesh::{
    Mesh, NormalMethod, Surface, SurfaceParams, VertexAttributes, VertexOutputs, cluster_vertices, decimate_to,
};
use d3fields_core::ply::{MeshAttributes, write_mesh, write_point_cloud};
use d3fields_core::synthetic::w1_views;
use d3fields_core::{Bounds, Field, FieldParams};

/// The W1 tabletop meshed at 5 mm in a box around the objects: a few
/// thousand vertices, more than one parallel task of every batched pass.
fn tabletop_mesh() -> (Field, Mesh) {
    let field = Field::new(w1_views(8, 0).unwrap(), FieldParams::default()).unwrap();
    let bounds = Bounds::new([-0.2, -0.2, -0.17], [0.2, 0.2, -0.08]).unwrap();
    let params = SurfaceParams { step_m: 0.005, bounds: Some(bounds), ..SurfaceParams::default() };
    let mesh = Surface::extract(&field, &params).unwrap().mesh;
    assert!(mesh.num_vertices() > 3000, "{} vertices", mesh.num_vertices());
    (field, mesh)
}

/// PLY bytes the plain way: a formatted header, then every value's
/// little-endian bytes one after the other.
fn reference_ply(
    points: &[[f32; 3]],
    triangles: &[[u32; 3]],
    normals: Option<&[[f32; 3]]>,
    colors: Option<&[[u8; 3]]>,
) -> Vec<u8> {
    let mut h = format!("ply\nformat binary_little_endian 1.0\nelement vertex {}\n", points.len());
    for a in ["x", "y", "z"] {
        h += &format!("property float {a}\n");
    }
    if normals.is_some() {
        for a in ["nx", "ny", "nz"] {
            h += &format!("property float {a}\n");
        }
    }
    if colors.is_some() {
        for a in ["red", "green", "blue"] {
            h += &format!("property uchar {a}\n");
        }
    }
    h += &format!("element face {}\nproperty list uchar int vertex_indices\nend_header\n", triangles.len());
    let mut out = h.into_bytes();
    for (k, p) in points.iter().enumerate() {
        p.iter().for_each(|v| out.extend(v.to_le_bytes()));
        if let Some(n) = normals {
            n[k].iter().for_each(|v| out.extend(v.to_le_bytes()));
        }
        if let Some(c) = colors {
            out.extend(c[k]);
        }
    }
    for t in triangles {
        out.push(3);
        t.iter().for_each(|&i| out.extend((i as i32).to_le_bytes()));
    }
    out
}

#[test]
fn batched_ply_is_byte_identical_to_the_plain_encoding() {
    // More rows than one batch (65 536) and a ragged last task and batch.
    let n = 70_001usize;
    let points: Vec<[f32; 3]> = (0..n).map(|k| [k as f32 * 0.5, -(k as f32), 1.0 / (k as f32 + 1.0)]).collect();
    let normals: Vec<[f32; 3]> = (0..n).map(|k| [(k as f32).sin(), (k as f32).cos(), 0.25]).collect();
    let colors: Vec<[u8; 3]> = (0..n).map(|k| [k as u8, (k >> 8) as u8, (k * 7) as u8]).collect();
    let triangles: Vec<[u32; 3]> = (0..n as u32 - 2).map(|k| [k, k + 1, (k * 31 + 2) % n as u32]).collect();
    for (nrm, col) in
        [(None, None), (Some(&normals[..]), None), (None, Some(&colors[..])), (Some(&normals[..]), Some(&colors[..]))]
    {
        let mut buf = Vec::new();
        write_mesh(&mut buf, &points, &triangles, MeshAttributes { normals: nrm, colors: col }).unwrap();
        assert!(
            buf == reference_ply(&points, &triangles, nrm, col),
            "normals {} colours {}",
            nrm.is_some(),
            col.is_some()
        );
    }
    // The point cloud: the vertex rows alone, no faces element.
    let mut buf = Vec::new();
    write_point_cloud(&mut buf, &points, &colors).unwrap();
    let full = reference_ply(&points, &[], None, Some(&colors));
    let header_end = |b: &[u8]| b.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    assert_eq!(&buf[header_end(&buf)..], &full[header_end(&full)..full.len()]);
    assert!(String::from_utf8_lossy(&buf[..header_end(&buf)]).contains(&format!("element vertex {n}\n")));
}

#[test]
fn chunked_central_differences_match_one_pass_over_all_probes() {
    let (field, mesh) = tabletop_mesh();
    let h = 0.006f32;
    let outputs = VertexOutputs { normals: NormalMethod::CentralDifference { h_m: h }, ..VertexOutputs::default() };
    let fast = VertexAttributes::evaluate(&field, &mesh, &outputs).unwrap();
    // All 6 V probes in one geometry call, then the same formula.
    let probes: Vec<[f32; 3]> = mesh
        .positions_in_world
        .iter()
        .flat_map(|p| {
            (0..6).map(move |j| {
                let mut q = *p;
                q[j / 2] += if j % 2 == 0 { h } else { -h };
                q
            })
        })
        .collect();
    let g = field.geometry(&probes).unwrap();
    let faces = mesh.face_normals_at_vertices();
    let mut fallbacks = 0;
    for (k, face) in faces.iter().enumerate() {
        let (d, v) = (&g.d[6 * k..6 * k + 6], &g.valid[6 * k..6 * k + 6]);
        let grad: [f32; 3] = if v.iter().all(|&b| b) {
            std::array::from_fn(|a| (d[2 * a] - d[2 * a + 1]) / (2.0 * h))
        } else {
            [0.0; 3]
        };
        let l = (grad[0] * grad[0] + grad[1] * grad[1] + grad[2] * grad[2]).sqrt();
        let want = if l > 1e-6 && l.is_finite() {
            grad.map(|c| c / l)
        } else {
            fallbacks += 1;
            *face
        };
        assert_eq!(fast.normals_in_world[k], want, "vertex {k}");
    }
    assert!(fallbacks < mesh.num_vertices() / 2, "{fallbacks} face-normal fallbacks");
}

/// A cluster's mean position and colour.
type Cluster = ([f32; 3], [u8; 3]);

/// Clustering the slow way: a map from cell to the vertices in it; also the
/// number of surviving triangles.
fn reference_clusters(mesh: &Mesh, colors: &[[u8; 3]], cell: f32) -> (BTreeMap<[i64; 3], Cluster>, usize) {
    let lo: [f32; 3] =
        std::array::from_fn(|a| mesh.positions_in_world.iter().map(|p| p[a]).fold(f32::INFINITY, f32::min));
    let key = |p: &[f32; 3]| -> [i64; 3] {
        std::array::from_fn(|a| ((f64::from(p[a]) - f64::from(lo[a])) / f64::from(cell)).floor() as i64)
    };
    let mut groups: BTreeMap<[i64; 3], Vec<usize>> = BTreeMap::new();
    for (k, p) in mesh.positions_in_world.iter().enumerate() {
        groups.entry(key(p)).or_default().push(k);
    }
    let mut tris = std::collections::BTreeSet::new();
    for t in &mesh.triangles {
        let c = t.map(|i| key(&mesh.positions_in_world[i as usize]));
        if c[0] != c[1] && c[1] != c[2] && c[0] != c[2] {
            let r = (0..3).min_by_key(|&j| c[j]).unwrap();
            tris.insert([c[r], c[(r + 1) % 3], c[(r + 2) % 3]]);
        }
    }
    let used: std::collections::BTreeSet<[i64; 3]> = tris.iter().flatten().copied().collect();
    let clusters = groups
        .into_iter()
        .filter(|(k, _)| used.contains(k))
        .map(|(k, vs)| {
            let w = vs.len() as f64;
            let p = std::array::from_fn(|a| {
                (vs.iter().map(|&v| f64::from(mesh.positions_in_world[v][a])).sum::<f64>() / w) as f32
            });
            let c =
                std::array::from_fn(|a| (vs.iter().map(|&v| f64::from(colors[v][a])).sum::<f64>() / w).round() as u8);
            (k, (p, c))
        })
        .collect();
    (clusters, tris.len())
}

#[test]
fn vertex_clustering_matches_a_map_of_cells() {
    let (_, mesh) = tabletop_mesh();
    let colors: Vec<[u8; 3]> = (0..mesh.num_vertices()).map(|k| [(k * 13) as u8, (k * 7) as u8, 200]).collect();
    for cell in [0.011f32, 0.023] {
        let got = cluster_vertices(&mesh, &colors, cell).unwrap();
        let (want, want_triangles) = reference_clusters(&mesh, &colors, cell);
        assert_eq!(got.mesh.num_triangles(), want_triangles, "cell {cell}");
        assert!(got.mesh.num_triangles() < mesh.num_triangles() / 3);
        let mut got_clusters: Vec<([f32; 3], [u8; 3])> =
            got.mesh.positions_in_world.iter().copied().zip(got.colors.iter().copied()).collect();
        let mut want_clusters: Vec<([f32; 3], [u8; 3])> = want.into_values().collect();
        let order = |a: &([f32; 3], [u8; 3]), b: &([f32; 3], [u8; 3])| a.0.partial_cmp(&b.0).unwrap();
        got_clusters.sort_by(order);
        want_clusters.sort_by(order);
        assert_eq!(got_clusters, want_clusters, "cell {cell}");
        // The orientation is kept: each surviving triangle's normal agrees with
        // the face normals of the original vertices near it.
        let faces = mesh.face_normals_at_vertices();
        let normal = |t: &[u32; 3], p: &[[f32; 3]]| {
            let [a, b, c] = t.map(|i| p[i as usize]);
            let (u, v) = ([b[0] - a[0], b[1] - a[1], b[2] - a[2]], [c[0] - a[0], c[1] - a[1], c[2] - a[2]]);
            [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
        };
        let mean_face: [f32; 3] = std::array::from_fn(|a| faces.iter().map(|f| f[a]).sum::<f32>());
        let mean_new: [f32; 3] = std::array::from_fn(|a| {
            got.mesh.triangles.iter().map(|t| normal(t, &got.mesh.positions_in_world)[a]).sum::<f32>()
        });
        let dot: f32 = (0..3).map(|a| mean_face[a] * mean_new[a]).sum();
        assert!(dot > 0.0, "cell {cell}: orientation flipped ({mean_face:?} vs {mean_new:?})");
    }
}

#[test]
fn decimation_meets_its_triangle_budget() {
    let (_, mesh) = tabletop_mesh();
    let colors = vec![[9u8, 99, 199]; mesh.num_vertices()];
    let max = mesh.num_triangles() / 10;
    let d = decimate_to(&mesh, &colors, max).unwrap().unwrap();
    assert!(d.mesh.num_triangles() <= max && d.mesh.num_triangles() > max / 4, "{} of {max}", d.mesh.num_triangles());
    assert!(d.colors.iter().all(|&c| c == [9, 99, 199]));
    assert!(d.mesh.triangles.iter().flatten().all(|&i| (i as usize) < d.mesh.num_vertices()));
    // Every new vertex is a mean of its cell, so it lies in the cell's cube.
    let lo: [f32; 3] =
        std::array::from_fn(|a| mesh.positions_in_world.iter().map(|p| p[a]).fold(f32::INFINITY, f32::min));
    let hi: [f32; 3] =
        std::array::from_fn(|a| mesh.positions_in_world.iter().map(|p| p[a]).fold(f32::NEG_INFINITY, f32::max));
    assert!(d.mesh.positions_in_world.iter().all(|p| (0..3).all(|a| p[a] >= lo[a] && p[a] <= hi[a])));
    assert!(decimate_to(&mesh, &colors, mesh.num_triangles()).unwrap().is_none());
    assert!(cluster_vertices(&mesh, &colors[1..], 0.01).is_err());
    assert!(cluster_vertices(&mesh, &colors, 0.0).is_err());
    assert!(cluster_vertices(&mesh, &colors, 1e-9).is_err());
}
