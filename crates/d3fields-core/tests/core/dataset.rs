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

/// Frame names must be one plain path component, for the writer and the
/// reader: `../../escaped` used to write outside `root`.
#[test]
fn frame_names_stay_inside_the_root() {
    let dir = temp_dir("layout_names");
    let root = dir.join("root");
    let views = views();
    for t in ["../../escaped", "../x", "a/b", "a\\b", "", ".", "..", "nul\0"] {
        let err = write_frame(&root, t, &views).unwrap_err().to_string();
        assert!(err.contains("frame") && err.contains("not a plain file name"), "{t:?}: {err}");
    }
    assert!(!dir.exists(), "nothing may be written for a bad frame name");
    write_frame(&root, "0", &views).unwrap();
    let data = ReferenceLayout::open(&root).unwrap();
    for t in ["../0", "../../root/camera_0/color/0", ""] {
        assert!(data.load_frame(t, &color_descriptor, None).is_err(), "{t:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Depth the 16-bit millimetre PNG cannot hold is an error naming the value
/// and the range (it used to be written as 0, "no reading"); 65.535 m is
/// still written, and missing readings stay 0.
#[test]
fn depth_beyond_the_png_range_is_an_error() {
    let dir = temp_dir("layout_far");
    let view = views().remove(0);
    let far = |d: f32| {
        let mut depth = view.depth_m().to_vec();
        depth[7] = d;
        depth[8] = f32::NAN;
        View::new(view.camera().clone(), depth, view.descriptors().clone(), view.masks().clone())
            .unwrap()
            .with_color(view.color().unwrap().to_vec())
            .unwrap()
    };
    for d in [65.536f32, 70.0, 1e9] {
        let err = write_frame(&dir, "0", &[far(d)]).unwrap_err().to_string();
        assert!(err.contains(&format!("pixel 7 is {d} m")) && err.contains("0 to 65.535 m"), "{err}");
        assert!(!dir.exists(), "nothing may be written when a view fails");
    }
    write_frame(&dir, "0", &[far(65.535)]).unwrap();
    let loaded = ReferenceLayout::open(&dir).unwrap().load_frame("0", &color_descriptor, None).unwrap();
    assert_eq!((loaded[0].depth_m()[7], loaded[0].depth_m()[8]), (65.535, 0.0));
    std::fs::remove_dir_all(&dir).ok();
}

/// CRC-32 of PNG chunks (ISO 3309), bit by bit: for patching a header.
fn crc32(bytes: &[u8]) -> u32 {
    let mut c = 0xffff_ffffu32;
    for &b in bytes {
        c ^= u32::from(b);
        for _ in 0..8 {
            c = if c & 1 != 0 { 0xedb8_8320 ^ (c >> 1) } else { c >> 1 };
        }
    }
    !c
}

/// A valid PNG whose IHDR claims `w × h`: the reader refuses it from the
/// header (a limit, and what the file's bytes can hold) before allocating.
#[test]
fn png_header_claiming_a_huge_size_is_an_error() {
    use d3fields_core::dataset::{decode_color_png, decode_depth_png};
    let mut png = Vec::new();
    image::RgbImage::from_raw(2, 2, vec![7; 12])
        .unwrap()
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
    assert_eq!(decode_color_png(&png, &"c.png").unwrap().0, 2);
    let claim = |w: u32, h: u32| {
        let mut p = png.clone();
        // Signature (8), length (4), "IHDR" (4), then width and height.
        p[16..20].copy_from_slice(&w.to_be_bytes());
        p[20..24].copy_from_slice(&h.to_be_bytes());
        let crc = crc32(&p[12..29]);
        p[29..33].copy_from_slice(&crc.to_be_bytes());
        p
    };
    let err = decode_color_png(&claim(60_000, 60_000), &"c.png").unwrap_err().to_string();
    assert!(err.contains("c.png") && err.contains("60000×60000") && err.contains("limit"), "{err}");
    let err = decode_color_png(&claim(4000, 4000), &"c.png").unwrap_err().to_string();
    assert!(err.contains("more than its") && err.contains("bytes can hold"), "{err}");
    let err = decode_depth_png(&claim(4000, 4000), &"d.png", 4000, 4000, 1000.0).unwrap_err().to_string();
    assert!(err.contains("d.png") && err.contains("bytes can hold"), "{err}");
}

/// A version-2 `.npy` file of 16 zero bytes of data whose header dict is
/// `{'descr': DESCR, 'fortran_order': False, 'shape': SHAPE, }`, padded
/// with `pad` spaces (then to 64 bytes, as NumPy writes it).
fn npy_file(descr: &str, shape: &str, pad: usize) -> Vec<u8> {
    let mut header = format!("{{'descr': {descr}, 'fortran_order': False, 'shape': {shape}, }}{}", " ".repeat(pad));
    while !(12 + header.len() + 1).is_multiple_of(64) {
        header.push(' ');
    }
    header.push('\n');
    let mut b = b"\x93NUMPY\x02\x00".to_vec();
    b.extend_from_slice(&(header.len() as u32).to_le_bytes());
    b.extend_from_slice(header.as_bytes());
    b.extend_from_slice(&[0; 16]);
    b
}

/// An `.npy` header claiming more values than the file holds (or than the
/// limit) is an error before anything is allocated.
#[test]
fn npy_header_claiming_a_huge_shape_is_an_error() {
    use d3fields_core::npy::{parse_f64, parse_floats};
    let npy = |shape: &str| npy_file("'<f8'", shape, 0);
    assert_eq!(parse_floats(&npy("(2,)"), &"a.npy").unwrap(), (vec![2], vec![0.0, 0.0]));
    let err = parse_floats(&npy("(1000000000000,)"), &"a.npy").unwrap_err().to_string();
    assert!(err.contains("a.npy") && err.contains("[1000000000000]") && err.contains("limit"), "{err}");
    let err = parse_floats(&npy("(1000, 1000)"), &"a.npy").unwrap_err().to_string();
    assert!(err.contains("8000000 bytes of data") && err.contains("only"), "{err}");
    let err = parse_floats(&npy("(4294967296, 4294967296, 4294967296)"), &"a.npy").unwrap_err().to_string();
    assert!(err.contains("limit"), "{err}");
    assert!(parse_f64(&npy("(4, 4)"), &"a.npy", &[4, 4]).is_err());
    // A version-2 header whose u32 length claims 2 GB (found by the fuzzer:
    // npyz allocated it).
    let mut v2 = b"\x93NUMPY\x02\x00".to_vec();
    v2.extend_from_slice(&0x7b5e_0000u32.to_le_bytes());
    v2.extend_from_slice(b"{'descr'");
    let err = parse_floats(&v2, &"a.npy").unwrap_err().to_string();
    assert!(err.contains("header claims 2069757952 bytes"), "{err}");
}

/// A header nesting brackets deeper than `MAX_HEADER_NESTING` is refused
/// before npyz parses it (its parser backtracks exponentially in the depth:
/// 24 deep took 30 s, found by fuzzing), and so is one longer than NumPy's
/// 10 000-byte limit; a structured dtype (nesting 3) still reads as far as
/// npyz does.
#[test]
fn npy_header_nesting_and_length_are_bounded() {
    use d3fields_core::npy::{MAX_HEADER_BYTES, MAX_HEADER_NESTING, parse_floats};
    let npy = |descr: &str, pad: usize| npy_file(descr, "(2,)", pad);
    assert_eq!(parse_floats(&npy("'<f8'", 0), &"a.npy").unwrap(), (vec![2], vec![0.0, 0.0]));
    let deep = |d: usize| format!("{}'<f8'{}", "[".repeat(d), "]".repeat(d));
    // The message is this crate's check, which runs before npyz parses
    // (the parse of 200 levels would not end).
    let err = parse_floats(&npy(&deep(200), 0), &"a.npy").unwrap_err().to_string();
    assert!(err.contains("a.npy") && err.contains("nests brackets 201 deep"), "{err}");
    let err = parse_floats(&npy(&deep(MAX_HEADER_NESTING - 1), 0), &"a.npy").unwrap_err().to_string();
    assert!(!err.contains("nests brackets"), "{err}");
    let err = parse_floats(&npy("[('a', '<f8', (2,))]", 0), &"a.npy").unwrap_err().to_string();
    assert!(!err.contains("nests brackets") && !err.contains("limit"), "{err}");
    let err = parse_floats(&npy("'<f8'", MAX_HEADER_BYTES), &"a.npy").unwrap_err().to_string();
    assert!(err.contains("more than the limit of 10000"), "{err}");
}
