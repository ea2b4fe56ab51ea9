//! Every bad input gives a typed error, never a panic.

use d3fields_core::{
    Camera, Cotangents, DescriptorMap, Error, Field, FieldParams, Grid, InstanceMasks, Intrinsics, QueryOutputs, View,
};
use nalgebra::Matrix4;

fn k() -> Intrinsics {
    Intrinsics::new(10.0, 10.0, 3.5, 2.5, 8, 6).unwrap()
}

fn view() -> View {
    View::new(
        Camera::new(k(), Matrix4::identity()).unwrap(),
        vec![1.0; 48],
        DescriptorMap::new(3, 4, 2, vec![0.0; 24]).unwrap(),
        InstanceMasks::labels(vec![0; 48], 2).unwrap(),
    )
    .unwrap()
}

#[test]
fn bad_intrinsics() {
    for (fx, fy, cx, cy, w, h) in [
        (0.0, 1.0, 0.0, 0.0, 4, 4),
        (-1.0, 1.0, 0.0, 0.0, 4, 4),
        (f64::NAN, 1.0, 0.0, 0.0, 4, 4),
        (1.0, f64::INFINITY, 0.0, 0.0, 4, 4),
        (1.0, 1.0, f64::NAN, 0.0, 4, 4),
        (1.0, 1.0, 0.0, 0.0, 0, 4),
        (1.0, 1.0, 0.0, 0.0, 4, 0),
    ] {
        assert!(matches!(Intrinsics::new(fx, fy, cx, cy, w, h), Err(Error::InvalidIntrinsics { .. })));
    }
}

#[test]
fn bad_poses() {
    let mut scaled = Matrix4::identity();
    scaled[(0, 0)] = 1.01;
    let mut nan = Matrix4::identity();
    nan[(1, 3)] = f64::NAN;
    let mut reflect = Matrix4::identity();
    reflect[(2, 2)] = -1.0;
    let mut last_row = Matrix4::identity();
    last_row[(3, 0)] = 0.5;
    for (m, what) in [(scaled, "orthonormal"), (nan, "finite"), (reflect, "reflection"), (last_row, "last row")] {
        let e = Camera::new(k(), m).unwrap_err();
        assert!(matches!(e, Error::InvalidPose { .. }), "{what}: {e}");
    }
    assert!(Camera::look_at(k(), [0.0, 0.0, 1.0].into(), [0.0, 0.0, 1.0].into(), nalgebra::Vector3::z()).is_err());
    assert!(Camera::look_at(k(), [0.0, 0.0, 1.0].into(), [0.0, 0.0, 0.0].into(), nalgebra::Vector3::z()).is_err());
}

#[test]
fn bad_view_shapes_name_the_argument() {
    let cam = Camera::new(k(), Matrix4::identity()).unwrap();
    let desc = DescriptorMap::new(3, 4, 2, vec![0.0; 24]).unwrap();
    let masks = InstanceMasks::labels(vec![0; 48], 2).unwrap();
    let e = View::new(cam.clone(), vec![1.0; 47], desc.clone(), masks.clone()).unwrap_err();
    assert!(e.to_string().contains("depth") && e.to_string().contains("[6, 8]"), "{e}");
    let e = View::new(cam.clone(), vec![1.0; 48], desc.clone(), InstanceMasks::labels(vec![0; 40], 2).unwrap())
        .unwrap_err();
    assert!(e.to_string().contains("masks"), "{e}");
    let big = DescriptorMap::new(7, 4, 2, vec![0.0; 56]).unwrap();
    assert!(View::new(cam.clone(), vec![1.0; 48], big, masks.clone()).is_err());
    let e = view().with_color(vec![0.0; 10]).unwrap_err();
    assert!(e.to_string().contains("color"), "{e}");
    assert!(view().with_color(vec![f32::NAN; 144]).is_err());
    // C = 0, wrong element counts, non-finite descriptors, labels ≥ M.
    assert!(DescriptorMap::new(3, 4, 0, vec![]).is_err());
    assert!(DescriptorMap::new(3, 4, 2, vec![0.0; 23]).is_err());
    assert!(DescriptorMap::new(1, 1, 1, vec![f32::NAN]).is_err());
    assert!(InstanceMasks::labels(vec![0, 2], 2).is_err());
    assert!(InstanceMasks::labels(vec![0], 0).is_err());
    assert!(InstanceMasks::probabilities(1, 1, 2, vec![0.5]).is_err());
    assert!(InstanceMasks::probabilities(1, 1, 1, vec![f32::NAN]).is_err());
}

