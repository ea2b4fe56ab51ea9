//! Descriptors for views that come without them (recorded or real data):
//! the [`DescriptorProvider`] and [`LabelProvider`] callback types and a
//! colour-based stand-in.

use crate::error::{Error, Result};
use crate::view::DescriptorMap;

/// An RGB image handed to a [`DescriptorProvider`]: row-major `H × W × 3`,
/// values in \[0, 1\].
#[derive(Debug, Clone, Copy)]
pub struct ColorImage<'a> {
    /// Columns W.
    pub width: usize,
    /// Rows H.
    pub height: usize,
    /// `H × W × 3` values.
    pub rgb: &'a [f32],
}

/// Computes a view's descriptor map from its colour image (e.g. a DINOv2
/// wrapper; [`color_descriptor`] is the stand-in).
pub type DescriptorProvider<'a> = dyn Fn(ColorImage<'_>) -> Result<DescriptorMap> + 'a;

/// Computes camera `i`'s segmentation from its colour image: an `H × W`
/// label image (0 = background) and its number of instance channels.
pub type LabelProvider<'a> = dyn Fn(usize, ColorImage<'_>) -> Result<(Vec<u16>, usize)> + 'a;

/// Cell size, pixels, of [`color_descriptor`]'s grid (DINOv2's ViT-/14 patch
/// grid on 480 × 640 is 48 × 64 cells of 10 pixels at the resolution used).
pub const COLOR_DESCRIPTOR_CELL_PX: usize = 10;

/// A stand-in descriptor: the mean colour of each 10 × 10-pixel cell (3
/// channels, centred to \[−0.5, 0.5\]), on a grid of
/// `⌈H/10⌉ × ⌈W/10⌉` cells that tiles the image. It separates objects by
/// colour only; it is not a semantic descriptor.
///
/// ```
/// use d3fields_core::descriptor_provider::{color_descriptor, ColorImage};
/// let rgb = vec![1.0f32; 20 * 30 * 3];
/// let map = color_descriptor(ColorImage { width: 30, height: 20, rgb: &rgb }).unwrap();
/// assert_eq!((map.rows(), map.cols(), map.channels()), (2, 3, 3));
/// assert_eq!(map.get(1, 2, 0), 0.5);
/// ```
pub fn color_descriptor(image: ColorImage<'_>) -> Result<DescriptorMap> {
    let (w, h) = (image.width, image.height);
    if image.rgb.len() != w * h * 3 || w == 0 || h == 0 {
        return Err(Error::Shape {
            location: String::new(),
            argument: "rgb",
            expected: format!("[{h}, {w}, 3]"),
            actual: format!("{} elements", image.rgb.len()),
        });
    }
    let c = COLOR_DESCRIPTOR_CELL_PX;
    let (rows, cols) = (h.div_ceil(c), w.div_ceil(c));
    let mut data = vec![0.0f32; rows * cols * 3];
    let mut counts = vec![0u32; rows * cols];
    for v in 0..h {
        for u in 0..w {
            let cell = (v * rows / h) * cols + u * cols / w;
            counts[cell] += 1;
            for ch in 0..3 {
                data[cell * 3 + ch] += image.rgb[(v * w + u) * 3 + ch];
            }
        }
    }
    for (cell, &n) in counts.iter().enumerate() {
        for ch in 0..3 {
            data[cell * 3 + ch] = data[cell * 3 + ch] / n.max(1) as f32 - 0.5;
        }
    }
    DescriptorMap::new(rows, cols, 3, data)
}
