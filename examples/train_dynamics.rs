//! Generates a push data set from the simulator, trains the propagation-network
//! dynamics on it and reports the error on held-out pushes next to two
//! baselines: a command line over `d3fields::push_data`, which holds the data
//! generation, the training filter, the baselines and the evaluation.
//!
//! 1. **Data.** Scene `i` has one object of category `[box, t_block, shoe,
//!    mug][i % 4]` built with simulator seed `seed_base + i` (instance size,
//!    aspect, placement and yaw all follow from the seed). Its keypoints are
//!    100 farthest-point-sampled surface points of the object's canonical
//!    parts (`CanonicalGeometry::surface_points`), moved by the true pose. A
//!    random feasible push (direction, lateral offset across the object,
//!    starting 0.5–3 cm before first contact, seeded) of `--push-cm` is
//!    executed once, continuously, and the keypoints are recorded each time
//!    the planned tip has travelled another 2 cm sub-step
//!    (`push_data::generate_pushes`). Unreachable pushes are redrawn.
//! 2. **Training.** Sequences in which the object tipped, flipped, fell or
//!    spun fast (a keypoint moved more than 3 cm, or more than 1 cm in
//!    height, in one sub-step) are dropped (`push_data::PlanarFilter`);
//!    `d3fields_mppi::train` (rollout loss over
//!    `--rollout` sub-steps, through time when more than one) on the rest.
//!    The data set as simulated (safetensors, with the seed manifest) and a
//!    text manifest go to `--data-dir`.
//! 3. **Evaluation.** Held-out 10 cm pushes on scenes with seeds
//!    `test_seed_base + j` (instances never seen in training): median keypoint
//!    error after the full push, for the learned model rolled out sub-step by
//!    sub-step, the no-motion baseline, and the rigid "move what the pusher
//!    touches" baseline (`push_data::evaluate_category`).
//!
//! `cargo run --release --example train_dynamics [-- --flag value ...]`; flags
//! (defaults in brackets): `--train N` training scenes [560], `--test N`
//! held-out pushes per category [12], `--epochs N` [100], `--hidden N` [64],
//! `--propagation N` [4], `--radius M` [0.06], `--lr X` [0.002], `--lr-decay X`
//! per epoch [0.97], `--batch N` [8], `--rollout N` rollout steps of the loss
//! [1], `--patience N` [10], `--roots BOOL` instance root nodes [true],
//! `--pusher-neighbors N` pusher senders per keypoint outside the
//! `max_neighbors` cap, 0 = shared cap as in the first model [8], `--limit N`
//! train on at most N sequences (for overfitting checks), `--push-cm X` [10],
//! `--seed-base N` [1000], `--test-seed-base N` [900000], `--model PATH`
//! [crates/d3fields-mppi/assets/push_dynamics.safetensors], `--data-dir PATH`
//! [target/train_dynamics], `--reuse-data` (load `--data-dir`'s data set
//! instead of simulating it again), `--data DIR` (train from the shards
//! `d3fields.distributed.generate_push_data` wrote to DIR,
//! `push_data::load_shards`, instead of simulating; `--train` is then
//! ignored), `--no-train` (evaluate the existing
//! `--model`), `--init PATH` (start training from that model's weights and
//! configuration, e.g. to fine-tune with `--rollout 5`), `--sensitivity-mm X`
//! (add a column: the simulator's own spread when each held-out push is
//! moved X mm sideways, a floor for any predictor that knows the push only
//! that well), `--huber-mm X` (the pseudo-Huber penalty of the loss:
//! quadratic below X mm of keypoint error, linear above; 0 = squared error,
//! as the shipped models were trained) [0], `--head NAME` the output head,
//! `displacement` (one displacement per keypoint) or `planar_rigid` (one
//! planar rigid motion per instance, decoded at its root; `OutputHead`)
//! [planar_rigid; the debris model, without roots, keeps displacement],
//! `--max-step-mm X` the training filter: drop sequences in which a keypoint
//! moves more than X mm in one sub-step [30] (also the held-out table's
//! "planar pushes" column), `--frame NAME` the graph's feature frame,
//! `world` or `push` (each sub-step's features turned so the pusher moves
//! along `+x`, which makes the network exactly equivariant to turns of the
//! scene; `GraphFrame`) [push; the debris model keeps world],
//! `--augment BOOL` a random yaw per training sequence and epoch [true],
//! `--mirror BOOL` also mirror half the training sequences each epoch
//! (`TrainParams::augment_mirror`) [false], `--seed N` the network's
//! initialisation and the training split and shuffles [0],
//! `--validation-steps N` the rollout length of the validation loss that
//! picks the kept epoch, 0 = `--rollout`'s (`TrainParams::validation_steps`) [0],
//! `--weight-average X` validate and keep an exponential moving average of
//! the weights with decay X, 0 = the live weights (`TrainParams::weight_average`) [0],
//! `--weight-decay X` AdamW's decoupled weight decay λ (`AdamParams::weight_decay`) [0].
//! `TRAIN_DYNAMICS_DEBUG=1` prints the loss curves.
//! `--debris` trains the debris task's model instead: 400 scenes of 100–300
//! pieces pushed by the debris task's paddle (`DEBRIS_PUSHER_WIDTH_M` wide,
//! `2 · DEBRIS_PUSHER_RADIUS_M` thick, held across the push) 3 mm above the
//! table (`DebrisParams::tip_height_m`), no instance roots, world-frame
//! features, at most 40 epochs, written to
//! `crates/d3fields-mppi/assets/debris_dynamics.safetensors`, wherever the flag
//! stands: the other flags change that recipe (`--model X --debris` writes X).
//! The model file is what `PushDynamics` loads with `checkpoint::load`; roll it
//! out with `RolloutParams { pusher_height: push_data::PUSHER_Z_M, .. }` (0 m, the default).
//! Errors print as one sentence on stderr, with exit status 1.

