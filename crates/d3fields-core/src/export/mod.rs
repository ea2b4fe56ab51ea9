//! Pictures of views and meshes: 8-bit RGB images (no file format) and, with
//! the `png` feature, PNG files.

pub mod colormap;
#[cfg(feature = "png")]
pub mod png;
pub mod render;
pub mod view_images;

pub use render::{RenderParams, render_mesh};
pub use view_images::{RgbImage8, depth_image, descriptor_pca_image, label_image, rgb_image};
