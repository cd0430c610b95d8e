//! Physical devices: what each one offers, and which one las-vk picks.

use ash::vk;

use crate::config::DeviceSelector;
use crate::error::{Error, Result, VkContext};
use crate::instance::Instance;

/// Device type, in las-vk's order of preference.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum DeviceKind {
    Discrete,
    Integrated,
    Virtual,
    Cpu,
    Other,
}

impl DeviceKind {
    fn from_vk(t: vk::PhysicalDeviceType) -> Self {
        match t {
            vk::PhysicalDeviceType::DISCRETE_GPU => DeviceKind::Discrete,
            vk::PhysicalDeviceType::INTEGRATED_GPU => DeviceKind::Integrated,
            vk::PhysicalDeviceType::VIRTUAL_GPU => DeviceKind::Virtual,
            vk::PhysicalDeviceType::CPU => DeviceKind::Cpu,
            _ => DeviceKind::Other,
        }
    }

    /// Lower-case name as printed by `las-vk devices`.
    pub fn name(self) -> &'static str {
        match self {
            DeviceKind::Discrete => "discrete GPU",
            DeviceKind::Integrated => "integrated GPU",
            DeviceKind::Virtual => "virtual GPU",
            DeviceKind::Cpu => "CPU",
            DeviceKind::Other => "other",
        }
    }
}

/// One memory heap.
#[derive(Clone, Debug)]
pub struct MemoryHeap {
    pub size: u64,
    pub device_local: bool,
}

/// What a physical device offers, as far as las-vk cares.
#[derive(Clone, Debug)]
pub struct DeviceInfo {
    pub index: usize,
    pub name: String,
    pub kind: DeviceKind,
    pub api_version: u32,
    pub driver_version: u32,
    /// `VkPhysicalDeviceIDProperties::deviceUUID`: keys the tuning file.
    pub device_uuid: [u8; 16],
    pub driver_name: String,
    pub driver_info: String,
    pub vendor_id: u32,
    pub device_id: u32,
    pub subgroup_size: u32,
    /// Subgroup arithmetic (reductions) in compute shaders.
    pub subgroup_arithmetic: bool,
    /// Subgroup shuffles in compute shaders.
    pub subgroup_shuffle: bool,
    /// `shaderFloat16`: f16 arithmetic.
    pub shader_f16: bool,
    /// `storageBuffer16BitAccess`: f16 values in storage buffers.
    pub storage_f16: bool,
    /// R16_SFLOAT and R16G16B16A16_SFLOAT uniform texel buffers: kernels that read weights
    /// through texel fetches can take them stored as f16 (`Precision::F16Weights`).
    pub texel_f16: bool,
    /// VK_KHR_cooperative_matrix with a subgroup-scope 16x16x16 f16 x f16 + f32 -> f32
    /// configuration, and the features its kernels need (`cooperativeMatrix`, `shaderFloat16`,
    /// `vulkanMemoryModel`; Vulkan 1.2): enabled on the device, and the cooperative-matrix conv
    /// variant becomes a tuning candidate.
    pub cooperative_matrix: bool,
    /// `shaderInt8`.
    pub shader_int8: bool,
    /// `storageBuffer8BitAccess`.
    pub storage_int8: bool,
    pub max_shared_memory: u32,
    pub max_workgroup_invocations: u32,
    pub max_workgroup_size: [u32; 3],
    pub max_workgroup_count: [u32; 3],
    pub max_storage_buffer_range: u32,
    pub min_storage_buffer_offset_alignment: u64,
    pub min_texel_buffer_offset_alignment: u64,
    pub max_texel_buffer_elements: u32,
    pub max_push_constants_size: u32,
    /// Nanoseconds per timestamp tick.
    pub timestamp_period: f32,
    pub heaps: Vec<MemoryHeap>,
    /// Index of the compute queue family las-vk would use, if any.
    pub compute_queue_family: Option<u32>,
    /// Valid timestamp bits on that family (0: no timestamps).
    pub timestamp_valid_bits: u32,
}

/// `major.minor.patch` of a Vulkan version number.
pub fn version_string(v: u32) -> String {
    format!("{}.{}.{}", vk::api_version_major(v), vk::api_version_minor(v), vk::api_version_patch(v))
}

