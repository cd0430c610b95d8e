//! las-vk graph layer, built on `lasvk-engine`: the networks (declared once from the shared
//! modules in [`nn`]), the graph IR and memory planner ([`plan`]), weights and model files,
//! samplers, the generation pipeline, meshes and sketches.

pub mod architecture;
pub mod bundled;
pub mod checkpoint;
pub mod conditioning;
pub mod convert;
pub mod error;
pub mod mesh;
pub mod model_config;
pub mod model_file;
pub mod nn;
pub mod npy;
pub mod occupancy_unet;
pub mod ops;
pub mod pipeline;
pub mod plan;
pub mod render;
pub mod sampler;
pub mod schedule;
pub mod sdf_unet;
pub mod sketch;
pub mod vit;
pub mod vit_convert;
pub mod weights;

pub use error::{Error, Result};
