//! The tabletop scene.
//!
//! **World frame**: z up, origin at the centre of the table top, so the top
//! is the plane `z = 0` and the table spans `x ∈ [−L/2, L/2]`,
//! `y ∈ [−W/2, W/2]` (default 1.0 × 0.8 m). The Gen3 base stands just off
//! the `−x` edge at `(x_b, y_b, 0)` (default `(−0.56, 0, 0)`), its base
//! frame axis-aligned with the world, so the arm reaches over the table
//! towards `+x`. Objects spawn at seeded positions and yaws (or where the
//! spec puts them), resting on the table, and settle for a number of
//! physics steps before the scene is returned.
//!
//! The scene is deterministic: rapier is built with `enhanced-determinism`,
//! all random choices come from the spec's seed, and bodies are inserted in
//! spec order, so the same spec and the same actions give bit-identical
//! poses.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;

use crate::camera_rig::{CameraRig, CornerRigParams};
use crate::convert::{isometry_from_pose, pose_from_isometry};
use crate::descriptors::{DescriptorCodebook, DescriptorParams, ROBOT_DESCRIPTOR_CATEGORY, TABLE_DESCRIPTOR_CATEGORY};
use crate::error::{Result, SimError};
use crate::gripper::{Fingers, GripperGeometry};
use crate::ik::GEN3_PARK_Q;
use crate::objects::{Category, DebrisPiece, InstanceVariation, ObjectBody, PartShape, SceneObject, category_geometry};
use crate::render::{RenderKey, RenderParams, Rendering, SurfaceMaterial, render_world};
use crate::robot::{MotorParams, RobotArm};
use crate::urdf::{GEN3_PUSHER_RADIUS_M, RobotModel, check_pusher_radius, check_pusher_width};

/// One object of a scene spec.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectSpec {
    /// The category.
    pub category: Category,
    /// Where to put the object's centre on the table, world frame, metres
    /// (`None`: a seeded free spot in the spawn region).
    pub position_xy_m: Option<[f64; 2]>,
    /// Its yaw about world z, radians (`None`: seeded).
    pub yaw_rad: Option<f64>,
    /// The instance id of an earlier object this one rests on (`None`: the
    /// table). It spawns centred on that object's top (or at
    /// `position_xy_m`), just above its bounding box.
    pub on_top_of: Option<u16>,
}

impl ObjectSpec {
    /// An object placed by the seed.
    ///
    /// ```
    /// let spec = sim_rapier::ObjectSpec::new(sim_rapier::Category::Shoe);
    /// assert!(spec.position_xy_m.is_none());
    /// ```
    pub fn new(category: Category) -> Self {
        Self { category, position_xy_m: None, yaw_rad: None, on_top_of: None }
    }

    /// An object at `(x, y)` with yaw `yaw_rad`.
    ///
    /// ```
    /// let spec = sim_rapier::ObjectSpec::at(sim_rapier::Category::Box, 0.1, 0.0, 0.0);
    /// assert_eq!(spec.position_xy_m, Some([0.1, 0.0]));
    /// ```
    pub fn at(category: Category, x_m: f64, y_m: f64, yaw_rad: f64) -> Self {
        Self { category, position_xy_m: Some([x_m, y_m]), yaw_rad: Some(yaw_rad), on_top_of: None }
    }

    /// This object resting on the earlier object `instance_id` instead of the table.
    ///
    /// ```
    /// use sim_rapier::{Category, ObjectSpec};
    /// let mug = ObjectSpec::new(Category::Mug).on(1);
    /// assert_eq!(mug.on_top_of, Some(1));
    /// ```
    pub fn on(self, instance_id: u16) -> Self {
        Self { on_top_of: Some(instance_id), ..self }
    }
}

/// A pad: a thin fixed disc on the table (a mug pad, a coaster). It renders
/// as background (label 0) in its own colour and supports what is set on it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PadSpec {
    /// Its centre on the table, world frame, metres.
    pub position_xy_m: [f64; 2],
    /// Its radius, metres.
    pub radius_m: f64,
    /// Its thickness, metres.
    pub height_m: f64,
}

impl PadSpec {
    /// A pad of radius `radius_m` and 6 mm thickness at `(x, y)`.
    ///
    /// ```
    /// let pad = sim_rapier::PadSpec::at(0.1, 0.0, 0.06);
    /// assert_eq!(pad.height_m, 0.006);
    /// ```
    pub fn at(x_m: f64, y_m: f64, radius_m: f64) -> Self {
        Self { position_xy_m: [x_m, y_m], radius_m, height_m: 0.006 }
    }
}

