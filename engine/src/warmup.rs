//! Compile warm-up for lavapipe: compile a command graph's new pipelines on all cores before
//! its first run.
//!
//! lavapipe (llvmpipe) does not compile a pipeline in `vkCreateComputePipelines`: it runs
//! LLVM on the pipeline's first dispatch, on the device's one queue thread, so a graph's new
//! pipelines compile one after the other when the graph first runs. llvmpipe keeps the
//! compiled code in Mesa's on-disk shader cache (`$XDG_CACHE_HOME/mesa_shader_cache`), which
//! every device of the same physical device reads. So before a graph's first run, one
//! throw-away device per core creates each new pipeline and dispatches it with zero workgroups
//! (which compiles it and runs nothing); the graph's real first dispatches then find the code
//! in the cache. llvmpipe keys the compiled code on the pipeline and on the texel views bound
//! (format, whether the buffer's size is a power of two, and bits 8-15 of the view's range,
//! which llvmpipe reads as a mip level): the scratch views reproduce those. The warm-up
//! devices' buffers are tiny and unrelated to the graph's, so results cannot change.
//!
//! Without Mesa's shader cache (`MESA_SHADER_CACHE_DISABLE=true`) the warm-up only doubles
//! the work, so it runs only on lavapipe with the cache on; `LAS_VK_NO_WARMUP=true` turns it
//! off. Other drivers compile in `vkCreateComputePipelines`, which las-vk already runs on all
//! cores.

use std::collections::HashSet;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

use ash::vk;

use crate::error::{Result, VkContext};
use crate::kernels::{DescriptorKind, KernelId, TexelFormat};
use crate::record::Dispatch;

/// What llvmpipe's compiled code depends on besides the pipeline: per texel binding, its
/// format and the two size properties it keys on.
#[derive(Clone, PartialEq, Eq, Hash, Debug)]
struct VariantKey {
    kernel: KernelId,
    spec: Vec<u32>,
    texels: Vec<TexelShape>,
}

#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
struct TexelShape {
    format: vk::Format,
    buffer_pot: bool,
    /// Bits 8..16 of the view's byte range are zero (llvmpipe's `level_zero_only`).
    range_mid_zero: bool,
}

/// Whether the warm-up applies to a device, and which variants it already compiled.
pub(crate) struct Warmup {
    /// lavapipe with Mesa's shader cache on, on a device las-vk created.
    applicable: bool,
    enabled: AtomicBool,
    done: Mutex<HashSet<VariantKey>>,
    /// Warm-up dispatches run (each one compiles, or finds its code in Mesa's cache).
    compiles: AtomicUsize,
}

/// Whether the environment turns the warm-up off (`LAS_VK_NO_WARMUP`).
pub fn disabled_by_env() -> bool {
    crate::config::env_var("NO_WARMUP").is_some_and(|v| !matches!(v.as_str(), "" | "0" | "false"))
}

fn mesa_cache_disabled() -> bool {
    std::env::var("MESA_SHADER_CACHE_DISABLE")
        .or_else(|_| std::env::var("MESA_GLSL_CACHE_DISABLE"))
        .is_ok_and(|v| matches!(v.to_ascii_lowercase().as_str(), "1" | "true" | "yes"))
}

impl Warmup {
    pub(crate) fn new(info: &crate::device::DeviceInfo, owns_device: bool) -> Self {
        let lavapipe = info.driver_name == "llvmpipe" || info.name.starts_with("llvmpipe");
        let applicable = owns_device && lavapipe && !mesa_cache_disabled();
        Warmup {
            applicable,
            enabled: AtomicBool::new(applicable && !disabled_by_env()),
            done: Mutex::default(),
            compiles: AtomicUsize::new(0),
        }
    }

    /// The variants of `dispatches` not warmed up yet, for [`before_first_run`] (empty when
    /// the warm-up is off).
    pub(crate) fn plan(&self, shared: &crate::context::DeviceShared, dispatches: &[&Dispatch]) -> Pending {
        if !self.enabled.load(Ordering::Relaxed) {
            return Pending::default();
        }
        let done = self.done.lock().unwrap_or_else(|p| p.into_inner());
        let mut keys: Vec<VariantKey> = Vec::new();
        for d in dispatches {
            let key = variant_key(d, shared.info.max_texel_buffer_elements);
            if !done.contains(&key) && !keys.contains(&key) {
                keys.push(key);
            }
        }
        Pending(keys)
    }

