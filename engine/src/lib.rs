//! las-vk engine: the Vulkan compute runtime and its GLSL kernels. No model knowledge lives
//! here; `lasvk-graph` builds models out of the ops.
//!
//! - [`Context`]: instance (optionally with validation), device choice, queue, allocator; one
//!   file per concern: creation, info and teardown ([`context`]), allocation ([`memory`]),
//!   transfers ([`transfer`]), recording ([`record`]), a host's device ([`attach`]), the
//!   tuning table ([`tuning`]).
//! - [`KernelId`]: every kernel variant compiled from `glsl/` by `build.rs`, with reflected
//!   layouts; [`kernels::slots`] names their bindings and spec constants.
//! - [`Recorder`] / [`CommandGraph`]: record dispatches once (barriers derived from declared
//!   accesses), replay many times, read per-dispatch GPU timestamps.
//! - [`ops`]: typed entry points per generic op (the LAS-Diffusion units built from them live in
//!   `lasvk-graph`); their CPU references are test code, in the `lasvk-tests` crate.

pub mod attach;
pub mod command_graph;
pub mod config;
pub mod context;
pub mod device;
pub mod error;
pub mod files;
pub mod half;
pub mod instance;
pub mod kernels;
pub mod memory;
pub mod ops;
mod pipeline;
pub mod profile;
pub mod record;
pub mod sparse;
mod sync;
pub mod transfer;
pub mod tuning;
pub mod warmup;

pub use attach::{HostDevice, HostFeatures, QueueLock};
pub use command_graph::CommandGraph;
pub use config::{DeviceSelector, EngineConfig};
pub use context::{list_devices, Context, DeviceListing, RunObserver};
pub use device::{version_string, DeviceInfo, DeviceKind};
pub use error::{Error, Result};
pub use kernels::{KernelId, KernelInfo};
pub use memory::{Buffer, BufferView, Columns, DType, Location, Tensor};
pub use profile::DispatchTiming;
pub use record::{Dispatch, Pod, Recorder};