/// The pads' colour: dark green felt.
const PAD_RGB: [f32; 3] = [0.18, 0.36, 0.3];

/// Physics settings.
#[derive(Debug, Clone, PartialEq)]
pub struct PhysicsParams {
    /// Time step, seconds.
    pub dt_s: f64,
    /// Gravity magnitude (along world −z), m/s².
    pub gravity_m_s2: f64,
    /// Solver iterations per step.
    pub solver_iterations: usize,
    /// Friction coefficient of objects.
    pub object_friction: f64,
    /// Friction coefficient of the table top.
    pub table_friction: f64,
    /// Steps run after spawning so objects come to rest.
    pub settle_steps: usize,
    /// Angular damping of debris pieces, 1/s. rapier has no rolling
    /// resistance, so an undamped ball pushed once rolls off the table; this
    /// stands in for it (a ball rolling at 0.1 m/s stops within about 2 cm).
    pub debris_angular_damping: f64,
}

impl Default for PhysicsParams {
    fn default() -> Self {
        Self {
            dt_s: 1.0 / 240.0,
            gravity_m_s2: 9.81,
            solver_iterations: 8,
            object_friction: 0.5,
            table_friction: 0.5,
            settle_steps: 360,
            debris_angular_damping: 5.0,
        }
    }
}

/// Everything a scene is built from.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneSpec {
    /// Seed of every random choice (placement, yaw, instance variation, debris).
    pub seed: u64,
    /// The objects, in insertion order; instance ids are 1, 2, … in this order.
    pub objects: Vec<ObjectSpec>,
    /// Table length along x, metres.
    pub table_length_m: f64,
    /// Table width along y, metres.
    pub table_width_m: f64,
    /// Robot base position on the table-top plane, world frame, metres.
    pub robot_base_xy_m: [f64; 2],
    /// Seeded placements are drawn from `x ∈ [x0, x1]`, `y ∈ [y0, y1]`, metres.
    pub spawn_region_m: [[f64; 2]; 2],
    /// Debris piece count (`None`: seeded in 50..=300).
    pub debris_count: Option<usize>,
    /// Physics settings.
    pub physics: PhysicsParams,
    /// Joint motor gains.
    pub motor: MotorParams,
    /// The four corner cameras.
    pub cameras: CornerRigParams,
    /// Radius of the arm's pusher rod, metres (default the URDF's
    /// [`GEN3_PUSHER_RADIUS_M`]; see [`RobotModel::with_pusher_radius`]).
    pub pusher_radius_m: f64,
    /// Width of a flat paddle in place of the round rod, metres (0, the
    /// default: the rod). The paddle is `2 · pusher_radius_m` thick and
    /// pushes hold its face across the push direction
    /// ([`RobotModel::with_pusher_paddle`]).
    pub pusher_width_m: f64,
    /// A parallel-jaw gripper in place of the pusher rod (`None`: the rod);
    /// pushes then use the closed fingers ([`crate::gripper`]).
    pub gripper: Option<GripperGeometry>,
    /// Pads fixed on the table.
    pub pads: Vec<PadSpec>,
}

impl Default for SceneSpec {
    fn default() -> Self {
        Self {
            seed: 0,
            objects: Vec::new(),
            table_length_m: 1.0,
            table_width_m: 0.8,
            robot_base_xy_m: [-0.56, 0.0],
            spawn_region_m: [[-0.2, 0.15], [-0.22, 0.22]],
            debris_count: None,
            physics: PhysicsParams::default(),
            motor: MotorParams::default(),
            cameras: CornerRigParams::default(),
            pusher_radius_m: GEN3_PUSHER_RADIUS_M,
            pusher_width_m: 0.0,
            gripper: None,
            pads: Vec::new(),
        }
    }
}

impl SceneSpec {
    /// The default spec with `objects` and `seed`.
    ///
    /// ```
    /// use sim_rapier::{Category, ObjectSpec, SceneSpec};
    /// let spec = SceneSpec::with_objects(7, vec![ObjectSpec::new(Category::Mug)]);
    /// assert_eq!(spec.objects.len(), 1);
    /// ```
    pub fn with_objects(seed: u64, objects: Vec<ObjectSpec>) -> Self {
        Self { seed, objects, ..Self::default() }
    }
}

