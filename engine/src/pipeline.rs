//! Compute pipelines: one descriptor-set and pipeline layout per kernel (from the reflected
//! tables), one pipeline per (kernel, specialization values), and a Vulkan pipeline cache that
//! can persist across runs.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use ash::vk;

use crate::error::{invalid, Result, VkContext};
use crate::kernels::{DescriptorKind, KernelId, KernelInfo};

/// Descriptor-set layout and pipeline layout of one kernel.
pub(crate) struct KernelLayout {
    pub(crate) set_layout: vk::DescriptorSetLayout,
    pub(crate) pipeline_layout: vk::PipelineLayout,
}

/// A compute pipeline specialised with fixed constant values.
pub(crate) struct Pipeline {
    pub(crate) raw: vk::Pipeline,
    pub(crate) layout: Arc<KernelLayout>,
}

type PipelineKey = (KernelId, Vec<u32>);

/// Largest pipeline cache file read (las-vk's own cache is a few MiB).
pub const MAX_CACHE_BYTES: u64 = 256 << 20;

/// Owns every pipeline and layout; destroyed explicitly by the device owner.
pub(crate) struct PipelineCache {
    cache: vk::PipelineCache,
    path: Option<PathBuf>,
    layouts: Mutex<HashMap<KernelId, Arc<KernelLayout>>>,
    pipelines: Mutex<HashMap<PipelineKey, Arc<Pipeline>>>,
    create_ns: std::sync::atomic::AtomicU64,
    pub(crate) warmup: crate::warmup::Warmup,
}

impl PipelineCache {
    pub(crate) fn new(device: &ash::Device, path: Option<PathBuf>, warmup: crate::warmup::Warmup) -> Result<Self> {
        // Best effort: a missing, damaged, oversized or non-regular file starts an empty cache.
        let data = path.as_ref().and_then(|p| crate::files::read_limited(p, MAX_CACHE_BYTES).ok()).unwrap_or_default();
        let info = vk::PipelineCacheCreateInfo::default().initial_data(&data);
        // SAFETY: valid device; the driver checks the header of `data` and ignores a mismatch.
        let cache = match unsafe { device.create_pipeline_cache(&info, None) } {
            Ok(c) => c,
            // A corrupt file must not stop the engine: start empty.
            // SAFETY: as above, with no initial data.
            Err(_) => unsafe { device.create_pipeline_cache(&vk::PipelineCacheCreateInfo::default(), None) }
                .call("vkCreatePipelineCache")?,
        };
        Ok(PipelineCache {
            cache,
            path,
            layouts: Mutex::default(),
            pipelines: Mutex::default(),
            create_ns: Default::default(),
            warmup,
        })
    }

    fn layout(&self, device: &ash::Device, kernel: KernelId) -> Result<Arc<KernelLayout>> {
        let mut layouts = self.layouts.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(l) = layouts.get(&kernel) {
            return Ok(l.clone());
        }
        let info = kernel.info();
        let bindings = layout_bindings(info);
        // SAFETY: valid device; `bindings` outlives the call.
        let set_layout = unsafe {
            device.create_descriptor_set_layout(&vk::DescriptorSetLayoutCreateInfo::default().bindings(&bindings), None)
        }
        .call("vkCreateDescriptorSetLayout")?;
        let ranges = [vk::PushConstantRange::default()
            .stage_flags(vk::ShaderStageFlags::COMPUTE)
            .offset(0)
            .size(info.push_constant_size)];
        let set_layouts = [set_layout];
        let mut pl_info = vk::PipelineLayoutCreateInfo::default().set_layouts(&set_layouts);
        if info.push_constant_size > 0 {
            pl_info = pl_info.push_constant_ranges(&ranges);
        }
        // SAFETY: valid device and set layout.
        let pipeline_layout = match unsafe { device.create_pipeline_layout(&pl_info, None) } {
            Ok(l) => l,
            Err(result) => {
                // SAFETY: unused layout.
                unsafe { device.destroy_descriptor_set_layout(set_layout, None) };
                return Err(crate::Error::Vulkan { call: "vkCreatePipelineLayout", result });
            }
        };
        let layout = Arc::new(KernelLayout { set_layout, pipeline_layout });
        layouts.insert(kernel, layout.clone());
        Ok(layout)
    }

