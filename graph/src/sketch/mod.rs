//! The sketch path's inputs: the camera of each view (`view`), and the sketch image made into
//! the ViT's input exactly as the official preprocessing (`preprocess`, with Pillow's
//! resampler in `resample`).

pub mod condition;
pub mod edges;
mod error;
pub mod metrics;
pub mod preprocess;
pub mod resample;
pub mod view;

pub use error::SketchError;
