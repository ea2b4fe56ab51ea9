//! The planning cost in a virtual reference camera (paper Eq. 8).
//!
//! A goal term projects keypoints `s_j` (world frame) with its reference
//! camera `π` and compares them with goal points `g_j` (goal-image pixels):
//!
//! ```text
//! c = Σ_terms Σ_j w_j ‖π(s_idx(j)) − g_j‖²
//! ∂c/∂s = 2 w_j (π(s) − g)ᵀ ∂π/∂s,   ∂π/∂x_c = [[fx/z, 0, −fx x/z²], [0, fy/z, −fy y/z²]],  ∂x_c/∂s = R
//! ```
//!
//! Several terms (each its own goal image, reference camera and keypoint
//! subset) sum: the paper's compositional goals. Points at or behind the
//! reference camera are projected as if at `z = 1e-4` m, which keeps the cost
//! finite and large.

use rayon::prelude::*;

use crate::camera::Camera;
use crate::error::{Error, Result};

/// One goal image's constraint on a subset of the keypoints.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalTerm {
    /// The reference camera the goal image was taken from.
    pub camera: Camera,
    /// Which keypoints (indices into the keypoint set) this term constrains.
    pub keypoint_indices: Vec<usize>,
    /// Their goal points, pixels.
    pub goal_px: Vec<[f32; 2]>,
    /// Their weights `w_j` (e.g. correspondence confidences).
    pub weights: Vec<f32>,
}

/// The summed cost of several goal terms over a keypoint set of fixed size.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalCost {
    n_keypoints: usize,
    terms: Vec<GoalTerm>,
}

struct Projector {
    rot: [f32; 9],
    trans: [f32; 3],
    k: [f32; 4],
}

impl Projector {
    fn new(cam: &Camera) -> Self {
        let r = cam.rotation();
        let t = cam.translation();
        let k = cam.intrinsics();
        Self {
            rot: std::array::from_fn(|i| r[(i / 3, i % 3)] as f32),
            trans: [t.x as f32, t.y as f32, t.z as f32],
            k: [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32],
        }
    }

    /// `(π(s), x_c)` with z clamped to ≥ 1e-4.
    fn project(&self, s: [f32; 3]) -> ([f32; 2], [f32; 3]) {
        let r = &self.rot;
        let x = r[0] * s[0] + r[1] * s[1] + r[2] * s[2] + self.trans[0];
        let y = r[3] * s[0] + r[4] * s[1] + r[5] * s[2] + self.trans[1];
        let z = (r[6] * s[0] + r[7] * s[1] + r[8] * s[2] + self.trans[2]).max(1e-4);
        ([self.k[0] * x / z + self.k[2], self.k[1] * y / z + self.k[3]], [x, y, z])
    }
}

