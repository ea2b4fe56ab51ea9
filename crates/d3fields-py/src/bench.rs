//! The success benchmark and push-data generation as work units (binds
//! [`d3fields::rearrange`]'s `bench` and [`d3fields::push_data`]'s shards):
//! plain values (dicts, bytes) that `d3fields.distributed` sends to Ray
//! workers, and the one formatter of the benchmark's table and JSON.

use d3fields::push_data::{self, GenerateParams};
use d3fields::rearrange::{
    BENCH_DYNAMICS, BENCH_FIRST_SEED, BENCH_SEEDS, BenchSettings, BenchUnit, DynamicsChoice, EpisodeSummary,
    RIGID_DYNAMICS, StopReason, Task, bench_ids_name, bench_json, bench_table, bench_units, run_bench_unit,
};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};
use sim_rapier::Category;

use crate::error::{ToPyNamed, ToPyResult, compute_long, type_error, value_error};
use crate::sim::category;

/// rearrange_tasks() -> list[str]
///
/// Every task of the benchmark, in benchmark order, as `rearrange(task=...)`
/// spells it.
#[pyfunction]
pub fn rearrange_tasks() -> Vec<&'static str> {
    Task::ALL.iter().map(|t| t.name()).collect()
}

fn parse_tasks(tasks: Option<Vec<String>>) -> PyResult<Vec<Task>> {
    match tasks {
        None => Ok(Task::ALL.to_vec()),
        Some(names) => names.iter().map(|n| n.parse::<Task>()).collect::<d3fields::rearrange::Result<_>>().to_py(),
    }
}

fn unit_dict<'py>(py: Python<'py>, u: &BenchUnit) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("task", u.task.name())?;
    d.set_item("seed", u.seed)?;
    d.set_item("dynamics", u.dynamics)?;
    d.set_item("ids", u.ids)?;
    Ok(d)
}

fn get<'py, T: for<'a> FromPyObject<'a, 'py>>(d: &Bound<'py, PyAny>, key: &str, argument: &str) -> PyResult<T> {
    let item = d.get_item(key).map_err(|_| value_error(argument, &format!("missing key {key:?}")))?;
    item.extract::<T>().map_err(|_| type_error(argument, &format!("key {key:?} has the wrong type")))
}

/// The one spelling of a unit's dynamics: `rigid` or a [`DynamicsChoice`].
fn dynamics_name(dynamics: &str) -> PyResult<&'static str> {
    if dynamics == RIGID_DYNAMICS { Ok(RIGID_DYNAMICS) } else { Ok(dynamics.parse::<DynamicsChoice>().to_py()?.name()) }
}

fn parse_unit(d: &Bound<'_, PyAny>) -> PyResult<BenchUnit> {
    let task: String = get(d, "task", "units")?;
    let dynamics: String = get(d, "dynamics", "units")?;
    // Units written before id modes existed are the simulator's ids.
    let ids: String = if d.get_item("ids").is_ok() { get(d, "ids", "units")? } else { "sim".into() };
    Ok(BenchUnit {
        task: task.parse::<Task>().to_py()?,
        seed: get(d, "seed", "units")?,
        dynamics: dynamics_name(&dynamics)?,
        ids: bench_ids_name(&ids).to_py()?,
    })
}

fn summary_dict<'py>(py: Python<'py>, s: &EpisodeSummary) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("task", s.task.name())?;
    d.set_item("dynamics", s.dynamics)?;
    d.set_item("ids", s.ids)?;
    d.set_item("seed", s.seed)?;
    d.set_item("success", s.success)?;
    d.set_item("initial_error_m", s.initial_error_m)?;
    d.set_item("final_error_m", s.final_error_m)?;
    d.set_item("initial_fraction_inside", s.initial_fraction_inside)?;
    d.set_item("final_fraction_inside", s.final_fraction_inside)?;
    d.set_item("pushes", s.pushes)?;
    d.set_item("idle_pushes", s.idle_pushes)?;
    d.set_item("rejected_plans", s.rejected_plans)?;
    d.set_item("unreachable_attempts", s.unreachable_attempts)?;
    d.set_item("final_cost_floor_px2", s.final_cost_floor)?;
    d.set_item("stop", s.stop.name())?;
    d.set_item("mean_planning_s", s.mean_planning_s)?;
    d.set_item("wall_s", s.wall_s)?;
    Ok(d)
}

fn parse_summary(d: &Bound<'_, PyAny>) -> PyResult<EpisodeSummary> {
    let unit = parse_unit(d).map_err(|e| value_error("episodes", &e.to_string()))?;
    let stop: String = get(d, "stop", "episodes")?;
    Ok(EpisodeSummary {
        task: unit.task,
        dynamics: unit.dynamics,
        ids: unit.ids,
        seed: unit.seed,
        success: get(d, "success", "episodes")?,
        initial_error_m: get(d, "initial_error_m", "episodes")?,
        final_error_m: get(d, "final_error_m", "episodes")?,
        initial_fraction_inside: get(d, "initial_fraction_inside", "episodes")?,
        final_fraction_inside: get(d, "final_fraction_inside", "episodes")?,
        pushes: get(d, "pushes", "episodes")?,
        idle_pushes: get(d, "idle_pushes", "episodes")?,
        rejected_plans: get(d, "rejected_plans", "episodes")?,
        unreachable_attempts: get(d, "unreachable_attempts", "episodes")?,
        final_cost_floor: get(d, "final_cost_floor_px2", "episodes")?,
        stop: StopReason::from_name(&stop)
            .ok_or_else(|| value_error("episodes", &format!("unknown stop reason {stop:?}")))?,
        mean_planning_s: get(d, "mean_planning_s", "episodes")?,
        wall_s: get(d, "wall_s", "episodes")?,
    })
}