impl DeviceInfo {
    /// Why the device cannot run las-vk, if it cannot.
    pub fn unusable_reason(&self) -> Option<String> {
        if self.api_version < vk::API_VERSION_1_1 {
            return Some(format!("Vulkan {} (needs 1.1)", version_string(self.api_version)));
        }
        if self.compute_queue_family.is_none() {
            return Some("no compute queue".into());
        }
        None
    }

    /// Whether the shuffle-based kernels (conv3d_row4 / igemm, gemm_subgroup, attention,
    /// linear_subgroup) can run: subgroup shuffles, in subgroups of at most 64 lanes.
    pub fn has_shuffle_kernels(&self) -> bool {
        self.subgroup_shuffle && self.subgroup_size <= 64
    }

    /// Short description used in error messages and listings.
    pub fn summary(&self) -> String {
        format!("[{}] {} ({})", self.index, self.name, self.kind.name())
    }

    /// Total size of the device-local heaps.
    pub fn device_local_bytes(&self) -> u64 {
        self.heaps.iter().filter(|h| h.device_local).map(|h| h.size).sum()
    }
}

fn c_chars(chars: &[std::ffi::c_char]) -> String {
    let bytes: Vec<u8> = chars.iter().take_while(|&&c| c != 0).map(|&c| c as u8).collect();
    String::from_utf8_lossy(&bytes).into_owned()
}

/// Lists every physical device with its properties.
pub fn enumerate(instance: &Instance) -> Result<Vec<(vk::PhysicalDevice, DeviceInfo)>> {
    let inst = &instance.raw;
    // SAFETY: valid instance.
    let devices = unsafe { inst.enumerate_physical_devices() }.call("vkEnumeratePhysicalDevices")?;
    let mut out = Vec::new();
    for (index, &pd) in devices.iter().enumerate() {
        // SAFETY: `pd` comes from this instance.
        out.push((pd, unsafe { query(instance, index, pd) }));
    }
    Ok(out)
}

