//! Rotations as rotation vectors: the SO(3) exponential map and its right
//! Jacobian, in f32 for the optimisers.
//!
//! For `ω ∈ ℝ³` with `θ = ‖ω‖` and `K = [ω]×`:
//!
//! ```text
//! exp(ω)  = I + (sin θ / θ) K + ((1 − cos θ) / θ²) K²
//! J_r(ω)  = I − ((1 − cos θ) / θ²) K + ((θ − sin θ) / θ³) K²
//! ∂(exp(ω) y)/∂ω = −exp(ω) [y]× J_r(ω)
//! ```
//!
//! Near θ = 0 the coefficients use their Taylor series.

/// A 3×3 matrix, row-major.
pub type Mat3 = [[f32; 3]; 3];

/// `[v]×`, the cross-product matrix: `[v]× y = v × y`.
pub fn skew(v: [f32; 3]) -> Mat3 {
    [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]
}

fn coefficients(omega: [f32; 3]) -> (f32, f32, f32) {
    let t2 = omega.iter().map(|w| w * w).sum::<f32>();
    if t2 < 1e-8 {
        // sin θ/θ, (1 − cos θ)/θ², (θ − sin θ)/θ³ to second order.
        (1.0 - t2 / 6.0, 0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0)
    } else {
        let t = t2.sqrt();
        (t.sin() / t, (1.0 - t.cos()) / t2, (t - t.sin()) / (t2 * t))
    }
}

fn combine(a: f32, k: &Mat3, b: f32) -> Mat3 {
    let k2 = mul(k, k);
    std::array::from_fn(|i| std::array::from_fn(|j| if i == j { 1.0 } else { 0.0 } + a * k[i][j] + b * k2[i][j]))
}

/// `exp(ω)`.
pub fn exp(omega: [f32; 3]) -> Mat3 {
    let (a, b, _) = coefficients(omega);
    combine(a, &skew(omega), b)
}

/// The right Jacobian `J_r(ω)`.
pub fn right_jacobian(omega: [f32; 3]) -> Mat3 {
    let (_, b, c) = coefficients(omega);
    combine(-b, &skew(omega), c)
}

/// `a · b`.
pub fn mul(a: &Mat3, b: &Mat3) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

/// `m · v`.
pub fn apply(m: &Mat3, v: [f32; 3]) -> [f32; 3] {
    std::array::from_fn(|i| m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2])
}

/// `mᵀ · v`.
pub fn apply_transpose(m: &Mat3, v: [f32; 3]) -> [f32; 3] {
    std::array::from_fn(|i| m[0][i] * v[0] + m[1][i] * v[1] + m[2][i] * v[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_is_a_rotation_and_its_derivative_matches_finite_differences() {
        for omega in [[0.3f32, -0.2, 0.5], [1e-5, 2e-5, -1e-5], [0.0, 0.0, 2.5]] {
            let r = exp(omega);
            let rtr = mul(&std::array::from_fn(|i| std::array::from_fn(|j| r[j][i])), &r);
            for (i, row) in rtr.iter().enumerate() {
                for (j, &v) in row.iter().enumerate() {
                    assert!((v - if i == j { 1.0 } else { 0.0 }).abs() < 1e-5);
                }
            }
            let y = [0.1f32, -0.3, 0.2];
            // Analytic −R [y]× J_r against central differences of exp(ω) y (f64-free, so loose).
            let analytic = mul(&mul(&r, &skew(y)), &right_jacobian(omega));
            for k in 0..3 {
                let h = 1e-3;
                let (mut wp, mut wm) = (omega, omega);
                wp[k] += h;
                wm[k] -= h;
                let (p, m) = (apply(&exp(wp), y), apply(&exp(wm), y));
                for i in 0..3 {
                    let fd = (p[i] - m[i]) / (2.0 * h);
                    assert!(
                        (fd + analytic[i][k]).abs() < 1e-3,
                        "omega {omega:?} d{i}/dw{k}: fd {fd} vs {}",
                        -analytic[i][k]
                    );
                }
            }
        }
    }
}
