//! The success benchmark as work units: which episodes to run
//! ([`bench_units`]), one episode's summary ([`run_bench_unit`],
//! [`EpisodeSummary`]) and the one formatter of its table and JSON
//! ([`bench_table`], [`bench_json`]). `examples/rearrange_bench.rs` runs the
//! units one after another; `d3fields.distributed.run_benchmark` runs the
//! same units on Ray and formats them with the same functions, so both write
//! the same bytes (timings aside).

use std::fmt::Write as _;

use super::params::{DynamicsChoice, RearrangeParams};
use super::report::{EpisodeReport, StopReason};
use super::run::run_episode;
use super::task::{Skill, Task, TaskSpec};
use crate::error::{Error, Result};
use sim_rapier::{DescriptorRealism, SegmenterIds, SimError};

/// Seeds per task and dynamics when none are given.
pub const BENCH_SEEDS: u64 = 20;
/// The first seed when none is given.
pub const BENCH_FIRST_SEED: u64 = 0;
/// The dynamics compared when none are given, by name.
pub const BENCH_DYNAMICS: [&str; 2] = ["gnn", "sim"];

/// The instance-id modes run when none are given: `sim` (the simulator's
/// ids) and/or `segmenter` (a per-view segmenter's, seeded by the episode
/// seed; see [`RearrangeParams::segmenter`]).
pub const BENCH_IDS: [&str; 1] = ["sim"];

/// The dynamics name of the pick-and-place tasks' units: they plan with the
/// grasped object's rigid motion whatever the dynamics, so they run once
/// per id mode.
pub const RIGID_DYNAMICS: &str = "rigid";

/// The table's header (two lines, each ending in a newline).
pub const BENCH_TABLE_HEADER: &str = "| task | dynamics | ids | episodes | success | final error median (mm) | p90 (mm) | debris inside (median) | pushes (mean) | idle pushes | plans rejected | successes stopped at the goal | planning per push (s) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";

/// One episode of the benchmark: a task, a seed and the dynamics' name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BenchUnit {
    /// The task.
    pub task: Task,
    /// Its seed.
    pub seed: u64,
    /// `gnn`, `sim` or `rigid` (pick-and-place).
    pub dynamics: &'static str,
    /// `sim` or `segmenter`.
    pub ids: &'static str,
}

/// The one spelling of an id mode, or an error naming `ids`.
pub fn bench_ids_name(ids: &str) -> Result<&'static str> {
    match ids {
        "sim" => Ok("sim"),
        "segmenter" => Ok("segmenter"),
        other => {
            Err(Error::InvalidArgument { argument: "ids", reason: format!("expected sim or segmenter, got `{other}`") })
        }
    }
}

/// The descriptor level a benchmark renders with when none is given: the
/// exact synthetic descriptors (the error model off).
pub const BENCH_DESCRIPTORS: &str = "exact";

/// The descriptor error model of a benchmark's renders, with the name it
/// was given (`exact`, `dinov2-like`, `harsh` or a level), so that the
/// table can say which level ran.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchDescriptors {
    name: String,
    realism: DescriptorRealism,
}

impl Default for BenchDescriptors {
    fn default() -> Self {
        Self { name: BENCH_DESCRIPTORS.to_string(), realism: DescriptorRealism::exact() }
    }
}

impl BenchDescriptors {
    /// The level `name` of [`DescriptorRealism::named`]: `exact`,
    /// `dinov2-like`, `harsh` or a number. An unknown name is an error that
    /// lists the valid ones.
    pub fn named(name: &str) -> Result<Self> {
        let name = name.trim();
        let realism = DescriptorRealism::named(name).map_err(|e| match e {
            SimError::InvalidArgument { reason, .. } => Error::InvalidArgument { argument: "descriptors", reason },
            other => Error::Sim(other),
        })?;
        Ok(Self { name: name.to_string(), realism })
    }

    /// The name it was made from.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The error model the renderer gets.
    pub fn realism(&self) -> &DescriptorRealism {
        &self.realism
    }

    /// Whether the descriptors are the exact synthetic ones.
    pub fn is_exact(&self) -> bool {
        self.realism.is_exact()
    }
}