/// Properties, features and limits of one physical device.
///
/// # Safety
/// `pd` must be a physical device of `instance`.
pub(crate) unsafe fn query(instance: &Instance, index: usize, pd: vk::PhysicalDevice) -> DeviceInfo {
    let inst = &instance.raw;
    // SAFETY: the caller guarantees `pd`; the chained structs live through each call.
    unsafe {
        let base = inst.get_physical_device_properties(pd);
        let api = base.api_version.min(instance.api_version);
        let mut subgroup = vk::PhysicalDeviceSubgroupProperties::default();
        let mut driver = vk::PhysicalDeviceDriverProperties::default();
        let mut id = vk::PhysicalDeviceIDProperties::default();
        let mut props2 = vk::PhysicalDeviceProperties2::default().push_next(&mut subgroup).push_next(&mut id);
        if api >= vk::API_VERSION_1_2 {
            props2 = props2.push_next(&mut driver);
        }
        inst.get_physical_device_properties2(pd, &mut props2);

        let mut f11 = vk::PhysicalDeviceVulkan11Features::default();
        let mut f12 = vk::PhysicalDeviceVulkan12Features::default();
        let mut f16_storage = vk::PhysicalDevice16BitStorageFeatures::default();
        let mut feats2 = vk::PhysicalDeviceFeatures2::default();
        if api >= vk::API_VERSION_1_2 {
            feats2 = feats2.push_next(&mut f11).push_next(&mut f12);
        } else {
            feats2 = feats2.push_next(&mut f16_storage);
        }
        inst.get_physical_device_features2(pd, &mut feats2);
        let storage_f16 = if api >= vk::API_VERSION_1_2 {
            f11.storage_buffer16_bit_access
        } else {
            f16_storage.storage_buffer16_bit_access
        } == vk::TRUE;

        let cooperative_matrix = api >= vk::API_VERSION_1_2
            && f12.shader_float16 == vk::TRUE
            && f12.vulkan_memory_model == vk::TRUE
            && cooperative_matrix_f16(instance, pd);

        let texel_f16 = [vk::Format::R16_SFLOAT, vk::Format::R16G16B16A16_SFLOAT].iter().all(|&f| {
            inst.get_physical_device_format_properties(pd, f)
                .buffer_features
                .contains(vk::FormatFeatureFlags::UNIFORM_TEXEL_BUFFER)
        });

        let mem = inst.get_physical_device_memory_properties(pd);
        let heaps = mem.memory_heaps[..mem.memory_heap_count as usize]
            .iter()
            .map(|h| MemoryHeap { size: h.size, device_local: h.flags.contains(vk::MemoryHeapFlags::DEVICE_LOCAL) })
            .collect();
        let families = inst.get_physical_device_queue_family_properties(pd);
        let family = choose_queue_family(&families);
        let limits = base.limits;
        let driver_name = if api >= vk::API_VERSION_1_2 { c_chars(&driver.driver_name) } else { String::new() };
        let driver_info = if api >= vk::API_VERSION_1_2 { c_chars(&driver.driver_info) } else { String::new() };
        DeviceInfo {
            index,
            name: c_chars(&base.device_name),
            kind: DeviceKind::from_vk(base.device_type),
            api_version: base.api_version,
            driver_version: base.driver_version,
            device_uuid: id.device_uuid,
            driver_name,
            driver_info,
            vendor_id: base.vendor_id,
            device_id: base.device_id,
            subgroup_size: subgroup.subgroup_size,
            subgroup_arithmetic: subgroup.supported_operations.contains(vk::SubgroupFeatureFlags::ARITHMETIC)
                && subgroup.supported_stages.contains(vk::ShaderStageFlags::COMPUTE),
            subgroup_shuffle: subgroup.supported_operations.contains(vk::SubgroupFeatureFlags::SHUFFLE)
                && subgroup.supported_stages.contains(vk::ShaderStageFlags::COMPUTE),
            shader_f16: f12.shader_float16 == vk::TRUE,
            storage_f16,
            texel_f16,
            cooperative_matrix,
            shader_int8: f12.shader_int8 == vk::TRUE,
            storage_int8: f12.storage_buffer8_bit_access == vk::TRUE,
            max_shared_memory: limits.max_compute_shared_memory_size,
            max_workgroup_invocations: limits.max_compute_work_group_invocations,
            max_workgroup_size: limits.max_compute_work_group_size,
            max_workgroup_count: limits.max_compute_work_group_count,
            max_storage_buffer_range: limits.max_storage_buffer_range,
            min_storage_buffer_offset_alignment: limits.min_storage_buffer_offset_alignment,
            min_texel_buffer_offset_alignment: limits.min_texel_buffer_offset_alignment,
            max_texel_buffer_elements: limits.max_texel_buffer_elements,
            max_push_constants_size: limits.max_push_constants_size,
            timestamp_period: limits.timestamp_period,
            heaps,
            compute_queue_family: family,
            timestamp_valid_bits: family.map_or(0, |f| families[f as usize].timestamp_valid_bits),
        }
    }
}

/// Whether `pd` has VK_KHR_cooperative_matrix with its `cooperativeMatrix` feature and a
/// subgroup-scope 16x16x16 configuration of f16 A and B, f32 C and result.
///
/// # Safety
/// `pd` must be a physical device of `instance`.
unsafe fn cooperative_matrix_f16(instance: &Instance, pd: vk::PhysicalDevice) -> bool {
    let inst = &instance.raw;
    // SAFETY: the caller guarantees `pd`; the chained struct lives through the call.
    unsafe {
        let Ok(extensions) = inst.enumerate_device_extension_properties(pd) else { return false };
        let name = ash::khr::cooperative_matrix::NAME;
        if !extensions.iter().any(|e| e.extension_name_as_c_str() == Ok(name)) {
            return false;
        }
        let mut coop = vk::PhysicalDeviceCooperativeMatrixFeaturesKHR::default();
        let mut feats2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut coop);
        inst.get_physical_device_features2(pd, &mut feats2);
        if coop.cooperative_matrix != vk::TRUE {
            return false;
        }
        let ext = ash::khr::cooperative_matrix::Instance::new(&instance.entry, inst);
        let Ok(configs) = ext.get_physical_device_cooperative_matrix_properties(pd) else { return false };
        configs.iter().any(|c| {
            (c.m_size, c.n_size, c.k_size) == (16, 16, 16)
                && c.a_type == vk::ComponentTypeKHR::FLOAT16
                && c.b_type == vk::ComponentTypeKHR::FLOAT16
                && c.c_type == vk::ComponentTypeKHR::FLOAT32
                && c.result_type == vk::ComponentTypeKHR::FLOAT32
                && c.scope == vk::ScopeKHR::SUBGROUP
                && c.saturating_accumulation == vk::FALSE
        })
    }
}

