//! Pushes and the learned push dynamics the planner rolls out.
//!
//! A [`PushAction`] moves the pusher in a straight line from `start` to `end` (in the
//! table plane, at height `pusher_height`). It is split into
//! `n = max(1, ⌈|end − start| / step_length⌉)` sub-steps (at most
//! `max_substeps`) of pusher travel `δ = (end − start)/n`; each sub-step builds
//! the graph from the current keypoints and the pusher at `start + s·δ`, runs
//! the network, and adds the predicted displacement to every keypoint —
//! optionally replaced, per rigid instance, by the best rigid motion
//! ([`crate::rigid`]). A sample whose keypoints are all out of the graph's
//! reach of the pusher (farther than `radius + pusher.reach()` from its
//! centre) skips the network for that sub-step: nothing moves.
//!
//! [`PushDynamics`] is this rollout as [`BatchDynamics`]: the state is the
//! keypoints (`N × 3` flattened), the action a push `[sx, sy, ex, ey]`, and a
//! batch of samples is one batched network call per sub-step.

use crate::dynamics::{BatchDynamics, PlannerRng};
use crate::error::{Error, Result, check_len};
use crate::graph::{GraphBatch, GraphBuilder, GraphInput};
use crate::network::{Activations, PropNet, Record};
use crate::rigid::project_rigid;

/// A straight push of the pusher from `start` to `end` (table-plane `x, y`, m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PushAction {
    /// Where the pusher starts.
    pub start: [f32; 2],
    /// Where it ends.
    pub end: [f32; 2],
}

impl PushAction {
    /// The number of sub-steps `max(1, ⌈|end − start| / step_length⌉)`, at
    /// most `max_substeps`. A length within 0.1 % above a multiple of
    /// `step_length` (f32 rounding of the end points) does not add a step.
    ///
    /// ```
    /// let push = d3fields_mppi::PushAction { start: [0.1234, -0.0517], end: [0.1234 + 0.06, -0.0517 + 0.08] };
    /// assert_eq!(push.substeps(0.02, 20), 5);
    /// ```
    pub fn substeps(&self, step_length: f32, max_substeps: usize) -> usize {
        let len = ((self.end[0] - self.start[0]).powi(2) + (self.end[1] - self.start[1]).powi(2)).sqrt();
        let n = (len / step_length - 1e-3).ceil();
        if n.is_finite() && n >= 1.0 { (n as usize).min(max_substeps.max(1)) } else { 1 }
    }
}

/// Whether predicted displacements are replaced by rigid motions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum RigidProjection {
    /// Use the network's displacements as they are.
    #[default]
    None,
    /// Replace each instance's displacements by its best rigid motion.
    PerInstance,
}

/// How pushes are rolled out.
#[derive(Clone, Debug, PartialEq)]
pub struct RolloutParams {
    /// Pusher travel per sub-step (m), default 2 cm.
    pub step_length: f32,
    /// At most this many sub-steps per push, default 20.
    pub max_substeps: usize,
    /// The pusher's height `z` (m), default 0.
    pub pusher_height: f32,
    /// Rigid projection of the predictions, default none.
    pub rigid: RigidProjection,
}

impl Default for RolloutParams {
    fn default() -> Self {
        Self { step_length: 0.02, max_substeps: 20, pusher_height: 0.0, rigid: RigidProjection::None }
    }
}

/// The learned push dynamics over fixed keypoints with instance ids.
#[derive(Clone, Debug)]
pub struct PushDynamics {
    net: PropNet,
    instance_ids: Vec<u32>,
    instances: Vec<Vec<usize>>,
    params: RolloutParams,
}

/// [`PushDynamics`]' scratch memory.
#[derive(Debug)]
pub struct PushWorkspace {
    builder: GraphBuilder,
    batch: GraphBatch,
    acts: Activations,
    substeps: Vec<usize>,
    active: Vec<usize>,
    projected: Vec<f32>,
}

impl PushDynamics {
    /// Rolls pushes out with `net` for keypoints labelled `instance_ids`.
    ///
    /// ```
    /// use d3fields_mppi::{BatchDynamics, NetworkConfig, PropNet, PushDynamics, RolloutParams};
    /// let net = PropNet::new(NetworkConfig { hidden: 8, ..Default::default() }, 0)?;
    /// let dynamics = PushDynamics::new(net, vec![0; 4], RolloutParams::default())?;
    /// assert_eq!((dynamics.state_dim(), dynamics.action_dim()), (12, 4));
    /// # Ok::<(), d3fields_mppi::Error>(())
    /// ```
    pub fn new(net: PropNet, instance_ids: Vec<u32>, params: RolloutParams) -> Result<Self> {
        if instance_ids.is_empty() {
            return Err(Error::InvalidParameter { name: "instance_ids", reason: "need at least one keypoint".into() });
        }
        if !(params.step_length > 0.0) || !params.step_length.is_finite() {
            return Err(Error::InvalidParameter { name: "step_length", reason: "must be positive".into() });
        }
        let mut ids: Vec<u32> = instance_ids.clone();
        ids.sort_unstable();
        ids.dedup();
        let instances =
            ids.iter().map(|&id| (0..instance_ids.len()).filter(|&i| instance_ids[i] == id).collect()).collect();
        Ok(Self { net, instance_ids, instances, params })
    }
    /// The network.
    pub fn net(&self) -> &PropNet {
        &self.net
    }
    /// The rollout parameters.
    pub fn params(&self) -> &RolloutParams {
        &self.params
    }