use std::error::Error;
use std::fmt::Display;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::str::FromStr;
use std::time::Instant;

use d3fields::push_data::{
    self, CategoryErrors, GenerateParams, HELD_OUT_PUSH_M, PlanarFilter, PushSample, PusherKind, centroid_xy,
    evaluate_category, planar_turn_deg, rigid_touch, rollout_push, sensitivity_m,
};
use d3fields_mppi::{
    AdamParams, GraphFrame, GraphParams, NetworkConfig, OutputHead, PointLoss, Progress, PropNet, PushSequences,
    Sequence, TrainParams, checkpoint,
};
use sim_rapier::Category;

type AnyError = Box<dyn Error + Send + Sync>;

/// Where `--debris` writes its model.
const DEBRIS_MODEL: &str = "crates/d3fields-mppi/assets/debris_dynamics.safetensors";

/// Settings of one run.
#[derive(Clone, Debug)]
struct Settings {
    train: usize,
    test: usize,
    epochs: usize,
    hidden: usize,
    propagation: usize,
    radius: f32,
    lr: f32,
    batch: usize,
    rollout: usize,
    patience: usize,
    push_m: f64,
    seed_base: u64,
    test_seed_base: u64,
    model: PathBuf,
    data_dir: PathBuf,
    no_train: bool,
    reuse_data: bool,
    data: Option<PathBuf>,
    roots: bool,
    pusher_neighbors: usize,
    limit: usize,
    lr_decay: f32,
    augment: bool,
    debris: bool,
    init: Option<PathBuf>,
    sensitivity_mm: f64,
    huber_mm: f32,
    head: OutputHead,
    max_step_m: f32,
    frame: GraphFrame,
    mirror: bool,
    seed: u64,
    validation_steps: usize,
    weight_average: f32,
    weight_decay: f32,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            train: 560,
            test: 12,
            epochs: 100,
            hidden: 64,
            propagation: 4,
            radius: 0.06,
            lr: 2e-3,
            batch: 8,
            rollout: 1,
            patience: 10,
            push_m: push_data::PUSH_LENGTH_M,
            seed_base: push_data::SEED_BASE,
            test_seed_base: 900_000,
            model: PathBuf::from("crates/d3fields-mppi/assets/push_dynamics.safetensors"),
            data_dir: PathBuf::from("target/train_dynamics"),
            no_train: false,
            reuse_data: false,
            data: None,
            roots: true,
            pusher_neighbors: 8,
            limit: usize::MAX,
            lr_decay: 0.97,
            augment: true,
            debris: false,
            init: None,
            sensitivity_mm: 0.0,
            huber_mm: 0.0,
            head: OutputHead::PlanarRigid,
            max_step_m: PlanarFilter::default().max_step_m,
            frame: GraphFrame::Push,
            mirror: false,
            seed: 0,
            validation_steps: 0,
            weight_average: 0.0,
            weight_decay: 0.0,
        }
    }
}