    /// Compiles the variants of `pending` not compiled before, on up to `threads` warm-up
    /// devices at once. Best effort: a failure only means the graph compiles them itself.
    fn run(&self, shared: &crate::context::DeviceShared, pending: Pending, threads: usize) {
        if !self.enabled.load(Ordering::Relaxed) {
            return;
        }
        let mut todo: Vec<VariantKey> = {
            let mut done = self.done.lock().unwrap_or_else(|p| p.into_inner());
            pending.0.into_iter().filter(|k| done.insert(k.clone())).collect()
        };
        // Longest compiles first, so that the last ones to finish are short.
        todo.sort_by_key(|k| std::cmp::Reverse(compile_cost(k)));
        let workers = threads.min(todo.len());
        if workers == 0 {
            return;
        }
        let next = AtomicUsize::new(0);
        let trace = crate::config::env_var("WARMUP_TRACE").is_some_and(|v| !matches!(v.as_str(), "" | "0" | "false"));
        let start = std::time::Instant::now();
        std::thread::scope(|scope| {
            for _ in 0..workers {
                scope.spawn(|| {
                    let Ok(worker) = Worker::new(shared) else { return };
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(key) = todo.get(i) else { break };
                        let t = std::time::Instant::now();
                        let r = worker.compile(key);
                        self.compiles.fetch_add(1, Ordering::Relaxed);
                        if trace {
                            let what = r.as_ref().err().map_or(String::new(), |e| format!(" (failed: {e})"));
                            eprintln!(
                                "warm-up: {} {:?}: {:.3} s{what}",
                                key.kernel.info().name,
                                key.spec,
                                t.elapsed().as_secs_f64()
                            );
                        }
                        if r.is_err() {
                            break;
                        }
                    }
                    // SAFETY: the worker's device is idle after each compile and nothing
                    // created on it outlives this scope.
                    unsafe { worker.destroy() };
                });
            }
        });
        if trace {
            eprintln!("warm-up: {} variants on {workers} devices: {:.3} s", todo.len(), start.elapsed().as_secs_f64());
        }
    }
}

impl crate::Context {
    /// Turns the compile warm-up on or off (on by default where it applies: lavapipe with
    /// Mesa's shader cache on, unless `LAS_VK_NO_WARMUP` is set). Returns whether it is on.
    pub fn set_compile_warmup(&self, on: bool) -> bool {
        let w = &self.shared.pipelines.warmup;
        w.enabled.store(on && w.applicable, Ordering::Relaxed);
        self.compile_warmup()
    }

    /// Whether command graphs compile their new pipelines on warm-up devices first.
    pub fn compile_warmup(&self) -> bool {
        self.shared.pipelines.warmup.enabled.load(Ordering::Relaxed)
    }

    /// Warm-up dispatches run so far (for tests).
    pub fn compile_warmup_count(&self) -> usize {
        self.shared.pipelines.warmup.compiles.load(Ordering::Relaxed)
    }
}

/// Pipeline variants a command graph needs compiled before its first run.
#[derive(Default)]
pub(crate) struct Pending(Vec<VariantKey>);

/// Warms up what a graph still needs (once: `pending` is emptied), on all cores. Called
/// under the graph's run lock, before its first submission.
pub(crate) fn before_first_run(shared: &crate::context::DeviceShared, pending: &Mutex<Pending>) {
    let keys = std::mem::take(&mut *pending.lock().unwrap_or_else(|p| p.into_inner()));
    if keys.0.is_empty() {
        return;
    }
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    shared.pipelines.warmup.run(shared, keys, threads);
}

/// A guess at a variant's LLVM time, to order the compiles: the SPIR-V size times the output
/// channels of its register tile (spec constant `TM`, where it has one), since the unrolled
/// FMA tiles of the conv kernels grow with both.
fn compile_cost(key: &VariantKey) -> usize {
    let info = key.kernel.info();
    let tile = info.spec_constants.iter().position(|s| s.name == "TM").and_then(|i| key.spec.get(i));
    info.spirv.len() * tile.map_or(1, |&tm| tm.max(1) as usize)
}

fn variant_key(d: &Dispatch, max_texels: u32) -> VariantKey {
    let info = d.kernel.info();
    let texels = d
        .bindings
        .iter()
        .filter_map(|(slot, view)| {
            let kind = info.bindings.iter().find(|b| b.binding == slot.0)?.kind;
            let DescriptorKind::Texel(format) = kind else { return None };
            let range = view_range(view, format, max_texels);
            Some(TexelShape {
                format: crate::command_graph::vk_format(format, view.f16),
                buffer_pot: buffer_size(view.buffer.size()).is_power_of_two(),
                range_mid_zero: (range >> 8) & 0xff == 0,
            })
        })
        .collect();
    VariantKey { kernel: d.kernel, spec: d.spec.clone(), texels }
}

