//! Running on a host's Vulkan device (render engines, DCC tools): the host passes its
//! instance, physical device, device and a queue; las-vk checks what it needs, creates its own
//! allocator, pipelines and command buffers on that device, and destroys only those.

use std::sync::Arc;

use ash::vk;

use crate::context::{Context, DeviceParts};
use crate::error::{Error, Result};
use crate::instance::Instance;

/// The host's Vulkan objects, borrowed for the context's lifetime.
#[derive(Clone, Copy, Debug)]
pub struct HostDevice {
    pub get_instance_proc_addr: vk::PFN_vkGetInstanceProcAddr,
    pub instance: vk::Instance,
    /// The apiVersion the host created its instance with (0: Vulkan 1.1 is assumed).
    pub instance_api_version: u32,
    pub physical_device: vk::PhysicalDevice,
    pub device: vk::Device,
    /// A queue family with compute support, and one of its queues that the device was created with.
    pub queue_family_index: u32,
    pub queue: vk::Queue,
    /// The optional features and extensions the host enabled on `device`.
    pub features: HostFeatures,
}

/// What the host enabled on its device; las-vk uses an optional feature only when it is
/// declared here (and the device supports it). All false: nothing optional is used.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct HostFeatures {
    /// `shaderFloat16` (Vulkan 1.2 / VK_KHR_shader_float16_int8).
    pub shader_float16: bool,
    /// `storageBuffer16BitAccess` (Vulkan 1.1 / VK_KHR_16bit_storage).
    pub storage_buffer_16bit_access: bool,
    /// R16_SFLOAT and R16G16B16A16_SFLOAT uniform texel buffers may be used (f16 weights,
    /// `Precision::F16`). Format support needs no enabling; the host says it allows it.
    pub uniform_texel_buffer_f16: bool,
    /// Subgroup arithmetic (reductions) in compute shaders may be used.
    pub subgroup_arithmetic: bool,
    /// `shaderInt8`.
    pub shader_int8: bool,
    /// `storageBuffer8BitAccess`.
    pub storage_buffer_8bit_access: bool,
}

/// Host-provided exclusion around every use of the host's queue (`vkQueueSubmit`,
/// `vkQueueWaitIdle`), so that the host may share that queue with las-vk. `lock` and
/// `unlock` are always called in pairs, on the same thread, with nothing else of las-vk's
/// queue use in between.
pub trait QueueLock: Send + Sync {
    fn lock(&self);
    fn unlock(&self);
}

impl Context {
    /// A context on the host's device, without a queue lock (see `attach_with`).
    ///
    /// # Safety
    /// As `attach_with`; the host must not use `queue` on another thread while las-vk runs
    /// work on it (Vulkan requires external queue synchronisation).
    pub unsafe fn attach(host: &HostDevice, pipeline_cache: Option<std::path::PathBuf>) -> Result<Context> {
        // SAFETY: forwarded contract.
        unsafe { Self::attach_with(host, pipeline_cache, None) }
    }

