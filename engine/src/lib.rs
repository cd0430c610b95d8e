//! las-vk engine: the Vulkan compute runtime and its GLSL kernels. No model knowledge lives
//! here; `lasvk-graph` builds models out of the ops.
//!
//! - [`Context`]: instance (optionally with validation), device choice, queue, allocator.
//! - [`KernelId`]: every kernel variant compiled from `glsl/` by `build.rs`, with reflected
//!   layouts; [`kernels::slots`] names their bindings and spec constants.
//! - [`Recorder`] / [`CommandGraph`]: record dispatches once (barriers derived from declared
//!   accesses), replay many times, read per-dispatch GPU timestamps.
//! - [`ops`]: typed entry points per op; [`reference`]: CPU references.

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
pub mod reference;
pub mod render;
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

impl Context {
    /// Number of distinct pipelines created so far (for tests and reports).
    pub fn pipeline_count(&self) -> usize {
        self.shared.pipelines.len()
    }

    /// Host time spent creating pipelines so far (shader compilation), in ns.
    pub fn pipeline_create_ns(&self) -> u64 {
        self.shared.pipelines.create_ns()
    }
}
