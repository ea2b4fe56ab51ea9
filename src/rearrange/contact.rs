//! Whether a planned push touches an object before the arm moves (issue 39:
//! "contact before pushing").
//!
//! The pusher's centre line sweeps a convex area `A(u)` on the table: for a
//! rod the segment `s → e`; for a paddle of half centre line `h` held across
//! the push (unit vector `a`), the parallelogram with corners `s ± h a`,
//! `e ± h a`. The pusher reaches the points within its radius `r` of `A`.
//!
//! An object's footprint is the union of discs of radius `ρ` around its
//! keypoints on the table (the observed surface points the loop tracks),
//! with `ρ` half the median distance from a keypoint to its nearest
//! neighbour, from the data: unlike a convex hull, it leaves a T-block's
//! concave corners empty. The push's predicted *contact depth* is
//!
//! ```text
//! depth(u) = max_j ( r + ρ_{o(j)} − dist(A(u), p_j) )
//! ```
//!
//! with `dist` the distance to `A` (0 inside): positive when the pusher
//! overlaps a keypoint's disc, at most `r + ρ`, when the centre line sweeps
//! over a keypoint. A push whose depth is below a margin
//! ([`super::RearrangeParams::min_contact_m`]) moves nothing the loop can
//! see, whatever the dynamics predicted, and the loop plans another instead
//! of executing it ([`super::step`]).

use super::hull::{convex_hull, signed_distance};
use super::object_count::object_count;

/// The pusher whose swept area is checked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pusher {
    /// Its radius `r` (a rod's, or half a paddle's thickness), metres.
    pub radius_m: f32,
    /// Half the length of a paddle's centre line `h`, held across the push;
    /// 0 for a rod, metres.
    pub half_width_m: f32,
}

/// The objects' footprints a push is checked against (see the module
/// documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct Footprints {
    /// Per object, its keypoints on the table and their disc radius `ρ`.
    objects: Vec<(Vec<[f32; 2]>, f32)>,
}

impl Footprints {
    /// The footprints of the objects of `keypoints_in_world` (`N × 3`,
    /// flattened; keypoint `j` on object `object_of[j]`); extra values of a
    /// ragged slice are ignored.
    ///
    /// ```
    /// use d3fields::rearrange::{Footprints, Pusher};
    /// // A 4 cm square object at the origin sampled every centimetre
    /// // (ρ = 5 mm), and a 1 cm rod.
    /// let square: Vec<f32> =
    ///     (0..25).flat_map(|k| [0.01 * (k % 5) as f32 - 0.02, 0.01 * (k / 5) as f32 - 0.02, 0.03]).collect();
    /// let f = Footprints::new(&square, &[0; 25]);
    /// let rod = Pusher { radius_m: 0.01, half_width_m: 0.0 };
    /// // Through the object: r + ρ deep.
    /// assert!((f.deepest_contact_m([-0.1, 0.0, 0.1, 0.0], rod) - 0.015).abs() < 1e-5);
    /// // Passing 5 cm beside its edge: 3.5 cm clear.
    /// assert!((f.deepest_contact_m([-0.1, 0.07, 0.1, 0.07], rod) + 0.035).abs() < 1e-5);
    /// ```
    pub fn new(keypoints_in_world: &[f32], object_of: &[usize]) -> Self {
        let count = object_count(object_of);
        let mut points = vec![Vec::new(); count];
        for (p, &o) in keypoints_in_world.chunks_exact(3).zip(object_of) {
            points[o].push([p[0], p[1]]);
        }
        let objects = points
            .into_iter()
            .map(|pts| {
                let rho = 0.5 * median_nearest_neighbour_m(&pts);
                (pts, rho)
            })
            .collect();
        Self { objects }
    }

    /// The deepest contact `depth(u)` (see the module documentation) of
    /// push `u = [sx, sy, ex, ey]` with any object, metres; `−∞` with no
    /// keypoint or a non-finite push.
    pub fn deepest_contact_m(&self, u: [f32; 4], pusher: Pusher) -> f32 {
        if !u.iter().all(|c| c.is_finite()) {
            return f32::NEG_INFINITY;
        }
        let swept = swept_area(u, pusher.half_width_m.max(0.0));
        let swept = &swept;
        self.objects
            .iter()
            .flat_map(|(pts, rho)| pts.iter().map(move |p| pusher.radius_m + rho - signed_distance(swept, *p).max(0.0)))
            .fold(f32::NEG_INFINITY, f32::max)
    }
}

/// The convex area `A(u)` the centre line sweeps (a segment for a rod).
fn swept_area(u: [f32; 4], h: f32) -> Vec<[f32; 2]> {
    let (dx, dy) = (u[2] - u[0], u[3] - u[1]);
    let len = dx.hypot(dy);
    if h <= 0.0 || len < 1e-9 {
        return convex_hull(vec![[u[0], u[1]], [u[2], u[3]]]);
    }
    let a = [-dy / len * h, dx / len * h];
    convex_hull(vec![
        [u[0] + a[0], u[1] + a[1]],
        [u[0] - a[0], u[1] - a[1]],
        [u[2] + a[0], u[3] + a[1]],
        [u[2] - a[0], u[3] - a[1]],
    ])
}

