//! Seeded rearrangement tasks: the scene to start from, each object's goal
//! pose, and the goal images that express the goal.
//!
//! A goal image is rendered from a *separate* goal scene whose objects are
//! other instances of the same categories (the goal scene has its own seed, so
//! scale `∈ [0.8, 1.2]`, aspect and colour differ) placed at the goal poses.
//! The planner sees only that image; the goal poses are the ground truth the
//! success metric uses.

use std::f64::consts::{FRAC_PI_2, PI};
use std::fmt;
use std::str::FromStr;

use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim_rapier::{Category, ObjectSpec, SceneSpec};

use super::error::{RearrangeError, Result};

/// The tasks of the benchmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Task {
    /// One object (t_block, shoe or box) to a goal pose 10–25 cm and up to 90° away.
    PushSingle,
    /// Two or three objects (shoe, mug, box) to a goal arrangement.
    PushMulti,
    /// A pile of debris gathered into a goal region.
    Debris,
    /// Two or three objects whose goal is given as two images, each showing a
    /// subset of them.
    Compositional,
}

impl Task {
    /// Every task, in benchmark order.
    pub const ALL: [Task; 4] = [Task::PushSingle, Task::PushMulti, Task::Debris, Task::Compositional];

    /// The task's name as the command line spells it.
    pub fn name(self) -> &'static str {
        match self {
            Task::PushSingle => "push_single",
            Task::PushMulti => "push_multi",
            Task::Debris => "debris",
            Task::Compositional => "compositional",
        }
    }
}

impl fmt::Display for Task {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Task {
    type Err = RearrangeError;
    fn from_str(s: &str) -> Result<Self> {
        Task::ALL.into_iter().find(|t| t.name() == s).ok_or_else(|| RearrangeError::InvalidArgument {
            argument: "task",
            reason: format!("unknown task `{s}`; expected one of push_single, push_multi, debris, compositional"),
        })
    }
}

/// A pose on the table plane: position `(x, y)` and yaw about world `z`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarPose {
    /// `x`, world frame, metres.
    pub x_m: f64,
    /// `y`, world frame, metres.
    pub y_m: f64,
    /// Yaw about world `z`, radians.
    pub yaw_rad: f64,
}

impl PlanarPose {
    /// The pose `(x, y, yaw)`.
    ///
    /// ```
    /// let p = d3fields::rearrange::PlanarPose::new(0.1, -0.05, 0.3);
    /// assert_eq!(p.x_m, 0.1);
    /// ```
    pub fn new(x_m: f64, y_m: f64, yaw_rad: f64) -> Self {
        Self { x_m, y_m, yaw_rad }
    }

    /// The planar pose of a 3D pose (its translation's `x, y` and its yaw).
    pub fn of(pose_in_world: &Isometry3<f64>) -> Self {
        let (_, _, yaw) = pose_in_world.rotation.euler_angles();
        Self { x_m: pose_in_world.translation.x, y_m: pose_in_world.translation.y, yaw_rad: yaw }
    }

    /// This pose with the given height: a 3D pose with `z = z_m`, yaw about `z`.
    pub fn at_height(&self, z_m: f64) -> Isometry3<f64> {
        Isometry3::new(Vector3::new(self.x_m, self.y_m, z_m), Vector3::z() * self.yaw_rad)
    }
}

/// One object of a task.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskObject {
    /// Its category.
    pub category: Category,
    /// Where it starts.
    pub start: PlanarPose,
    /// Where it should end (for debris: the centre of the goal region; the
    /// debris "pose" is the pieces' centroid).
    pub goal: PlanarPose,
}

/// One goal image: a goal scene showing some of the task's objects.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalImageSpec {
    /// The goal scene's seed (other instances than the task scene's).
    pub scene_seed: u64,
    /// Indices into [`TaskSpec::objects`] this image shows and constrains.
    pub objects: Vec<usize>,
}

/// A seeded task instance.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskSpec {
    /// The task.
    pub task: Task,
    /// The seed it was made from.
    pub seed: u64,
    /// The objects; object `i` has instance id `i + 1` in the task scene.
    pub objects: Vec<TaskObject>,
    /// The goal images.
    pub goal_images: Vec<GoalImageSpec>,
    /// For [`Task::Debris`]: the radius of the goal region, metres
    /// ([`debris_region_radius_m`]).
    pub goal_radius_m: f64,
    /// For [`Task::Debris`]: the number of debris pieces.
    pub debris_count: usize,
}

/// Where object centres start and end, world frame, metres: inside what the
/// reference camera sees and the arm reaches comfortably.
pub const WORKSPACE_M: [[f64; 2]; 2] = [[-0.26, 0.08], [-0.2, 0.2]];

