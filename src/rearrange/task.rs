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
use sim_rapier::{Category, GripperGeometry, ObjectSpec, PadSpec, SceneSpec};

use crate::error::{Error, Result};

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
    /// Three shoes picked and placed into the row a goal image of other shoes shows.
    ShoeRow,
    /// Two or three mugs placed upright onto pads, one of them starting on a box.
    MugPads,
    /// The office desk: a shoe and a box placed to match one goal image,
    /// then a mug placed onto its pad by a second image.
    Desk,
}

impl Task {
    /// Every task, in benchmark order.
    pub const ALL: [Task; 7] = [
        Task::PushSingle,
        Task::PushMulti,
        Task::Debris,
        Task::Compositional,
        Task::ShoeRow,
        Task::MugPads,
        Task::Desk,
    ];

    /// The task's name as the command line spells it.
    pub fn name(self) -> &'static str {
        match self {
            Task::PushSingle => "push_single",
            Task::PushMulti => "push_multi",
            Task::Debris => "debris",
            Task::Compositional => "compositional",
            Task::ShoeRow => "shoe_row",
            Task::MugPads => "mug_pads",
            Task::Desk => "desk",
        }
    }

    /// The skill the task's objects are moved with.
    pub fn skill(self) -> Skill {
        match self {
            Task::ShoeRow | Task::MugPads | Task::Desk => Skill::PickPlace,
            _ => Skill::Push,
        }
    }
}

/// How a task moves its objects.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Skill {
    /// Pushes with the rod (or the paddle).
    Push,
    /// Pick-and-place with the gripper.
    PickPlace,
}