fn list_of<T>(
    items: &Bound<'_, PyAny>,
    argument: &str,
    f: impl Fn(&Bound<'_, PyAny>) -> PyResult<T>,
) -> PyResult<Vec<T>> {
    items.try_iter().map_err(|_| type_error(argument, "expected a list of dicts"))?.map(|item| f(&item?)).collect()
}

/// benchmark_units(tasks=..., dynamics=..., first_seed=..., seeds=...) -> tuple[list[dict], list[str]]
///
/// The benchmark's episodes in order, as `rearrange_bench` runs them: per
/// task, per dynamics, `seeds` seeds from `first_seed`; each a dict with
/// "task", "seed" and "dynamics". Pairs that are not run (the oracle on
/// debris) are left out and described in the second list.
#[pyfunction]
#[pyo3(signature = (tasks = None, dynamics = None, first_seed = None, seeds = None))]
pub fn benchmark_units<'py>(
    py: Python<'py>,
    tasks: Option<Vec<String>>,
    dynamics: Option<Vec<String>>,
    first_seed: Option<u64>,
    seeds: Option<u64>,
) -> PyResult<(Bound<'py, PyList>, Vec<String>)> {
    let tasks = parse_tasks(tasks)?;
    let dynamics = dynamics.unwrap_or_else(|| BENCH_DYNAMICS.iter().map(|d| d.to_string()).collect());
    let names: Vec<&str> = dynamics.iter().map(String::as_str).collect();
    let (units, skipped) =
        bench_units(&tasks, &names, first_seed.unwrap_or(BENCH_FIRST_SEED), seeds.unwrap_or(BENCH_SEEDS)).to_py()?;
    let out = PyList::empty(py);
    for u in &units {
        out.append(unit_dict(py, u)?)?;
    }
    Ok((out, skipped))
}

fn settings(push_budget: Option<usize>, samples: Option<usize>, iterations: Option<usize>) -> BenchSettings {
    let d = BenchSettings::default();
    BenchSettings { push_budget: push_budget.unwrap_or(d.push_budget), samples, iterations, ..d }
}

/// benchmark_episode(task, seed, dynamics, push_budget=..., samples=None, iterations=None) -> dict
///
/// Runs one episode of the benchmark (what `rearrange` runs, without the
/// images) and returns its record, the dict `rearrange_bench` writes to its
/// JSON: "task", "dynamics", "seed", "success", "initial_error_m",
/// "final_error_m", "initial_fraction_inside", "final_fraction_inside",
/// "pushes" (executed), "idle_pushes", "rejected_plans",
/// "unreachable_attempts", "final_cost_floor_px2", "stop", "mean_planning_s"
/// and "wall_s". `samples` and `iterations` (None: the dynamics' own)
/// shorten the planner. Releases the GIL.
#[pyfunction]
#[pyo3(signature = (task, seed, dynamics, push_budget = None, samples = None, iterations = None, ids = None))]
// One keyword per setting of a unit.
#[allow(clippy::too_many_arguments)]
pub fn benchmark_episode<'py>(
    py: Python<'py>,
    task: &str,
    seed: u64,
    dynamics: &str,
    push_budget: Option<usize>,
    samples: Option<usize>,
    iterations: Option<usize>,
    ids: Option<&str>,
) -> PyResult<Bound<'py, PyDict>> {
    let unit = BenchUnit {
        task: task.parse::<Task>().to_py()?,
        seed,
        dynamics: dynamics_name(dynamics)?,
        ids: bench_ids_name(ids.unwrap_or("sim")).to_py()?,
    };
    let settings = settings(push_budget, samples, iterations);
    let summary = compute_long(py, || run_bench_unit(&unit, &settings))?.to_py()?;
    summary_dict(py, &summary)
}

/// benchmark_report(units, episodes) -> tuple[str, str]
///
/// The benchmark's Markdown table and JSON, byte for byte what
/// `rearrange_bench` writes: one row per (task, dynamics) pair of `units`
/// (from `benchmark_units`), in their order, over `episodes` (dicts from
/// `benchmark_episode`, in the units' order; a unit whose episode failed is
/// simply missing).
#[pyfunction]
pub fn benchmark_report(units: &Bound<'_, PyAny>, episodes: &Bound<'_, PyAny>) -> PyResult<(String, String)> {
    let units = list_of(units, "units", parse_unit)?;
    let episodes = list_of(episodes, "episodes", parse_summary)?;
    Ok((bench_table(&units, &episodes), bench_json(&episodes)))
}