/// The simulated tabletop.
pub struct Scene {
    pub(crate) world: PhysicsWorld,
    pub(crate) robot: RobotArm,
    objects: Vec<SceneObject>,
    materials: Vec<SurfaceMaterial>,
    rig: CameraRig,
    spec: SceneSpec,
    steps: u64,
    codebook: DescriptorCodebook,
    pub(crate) fingers: Option<Fingers>,
    /// The object the gripper holds: its instance id and the fixed joint.
    pub(crate) held: Option<(u16, ImpulseJointHandle)>,
}

impl Scene {
    /// Builds the scene: table, robot in the parked posture, objects, then
    /// `settle_steps` physics steps. Errors on bad settings or when the
    /// objects do not fit in the spawn region.
    ///
    /// ```
    /// use sim_rapier::{Category, ObjectSpec, Scene, SceneSpec};
    /// let scene = Scene::new(&SceneSpec::with_objects(1, vec![ObjectSpec::new(Category::Box)])).unwrap();
    /// assert_eq!(scene.objects()[0].instance_id, 1);
    /// ```
    pub fn new(spec: &SceneSpec) -> Result<Self> {
        check_spec(spec)?;
        let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -spec.physics.gravity_m_s2 as f32);
        world.integration_parameters.dt = spec.physics.dt_s as f32;
        world.integration_parameters.num_solver_iterations = spec.physics.solver_iterations;
        // rapier's default `Simplified` friction adds a "twist" constraint per
        // contact manifold that removes rotation in the contact plane: a box
        // pushed at its corner slid 6 cm and turned 0.3°. Pushing needs the
        // objects to turn, so every contact point gets its own Coulomb cone.
        world.integration_parameters.friction_model = FrictionModel::Coulomb;

        let robot_label = u16::try_from(spec.objects.len() + 1)
            .map_err(|_| SimError::InvalidArgument { argument: "objects", reason: "too many objects".into() })?;
        let mut materials = vec![
            SurfaceMaterial {
                label: 0,
                descriptor_category: TABLE_DESCRIPTOR_CATEGORY,
                rgb: [0.62, 0.5, 0.38],
                half_extents_m: Vector3::new(spec.table_length_m as f32 / 2.0, spec.table_width_m as f32 / 2.0, 0.02),
            },
            SurfaceMaterial {
                label: robot_label,
                descriptor_category: ROBOT_DESCRIPTOR_CATEGORY,
                rgb: [0.25, 0.25, 0.28],
                half_extents_m: Vector3::repeat(0.1),
            },
        ];

