//! The machine's roofline as it is now (see `benches/common/roofline.rs`):
//!
//! * FMA throughput: register-only chains of f32 FMAs on every rayon thread,
//!   at the benches' SIMD level (AVX-512, AVX2 or scalar);
//! * bandwidth: the STREAM triad `a = b + s·c` over 384 MiB on every thread
//!   (12 bytes per element).
//!
//! Criterion's throughput is FLOP/s (as elements/s) and bytes/s; the bench
//! also prints the best of a few runs in GFLOP/s and GB/s (10⁹). The
//! representation bench measures the same roofline in its own run.
//!
//! Run: `cargo bench --bench roofline`; `D3FIELDS_SIMD=avx2` (or `scalar`)
//! caps the instruction set.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};

#[path = "common/simd_cap.rs"]
mod simd_cap;

#[path = "common/roofline.rs"]
mod roofline;

use roofline::{FMA_ITERS, Roofline, STREAM_BYTES, Stream, fma_flops, fma_run};

fn bench(c: &mut Criterion) {
    let level = simd_cap::level();
    let threads = rayon::current_num_threads();
    let mut stream = Stream::new(STREAM_BYTES);
    let now = Roofline::measure(level, &mut stream, 5);
    eprintln!(
        "roofline now (best of 5): {:.1} GFLOP/s f32 FMA, {:.1} GB/s triad ({} MiB); SIMD {level:?}, rayon threads {threads}",
        now.flops_per_s / 1e9,
        now.bytes_per_s / 1e9,
        STREAM_BYTES >> 20
    );

    let mut group = c.benchmark_group("roofline");
    group.sample_size(10);
    group.throughput(Throughput::Elements(fma_flops(level, FMA_ITERS, threads) as u64));
    group.bench_function(format!("FMA, registers only ({level:?}, FLOP/s)"), |b| b.iter(|| fma_run(level, FMA_ITERS)));
    group.throughput(Throughput::Bytes(stream.triad_bytes() as u64));
    group.bench_function(format!("triad a = b + s·c ({} MiB)", STREAM_BYTES >> 20), |b| {
        b.iter(|| stream.triad(std::hint::black_box(0.5)))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
