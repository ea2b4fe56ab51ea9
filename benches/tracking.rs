//! One tracking frame: 4 instances × 100 keypoints, 4 views of 480×640,
//! 48×64×1024 descriptors (W1), 100 Adam iterations per instance.
//!
//! Run: `cargo bench --bench tracking`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use d3fields_core::keypoints::{KeypointParams, sample_keypoints};
use d3fields_core::synthetic::{RenderSpec, w1_cameras, w1_scene};
use d3fields_core::tracking::{Tracker, TrackerParams};
use d3fields_core::{Field, FieldParams};

fn bench(c: &mut Criterion) {
    let scene = w1_scene(1024, 0);
    let spec = RenderSpec { grid_rows: 48, grid_cols: 64, color: false };
    let views = w1_cameras(640, 480, 600.0)
        .expect("cameras")
        .iter()
        .map(|cam| scene.render(cam, &spec).expect("render"))
        .collect();
    let field = Field::new(views, FieldParams::default()).expect("field");
    let mut tracker = Tracker::new(TrackerParams::default());
    for (k, b) in scene.boxes.iter().enumerate() {
        let bounds = (
            [b.min[0] as f32 - 0.03, b.min[1] as f32 - 0.03, b.min[2] as f32 - 0.02],
            [b.max[0] as f32 + 0.03, b.max[1] as f32 + 0.03, b.max[2] as f32 + 0.03],
        );
        let kp = sample_keypoints(&field, k + 1, bounds, &KeypointParams::default()).expect("keypoints");
        tracker.add(kp).expect("track");
    }
    let mut g = c.benchmark_group("tracking frame (4 instances x 100 keypoints, C = 1024, 100 iterations)");
    g.throughput(Throughput::Elements(1));
    g.sample_size(10);
    g.bench_function("Tracker::step", |b| {
        b.iter_batched(|| tracker.clone(), |mut t| t.step(&field).expect("step"), criterion::BatchSize::LargeInput)
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