        // The table: a fixed slab whose top face is z = 0.
        let table = world.insert_body(RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, -0.02)));
        world.insert_collider(
            ColliderBuilder::cuboid(spec.table_length_m as f32 / 2.0, spec.table_width_m as f32 / 2.0, 0.02)
                .friction(spec.physics.table_friction as f32)
                .user_data(0),
            Some(table),
        );

        let base_in_world = Isometry3::translation(spec.robot_base_xy_m[0], spec.robot_base_xy_m[1], 0.0);
        let mut model = RobotModel::gen3()?.with_pusher_radius(spec.pusher_radius_m)?;
        if spec.pusher_width_m > 0.0 {
            model = model.with_pusher_paddle(spec.pusher_width_m)?;
        }
        if let Some(g) = &spec.gripper {
            model = model.with_gripper(g)?;
        }
        let robot = RobotArm::insert(model, base_in_world, &GEN3_PARK_Q, 1, spec.motor, &mut world)?;
        let fingers = spec.gripper.map(|g| Fingers::attach(&robot, g, &mut world)).transpose()?;
        if let Some(f) = &fingers {
            f.command_opening(&mut world, f.geometry.max_opening_m, spec.motor.stiffness, spec.motor.damping)?;
        }
        for pad in &spec.pads {
            let material_index = materials.len();
            materials.push(SurfaceMaterial {
                label: 0,
                descriptor_category: TABLE_DESCRIPTOR_CATEGORY,
                rgb: PAD_RGB,
                half_extents_m: Vector3::new(pad.radius_m as f32, pad.radius_m as f32, pad.height_m as f32 / 2.0),
            });
            let centre =
                Vector::new(pad.position_xy_m[0] as f32, pad.position_xy_m[1] as f32, pad.height_m as f32 / 2.0);
            let body = world.insert_body(RigidBodyBuilder::fixed().translation(centre));
            world.insert_collider(
                ColliderBuilder::cylinder(pad.height_m as f32 / 2.0, pad.radius_m as f32)
                    .rotation(Vector::new(std::f32::consts::FRAC_PI_2, 0.0, 0.0))
                    .friction(spec.physics.table_friction as f32)
                    .user_data(material_index as u128),
                Some(body),
            );
        }

        let mut objects = Vec::with_capacity(spec.objects.len());
        let mut occupied: Vec<Footprint> = Vec::new();
        for (index, object_spec) in spec.objects.iter().enumerate() {
            let instance_id = (index + 1) as u16;
            let variation = InstanceVariation::sample(object_spec.category, &mut rng);
            let object = spawn_object(
                &mut world,
                &objects,
                &mut materials,
                &mut rng,
                spec,
                object_spec,
                instance_id,
                variation,
                &mut occupied,
            )?;
            objects.push(object);
        }
        let codebook = DescriptorCodebook::new(&DescriptorParams::default())?;
        let rig = CameraRig::corners(&spec.cameras)?;
        let mut scene =
            Self { world, robot, objects, materials, rig, spec: spec.clone(), steps: 0, codebook, fingers, held: None };
        scene.step_n(spec.physics.settle_steps.max(1))?;
        Ok(scene)
    }

    /// Advances the physics by one step of `dt_s`. Errors if any body pose
    /// became non-finite, or if the caller's interrupt hook asks to stop
    /// (before the step; see [`d3fields_core::interrupt`]).
    pub fn step(&mut self) -> Result<()> {
        d3fields_core::interrupt::check()?;
        self.world.step();
        self.steps += 1;
        if self.steps.is_multiple_of(64) {
            self.check_finite()?;
        }
        Ok(())
    }

    /// Advances the physics by `n` steps; the caller's interrupt hook (see
    /// [`d3fields_core::interrupt`]) may stop it between two steps, and the
    /// steps taken so far stay taken.
    pub fn step_n(&mut self, n: usize) -> Result<()> {
        for _ in 0..n {
            d3fields_core::interrupt::check()?;
            self.world.step();
            self.steps += 1;
        }
        self.check_finite()
    }

    fn check_finite(&self) -> Result<()> {
        for (_, body) in self.world.bodies.iter() {
            if !body.position().is_finite() {
                return Err(SimError::Diverged(format!("a body pose is not finite after {} steps", self.steps)));
            }
        }
        Ok(())
    }

    /// Steps taken since construction (settling included).
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The time step, seconds.
    pub fn dt_s(&self) -> f64 {
        self.spec.physics.dt_s
    }

    /// The spec the scene was built from.
    pub fn spec(&self) -> &SceneSpec {
        &self.spec
    }

    /// The objects, in instance-id order.
    pub fn objects(&self) -> &[SceneObject] {
        &self.objects
    }

    /// The object with `instance_id`.
    pub fn object(&self, instance_id: u16) -> Result<&SceneObject> {
        self.objects.iter().find(|o| o.instance_id == instance_id).ok_or(SimError::UnknownInstance(instance_id))
    }

    /// The label the robot has in label images (number of objects + 1).
    pub fn robot_label(&self) -> u16 {
        self.materials.get(1).map_or(0, |m| m.label)
    }

    /// Number of label channels of a rendered view: background, every
    /// object and the robot.
    pub fn num_labels(&self) -> usize {
        self.objects.len() + 2
    }

    /// The robot.
    pub fn robot(&self) -> &RobotArm {
        &self.robot
    }

    /// The robot's current joint angles, radians.
    pub fn robot_joint_positions(&self) -> Result<Vec<f64>> {
        self.robot.joint_positions(&self.world)
    }

    /// The pose of a URDF link as rapier reports it, world frame.
    pub fn robot_link_pose_in_world(&self, link: &str) -> Result<Isometry3<f64>> {
        self.robot.link_pose_in_world(&self.world, link)
    }

    /// The pusher tip as rapier reports it, world frame.
    pub fn tool_point_in_world(&self) -> Result<Point3<f64>> {
        self.robot.tool_point_in_world(&self.world)
    }

    /// The pose of an object's frame in the world. For debris, the frame is
    /// at the centroid of the pieces with the world's orientation.
    pub fn pose_in_world(&self, instance_id: u16) -> Result<Isometry3<f64>> {
        let object = self.object(instance_id)?;
        let poses = self.body_poses_in_world(instance_id)?;
        if object.category == Category::Debris {
            let n = poses.len().max(1) as f64;
            let centroid = poses.iter().fold(Vector3::zeros(), |acc, p| acc + p.translation.vector) / n;
            return Ok(Isometry3::from_parts(Translation3::from(centroid), UnitQuaternion::identity()));
        }
        poses.first().copied().ok_or(SimError::UnknownInstance(instance_id))
    }

    /// The poses of all rigid bodies of an object (one per debris piece).
    pub fn body_poses_in_world(&self, instance_id: u16) -> Result<Vec<Isometry3<f64>>> {
        let object = self.object(instance_id)?;
        object
            .bodies
            .iter()
            .map(|b| {
                self.world
                    .bodies
                    .get(b.handle)
                    .map(|body| isometry_from_pose(body.position()))
                    .ok_or(SimError::UnknownInstance(instance_id))
            })
            .collect()
    }

    /// Teleports object `instance_id` (not debris) to `pose_in_world` at
    /// rest (zero velocities), then runs one physics step so the colliders
    /// follow. For scripted motions in tests and examples; a teleport into
    /// another body is resolved by the solver on that step.
    pub fn set_pose_in_world(&mut self, instance_id: u16, pose_in_world: &Isometry3<f64>) -> Result<()> {
        let object = self.object(instance_id)?;
        if object.category == Category::Debris {
            return Err(SimError::InvalidArgument {
                argument: "instance_id",
                reason: format!("{instance_id} is a debris pile, which has no single pose"),
            });
        }
        let handle = object.bodies.first().map(|b| b.handle).ok_or(SimError::UnknownInstance(instance_id))?;
        let body = self.world.bodies.get_mut(handle).ok_or(SimError::UnknownInstance(instance_id))?;
        body.set_position(pose_from_isometry(pose_in_world), true);
        body.set_linvel(Vector::ZERO, true);
        body.set_angvel(Vector::ZERO, true);
        self.step()
    }

    /// Ground-truth keypoints: object-frame points mapped to the world,
    /// `x_w = T_world←object · p`.
    pub fn keypoints_in_world(&self, instance_id: u16, points_in_object: &[Point3<f64>]) -> Result<Vec<Point3<f64>>> {
        let pose = self.pose_in_world(instance_id)?;
        Ok(points_in_object.iter().map(|p| pose * p).collect())
    }

    /// The camera rig.
    pub fn camera_rig(&self) -> &CameraRig {
        &self.rig
    }

    /// The camera rig, for adding user cameras.
    pub fn camera_rig_mut(&mut self) -> &mut CameraRig {
        &mut self.rig
    }

    /// The surface materials; a collider's user data indexes this table.
    pub fn materials(&self) -> &[SurfaceMaterial] {
        &self.materials
    }

    /// The rapier world (read-only).
    pub fn world(&self) -> &PhysicsWorld {
        &self.world
    }

    /// Renders what `camera` sees now (see [`crate::render`]).
    pub fn render(&self, camera: &d3fields_core::Camera, params: &RenderParams) -> Result<Rendering> {
        let key = RenderKey { scene_seed: self.spec.seed, frame: self.steps };
        if params.descriptor == DescriptorParams::default() {
            render_world(&self.world, &self.materials, &self.codebook, camera, params, key)
        } else {
            let codebook = DescriptorCodebook::new(&params.descriptor)?;
            render_world(&self.world, &self.materials, &codebook, camera, params, key)
        }
    }

    /// Renders every camera of the rig, in rig order.
    pub fn render_rig(&self, params: &RenderParams) -> Result<Vec<Rendering>> {
        self.rig.cameras().iter().map(|c| self.render(&c.camera, params)).collect()
    }

    /// Moves the robot to `q` instantly (zero velocity, motors aimed at `q`)
    /// and runs one physics step so the colliders follow.
    pub fn teleport_robot(&mut self, q: &[f64]) -> Result<()> {
        self.robot.teleport(&mut self.world, q)?;
        self.step()
    }
}

