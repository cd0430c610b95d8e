//! The logical device and everything shared by buffers, pipelines and command graphs:
//! creating a [`Context`] (its own device; a host's is in `attach.rs`), its device info and
//! diagnostics, and its teardown. The other concerns of `Context` have a file each:
//! allocation in `memory.rs`, transfers in `transfer.rs`, recording in `record.rs`, the
//! tuning table in `tuning.rs`.

use std::sync::{Arc, Mutex, MutexGuard};

use ash::vk;
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};
use gpu_allocator::{AllocationSizes, AllocatorDebugSettings};

use crate::config::EngineConfig;
use crate::device::{self, DeviceInfo};
use crate::error::{Error, Result, VkContext};
use crate::instance::Instance;
use crate::pipeline::PipelineCache;

/// Device state shared (through `Arc`) by every object created from a [`Context`]. It is
/// destroyed only after the last buffer, pipeline user and command graph is gone.
pub struct DeviceShared {
    pub(crate) tuning: crate::tuning::Tuning,
    pub(crate) device: ash::Device,
    /// For attaching to host devices and feature queries (C ABI).
    #[allow(dead_code)]
    pub(crate) physical: vk::PhysicalDevice,
    pub(crate) queue: Mutex<vk::Queue>,
    /// The host's lock around every use of `queue` (attached contexts only).
    queue_lock: Option<Arc<dyn crate::attach::QueueLock>>,
    pub(crate) queue_family: u32,
    pub(crate) info: DeviceInfo,
    allocator: Mutex<Option<Allocator>>,
    /// Bytes of live device allocations, and the most seen since the last reset.
    pub(crate) live_bytes: std::sync::atomic::AtomicU64,
    pub(crate) peak_bytes: std::sync::atomic::AtomicU64,
    pub(crate) pipelines: PipelineCache,
    /// Called after every command-graph run (profiling).
    pub(crate) run_observer: Mutex<Option<RunObserver>>,
    /// False when attached to a host's device: las-vk destroys only what it created.
    owns_device: bool,
    /// Declared last: dropped after the device.
    pub(crate) instance: Instance,
}

impl DeviceShared {
    pub(crate) fn note_alloc(&self, bytes: u64) {
        use std::sync::atomic::Ordering::SeqCst;
        let live = self.live_bytes.fetch_add(bytes, SeqCst) + bytes;
        self.peak_bytes.fetch_max(live, SeqCst);
    }

    pub(crate) fn note_free(&self, bytes: u64) {
        self.live_bytes.fetch_sub(bytes, std::sync::atomic::Ordering::SeqCst);
    }

    /// The queue, held for one submit or wait: las-vk's own mutex, then the host's lock.
    pub(crate) fn lock_queue(&self) -> QueueGuard<'_> {
        let queue = self.queue.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(l) = &self.queue_lock {
            l.lock();
        }
        QueueGuard { queue, host: self.queue_lock.as_deref() }
    }

    pub(crate) fn allocator(&self) -> AllocatorGuard<'_> {
        AllocatorGuard(self.allocator.lock().unwrap_or_else(|p| p.into_inner()))
    }
}

/// Sees every finished command-graph run with its host wall time (submit to fence) in ns.
pub type RunObserver = Arc<dyn Fn(&crate::record::CommandGraph, f64) + Send + Sync>;

/// Locked access to the allocator.
/// The queue while las-vk submits or waits on it; unlocks the host's lock when dropped.
pub(crate) struct QueueGuard<'a> {
    queue: MutexGuard<'a, vk::Queue>,
    host: Option<&'a dyn crate::attach::QueueLock>,
}

impl std::ops::Deref for QueueGuard<'_> {
    type Target = vk::Queue;
    fn deref(&self) -> &vk::Queue {
        &self.queue
    }
}

impl Drop for QueueGuard<'_> {
    fn drop(&mut self) {
        if let Some(l) = self.host {
            l.unlock();
        }
    }
}

