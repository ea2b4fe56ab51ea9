//! Cross-instance correspondence accuracy of the simulator's descriptors
//! under the descriptor error model, following SPair-71k's protocol
//! (`sim_rapier::correspondence_pck`): PCK@0.05/0.1/0.15 of the bounding
//! box per category and realism level.
//!
//! `cargo run --release --example descriptor_pck [-- --pairs N] [--levels L1,L2,…]`
//! (defaults: 16 pairs per category; `exact,dinov2-like,harsh`; a level is
//! a name or a number, see `DescriptorRealism::named`). The ± column is the
//! standard error of the category's PCK@0.1 over its pairs.

use std::time::Instant;

use sim_rapier::{DescriptorRealism, PckProtocol, RenderParams, measure_pck};

struct Args {
    pairs: usize,
    levels: Vec<String>,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args { pairs: PckProtocol::default().pairs_per_category, levels: Vec::new() };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let value = it.next().ok_or_else(|| format!("`{flag}` needs a value."))?;
        match flag.as_str() {
            "--pairs" => {
                args.pairs = value
                    .parse()
                    .ok()
                    .filter(|n| (1..=10_000).contains(n))
                    .ok_or_else(|| format!("`--pairs {value}` is not a number in 1..=10000."))?;
            }
            "--levels" => args.levels = value.split(',').map(str::to_owned).collect(),
            other => return Err(format!("unknown option `{other}` (expected --pairs or --levels).")),
        }
    }
    if args.levels.is_empty() {
        args.levels = ["exact", "dinov2-like", "harsh"].map(str::to_owned).to_vec();
    }
    Ok(args)
}

fn standard_error(values: &[f64]) -> f64 {
    let n = values.len() as f64;
    if values.len() < 2 {
        return f64::NAN;
    }
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (var / n).sqrt()
}

fn main() {
    if let Err(message) = run() {
        eprintln!("descriptor_pck: {message}");
        std::process::exit(2);
    }
}

fn run() -> Result<(), String> {
    let args = parse_args()?;
    let protocol = PckProtocol { pairs_per_category: args.pairs, ..PckProtocol::default() };
    println!(
        "SPair-style PCK: {} pairs per category, {}×{} images, f = {} px, 48×64 cells, seed {}",
        protocol.pairs_per_category, protocol.image_height, protocol.image_width, protocol.focal_px, protocol.seed
    );
    println!("| level | category | points | PCK@0.05 | PCK@0.1 | ± | PCK@0.15 |");
    println!("|---|---|---:|---:|---:|---:|---:|");
    for level in &args.levels {
        let realism = DescriptorRealism::named(level).map_err(|e| format!("{e}."))?;
        let params = RenderParams { descriptor_realism: realism, ..RenderParams::default() };
        let started = Instant::now();
        let report = measure_pck(&protocol, &params).map_err(|e| format!("measuring `{level}`: {e}."))?;
        for c in &report.categories {
            let [p05, p10, p15] = c.counts.pck_percent();
            println!(
                "| {level} | {} | {} | {p05:.1} | {p10:.1} | {:.1} | {p15:.1} |",
                c.category.name(),
                c.counts.points,
                standard_error(&c.pair_pck01_percent)
            );
        }
        let [p05, p10, p15] = report.mean_pck_percent();
        let points: usize = report.categories.iter().map(|c| c.counts.points).sum();
        println!("| {level} | **mean** | {points} | {p05:.1} | **{p10:.1}** | | {p15:.1} |");
        eprintln!("{level}: {:.1} s", started.elapsed().as_secs_f64());
    }
    Ok(())
}