/// The settings every unit of a benchmark shares.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchSettings {
    /// Pushes per episode.
    pub push_budget: usize,
    /// MPPI samples per iteration, `None`: the dynamics' default.
    pub samples: Option<usize>,
    /// MPPI iterations, `None`: the dynamics' default.
    pub iterations: Option<usize>,
    /// The descriptor error model of every render of the episode
    /// ([`sim_rapier::RenderParams::descriptor_realism`]); default exact
    /// (off).
    pub descriptors: BenchDescriptors,
    /// Move each object's goal matches onto its fitted rigid motion
    /// ([`super::RobustGoal::rigid_targets`], no reweighting); default off.
    pub rigid_goal: bool,
    /// Eq. 7's softmax sharpness ([`d3fields_core::correspondence::CorrespondenceParams::scale`]),
    /// `None`: the loop's default.
    pub correspondence_scale: Option<f32>,
}

impl Default for BenchSettings {
    fn default() -> Self {
        Self {
            push_budget: RearrangeParams::default().push_budget,
            samples: None,
            iterations: None,
            descriptors: BenchDescriptors::default(),
            rigid_goal: false,
            correspondence_scale: None,
        }
    }
}

impl BenchSettings {
    /// The episode settings of `unit`: its dynamics (`rigid`: the
    /// defaults, which the pick-and-place loop does not use) and its id
    /// mode (the segmenter seeded by the unit's seed).
    pub fn params(&self, unit: &BenchUnit) -> Result<RearrangeParams> {
        let base = if unit.dynamics == RIGID_DYNAMICS {
            RearrangeParams::default()
        } else {
            RearrangeParams::default().with_dynamics(unit.dynamics.parse()?)
        };
        let segmenter = (bench_ids_name(unit.ids)? == "segmenter")
            .then(|| SegmenterIds { seed: unit.seed, ..SegmenterIds::default() });
        let mut params = RearrangeParams { push_budget: self.push_budget, segmenter, ..base };
        params.pick_place.budget = params.pick_place.budget.min(self.push_budget);
        if let Some(k) = self.samples {
            params.planner.samples = k;
        }
        if let Some(i) = self.iterations {
            params.planner.iterations = i;
        }
        params.render.descriptor_realism = *self.descriptors.realism();
        if self.rigid_goal {
            params.robust_goal = Some(super::RobustGoal { iterations: 0, rigid_targets: true, ..Default::default() });
        }
        if let Some(s) = self.correspondence_scale {
            params.correspondence.scale = s;
        }
        Ok(params)
    }

    /// The line that says how the goal was matched, for above the table;
    /// `None` for the loop's defaults.
    pub fn goal_line(&self) -> Option<String> {
        (self.rigid_goal || self.correspondence_scale.is_some()).then(|| {
            let scale = self.correspondence_scale.unwrap_or(RearrangeParams::default().correspondence.scale);
            let rigid = if self.rigid_goal { ", each object's matches moved onto its rigid fit" } else { "" };
            format!("Goal: Eq. 7 softmax scale {scale}{rigid}")
        })
    }

    /// The line that says which descriptor level ran, for above the
    /// table; `None` for the exact descriptors, so an exact run's table is
    /// byte for byte what it was before the error model existed.
    pub fn descriptors_line(&self) -> Option<String> {
        (!self.descriptors.is_exact()).then(|| {
            let r = self.descriptors.realism();
            format!(
                "Descriptors: `{}` (DescriptorRealism: instance deviation {:.3}, symmetric mix {:.3}, view noise {:.3}, patch footprint {:.2} cells, channel noise {:.3})",
                self.descriptors.name(),
                r.instance_deviation,
                r.symmetry_mix,
                r.view_noise,
                r.patch_footprint_cells,
                r.channel_noise
            )
        })
    }
}

/// Why a (task, dynamics) pair is not run, if it is not: the oracle does not
/// copy debris scenes.
pub fn bench_skip_reason(task: Task, dynamics: &str) -> Option<&'static str> {
    (task == Task::Debris && dynamics == "sim")
        .then_some("the oracle does not copy debris scenes: one rollout of a 300-piece push takes 1–8 s")
}

/// The most seeds per task a benchmark may ask for (2²⁰): more is refused
/// before the list of work units is made.
pub const MAX_BENCH_SEEDS: u64 = 1 << 20;

/// The benchmark's episodes in order: per task, per dynamics, seeds
/// `first_seed ..first_seed + seeds`; pairs [`bench_skip_reason`] names are
/// left out, and returned as `"task dynamics: skipped (reason)"` lines.
pub fn bench_units(
    tasks: &[Task],
    dynamics: &[&str],
    first_seed: u64,
    seeds: u64,
) -> Result<(Vec<BenchUnit>, Vec<String>)> {
    bench_units_with_ids(tasks, dynamics, &BENCH_IDS, first_seed, seeds)
}

