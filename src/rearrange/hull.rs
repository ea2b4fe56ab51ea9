//! Convex hulls on the table plane, for keeping push starts off objects.

/// The convex hull of `points` (counter-clockwise, Andrew's monotone chain;
/// collinear points dropped).
///
/// ```
/// let h = d3fields::rearrange::convex_hull(vec![[0.0, 0.0], [1.0, 0.0], [0.5, 0.2], [1.0, 1.0], [0.0, 1.0]]);
/// assert_eq!(h.len(), 4);
/// ```
pub fn convex_hull(mut points: Vec<[f32; 2]>) -> Vec<[f32; 2]> {
    points.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    points.dedup();
    if points.len() < 3 {
        return points;
    }
    let cross = |o: [f32; 2], a: [f32; 2], b: [f32; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut hull: Vec<[f32; 2]> = Vec::with_capacity(2 * points.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f32; 2]>> =
            if pass == 0 { Box::new(points.iter()) } else { Box::new(points.iter().rev()) };
        for &p in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// Distance from `p` to the convex polygon `hull` (negative inside).
pub fn signed_distance(hull: &[[f32; 2]], p: [f32; 2]) -> f32 {
    match hull.len() {
        0 => f32::INFINITY,
        1 => (p[0] - hull[0][0]).hypot(p[1] - hull[0][1]),
        n => {
            let (mut dist, mut inside) = (f32::INFINITY, n >= 3);
            for k in 0..n {
                let (a, b) = (hull[k], hull[(k + 1) % n]);
                let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
                let (px, py) = (p[0] - a[0], p[1] - a[1]);
                let t = ((px * ex + py * ey) / (ex * ex + ey * ey).max(1e-12)).clamp(0.0, 1.0);
                dist = dist.min((px - t * ex).hypot(py - t * ey));
                if ex * py - ey * px < 0.0 {
                    inside = false;
                }
            }
            if inside { -dist } else { dist }
        }
    }
}