/// Creates a logical device on `physical` (described by `info`) with one queue of
/// `queue_family` and the features las-vk uses where present: 16-bit storage, f16 and int8
/// arithmetic, 8-bit storage, and VK_KHR_cooperative_matrix with the Vulkan memory model where
/// `query` found a usable configuration (never on lavapipe). The context's device and the
/// compile warm-up's devices are made here, so that their kernels compile the same way.
///
/// # Safety
/// `physical` must be a physical device of `instance`.
pub(crate) unsafe fn create_device(
    instance: &Instance,
    physical: vk::PhysicalDevice,
    info: &DeviceInfo,
    queue_family: u32,
) -> Result<ash::Device> {
    let priorities = [1.0f32];
    let queues = [vk::DeviceQueueCreateInfo::default().queue_family_index(queue_family).queue_priorities(&priorities)];
    let mut f11 = vk::PhysicalDeviceVulkan11Features::default().storage_buffer16_bit_access(info.storage_f16);
    let mut f12 = vk::PhysicalDeviceVulkan12Features::default()
        .shader_float16(info.shader_f16)
        .shader_int8(info.shader_int8)
        .storage_buffer8_bit_access(info.storage_int8)
        .vulkan_memory_model(info.cooperative_matrix);
    let mut f16_storage =
        vk::PhysicalDevice16BitStorageFeatures::default().storage_buffer16_bit_access(info.storage_f16);
    let mut coop = vk::PhysicalDeviceCooperativeMatrixFeaturesKHR::default().cooperative_matrix(true);
    let coop_ext = [ash::khr::cooperative_matrix::NAME.as_ptr()];
    let mut create = vk::DeviceCreateInfo::default().queue_create_infos(&queues);
    if info.api_version >= vk::API_VERSION_1_2 && instance.api_version >= vk::API_VERSION_1_2 {
        create = create.push_next(&mut f11).push_next(&mut f12);
        if info.cooperative_matrix {
            create = create.push_next(&mut coop).enabled_extension_names(&coop_ext);
        }
    } else {
        create = create.push_next(&mut f16_storage);
    }
    // SAFETY: the caller guarantees `physical`; the create info points at live locals.
    unsafe { instance.raw.create_device(physical, &create, None) }.call("vkCreateDevice")
}

/// Prefers a compute family with timestamps; any compute family otherwise.
fn choose_queue_family(families: &[vk::QueueFamilyProperties]) -> Option<u32> {
    let compute = |f: &vk::QueueFamilyProperties| f.queue_flags.contains(vk::QueueFlags::COMPUTE) && f.queue_count > 0;
    families
        .iter()
        .position(|f| compute(f) && f.timestamp_valid_bits > 0)
        .or_else(|| families.iter().position(compute))
        .map(|i| i as u32)
}