/// [`bench_units`] for every id mode of `ids` (`sim`, `segmenter`): per
/// task, per dynamics, per id mode, the seeds. The pick-and-place tasks run
/// once per id mode, as [`RIGID_DYNAMICS`].
pub fn bench_units_with_ids(
    tasks: &[Task],
    dynamics: &[&str],
    ids: &[&str],
    first_seed: u64,
    seeds: u64,
) -> Result<(Vec<BenchUnit>, Vec<String>)> {
    let ids = ids.iter().map(|i| bench_ids_name(i)).collect::<Result<Vec<_>>>()?;
    if seeds > MAX_BENCH_SEEDS {
        return Err(Error::InvalidArgument {
            argument: "seeds",
            reason: format!("{seeds} seeds is more than the limit {MAX_BENCH_SEEDS} (MAX_BENCH_SEEDS)"),
        });
    }
    let end = first_seed.checked_add(seeds).ok_or_else(|| Error::InvalidArgument {
        argument: "seeds",
        reason: format!("first seed {first_seed} + {seeds} overflows u64"),
    })?;
    let mut units = Vec::new();
    let mut skipped = Vec::new();
    for &task in tasks {
        for (k, &name) in dynamics.iter().enumerate() {
            // One spelling per dynamics: the parsed choice's name.
            let parsed = name.parse::<DynamicsChoice>()?.name();
            let name = if task.skill() == Skill::PickPlace { RIGID_DYNAMICS } else { parsed };
            if task.skill() == Skill::PickPlace && k > 0 {
                continue;
            }
            if let Some(reason) = bench_skip_reason(task, name) {
                skipped.push(format!("{task} {name}: skipped ({reason})"));
                continue;
            }
            for &ids in &ids {
                units.extend((first_seed..end).map(|seed| BenchUnit { task, seed, dynamics: name, ids }));
            }
        }
    }
    Ok((units, skipped))
}

/// What the benchmark keeps of an episode (one JSON record).
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeSummary {
    /// The task.
    pub task: Task,
    /// `gnn`, `sim` or `rigid`.
    pub dynamics: &'static str,
    /// `sim` or `segmenter`.
    pub ids: &'static str,
    /// Its seed.
    pub seed: u64,
    /// [`EpisodeReport::success`].
    pub success: bool,
    /// [`EpisodeReport::initial_error_m`].
    pub initial_error_m: f64,
    /// [`EpisodeReport::final_error_m`].
    pub final_error_m: f64,
    /// [`EpisodeReport::initial_fraction_inside`].
    pub initial_fraction_inside: Option<f64>,
    /// [`EpisodeReport::final_fraction_inside`].
    pub final_fraction_inside: Option<f64>,
    /// [`EpisodeReport::pushes_executed`].
    pub pushes: usize,
    /// [`EpisodeReport::idle_pushes`].
    pub idle_pushes: usize,
    /// [`EpisodeReport::rejected_plans`].
    pub rejected_plans: usize,
    /// [`EpisodeReport::unreachable_attempts`].
    pub unreachable_attempts: usize,
    /// [`EpisodeReport::final_cost_floor`], pixels².
    pub final_cost_floor: f32,
    /// [`EpisodeReport::stop`].
    pub stop: StopReason,
    /// [`EpisodeReport::mean_planning_s`] (a timing).
    pub mean_planning_s: f64,
    /// [`EpisodeReport::wall_s`] (a timing).
    pub wall_s: f64,
}

/// The JSON keys of an [`EpisodeSummary`] that are timings.
pub const BENCH_TIMING_KEYS: [&str; 2] = ["mean_planning_s", "wall_s"];

impl EpisodeSummary {
    /// The summary of `report`, run with the id mode `ids`.
    pub fn of(report: &EpisodeReport, ids: &'static str) -> Self {
        Self {
            task: report.task,
            dynamics: report.dynamics,
            ids,
            seed: report.seed,
            success: report.success,
            initial_error_m: report.initial_error_m,
            final_error_m: report.final_error_m,
            initial_fraction_inside: report.initial_fraction_inside,
            final_fraction_inside: report.final_fraction_inside,
            pushes: report.pushes_executed(),
            idle_pushes: report.idle_pushes(),
            rejected_plans: report.rejected_plans,
            unreachable_attempts: report.unreachable_attempts,
            final_cost_floor: report.final_cost_floor,
            stop: report.stop,
            mean_planning_s: report.mean_planning_s(),
            wall_s: report.wall_s,
        }
    }