fn check_spec(spec: &SceneSpec) -> Result<()> {
    let p = &spec.physics;
    let positive =
        [("table_length_m", spec.table_length_m), ("table_width_m", spec.table_width_m), ("physics.dt_s", p.dt_s)];
    for (argument, value) in positive {
        if !(value.is_finite() && value > 0.0) {
            return Err(SimError::InvalidArgument {
                argument: "SceneSpec",
                reason: format!("{argument} = {value} must be positive"),
            });
        }
    }
    if p.dt_s > 0.05
        || p.solver_iterations == 0
        || !p.gravity_m_s2.is_finite()
        || !(p.debris_angular_damping >= 0.0 && p.debris_angular_damping.is_finite())
    {
        return Err(SimError::InvalidArgument {
            argument: "SceneSpec::physics",
            reason: "dt_s must be ≤ 0.05, solver_iterations ≥ 1, gravity finite, debris_angular_damping finite and ≥ 0"
                .into(),
        });
    }
    let flat = [
        spec.robot_base_xy_m[0],
        spec.robot_base_xy_m[1],
        spec.spawn_region_m[0][0],
        spec.spawn_region_m[0][1],
        spec.spawn_region_m[1][0],
        spec.spawn_region_m[1][1],
    ];
    if flat.iter().any(|v| !v.is_finite())
        || spec.spawn_region_m[0][0] > spec.spawn_region_m[0][1]
        || spec.spawn_region_m[1][0] > spec.spawn_region_m[1][1]
    {
        return Err(SimError::InvalidArgument {
            argument: "SceneSpec",
            reason: "robot base and spawn region must be finite, lo ≤ hi".into(),
        });
    }
    for (i, o) in spec.objects.iter().enumerate() {
        let bad_xy = o.position_xy_m.is_some_and(|xy| xy.iter().any(|v| !v.is_finite()));
        let bad_yaw = o.yaw_rad.is_some_and(|y| !y.is_finite());
        if bad_xy || bad_yaw {
            return Err(SimError::InvalidArgument {
                argument: "SceneSpec::objects",
                reason: format!("object {i} has a non-finite placement"),
            });
        }
    }
    check_pusher_radius(spec.pusher_radius_m, "SceneSpec::pusher_radius_m")?;
    check_pusher_width(spec.pusher_width_m, "SceneSpec::pusher_width_m")?;
    if let Some(n) = spec.debris_count
        && !(1..=2000).contains(&n)
    {
        return Err(SimError::InvalidArgument {
            argument: "SceneSpec::debris_count",
            reason: format!("{n} is not in 1..=2000"),
        });
    }
    Ok(())
}

