//! las-vk graph layer: models, memory plans, static command graphs and samplers, built on
//! `lasvk-engine`. At this stage it holds the sampler arithmetic (the noise schedules of the
//! official release); the U-Nets, the graph IR and the memory planner arrive with the
//! generation-pipeline work.

pub mod bundled;
pub mod checkpoint;
pub mod conditioning;
pub mod convert;
pub mod mesh;
pub mod model_config;
pub mod model_file;
pub mod npy;
pub mod occupancy_unet;
pub mod pipeline;
pub mod plan;
pub mod sampler;
pub mod schedule;
pub mod sdf_unet;
pub mod sketch;
pub mod vit;
pub mod vit_convert;
pub mod weights;