    /// The progress line the benchmark prints for the episode.
    pub fn line(&self) -> String {
        let inside = match (self.initial_fraction_inside, self.final_fraction_inside) {
            (Some(a), Some(b)) => format!(", inside {:.0} % → {:.0} %", 100.0 * a, 100.0 * b),
            _ => String::new(),
        };
        format!(
            "{} {} ids {} seed {}: {} error {:.1} → {:.1} mm{inside}, {} pushes ({} idle, {} plans rejected, {} unreachable attempts), stop {}, {:.1} s",
            self.task,
            self.dynamics,
            self.ids,
            self.seed,
            if self.success { "success" } else { "failure" },
            self.initial_error_m * 1e3,
            self.final_error_m * 1e3,
            self.pushes,
            self.idle_pushes,
            self.rejected_plans,
            self.unreachable_attempts,
            self.stop.name(),
            self.wall_s
        )
    }

    /// The episode's JSON record (keys sorted).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "task": self.task.name(), "dynamics": self.dynamics, "ids": self.ids, "seed": self.seed, "success": self.success,
            "initial_error_m": self.initial_error_m, "final_error_m": self.final_error_m,
            "initial_fraction_inside": self.initial_fraction_inside, "final_fraction_inside": self.final_fraction_inside,
            "pushes": self.pushes, "idle_pushes": self.idle_pushes, "rejected_plans": self.rejected_plans,
            "unreachable_attempts": self.unreachable_attempts, "final_cost_floor_px2": self.final_cost_floor,
            "stop": self.stop.name(),
            "mean_planning_s": self.mean_planning_s, "wall_s": self.wall_s,
        })
    }
}

/// Runs one unit with `settings` and summarises it.
pub fn run_bench_unit(unit: &BenchUnit, settings: &BenchSettings) -> Result<EpisodeSummary> {
    let spec = TaskSpec::new(unit.task, unit.seed)?;
    let report = run_episode(&spec, &settings.params(unit)?, None, None)?;
    Ok(EpisodeSummary::of(&report, unit.ids))
}

fn percentile(v: &[f64], q: f64) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() { f64::NAN } else { v[((v.len() - 1) as f64 * q).round() as usize] }
}

/// The table row of `episodes` (those of one task, dynamics and id mode)
/// out of `attempted` units: a unit without an episode (it stopped on an
/// error) counts as a failure.
pub fn bench_row(task: Task, dynamics: &str, ids: &str, attempted: usize, episodes: &[&EpisodeSummary]) -> String {
    let n = episodes.len().max(1) as f64;
    let attempted_f = attempted.max(episodes.len()).max(1) as f64;
    let errors: Vec<f64> = episodes.iter().map(|r| r.final_error_m * 1e3).collect();
    let inside: Vec<f64> = episodes.iter().filter_map(|r| r.final_fraction_inside).collect();
    let inside =
        if inside.is_empty() { "—".to_string() } else { format!("{:.0}%", 100.0 * percentile(&inside, 0.5)) };
    let successes = episodes.iter().filter(|r| r.success).count();
    let at_goal = episodes.iter().filter(|r| r.success && r.stop == StopReason::GoalReached).count();
    format!(
        "| {task} | {dynamics} | {ids} | {} | {:.0}% | {:.1} | {:.1} | {inside} | {:.1} | {} | {} | {at_goal}/{successes} | {:.2} |",
        attempted.max(episodes.len()),
        100.0 * successes as f64 / attempted_f,
        percentile(&errors, 0.5),
        percentile(&errors, 0.9),
        episodes.iter().map(|r| r.pushes as f64).sum::<f64>() / n,
        episodes.iter().map(|r| r.idle_pushes).sum::<usize>(),
        episodes.iter().map(|r| r.rejected_plans).sum::<usize>(),
        episodes.iter().map(|r| r.mean_planning_s).sum::<f64>() / n,
    )
}