/// A keep-out radius per category for placing objects apart, metres.
fn footprint_radius_m(category: Category) -> f64 {
    match category {
        Category::Shoe => 0.15,
        Category::Mug => 0.08,
        Category::Box => 0.07,
        Category::TBlock => 0.09,
        Category::Debris => 0.08,
    }
}

fn inside(x: f64, y: f64, margin: f64) -> bool {
    (WORKSPACE_M[0][0] + margin..=WORKSPACE_M[0][1] - margin).contains(&x)
        && (WORKSPACE_M[1][0] + margin..=WORKSPACE_M[1][1] - margin).contains(&y)
}

fn apart(placed: &[(f64, f64, f64)], x: f64, y: f64, r: f64) -> bool {
    placed.iter().all(|&(px, py, pr)| (px - x).hypot(py - y) >= pr + r)
}

/// Draws non-overlapping start poses and goal poses `distance_m` away (a
/// random direction) turned by up to `max_turn_rad`.
fn draw_objects(
    rng: &mut ChaCha8Rng,
    categories: &[Category],
    distance_m: (f64, f64),
    max_turn_rad: f64,
) -> Result<Vec<TaskObject>> {
    for _attempt in 0..2000 {
        let (mut starts, mut goals, mut objects) = (Vec::new(), Vec::new(), Vec::new());
        let mut ok = true;
        for &category in categories {
            let r = footprint_radius_m(category);
            let mut placed = false;
            for _ in 0..200 {
                let (x, y) = (
                    rng.random_range(WORKSPACE_M[0][0]..WORKSPACE_M[0][1]),
                    rng.random_range(WORKSPACE_M[1][0]..WORKSPACE_M[1][1]),
                );
                let yaw = rng.random_range(-PI..PI);
                let d = rng.random_range(distance_m.0..=distance_m.1);
                let heading = rng.random_range(-PI..PI);
                let (gx, gy) = (x + d * heading.cos(), y + d * heading.sin());
                let turn = rng.random_range(-max_turn_rad..=max_turn_rad);
                if inside(x, y, 0.02) && inside(gx, gy, 0.02) && apart(&starts, x, y, r) && apart(&goals, gx, gy, r) {
                    starts.push((x, y, r));
                    goals.push((gx, gy, r));
                    objects.push(TaskObject {
                        category,
                        start: PlanarPose::new(x, y, yaw),
                        goal: PlanarPose::new(gx, gy, wrap(yaw + turn)),
                    });
                    placed = true;
                    break;
                }
            }
            if !placed {
                ok = false;
                break;
            }
        }
        if ok {
            return Ok(objects);
        }
    }
    Err(RearrangeError::InvalidArgument { argument: "seed", reason: "no non-overlapping placement found".into() })
}

/// The nominal edge of a debris piece at scale 1, metres (the simulator's
/// pieces are 6 mm cubes and balls, scaled by 0.8–1.2).
pub const DEBRIS_PIECE_M: f64 = 0.006;

/// Half the thickness of the debris task's paddle, metres (its
/// `SceneSpec::pusher_radius_m`): 2 cm thick, like the objects' rod.
pub const DEBRIS_PUSHER_RADIUS_M: f64 = 0.01;

/// Width of the debris task's paddle, held across every push, metres: it
/// carries a band of pieces twice as wide as the 6 cm rod it replaced, with
/// a flat face that spills fewer of them sideways.
pub const DEBRIS_PUSHER_WIDTH_M: f64 = 0.12;

/// The goal region's radius for `count` debris pieces: a disc of 3 × their
/// footprint, `r = √(3 n s² / π)` with `s` = [`DEBRIS_PIECE_M`] (59 mm for
/// 100 pieces, 102 mm for 300). The simulator lays the pieces out on a grid
/// with 1.6 s pitch, so the start patch would fit about as well.
pub fn debris_region_radius_m(count: usize) -> f64 {
    (3.0 * count as f64 * DEBRIS_PIECE_M * DEBRIS_PIECE_M / PI).sqrt()
}

/// The debris patch's start and the goal region's centre 10–16 cm away,
/// both at least half the region's radius inside the workspace.
fn draw_debris(rng: &mut ChaCha8Rng, radius_m: f64) -> Result<Vec<TaskObject>> {
    let margin = 0.5 * radius_m;
    for _ in 0..2000 {
        let (x, y) = (
            rng.random_range(WORKSPACE_M[0][0]..WORKSPACE_M[0][1]),
            rng.random_range(WORKSPACE_M[1][0]..WORKSPACE_M[1][1]),
        );
        let d = rng.random_range(0.10..=0.16);
        let heading: f64 = rng.random_range(-PI..PI);
        let (gx, gy) = (x + d * heading.cos(), y + d * heading.sin());
        if inside(x, y, margin) && inside(gx, gy, margin) {
            return Ok(vec![TaskObject {
                category: Category::Debris,
                start: PlanarPose::new(x, y, 0.0),
                goal: PlanarPose::new(gx, gy, 0.0),
            }]);
        }
    }
    Err(RearrangeError::InvalidArgument { argument: "seed", reason: "no debris placement found".into() })
}

