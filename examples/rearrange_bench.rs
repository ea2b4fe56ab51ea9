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
//! --tasks push_single,push_multi,debris,compositional,shoe_row,mug_pads --dynamics gnn,sim --ids sim,segmenter
//! --budget N (15) --out DIR (out)]`
//!
//! `--ids` runs every task with the simulator's instance ids (`sim`) and/or
//! with ids as a per-view segmenter gives them (`segmenter`, seeded by the
//! episode seed). The pick-and-place tasks plan with the rigid motion of
//! the grasped object whatever `--dynamics` says, so they run once per id
//! mode (row `rigid`).

use std::error::Error;
use std::fmt::Write as _;
use std::path::PathBuf;

use d3fields::rearrange::{EpisodeReport, RearrangeParams, Skill, Task, TaskSpec, run_episode};
use d3fields::sim::SegmenterIds;

fn percentile(v: &[f64], q: f64) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() { f64::NAN } else { v[((v.len() - 1) as f64 * q).round() as usize] }
}

fn params_for(dynamics: &str, budget: usize) -> Result<RearrangeParams, Box<dyn Error>> {
    Ok(RearrangeParams { push_budget: budget, ..RearrangeParams::default().with_dynamics(dynamics.parse()?) })
}

/// The id mode's name and its segmenter for `seed`.
fn segmenter_for(ids: &str, seed: u64) -> Result<Option<SegmenterIds>, Box<dyn Error>> {
    match ids {
        "sim" => Ok(None),
        "segmenter" => Ok(Some(SegmenterIds { seed, ..SegmenterIds::default() })),
        other => Err(format!("--ids: expected sim or segmenter, got `{other}`").into()),
    }
}

fn main() -> Result<(), Box<dyn Error>> {
    let (mut seeds, mut first, mut budget, mut out) = (20u64, 0u64, 15usize, PathBuf::from("out"));
    let mut tasks = Task::ALL.to_vec();
    let mut dynamics = vec!["gnn".to_string(), "sim".to_string()];
    let mut id_modes = vec!["sim".to_string()];
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let value = it.next().ok_or_else(|| format!("{flag} needs a value"))?;
        match flag.as_str() {
            "--seeds" => seeds = value.parse()?,
            "--first-seed" => first = value.parse()?,
            "--budget" => budget = value.parse()?,
            "--out" => out = PathBuf::from(value),
            "--tasks" => tasks = value.split(',').map(str::parse).collect::<Result<_, _>>()?,
            "--dynamics" => dynamics = value.split(',').map(String::from).collect(),
            "--ids" => id_modes = value.split(',').map(String::from).collect(),
            other => return Err(format!("unknown flag {other}").into()),
        }
    }
    std::fs::create_dir_all(&out)?;
    let mut table = String::from(
        "| task | dynamics | ids | episodes | success | final error median (mm) | p90 (mm) | debris inside (median) | pushes (mean) | planning per push (s) |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut episodes = Vec::new();
    for &task in &tasks {
        for (dyn_index, dyn_arg) in dynamics.iter().enumerate() {
            if task.skill() == Skill::PickPlace && dyn_index > 0 {
                continue;
            }
            let dyn_name = if task.skill() == Skill::PickPlace { "rigid" } else { dyn_arg.as_str() };
            for ids in &id_modes {
                if task == Task::Debris && dyn_name == "sim" {
                    println!(
                        "debris sim: skipped (the oracle does not copy debris scenes: one rollout of a 300-piece push takes 1–8 s)"
                    );
                    continue;
                }
                let base = params_for(if dyn_name == "rigid" { "gnn" } else { dyn_name }, budget)?;
                let mut reports: Vec<EpisodeReport> = Vec::new();
                let mut failed_to_run = 0usize;
                for seed in first..first + seeds {
                    let spec = TaskSpec::new(task, seed)?;
                    let params = RearrangeParams { segmenter: segmenter_for(ids, seed)?, ..base.clone() };
                    match run_episode(&spec, &params, None, None) {
                        Ok(r) => {
                            let inside = match (r.initial_fraction_inside, r.final_fraction_inside) {
                                (Some(a), Some(b)) => format!(", inside {:.0} % → {:.0} %", 100.0 * a, 100.0 * b),
                                _ => String::new(),
                            };
                            println!(
                                "{task} {dyn_name} ids {ids} seed {seed}: {} error {:.1} → {:.1} mm{inside}, {} pushes ({} unreachable attempts), {:.1} s",
                                if r.success { "success" } else { "failure" },
                                r.initial_error_m * 1e3,
                                r.final_error_m * 1e3,
                                r.pushes_executed(),
                                r.unreachable_attempts,
                                r.wall_s
                            );
                            episodes.push(serde_json::json!({
                            "task": task.name(), "dynamics": dyn_name, "ids": ids, "seed": seed, "success": r.success,
                            "initial_error_m": r.initial_error_m, "final_error_m": r.final_error_m,
                            "initial_fraction_inside": r.initial_fraction_inside, "final_fraction_inside": r.final_fraction_inside,
                            "pushes": r.pushes_executed(), "unreachable_attempts": r.unreachable_attempts, "stop": r.stop.name(), "mean_planning_s": r.mean_planning_s(), "wall_s": r.wall_s,
                        }));
                            reports.push(r);
                        }
                        Err(e) => {
                            // An episode that stops on an error is a failure, not a missing row.
                            failed_to_run += 1;
                            println!("{task} {dyn_name} ids {ids} seed {seed}: error: {e}");
                            episodes.push(serde_json::json!({
                                "task": task.name(), "dynamics": dyn_name, "ids": ids, "seed": seed, "success": false,
                                "error": e.to_string(),
                            }));
                        }
                    }
                }
                let n = reports.len().max(1) as f64;
                let attempted = (reports.len() + failed_to_run).max(1) as f64;
                let errors: Vec<f64> = reports.iter().map(|r| r.final_error_m * 1e3).collect();
                let inside: Vec<f64> = reports.iter().filter_map(|r| r.final_fraction_inside).collect();
                let inside = if inside.is_empty() {
                    "—".to_string()
                } else {
                    format!("{:.0}%", 100.0 * percentile(&inside, 0.5))
                };
                let line = format!(
                    "| {task} | {dyn_name} | {ids} | {} | {:.0}% | {:.1} | {:.1} | {inside} | {:.1} | {:.2} |",
                    reports.len() + failed_to_run,
                    100.0 * reports.iter().filter(|r| r.success).count() as f64 / attempted,
                    percentile(&errors, 0.5),
                    percentile(&errors, 0.9),
                    reports.iter().map(|r| r.pushes_executed() as f64).sum::<f64>() / n,
                    reports.iter().map(|r| r.mean_planning_s()).sum::<f64>() / n,
                );
                println!("{line}");
                writeln!(table, "{line}")?;
            }
        }
    }
    println!("\n{table}");
    std::fs::write(out.join("rearrange_bench.md"), &table)?;
    std::fs::write(out.join("rearrange_bench.json"), serde_json::to_string_pretty(&episodes)?)?;
    println!("wrote {}/rearrange_bench.md, rearrange_bench.json", out.display());
    Ok(())
}