/// The benchmark's Markdown table: [`BENCH_TABLE_HEADER`], then one row per
/// (task, dynamics, id mode) of `units`, in their order, over the
/// `episodes` of that triple; a unit without an episode (it stopped on an
/// error) counts as a failure.
pub fn bench_table(units: &[BenchUnit], episodes: &[EpisodeSummary]) -> String {
    let mut table = String::from(BENCH_TABLE_HEADER);
    let mut rows: Vec<(Task, &str, &str)> = Vec::new();
    for u in units {
        if !rows.contains(&(u.task, u.dynamics, u.ids)) {
            rows.push((u.task, u.dynamics, u.ids));
        }
    }
    for (task, dynamics, ids) in rows {
        let attempted = units.iter().filter(|u| u.task == task && u.dynamics == dynamics && u.ids == ids).count();
        let of_row: Vec<&EpisodeSummary> =
            episodes.iter().filter(|e| e.task == task && e.dynamics == dynamics && e.ids == ids).collect();
        // Writing to a `String` cannot fail.
        let _ = writeln!(table, "{}", bench_row(task, dynamics, ids, attempted, &of_row));
    }
    table
}

/// The benchmark's JSON: the episodes' records in order, pretty-printed.
pub fn bench_json(episodes: &[EpisodeSummary]) -> String {
    let records: Vec<serde_json::Value> = episodes.iter().map(EpisodeSummary::to_json).collect();
    // A `Vec` of JSON values always serialises.
    serde_json::to_string_pretty(&records).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(task: Task, seed: u64, final_error_m: f64, success: bool) -> EpisodeSummary {
        EpisodeSummary {
            task,
            dynamics: "gnn",
            ids: "sim",
            seed,
            success,
            initial_error_m: 0.2,
            final_error_m,
            initial_fraction_inside: None,
            final_fraction_inside: None,
            pushes: 3,
            idle_pushes: seed as usize,
            rejected_plans: 2 * seed as usize,
            unreachable_attempts: 0,
            final_cost_floor: 100.0,
            stop: if seed == 2 { StopReason::NoProgress } else { StopReason::GoalReached },
            mean_planning_s: 0.5,
            wall_s: 10.0,
        }
    }

    #[test]
    fn units_skip_the_oracle_on_debris_and_keep_the_order() {
        let (units, skipped) = bench_units(&[Task::PushSingle, Task::Debris], &["gnn", "sim"], 3, 2).unwrap();
        let got: Vec<(Task, u64, &str)> = units.iter().map(|u| (u.task, u.seed, u.dynamics)).collect();
        assert_eq!(
            got,
            vec![
                (Task::PushSingle, 3, "gnn"),
                (Task::PushSingle, 4, "gnn"),
                (Task::PushSingle, 3, "sim"),
                (Task::PushSingle, 4, "sim"),
                (Task::Debris, 3, "gnn"),
                (Task::Debris, 4, "gnn"),
            ]
        );
        assert_eq!(skipped.len(), 1);
        assert!(skipped[0].starts_with("debris sim: skipped"));
        assert!(bench_units(&[Task::PushSingle], &["physics"], 0, 1).is_err());
        assert!(bench_units(&[Task::PushSingle], &["gnn"], u64::MAX, 2).is_err());
        // Pick-and-place runs once per id mode, as `rigid`.
        let (units, _) = bench_units_with_ids(&[Task::ShoeRow], &["gnn", "sim"], &["sim", "segmenter"], 0, 1).unwrap();
        let got: Vec<(&str, &str)> = units.iter().map(|u| (u.dynamics, u.ids)).collect();
        assert_eq!(got, vec![("rigid", "sim"), ("rigid", "segmenter")]);
        assert!(bench_units_with_ids(&[Task::ShoeRow], &["gnn"], &["oracle"], 0, 1).is_err());
    }

    #[test]
    fn dinov2_like_settings_change_the_descriptors_the_episode_renders() {
        use super::super::goal::reference_camera;
        use sim_rapier::{RenderParams, Scene};

        let unit = BenchUnit { task: Task::PushSingle, seed: 0, dynamics: "gnn", ids: "sim" };
        let exact = BenchSettings::default();
        let dinov2 = BenchSettings { descriptors: BenchDescriptors::named("dinov2-like").unwrap(), ..exact.clone() };
        let (pe, pd) = (exact.params(&unit).unwrap(), dinov2.params(&unit).unwrap());
        // The default is off, so an exact run renders what it always did.
        assert!(pe.render.descriptor_realism.is_exact());
        assert_eq!(pe.render, RearrangeParams::default().render);
        assert_eq!(pd.render.descriptor_realism, DescriptorRealism::named("dinov2-like").unwrap());
        // Everything but the error model is the same episode.
        assert_eq!(RenderParams { descriptor_realism: DescriptorRealism::exact(), ..pd.render.clone() }, pe.render);
        assert_eq!(pd.push_budget, pe.push_budget);

        // The reference view the episode starts from (`EpisodeStart`
        // renders it with `params.render`): same geometry, other
        // descriptors on the object's cells.
        let scene = Scene::new(&TaskSpec::new(unit.task, unit.seed).unwrap().scene_spec()).unwrap();
        let camera = reference_camera().unwrap();
        let (re, rd) = (scene.render(&camera, &pe.render).unwrap(), scene.render(&camera, &pd.render).unwrap());
        assert_eq!(re.depth_m, rd.depth_m);
        assert_eq!(re.labels, rd.labels);
        assert_eq!(re.descriptors.len(), rd.descriptors.len());
        let c = re.channels;
        let (mut changed, mut cells) = (0usize, 0usize);
        for (a, b) in re.descriptors.chunks(c).zip(rd.descriptors.chunks(c)) {
            let norm = a.iter().map(|x| x * x).sum::<f32>().sqrt();
            if norm > 0.0 {
                cells += 1;
                let diff = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f32>().sqrt();
                changed += usize::from(diff > 0.05 * norm);
            }
        }
        assert!(cells > 0, "no descriptor cell saw a surface");
        // The channel and view noise alone are 35 % and 45 % of the norm:
        // nearly every cell moves by more than 5 %.
        assert!(changed as f64 > 0.9 * cells as f64, "{changed} of {cells} cells changed by more than 5 %");
    }

    #[test]
    fn an_unknown_descriptor_level_is_an_error_naming_the_valid_ones() {
        let err = BenchDescriptors::named("dino").unwrap_err().to_string();
        assert!(err.starts_with("invalid `descriptors`: unknown realism level `dino`"), "{err}");
        for name in sim_rapier::REALISM_LEVEL_NAMES {
            assert!(err.contains(name), "{err} does not name {name}");
        }
        assert!(BenchDescriptors::named("7").unwrap_err().to_string().starts_with("invalid `descriptors`"));
        let level = BenchDescriptors::named("0.5").unwrap();
        assert_eq!((level.name(), *level.realism()), ("0.5", DescriptorRealism::at_level(0.5).unwrap()));
        assert!(BenchDescriptors::named("exact").unwrap().is_exact());
    }

    #[test]
    fn only_a_run_with_inexact_descriptors_says_its_level_above_the_table() {
        assert_eq!(BenchSettings::default().descriptors_line(), None);
        let harsh = BenchSettings { descriptors: BenchDescriptors::named("harsh").unwrap(), ..Default::default() };
        let line = harsh.descriptors_line().unwrap();
        assert!(line.starts_with("Descriptors: `harsh` (DescriptorRealism: instance deviation 0.093,"), "{line}");
        assert!(!line.contains('|'), "a table row: {line}");
    }

    #[test]
    fn the_table_counts_per_pair_and_takes_the_median() {
        let (units, _) = bench_units(&[Task::PushSingle, Task::PushMulti], &["gnn"], 0, 3).unwrap();
        // Errors 10, 30, 20 mm: median 20, p90 (index round(1.8) = 2) 30;
        // 0 + 1 + 2 idle pushes, 0 + 2 + 4 rejected plans; of the two
        // successes, seed 2 stopped without progress. push_multi's three
        // episodes failed to run: failures, 0 %.
        let episodes = vec![
            summary(Task::PushSingle, 0, 0.010, true),
            summary(Task::PushSingle, 1, 0.030, false),
            summary(Task::PushSingle, 2, 0.020, true),
        ];
        let table = bench_table(&units, &episodes);
        let rows: Vec<&str> = table.lines().collect();
        assert_eq!(rows.len(), 4);
        assert_eq!(rows[2], "| push_single | gnn | sim | 3 | 67% | 20.0 | 30.0 | — | 3.0 | 3 | 6 | 1/2 | 0.50 |");
        assert!(rows[3].starts_with("| push_multi | gnn | sim | 3 | 0% | NaN | NaN |"), "{}", rows[3]);
        let json: serde_json::Value = serde_json::from_str(&bench_json(&episodes)).unwrap();
        assert_eq!(json[1]["final_error_m"], 0.030);
        assert_eq!(json[1]["stop"], "goal_reached");
        assert_eq!(json.as_array().map(Vec::len), Some(3));
    }
}