fn collider_for(shape: &PartShape) -> ColliderBuilder {
    match *shape {
        PartShape::Cuboid { half_extents_m: h } => ColliderBuilder::cuboid(h.x as f32, h.y as f32, h.z as f32),
        PartShape::Cylinder { half_height_m, radius_m } => {
            ColliderBuilder::cylinder(half_height_m as f32, radius_m as f32)
        }
        PartShape::Ball { radius_m } => ColliderBuilder::ball(radius_m as f32),
    }
}

/// rapier cylinders run along y; object-frame cylinders along z.
fn shape_frame(shape: &PartShape) -> Isometry3<f64> {
    match shape {
        PartShape::Cylinder { .. } => Isometry3::rotation(Vector3::x() * std::f64::consts::FRAC_PI_2),
        _ => Isometry3::identity(),
    }
}

#[allow(clippy::too_many_arguments)]
fn spawn_object(
    world: &mut PhysicsWorld,
    supports: &[SceneObject],
    materials: &mut Vec<SurfaceMaterial>,
    rng: &mut ChaCha8Rng,
    spec: &SceneSpec,
    object_spec: &ObjectSpec,
    instance_id: u16,
    variation: InstanceVariation,
    occupied: &mut Vec<Footprint>,
) -> Result<SceneObject> {
    let category = object_spec.category;
    let rgb = variation.rgb.map(|c| c as f32);
    let friction = spec.physics.object_friction as f32;
    if category == Category::Debris {
        let count = spec.debris_count.unwrap_or_else(|| rng.random_range(50..=300));
        let piece = category_geometry(category, &variation, DebrisPiece::Cube);
        let size = piece.half_extents_m.x * 2.0;
        // One layer on a square grid with 60 % of a piece's size between
        // neighbours, jittered: a scattered patch, not a stack that collapses.
        let spacing = size * 1.6;
        let side = (count as f64).sqrt().ceil() as usize;
        let radius = side as f64 * spacing * 0.5 * std::f64::consts::SQRT_2;
        // The patch is a square grid `side · spacing` wide, axis-aligned.
        let half = side as f64 * spacing * 0.5;
        let (yaw, centre) = place(rng, spec, object_spec, instance_id, radius, [half, half], occupied)?;
        let _ = yaw;
        let mut bodies = Vec::with_capacity(count);
        let mut mass_kg = 0.0;
        for k in 0..count {
            let (gx, gy) = (k % side, k / side);
            let offset = (side as f64 - 1.0) / 2.0;
            let jitter_x: f64 = rng.random_range(-0.2..0.2) * size;
            let jitter_y: f64 = rng.random_range(-0.2..0.2) * size;
            let x = centre[0] + (gx as f64 - offset) * spacing + jitter_x;
            let y = centre[1] + (gy as f64 - offset) * spacing + jitter_y;
            let z = size / 2.0 + 0.0005;
            let shape = if rng.random_bool(0.5) { DebrisPiece::Ball } else { DebrisPiece::Cube };
            let geometry = category_geometry(category, &variation, shape);
            let material_index = materials.len();
            materials.push(SurfaceMaterial {
                label: instance_id,
                descriptor_category: category.code(),
                rgb,
                half_extents_m: geometry.half_extents_m.cast::<f32>(),
            });
            let piece_mass = category.nominal_mass_kg() * variation.scale.powi(3);
            let density = piece_mass / geometry.volume_m3();
            let body_yaw: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let pose = Isometry3::new(Vector3::new(x, y, z), Vector3::z() * body_yaw);
            let handle = world.insert_body(
                RigidBodyBuilder::dynamic()
                    .pose(pose_from_isometry(&pose))
                    .angular_damping(spec.physics.debris_angular_damping as f32),
            );
            for part in &geometry.parts {
                let local = part.pose_in_object * shape_frame(&part.shape);
                world.insert_collider(
                    collider_for(&part.shape)
                        .position(pose_from_isometry(&local))
                        .density(density as f32)
                        .friction(friction)
                        .restitution(0.0)
                        .user_data(material_index as u128),
                    Some(handle),
                );
            }
            mass_kg += piece_mass;
            bodies.push(ObjectBody { handle, geometry });
        }
        return Ok(SceneObject { instance_id, category, variation, bodies, mass_kg });
    }
    let geometry = category_geometry(category, &variation, DebrisPiece::Cube);
    let h = geometry.half_extents_m;
    let radius = (h.x * h.x + h.y * h.y).sqrt();
    let (yaw, centre, base_z) = match object_spec.on_top_of.map(|id| support_top(world, supports, id)).transpose()? {
        Some((support_xy, top_z)) => {
            let yaw =
                object_spec.yaw_rad.unwrap_or_else(|| rng.random_range(-std::f64::consts::PI..std::f64::consts::PI));
            (yaw, object_spec.position_xy_m.unwrap_or(support_xy), top_z)
        }
        None => {
            let (yaw, centre) = place(rng, spec, object_spec, instance_id, radius, [h.x, h.y], occupied)?;
            // Set on a pad when its centre is over one.
            let on_pad = spec
                .pads
                .iter()
                .filter(|p| (p.position_xy_m[0] - centre[0]).hypot(p.position_xy_m[1] - centre[1]) <= p.radius_m);
            (yaw, centre, on_pad.map(|p| p.height_m).fold(0.0, f64::max))
        }
    };
    let material_index = materials.len();
    materials.push(SurfaceMaterial {
        label: instance_id,
        descriptor_category: category.code(),
        rgb,
        half_extents_m: h.cast::<f32>(),
    });
    let mass_kg = category.nominal_mass_kg() * variation.scale.powi(3);
    let density = mass_kg / geometry.volume_m3();
    let pose = Isometry3::new(Vector3::new(centre[0], centre[1], base_z + h.z + 0.0005), Vector3::z() * yaw);
    let handle = world.insert_body(RigidBodyBuilder::dynamic().pose(pose_from_isometry(&pose)));
    for part in &geometry.parts {
        let local = part.pose_in_object * shape_frame(&part.shape);
        world.insert_collider(
            collider_for(&part.shape)
                .position(pose_from_isometry(&local))
                .density(density as f32)
                .friction(friction)
                .restitution(0.0)
                .user_data(material_index as u128),
            Some(handle),
        );
    }
    Ok(SceneObject { instance_id, category, variation, bodies: vec![ObjectBody { handle, geometry }], mass_kg })
}