    /// Applies one push to a single keypoint set (`N × 3`), in place.
    pub fn apply(&self, workspace: &mut PushWorkspace, keypoints: &mut [f32], push: &PushAction) -> Result<()> {
        check_len("keypoints", keypoints.len(), self.instance_ids.len() * 3)?;
        let action = [push.start[0], push.start[1], push.end[0], push.end[1]];
        let states = keypoints.to_vec();
        self.step_batch(workspace, &states, &action, keypoints)
    }

    fn step_batch(&self, ws: &mut PushWorkspace, states: &[f32], actions: &[f32], next: &mut [f32]) -> Result<()> {
        let nx = self.instance_ids.len() * 3;
        let b_total = states.len() / nx;
        next.copy_from_slice(states);
        ws.substeps.clear();
        for a in actions.chunks_exact(4) {
            let push = PushAction { start: [a[0], a[1]], end: [a[2], a[3]] };
            ws.substeps.push(push.substeps(self.params.step_length, self.params.max_substeps));
        }
        let max_n = ws.substeps.iter().copied().max().unwrap_or(0);
        let z = self.params.pusher_height;
        let g = &self.net.config().graph;
        let reach2 = (g.radius + g.pusher.reach()).powi(2);
        for s in 0..max_n {
            ws.active.clear();
            for b in 0..b_total {
                if ws.substeps[b] <= s {
                    continue;
                }
                let a = &actions[b * 4..b * 4 + 4];
                let n = ws.substeps[b] as f32;
                let p = [a[0] + s as f32 * (a[2] - a[0]) / n, a[1] + s as f32 * (a[3] - a[1]) / n, z];
                let x = &next[b * nx..(b + 1) * nx];
                let near = x
                    .chunks_exact(3)
                    .any(|q| (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2) < reach2);
                // No keypoint within reach of a pusher node: the graph would have
                // no pusher edge, nothing is pushed, the keypoints stay.
                if near {
                    ws.active.push(b);
                }
            }
            if ws.active.is_empty() {
                continue;
            }
            GraphBuilder::clear(&mut ws.batch);
            for &b in &ws.active {
                let a = &actions[b * 4..b * 4 + 4];
                let n = ws.substeps[b] as f32;
                let d = [(a[2] - a[0]) / n, (a[3] - a[1]) / n];
                let scene = GraphInput {
                    objects: &next[b * nx..(b + 1) * nx],
                    instance_ids: &self.instance_ids,
                    pusher: [a[0] + s as f32 * d[0], a[1] + s as f32 * d[1], z],
                    pusher_displacement: [d[0], d[1], 0.0],
                };
                ws.builder.push_scene(&scene, &mut ws.batch)?;
            }
            GraphBuilder::finish(&mut ws.batch);
            self.net.forward(&ws.batch, &mut ws.acts)?;
            let out = ws.acts.output();
            let projected = &mut ws.projected;
            for (slot, &b) in ws.active.iter().enumerate() {
                let first = ws.batch.scene_start[slot];
                let x = &mut next[b * nx..(b + 1) * nx];
                let disp = &out[first * 3..first * 3 + nx];
                match self.params.rigid {
                    RigidProjection::None => {
                        for (xi, di) in x.iter_mut().zip(disp) {
                            *xi += di;
                        }
                    }
                    RigidProjection::PerInstance => {
                        // Reuse the batch's node positions of this scene as the
                        // "before" points and fit per instance.
                        let before = &ws.batch.positions[first * 3..first * 3 + nx];
                        projected.clear();
                        projected.extend_from_slice(disp);
                        for idx in &self.instances {
                            project_rigid(before, projected, idx);
                        }
                        for (xi, di) in x.iter_mut().zip(projected.iter()) {
                            *xi += di;
                        }
                    }
                }
            }
        }
        Ok(())
    }
}

impl BatchDynamics for PushDynamics {
    type Workspace = PushWorkspace;

    fn state_dim(&self) -> usize {
        self.instance_ids.len() * 3
    }
    fn action_dim(&self) -> usize {
        4
    }
    fn workspace(&self, _max_batch: usize) -> PushWorkspace {
        // The graph parameters were validated when the network was made.
        let builder = GraphBuilder::new(self.net.config().graph.clone()).unwrap_or_default().with_simd(self.net.simd());
        PushWorkspace {
            builder,
            batch: GraphBatch::default(),
            acts: Activations::new(Record::Inference),
            substeps: Vec::new(),
            active: Vec::new(),
            projected: Vec::new(),
        }
    }
    fn step(
        &self,
        ws: &mut PushWorkspace,
        states: &[f32],
        actions: &[f32],
        _t: usize,
        _rng: &mut PlannerRng,
        next: &mut [f32],
    ) {
        // A failure here (non-finite keypoints) leaves the state unchanged; the
        // planner's cost then decides.
        if self.step_batch(ws, states, actions, next).is_err() {
            next.copy_from_slice(states);
        }
    }
}
