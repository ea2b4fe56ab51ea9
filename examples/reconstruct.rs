//! Reconstruction end to end: views → field → mesh → vertex attributes and
//! PCA colours (the basis fitted on a seeded subset of vertices, every vertex
//! coloured through the projected field) → PLY, PNG and MCAP files.
//!
//! ```text
//! cargo run --release --example reconstruct [-- DATA_DIR] [--bounds X0,Y0,Z0,X1,Y1,Z1 | --auto-bounds]
//!     [--step M] [--mu M] [--noise-k K] [--depth-sigma S0,S2] [--smooth-depth] [--min-depth M] [--max-depth M]
//!     [--depth-scale S] [--frame T] [--dense] [--out DIR]
//! cargo run --release --example reconstruct -- --ros2 BAG.mcap [--world-frame F] [--frame-index N] [...]
//! ```
//!
//! Without a folder: the seeded synthetic W1 tabletop (4 views 480×640,
//! 48×64×384 synthetic descriptors) in the W1 box (x ∈ [−0.4, 0.4), y ∈
//! [−0.4, 0.3), z ∈ [−0.2, 0.02) m). With a folder in the reference layout
//! (`camera_<i>/{color,depth}/<t>.png`, `camera_extrinsics.npy`,
//! `camera_params.npy`; depth in millimetres unless `--depth-scale` says
//! otherwise, as Open3D's `depth_scale`): its first frame (or `--frame`), with
//! the colour stand-in descriptor and no segmentation, in the box of its
//! readings (`--auto-bounds`, the default there). The surface is evaluated on
//! blocks around the readings (`--dense`: every node of the box); step 4 mm
//! and μ = 0.02 m by default. With `--ros2`: synchronised frame N (default
//! 0) of a rosbag2 MCAP recording (see `d3fields_core::ros2`), extrinsics in
//! frame F of its tf tree (default `world`), the colour stand-in descriptor,
//! no segmentation, the box of its readings unless `--bounds` is given.
//! `--noise-k K` (and `--depth-sigma S0,S2`) turns on the noise truncation
//! μ_i = max(μ, K·σ(z)), σ(z) = S0 + S2·z² ([`d3fields_core::NoiseTruncation`],
//! default K = 3, σ = 0.5 mm + 0.5 mm·z²): far, noisy readings keep one sheet.
//! `--smooth-depth` replaces each reading whose σ(z) exceeds 4 mm by a plane
//! fitted to its neighbours on the same surface over a window that grows with
//! σ(z) ([`d3fields_core::depth_smoothing`]); its time counts in `surface`.
//!
//! Writes into `out/` (or `--out`): `mesh_pca.ply`, `mesh_instances.ply`,
//! `pca.bin`, `view_<i>_{rgb,depth,labels,pca}.png`, `mesh_pca_render.png`
//! (an offscreen render from camera 0) and `scene.mcap`. Errors are printed as
//! one sentence, with exit code 1.
//!
//! `scene.mcap`, opened in Foxglove: per camera the colour and depth images
//! (`/camera_<i>/color/image`, `/camera_<i>/depth/image`, Image panels), the
//! calibrations and the `world → camera_<i>_optical` transforms (`/tf`), so
//! the 3D panel draws the camera frusta; and on `/field/mesh` one
//! vertex-coloured triangle list (entity `scene_pca`, PCA colours) in `world`.
//! That is the only copy of the geometry in the file (no point cloud of the
//! same vertices). Foxglove's triangle-list schema stores points and colours
//! as f64 (24 bytes a point and 32 a colour before protobuf framing), so a
//! mesh of more than 500 000 triangles is logged decimated by vertex
//! clustering ([`d3fields_core::mesh::decimate_to`]: cells grown from an
//! area estimate until at most that many triangles remain; the 4 mm room's
//! 13.7 M triangles became 0.21 M on 26 mm cells, a 5 MB file); the `mcap`
//! line says which. The full mesh is in the PLYs.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use d3fields_core::association::{AssociationParams, ViewSegmentation, associate};
use d3fields_core::dataset::{DEFAULT_DEPTH_SCALE, ReferenceLayout, color_descriptor};
use d3fields_core::depth_smoothing::DepthSmoothing;
use d3fields_core::export::png::{save_rgb, save_view_pngs};
use d3fields_core::export::{RenderParams, render_mesh};
use d3fields_core::mesh::{Evaluation, Surface, SurfaceParams, VertexOutputs, VertexPca, VertexPcaParams, decimate_to};
use d3fields_core::pca::to_u8;
use d3fields_core::ply::{MeshAttributes, save_mesh};
use d3fields_core::record::Recorder;
use d3fields_core::synthetic::{label_color, w1_grid, w1_views};
use d3fields_core::{Bounds, Camera, Field, FieldParams, InstanceMasks, Intrinsics, NoiseTruncation, View};

