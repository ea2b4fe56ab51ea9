//! Best rigid motion of a point set (Kabsch / orthogonal Procrustes), used to
//! replace a rigid instance's predicted displacements by the closest rigid
//! motion, as DPI-Net does for rigid bodies.
//!
//! For points `p_i` and their displaced positions `q_i = p_i + d_i`, with
//! centroids `p̄`, `q̄` and `H = Σ_i (p_i − p̄)(q_i − q̄)ᵀ = U S Vᵀ`, the rotation
//! minimising `Σ_i |R p_i + t − q_i|²` is `R = V diag(1, 1, det(V Uᵀ)) Uᵀ`, and
//! `t = q̄ − R p̄`.

use nalgebra::{Matrix3, Vector3};

/// The rigid motion `(R, t)` (row-major `R`) best mapping `points` onto
/// `points + displacements` (both row-major `N × 3`, read at `indices`).
/// With fewer than 3 points the rotation is the identity.
pub fn rigid_fit(points: &[f32], displacements: &[f32], indices: &[usize]) -> ([[f32; 3]; 3], [f32; 3]) {
    let n = indices.len().max(1) as f64;
    let p =
        |i: usize| Vector3::new(f64::from(points[3 * i]), f64::from(points[3 * i + 1]), f64::from(points[3 * i + 2]));
    let q = |i: usize| {
        p(i) + Vector3::new(
            f64::from(displacements[3 * i]),
            f64::from(displacements[3 * i + 1]),
            f64::from(displacements[3 * i + 2]),
        )
    };
    let pc = indices.iter().map(|&i| p(i)).sum::<Vector3<f64>>() / n;
    let qc = indices.iter().map(|&i| q(i)).sum::<Vector3<f64>>() / n;
    let mut rot = Matrix3::identity();
    if indices.len() >= 3 {
        let h: Matrix3<f64> = indices.iter().map(|&i| (p(i) - pc) * (q(i) - qc).transpose()).sum();
        let svd = h.svd(true, true);
        if let (Some(u), Some(vt)) = (svd.u, svd.v_t) {
            let v = vt.transpose();
            let d = (v * u.transpose()).determinant().signum();
            let dm = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d));
            rot = v * dm * u.transpose();
        }
    }
    let t = qc - rot * pc;
    let mut r = [[0.0f32; 3]; 3];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = rot[(i, j)] as f32;
        }
    }
    (r, [t.x as f32, t.y as f32, t.z as f32])
}

/// Replaces `displacements` at `indices` by those of the best rigid motion:
/// `d_i ← R p_i + t − p_i`.
pub fn project_rigid(points: &[f32], displacements: &mut [f32], indices: &[usize]) {
    let (r, t) = rigid_fit(points, displacements, indices);
    for &i in indices {
        let p = [points[3 * i], points[3 * i + 1], points[3 * i + 2]];
        for d in 0..3 {
            displacements[3 * i + d] = r[d][0] * p[0] + r[d][1] * p[1] + r[d][2] * p[2] + t[d] - p[d];
        }
    }
}
