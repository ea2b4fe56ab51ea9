//! A perceptually ordered colour map for scalar images (depth).

/// Stops of the map at 0, 0.25, 0.5, 0.75, 1 (a viridis-like ramp:
/// dark blue → teal → green → yellow).
const STOPS: [[f32; 3]; 5] =
    [[0.267, 0.005, 0.329], [0.229, 0.322, 0.546], [0.128, 0.567, 0.551], [0.369, 0.789, 0.383], [0.993, 0.906, 0.144]];

/// The colour of `t ∈ [0, 1]` (clamped), linear between the stops; NaN maps
/// to black.
///
/// ```
/// use d3fields_core::export::colormap::viridis;
/// assert_eq!(viridis(f32::NAN), [0.0; 3]);
/// assert!(viridis(1.0)[0] > 0.9);
/// ```
pub fn viridis(t: f32) -> [f32; 3] {
    if t.is_nan() {
        return [0.0; 3];
    }
    let x = t.clamp(0.0, 1.0) * 4.0;
    let i = (x.floor() as usize).min(3);
    let a = x - i as f32;
    std::array::from_fn(|c| STOPS[i][c] * (1.0 - a) + STOPS[i + 1][c] * a)
}
