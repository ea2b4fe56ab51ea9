//! Reconstruction end to end: views → field → mesh → vertex attributes →
//! PCA colours → PLY, PNG and MCAP files.
//!
//! `cargo run --release --example reconstruct [-- DATA_DIR]`
//!
//! Without an argument: the seeded synthetic W1 tabletop (4 views 480×640,
//! 48×64×384 synthetic descriptors). With a folder in the reference layout
//! (`camera_<i>/{color,depth}/<t>.png`, `camera_extrinsics.npy`,
//! `camera_params.npy`): its first frame, with the colour stand-in descriptor
//! and no segmentation. Both use the W1 grid (x ∈ [−0.4, 0.4), y ∈ [−0.4,
//! 0.3), z ∈ [−0.2, 0.02) m at 4 mm).
//!
//! Writes into `out/`: `mesh_pca.ply`, `mesh_instances.ply`, `pca.bin`,
//! `view_<i>_{rgb,depth,labels,pca}.png`, `mesh_pca_render.png` (an offscreen
//! render from camera 0) and `scene.mcap`.

use std::time::Instant;

use d3fields_core::association::{AssociationParams, ViewSegmentation, associate};
use d3fields_core::dataset::{ReferenceLayout, color_descriptor};
use d3fields_core::export::png::{save_rgb, save_view_pngs};
use d3fields_core::export::{RenderParams, render_mesh};
use d3fields_core::mesh::{MarchingCubes, MeshParams, VertexAttributes, VertexOutputs};
use d3fields_core::pca::{Pca, PcaParams, to_u8};
use d3fields_core::ply::{MeshAttributes, save_mesh};
use d3fields_core::record::Recorder;
use d3fields_core::synthetic::{label_color, w1_grid, w1_views};
use d3fields_core::{Camera, Field, FieldParams, InstanceMasks, Intrinsics, View};

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::path::Path::new("out");
    std::fs::create_dir_all(out)?;
    let total = Instant::now();

    let t = Instant::now();
    let (views, source): (Vec<View>, String) = match std::env::args().nth(1) {
        Some(dir) => {
            let data = ReferenceLayout::open(&dir)?;
            let frame = data.frames()?.into_iter().next().ok_or("no frames in camera_0/color")?;
            (data.load_frame(&frame, &color_descriptor, None)?, format!("{dir} frame {frame}"))
        }
        None => (w1_views(384, 0)?, "synthetic W1 tabletop (seed 0, 384 channels)".into()),
    };
    println!("load        {:8.1} ms  {} views of {source}", ms(t), views.len());

    let t = Instant::now();
    let field = Field::new(views, FieldParams::default())?;
    let grid = w1_grid();
    let points = grid.points();
    let g = field.geometry(&points)?;
    println!("geometry    {:8.1} ms  {} grid nodes", ms(t), points.len());

    let t = Instant::now();
    let mesh = MarchingCubes::new().extract(&grid, &g.d, &g.valid, &MeshParams::default())?;
    println!("mesh        {:8.1} ms  {} vertices, {} triangles", ms(t), mesh.num_vertices(), mesh.num_triangles());

    let t = Instant::now();
    let attrs = VertexAttributes::evaluate(&field, &mesh, &VertexOutputs::default())?;
    println!(
        "attributes  {:8.1} ms  normals, {} descriptor and {} instance channels",
        ms(t),
        attrs.channels,
        attrs.num_instances
    );

    let t = Instant::now();
    // Foreground = instance ≠ 0; real data without segmentation has none, so fit on all vertices.
    let has_fg = attrs.instances.iter().any(|&i| i != 0);
    let pca = if has_fg {
        Pca::fit_foreground(&attrs.features, attrs.channels, &attrs.instances, &PcaParams::default())?
    } else {
        Pca::fit(&attrs.features, attrs.channels, &PcaParams::default())?
    };
    let pca_colors = pca.colors(&attrs.features, has_fg.then_some(&attrs.instances[..]))?;
    pca.save(out.join("pca.bin"))?;
    println!("pca         {:8.1} ms", ms(t));

    let t = Instant::now();
    let instance_colors: Vec<[u8; 3]> = attrs.instances.iter().map(|&l| to_u8(label_color(l))).collect();
    save_mesh(
        out.join("mesh_pca.ply"),
        &mesh.positions_in_world,
        &mesh.triangles,
        MeshAttributes { normals: Some(&attrs.normals_in_world), colors: Some(&pca_colors) },
    )?;
    save_mesh(
        out.join("mesh_instances.ply"),
        &mesh.positions_in_world,
        &mesh.triangles,
        MeshAttributes { normals: Some(&attrs.normals_in_world), colors: Some(&instance_colors) },
    )?;
    println!("ply         {:8.1} ms", ms(t));

    let t = Instant::now();
    for (i, v) in field.views().iter().enumerate() {
        save_view_pngs(out, &format!("view_{i}"), v, Some(&pca))?;
    }
    // A half-resolution render of the PCA mesh from camera 0.
    let cam0 = field.views()[0].camera();
    let k = cam0.intrinsics();
    let small = Intrinsics::new(
        k.fx / 2.0,
        k.fy / 2.0,
        (k.cx + 0.5) / 2.0 - 0.5,
        (k.cy + 0.5) / 2.0 - 0.5,
        k.width / 2,
        k.height / 2,
    )?;
    let img = render_mesh(
        &Camera::new(small, *cam0.world_to_camera())?,
        &mesh.positions_in_world,
        &mesh.triangles,
        &pca_colors,
        &RenderParams::default(),
    )?;
    save_rgb(out.join("mesh_pca_render.png"), &img)?;
    println!("png         {:8.1} ms", ms(t));

    // Association of the views' labels (a no-op relabelling on the synthetic scene, whose ids already agree).
    let t = Instant::now();
    let labels: Vec<Vec<u16>> = field
        .views()
        .iter()
        .map(|v| match v.masks() {
            InstanceMasks::Labels { labels, .. } => labels.clone(),
            InstanceMasks::Probabilities { .. } => Vec::new(),
        })
        .collect();
    if labels.iter().all(|l| !l.is_empty()) {
        let segs: Vec<ViewSegmentation<'_>> = field
            .views()
            .iter()
            .zip(&labels)
            .map(|(v, l)| ViewSegmentation { camera: v.camera(), depth_m: v.depth_m(), labels: l, classes: &[] })
            .collect();
        let a = associate(&segs, &AssociationParams::default())?;
        println!(
            "association {:8.1} ms  {} consensus instances (views per instance {:?})",
            ms(t),
            a.num_instances - 1,
            &a.views_per_instance[1..]
        );
    }

    let t = Instant::now();
    let mut rec = Recorder::create(out.join("scene.mcap"))?;
    let t_ns = 1_700_000_000_000_000_000;
    rec.log_views(t_ns, field.views())?;
    rec.log_point_cloud(t_ns, &mesh.positions_in_world, &pca_colors)?;
    rec.log_mesh(t_ns, "scene_pca", &mesh.positions_in_world, &mesh.triangles, &pca_colors)?;
    rec.finish()?;
    println!("mcap        {:8.1} ms", ms(t));
    println!("total       {:8.1} ms; outputs in {}", ms(total), out.display());
    Ok(())
}
