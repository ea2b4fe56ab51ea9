//! Push data for the learned dynamics: simulated push sequences, the filter
//! that keeps the planar ones for training, and the held-out evaluation
//! against two baselines. `examples/train_dynamics.rs` is the command line
//! over it.
//!
//! 1. **Data** ([`generate_pushes`]). Scene `i` has one object of category
//!    `categories[i % len]` built with simulator seed `seed_base + i`
//!    (instance size, aspect, placement and yaw all follow from the seed), or
//!    a debris pile of 100–300 pieces. A random push (direction, lateral
//!    offset across the object, starting 0.5–3 cm before first contact,
//!    seeded) is executed once, continuously, and the keypoints are recorded
//!    each time the planned tip has travelled another [`SUBSTEP_M`] sub-step.
//!    Unreachable pushes are redrawn ([`Redraw`]). [`write_data_set`] stores
//!    the sequences as safetensors with a text [`manifest`]; for many
//!    machines, [`GenerateParams::shards`] cuts the scenes into shards,
//!    [`generate_shard`] simulates one to bytes and [`load_shards`] reads a
//!    folder of them back as one data set.
//! 2. **Training data** ([`PlanarFilter`]). Sequences in which the object
//!    tipped, flipped, fell or spun fast are dropped.
//! 3. **Evaluation** ([`evaluate_category`]). Held-out [`HELD_OUT_PUSH_M`]
//!    pushes on unseen instances: the keypoint error after the full push for
//!    the learned model rolled out sub-step by sub-step, the no-motion
//!    baseline (the first frame) and the rigid "move what the pusher touches"
//!    baseline ([`rigid_touch`]); [`sensitivity_m`] gives the simulator's own
//!    spread under a sideways shift of the push.

mod baseline;
mod evaluate;
mod filter;
mod generate;
mod pusher;
mod seeded;
mod store;

pub use crate::error::{Error as PushDataError, Result};
pub use baseline::{rigid_touch, rigid_touch_each};
pub use evaluate::{
    CategoryErrors, CategorySummary, DebrisSummary, HELD_OUT_PUSH_M, MOVED_M, centroid_xy, evaluate_category,
    keypoint_errors_m, keypoint_errors_where_moved_m, median, planar_turn_deg, predict_final, rollout_push,
    sensitivity_m,
};
pub use filter::PlanarFilter;
pub use generate::{
    GenerateParams, GeneratedPushes, KEYPOINTS, OBJECT_CATEGORIES, PUSH_LENGTH_M, PUSHER_Z_M, PushSample, Redraw,
    SEED_BASE, SHARD_SCENES, SUBSTEP_M, ScenePush, generate_push, generate_pushes,
};
pub use pusher::PusherKind;
pub use store::{
    DATA_SET_FILE, MANIFEST_FILE, data_set_path, generate_shard, load_shards, manifest, shard_file_name, write_data_set,
};