type AnyError = Box<dyn std::error::Error>;

/// The most triangles `scene.mcap`'s mesh holds; a larger mesh is logged
/// decimated by vertex clustering ([`decimate_to`]) and kept whole in the PLYs.
const MCAP_MAX_TRIANGLES: usize = 500_000;

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Where the surface is meshed.
enum BoundsChoice {
    /// The synthetic scene's W1 box, or the data's box for a folder.
    Default,
    /// The box of the readings.
    Auto,
    /// Given on the command line.
    Given(Bounds),
}

struct Args {
    data: Option<PathBuf>,
    bounds: BoundsChoice,
    step_m: f32,
    field: FieldParams,
    depth_scale: f64,
    frame: Option<String>,
    dense: bool,
    out: PathBuf,
    ros2: Option<Ros2Source>,
    /// `--smooth-depth`: every view's depth smoothed before the field.
    smooth_depth: Option<DepthSmoothing>,
}

/// `--ros2 BAG [--world-frame F] [--frame-index N]`.
struct Ros2Source {
    bag: PathBuf,
    world_frame: String,
    frame_index: usize,
}

/// Synchronised frame `frame_index` of a rosbag2 recording as views, and a
/// description of it.
fn ros2_views(src: &Ros2Source) -> Result<(Vec<View>, String), AnyError> {
    use d3fields_core::ros2::{Bag, SyncParams};
    let bag = Bag::open(&src.bag)?;
    let params = SyncParams { world_frame: src.world_frame.clone(), ..SyncParams::default() };
    let frames = bag.synced_frames(params.tolerance_ns);
    let frame = frames.get(src.frame_index).ok_or_else(|| {
        format!("{}: no frame {} ({} synchronised frames)", src.bag.display(), src.frame_index, frames.len())
    })?;
    let views = bag.frame_views(frame, &params, &color_descriptor, None)?;
    let names: Vec<String> = bag.cameras().into_iter().map(|c| c.topics.name).collect();
    let what = format!(
        "{} frame {} (t = {} ns, cameras {}, world frame `{}`)",
        src.bag.display(),
        src.frame_index,
        frame.stamp_ns,
        names.join(" "),
        src.world_frame
    );
    Ok((views, what))
}

fn number<T: std::str::FromStr>(flag: &str, value: Option<String>) -> Result<T, AnyError> {
    let v = value.ok_or_else(|| format!("{flag} needs a value"))?;
    v.parse().map_err(|_| format!("{flag} {v} is not a number").into())
}