impl GoalCost {
    /// A cost over keypoint sets of `n_keypoints` points; every index of every
    /// term must be below it, and each term's three lists equally long.
    ///
    /// ```
    /// use d3fields_core::goal_cost::{GoalCost, GoalTerm};
    /// use d3fields_core::{Camera, Intrinsics};
    /// let cam = Camera::new(Intrinsics::new(100.0, 100.0, 50.0, 50.0, 100, 100).unwrap(), nalgebra::Matrix4::identity()).unwrap();
    /// let term = GoalTerm { camera: cam, keypoint_indices: vec![0], goal_px: vec![[60.0, 50.0]], weights: vec![1.0] };
    /// let cost = GoalCost::new(1, vec![term]).unwrap();
    /// assert!((cost.cost(&[[0.1, 0.0, 1.0]]).unwrap()).abs() < 1e-6); // projects to (60, 50)
    /// ```
    pub fn new(n_keypoints: usize, terms: Vec<GoalTerm>) -> Result<Self> {
        if n_keypoints == 0 {
            return Err(Error::InvalidValue {
                location: String::new(),
                argument: "n_keypoints",
                reason: "must be at least 1".into(),
            });
        }
        for (t, term) in terms.iter().enumerate() {
            let n = term.keypoint_indices.len();
            if term.goal_px.len() != n || term.weights.len() != n {
                return Err(Error::Shape {
                    location: format!("term {t}: "),
                    argument: "goal_px/weights",
                    expected: format!("{n} entries each (one per keypoint index)"),
                    actual: format!("{} goal points, {} weights", term.goal_px.len(), term.weights.len()),
                });
            }
            if let Some(&bad) = term.keypoint_indices.iter().find(|&&i| i >= n_keypoints) {
                return Err(Error::InvalidValue {
                    location: format!("term {t}: "),
                    argument: "keypoint_indices",
                    reason: format!("index {bad} ≥ {n_keypoints} keypoints"),
                });
            }
            if let Some(j) = term.goal_px.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
                return Err(Error::InvalidValue {
                    location: format!("term {t}: "),
                    argument: "goal_px",
                    reason: format!("point {j} {:?} is not finite", term.goal_px[j]),
                });
            }
            // A negative weight rewards moving away from the goal.
            if let Some(j) = term.weights.iter().position(|w| !(w.is_finite() && *w >= 0.0)) {
                return Err(Error::InvalidValue {
                    location: format!("term {t}: "),
                    argument: "weights",
                    reason: format!("weight {j} is {}, expected finite and ≥ 0", term.weights[j]),
                });
            }
        }
        Ok(Self { n_keypoints, terms })
    }

    /// Keypoints per set.
    pub fn n_keypoints(&self) -> usize {
        self.n_keypoints
    }

    /// The terms.
    pub fn terms(&self) -> &[GoalTerm] {
        &self.terms
    }

    fn check(&self, keypoints: &[[f32; 3]]) -> Result<()> {
        if keypoints.len() != self.n_keypoints {
            return Err(Error::Shape {
                location: String::new(),
                argument: "keypoints_in_world",
                expected: format!("[{}, 3]", self.n_keypoints),
                actual: format!("[{}, 3]", keypoints.len()),
            });
        }
        Ok(())
    }

    /// The cost of one keypoint set.
    pub fn cost(&self, keypoints_in_world: &[[f32; 3]]) -> Result<f32> {
        self.check(keypoints_in_world)?;
        Ok(self.cost_unchecked(keypoints_in_world, None))
    }

    /// The cost and `∂c/∂s` (into `grad`, one row per keypoint).
    pub fn cost_and_gradient(&self, keypoints_in_world: &[[f32; 3]], grad: &mut [[f32; 3]]) -> Result<f32> {
        self.check(keypoints_in_world)?;
        if grad.len() != self.n_keypoints {
            return Err(Error::Shape {
                location: String::new(),
                argument: "grad",
                expected: format!("[{}, 3]", self.n_keypoints),
                actual: format!("[{}, 3]", grad.len()),
            });
        }
        grad.fill([0.0; 3]);
        Ok(self.cost_unchecked(keypoints_in_world, Some(grad)))
    }

    /// Costs of many keypoint sets laid end to end (`B · n` points) into
    /// `costs` (`B` values), in parallel.
    pub fn cost_batch(&self, sets_in_world: &[[f32; 3]], costs: &mut [f32]) -> Result<()> {
        let n = self.n_keypoints.max(1);
        if sets_in_world.len() != costs.len() * self.n_keypoints {
            return Err(Error::Shape {
                location: String::new(),
                argument: "sets_in_world",
                expected: format!("[{}, {}, 3]", costs.len(), self.n_keypoints),
                actual: format!("{} points", sets_in_world.len()),
            });
        }
        costs.par_iter_mut().zip(sets_in_world.par_chunks(n)).for_each(|(c, set)| *c = self.cost_unchecked(set, None));
        Ok(())
    }

    fn cost_unchecked(&self, keypoints: &[[f32; 3]], mut grad: Option<&mut [[f32; 3]]>) -> f32 {
        let mut total = 0.0f32;
        for term in &self.terms {
            let p = Projector::new(&term.camera);
            for ((&idx, g), &w) in term.keypoint_indices.iter().zip(&term.goal_px).zip(&term.weights) {
                let (uv, xc) = p.project(keypoints[idx]);
                let e = [uv[0] - g[0], uv[1] - g[1]];
                total += w * (e[0] * e[0] + e[1] * e[1]);
                if let Some(grad) = grad.as_deref_mut() {
                    let [x, y, z] = xc;
                    let [fx, fy, _, _] = p.k;
                    let gc = [
                        2.0 * w * e[0] * fx / z,
                        2.0 * w * e[1] * fy / z,
                        -2.0 * w * (e[0] * fx * x + e[1] * fy * y) / (z * z),
                    ];
                    let r = &p.rot;
                    for a in 0..3 {
                        grad[idx][a] += r[a] * gc[0] + r[3 + a] * gc[1] + r[6 + a] * gc[2];
                    }
                }
            }
        }
        total
    }
}
