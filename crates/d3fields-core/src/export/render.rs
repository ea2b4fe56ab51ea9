//! A small offscreen rasteriser: a vertex-coloured triangle mesh seen by a
//! [`Camera`], with a z-buffer and Lambert shading from the camera direction.
//!
//! Each triangle is projected with the pinhole model; pixels whose centres
//! fall inside it get the barycentric interpolation of its vertex colours,
//! scaled by `ambient + (1 − ambient)·|n·v|` with `n` the face normal and `v`
//! the viewing ray, keeping the nearest z. Triangles with a vertex behind the
//! camera are skipped.

use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::export::view_images::RgbImage8;

/// Parameters of [`render_mesh`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderParams {
    /// Background colour.
    pub background: [u8; 3],
    /// Ambient share of the shading in \[0, 1\].
    pub ambient: f32,
}

impl Default for RenderParams {
    fn default() -> Self {
        Self { background: [255, 255, 255], ambient: 0.35 }
    }
}

/// Renders the mesh (`positions_in_world`, `triangles`, one colour per
/// vertex) into `camera`'s image.
///
/// ```
/// use d3fields_core::export::{render_mesh, RenderParams};
/// use d3fields_core::{Camera, Intrinsics};
/// use nalgebra::Matrix4;
/// let cam = Camera::new(Intrinsics::new(10.0, 10.0, 4.5, 4.5, 10, 10).unwrap(), Matrix4::identity()).unwrap();
/// let p = [[-1.0, -1.0, 1.0], [1.0, -1.0, 1.0], [0.0, 1.0, 1.0]];
/// let img = render_mesh(&cam, &p, &[[0, 1, 2]], &[[255, 0, 0]; 3], &RenderParams::default()).unwrap();
/// assert_eq!(img.pixels[5 * 10 + 4][1], 0); // the centre is covered by the red triangle
/// ```
pub fn render_mesh(
    camera: &Camera,
    positions_in_world: &[[f32; 3]],
    triangles: &[[u32; 3]],
    colors: &[[u8; 3]],
    params: &RenderParams,
) -> Result<RgbImage8> {
    let n = positions_in_world.len();
    crate::error::check_colors(colors, n)?;
    if let Some(k) = triangles.iter().position(|t| t.iter().any(|&i| i as usize >= n)) {
        return Err(Error::InvalidValue {
            location: String::new(),
            argument: "triangles",
            reason: format!("triangle {k} indexes past {n} vertices"),
        });
    }
    let k = *camera.intrinsics();
    let (w, h) = (k.width, k.height);
    let mut img = RgbImage8::new(w, h, params.background);
    let mut zbuf = vec![f64::INFINITY; w * h];
    let r = camera.rotation();
    let t = camera.translation();
    // Camera-frame positions and pixel coordinates.
    let cam: Vec<[f64; 3]> = positions_in_world
        .iter()
        .map(|p| {
            let x = r * nalgebra::Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) + t;
            [x.x, x.y, x.z]
        })
        .collect();
    for tri in triangles {
        let [a, b, c] = tri.map(|i| cam[i as usize]);
        if a[2] <= 1e-6 || b[2] <= 1e-6 || c[2] <= 1e-6 {
            continue;
        }
        let proj = |p: [f64; 3]| [k.fx * p[0] / p[2] + k.cx, k.fy * p[1] / p[2] + k.cy];
        let (pa, pb, pc) = (proj(a), proj(b), proj(c));
        let area = (pb[0] - pa[0]) * (pc[1] - pa[1]) - (pb[1] - pa[1]) * (pc[0] - pa[0]);
        if area.abs() < 1e-12 {
            continue;
        }
        // Shading from the face normal and the ray to the centroid.
        let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let nrm = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
        let cen = [(a[0] + b[0] + c[0]) / 3.0, (a[1] + b[1] + c[1]) / 3.0, (a[2] + b[2] + c[2]) / 3.0];
        let dot = (nrm[0] * cen[0] + nrm[1] * cen[1] + nrm[2] * cen[2]).abs()
            / ((nrm.iter().map(|v| v * v).sum::<f64>() * cen.iter().map(|v| v * v).sum::<f64>()).sqrt() + 1e-30);
        let shade = params.ambient as f64 + (1.0 - params.ambient as f64) * dot;
        let (umin, umax) =
            (pa[0].min(pb[0]).min(pc[0]).ceil().max(0.0), pa[0].max(pb[0]).max(pc[0]).floor().min(w as f64 - 1.0));
        let (vmin, vmax) =
            (pa[1].min(pb[1]).min(pc[1]).ceil().max(0.0), pa[1].max(pb[1]).max(pc[1]).floor().min(h as f64 - 1.0));
        if umin > umax || vmin > vmax {
            continue;
        }
        let [ca, cb, cc] = tri.map(|i| colors[i as usize]);
        for v in vmin as usize..=vmax as usize {
            for u in umin as usize..=umax as usize {
                let (x, y) = (u as f64, v as f64);
                let wa = ((pb[0] - x) * (pc[1] - y) - (pb[1] - y) * (pc[0] - x)) / area;
                let wb = ((pc[0] - x) * (pa[1] - y) - (pc[1] - y) * (pa[0] - x)) / area;
                let wc = 1.0 - wa - wb;
                if wa < 0.0 || wb < 0.0 || wc < 0.0 {
                    continue;
                }
                // Perspective-correct depth: 1/z interpolates linearly.
                let z = 1.0 / (wa / a[2] + wb / b[2] + wc / c[2]);
                let idx = v * w + u;
                if z < zbuf[idx] {
                    zbuf[idx] = z;
                    img.pixels[idx] = std::array::from_fn(|ch| {
                        ((wa * ca[ch] as f64 + wb * cb[ch] as f64 + wc * cc[ch] as f64) * shade)
                            .round()
                            .clamp(0.0, 255.0) as u8
                    });
                }
            }
        }
    }
    Ok(img)
}
