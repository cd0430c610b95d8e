//! Running on a host's Vulkan device (render engines, DCC tools): the host passes its
//! instance, physical device, device and a queue; las-vk checks what it needs, creates its own
//! allocator, pipelines and command buffers on that device, and destroys only those.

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
}

impl Context {
    /// A context on the host's device. Optional features (16-bit and 8-bit storage and
    /// arithmetic) are treated as disabled, since las-vk cannot see which features the host
    /// enabled; what las-vk requires (Vulkan 1.1, a compute queue, compute subgroup
    /// shuffles) is checked, and every missing piece is named in the error.
    ///
    /// # Safety
    /// Every handle must be valid and belong together; the host must not destroy them before
    /// the context (and everything made from it) is gone, and must not use `queue` on another
    /// thread while las-vk runs work on it (Vulkan requires external queue synchronisation).
    pub unsafe fn attach(host: &HostDevice, pipeline_cache: Option<std::path::PathBuf>) -> Result<Context> {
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
        if !missing.is_empty() {
            return Err(Error::Unsupported(format!("{} lacks what las-vk needs: {}", info.name, missing.join(", "))));
        }
        info.compute_queue_family = Some(host.queue_family_index);
        info.timestamp_valid_bits = family.map_or(0, |f| f.timestamp_valid_bits);
        info.storage_f16 = false;
        info.shader_f16 = false;
        info.shader_int8 = false;
        info.storage_int8 = false;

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
        };
        Context::assemble(parts, pipeline_cache, &crate::tuning::TuningConfig::default())
    }
}
