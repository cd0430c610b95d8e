//! What can be wrong with a sketch, its view or a sketch request, each case naming the image
//! (its file or the caller's label) or the value; `Display` gives the line the CLI prints.

use std::fmt;
use std::path::PathBuf;

use super::preprocess::{MAX_ASPECT, MAX_PIXELS, MAX_SIDE, SIZE};
use super::view::ViewError;

#[derive(Debug)]
pub enum SketchError {
    /// The image file (or stream) cannot be read.
    Read { name: String, error: std::io::Error },
    /// Not a PNG or JPEG the decoder can read.
    Unreadable { name: String, error: image::ImageError },
    /// No pixels (`size` when given as pixels).
    Empty { name: String, size: Option<(usize, usize)> },
    /// Beyond [`MAX_SIDE`] per side or [`MAX_PIXELS`] in all.
    TooLarge { name: String, width: usize, height: usize },
    /// The long side more than [`MAX_ASPECT`] times the short one.
    Aspect { name: String, width: usize, height: usize },
    /// A JPEG without its end-of-image marker.
    TruncatedJpeg { name: String },
    /// Pixels in memory: a row of `width` pixels does not fit in memory.
    Width { name: String, width: usize },
    /// Pixels in memory: rows closer than a row's bytes.
    Stride { name: String, stride: usize, pixel_bytes: usize, row: usize },
    /// Pixels in memory: fewer bytes than the layout covers.
    ShortPixels { name: String, bytes: usize, height: usize, stride: usize },
    /// A sketch given to a model without sketch conditioning.
    NotSketchModel,
    /// The ViT (`vit` its file) does not see 224 px as 16 x 16 patches.
    VitGrid { vit: PathBuf, tokens: usize },
    /// The ViT's width is not the one the sketch model reads.
    VitWidth { vit: PathBuf, width: usize, want: usize },
    /// A view that is not one.
    View(ViewError),
}

impl fmt::Display for SketchError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SketchError::Read { name, error } => write!(f, "{name}: {error}"),
            SketchError::Unreadable { name, error } => write!(f, "{name}: not a readable PNG or JPEG: {error}"),
            SketchError::Empty { name, size: None } => write!(f, "{name}: the image is empty"),
            SketchError::Empty { name, size: Some((w, h)) } => write!(f, "{name}: the image is empty ({w} x {h})"),
            SketchError::TooLarge { name, width, height } => write!(
                f,
                "{name}: {width} x {height} pixels is too large (at most {MAX_SIDE} per side and {MAX_PIXELS} pixels)"
            ),
            SketchError::Aspect { name, width, height } => write!(
                f,
                "{name}: {width} x {height} pixels: the long side may be at most {MAX_ASPECT} times the short side"
            ),
            SketchError::TruncatedJpeg { name } => {
                write!(f, "{name}: truncated JPEG (no end-of-image marker after the image data)")
            }
            SketchError::Width { name, width } => write!(f, "{name}: width {width} is too large"),
            SketchError::Stride { name, stride, pixel_bytes, row } => {
                write!(f, "{name}: stride {stride} is below width x {pixel_bytes} bytes = {row}")
            }
            SketchError::ShortPixels { name, bytes, height, stride } => {
                write!(f, "{name}: {bytes} bytes of pixels for {height} rows of stride {stride}")
            }
            SketchError::NotSketchModel => {
                f.write_str("this occupancy model is not sketch-conditioned: a sketch needs a sketch model")
            }
            SketchError::VitGrid { vit, tokens } => write!(
                f,
                "{}: the ViT must see {SIZE} px as 16 x 16 patches; this one has {tokens} tokens",
                vit.display()
            ),
            SketchError::VitWidth { vit, width, want } => {
                write!(f, "{}: the ViT is {width} wide, the sketch model reads {want}-wide features", vit.display())
            }
            SketchError::View(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for SketchError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            SketchError::Read { error, .. } => Some(error),
            SketchError::Unreadable { error, .. } => Some(error),
            SketchError::View(e) => Some(e),
            _ => None,
        }
    }
}

impl From<ViewError> for SketchError {
    fn from(e: ViewError) -> Self {
        SketchError::View(e)
    }
}

impl From<SketchError> for crate::Error {
    fn from(e: SketchError) -> Self {
        crate::Error::Sketch(e)
    }
}

impl From<ViewError> for crate::Error {
    fn from(e: ViewError) -> Self {
        crate::Error::Sketch(SketchError::View(e))
    }
}
