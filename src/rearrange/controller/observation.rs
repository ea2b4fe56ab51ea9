//! What a controller is given: the views of one moment from any source
//! ([`CameraView`], cameras in the robot base frame), the views streamed
//! while the last decision ran, and what became of that decision
//! ([`Report`]).

use d3fields_core::{Camera, DescriptorMap, InstanceMasks, View};

use crate::error::{Error, Result};

/// One camera's images at one moment, as a lab's rig gives them: depth
/// registered to colour, descriptors from a foundation model (DINOv2 or any
/// other), instance ids from a segmenter.
#[derive(Debug, Clone)]
pub struct CameraView {
    /// The camera, calibrated to the robot base frame (REP 103: metres, x
    /// forward, z up); the world of every point the controller returns.
    pub camera: Camera,
    /// `H × W` z-depth, metres (0 or non-finite = no reading).
    pub depth_m: Vec<f32>,
    /// `H × W × 3` colour in \[0, 1\] (empty: none).
    pub rgb: Vec<f32>,
    /// The descriptor map, on a grid that tiles the image.
    pub descriptors: DescriptorMap,
    /// `H × W` instance ids (0 = background). With [`Ids::Consistent`],
    /// id `k` is goal object `k − 1` in every view and frame; with
    /// [`Ids::PerView`], ids are the segmenter's own for this view and frame.
    pub labels: Vec<u16>,
    /// With [`Ids::PerView`], the class of each id (`classes[l]`, index 0 the
    /// background's; empty = all one class); ignored otherwise.
    pub classes: Vec<u32>,
    /// `H × W`, true where the arm is (a robot knows its own pixels from its
    /// joint angles; empty = none): never taken for an object.
    pub robot_mask: Vec<bool>,
}

impl CameraView {
    /// The core [`View`] of these images (moved, not copied) with `labels`
    /// (the loop's: object `j` is `j + 1`) and `instances` label channels.
    pub(in crate::rearrange) fn into_view(self, labels: Vec<u16>, instances: usize) -> d3fields_core::Result<View> {
        let masks = InstanceMasks::labels(labels, instances)?;
        let view = View::new(self.camera, self.depth_m, self.descriptors, masks)?;
        if self.rgb.is_empty() { Ok(view) } else { view.with_color(self.rgb) }
    }

    /// `H × W`.
    fn pixels(&self) -> usize {
        self.camera.intrinsics().width * self.camera.intrinsics().height
    }
}

/// How the instance ids of the views are to be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ids {
    /// The same id for the same object in every view, frame and goal image
    /// (a multi-view tracker's, or the simulator's own): id `k` is goal
    /// object `k − 1`.
    Consistent,
    /// A per-view segmenter's: renumbered in each view and frame, each with
    /// its class. The controller associates them across views and keeps
    /// them across frames from its tracked keypoints.
    PerView,
}

/// What became of a decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// The arm executed it (a pick-and-place: the object was placed).
    Executed,
    /// A pick-and-place whose fingers closed on nothing: the object was not
    /// lifted (the arm withdrew).
    GraspMissed,
    /// A pick-and-place whose object slipped out while it was carried and
    /// fell (it lies somewhere between the grasp and the place).
    Dropped,
    /// The arm could not reach it and nothing moved; `at_m` is where it
    /// failed (base frame, metres).
    Unreachable {
        /// Where the arm failed, `[x, y, z]`, metres.
        at_m: [f64; 3],
    },
}

/// The report of one decision's execution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Report {
    /// The decision's [`super::Decision::id`].
    pub decision: u64,
    /// What became of it.
    pub outcome: Outcome,
}

/// Everything the controller is told at one call of
/// [`super::Controller::act`].
#[derive(Debug, Clone, Default)]
pub struct Observation {
    /// The views now, one per camera.
    pub views: Vec<CameraView>,
    /// The views streamed while the last decision ran, in order (the
    /// tracker follows small motions, not a whole push at once); empty when
    /// nothing was streamed.
    pub during: Vec<Vec<CameraView>>,
    /// The report of the last decision (`None` on the first call).
    pub last: Option<Report>,
}

/// Checks one frame's views against each other and against the goal's
/// descriptor channel count `goal_channels`: at least one camera, every
/// image its camera's size, one descriptor channel count.
pub(super) fn check_views(argument: &'static str, views: &[CameraView], goal_channels: usize) -> Result<()> {
    if views.is_empty() {
        return Err(Error::InvalidArgument { argument, reason: "no cameras: give at least one view".into() });
    }
    for (i, v) in views.iter().enumerate() {
        let (w, h) = (v.camera.intrinsics().width, v.camera.intrinsics().height);
        let n = v.pixels();
        for (what, len, ok) in [
            ("depth_m", v.depth_m.len(), v.depth_m.len() == n),
            ("labels", v.labels.len(), v.labels.len() == n),
            ("rgb", v.rgb.len(), v.rgb.is_empty() || v.rgb.len() == 3 * n),
            ("robot_mask", v.robot_mask.len(), v.robot_mask.is_empty() || v.robot_mask.len() == n),
        ] {
            if !ok {
                return Err(Error::InvalidArgument {
                    argument,
                    reason: format!("view {i}: {what} has {len} elements, but its camera is {w} × {h} pixels"),
                });
            }
        }
        if v.descriptors.channels() != goal_channels {
            return Err(Error::InvalidArgument {
                argument,
                reason: format!(
                    "view {i}: {} descriptor channels, but the goal images have {goal_channels}",
                    v.descriptors.channels()
                ),
            });
        }
    }
    Ok(())
}

/// The report `last` against the decision awaiting one (`pending`, its id):
/// `None` when neither is there, the report when it names that decision, an
/// error naming `last` otherwise.
pub(super) fn match_report(pending: Option<u64>, last: Option<Report>) -> Result<Option<Report>> {
    match (pending, last) {
        (None, None) => Ok(None),
        (None, Some(report)) => Err(Error::InvalidArgument {
            argument: "last",
            reason: format!(
                "a report for decision {}, which was never made (or was reported already)",
                report.decision
            ),
        }),
        (Some(id), None) => Err(Error::InvalidArgument {
            argument: "last",
            reason: format!("decision {id} has no report: say whether it was executed"),
        }),
        (Some(id), Some(report)) if report.decision != id => Err(Error::InvalidArgument {
            argument: "last",
            reason: format!("a report for decision {}, but the last decision was {id}", report.decision),
        }),
        (Some(_), Some(report)) => Ok(Some(report)),
    }
}