/// `value` of `flag` parsed as a `T`, or a sentence saying why not.
fn parse<T: FromStr>(flag: &str, value: &str) -> Result<T, String>
where
    T::Err: Display,
{
    value.parse().map_err(|e| format!("{flag} cannot take {value:?}: {e}"))
}

impl Settings {
    /// The `--debris` recipe: the debris model's paths, counts and graph.
    fn debris() -> Self {
        Self {
            debris: true,
            model: PathBuf::from(DEBRIS_MODEL),
            data_dir: PathBuf::from("target/train_debris"),
            train: 400,
            test: 12,
            epochs: 40,
            roots: false,
            head: OutputHead::Displacement,
            frame: GraphFrame::World,
            ..Self::default()
        }
    }

    fn from_args() -> Result<Self, String> {
        let argv: Vec<String> = std::env::args().skip(1).collect();
        // `--debris` picks the recipe the other flags then change, wherever it
        // stands: `--model X --debris` must not write over the shipped model.
        let mut s = if argv.iter().any(|a| a == "--debris") { Self::debris() } else { Self::default() };
        let mut args = argv.into_iter();
        while let Some(flag) = args.next() {
            if flag == "--no-train" {
                s.no_train = true;
                continue;
            }
            if flag == "--reuse-data" {
                s.reuse_data = true;
                continue;
            }
            if flag == "--debris" {
                continue;
            }
            let value = args.next().ok_or_else(|| format!("{flag} needs a value"))?;
            let v = value.as_str();
            match flag.as_str() {
                "--train" => s.train = parse(&flag, v)?,
                "--test" => s.test = parse(&flag, v)?,
                "--epochs" => s.epochs = parse(&flag, v)?,
                "--hidden" => s.hidden = parse(&flag, v)?,
                "--propagation" => s.propagation = parse(&flag, v)?,
                "--radius" => s.radius = parse(&flag, v)?,
                "--lr" => s.lr = parse(&flag, v)?,
                "--batch" => s.batch = parse(&flag, v)?,
                "--rollout" => s.rollout = parse(&flag, v)?,
                "--patience" => s.patience = parse(&flag, v)?,
                "--roots" => s.roots = parse(&flag, v)?,
                "--limit" => s.limit = parse(&flag, v)?,
                "--lr-decay" => s.lr_decay = parse(&flag, v)?,
                "--augment" => s.augment = parse(&flag, v)?,
                "--pusher-neighbors" => s.pusher_neighbors = parse(&flag, v)?,
                "--push-cm" => s.push_m = parse::<f64>(&flag, v)? / 100.0,
                "--seed-base" => s.seed_base = parse(&flag, v)?,
                "--test-seed-base" => s.test_seed_base = parse(&flag, v)?,
                "--model" => s.model = PathBuf::from(value),
                "--data-dir" => s.data_dir = PathBuf::from(value),
                "--data" => s.data = Some(PathBuf::from(value)),
                "--init" => s.init = Some(PathBuf::from(value)),
                "--sensitivity-mm" => s.sensitivity_mm = parse(&flag, v)?,
                "--huber-mm" => s.huber_mm = parse(&flag, v)?,
                "--max-step-mm" => s.max_step_m = parse::<f32>(&flag, v)? / 1000.0,
                "--mirror" => s.mirror = parse(&flag, v)?,
                "--seed" => s.seed = parse(&flag, v)?,
                "--validation-steps" => s.validation_steps = parse(&flag, v)?,
                "--weight-average" => s.weight_average = parse(&flag, v)?,
                "--weight-decay" => s.weight_decay = parse(&flag, v)?,
                "--frame" => {
                    s.frame = GraphFrame::from_name(v).ok_or_else(|| format!("--frame takes world or push, got {v}"))?
                }
                "--head" => {
                    s.head = OutputHead::from_name(v)
                        .ok_or_else(|| format!("--head takes displacement or planar_rigid, got {v}"))?
                }
                other => return Err(format!("unknown flag {other}")),
            }
        }
        Ok(s)
    }

