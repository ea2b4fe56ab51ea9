//! The reference data layout: write synthetic views, load them back, and
//! check that missing or malformed files give errors naming the file.

use d3fields_core::View;
use d3fields_core::dataset::{ReferenceLayout, color_descriptor, write_frame};
use d3fields_core::synthetic::{RenderSpec, Tabletop};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::scenes::random_camera;

fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("d3fields_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn views() -> Vec<View> {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let scene = Tabletop::new(4, 5);
    (0..3)
        .map(|_| {
            scene.render(&random_camera(&mut rng), &RenderSpec { grid_rows: 6, grid_cols: 8, color: true }).unwrap()
        })
        .collect()
}

#[test]
fn write_then_load_round_trips() {
    let dir = temp_dir("layout");
    let views = views();
    write_frame(&dir, "0", &views).unwrap();
    write_frame(&dir, "12", &views).unwrap();
    let data = ReferenceLayout::open(&dir).unwrap();
    assert_eq!(data.num_cameras(), 3);
    assert_eq!(data.frames().unwrap(), vec!["0".to_string(), "12".to_string()]);
    let loaded = data.load_frame("12", &color_descriptor, None).unwrap();
    assert_eq!(loaded.len(), views.len());
    for (a, b) in views.iter().zip(&loaded) {
        assert_eq!(a.camera().intrinsics(), b.camera().intrinsics());
        let e = (a.camera().world_to_camera() - b.camera().world_to_camera()).abs().max();
        assert!(e < 1e-12, "extrinsics differ by {e}");
        for (&x, &y) in a.depth_m().iter().zip(b.depth_m()) {
            assert!((x - y).abs() <= 0.0005 + 1e-6, "depth {x} vs {y}");
        }
        for (&x, &y) in a.color().unwrap().iter().zip(b.color().unwrap()) {
            assert!((x - y).abs() <= 0.5 / 255.0 + 1e-6);
        }
        assert_eq!(b.descriptors().channels(), 3);
    }
    // Writing the loaded views again gives identical files.
    let dir2 = temp_dir("layout2");
    write_frame(&dir2, "12", &loaded).unwrap();
    for f in [
        "camera_1/color/12.png",
        "camera_1/depth/12.png",
        "camera_1/camera_extrinsics.npy",
        "camera_1/camera_params.npy",
    ] {
        assert_eq!(std::fs::read(dir.join(f)).unwrap(), std::fs::read(dir2.join(f)).unwrap(), "{f}");
    }
    std::fs::remove_dir_all(&dir).ok();
    std::fs::remove_dir_all(&dir2).ok();
}

#[test]
fn bad_files_are_named_in_errors() {
    let dir = temp_dir("layout_bad");
    write_frame(&dir, "0", &views()).unwrap();
    let data = ReferenceLayout::open(&dir).unwrap();
    let check = |file: &str| {
        let err = data.load_frame("0", &color_descriptor, None).unwrap_err().to_string();
        assert!(err.contains(file), "error `{err}` should name {file}");
    };
    // Missing depth image.
    let depth = dir.join("camera_1/depth/0.png");
    let saved = std::fs::read(&depth).unwrap();
    std::fs::remove_file(&depth).unwrap();
    check("camera_1/depth/0.png");
    // Colour image where depth should be (8-bit, not 16-bit).
    std::fs::copy(dir.join("camera_1/color/0.png"), &depth).unwrap();
    check("camera_1/depth/0.png");
    std::fs::write(&depth, saved).unwrap();
    // Extrinsics of the wrong shape (3 × 4).
    let ext = dir.join("camera_2/camera_extrinsics.npy");
    let saved = std::fs::read(&ext).unwrap();
    npyz_write(&ext, &[3, 4], &[0.0; 12]);
    check("camera_2/camera_extrinsics.npy");
    std::fs::write(&ext, saved).unwrap();
    // Intrinsics as float32.
    let par = dir.join("camera_0/camera_params.npy");
    let mut buf = Vec::new();
    {
        use npyz::WriterBuilder;
        let mut w = npyz::WriteOptions::new().default_dtype().shape(&[4]).writer(&mut buf).begin_nd().unwrap();
        w.extend([600.0f32, 600.0, 40.0, 30.0]).unwrap();
        w.finish().unwrap();
    }
    std::fs::write(&par, buf).unwrap();
    check("camera_0/camera_params.npy");
    // Not an npy file at all.
    std::fs::write(&par, b"garbage").unwrap();
    check("camera_0/camera_params.npy");
    assert!(ReferenceLayout::open(dir.join("nope")).is_err());
    std::fs::remove_dir_all(&dir).ok();
}

fn npyz_write(path: &std::path::Path, shape: &[u64], data: &[f64]) {
    use npyz::WriterBuilder;
    let mut buf = Vec::new();
    let mut w = npyz::WriteOptions::new().default_dtype().shape(shape).writer(&mut buf).begin_nd().unwrap();
    w.extend(data.iter().copied()).unwrap();
    w.finish().unwrap();
    std::fs::write(path, buf).unwrap();
}