pub(crate) struct AllocatorGuard<'a>(MutexGuard<'a, Option<Allocator>>);

impl std::ops::Deref for AllocatorGuard<'_> {
    type Target = Allocator;
    fn deref(&self) -> &Allocator {
        self.0.as_ref().expect("allocator lives until DeviceShared drops")
    }
}
impl std::ops::DerefMut for AllocatorGuard<'_> {
    fn deref_mut(&mut self) -> &mut Allocator {
        self.0.as_mut().expect("allocator lives until DeviceShared drops")
    }
}

impl Drop for DeviceShared {
    fn drop(&mut self) {
        // SAFETY: last owner: every buffer, pipeline user and command graph is gone, and the
        // device is idle after the wait, so nothing the GPU uses is destroyed.
        // A host's device may be busy with the host's own work: wait for our queue only.
        unsafe {
            if self.owns_device {
                let _ = self.device.device_wait_idle();
            } else {
                let _ = self.device.queue_wait_idle(*self.lock_queue());
            }
            self.pipelines.destroy(&self.device);
            self.allocator.lock().unwrap_or_else(|p| p.into_inner()).take();
            if self.owns_device {
                self.device.destroy_device(None);
            }
        }
    }
}

/// What a context is built from (its own device, or a host's in `Context::attach`).
pub(crate) struct DeviceParts {
    pub(crate) instance: Instance,
    pub(crate) physical: vk::PhysicalDevice,
    pub(crate) device: ash::Device,
    pub(crate) queue: vk::Queue,
    pub(crate) queue_family: u32,
    pub(crate) info: DeviceInfo,
    pub(crate) owns_device: bool,
    pub(crate) queue_lock: Option<Arc<dyn crate::attach::QueueLock>>,
}

/// Entry point of the engine: one logical device with one compute queue.
#[derive(Clone)]
pub struct Context {
    pub(crate) shared: Arc<DeviceShared>,
}

/// The devices Vulkan reports and which one las-vk would choose (for `las-vk devices`).
pub struct DeviceListing {
    pub devices: Vec<DeviceInfo>,
    /// Position in `devices` of the one `Context::new` would pick, or why none.
    pub chosen: Result<usize>,
}

/// Lists the physical devices without creating a logical device.
pub fn list_devices(config: &EngineConfig) -> Result<DeviceListing> {
    let instance = Instance::new(config.validation)?;
    let devices: Vec<DeviceInfo> = device::enumerate(&instance)?.into_iter().map(|(_, i)| i).collect();
    let chosen = device::choose(&devices, config.device.as_ref());
    Ok(DeviceListing { devices, chosen })
}

impl Context {
    /// Creates the instance and device chosen by `config`.
    pub fn new(config: &EngineConfig) -> Result<Context> {
        let instance = Instance::new(config.validation)?;
        let devices = device::enumerate(&instance)?;
        let infos: Vec<DeviceInfo> = devices.iter().map(|(_, i)| i.clone()).collect();
        let chosen = device::choose(&infos, config.device.as_ref())?;
        let (physical, info) = devices.into_iter().nth(chosen).expect("chosen index is valid");
        let queue_family = info.compute_queue_family.expect("usable device has a compute queue");

        // SAFETY: `physical` belongs to `instance`.
        let device = unsafe { device::create_device(&instance, physical, &info, queue_family) }?;
        // SAFETY: family and index were requested above.
        let queue = unsafe { device.get_device_queue(queue_family, 0) };

        let parts =
            DeviceParts { instance, physical, device, queue, queue_family, info, owns_device: true, queue_lock: None };
        Context::assemble(parts, config.pipeline_cache.clone(), &config.tuning)
    }