/// The median over points of the distance to the nearest other point
/// (0 for fewer than two points), metres.
fn median_nearest_neighbour_m(points: &[[f32; 2]]) -> f32 {
    if points.len() < 2 {
        return 0.0;
    }
    let mut nearest: Vec<f32> = points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            points
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
                .fold(f32::INFINITY, f32::min)
        })
        .collect();
    nearest.sort_by(f32::total_cmp);
    nearest[nearest.len() / 2]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points every centimetre over `[x0, x1] × [y0, y1]`, flattened `× 3`.
    fn grid(x0: f32, x1: f32, y0: f32, y1: f32) -> Vec<f32> {
        let (nx, ny) = (((x1 - x0) / 0.01).round() as usize, ((y1 - y0) / 0.01).round() as usize);
        (0..=ny).flat_map(|j| (0..=nx).flat_map(move |i| [x0 + 0.01 * i as f32, y0 + 0.01 * j as f32, 0.03])).collect()
    }

    /// The depth by brute force: the pusher's centre line sampled at 2001
    /// points along the push and 201 across it, each against every keypoint
    /// disc — no polygon involved.
    fn brute_depth(points: &[f32], rho: f32, u: [f32; 4], pusher: Pusher) -> f32 {
        let (dx, dy) = (u[2] - u[0], u[3] - u[1]);
        let len = dx.hypot(dy).max(1e-9);
        let a = [-dy / len, dx / len];
        let h = pusher.half_width_m;
        let mut best = f32::NEG_INFINITY;
        for k in 0..=2000 {
            let f = k as f32 / 2000.0;
            for m in 0..=200 {
                let t = if h > 0.0 { -h + 2.0 * h * m as f32 / 200.0 } else { 0.0 };
                let c = [u[0] + f * dx + t * a[0], u[1] + f * dy + t * a[1]];
                for p in points.chunks_exact(3) {
                    best = best.max(pusher.radius_m + rho - (c[0] - p[0]).hypot(c[1] - p[1]));
                }
                if h <= 0.0 {
                    break;
                }
            }
        }
        best
    }

    #[test]
    fn the_depth_matches_a_brute_force_sweep_for_a_rod_and_a_paddle() {
        let square = grid(-0.02, 0.02, -0.02, 0.02);
        let n = square.len() / 3;
        let f = Footprints::new(&square, &vec![0; n]);
        let rod = Pusher { radius_m: 0.01, half_width_m: 0.0 };
        let paddle = Pusher { radius_m: 0.01, half_width_m: 0.04 };
        for u in [
            [-0.1f32, 0.0, 0.1, 0.0],
            [-0.1, 0.025, 0.1, 0.025],
            [-0.1, 0.1, 0.1, -0.1],
            [-0.1, 0.0, -0.05, 0.0],
            [-0.1, 0.005, -0.028, 0.005],
            [0.05, 0.06, 0.051, 0.06],
        ] {
            for pusher in [rod, paddle] {
                let (fast, slow) = (f.deepest_contact_m(u, pusher), brute_depth(&square, 0.005, u, pusher));
                assert!((fast - slow).abs() < 2e-4, "{u:?} {pusher:?}: {fast} against {slow}");
            }
        }
        // A push stopping 3 cm short of the object's edge is 1.5 cm clear.
        assert!((f.deepest_contact_m([-0.1, 0.0, -0.05, 0.0], rod) + 0.015).abs() < 1e-5);
    }

    /// A T-block: its convex hull would count a push into the corner between
    /// the bar and the stem as contact; the keypoint discs do not.
    #[test]
    fn a_push_into_a_concave_corner_touches_nothing() {
        // Bar 10 × 2 cm along x at y ∈ [0.06, 0.08], stem 2 × 6 cm below it.
        let mut t = grid(-0.05, 0.05, 0.06, 0.08);
        t.extend(grid(-0.01, 0.01, 0.0, 0.05));
        let n = t.len() / 3;
        let f = Footprints::new(&t, &vec![0; n]);
        let rod = Pusher { radius_m: 0.01, half_width_m: 0.0 };
        // Up into the corner, stopping 2 cm from the stem and 2.5 cm from
        // the bar, inside the convex hull.
        let into_corner = [0.03, -0.05, 0.03, 0.035];
        assert!(f.deepest_contact_m(into_corner, rod) < 0.0, "{}", f.deepest_contact_m(into_corner, rod));
        assert!((f.deepest_contact_m(into_corner, rod) + 0.005).abs() < 1e-5);
        assert!(signed_distance(&convex_hull(t.chunks_exact(3).map(|p| [p[0], p[1]]).collect()), [0.03, 0.035]) < 0.0);
        // Up into the bar's end: r + ρ.
        assert!((f.deepest_contact_m([0.04, -0.05, 0.04, 0.07], rod) - 0.015).abs() < 1e-5);
    }

    #[test]
    fn the_deepest_object_counts_and_degenerate_inputs_touch_nothing() {
        let mut pts = grid(-0.02, 0.02, -0.02, 0.02);
        pts.extend(grid(-0.02, 0.02, 0.18, 0.22));
        let n = pts.len() / 3;
        let object_of: Vec<usize> = (0..n).map(|j| usize::from(j >= n / 2)).collect();
        let f = Footprints::new(&pts, &object_of);
        let rod = Pusher { radius_m: 0.01, half_width_m: 0.0 };
        assert!((f.deepest_contact_m([-0.1, 0.2, 0.1, 0.2], rod) - 0.015).abs() < 1e-5);
        assert_eq!(Footprints::new(&[], &[]).deepest_contact_m([0.0; 4], rod), f32::NEG_INFINITY);
        assert_eq!(f.deepest_contact_m([f32::NAN, 0.0, 0.0, 0.0], rod), f32::NEG_INFINITY);
        // A push of length zero is a point.
        assert!((f.deepest_contact_m([0.0, 0.05, 0.0, 0.05], rod) + 0.015).abs() < 1e-5);
    }
}