impl fmt::Display for Task {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Task {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Task::ALL.into_iter().find(|t| t.name() == s).ok_or_else(|| Error::InvalidArgument {
            argument: "task",
            reason: format!(
                "unknown task `{s}`; expected one of {}",
                Task::ALL.iter().map(|t| t.name()).collect::<Vec<_>>().join(", ")
            ),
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
    /// The height of what it rests on at the end (0: the table; a pad's
    /// thickness), metres.
    pub goal_support_m: f64,
    /// The task object it starts on (`None`: the table); that object comes
    /// earlier in [`TaskSpec::objects`].
    pub start_on: Option<usize>,
    /// Whether other objects of its category may take its goal instead (the
    /// goal names a slot, not an instance): success is then judged on the
    /// best assignment of objects to slots.
    pub interchangeable: bool,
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
    /// Pads on the table, in the task scene and in every goal scene.
    pub pads: Vec<PadSpec>,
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
                        goal_support_m: 0.0,
                        start_on: None,
                        interchangeable: false,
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
    Err(Error::InvalidArgument { argument: "seed", reason: "no non-overlapping placement found".into() })
}

/// Where the pick-and-place tasks put object centres, and the box the place
/// TCP is kept in (the default of `PickPlaceTaskParams::reach_xy_m`): where
/// the gripper reaches pointing down, metres. At `x ≤ 0` IK solves the tool
/// pointing down at every yaw and height up to `|y| = 0.32` m; the `x = 0.10`
/// edge is the limit, with 48 of 64 poses solved at `|y| = 0.26` m (and 32 at
/// 0.28 m).
pub const PICK_PLACE_WORKSPACE_M: [[f64; 2]; 2] = [[-0.30, 0.10], [-0.26, 0.26]];

/// The part of the table every footprint must stay inside, metres: what the
/// reference camera sees.
const VISIBLE_TABLE_M: [[f64; 2]; 2] = [[-0.43, 0.34], [-0.29, 0.29]];

/// Half the length and width of a category's top-view footprint at the
/// largest instance (scale 1.2, aspect 1.15), with 1 cm to spare, metres.
fn footprint_half_extents_m(category: Category) -> [f64; 2] {
    match category {
        Category::Shoe => [0.155, 0.06],
        Category::Mug => [0.085, 0.06],
        Category::Box => [0.065, 0.05],
        Category::TBlock => [0.085, 0.085],
        Category::Debris => [0.08, 0.08],
    }
}

/// An oriented footprint: centre, yaw, half extents.
type Footprint = ([f64; 2], f64, [f64; 2]);

/// Whether two oriented rectangles overlap (separating axes).
fn overlap(a: &Footprint, b: &Footprint) -> bool {
    let axes = |yaw: f64| [[yaw.cos(), yaw.sin()], [-yaw.sin(), yaw.cos()]];
    let d = [b.0[0] - a.0[0], b.0[1] - a.0[1]];
    let (aa, ba) = (axes(a.1), axes(b.1));
    let radius = |axes: &[[f64; 2]; 2], h: [f64; 2], n: [f64; 2]| {
        h[0] * (axes[0][0] * n[0] + axes[0][1] * n[1]).abs() + h[1] * (axes[1][0] * n[0] + axes[1][1] * n[1]).abs()
    };
    aa.iter().chain(ba.iter()).all(|n| {
        let dist = (d[0] * n[0] + d[1] * n[1]).abs();
        dist <= radius(&aa, a.2, *n) + radius(&ba, b.2, *n)
    })
}

/// Whether a footprint's centre lies in the pick-and-place workspace and all
/// of it on the visible table.
fn inside_pick_place(f: &Footprint) -> bool {
    let [[x0, x1], [y0, y1]] = VISIBLE_TABLE_M;
    let [[cx0, cx1], [cy0, cy1]] = PICK_PLACE_WORKSPACE_M;
    let (c, s) = (f.1.cos(), f.1.sin());
    let centre_ok = (cx0..=cx1).contains(&f.0[0]) && (cy0..=cy1).contains(&f.0[1]);
    centre_ok
        && [[-1.0, -1.0], [1.0, -1.0], [-1.0, 1.0], [1.0, 1.0]].iter().all(|[u, v]| {
            let x = f.0[0] + c * u * f.2[0] - s * v * f.2[1];
            let y = f.0[1] + s * u * f.2[0] + c * v * f.2[1];
            (x0..=x1).contains(&x) && (y0..=y1).contains(&y)
        })
}

/// Draws a start pose for `category` clear of every footprint in `taken`.
fn draw_free(rng: &mut ChaCha8Rng, category: Category, taken: &[Footprint]) -> Option<Footprint> {
    let [[x0, x1], [y0, y1]] = PICK_PLACE_WORKSPACE_M;
    (0..400).find_map(|_| {
        let f = (
            [rng.random_range(x0..x1), rng.random_range(y0..y1)],
            rng.random_range(-PI..PI),
            footprint_half_extents_m(category),
        );
        (inside_pick_place(&f) && taken.iter().all(|t| !overlap(t, &f))).then_some(f)
    })
}

/// Three shoes: a goal row of slots side by side (toes one way, 12.5 cm
/// apart across the row) and start poses clear of the row and of each other.
fn draw_shoe_row(rng: &mut ChaCha8Rng) -> Result<Vec<TaskObject>> {
    let n = 3;
    for _ in 0..500 {
        let row_yaw: f64 = rng.random_range(-0.3..0.3);
        let centre = [rng.random_range(-0.28..0.08), rng.random_range(-0.1..0.1)];
        let across = [-row_yaw.sin(), row_yaw.cos()];
        let half = footprint_half_extents_m(Category::Shoe);
        let slots: Vec<Footprint> = (0..n)
            .map(|k| {
                let off = 0.125 * (k as f64 - (n - 1) as f64 / 2.0);
                (
                    [centre[0] + off * across[0], centre[1] + off * across[1]],
                    wrap(row_yaw + rng.random_range(-0.1..0.1)),
                    half,
                )
            })
            .collect();
        if !slots.iter().all(inside_pick_place) {
            continue;
        }
        let mut taken = slots.clone();
        let mut objects = Vec::new();
        for slot in &slots {
            let Some(start) = draw_free(rng, Category::Shoe, &taken) else { break };
            taken.push(start);
            objects.push(TaskObject {
                category: Category::Shoe,
                start: PlanarPose::new(start.0[0], start.0[1], start.1),
                goal: PlanarPose::new(slot.0[0], slot.0[1], slot.1),
                goal_support_m: 0.0,
                start_on: None,
                interchangeable: true,
            });
        }
        if objects.len() == n {
            return Ok(objects);
        }
    }
    Err(Error::InvalidArgument { argument: "seed", reason: "no shoe row fits the workspace".into() })
}

/// The mug pads' radius, metres.
pub const MUG_PAD_RADIUS_M: f64 = 0.06;

/// A box (object 0, whose goal is where it stays) with a mug on it, and
/// one or two more mugs on the table; a pad for every mug, clear of the
/// starts.
fn draw_mug_pads(rng: &mut ChaCha8Rng, mugs: usize) -> Result<(Vec<TaskObject>, Vec<PadSpec>)> {
    for _ in 0..500 {
        let Some(b) = draw_free(rng, Category::Box, &[]) else { continue };
        let mut taken = vec![b];
        let box_pose = PlanarPose::new(b.0[0], b.0[1], b.1);
        let mut objects = vec![TaskObject {
            category: Category::Box,
            start: box_pose,
            goal: box_pose,
            goal_support_m: 0.0,
            start_on: None,
            interchangeable: false,
        }];
        // The first mug starts on the box, handle turned at random.
        let mut starts = vec![(b.0, rng.random_range(-PI..PI), Some(0))];
        for _ in 1..mugs {
            if let Some(m) = draw_free(rng, Category::Mug, &taken) {
                taken.push(m);
                starts.push((m.0, m.1, None));
            }
        }
        let pad_half = [MUG_PAD_RADIUS_M + 0.02; 2];
        let mut pads = Vec::new();
        for _ in 0..mugs {
            if let Some(p) = draw_free(rng, Category::Mug, &taken) {
                let p = (p.0, 0.0, pad_half);
                if inside_pick_place(&p) && taken.iter().all(|t| !overlap(t, &p)) {
                    taken.push(p);
                    pads.push(p.0);
                }
            }
        }
        if starts.len() < mugs || pads.len() < mugs {
            continue;
        }
        for ((xy, yaw, on), pad) in starts.into_iter().zip(&pads) {
            objects.push(TaskObject {
                category: Category::Mug,
                start: PlanarPose::new(xy[0], xy[1], yaw),
                goal: PlanarPose::new(pad[0], pad[1], rng.random_range(-PI..PI)),
                goal_support_m: PadSpec::at(0.0, 0.0, MUG_PAD_RADIUS_M).height_m,
                start_on: on,
                interchangeable: true,
            });
        }
        let pads = pads.iter().map(|p| PadSpec::at(p[0], p[1], MUG_PAD_RADIUS_M)).collect();
        return Ok((objects, pads));
    }
    Err(Error::InvalidArgument { argument: "seed", reason: "no mug-pad layout fits the workspace".into() })
}

/// The desk: a shoe, a box and a mug at clear starts; the shoe's and the
/// box's goals clear of each other and of every start, the mug's on a pad.
fn draw_desk(rng: &mut ChaCha8Rng) -> Result<(Vec<TaskObject>, Vec<PadSpec>)> {
    let categories = [Category::Shoe, Category::Box, Category::Mug];
    for _ in 0..500 {
        let mut taken: Vec<Footprint> = Vec::new();
        let mut starts = Vec::new();
        for &c in &categories {
            if let Some(f) = draw_free(rng, c, &taken) {
                taken.push(f);
                starts.push(f);
            }
        }
        let mut goals = Vec::new();
        for &c in &categories {
            if let Some(f) = draw_free(rng, c, &taken) {
                let f = if c == Category::Mug { (f.0, f.1, [MUG_PAD_RADIUS_M + 0.02; 2]) } else { f };
                if inside_pick_place(&f) && taken.iter().all(|t| !overlap(t, &f)) {
                    taken.push(f);
                    goals.push(f);
                }
            }
        }
        if starts.len() < 3 || goals.len() < 3 {
            continue;
        }
        let pad = PadSpec::at(goals[2].0[0], goals[2].0[1], MUG_PAD_RADIUS_M);
        let objects = categories
            .iter()
            .zip(starts.iter().zip(&goals))
            .map(|(&category, (s, g))| TaskObject {
                category,
                start: PlanarPose::new(s.0[0], s.0[1], s.1),
                goal: PlanarPose::new(g.0[0], g.0[1], g.1),
                goal_support_m: if category == Category::Mug { pad.height_m } else { 0.0 },
                start_on: None,
                interchangeable: false,
            })
            .collect();
        return Ok((objects, vec![pad]));
    }
    Err(Error::InvalidArgument { argument: "seed", reason: "no desk layout fits the workspace".into() })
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
                goal_support_m: 0.0,
                start_on: None,
                interchangeable: false,
            }]);
        }
    }
    Err(Error::InvalidArgument { argument: "seed", reason: "no debris placement found".into() })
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
            Task::ShoeRow => {
                let objects = draw_shoe_row(&mut rng)?;
                let all = (0..objects.len()).collect();
                (objects, vec![GoalImageSpec { scene_seed: goal_seed, objects: all }], 0.0, 0)
            }
            Task::MugPads => {
                let (objects, pads) = draw_mug_pads(&mut rng, 2 + (seed % 2) as usize)?;
                let all = (0..objects.len()).collect();
                let images = vec![GoalImageSpec { scene_seed: goal_seed, objects: all }];
                return Ok(Self {
                    task,
                    seed,
                    objects,
                    goal_images: images,
                    goal_radius_m: 0.0,
                    debris_count: 0,
                    pads,
                });
            }
            Task::Desk => {
                let (objects, pads) = draw_desk(&mut rng)?;
                let goal_images = vec![
                    GoalImageSpec { scene_seed: goal_seed, objects: vec![0, 1] },
                    GoalImageSpec { scene_seed: goal_seed + 1, objects: vec![2] },
                ];
                return Ok(Self { task, seed, objects, goal_images, goal_radius_m: 0.0, debris_count: 0, pads });
            }
        };
        Ok(Self { task, seed, objects, goal_images, goal_radius_m, debris_count, pads: Vec::new() })
    }

    /// The task scene: the objects at their start poses.
    pub fn scene_spec(&self) -> SceneSpec {
        let objects = self
            .objects
            .iter()
            .map(|o| {
                let spec = ObjectSpec::at(o.category, o.start.x_m, o.start.y_m, o.start.yaw_rad);
                o.start_on.map_or(spec, |k| spec.on(k as u16 + 1))
            })
            .collect();
        let mut spec = SceneSpec::with_objects(self.seed, objects);
        spec.pads = self.pads.clone();
        if self.task.skill() == Skill::PickPlace {
            spec.gripper = Some(GripperGeometry::default());
        }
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
        let spec = self.goal_images.get(image).ok_or_else(|| Error::InvalidArgument {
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
        Ok(SceneSpec { pads: self.pads.clone(), ..SceneSpec::with_objects(spec.scene_seed, objects) })
    }
}