fn parse_args() -> Result<Args, AnyError> {
    // --noise-k and --depth-sigma, in either order.
    let mut noise = NoiseTruncation::default();
    let mut noise_set = false;
    let mut smooth = false;
    let mut args = Args {
        data: None,
        bounds: BoundsChoice::Default,
        step_m: SurfaceParams::default().step_m,
        field: FieldParams::default(),
        depth_scale: DEFAULT_DEPTH_SCALE,
        frame: None,
        dense: false,
        out: PathBuf::from("out"),
        ros2: None,
        smooth_depth: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        match a.as_str() {
            "--bounds" => {
                let v = it.next().ok_or("--bounds needs X0,Y0,Z0,X1,Y1,Z1")?;
                let b: Vec<f32> = v
                    .split(',')
                    .map(|x| x.trim().parse::<f32>())
                    .collect::<Result<_, _>>()
                    .map_err(|_| format!("--bounds {v} is not six comma-separated numbers"))?;
                if b.len() != 6 {
                    return Err(format!("--bounds needs six numbers X0,Y0,Z0,X1,Y1,Z1, got {}", b.len()).into());
                }
                args.bounds = BoundsChoice::Given(Bounds::new([b[0], b[1], b[2]], [b[3], b[4], b[5]])?);
            }
            "--auto-bounds" => args.bounds = BoundsChoice::Auto,
            "--step" => args.step_m = number("--step", it.next())?,
            "--mu" => args.field.mu = number("--mu", it.next())?,
            "--noise-k" => {
                noise.k = number("--noise-k", it.next())?;
                noise_set = true;
            }
            "--depth-sigma" => {
                let v = it.next().ok_or("--depth-sigma needs SIGMA_0_M,SIGMA_PER_M2")?;
                let s: Vec<f64> = v
                    .split(',')
                    .map(|x| x.trim().parse())
                    .collect::<Result<_, _>>()
                    .map_err(|_| format!("--depth-sigma {v} is not two comma-separated numbers"))?;
                let [s0, s2] = s[..] else {
                    return Err(
                        format!("--depth-sigma needs two numbers SIGMA_0_M,SIGMA_PER_M2, got {}", s.len()).into()
                    );
                };
                (noise.sigma_0_m, noise.sigma_per_m2, noise_set) = (s0, s2, true);
            }
            "--min-depth" => args.field.min_depth_m = number("--min-depth", it.next())?,
            "--max-depth" => args.field.max_depth_m = number("--max-depth", it.next())?,
            "--depth-scale" => args.depth_scale = number("--depth-scale", it.next())?,
            "--frame" => args.frame = Some(it.next().ok_or("--frame needs a frame name")?),
            "--dense" => args.dense = true,
            "--smooth-depth" => smooth = true,
            "--bilinear" => args.field.depth_interp = d3fields_core::DepthInterp::Bilinear,
            "--ros2" => {
                let bag = PathBuf::from(it.next().ok_or("--ros2 needs a bag (.mcap)")?);
                args.ros2 = Some(Ros2Source { bag, world_frame: "world".into(), frame_index: 0 });
            }
            "--world-frame" | "--frame-index" if args.ros2.is_none() => {
                return Err(format!("{a} needs --ros2 BAG before it").into());
            }
            "--world-frame" => {
                let f = it.next().ok_or("--world-frame needs a frame id")?;
                if let Some(r) = args.ros2.as_mut() {
                    r.world_frame = f;
                }
            }
            "--frame-index" => {
                let n = number("--frame-index", it.next())?;
                if let Some(r) = args.ros2.as_mut() {
                    r.frame_index = n;
                }
            }
            "--out" => args.out = PathBuf::from(it.next().ok_or("--out needs a folder")?),
            "-h" | "--help" => {
                println!(
                    "usage: reconstruct [DATA_DIR] [--bounds X0,Y0,Z0,X1,Y1,Z1 | --auto-bounds] [--step M] [--mu M] \
                     [--noise-k K] [--depth-sigma S0,S2] [--smooth-depth] [--min-depth M] [--max-depth M] \
                     [--depth-scale S] [--frame T] [--dense] [--out DIR] [--ros2 BAG [--world-frame F] [--frame-index N]]\n\
                     --noise-k K: truncation max(mu, K·sigma(z)) with sigma(z) = S0 + S2·z² metres \
                     (--depth-sigma, default 0.0005,0.0005); without either flag, mu everywhere\n\
                     --smooth-depth: readings whose sigma(z) exceeds 4 mm replaced by a plane fitted to their \
                     neighbours on the same surface"
                );
                std::process::exit(0);
            }
            flag if flag.starts_with("--") => return Err(format!("unknown option {flag} (see --help)").into()),
            dir if args.data.is_none() => args.data = Some(PathBuf::from(dir)),
            extra => return Err(format!("one data folder only; {extra} is a second one").into()),
        }
    }
    if noise_set {
        args.field.noise_truncation = Some(noise);
    }
    if smooth {
        let d = DepthSmoothing::default();
        args.smooth_depth = Some(DepthSmoothing { sigma_0_m: noise.sigma_0_m, sigma_per_m2: noise.sigma_per_m2, ..d });
    }
    if args.ros2.is_some() && matches!(args.bounds, BoundsChoice::Default) {
        args.bounds = BoundsChoice::Auto;
    }
    Ok(args)
}

/// The peak resident memory of this process, MiB (Linux; `None` elsewhere).
fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

