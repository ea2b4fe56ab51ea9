//! A rapier tabletop with a Kinova Gen3 arm: RGB-D, instance and synthetic
//! descriptor rendering from corner cameras, and push execution.
//!
//! See the crate README for the world frame, the robot placement, the camera
//! defaults and the caveat that the descriptor maps are **synthetic**
//! stand-ins for DINOv2 features.

pub mod camera_rig;
pub mod convert;
pub mod correspondence_pck;
pub mod descriptor_realism;
pub mod descriptors;
pub mod error;
pub mod gripper;
pub mod ik;
pub mod image_io;
pub mod kinematics;
pub mod objects;
pub mod pick_place;
pub mod push;
pub mod render;
pub mod robot;
pub mod scene;
pub mod segmenter;
mod trajectory;
pub mod urdf;

pub use camera_rig::{CameraRig, CornerRigParams, NamedCamera, centred_intrinsics};
pub use correspondence_pck::{
    CategoryPck, PCK_THRESHOLDS, PairView, PckCounts, PckPair, PckProtocol, PckReport, measure_pck, measure_pck_with,
    render_pair, rendered_descriptors, score_pair,
};
pub use descriptor_realism::{DINOV2_LIKE_LEVEL, DescriptorRealism, HARSH_LEVEL, REALISM_LEVEL_NAMES};
pub use descriptors::{DescriptorCodebook, DescriptorParams};
pub use error::{Result, SimError};
pub use gripper::{GRIPPER_LEFT_FINGER_LINK, GRIPPER_RIGHT_FINGER_LINK, GripperGeometry};
pub use ik::{GEN3_HOME_Q, GEN3_PARK_Q, IkParams, IkSolution, IkTarget, solve_tool_ik};
pub use kinematics::{ChainPoses, ToolJacobian};
pub use objects::{
    CanonicalGeometry, Category, DebrisPiece, InstanceVariation, ObjectBody, Part, PartShape, SceneObject,
    category_geometry,
};
pub use pick_place::{GraspOutcome, PickPlace, PickPlaceParams, PickPlaceReport};
pub use push::{MAX_PUSH_DURATION_S, Push, PushParams, PushReport, PushStep};
pub use render::{DepthNoise, RenderKey, RenderParams, Rendering, SurfaceMaterial};
pub use robot::{MotorParams, RobotArm};
pub use scene::{ObjectSpec, PadSpec, PhysicsParams, Scene, SceneSpec};
pub use segmenter::{LocalLabels, SegmenterIds};
pub use urdf::{
    ChainJoint, GEN3_BASE_LINK, GEN3_END_EFFECTOR_LINK, GEN3_PUSHER_LINK, GEN3_PUSHER_RADIUS_M, GEN3_URDF, JointKind,
    RobotModel,
};
