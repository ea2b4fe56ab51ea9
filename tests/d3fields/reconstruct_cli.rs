//! The `reconstruct` example as a user meets it: on a folder in the reference
//! layout it meshes the data's bounds; every failure is one readable sentence
//! on stderr with exit code 1, never a Debug dump or a panic.
//!
//! It runs the real executable, `target/debug/examples/reconstruct`, which
//! `make test-rust` builds first (`cargo build --example reconstruct`).

use std::path::PathBuf;
use std::process::Command;

use d3fields_core::dataset::write_frame;
use d3fields_core::synthetic::{RenderSpec, Tabletop, corner_cameras};

fn reconstruct() -> PathBuf {
    // target/<profile>/deps/d3fields-<hash> → target/<profile>/examples/reconstruct
    let exe = std::env::current_exe().unwrap();
    let profile_dir = exe.parent().and_then(|d| d.parent()).unwrap();
    profile_dir.join("examples").join(format!("reconstruct{}", std::env::consts::EXE_SUFFIX))
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("d3fields_cli_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs the CLI; returns (exit code, stdout, stderr).
fn run(args: &[&str]) -> (i32, String, String) {
    let exe = reconstruct();
    assert!(
        exe.is_file(),
        "{} is missing: run `cargo build --example reconstruct` first (make test-rust does)",
        exe.display()
    );
    let out = Command::new(exe).args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

/// One readable sentence: `error: …` on one line, no Rust Debug syntax.
fn assert_sentence(stderr: &str, contains: &str) {
    let line = stderr.trim();
    assert!(line.starts_with("error: ") && !line.contains('\n'), "not one error line: {stderr:?}");
    assert!(!line.contains(" {") && !line.contains("InvalidValue") && !line.contains("panicked"), "{line}");
    assert!(line.contains(contains), "{line:?} does not mention {contains:?}");
}

#[test]
fn a_folder_is_meshed_in_its_own_bounds() {
    let data = temp_dir("data");
    // A small tabletop seen by the four corner cameras, 80 × 60, written in the reference layout.
    let scene = Tabletop::new(2, 1);
    let spec = RenderSpec { grid_rows: 6, grid_cols: 8, color: true };
    let views: Vec<_> =
        corner_cameras(80, 60, 80.0, 0.8, 0.6).unwrap().iter().map(|c| scene.render(c, &spec).unwrap()).collect();
    write_frame(&data, "0", &views).unwrap();
    let out = temp_dir("out");
    let (code, stdout, stderr) =
        run(&[data.to_str().unwrap(), "--step", "0.01", "--max-depth", "1.5", "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let surface = stdout.lines().find(|l| l.starts_with("surface")).unwrap();
    assert!(surface.contains("blocks") && !surface.contains(" 0 vertices"), "{surface}");
    assert!(out.join("mesh_pca.ply").is_file());

    // Bounds that hold no reading: the mesh is empty, and the CLI says why.
    let (code, _, stderr) = run(&[data.to_str().unwrap(), "--bounds", "5,5,5,6,6,6", "--out", out.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert_sentence(&stderr, "no readings");
    // Bad values name the argument.
    let (code, _, stderr) = run(&[data.to_str().unwrap(), "--step", "-1", "--out", out.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert_sentence(&stderr, "`step`");
    let (code, _, stderr) = run(&[data.to_str().unwrap(), "--bounds", "1,1,1,0,2,2", "--out", out.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert_sentence(&stderr, "bounds");
    let (code, _, stderr) = run(&[data.to_str().unwrap(), "--depth-scale", "0", "--out", out.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert_sentence(&stderr, "depth_scale");
    // The noise-aware flags run (σ ≤ 4 mm at 1 m: the smoothing changes
    // nothing, so the surface is the plain one), and bad ones are named.
    let (code, plain, _) = run(&[data.to_str().unwrap(), "--step", "0.01", "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0);
    let (code, noisy, stderr) = run(&[
        data.to_str().unwrap(),
        "--step",
        "0.01",
        "--noise-k",
        "3",
        "--smooth-depth",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{noisy}\n{stderr}");
    assert!(noisy.lines().any(|l| l.starts_with("smooth")), "{noisy}");
    let vertices =
        |s: &str| s.lines().find(|l| l.starts_with("surface")).map(|l| l.split(": ").last().map(str::to_owned));
    assert_eq!(vertices(&plain), vertices(&noisy), "3σ ≤ μ at these depths: the same mesh");
    let (code, _, stderr) = run(&[data.to_str().unwrap(), "--noise-k", "-1", "--out", out.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert_sentence(&stderr, "noise_truncation.k");
    let (code, _, stderr) = run(&[data.to_str().unwrap(), "--depth-sigma", "0.001", "--out", out.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert_sentence(&stderr, "--depth-sigma");
    // A depth PNG of the wrong size names the file.
    std::fs::copy(data.join("camera_0/color/0.png"), data.join("camera_1/depth/0.png")).unwrap();
    let (code, _, stderr) = run(&[data.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert_sentence(&stderr, "camera_1/depth/0.png");
}

#[test]
fn folders_without_data_are_named() {
    let (code, _, stderr) = run(&["/nonexistent/d3fields"]);
    assert_eq!(code, 1);
    assert_sentence(&stderr, "/nonexistent/d3fields");
    let empty = temp_dir("empty");
    let (code, _, stderr) = run(&[empty.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert_sentence(&stderr, "camera_0");
    std::fs::create_dir_all(empty.join("camera_0/color")).unwrap();
    let (code, _, stderr) = run(&[empty.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert_sentence(&stderr, "no frames");
    let (code, _, stderr) = run(&["--frobnicate"]);
    assert_eq!(code, 1);
    assert_sentence(&stderr, "--frobnicate");
}
