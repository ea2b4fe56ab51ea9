//! Grouping the cameras' images into frames by header stamp.
//!
//! The first camera's colour images set the clock: for each of its stamps
//! `t`, every camera's colour and depth image with the stamp nearest `t` is
//! taken if `|stamp − t| ≤ tolerance`, and the frame is complete when all
//! cameras have both; incomplete frames (a dropped message, a camera that
//! started late) are left out. Each image joins at most one frame: when two
//! reference stamps pick the same image, only the earlier frame keeps it.

/// How images are turned into frames of views.
#[derive(Debug, Clone, PartialEq)]
pub struct SyncParams {
    /// Largest difference between an image's stamp and its frame's, ns
    /// (default 20 ms).
    pub tolerance_ns: i64,
    /// The frame the views' extrinsics are expressed in (default `world`;
    /// e.g. `base_link`).
    pub world_frame: String,
    /// Undistort images of cameras with lens distortion into pinhole views
    /// (default true); when false such a camera is an error.
    pub undistort: bool,
    /// Resample a depth image whose size differs from its colour image's to
    /// the colour size, nearest pixel (default false: an error). Only right
    /// for depth already aligned to the colour camera at another resolution.
    pub resample_depth: bool,
    /// Keep going past a bad message, leaving out its frame and counting it
    /// (default false: the first bad message is an error).
    pub skip_bad: bool,
}

impl Default for SyncParams {
    fn default() -> Self {
        Self {
            tolerance_ns: 20_000_000,
            world_frame: "world".into(),
            undistort: true,
            resample_depth: false,
            skip_bad: false,
        }
    }
}

/// One synchronised frame: its stamp and, per camera, the indices (within
/// their topics) of its colour and depth messages.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SyncedFrame {
    /// The first camera's colour stamp, ns.
    pub stamp_ns: i64,
    /// Per camera `(colour index, depth index)`.
    pub messages: Vec<(usize, usize)>,
}

/// The index in `stamps` (sorted) nearest `t`, if within `tolerance`.
fn nearest(stamps: &[i64], t: i64, tolerance: i64) -> Option<usize> {
    let i = stamps.partition_point(|&s| s < t);
    let before = i.checked_sub(1).map(|j| (j, t.saturating_sub(stamps[j])));
    let after = stamps.get(i).map(|&s| (i, s.saturating_sub(t)));
    let best = match (before, after) {
        (Some(b), Some(a)) => Some(if a.1 < b.1 { a } else { b }),
        (b, a) => b.or(a),
    };
    best.filter(|&(_, d)| d <= tolerance).map(|(j, _)| j)
}

/// The frames of cameras whose colour and depth stamps (each sorted, ns)
/// are given as `(colour, depth)` per camera.
///
/// ```
/// use d3fields_core::ros2::sync::synchronise;
/// let cam0 = (vec![0, 100, 200], vec![1, 101, 199]);
/// let cam1 = (vec![3, 205], vec![2, 98, 203]); // colour at ~100 dropped
/// let frames = synchronise(&[cam0, cam1], 10);
/// assert_eq!(frames.iter().map(|f| f.stamp_ns).collect::<Vec<_>>(), vec![0, 200]);
/// assert_eq!(frames[1].messages, vec![(2, 2), (1, 2)]);
/// ```
pub fn synchronise(cameras: &[(Vec<i64>, Vec<i64>)], tolerance_ns: i64) -> Vec<SyncedFrame> {
    let Some((reference, _)) = cameras.first() else { return Vec::new() };
    // The next unused index per camera and stream: frames take images in order.
    let mut next = vec![(0usize, 0usize); cameras.len()];
    let mut frames = Vec::new();
    for &t in reference {
        let picked: Option<Vec<(usize, usize)>> = cameras
            .iter()
            .zip(&next)
            .map(|((color, depth), &(nc, nd))| {
                let c = nearest(color, t, tolerance_ns).filter(|&c| c >= nc)?;
                let d = nearest(depth, t, tolerance_ns).filter(|&d| d >= nd)?;
                Some((c, d))
            })
            .collect();
        if let Some(messages) = picked {
            for (n, &(c, d)) in next.iter_mut().zip(&messages) {
                *n = (c + 1, d + 1);
            }
            frames.push(SyncedFrame { stamp_ns: t, messages });
        }
    }
    frames
}
