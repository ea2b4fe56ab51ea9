//! PNG output of renderings: RGB, colour-mapped depth and labels.

use std::path::Path;

use image::{ImageBuffer, Rgb};

use crate::error::{Result, SimError};
use crate::render::Rendering;

fn save(buffer: ImageBuffer<Rgb<u8>, Vec<u8>>, path: &Path) -> Result<()> {
    buffer.save(path).map_err(|e| SimError::Image(format!("{}: {e}", path.display())))
}

fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// A perceptual-ish colour map (a piecewise-linear "turbo"-like ramp) for
/// `s ∈ [0, 1]`.
pub fn colormap(s: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 6] = [
        [0.19, 0.07, 0.23],
        [0.27, 0.47, 0.93],
        [0.11, 0.85, 0.72],
        [0.64, 0.99, 0.24],
        [0.98, 0.62, 0.16],
        [0.48, 0.02, 0.01],
    ];
    let x = s.clamp(0.0, 1.0) * (STOPS.len() - 1) as f32;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f32;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    [to_u8(a[0] + f * (b[0] - a[0])), to_u8(a[1] + f * (b[1] - a[1])), to_u8(a[2] + f * (b[2] - a[2]))]
}

/// A distinct colour per label (black for 0).
pub fn label_color(label: u16) -> [u8; 3] {
    if label == 0 {
        return [0, 0, 0];
    }
    let h = (label as f32 * 0.618_034).fract();
    colormap(0.1 + 0.8 * h)
}

impl Rendering {
    /// Writes the RGB image as a PNG.
    pub fn save_rgb_png(&self, path: &Path) -> Result<()> {
        let buffer = ImageBuffer::from_fn(self.width as u32, self.height as u32, |x, y| {
            let k = 3 * (y as usize * self.width + x as usize);
            Rgb([to_u8(self.rgb[k]), to_u8(self.rgb[k + 1]), to_u8(self.rgb[k + 2])])
        });
        save(buffer, path)
    }

    /// Writes the depth colour-mapped over `[near_m, far_m]` (no reading =
    /// black) as a PNG.
    pub fn save_depth_png(&self, path: &Path, near_m: f32, far_m: f32) -> Result<()> {
        let span = (far_m - near_m).max(1e-6);
        let buffer = ImageBuffer::from_fn(self.width as u32, self.height as u32, |x, y| {
            let d = self.depth_m[y as usize * self.width + x as usize];
            if d > 0.0 && d.is_finite() { Rgb(colormap((d - near_m) / span)) } else { Rgb([0, 0, 0]) }
        });
        save(buffer, path)
    }

    /// Writes the label image with a distinct colour per label as a PNG.
    pub fn save_labels_png(&self, path: &Path) -> Result<()> {
        let buffer = ImageBuffer::from_fn(self.width as u32, self.height as u32, |x, y| {
            Rgb(label_color(self.labels[y as usize * self.width + x as usize]))
        });
        save(buffer, path)
    }
}