    /// The scenes of `count` pushes of `push_length_m` from `seed_base`.
    fn scenes(&self, seed_base: u64, count: usize, push_length_m: f64) -> GenerateParams {
        if self.debris {
            GenerateParams::debris(seed_base, count, push_length_m)
        } else {
            GenerateParams::objects(seed_base, count, push_length_m)
        }
    }

    fn pusher(&self) -> PusherKind {
        if self.debris { PusherKind::Paddle } else { PusherKind::Rod }
    }

    fn filter(&self) -> PlanarFilter {
        PlanarFilter::with_max_step_m(self.max_step_m)
    }
}

fn debug() -> bool {
    std::env::var_os("TRAIN_DYNAMICS_DEBUG").is_some()
}

/// The size of file `path` in bytes.
fn file_len(path: &Path) -> Result<u64, String> {
    std::fs::metadata(path).map(|m| m.len()).map_err(|e| format!("reading {}: {e}", path.display()))
}

/// Simulates the pushes of `params`, printing the redrawn ones in debug mode.
fn generate(params: &GenerateParams) -> Result<Vec<PushSample>, AnyError> {
    let generated = push_data::generate_pushes(params)?;
    if debug() {
        for r in &generated.redraws {
            eprintln!("{r}");
        }
    }
    Ok(generated.samples)
}

/// The training data set: loaded (`--reuse-data`) or simulated and written,
/// then filtered to the planar pushes.
fn training_data(s: &Settings) -> Result<PushSequences, AnyError> {
    let t_gen = Instant::now();
    let data_path = push_data::data_set_path(&s.data_dir);
    let data = if let Some(dir) = &s.data {
        let data = push_data::load_shards(dir)?;
        println!("data: {} sequences from the shards in {}", data.sequences().len(), dir.display());
        data.save(&data_path)?;
        data
    } else if s.reuse_data && data_path.exists() {
        PushSequences::load(&data_path)?
    } else {
        let samples = generate(&s.scenes(s.seed_base, s.train, s.push_m))?;
        push_data::write_data_set(samples, &s.data_dir)?
    };
    let gen_s = t_gen.elapsed().as_secs_f64();
    let total = data.sequences().len();
    let filter = s.filter();
    let data = filter.keep_planar(&data, s.limit)?;
    println!(
        "kept {} of {total} sequences (the rest tipped, flipped, fell or spun fast: a keypoint moved > {} m or > {} m in z in one sub-step)",
        data.sequences().len(),
        s.max_step_m,
        filter.max_step_dz_m
    );
    let frames: usize = data.sequences().iter().map(Sequence::num_frames).sum();
    println!(
        "data: {} sequences ({}), {frames} frames, {} bytes -> {}; generated in {gen_s:.1} s",
        data.sequences().len(),
        if s.data.is_some() { "from shards".to_string() } else { format!("{} requested", s.train) },
        file_len(&data_path)?,
        data_path.display()
    );
    Ok(data)
}

