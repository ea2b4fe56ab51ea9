//! Rendering throughput of the sim-rapier ray caster: one four-camera frame
//! (4 × 480 × 640 rays) of a tabletop with a shoe, a mug, a box, a T-block
//! and 150 debris pieces.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sim_rapier::{Category, ObjectSpec, RenderParams, Scene, SceneSpec};

fn bench_render(c: &mut Criterion) {
    let mut spec = SceneSpec::with_objects(
        7,
        vec![
            ObjectSpec::new(Category::Shoe),
            ObjectSpec::new(Category::Mug),
            ObjectSpec::new(Category::Box),
            ObjectSpec::new(Category::TBlock),
            ObjectSpec::new(Category::Debris),
        ],
    );
    spec.debris_count = Some(150);
    let Ok(scene) = Scene::new(&spec) else {
        eprintln!("scene construction failed");
        return;
    };
    let params = RenderParams::default();
    let rays: u64 = scene
        .camera_rig()
        .cameras()
        .iter()
        .map(|cam| (cam.camera.intrinsics().width * cam.camera.intrinsics().height) as u64)
        .sum();
    let mut group = c.benchmark_group("render");
    group.sample_size(10);
    group.throughput(Throughput::Elements(rays));
    group.bench_function("four_camera_frame", |b| {
        b.iter(|| scene.render_rig(&params).map(|r| r.len()).unwrap_or(0));
    });
    group.finish();
}

criterion_group!(benches, bench_render);
criterion_main!(benches);
