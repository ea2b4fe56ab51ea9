//! The network's output head: how the decoder's per-node outputs become the
//! keypoints' displacements.
//!
//! **[`OutputHead::Displacement`]** (the default): each node's decoded
//! `[Δx, Δy, Δz]` is its displacement.
//!
//! **[`OutputHead::PlanarRigid`]**: each instance moves rigidly in the
//! table plane, with a motion its root node decodes. The root's output
//! `[t_x, t_y, a]` (metres) is the translation and the turn `θ = a / ρ`
//! (`ρ` = [`TURN_ARM_M`], so `a` is the arc a point `ρ` from the centroid
//! travels). A keypoint `i` at `r_i = x_i − c` from its instance's centroid
//! `c` moves by
//!
//! `Δx_i = t_x + (cos θ − 1) r_x − sin θ r_y`,
//! `Δy_i = t_y + sin θ r_x + (cos θ − 1) r_y`,
//!
//! and by its own decoded `Δz_i` vertically. A pushed object's turn is then
//! one number that the whole instance shares, instead of a field of
//! displacements that must agree on it (DPI-Net predicts rigid bodies'
//! motion per body in the same spirit). Roots' and pusher nodes' rows keep
//! their decoded values. The head needs [`GraphParams::instance_roots`].
//!
//! [`GraphParams::instance_roots`]: crate::GraphParams::instance_roots

use crate::graph::GraphBatch;

/// The lever arm of the planar rigid head's turn output, metres: a root's
/// third output `a` is the turn `θ = a / TURN_ARM_M` (module docs).
pub const TURN_ARM_M: f32 = 0.05;

/// How the decoder's outputs become displacements (module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum OutputHead {
    /// Each node's output is its displacement.
    #[default]
    Displacement,
    /// Each instance moves rigidly in the plane, as its root decodes.
    PlanarRigid,
}

impl OutputHead {
    /// The name stored in model files.
    pub fn name(self) -> &'static str {
        match self {
            OutputHead::Displacement => "displacement",
            OutputHead::PlanarRigid => "planar_rigid",
        }
    }

    /// The head called `name` ([`OutputHead::name`]).
    ///
    /// ```
    /// use d3fields_mppi::OutputHead;
    /// assert_eq!(OutputHead::from_name("planar_rigid"), Some(OutputHead::PlanarRigid));
    /// assert_eq!(OutputHead::from_name(OutputHead::Displacement.name()), Some(OutputHead::Displacement));
    /// assert_eq!(OutputHead::from_name("wobbly"), None);
    /// ```
    pub fn from_name(name: &str) -> Option<Self> {
        [OutputHead::Displacement, OutputHead::PlanarRigid].into_iter().find(|h| h.name() == name)
    }

    /// Turns the decoded outputs (`N × 3`, metres) into displacements in
    /// place. Only the members' rows change, and roots are never members, so
    /// the roots' rows still hold what [`OutputHead::backward`] needs.
    pub(crate) fn apply(self, batch: &GraphBatch, output: &mut [f32]) {
        if self == OutputHead::Displacement {
            return;
        }
        for (k, &root) in batch.roots.iter().enumerate() {
            let motion = RootMotion::new(output, root as usize);
            for &m in batch.root_members_of(k) {
                let m = m as usize;
                let d = motion.displacement(batch, m);
                output[m * 3] = d[0];
                output[m * 3 + 1] = d[1];
            }
        }
    }

    /// The reverse of [`OutputHead::apply`]: given the displacements
    /// `output` it produced and `d_output = ∂L/∂Δx`, writes `∂L/∂(decoded
    /// outputs)` into `d_decoded` and adds the gradient with respect to the
    /// members' positions (through `r_i`, with `c` their mean) to
    /// `d_positions`.
    pub(crate) fn backward(
        self,
        batch: &GraphBatch,
        output: &[f32],
        d_output: &[f32],
        d_decoded: &mut Vec<f32>,
        d_positions: &mut [f32],
    ) {
        d_decoded.clear();
        d_decoded.extend_from_slice(d_output);
        if self == OutputHead::Displacement {
            return;
        }
        for (k, &root) in batch.roots.iter().enumerate() {
            let root = root as usize;
            let motion = RootMotion::new(output, root);
            let (cm1, s) = (motion.cos_m1, motion.sin);
            let c = 1.0 + cm1;
            let (mut d_t, mut d_theta) = ([0.0f32; 2], 0.0f32);
            let mut d_centroid = [0.0f32; 2];
            let members = batch.root_members_of(k);
            for &m in members {
                let m = m as usize;
                let g = [d_output[m * 3], d_output[m * 3 + 1]];
                let r = motion.arm(batch, m);
                d_t[0] += g[0];
                d_t[1] += g[1];
                d_theta += g[0] * (-s * r[0] - c * r[1]) + g[1] * (c * r[0] - s * r[1]);
                // ∂Δ/∂r = R − I; its transpose applied to g.
                let d_r = [cm1 * g[0] + s * g[1], -s * g[0] + cm1 * g[1]];
                d_positions[m * 3] += d_r[0];
                d_positions[m * 3 + 1] += d_r[1];
                d_centroid[0] -= d_r[0];
                d_centroid[1] -= d_r[1];
                d_decoded[m * 3] = 0.0;
                d_decoded[m * 3 + 1] = 0.0;
            }
            let count = members.len().max(1) as f32;
            for &m in members {
                d_positions[m as usize * 3] += d_centroid[0] / count;
                d_positions[m as usize * 3 + 1] += d_centroid[1] / count;
            }
            d_decoded[root * 3] += d_t[0];
            d_decoded[root * 3 + 1] += d_t[1];
            d_decoded[root * 3 + 2] += d_theta / TURN_ARM_M;
        }
    }
}

/// One root's decoded planar motion.
struct RootMotion {
    root: usize,
    translation: [f32; 2],
    /// `cos θ − 1`, as `−2 sin²(θ/2)` (no cancellation for small turns).
    cos_m1: f32,
    sin: f32,
}

impl RootMotion {
    fn new(output: &[f32], root: usize) -> Self {
        let theta = output[root * 3 + 2] / TURN_ARM_M;
        let cos_m1 = -2.0 * (0.5 * theta).sin().powi(2);
        Self { root, translation: [output[root * 3], output[root * 3 + 1]], cos_m1, sin: theta.sin() }
    }

    /// `r = x_m − c` in the plane (the root sits at the centroid).
    fn arm(&self, batch: &GraphBatch, m: usize) -> [f32; 2] {
        let p = &batch.positions;
        [p[m * 3] - p[self.root * 3], p[m * 3 + 1] - p[self.root * 3 + 1]]
    }

    fn displacement(&self, batch: &GraphBatch, m: usize) -> [f32; 2] {
        let r = self.arm(batch, m);
        let (c, s) = (self.cos_m1, self.sin);
        [self.translation[0] + c * r[0] - s * r[1], self.translation[1] + s * r[0] + c * r[1]]
    }
}