    /// The pipeline of `kernel` with `spec` values (one per reflected spec constant).
    pub(crate) fn get(&self, device: &ash::Device, kernel: KernelId, spec: &[u32]) -> Result<Arc<Pipeline>> {
        if let Some(p) = self.pipelines.lock().unwrap_or_else(|p| p.into_inner()).get(&(kernel, spec.to_vec())) {
            return Ok(p.clone());
        }
        let started = std::time::Instant::now();
        let p = self.get_untimed(device, kernel, spec);
        self.create_ns.fetch_add(started.elapsed().as_nanos() as u64, std::sync::atomic::Ordering::Relaxed);
        p
    }

    /// [`Self::get`] without adding to the creation time (callers time batches themselves).
    fn get_untimed(&self, device: &ash::Device, kernel: KernelId, spec: &[u32]) -> Result<Arc<Pipeline>> {
        let info: &KernelInfo = kernel.info();
        if spec.len() != info.spec_constants.len() {
            return Err(invalid!(
                "kernel {}: {} specialization values given, {} declared",
                info.name,
                spec.len(),
                info.spec_constants.len()
            ));
        }
        let key = (kernel, spec.to_vec());
        if let Some(p) = self.pipelines.lock().unwrap_or_else(|p| p.into_inner()).get(&key) {
            return Ok(p.clone());
        }
        let layout = self.layout(device, kernel)?;
        let raw = create_raw(device, self.cache, info, spec, layout.pipeline_layout)?;
        let mut pipelines = self.pipelines.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(p) = pipelines.get(&key) {
            // Another thread created it meanwhile: keep theirs (graphs may hold it).
            // SAFETY: `raw` was never handed out, so nothing can be using it.
            unsafe { device.destroy_pipeline(raw, None) };
            return Ok(p.clone());
        }
        let pipeline = Arc::new(Pipeline { raw, layout });
        pipelines.insert(key, pipeline.clone());
        Ok(pipeline)
    }

    /// The pipelines of `keys` (kernel, spec values), in order. Those not yet made are created
    /// on up to `threads` threads at once: drivers compile in vkCreateComputePipelines, and a
    /// graph's pipelines are independent.
    pub(crate) fn get_many(
        &self,
        device: &ash::Device,
        keys: &[(KernelId, &[u32])],
        threads: usize,
    ) -> Result<Vec<Arc<Pipeline>>> {
        let mut missing: Vec<(KernelId, &[u32])> = {
            let have = self.pipelines.lock().unwrap_or_else(|p| p.into_inner());
            keys.iter().filter(|(k, s)| !have.contains_key(&(*k, s.to_vec()))).copied().collect()
        };
        missing.sort_unstable();
        missing.dedup();
        let workers = threads.min(missing.len());
        if workers > 1 {
            let started = std::time::Instant::now();
            let next = std::sync::atomic::AtomicUsize::new(0);
            let first_error: Mutex<Option<crate::Error>> = Mutex::new(None);
            std::thread::scope(|scope| {
                for _ in 0..workers {
                    scope.spawn(|| loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(&(kernel, spec)) = missing.get(i) else { break };
                        if let Err(e) = self.get_untimed(device, kernel, spec) {
                            first_error.lock().unwrap_or_else(|p| p.into_inner()).get_or_insert(e);
                            break;
                        }
                    });
                }
            });
            self.create_ns.fetch_add(started.elapsed().as_nanos() as u64, std::sync::atomic::Ordering::Relaxed);
            if let Some(e) = first_error.into_inner().unwrap_or_else(|p| p.into_inner()) {
                return Err(e);
            }
        }
        keys.iter().map(|&(kernel, spec)| self.get(device, kernel, spec)).collect()
    }

    /// Host wall time spent creating pipelines so far (shader compilation; a batch compiled on
    /// several threads counts once), ns.
    pub(crate) fn create_ns(&self) -> u64 {
        self.create_ns.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// Number of distinct pipelines created so far.
    pub(crate) fn len(&self) -> usize {
        self.pipelines.lock().unwrap_or_else(|p| p.into_inner()).len()
    }

    /// Writes the pipeline cache to its file (temporary file, then rename); best effort.
    pub(crate) fn save(&self, device: &ash::Device) {
        let Some(path) = &self.path else { return };
        // Never replace a device file, folder or other non-regular file with a cache.
        if std::fs::metadata(path).is_ok_and(|m| !m.is_file()) {
            return;
        }
        // SAFETY: valid cache on this device.
        let Ok(data) = (unsafe { device.get_pipeline_cache_data(self.cache) }) else {
            return;
        };
        if let Some(dir) = path.parent() {
            let _ = std::fs::create_dir_all(dir);
        }
        let _ = crate::files::write_atomic(path, &data);
    }

    /// # Safety
    /// The device must be idle and no command buffer using these pipelines may be executed
    /// again.
    pub(crate) unsafe fn destroy(&self, device: &ash::Device) {
        self.save(device);
        // SAFETY: guaranteed by the caller.
        unsafe {
            for (_, p) in self.pipelines.lock().unwrap_or_else(|p| p.into_inner()).drain() {
                device.destroy_pipeline(p.raw, None);
            }
            for (_, l) in self.layouts.lock().unwrap_or_else(|p| p.into_inner()).drain() {
                device.destroy_pipeline_layout(l.pipeline_layout, None);
                device.destroy_descriptor_set_layout(l.set_layout, None);
            }
            device.destroy_pipeline_cache(self.cache, None);
        }
    }
}