fn main() -> ExitCode {
    match parse_args().and_then(|args| run(&args)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: &Args) -> Result<(), AnyError> {
    let out = args.out.as_path();
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let total = Instant::now();

    let t = Instant::now();
    let (views, source): (Vec<View>, String) = match &args.data {
        _ if args.ros2.is_some() => ros2_views(args.ros2.as_ref().ok_or("no --ros2 source")?)?,
        Some(dir) => {
            let data = ReferenceLayout::open(dir)?.with_depth_scale(args.depth_scale)?;
            let frame = match &args.frame {
                Some(f) => f.clone(),
                None => data.frames()?.into_iter().next().ok_or_else(|| {
                    format!("{}: no frames (no .png files in camera_0/color)", dir.join("camera_0").display())
                })?,
            };
            (data.load_frame(&frame, &color_descriptor, None)?, format!("{} frame {frame}", dir.display()))
        }
        None => (w1_views(384, 0)?, "synthetic W1 tabletop (seed 0, 384 channels)".into()),
    };
    println!("load        {:8.1} ms  {} views of {source}", ms(t), views.len());

    // Smoothing the depth counts in the surface's time.
    let t = Instant::now();
    let views = match &args.smooth_depth {
        Some(s) => {
            let smoothed = views.iter().map(|v| s.apply(v)).collect::<Result<Vec<_>, _>>()?;
            println!("smooth      {:8.1} ms  depth of {} views (counted in surface)", ms(t), smoothed.len());
            smoothed
        }
        None => views,
    };
    let field = Field::new(views, args.field)?;
    let bounds = match (&args.bounds, &args.data) {
        (BoundsChoice::Given(b), _) => Some(*b),
        (BoundsChoice::Default, None) => {
            let g = w1_grid();
            Some(Bounds::new(g.min, std::array::from_fn(|a| g.min[a] + g.dims[a] as f32 * g.step))?)
        }
        (BoundsChoice::Auto, _) | (BoundsChoice::Default, Some(_)) => None,
    };
    let evaluation = if args.dense { Evaluation::Dense } else { Evaluation::Sparse };
    let params = SurfaceParams { step_m: args.step_m, bounds, evaluation, ..SurfaceParams::default() };
    let surface = Surface::extract(&field, &params)?;
    let (b, mesh) = (surface.bounds, &surface.mesh);
    println!(
        "surface     {:8.1} ms  {} nodes ({} blocks) in [{:.3}, {:.3}, {:.3}]–[{:.3}, {:.3}, {:.3}] m at {} m: \
         {} vertices, {} triangles",
        ms(t),
        surface.nodes_evaluated,
        surface.blocks,
        b.min_m[0],
        b.min_m[1],
        b.min_m[2],
        b.max_m[0],
        b.max_m[1],
        b.max_m[2],
        args.step_m,
        mesh.num_vertices(),
        mesh.num_triangles()
    );
    if let Some(reason) = surface.empty_reason(&field) {
        return Err(format!("the mesh is empty: {reason}").into());
    }

    // PCA colours without the wide pass: the basis from 4 096 vertices' full
    // descriptors, then normals, masks and the 3 projected channels at every vertex.
    let t = Instant::now();
    // The field's colour at the vertices is written nowhere, and with a single
    // instance channel every vertex is background (instance 0): neither is computed.
    let outputs = VertexOutputs { color: false, masks: field.instances() > 1, ..VertexOutputs::default() };
    let colored = VertexPca::evaluate(&field, mesh, &outputs, &VertexPcaParams::default())?;
    let (attrs, pca, pca_colors) = (&colored.attributes, &colored.pca, &colored.colors);
    pca.save(out.join("pca.bin"))?;
    println!(
        "attributes  {:8.1} ms  normals, {} instance channels; PCA of {} channels fitted on {} vertices, \
         3 projected channels at every vertex",
        ms(t),
        field.instances(),
        field.channels(),
        colored.fit_vertices.len()
    );

    let t = Instant::now();
    let instance_colors: Vec<[u8; 3]> = if attrs.instances.is_empty() {
        vec![to_u8(label_color(0)); mesh.num_vertices()]
    } else {
        attrs.instances.iter().map(|&l| to_u8(label_color(l))).collect()
    };
    save_mesh(
        out.join("mesh_pca.ply"),
        &mesh.positions_in_world,
        &mesh.triangles,
        MeshAttributes { normals: Some(&attrs.normals_in_world), colors: Some(pca_colors) },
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
        save_view_pngs(out, &format!("view_{i}"), v, Some(pca))?;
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
        pca_colors,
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
    // One copy of the geometry: the mesh, decimated above MCAP_MAX_TRIANGLES (the full one is in the PLY).
    let t_decimate = Instant::now();
    let decimated = decimate_to(mesh, pca_colors, MCAP_MAX_TRIANGLES)?;
    let (shown, shown_colors, what) = match &decimated {
        Some(d) => {
            (&d.mesh, &d.colors[..], format!("decimated on {:.1} mm cells in {:.1} ms", d.cell_m * 1e3, ms(t_decimate)))
        }
        None => (mesh, &pca_colors[..], "full".to_string()),
    };
    rec.log_mesh(t_ns, "scene_pca", &shown.positions_in_world, &shown.triangles, shown_colors)?;
    rec.finish()?;
    println!(
        "mcap        {:8.1} ms  mesh {what}: {} vertices, {} triangles",
        ms(t),
        shown.num_vertices(),
        shown.num_triangles()
    );
    match peak_rss_mib() {
        Some(mib) => {
            println!("total       {:8.1} ms; peak memory {mib:.0} MiB; outputs in {}", ms(total), out.display())
        }
        None => println!("total       {:8.1} ms; outputs in {}", ms(total), out.display()),
    }
    Ok(())
}
