//! A sketch condition from Python: a file, or pixels the Python half took from a numpy array
//! or a PIL image; the camera from a view name, an index, "none" or "AZIMUTH,ELEVATION".

use std::path::PathBuf;

use lasvk_graph::ops::view_mask::MIN_KERNEL_SIZE;
use lasvk_graph::sketch::preprocess::{from_pixels, PixelFormat, SketchImage};
use lasvk_graph::sketch::view::SketchView;
use pyo3::prelude::*;

use crate::errors::invalid;

/// A sketch, decoded before the GPU work starts (files are read by the ViT step).
pub enum Sketch {
    File(PathBuf),
    Image(SketchImage),
}

/// `pixels`: (bytes, width, height, channels 1, 3 or 4), rows packed.
pub fn sketch(path: Option<PathBuf>, pixels: Option<(Vec<u8>, usize, usize, usize)>) -> PyResult<Option<Sketch>> {
    match (path, pixels) {
        (None, None) => Ok(None),
        (Some(p), None) => {
            if !p.is_file() {
                return Err(invalid(format!("sketch {}: no such file", p.display())));
            }
            Ok(Some(Sketch::File(p)))
        }
        (Some(_), Some(_)) => Err(invalid("give a sketch file or sketch pixels, not both")),
        (None, Some((bytes, width, height, channels))) => {
            let format = match channels {
                1 => PixelFormat::Gray8,
                3 => PixelFormat::Rgb8,
                4 => PixelFormat::Rgba8,
                c => return Err(invalid(format!("sketch: {c} channels; give 1 (gray), 3 (RGB) or 4 (RGBA)"))),
            };
            let stride = width.saturating_mul(channels);
            from_pixels(&bytes, width, height, stride, format, "sketch")
                .map(|i| Some(Sketch::Image(i)))
                .map_err(|e| invalid(e.to_string()))
        }
    }
}

/// The sketch's camera; `kernel_size` is checked where a camera masks the attention.
pub fn view(text: Option<&str>, kernel_size: f32) -> PyResult<SketchView> {
    let text = text.ok_or_else(|| {
        invalid(
            "give the sketch's view (left, side-left, front, side-right, right, 0-4, none, or (azimuth, elevation))",
        )
    })?;
    let view: SketchView = text.parse().map_err(|e: lasvk_graph::sketch::view::ViewError| invalid(e.to_string()))?;
    if view != SketchView::None && !(kernel_size.is_finite() && kernel_size > MIN_KERNEL_SIZE) {
        return Err(invalid(format!(
            "kernel_size {kernel_size}: must be a number above {MIN_KERNEL_SIZE} (at or below it a voxel can see no patch)"
        )));
    }
    Ok(view)
}