/// Trains a network on `data` (from `--init`'s weights or a fresh one) and saves it to `--model`.
fn train(s: &Settings, data: &PushSequences) -> Result<PropNet, AnyError> {
    let config = NetworkConfig {
        hidden: s.hidden,
        mlp_layers: 2,
        propagation_steps: s.propagation,
        graph: GraphParams {
            radius: s.radius,
            max_neighbors: 10,
            displacement_scale: 0.02,
            pusher: s.pusher().graph_shape(),
            max_pusher_neighbors: s.pusher_neighbors,
            instance_roots: s.roots,
            frame: s.frame,
        },
        threads: 0,
        head: s.head,
    };
    let mut net = match &s.init {
        Some(path) => checkpoint::load(path)?,
        None => PropNet::new(config, s.seed)?,
    };
    let params = TrainParams {
        epochs: s.epochs,
        batch_size: s.batch,
        learning_rate: s.lr,
        lr_decay: s.lr_decay,
        patience: s.patience,
        rollout_steps: s.rollout,
        progress: Progress::Bar,
        augment_yaw: s.augment,
        augment_mirror: s.mirror,
        seed: s.seed,
        validation_steps: s.validation_steps,
        weight_average: s.weight_average,
        adam: AdamParams { weight_decay: s.weight_decay, ..AdamParams::default() },
        loss: if s.huber_mm > 0.0 {
            PointLoss::PseudoHuber { delta: s.huber_mm / (1000.0 * net.config().graph.displacement_scale) }
        } else {
            PointLoss::Squared
        },
        ..TrainParams::default()
    };
    let t_train = Instant::now();
    let report = d3fields_mppi::train(&mut net, data, &params)?;
    let train_s = t_train.elapsed().as_secs_f64();
    if debug() {
        eprintln!(
            "train loss per epoch {:?}\nvalidation loss per epoch {:?}",
            report.train_loss, report.validation_loss
        );
    }
    println!(
        "training: {} epochs in {train_s:.1} s ({:.2} s/epoch); best epoch {} validation loss {:.4} (no motion {:.4}); last train loss {:.4}",
        report.train_loss.len(),
        train_s / report.train_loss.len().max(1) as f64,
        report.best_epoch + 1,
        report.best_validation_loss,
        report.baseline_validation_loss,
        report.train_loss.last().copied().unwrap_or(f32::NAN)
    );
    if let Some(dir) = s.model.parent() {
        std::fs::create_dir_all(dir).map_err(|e| format!("creating {}: {e}", dir.display()))?;
    }
    checkpoint::save(&net, &s.model)?;
    println!("model: {} ({} parameters, {} bytes)", s.model.display(), net.num_params(), file_len(&s.model)?);
    Ok(net)
}

/// Prints each held-out push's centroid travel and turn (debug mode).
fn print_push_diagnostics(s: &Settings, category: Category, tests: &[PushSample], errors: &CategoryErrors) {
    for (t, x) in tests.iter().filter(|t| t.category == category).zip(&errors.predictions) {
        let seq = &t.sequence;
        let (x0, xf) = (seq.frame(0), seq.frame(seq.num_frames() - 1));
        // Centroid travel: predicted, true, rigid touch (mm), and the
        // frame-by-frame centroid error of the learned rollout.
        let c0 = centroid_xy(x0);
        let (cp, cf, cr) =
            (centroid_xy(x), centroid_xy(xf), centroid_xy(&rigid_touch(x0, &rollout_push(t), s.pusher())));
        let len = |a: [f32; 2]| 1000.0 * (a[0] - c0[0]).hypot(a[1] - c0[1]);
        eprintln!(
            "{} seed {}: centroid travel learned {:.1} true {:.1} rigid touch {:.1}; learned centroid error {:.1} mm; turn learned {:.1} true {:.1} deg",
            category.name(),
            seq.seed,
            len(cp),
            len(cf),
            len(cr),
            1000.0 * (cp[0] - cf[0]).hypot(cp[1] - cf[1]),
            planar_turn_deg(x0, x),
            planar_turn_deg(x0, xf)
        );
    }
}