/// `a` wrapped into `(−π, π]`.
pub fn wrap(a: f64) -> f64 {
    let mut a = a % (2.0 * PI);
    if a > PI {
        a -= 2.0 * PI;
    } else if a <= -PI {
        a += 2.0 * PI;
    }
    a
}

impl TaskSpec {
    /// The task instance of `task` for `seed`.
    ///
    /// ```
    /// use d3fields::rearrange::{Task, TaskSpec};
    /// let spec = TaskSpec::new(Task::PushSingle, 0).unwrap();
    /// assert_eq!(spec.objects.len(), 1);
    /// let o = &spec.objects[0];
    /// let d = (o.goal.x_m - o.start.x_m).hypot(o.goal.y_m - o.start.y_m);
    /// assert!((0.1..=0.25).contains(&d));
    /// ```
    pub fn new(task: Task, seed: u64) -> Result<Self> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x005E_ED0F_7A5C);
        let goal_seed = seed.wrapping_mul(7919).wrapping_add(1_000_003);
        let (objects, goal_images, goal_radius_m, debris_count) = match task {
            Task::PushSingle => {
                let category = [Category::TBlock, Category::Shoe, Category::Box][(seed % 3) as usize];
                let objects = draw_objects(&mut rng, &[category], (0.10, 0.25), FRAC_PI_2)?;
                (objects, vec![GoalImageSpec { scene_seed: goal_seed, objects: vec![0] }], 0.0, 0)
            }
            Task::PushMulti | Task::Compositional => {
                let categories: &[Category] = if seed.is_multiple_of(2) {
                    &[Category::Shoe, Category::Mug, Category::Box]
                } else {
                    &[Category::Shoe, Category::Box]
                };
                let objects = draw_objects(&mut rng, categories, (0.10, 0.20), FRAC_PI_2 / 2.0)?;
                let images = if task == Task::PushMulti {
                    vec![GoalImageSpec { scene_seed: goal_seed, objects: (0..objects.len()).collect() }]
                } else {
                    vec![
                        GoalImageSpec { scene_seed: goal_seed, objects: vec![0] },
                        GoalImageSpec { scene_seed: goal_seed + 1, objects: (1..objects.len()).collect() },
                    ]
                };
                (objects, images, 0.0, 0)
            }
            Task::Debris => {
                let count = rng.random_range(100..=300);
                let radius = debris_region_radius_m(count);
                let objects = draw_debris(&mut rng, radius)?;
                (objects, vec![GoalImageSpec { scene_seed: goal_seed, objects: vec![0] }], radius, count)
            }
        };
        Ok(Self { task, seed, objects, goal_images, goal_radius_m, debris_count })
    }

    /// The task scene: the objects at their start poses.
    pub fn scene_spec(&self) -> SceneSpec {
        let objects = self
            .objects
            .iter()
            .map(|o| ObjectSpec::at(o.category, o.start.x_m, o.start.y_m, o.start.yaw_rad))
            .collect();
        let mut spec = SceneSpec::with_objects(self.seed, objects);
        if self.task == Task::Debris {
            spec.debris_count = Some(self.debris_count);
            spec.pusher_radius_m = DEBRIS_PUSHER_RADIUS_M;
            spec.pusher_width_m = DEBRIS_PUSHER_WIDTH_M;
        }
        spec
    }

    /// The goal scene of goal image `image`: other instances of its objects
    /// at their goal poses (instance ids `1..` in the order of
    /// [`GoalImageSpec::objects`]). For [`Task::Debris`], the empty table:
    /// the goal region is drawn onto its image ([`super::render_goals`]).
    pub fn goal_scene_spec(&self, image: usize) -> Result<SceneSpec> {
        let spec = self.goal_images.get(image).ok_or_else(|| RearrangeError::InvalidArgument {
            argument: "image",
            reason: format!("{image} ≥ {} goal images", self.goal_images.len()),
        })?;
        if self.task == Task::Debris {
            return Ok(SceneSpec::with_objects(spec.scene_seed, Vec::new()));
        }
        let objects = spec
            .objects
            .iter()
            .map(|&i| {
                let o = &self.objects[i];
                ObjectSpec::at(o.category, o.goal.x_m, o.goal.y_m, o.goal.yaw_rad)
            })
            .collect();
        Ok(SceneSpec::with_objects(spec.scene_seed, objects))
    }
}