/// Creates the compute pipeline of `info` with `spec` values on `device` (no bookkeeping).
pub(crate) fn create_raw(
    device: &ash::Device,
    cache: vk::PipelineCache,
    info: &KernelInfo,
    spec: &[u32],
    layout: vk::PipelineLayout,
) -> Result<vk::Pipeline> {
    let code = ash::util::read_spv(&mut std::io::Cursor::new(info.spirv))
        .map_err(|e| invalid!("kernel {}: bad embedded SPIR-V: {e}", info.name))?;
    // SAFETY: `code` is SPIR-V validated by spirv-val at build time.
    let module = unsafe { device.create_shader_module(&vk::ShaderModuleCreateInfo::default().code(&code), None) }
        .call("vkCreateShaderModule")?;
    let entries: Vec<vk::SpecializationMapEntry> = info
        .spec_constants
        .iter()
        .enumerate()
        .map(|(i, s)| vk::SpecializationMapEntry::default().constant_id(s.id.0).offset(4 * i as u32).size(4))
        .collect();
    let data: Vec<u8> = spec.iter().flat_map(|v| v.to_ne_bytes()).collect();
    let spec_info = vk::SpecializationInfo::default().map_entries(&entries).data(&data);
    let stage = vk::PipelineShaderStageCreateInfo::default()
        .stage(vk::ShaderStageFlags::COMPUTE)
        .module(module)
        .name(c"main")
        .specialization_info(&spec_info);
    let create = [vk::ComputePipelineCreateInfo::default().stage(stage).layout(layout)];
    // SAFETY: module, layout and cache are valid; the create info points at live locals.
    let result = unsafe { device.create_compute_pipelines(cache, &create, None) };
    // SAFETY: the module is no longer needed once the pipeline exists (or failed).
    unsafe { device.destroy_shader_module(module, None) };
    Ok(result.map_err(|(_, result)| crate::Error::Vulkan { call: "vkCreateComputePipelines", result })?[0])
}

/// The descriptor-set layout bindings of a kernel, from its reflected bindings: one
/// descriptor each, compute stage.
pub(crate) fn layout_bindings(info: &KernelInfo) -> Vec<vk::DescriptorSetLayoutBinding<'static>> {
    info.bindings
        .iter()
        .map(|b| {
            vk::DescriptorSetLayoutBinding::default()
                .binding(b.binding)
                .descriptor_type(descriptor_type(b.kind))
                .descriptor_count(1)
                .stage_flags(vk::ShaderStageFlags::COMPUTE)
        })
        .collect()
}

pub(crate) fn descriptor_type(kind: DescriptorKind) -> vk::DescriptorType {
    match kind {
        DescriptorKind::Storage => vk::DescriptorType::STORAGE_BUFFER,
        DescriptorKind::Uniform => vk::DescriptorType::UNIFORM_BUFFER,
        DescriptorKind::Texel(_) => vk::DescriptorType::UNIFORM_TEXEL_BUFFER,
    }
}