/// The centre `(x, y)` and the top height of the earlier object
/// `instance_id`, as spawned (upright, before settling), metres.
fn support_top(world: &PhysicsWorld, supports: &[SceneObject], instance_id: u16) -> Result<([f64; 2], f64)> {
    let object = supports.iter().find(|o| o.instance_id == instance_id && o.category != Category::Debris).ok_or(
        SimError::InvalidArgument {
            argument: "SceneSpec::objects",
            reason: format!("on_top_of = {instance_id} names no earlier object (debris cannot support)"),
        },
    )?;
    let body = object.bodies.first().and_then(|b| world.bodies.get(b.handle).map(|rb| (rb, &b.geometry)));
    let (rb, geometry) = body.ok_or(SimError::UnknownInstance(instance_id))?;
    let pose = isometry_from_pose(rb.position());
    let t = pose.translation.vector;
    Ok(([t.x, t.y], t.z + geometry.half_extents_m.z))
}

/// The table area an object covers: centre, bounding radius, and its
/// footprint, a rectangle of half extents `half_xy_m` turned by `yaw_rad`.
#[derive(Debug, Clone, Copy)]
struct Footprint {
    centre: [f64; 2],
    radius: f64,
    half_xy_m: [f64; 2],
    yaw_rad: f64,
}