/// Bytes past its logical end that every buffer has: room for [`view_range`] to widen a
/// texel view, and never a power-of-two size (see [`buffer_size`]).
const SLACK: u64 = 256;

/// The size of the Vulkan buffer behind a buffer of `size` bytes: `SLACK` more, and never a
/// power of two, so that llvmpipe (which keys compiled code on whether a texel view's buffer
/// size is a power of two) compiles one variant of a pipeline for every tensor size.
pub(crate) fn buffer_size(size: u64) -> u64 {
    let mut raw = size + SLACK;
    while raw.is_power_of_two() {
        raw += 16;
    }
    raw
}

/// The byte range of the texel view of `view`: its whole texels, widened by 256 bytes where
/// bits 8-15 of the range would be zero (llvmpipe reads those bits of a buffer view as a mip
/// level and keys compiled code on it, so without this one pipeline compiles twice when it
/// meets tensors of both kinds). The widened part lies in the buffer's slack or in the same
/// buffer past the view; kernels never read past their view's range (no robust access).
pub(crate) fn view_range(view: &crate::memory::BufferView, format: TexelFormat, max_texels: u32) -> u64 {
    let range = crate::record::texel_range(view, format);
    let texel = crate::record::texel_size(view, format);
    let wide = range + 256;
    let fits = view.offset + wide <= buffer_size(view.buffer.size()) && wide / texel <= u64::from(max_texels);
    if (range >> 8) & 0xff == 0 && fits {
        wide
    } else {
        range
    }
}

/// Scratch sizes: a texel view of 64 or 256 bytes (bits 8-15 zero or not) in a buffer of
/// 1024 (a power of two) or 1040 bytes; every storage and uniform binding gets `STORAGE`.
const POT_BUFFER: u64 = 1024;
const NPOT_BUFFER: u64 = 1040;
const STORAGE: u64 = 1 << 16;

/// One warm-up device with its queue and scratch buffers.
struct Worker<'a> {
    shared: &'a crate::context::DeviceShared,
    device: ash::Device,
    queue: vk::Queue,
    pool: vk::CommandPool,
    fence: vk::Fence,
    memory: vk::DeviceMemory,
    /// Storage, power-of-two texel buffer, other texel buffer.
    buffers: [vk::Buffer; 3],
}

impl<'a> Worker<'a> {
    fn new(shared: &'a crate::context::DeviceShared) -> Result<Self> {
        // The same features as the context's device: f16 views and 16-bit storage kernels
        // must compile the same way.
        // SAFETY: the physical device belongs to the instance.
        let device = unsafe {
            crate::device::create_device(&shared.instance, shared.physical, &shared.info, shared.queue_family)
        }?;
        let mut w = Worker {
            shared,
            device,
            queue: vk::Queue::null(),
            pool: vk::CommandPool::null(),
            fence: vk::Fence::null(),
            memory: vk::DeviceMemory::null(),
            buffers: [vk::Buffer::null(); 3],
        };
        // SAFETY: on failure `destroy` frees whatever was made (null handles are ignored).
        if let Err(e) = unsafe { w.init() } {
            // SAFETY: nothing was submitted.
            unsafe { w.destroy() };
            return Err(e);
        }
        Ok(w)
    }

    /// # Safety
    /// Called once, from `new`.
    unsafe fn init(&mut self) -> Result<()> {
        let d = &self.device;
        let family = self.shared.queue_family;
        // SAFETY: valid device; every handle made here is destroyed in `destroy`.
        unsafe {
            self.queue = d.get_device_queue(family, 0);
            self.pool = d
                .create_command_pool(
                    &vk::CommandPoolCreateInfo::default()
                        .queue_family_index(family)
                        .flags(vk::CommandPoolCreateFlags::TRANSIENT),
                    None,
                )
                .call("vkCreateCommandPool")?;
            self.fence = d.create_fence(&vk::FenceCreateInfo::default(), None).call("vkCreateFence")?;
            let usage = vk::BufferUsageFlags::STORAGE_BUFFER
                | vk::BufferUsageFlags::UNIFORM_BUFFER
                | vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER;
            let sizes = [STORAGE, POT_BUFFER, NPOT_BUFFER];
            let mut offsets = [0u64; 3];
            let mut total = 0u64;
            let mut type_bits = u32::MAX;
            for (i, &size) in sizes.iter().enumerate() {
                let info = vk::BufferCreateInfo::default().size(size).usage(usage);
                self.buffers[i] = d.create_buffer(&info, None).call("vkCreateBuffer")?;
                let req = d.get_buffer_memory_requirements(self.buffers[i]);
                total = total.next_multiple_of(req.alignment.max(1));
                offsets[i] = total;
                total += req.size;
                type_bits &= req.memory_type_bits;
            }
            let props = self.shared.instance.raw.get_physical_device_memory_properties(self.shared.physical);
            let memory_type = (0..props.memory_type_count)
                .find(|&t| type_bits & (1 << t) != 0)
                .ok_or(crate::Error::Unsupported("no memory type for the warm-up buffers".into()))?;
            self.memory = d
                .allocate_memory(
                    &vk::MemoryAllocateInfo::default().allocation_size(total).memory_type_index(memory_type),
                    None,
                )
                .call("vkAllocateMemory")?;
            for (b, off) in self.buffers.iter().zip(offsets) {
                d.bind_buffer_memory(*b, self.memory, off).call("vkBindBufferMemory")?;
            }
        }
        Ok(())
    }

