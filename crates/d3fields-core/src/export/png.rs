//! PNG files of [`RgbImage8`]s and of a view's pictures (feature `png`).

use std::path::Path;

use crate::error::{Error, Result};
use crate::export::view_images::{RgbImage8, depth_image, descriptor_pca_image, label_image, rgb_image};
use crate::pca::Pca;
use crate::view::View;

/// Saves an 8-bit RGB image as PNG.
///
/// ```
/// use d3fields_core::export::{png::save_rgb, RgbImage8};
/// let path = std::env::temp_dir().join("d3fields_doctest_save_rgb.png");
/// save_rgb(&path, &RgbImage8::new(3, 2, [10, 20, 30])).unwrap();
/// assert!(path.exists());
/// ```
pub fn save_rgb(path: impl AsRef<Path>, img: &RgbImage8) -> Result<()> {
    let path = path.as_ref();
    let buf =
        image::RgbImage::from_raw(img.width as u32, img.height as u32, img.as_bytes()).ok_or_else(|| Error::Shape {
            location: String::new(),
            argument: "pixels",
            expected: format!("[{}, {}, 3]", img.height, img.width),
            actual: format!("{} pixels", img.pixels.len()),
        })?;
    buf.save(path).map_err(|e| Error::io(path.display(), e))
}

/// Upsamples an image by an integer factor (nearest), e.g. a 48 × 64
/// descriptor picture to the 480 × 640 image it tiles.
pub fn upsample(img: &RgbImage8, factor: usize) -> RgbImage8 {
    let f = factor.max(1);
    let (w, h) = (img.width * f, img.height * f);
    RgbImage8 {
        width: w,
        height: h,
        pixels: (0..w * h).map(|k| img.pixels[(k / w / f) * img.width + (k % w) / f]).collect(),
    }
}

/// Writes `<prefix>_rgb.png` (if the view has colour), `<prefix>_depth.png`,
/// `<prefix>_labels.png` and, given a PCA, `<prefix>_pca.png` (the
/// descriptor map upsampled to about the image size) into `dir`; returns the
/// paths written.
pub fn save_view_pngs(
    dir: impl AsRef<Path>,
    prefix: &str,
    view: &View,
    pca: Option<&Pca>,
) -> Result<Vec<std::path::PathBuf>> {
    let dir = dir.as_ref();
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir.display(), e))?;
    let mut written = Vec::new();
    let mut save = |name: &str, img: &RgbImage8| -> Result<()> {
        let p = dir.join(format!("{prefix}_{name}.png"));
        save_rgb(&p, img)?;
        written.push(p);
        Ok(())
    };
    if view.color().is_some() {
        save("rgb", &rgb_image(view)?)?;
    }
    save("depth", &depth_image(view))?;
    save("labels", &label_image(view))?;
    if let Some(pca) = pca {
        let small = descriptor_pca_image(view, pca)?;
        let factor = (view.camera().intrinsics().width / small.width.max(1)).max(1);
        save("pca", &upsample(&small, factor))?;
    }
    Ok(written)
}
