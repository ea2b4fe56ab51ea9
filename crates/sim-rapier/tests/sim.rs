//! Integration tests of sim-rapier (one test binary).

#![allow(clippy::unwrap_used)]

#[path = "sim/descriptor_realism.rs"]
mod descriptor_realism;
#[path = "sim/ik.rs"]
mod ik;
#[path = "sim/kinematics.rs"]
mod kinematics;
#[path = "sim/pick_place.rs"]
mod pick_place;
#[path = "sim/push.rs"]
mod push;
#[path = "sim/render.rs"]
mod render;
#[path = "sim/scene.rs"]
mod scene;
#[path = "sim/trajectory.rs"]
mod trajectory;
#[path = "sim/urdf.rs"]
mod urdf;
