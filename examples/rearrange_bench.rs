//! The success benchmark of the rearrangement loop: every task over N seeds,
//! with the learned dynamics and with the simulator oracle.
//!
//! Writes `OUT/rearrange_bench.md` (the table) and `OUT/rearrange_bench.json`
//! (every episode) and prints the table: success rate, final ground-truth
//! error (median, p90; for debris the pieces' mean distance outside the goal
//! region), the fraction of debris inside the region (median), pushes
//! executed (mean) and planning time per push (mean). The oracle does not
//! run debris (see `d3fields::rearrange`'s debris module): those rows are
//! skipped and say so.
//!
//! `cargo run --release --example rearrange_bench [-- --seeds N (20) --first-seed N (0)
//! --tasks push_single,push_multi,debris,compositional,shoe_row,mug_pads,desk --dynamics gnn,sim
//! --ids sim,segmenter --budget N (15) --descriptors exact|dinov2-like|harsh|LEVEL (exact) --out DIR (out)
//! --rigid-goal --correspondence-scale S]`
//!
//! `--rigid-goal` moves each object's goal matches onto its fitted rigid
//! motion and `--correspondence-scale` sets Eq. 7's softmax sharpness (see
//! docs/descriptor_realism.md); a line above the table says so.
//!
//! `--descriptors` renders every view (and goal image) of every episode
//! with `sim_rapier::DescriptorRealism`'s error model at that level (see
//! docs/descriptor_realism.md); `exact` (the default) leaves it off. A run
//! with another level says so in a line above the table.
//!
//! `--ids segmenter` gives every episode instance ids as a per-view segmenter
//! would (seeded by the episode seed). The pick-and-place tasks plan with the
//! grasped object's rigid motion whatever `--dynamics` says: they run once
//! per id mode, as `rigid`. An episode that stops on an error counts as a
//! failure.
//! (the defaults are `d3fields::rearrange`'s `BENCH_*` and `RearrangeParams`').

use std::error::Error;
use std::path::PathBuf;
use std::process::ExitCode;

use d3fields::rearrange::{
    BENCH_DYNAMICS, BENCH_FIRST_SEED, BENCH_IDS, BENCH_SEEDS, BenchDescriptors, BenchSettings, Task, bench_json,
    bench_table, bench_units_with_ids, run_bench_unit,
};

/// Prints an error as one sentence (its `Display`), not a `Debug` dump.
fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rearrange_bench: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), Box<dyn Error>> {
    let (mut seeds, mut first, mut out) = (BENCH_SEEDS, BENCH_FIRST_SEED, PathBuf::from("out"));
    let mut settings = BenchSettings::default();
    let mut tasks = Task::ALL.to_vec();
    let mut dynamics: Vec<String> = BENCH_DYNAMICS.iter().map(|d| d.to_string()).collect();
    let mut ids: Vec<String> = BENCH_IDS.iter().map(|d| d.to_string()).collect();
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        if flag == "--rigid-goal" {
            settings.rigid_goal = true;
            continue;
        }
        let value = it.next().ok_or_else(|| format!("{flag} needs a value"))?;
        match flag.as_str() {
            "--seeds" => seeds = value.parse()?,
            "--first-seed" => first = value.parse()?,
            "--budget" => settings.push_budget = value.parse()?,
            "--out" => out = PathBuf::from(value),
            "--tasks" => tasks = value.split(',').map(str::parse).collect::<Result<_, _>>()?,
            "--dynamics" => dynamics = value.split(',').map(String::from).collect(),
            "--ids" => ids = value.split(',').map(String::from).collect(),
            "--descriptors" => settings.descriptors = BenchDescriptors::named(&value)?,
            "--correspondence-scale" => settings.correspondence_scale = Some(value.parse()?),
            other => return Err(format!("unknown flag {other}").into()),
        }
    }
    std::fs::create_dir_all(&out)?;
    let dynamics: Vec<&str> = dynamics.iter().map(String::as_str).collect();
    // The units and the formatting are the library's, as on Ray
    // (`d3fields.distributed.run_benchmark`).
    let ids: Vec<&str> = ids.iter().map(String::as_str).collect();
    let (units, skipped) = bench_units_with_ids(&tasks, &dynamics, &ids, first, seeds)?;
    for line in &skipped {
        println!("{line}");
    }
    let mut episodes = Vec::new();
    for unit in &units {
        match run_bench_unit(unit, &settings) {
            Ok(summary) => {
                println!("{}", summary.line());
                episodes.push(summary);
            }
            Err(e) => println!("{} {} ids {} seed {}: error: {e}", unit.task, unit.dynamics, unit.ids, unit.seed),
        }
    }
    let lines: Vec<String> = [settings.descriptors_line(), settings.goal_line()].into_iter().flatten().collect();
    let table = if lines.is_empty() {
        bench_table(&units, &episodes)
    } else {
        format!("{}\n\n{}", lines.join("\n\n"), bench_table(&units, &episodes))
    };
    println!("\n{table}");
    std::fs::write(out.join("rearrange_bench.md"), &table)?;
    std::fs::write(out.join("rearrange_bench.json"), bench_json(&episodes))?;
    println!("wrote {}/rearrange_bench.md, rearrange_bench.json", out.display());
    Ok(())
}