    /// A context on the host's device. Optional features (16-bit and 8-bit storage and
    /// arithmetic, f16 texel buffers, subgroup arithmetic) are used only where `host.features`
    /// declares them; a declared feature the device lacks is an error. What las-vk requires
    /// (Vulkan 1.1, a compute queue, compute subgroup shuffles) is checked, and every missing
    /// piece is named in the error. With `queue_lock`, every submit and queue wait las-vk
    /// makes on `host.queue` is bracketed by `lock` / `unlock`.
    ///
    /// # Safety
    /// Every handle must be valid and belong together, and the declared features must be
    /// enabled on `device`; the host must not destroy them (nor make `queue_lock` invalid)
    /// before the context (and everything made from it) is gone. Without `queue_lock`, the
    /// host must not use `queue` on another thread while las-vk runs work on it.
    pub unsafe fn attach_with(
        host: &HostDevice,
        pipeline_cache: Option<std::path::PathBuf>,
        queue_lock: Option<Arc<dyn QueueLock>>,
    ) -> Result<Context> {
        let null = [
            (host.physical_device == vk::PhysicalDevice::null(), "VkPhysicalDevice"),
            (host.device == vk::Device::null(), "VkDevice"),
            (host.queue == vk::Queue::null(), "VkQueue"),
        ];
        if let Some((_, what)) = null.iter().find(|(is_null, _)| *is_null) {
            return Err(Error::Invalid(format!("the host's {what} is null")));
        }
        let api = if host.instance_api_version == 0 { vk::API_VERSION_1_1 } else { host.instance_api_version };
        // SAFETY: the caller guarantees the instance and its loader function.
        let instance = unsafe { Instance::attach(host.get_instance_proc_addr, host.instance, api) }?;
        // SAFETY: valid instance (caller).
        let physicals = unsafe { instance.raw.enumerate_physical_devices() }
            .map_err(|result| Error::Vulkan { call: "vkEnumeratePhysicalDevices", result })?;
        let index = physicals
            .iter()
            .position(|&p| p == host.physical_device)
            .ok_or_else(|| Error::Invalid("the host's VkPhysicalDevice does not belong to its VkInstance".into()))?;
        // SAFETY: `physical_device` was just found among the instance's devices.
        let mut info = unsafe { crate::device::query(&instance, index, host.physical_device) };
        // SAFETY: as above.
        let families = unsafe { instance.raw.get_physical_device_queue_family_properties(host.physical_device) };
        let family = families.get(host.queue_family_index as usize);

        let mut missing = Vec::new();
        if info.api_version < vk::API_VERSION_1_1 {
            missing.push(format!("Vulkan 1.1 (the device has {})", crate::device::version_string(info.api_version)));
        }
        match family {
            None => {
                missing.push(format!("queue family {} (the device has {})", host.queue_family_index, families.len()))
            }
            Some(f) if !f.queue_flags.contains(vk::QueueFlags::COMPUTE) => {
                missing.push(format!("compute support in queue family {}", host.queue_family_index))
            }
            Some(_) => {}
        }
        if !info.subgroup_shuffle {
            missing.push("subgroup shuffles in compute shaders".into());
        }
        let f = host.features;
        let declared = [
            (f.shader_float16, info.shader_f16, "shaderFloat16"),
            (f.storage_buffer_16bit_access, info.storage_f16, "storageBuffer16BitAccess"),
            (f.uniform_texel_buffer_f16, info.texel_f16, "R16_SFLOAT / R16G16B16A16_SFLOAT uniform texel buffers"),
            (f.subgroup_arithmetic, info.subgroup_arithmetic, "subgroup arithmetic in compute shaders"),
            (f.shader_int8, info.shader_int8, "shaderInt8"),
            (f.storage_buffer_8bit_access, info.storage_int8, "storageBuffer8BitAccess"),
        ];
        for (_, _, what) in declared.iter().filter(|(wanted, has, _)| *wanted && !*has) {
            missing.push(format!("{what} (declared enabled by the host)"));
        }
        if !missing.is_empty() {
            return Err(Error::Unsupported(format!("{} lacks what las-vk needs: {}", info.name, missing.join(", "))));
        }
        info.compute_queue_family = Some(host.queue_family_index);
        info.timestamp_valid_bits = family.map_or(0, |f| f.timestamp_valid_bits);
        info.shader_f16 = f.shader_float16;
        info.storage_f16 = f.storage_buffer_16bit_access;
        info.texel_f16 = f.uniform_texel_buffer_f16;
        info.subgroup_arithmetic = f.subgroup_arithmetic;
        info.shader_int8 = f.shader_int8;
        info.storage_int8 = f.storage_buffer_8bit_access;
        // The host's device enables what the host chose; las-vk does not ask for
        // VK_KHR_cooperative_matrix there.
        info.cooperative_matrix = false;

        // SAFETY: the caller guarantees `device` was created from `physical_device`.
        let device = unsafe { ash::Device::load(instance.raw.fp_v1_0(), host.device) };
        let parts = DeviceParts {
            instance,
            physical: host.physical_device,
            device,
            queue: host.queue,
            queue_family: host.queue_family_index,
            info,
            owns_device: false,
            queue_lock,
        };
        Context::assemble(parts, pipeline_cache, &crate::tuning::TuningConfig::default())
    }
}