impl Footprint {
    /// The half extents of its axis-aligned bounding box.
    fn aabb_half(&self) -> [f64; 2] {
        let (s, c) = (self.yaw_rad.sin().abs(), self.yaw_rad.cos().abs());
        let [hx, hy] = self.half_xy_m;
        [c * hx + s * hy, s * hx + c * hy]
    }

    /// Whether the two rectangles overlap by more than 1 mm (separating axis
    /// test on the four edge directions; touching is allowed).
    fn overlaps(&self, other: &Footprint) -> bool {
        let axes = |f: &Footprint| {
            let (s, c) = f.yaw_rad.sin_cos();
            [[c, s], [-s, c]]
        };
        let (a, b) = (axes(self), axes(other));
        let d = [other.centre[0] - self.centre[0], other.centre[1] - self.centre[1]];
        let dot = |u: [f64; 2], v: [f64; 2]| u[0] * v[0] + u[1] * v[1];
        let extent = |f: &Footprint, ax: &[[f64; 2]; 2], n: [f64; 2]| {
            f.half_xy_m[0] * dot(ax[0], n).abs() + f.half_xy_m[1] * dot(ax[1], n).abs()
        };
        a.iter().chain(b.iter()).all(|&n| dot(d, n).abs() < extent(self, &a, n) + extent(other, &b, n) - 1e-3)
    }
}

/// Picks a yaw and a free centre for object `instance_id` of bounding radius
/// `radius` and footprint half extents `half_xy_m`. A given position must
/// keep the footprint on the table and off every object placed before it.
#[allow(clippy::too_many_arguments)]
fn place(
    rng: &mut ChaCha8Rng,
    spec: &SceneSpec,
    object_spec: &ObjectSpec,
    instance_id: u16,
    radius: f64,
    half_xy_m: [f64; 2],
    occupied: &mut Vec<Footprint>,
) -> Result<(f64, [f64; 2])> {
    let yaw = object_spec.yaw_rad.unwrap_or_else(|| rng.random_range(-std::f64::consts::PI..std::f64::consts::PI));
    let name = object_spec.category.name();
    let index = usize::from(instance_id).saturating_sub(1);
    if let Some(xy) = object_spec.position_xy_m {
        let footprint = Footprint { centre: xy, radius, half_xy_m, yaw_rad: yaw };
        let [ex, ey] = footprint.aabb_half();
        let (tx, ty) = (spec.table_length_m / 2.0, spec.table_width_m / 2.0);
        if xy[0].abs() + ex > tx + 1e-9 || xy[1].abs() + ey > ty + 1e-9 {
            return Err(SimError::InvalidArgument {
                argument: "SceneSpec::objects",
                reason: format!(
                    "object {index} ({name}) at ({}, {}) m does not fit on the table: it covers ±({ex:.3}, {ey:.3}) m \
                     around its centre, the table ±({tx}, {ty}) m",
                    xy[0], xy[1]
                ),
            });
        }
        if let Some(j) = occupied.iter().position(|f| f.overlaps(&footprint)) {
            return Err(SimError::InvalidArgument {
                argument: "SceneSpec::objects",
                reason: format!(
                    "object {index} ({name}) at ({}, {}) m overlaps object {j} at ({}, {}) m",
                    xy[0], xy[1], occupied[j].centre[0], occupied[j].centre[1]
                ),
            });
        }
        occupied.push(footprint);
        return Ok((yaw, xy));
    }
    let [[x0, x1], [y0, y1]] = spec.spawn_region_m;
    for _ in 0..500 {
        let xy = [rng.random_range(x0..=x1), rng.random_range(y0..=y1)];
        let free = occupied
            .iter()
            .all(|f| ((f.centre[0] - xy[0]).powi(2) + (f.centre[1] - xy[1]).powi(2)).sqrt() > f.radius + radius + 0.01);
        if free {
            occupied.push(Footprint { centre: xy, radius, half_xy_m, yaw_rad: yaw });
            return Ok((yaw, xy));
        }
    }
    Err(SimError::InvalidArgument {
        argument: "SceneSpec::objects",
        reason: format!("no free spot for a {name} in the spawn region"),
    })
}