#[test]
fn bad_fields() {
    assert_eq!(Field::new(vec![], FieldParams::default()).unwrap_err(), Error::NoViews);
    for params in [
        FieldParams { mu: 0.0, ..Default::default() },
        FieldParams { mu: f64::NAN, ..Default::default() },
        FieldParams { delta: -1.0, ..Default::default() },
    ] {
        assert!(Field::new(vec![view()], params).is_err());
    }
    let cam = Camera::new(k(), Matrix4::identity()).unwrap();
    let other_c = View::new(
        cam.clone(),
        vec![1.0; 48],
        DescriptorMap::new(3, 4, 3, vec![0.0; 36]).unwrap(),
        InstanceMasks::labels(vec![0; 48], 2).unwrap(),
    )
    .unwrap();
    assert!(matches!(
        Field::new(vec![view(), other_c], FieldParams::default()),
        Err(Error::InconsistentViews { view: 1, .. })
    ));
    let other_m = View::new(
        cam,
        vec![1.0; 48],
        DescriptorMap::new(3, 4, 2, vec![0.0; 24]).unwrap(),
        InstanceMasks::labels(vec![0; 48], 3).unwrap(),
    )
    .unwrap();
    assert!(Field::new(vec![view(), other_m], FieldParams::default()).is_err());
    assert!(Field::new(vec![view(), view().with_f16_descriptors()], FieldParams::default()).is_err());
    assert!(Field::new(vec![view(), view().with_color(vec![0.0; 144]).unwrap()], FieldParams::default()).is_err());
    assert!(Field::new(vec![view(); 65], FieldParams::default()).is_err());
}

#[test]
fn bad_queries() {
    let field = Field::new(vec![view()], FieldParams::default()).unwrap();
    let e = field.geometry(&[[0.0, 0.0, 1.0], [f32::NAN, 0.0, 0.0]]).unwrap_err();
    assert!(e.to_string().contains("point 1"), "{e}");
    assert!(field.geometry(&[[f32::INFINITY, 0.0, 0.0]]).is_err());
    assert!(field.query(&[[0.0; 3]], Some(&[1]), QueryOutputs::default()).is_err());
    assert_eq!(
        field.query(&[[0.0; 3]], None, QueryOutputs { color: true, ..Default::default() }).unwrap_err(),
        Error::Missing("colour")
    );
    let mut d = vec![0.0; 1];
    let mut v = vec![false; 2];
    assert!(field.geometry_into(&[[0.0; 3]], &mut d, &mut v).is_err());
    let pts = [[0.0, 0.0, 1.0]];
    assert!(field.backward(&pts, Cotangents { grad_d: &[1.0, 2.0], ..Default::default() }).is_err());
    assert!(field.backward(&pts, Cotangents { grad_f: &[1.0], ..Default::default() }).is_err());
    assert!(field.backward(&pts, Cotangents { grad_p: &[1.0; 3], ..Default::default() }).is_err());
    assert!(field.backward(&pts, Cotangents { grad_d: &[f32::NAN], ..Default::default() }).is_err());
    assert!(field.describe_into(&pts, &mut [0.0; 3], &mut [], &mut []).is_err());
    // Empty queries are fine.
    assert!(field.geometry(&[]).unwrap().d.is_empty());
}

#[test]
fn bad_grids() {
    assert!(Grid::new([0.0; 3], [1.0; 3], 0.0).is_err());
    assert!(Grid::new([0.0; 3], [1.0; 3], f32::NAN).is_err());
    assert!(Grid::new([0.0; 3], [0.0, 1.0, 1.0], 0.1).is_err());
    assert!(Grid::new([0.0; 3], [1.0; 3], 1e-7).is_err());
    let g = Grid::new([0.0; 3], [1.0, 0.5, 0.25], 0.25).unwrap();
    assert_eq!(g.dims, [4, 2, 1]);
    assert_eq!(g.points()[5], [0.25, 0.25, 0.0]);
}