    /// Creates the allocator and pipeline cache on a device; on failure destroys the device
    /// if it is ours.
    pub(crate) fn assemble(
        parts: DeviceParts,
        pipeline_cache: Option<std::path::PathBuf>,
        tuning: &crate::tuning::TuningConfig,
    ) -> Result<Context> {
        let DeviceParts { instance, physical, device, queue, queue_family, info, owns_device, queue_lock } = parts;
        let discard = |device: &ash::Device| {
            if owns_device {
                // SAFETY: nothing las-vk created is left on the device.
                unsafe { device.destroy_device(None) };
            }
        };
        let allocator = Allocator::new(&AllocatorCreateDesc {
            instance: instance.raw.clone(),
            device: device.clone(),
            physical_device: physical,
            debug_settings: {
                let mut d = AllocatorDebugSettings::default();
                d.log_leaks_on_shutdown = false;
                d
            },
            buffer_device_address: false,
            allocation_sizes: AllocationSizes::default(),
        });
        let allocator = match allocator {
            Ok(a) => a,
            Err(e) => {
                discard(&device);
                return Err(Error::Alloc(e.to_string()));
            }
        };
        let warmup = crate::warmup::Warmup::new(&info, owns_device);
        let pipelines = match PipelineCache::new(&device, pipeline_cache, warmup) {
            Ok(p) => p,
            Err(e) => {
                drop(allocator);
                discard(&device);
                return Err(e);
            }
        };
        let tuning = crate::tuning::Tuning::open(tuning, &info);
        let shared = DeviceShared {
            tuning,
            device,
            physical,
            queue: Mutex::new(queue),
            queue_lock,
            queue_family,
            info,
            allocator: Mutex::new(Some(allocator)),
            live_bytes: Default::default(),
            peak_bytes: Default::default(),
            pipelines,
            run_observer: Mutex::new(None),
            owns_device,
            instance,
        };
        Ok(Context { shared: Arc::new(shared) })
    }

    /// Installs (or with None removes) the observer called after every command-graph run,
    /// e.g. to collect per-dispatch timestamps (`CommandGraph::timings`).
    pub fn set_run_observer(&self, observer: Option<RunObserver>) {
        *self.shared.run_observer.lock().unwrap_or_else(|p| p.into_inner()) = observer;
    }

    /// The chosen device.
    pub fn info(&self) -> &DeviceInfo {
        &self.shared.info
    }

    /// Validation messages reported since the last call (empty without validation).
    pub fn take_validation_messages(&self) -> Vec<String> {
        self.shared.instance.take_messages()
    }

    /// Whether the validation layer is on.
    pub fn validation(&self) -> bool {
        self.shared.instance.validation()
    }

    /// Number of distinct pipelines created so far (for tests and reports).
    pub fn pipeline_count(&self) -> usize {
        self.shared.pipelines.len()
    }

    /// Host time spent creating pipelines so far (shader compilation), in ns.
    pub fn pipeline_create_ns(&self) -> u64 {
        self.shared.pipelines.create_ns()
    }

    /// Ends the context: waits for the device and fails if any
    /// validation message is pending or any buffer or command graph is still alive (their
    /// memory is then only freed when they drop). The pipeline cache is saved when the
    /// device is destroyed, i.e. when the last holder drops.
    pub fn shutdown(self) -> Result<()> {
        // SAFETY: plain wait on a valid device.
        unsafe { self.shared.device.device_wait_idle() }.call("vkDeviceWaitIdle")?;
        let messages = self.take_validation_messages();
        if !messages.is_empty() {
            return Err(Error::Validation(messages));
        }
        let (_, live) = self.memory_report();
        let holders = Arc::strong_count(&self.shared) - 1;
        if !live.is_empty() || holders > 0 {
            let mut what = live;
            if what.is_empty() {
                what.push(format!("{holders} object(s) holding the device"));
            }
            return Err(Error::Leak(what));
        }
        Ok(())
    }
}

impl Context {
    /// The raw `ash` device, for interop (the C ABI) and tests that provoke the validation
    /// layer directly.
    ///
    /// # Safety
    /// The caller must not destroy the device or objects owned by the engine, and must
    /// destroy what it creates before the context's last owner drops.
    pub unsafe fn raw_device(&self) -> &ash::Device {
        &self.shared.device
    }
}
