//! The rigid "move what the pusher touches" baseline.

use d3fields_mppi::PushAction;

use super::pusher::{PusherKind, front_reach_m};

/// Keypoint spacing allowance added to the pusher's radius when deciding
/// contact (m).
const CONTACT_MARGIN_M: f64 = 0.005;

/// The rigid "move what the pusher touches" baseline for one instance's
/// keypoints (`N × 3`, m) and a push from `s` to `e` of length `L`, direction
/// `d`: a keypoint `p` lies in the pusher's path when its lateral offset from
/// the push line is within the pusher's reach (its radius + 5 mm for the
/// keypoints' spacing), and is met after the pusher's centre has travelled
/// `c(p) = (p − s)·d − reach(p)`. The first contact `c = min c(p)` over the
/// keypoints not behind the start (`c(p) ≥ −r`) decides; from then on every
/// keypoint moves with the pusher, `p + max(L − max(c, 0), 0) d` in `(x, y)`
/// (no contact: no motion).
pub fn rigid_touch(keypoints: &[f32], push: &PushAction, pusher: PusherKind) -> Vec<f32> {
    let (start, end) = (push.start, push.end);
    let (dx, dy) = (end[0] - start[0], end[1] - start[1]);
    let length = dx.hypot(dy).max(1e-9);
    let (dir, perp) = ([dx / length, dy / length], [-dy / length, dx / length]);
    let r = pusher.radius_m() + CONTACT_MARGIN_M;
    let half_width_m = pusher.half_width_m();
    let contact = keypoints
        .chunks_exact(3)
        .filter_map(|p| {
            let q = [p[0] - start[0], p[1] - start[1]];
            let lat = q[0] * perp[0] + q[1] * perp[1];
            let along = q[0] * dir[0] + q[1] * dir[1];
            front_reach_m(f64::from(lat), r, half_width_m).map(|f| along - f as f32)
        })
        .filter(|&s| s >= -r as f32)
        .fold(f32::INFINITY, f32::min);
    let travel = if contact < length { length - contact.max(0.0) } else { 0.0 };
    let mut out = keypoints.to_vec();
    for p in out.chunks_exact_mut(3) {
        p[0] += dir[0] * travel;
        p[1] += dir[1] * travel;
    }
    out
}

/// [`rigid_touch`] with every keypoint its own instance, as for debris, whose
/// pieces move independently: each touched keypoint moves, the others stay.
pub fn rigid_touch_each(keypoints: &[f32], push: &PushAction, pusher: PusherKind) -> Vec<f32> {
    keypoints.chunks_exact(3).flat_map(|p| rigid_touch(p, push, pusher)).collect()
}
