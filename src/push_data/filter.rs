//! The training-data filter: only planar pushes are kept.

use d3fields_mppi::{PushSequences, Sequence};

use crate::error::{Error, Result};

/// Which sequences count as planar pushes, the kind the dynamics model is
/// trained on: no keypoint may move more than [`max_step_m`](Self::max_step_m),
/// nor change height by more than [`max_step_dz_m`](Self::max_step_dz_m), in
/// any one sub-step. For keypoints `p_f` of frame `f`, a sequence passes when
/// for every `f ≥ 1` and keypoint `k`
///
/// `‖p_f,k − p_f−1,k‖ ≤ max_step_m` and `|z_f,k − z_f−1,k| ≤ max_step_dz_m`.
///
/// The rest tipped, flipped, fell off the table or spun fast (most of the
/// T-blocks'): a few keypoints moving 5–25× a sub-step dominate a squared
/// loss (measured: with them the training loss stayed 3× the validation loss
/// and the model plateaued at 2–3 cm).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanarFilter {
    /// The largest motion of a keypoint in one sub-step (m) [0.03].
    pub max_step_m: f32,
    /// The largest change of a keypoint's height in one sub-step (m) [0.01].
    pub max_step_dz_m: f32,
}

impl Default for PlanarFilter {
    fn default() -> Self {
        Self { max_step_m: 0.03, max_step_dz_m: 0.01 }
    }
}

impl PlanarFilter {
    /// The default filter with its motion limit set to `max_step_m` (m).
    ///
    /// ```
    /// use d3fields::push_data::PlanarFilter;
    /// let f = PlanarFilter::with_max_step_m(0.02);
    /// assert_eq!(f.max_step_m, 0.02);
    /// assert_eq!(f.max_step_dz_m, PlanarFilter::default().max_step_dz_m);
    /// ```
    pub fn with_max_step_m(max_step_m: f32) -> Self {
        Self { max_step_m, ..Self::default() }
    }

    /// Whether `sequence` is a planar push (see [`PlanarFilter`]). Frames the
    /// keypoints do not hold (an inconsistent sequence) are not looked at.
    pub fn is_planar(&self, sequence: &Sequence) -> bool {
        let (max_step_m, max_dz_m) = (self.max_step_m, self.max_step_dz_m);
        let n3 = sequence.num_points() * 3;
        if n3 == 0 {
            return true;
        }
        let frames = || sequence.keypoints.chunks_exact(n3).take(sequence.num_frames());
        frames().skip(1).zip(frames()).all(|(now, before)| {
            now.chunks_exact(3).zip(before.chunks_exact(3)).all(|(a, b)| {
                let d2 = (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2);
                d2 <= max_step_m * max_step_m && (a[2] - b[2]).abs() <= max_dz_m
            })
        })
    }

    /// The first `limit` planar sequences of `data`, in order, as a data set
    /// (empty when none is planar). Fails when a limit is negative or NaN.
    pub fn keep_planar(&self, data: &PushSequences, limit: usize) -> Result<PushSequences> {
        for (argument, value) in [("max_step_m", self.max_step_m), ("max_step_dz_m", self.max_step_dz_m)] {
            if value.is_nan() || value < 0.0 {
                return Err(Error::InvalidArgument { argument, reason: format!("{value} is not >= 0") });
            }
        }
        Ok(PushSequences::new(data.sequences().iter().filter(|q| self.is_planar(q)).take(limit).cloned().collect())?)
    }
}
