//! The LAS-Diffusion-specific GPU units, recorded through the engine's public API (its
//! kernels, [`lasvk_engine::Dispatch`], [`lasvk_engine::Recorder`]): the DDPM step, its noise
//! and the occupancy -> SDF handoff ([`sampler`]), the official self-attention block
//! ([`self_attention`]) and the sketch model's view mask ([`view_mask`]). The engine keeps the
//! generic ops.

pub mod sampler;
pub mod self_attention;
pub mod view_mask;

/// An engine `Error::Invalid` with a formatted message (the ops report bad arguments as the
/// engine's own ops do).
macro_rules! invalid {
    ($($arg:tt)*) => { lasvk_engine::Error::Invalid(format!($($arg)*)) };
}
pub(crate) use invalid;