/// rearrange_bench(tasks=..., dynamics=..., first_seed=..., seeds=..., push_budget=..., samples=None, iterations=None) -> tuple[str, str]
///
/// The whole benchmark in this process, one episode after another, as the
/// `rearrange_bench` example runs it: the Markdown table and the JSON.
/// Episodes that fail are left out. Releases the GIL.
#[pyfunction]
#[pyo3(signature = (
    tasks = None, dynamics = None, first_seed = None, seeds = None, push_budget = None, samples = None, iterations = None
))]
// One keyword per benchmark setting, as the example's flags.
#[allow(clippy::too_many_arguments)]
pub fn rearrange_bench(
    py: Python<'_>,
    tasks: Option<Vec<String>>,
    dynamics: Option<Vec<String>>,
    first_seed: Option<u64>,
    seeds: Option<u64>,
    push_budget: Option<usize>,
    samples: Option<usize>,
    iterations: Option<usize>,
) -> PyResult<(String, String)> {
    let tasks = parse_tasks(tasks)?;
    let dynamics = dynamics.unwrap_or_else(|| BENCH_DYNAMICS.iter().map(|d| d.to_string()).collect());
    let names: Vec<&str> = dynamics.iter().map(String::as_str).collect();
    let (units, _) =
        bench_units(&tasks, &names, first_seed.unwrap_or(BENCH_FIRST_SEED), seeds.unwrap_or(BENCH_SEEDS)).to_py()?;
    let settings = settings(push_budget, samples, iterations);
    let episodes: Vec<EpisodeSummary> =
        compute_long(py, || units.iter().filter_map(|u| run_bench_unit(u, &settings).ok()).collect())?;
    Ok((bench_table(&units, &episodes), bench_json(&episodes)))
}

fn parse_categories(categories: Option<Vec<String>>, argument: &str) -> PyResult<Vec<Category>> {
    match categories {
        None => Ok(push_data::OBJECT_CATEGORIES.to_vec()),
        Some(names) => names.iter().map(|n| category(n, argument)).collect(),
    }
}

/// push_data_shards(sequences, categories=..., shard_size=..., seed_base=..., push_length_m=...) -> list[dict]
///
/// `sequences` push-data scenes cut into shards of `shard_size` consecutive
/// scenes: scene `i` has simulator seed `seed_base + i` and category
/// `categories[i % len]` (as `train_dynamics` numbers them), each pushed
/// `push_length_m` once. Each shard is a dict with "name" (its file name,
/// `shard-00000.safetensors`, …), "categories", "seed_base", "count" and
/// "push_length_m": the keywords of `generate_push_shard`.
#[pyfunction]
#[pyo3(signature = (sequences, categories = None, shard_size = None, seed_base = None, push_length_m = None))]
pub fn push_data_shards<'py>(
    py: Python<'py>,
    sequences: usize,
    categories: Option<Vec<String>>,
    shard_size: Option<usize>,
    seed_base: Option<u64>,
    push_length_m: Option<f64>,
) -> PyResult<Bound<'py, PyList>> {
    let all = GenerateParams {
        seed_base: seed_base.unwrap_or(push_data::SEED_BASE),
        count: sequences,
        push_length_m: push_length_m.unwrap_or(push_data::PUSH_LENGTH_M),
        categories: parse_categories(categories, "categories")?,
    };
    let out = PyList::empty(py);
    let shards = all.shards(shard_size.unwrap_or(push_data::SHARD_SCENES)).to_py_named(&[("count", "sequences")])?;
    for (k, shard) in shards.into_iter().enumerate() {
        let d = PyDict::new(py);
        d.set_item("name", push_data::shard_file_name(k))?;
        d.set_item("categories", shard.categories.iter().map(|c| c.name()).collect::<Vec<_>>())?;
        d.set_item("seed_base", shard.seed_base)?;
        d.set_item("count", shard.count)?;
        d.set_item("push_length_m", shard.push_length_m)?;
        out.append(d)?;
    }
    Ok(out)
}

/// generate_push_shard(categories, seed_base, count, push_length_m, name=None) -> bytes
///
/// Simulates one shard (a dict of `push_data_shards`, passed as keywords;
/// `name` is ignored) and returns its data set as safetensors bytes, the
/// file `train_dynamics --data DIR` reads: the same bytes for the same
/// shard on any machine. Releases the GIL.
#[pyfunction]
#[pyo3(signature = (categories, seed_base, count, push_length_m, name = None))]
pub fn generate_push_shard<'py>(
    py: Python<'py>,
    categories: Vec<String>,
    seed_base: u64,
    count: usize,
    push_length_m: f64,
    name: Option<String>,
) -> PyResult<Bound<'py, PyBytes>> {
    let _ = name;
    let shard = GenerateParams {
        seed_base,
        count,
        push_length_m,
        categories: parse_categories(Some(categories), "categories")?,
    };
    let bytes = compute_long(py, || push_data::generate_shard(&shard))?.to_py()?;
    Ok(PyBytes::new(py, &bytes))
}
