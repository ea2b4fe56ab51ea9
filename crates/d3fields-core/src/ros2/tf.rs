//! A tf buffer: the transform tree of `/tf` and `/tf_static`, looked up at a
//! time.
//!
//! Each `TransformStamped` gives `parent_T_child` (the child's pose in its
//! parent, `x_parent = R x_child + t`). Static transforms hold at every time;
//! a dynamic edge with samples at `t_0 < … < t_n` is interpolated between
//! the two samples around `t`, with `s = (t − t_i)/(t_{i+1} − t_i)`:
//! translation `(1 − s) t_i + s t_{i+1}`, rotation `slerp(q_i, q_{i+1}, s)`.
//! A time outside `[t_0, t_n]` is an error (no extrapolation).
//!
//! The pose of frame `a` in frame `b` chains the edges from each up to their
//! common root `o`: `b_T_a = (o_T_b)⁻¹ · o_T_a`.

use std::collections::HashMap;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use super::messages::TransformStamped;

/// The deepest chain followed (deeper means a cycle or a broken tree).
const MAX_DEPTH: usize = 64;

/// One edge of the tree.
#[derive(Debug, Clone, PartialEq)]
enum Edge {
    Static(Isometry3<f64>),
    /// Samples sorted by time (ns).
    Dynamic(Vec<(i64, Isometry3<f64>)>),
}

/// The transform tree.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TfBuffer {
    /// child → (parent, edge).
    edges: HashMap<String, (String, Edge)>,
}

impl TfBuffer {
    /// An empty buffer.
    ///
    /// ```
    /// use d3fields_core::ros2::messages::*;
    /// use d3fields_core::ros2::tf::TfBuffer;
    /// let mut tf = TfBuffer::new();
    /// let t = TransformStamped {
    ///     header: Header { stamp: Time::default(), frame_id: "base".into() },
    ///     child_frame_id: "cam".into(),
    ///     transform: Transform { translation: Vector3 { x: 1.0, y: 0.0, z: 0.0 },
    ///                            rotation: Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 } },
    /// };
    /// tf.insert(&t, true).unwrap();
    /// let base_t_cam = tf.lookup("base", "cam", 123).unwrap();
    /// assert_eq!(base_t_cam.translation.vector.x, 1.0);
    /// assert!(tf.lookup("world", "cam", 0).is_err());
    /// ```
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds one transform (`is_static` for `/tf_static`). A transform whose
    /// numbers are not finite, whose quaternion is zero, or whose child is
    /// its parent is refused. A child given a new parent forgets the old.
    pub fn insert(&mut self, t: &TransformStamped, is_static: bool) -> Result<(), String> {
        let (parent, child) = (t.header.frame_id.trim_start_matches('/'), t.child_frame_id.trim_start_matches('/'));
        if parent == child {
            return Err(format!("transform from `{child}` to itself"));
        }
        let (tr, q) = (t.transform.translation, t.transform.rotation);
        let values = [tr.x, tr.y, tr.z, q.x, q.y, q.z, q.w];
        if !values.iter().all(|v| v.is_finite()) {
            return Err(format!("transform `{parent}` → `{child}` is not finite"));
        }
        let quat = Quaternion::new(q.w, q.x, q.y, q.z);
        if quat.norm() < 1e-9 {
            return Err(format!("transform `{parent}` → `{child}` has a zero quaternion"));
        }
        let pose = Isometry3::from_parts(Translation3::new(tr.x, tr.y, tr.z), UnitQuaternion::from_quaternion(quat));
        let stamp = t.header.stamp.to_ns();
        let entry = self.edges.entry(child.to_string()).or_insert_with(|| (parent.to_string(), Edge::Dynamic(vec![])));
        if entry.0 != parent {
            *entry = (parent.to_string(), Edge::Dynamic(vec![]));
        }
        match (&mut entry.1, is_static) {
            (edge, true) => *edge = Edge::Static(pose),
            (Edge::Static(_), false) => {} // a static edge stays static
            (Edge::Dynamic(samples), false) => {
                let at = samples.partition_point(|&(s, _)| s < stamp);
                match samples.get_mut(at) {
                    Some(slot) if slot.0 == stamp => slot.1 = pose,
                    _ => samples.insert(at, (stamp, pose)),
                }
            }
        }
        Ok(())
    }

    /// `parent_T_child` of one edge at `t_ns`.
    fn edge_at(child: &str, parent: &str, edge: &Edge, t_ns: i64) -> Result<Isometry3<f64>, String> {
        match edge {
            Edge::Static(p) => Ok(*p),
            Edge::Dynamic(samples) => {
                let (Some(first), Some(last)) = (samples.first(), samples.last()) else {
                    return Err(format!("no transform `{parent}` → `{child}`"));
                };
                if t_ns < first.0 || t_ns > last.0 {
                    return Err(format!(
                        "stamp {t_ns} ns is outside the tf buffer of `{parent}` → `{child}` ([{}, {}] ns)",
                        first.0, last.0
                    ));
                }
                let i = samples.partition_point(|&(s, _)| s <= t_ns).saturating_sub(1);
                let (t0, p0) = samples[i];
                let Some(&(t1, p1)) = samples.get(i + 1) else { return Ok(p0) };
                if t1 == t0 {
                    return Ok(p0);
                }
                let s = (t_ns - t0) as f64 / (t1 - t0) as f64;
                let tr = p0.translation.vector.lerp(&p1.translation.vector, s);
                let rot = p0.rotation.try_slerp(&p1.rotation, s, 1e-12).unwrap_or(if s < 0.5 {
                    p0.rotation
                } else {
                    p1.rotation
                });
                Ok(Isometry3::from_parts(Translation3::from(tr), rot))
            }
        }
    }

    /// `(root, root_T_frame)` by walking up from `frame`.
    fn to_root(&self, frame: &str, t_ns: i64) -> Result<(String, Isometry3<f64>), String> {
        let mut pose = Isometry3::identity();
        let mut cur = frame.to_string();
        for _ in 0..MAX_DEPTH {
            match self.edges.get(&cur) {
                Some((parent, edge)) => {
                    pose = Self::edge_at(&cur, parent, edge, t_ns)? * pose;
                    cur = parent.clone();
                }
                None => return Ok((cur, pose)),
            }
        }
        Err(format!("the tf chain from `{frame}` is cyclic or deeper than {MAX_DEPTH}"))
    }

    /// `target_T_source` at `t_ns`: the pose of frame `source` in frame
    /// `target`. Errors when the two frames are in different trees (no path)
    /// or `t_ns` is outside a dynamic edge's samples.
    pub fn lookup(&self, target: &str, source: &str, t_ns: i64) -> Result<Isometry3<f64>, String> {
        let (target, source) = (target.trim_start_matches('/'), source.trim_start_matches('/'));
        let (root_s, o_t_source) = self.to_root(source, t_ns)?;
        let (root_t, o_t_target) = self.to_root(target, t_ns)?;
        if root_s != root_t {
            return Err(format!(
                "no tf path from `{source}` to `{target}` (their trees have the roots `{root_s}` and `{root_t}`)"
            ));
        }
        Ok(o_t_target.inverse() * o_t_source)
    }

    /// Whether `frame` appears in the tree.
    pub fn knows(&self, frame: &str) -> bool {
        let frame = frame.trim_start_matches('/');
        self.edges.contains_key(frame) || self.edges.values().any(|(p, _)| p == frame)
    }
}