/// Picks a device: the selector if given, else the best usable kind (discrete, integrated,
/// virtual, CPU), lowest index first. Returns the position in `devices`.
pub fn choose(devices: &[DeviceInfo], selector: Option<&DeviceSelector>) -> Result<usize> {
    if devices.is_empty() {
        return Err(Error::NoDevice(
            "the Vulkan loader found no physical device (check VK_ICD_FILENAMES / installed drivers)".into(),
        ));
    }
    let listing = || devices.iter().map(DeviceInfo::summary).collect::<Vec<_>>();
    let chosen = match selector {
        Some(DeviceSelector::Index(i)) => devices
            .iter()
            .position(|d| d.index == *i)
            .ok_or_else(|| Error::DeviceNotFound { query: i.to_string(), available: listing() })?,
        Some(DeviceSelector::Name(n)) => {
            let needle = n.to_lowercase();
            devices
                .iter()
                .position(|d| d.name.to_lowercase().contains(&needle))
                .ok_or_else(|| Error::DeviceNotFound { query: n.clone(), available: listing() })?
        }
        None => devices
            .iter()
            .enumerate()
            .filter(|(_, d)| d.unusable_reason().is_none())
            .min_by_key(|(_, d)| (d.kind, d.index))
            .map(|(i, _)| i)
            .ok_or_else(|| {
                Error::NoDevice(format!(
                    "no device can run las-vk: {}",
                    devices
                        .iter()
                        .map(|d| format!("{}: {}", d.summary(), d.unusable_reason().unwrap_or_default()))
                        .collect::<Vec<_>>()
                        .join("; ")
                ))
            })?,
    };
    if let Some(why) = devices[chosen].unusable_reason() {
        return Err(Error::Unsupported(format!("{}: {why}", devices[chosen].summary())));
    }
    Ok(chosen)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dev(index: usize, name: &str, kind: DeviceKind) -> DeviceInfo {
        DeviceInfo {
            index,
            name: name.into(),
            kind,
            api_version: vk::API_VERSION_1_3,
            driver_version: 0,
            device_uuid: [0; 16],
            driver_name: String::new(),
            driver_info: String::new(),
            vendor_id: 0,
            device_id: 0,
            subgroup_size: 8,
            subgroup_arithmetic: true,
            subgroup_shuffle: true,
            shader_f16: false,
            storage_f16: false,
            texel_f16: false,
            cooperative_matrix: false,
            shader_int8: false,
            storage_int8: false,
            max_shared_memory: 32768,
            max_workgroup_invocations: 1024,
            max_workgroup_size: [1024; 3],
            max_workgroup_count: [65535; 3],
            max_storage_buffer_range: u32::MAX,
            min_storage_buffer_offset_alignment: 16,
            min_texel_buffer_offset_alignment: 16,
            max_texel_buffer_elements: u32::MAX,
            max_push_constants_size: 128,
            timestamp_period: 1.0,
            heaps: Vec::new(),
            compute_queue_family: Some(0),
            timestamp_valid_bits: 64,
        }
    }

    #[test]
    fn prefers_discrete_then_integrated_then_cpu() {
        let devs = [
            dev(0, "llvmpipe", DeviceKind::Cpu),
            dev(1, "iGPU", DeviceKind::Integrated),
            dev(2, "dGPU", DeviceKind::Discrete),
        ];
        assert_eq!(choose(&devs, None).unwrap(), 2);
        assert_eq!(choose(&devs[..2], None).unwrap(), 1);
        assert_eq!(choose(&devs[..1], None).unwrap(), 0);
    }

    #[test]
    fn selector_by_index_and_name() {
        let devs = [dev(0, "llvmpipe (LLVM 15)", DeviceKind::Cpu), dev(1, "NVIDIA H100", DeviceKind::Discrete)];
        assert_eq!(choose(&devs, Some(&"0".parse().unwrap())).unwrap(), 0);
        assert_eq!(choose(&devs, Some(&"LLVMPIPE".parse().unwrap())).unwrap(), 0);
        let err = choose(&devs, Some(&"radeon".parse().unwrap())).unwrap_err().to_string();
        assert!(err.contains("radeon") && err.contains("llvmpipe") && err.contains("H100"), "{err}");
        assert!(choose(&devs, Some(&"7".parse().unwrap())).is_err());
        assert!(choose(&[], None).unwrap_err().to_string().contains("no physical device"));
    }

    #[test]
    fn skips_unusable_devices() {
        let mut old = dev(0, "old", DeviceKind::Discrete);
        old.api_version = vk::API_VERSION_1_0;
        let devs = [old, dev(1, "llvmpipe", DeviceKind::Cpu)];
        assert_eq!(choose(&devs, None).unwrap(), 1);
        assert!(choose(&devs, Some(&DeviceSelector::Index(0))).unwrap_err().to_string().contains("needs 1.1"));
    }
}