    /// Creates the pipeline of `key` on this device, dispatches it with zero workgroups (the
    /// driver compiles it) and waits; everything made for it is destroyed again.
    fn compile(&self, key: &VariantKey) -> Result<()> {
        let d = &self.device;
        let info = key.kernel.info();
        let mut scratch = Scratch::default();
        // SAFETY: valid device; every handle goes into `scratch`, destroyed below
        // after the fence wait (or on error, when nothing made here is in flight).
        let result = unsafe {
            (|| -> Result<()> {
                let bindings = crate::pipeline::layout_bindings(info);
                scratch.set_layout = d
                    .create_descriptor_set_layout(
                        &vk::DescriptorSetLayoutCreateInfo::default().bindings(&bindings),
                        None,
                    )
                    .call("vkCreateDescriptorSetLayout")?;
                let ranges = [vk::PushConstantRange::default()
                    .stage_flags(vk::ShaderStageFlags::COMPUTE)
                    .size(info.push_constant_size)];
                let set_layouts = [scratch.set_layout];
                let mut pl = vk::PipelineLayoutCreateInfo::default().set_layouts(&set_layouts);
                if info.push_constant_size > 0 {
                    pl = pl.push_constant_ranges(&ranges);
                }
                scratch.layout = d.create_pipeline_layout(&pl, None).call("vkCreatePipelineLayout")?;
                scratch.pipeline =
                    crate::pipeline::create_raw(d, vk::PipelineCache::null(), info, &key.spec, scratch.layout)?;

                let mut sizes = vec![];
                for ty in [
                    vk::DescriptorType::STORAGE_BUFFER,
                    vk::DescriptorType::UNIFORM_BUFFER,
                    vk::DescriptorType::UNIFORM_TEXEL_BUFFER,
                ] {
                    let n = bindings.iter().filter(|b| b.descriptor_type == ty).count() as u32;
                    if n > 0 {
                        sizes.push(vk::DescriptorPoolSize { ty, descriptor_count: n });
                    }
                }
                let mut set = vk::DescriptorSet::null();
                if !bindings.is_empty() {
                    scratch.desc_pool = d
                        .create_descriptor_pool(
                            &vk::DescriptorPoolCreateInfo::default().max_sets(1).pool_sizes(&sizes),
                            None,
                        )
                        .call("vkCreateDescriptorPool")?;
                    set = d
                        .allocate_descriptor_sets(
                            &vk::DescriptorSetAllocateInfo::default()
                                .descriptor_pool(scratch.desc_pool)
                                .set_layouts(&set_layouts),
                        )
                        .call("vkAllocateDescriptorSets")?[0];
                }
                let mut texels = key.texels.iter();
                let mut buffer_infos = Vec::new();
                let mut views = Vec::new();
                for b in info.bindings {
                    match b.kind {
                        DescriptorKind::Texel(_) => {
                            let t = texels.next().copied().unwrap_or(TexelShape {
                                format: crate::command_graph::vk_format(TexelFormat::R32F, false),
                                buffer_pot: true,
                                range_mid_zero: true,
                            });
                            let buffer = self.buffers[if t.buffer_pot { 1 } else { 2 }];
                            let range = if t.range_mid_zero { 64 } else { 256 };
                            let v = d
                                .create_buffer_view(
                                    &vk::BufferViewCreateInfo::default().buffer(buffer).format(t.format).range(range),
                                    None,
                                )
                                .call("vkCreateBufferView")?;
                            scratch.views.push(v);
                            views.push((b.binding, [v]));
                        }
                        _ => buffer_infos.push((
                            b.binding,
                            b.kind,
                            [vk::DescriptorBufferInfo { buffer: self.buffers[0], offset: 0, range: STORAGE }],
                        )),
                    }
                }
                let mut writes: Vec<vk::WriteDescriptorSet> = buffer_infos
                    .iter()
                    .map(|(binding, kind, bi)| {
                        vk::WriteDescriptorSet::default()
                            .dst_set(set)
                            .dst_binding(*binding)
                            .descriptor_type(crate::pipeline::descriptor_type(*kind))
                            .buffer_info(bi)
                    })
                    .collect();
                writes.extend(views.iter().map(|(binding, v)| {
                    vk::WriteDescriptorSet::default()
                        .dst_set(set)
                        .dst_binding(*binding)
                        .descriptor_type(vk::DescriptorType::UNIFORM_TEXEL_BUFFER)
                        .texel_buffer_view(v)
                }));
                d.update_descriptor_sets(&writes, &[]);

                let cmd = d
                    .allocate_command_buffers(
                        &vk::CommandBufferAllocateInfo::default()
                            .command_pool(self.pool)
                            .level(vk::CommandBufferLevel::PRIMARY)
                            .command_buffer_count(1),
                    )
                    .call("vkAllocateCommandBuffers")?[0];
                scratch.cmd = cmd;
                d.begin_command_buffer(
                    cmd,
                    &vk::CommandBufferBeginInfo::default().flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
                )
                .call("vkBeginCommandBuffer")?;
                d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, scratch.pipeline);
                if set != vk::DescriptorSet::null() {
                    d.cmd_bind_descriptor_sets(cmd, vk::PipelineBindPoint::COMPUTE, scratch.layout, 0, &[set], &[]);
                }
                if info.push_constant_size > 0 {
                    let zeros = vec![0u8; info.push_constant_size as usize];
                    d.cmd_push_constants(cmd, scratch.layout, vk::ShaderStageFlags::COMPUTE, 0, &zeros);
                }
                // Zero workgroups: llvmpipe compiles the pipeline for this launch and runs nothing.
                d.cmd_dispatch(cmd, 0, 0, 0);
                d.end_command_buffer(cmd).call("vkEndCommandBuffer")?;
                let cmds = [cmd];
                let submit = [vk::SubmitInfo::default().command_buffers(&cmds)];
                d.queue_submit(self.queue, &submit, self.fence).call("vkQueueSubmit")?;
                let waited = d.wait_for_fences(&[self.fence], true, u64::MAX).call("vkWaitForFences");
                d.reset_fences(&[self.fence]).call("vkResetFences")?;
                waited
            })()
        };
        if result.is_err() {
            // SAFETY: plain wait on a valid device, so nothing in `scratch` is in use.
            let _ = unsafe { d.device_wait_idle() };
        }
        // SAFETY: the submission (if any) finished: the fence was waited on, or the device
        // is idle.
        unsafe { scratch.destroy(d, self.pool) };
        result
    }

    /// # Safety
    /// No submission of this worker may be pending.
    unsafe fn destroy(self) {
        let d = &self.device;
        // SAFETY: guaranteed by the caller; null handles are ignored by Vulkan.
        unsafe {
            let _ = d.device_wait_idle();
            for b in self.buffers {
                d.destroy_buffer(b, None);
            }
            d.free_memory(self.memory, None);
            d.destroy_fence(self.fence, None);
            d.destroy_command_pool(self.pool, None);
            d.destroy_device(None);
        }
    }
}

/// What one warm-up compile creates.
#[derive(Default)]
struct Scratch {
    set_layout: vk::DescriptorSetLayout,
    layout: vk::PipelineLayout,
    pipeline: vk::Pipeline,
    desc_pool: vk::DescriptorPool,
    views: Vec<vk::BufferView>,
    cmd: vk::CommandBuffer,
}

impl Scratch {
    /// # Safety
    /// Nothing here may be in use by the device.
    unsafe fn destroy(self, d: &ash::Device, pool: vk::CommandPool) {
        // SAFETY: guaranteed by the caller; null handles are ignored by Vulkan.
        unsafe {
            if self.cmd != vk::CommandBuffer::null() {
                d.free_command_buffers(pool, &[self.cmd]);
            }
            d.destroy_descriptor_pool(self.desc_pool, None);
            for v in self.views {
                d.destroy_buffer_view(v, None);
            }
            d.destroy_pipeline(self.pipeline, None);
            d.destroy_pipeline_layout(self.layout, None);
            d.destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}
