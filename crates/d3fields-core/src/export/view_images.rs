//! 8-bit RGB pictures of a view: its colour, its depth (colour-mapped), its
//! labels, and its descriptor map through a [`Pca`].

use crate::error::{Error, Result};
use crate::export::colormap::viridis;
use crate::pca::{Pca, to_u8};
use crate::synthetic::label_color;
use crate::view::{InstanceMasks, View};

/// A row-major `height × width` 8-bit RGB image.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage8 {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// `height × width` pixels.
    pub pixels: Vec<[u8; 3]>,
}

impl RgbImage8 {
    /// A `width × height` image filled with `fill`.
    ///
    /// ```
    /// use d3fields_core::export::RgbImage8;
    /// let img = RgbImage8::new(4, 2, [255, 0, 0]);
    /// assert_eq!(img.pixels.len(), 8);
    /// ```
    pub fn new(width: usize, height: usize, fill: [u8; 3]) -> Self {
        Self { width, height, pixels: vec![fill; width * height] }
    }

    /// The pixels as interleaved bytes (`R G B R G B …`).
    pub fn as_bytes(&self) -> Vec<u8> {
        self.pixels.iter().flatten().copied().collect()
    }
}

fn size(view: &View) -> (usize, usize) {
    let k = view.camera().intrinsics();
    (k.width, k.height)
}

/// The view's colour image (values in \[0, 1\] are mapped to 0–255), or an
/// error if it has none.
pub fn rgb_image(view: &View) -> Result<RgbImage8> {
    let rgb = view.color().ok_or(Error::Missing("colour"))?;
    let (w, h) = size(view);
    Ok(RgbImage8 { width: w, height: h, pixels: rgb.chunks_exact(3).map(|c| to_u8([c[0], c[1], c[2]])).collect() })
}

/// The depth image colour-mapped ([`viridis`]) between its smallest and
/// largest reading; pixels without a reading are black.
pub fn depth_image(view: &View) -> RgbImage8 {
    let (w, h) = size(view);
    let ok = |d: f32| d.is_finite() && d > 0.0;
    let (lo, hi) = view
        .depth_m()
        .iter()
        .filter(|d| ok(**d))
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &d| (a.min(d), b.max(d)));
    let span = if hi > lo { hi - lo } else { 1.0 };
    let pixels =
        view.depth_m().iter().map(|&d| if ok(d) { to_u8(viridis((d - lo) / span)) } else { [0, 0, 0] }).collect();
    RgbImage8 { width: w, height: h, pixels }
}

/// The label image ([`label_color`] per label); for probability masks, the
/// most probable instance of each cell, upsampled to the image by nearest cell.
pub fn label_image(view: &View) -> RgbImage8 {
    let (w, h) = size(view);
    let pixels = match view.masks() {
        InstanceMasks::Labels { labels, .. } => labels.iter().map(|&l| to_u8(label_color(l))).collect(),
        InstanceMasks::Probabilities { rows, cols, num_instances, data } => (0..h * w)
            .map(|k| {
                let (i, j) = ((k / w) * rows / h, (k % w) * cols / w);
                let p = &data[(i * cols + j) * num_instances..(i * cols + j + 1) * num_instances];
                let best = (0..*num_instances).fold(0, |b, m| if p[m] > p[b] { m } else { b });
                to_u8(label_color(best as u16))
            })
            .collect(),
    };
    RgbImage8 { width: w, height: h, pixels }
}

/// The descriptor map coloured by `pca`, one pixel per descriptor cell
/// (`rows × cols`). Channel counts must agree.
pub fn descriptor_pca_image(view: &View, pca: &Pca) -> Result<RgbImage8> {
    let d = view.descriptors();
    if d.channels() != pca.channels() {
        return Err(Error::InconsistentViews {
            view: 0,
            what: "descriptor channels (view vs PCA)",
            expected: pca.channels().to_string(),
            actual: d.channels().to_string(),
        });
    }
    let mut f = vec![0.0f32; d.channels()];
    let mut pixels = Vec::with_capacity(d.rows() * d.cols());
    for i in 0..d.rows() {
        for j in 0..d.cols() {
            for (c, v) in f.iter_mut().enumerate() {
                *v = d.get(i, j, c);
            }
            pixels.push(to_u8(pca.color(&f)));
        }
    }
    Ok(RgbImage8 { width: d.cols(), height: d.rows(), pixels })
}