/// Evaluates `net` on the held-out pushes and prints the table.
fn evaluate(s: &Settings, net: &PropNet, t_eval: Instant) -> Result<(), AnyError> {
    let mut scenes = s.scenes(s.test_seed_base, 0, HELD_OUT_PUSH_M);
    scenes.count = s.test * scenes.categories.len();
    let tests = generate(&scenes)?;
    println!(
        "held-out: {} pushes of 10 cm (seeds from {}), generated in {:.1} s",
        tests.len(),
        s.test_seed_base,
        t_eval.elapsed().as_secs_f64()
    );
    println!();
    println!("median keypoint error after the full 10 cm push (mm), pooled over the held-out pushes' keypoints:");
    let floor_head = if s.sensitivity_mm > 0.0 {
        format!(" simulator, push {} mm sideways |", s.sensitivity_mm)
    } else {
        String::new()
    };
    println!(
        "| category | pushes | learned | learned + rigid projection | no motion | rigid touch | learned, planar pushes (count) |{floor_head}"
    );
    println!("|---|---|---|---|---|---|---|{}", if s.sensitivity_mm > 0.0 { "---|" } else { "" });
    for &category in &scenes.categories {
        let errors = evaluate_category(net, &tests, category, &s.filter())?;
        if debug() {
            print_push_diagnostics(s, category, &tests, &errors);
        }
        if s.debris {
            let d = errors.debris_summary();
            println!(
                "(debris, mean instead of median: learned {:.1}, no motion {:.1}, each touched piece moves {:.1} mm)",
                d.mean_learned_mm, d.mean_no_motion_mm, d.mean_rigid_touch_mm
            );
            println!(
                "(debris, the {} keypoints that moved > 5 mm, median: learned {:.1}, no motion {:.1}, each touched piece moves {:.1} mm)",
                d.moved_keypoints, d.moved_learned_mm, d.moved_no_motion_mm, d.moved_rigid_touch_mm
            );
        }
        let m = errors.summary();
        let floor = if s.sensitivity_mm > 0.0 {
            format!(" {:.1} |", 1000.0 * sensitivity_m(&tests, category, s.sensitivity_mm / 1000.0)?)
        } else {
            String::new()
        };
        println!(
            "| {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} ({}) |{floor}",
            category.name(),
            m.pushes,
            m.learned_mm,
            m.learned_rigid_mm,
            m.no_motion_mm,
            m.rigid_touch_mm,
            m.planar_learned_mm,
            m.planar_pushes
        );
    }
    Ok(())
}

fn run() -> Result<(), AnyError> {
    let s = Settings::from_args()?;
    let t_all = Instant::now();
    std::fs::create_dir_all(&s.data_dir).map_err(|e| format!("creating {}: {e}", s.data_dir.display()))?;
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| {
            c.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into());
    println!("CPU: {cpu}, {} rayon threads; settings {s:?}", rayon::current_num_threads());
    let net = if s.no_train { checkpoint::load(&s.model)? } else { train(&s, &training_data(&s)?)? };
    // Held-out pushes on unseen instances.
    let t_eval = Instant::now();
    evaluate(&s, &net, t_eval)?;
    println!();
    println!("evaluation {:.1} s; total {:.1} s", t_eval.elapsed().as_secs_f64(), t_all.elapsed().as_secs_f64());
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("train_dynamics: {e}");
            ExitCode::FAILURE
        }
    }
}
