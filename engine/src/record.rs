//! Recording: a [`Recorder`] collects dispatches, copies and fills as data; `finish` creates
//! the pipelines, descriptor sets and timestamp queries, derives the barriers from each
//! command's declared accesses, and records one command buffer, a [`CommandGraph`] that can be
//! replayed any number of times.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use ash::vk;

use crate::context::{Context, DeviceShared};
use crate::error::{invalid, Error, Result, VkContext};
use crate::kernels::{DescriptorKind, KernelId, Slot, SpecId, TexelFormat};
use crate::memory::{Buffer, BufferView};
use crate::pipeline::{descriptor_type, Pipeline};
use crate::profile::DispatchTiming;
use crate::sync::{Barrier, BufferAccess, HazardTracker, Stage};

/// Plain data that can be sent as push constants.
///
/// # Safety
/// The type must be `#[repr(C)]` (or a primitive) with no padding bytes and no pointers.
pub unsafe trait Pod: Copy + 'static {}
// SAFETY: primitives without padding.
unsafe impl Pod for u32 {}
// SAFETY: as above.
unsafe impl Pod for i32 {}
// SAFETY: as above.
unsafe impl Pod for f32 {}
// SAFETY: as above.
unsafe impl Pod for u64 {}
// SAFETY: arrays of padding-free values have no padding.
unsafe impl<T: Pod, const N: usize> Pod for [T; N] {}

fn pod_bytes<T: Pod>(v: &T) -> Vec<u8> {
    let ptr: *const T = v;
    // SAFETY: `T: Pod` has no padding, so all `size_of::<T>()` bytes are initialised.
    unsafe { std::slice::from_raw_parts(ptr.cast::<u8>(), size_of::<T>()) }.to_vec()
}

/// One kernel dispatch, built with named slots and spec constants.
#[derive(Clone, Debug)]
pub struct Dispatch {
    kernel: KernelId,
    spec: Vec<u32>,
    bindings: Vec<(Slot, BufferView)>,
    push: Vec<u8>,
    groups: [u32; 3],
    label: String,
    flops: u64,
    bytes: u64,
}

impl Dispatch {
    /// A dispatch of `kernel` with its default spec constants and one workgroup.
    pub fn new(kernel: KernelId) -> Self {
        let info = kernel.info();
        Dispatch {
            kernel,
            spec: info.spec_constants.iter().map(|s| s.default).collect(),
            bindings: Vec::new(),
            push: Vec::new(),
            groups: [1, 1, 1],
            label: info.name.to_string(),
            flops: 0,
            bytes: 0,
        }
    }

    /// Sets a specialization constant. Panics if the kernel has no such constant: ids come
    /// from the generated `slots` modules, so a mismatch is a programming error.
    pub fn spec(mut self, id: SpecId, value: u32) -> Self {
        let info = self.kernel.info();
        let i = info.spec_index(id).unwrap_or_else(|| panic!("kernel {} has no spec constant {id:?}", info.name));
        self.spec[i] = value;
        self
    }

    /// Binds a buffer range to a slot.
    pub fn bind(mut self, slot: Slot, view: &BufferView) -> Self {
        self.bindings.push((slot, view.clone()));
        self
    }

    /// Sets the push constants.
    pub fn push<T: Pod>(mut self, value: &T) -> Self {
        self.push = pod_bytes(value);
        self
    }

    /// Sets the push constants from raw bytes (tests that dispatch every kernel generically).
    pub fn push_bytes(mut self, bytes: &[u8]) -> Self {
        self.push = bytes.to_vec();
        self
    }

    pub fn groups(mut self, x: u32, y: u32, z: u32) -> Self {
        self.groups = [x, y, z];
        self
    }

    /// Label shown in timings and traces (default: the kernel name).
    pub fn label(mut self, label: impl Into<String>) -> Self {
        self.label = label.into();
        self
    }

    /// Work done, for GFLOP/s and GB/s reports.
    pub fn cost(mut self, flops: u64, bytes: u64) -> Self {
        self.flops = flops;
        self.bytes = bytes;
        self
    }

    /// The spec values in declaration order (for workgroup-size arithmetic in ops).
    pub fn spec_values(&self) -> &[u32] {
        &self.spec
    }

    /// Workgroup size implied by the current spec values.
    pub fn local_size(&self) -> [u32; 3] {
        self.kernel.info().local_size(&self.spec)
    }
}

/// A recorded command; `P` is `()` while recording and the dispatch's pipeline once
/// [`Recorder::finish`] has made them all.
enum Command<P = Arc<Pipeline>> {
    Dispatch { d: Dispatch, pipeline: P },
    Copy { src: BufferView, dst: BufferView },
    Fill { dst: BufferView, value: u32 },
}

/// Collects commands for one command graph.
pub struct Recorder {
    ctx: Context,
    label: String,
    commands: Vec<Command<()>>,
    timestamps: bool,
}

impl Context {
    /// Starts recording a command graph.
    pub fn recorder(&self, label: &str) -> Recorder {
        Recorder { ctx: self.clone(), label: label.to_string(), commands: Vec::new(), timestamps: true }
    }
}

impl Recorder {
    /// Turns per-dispatch timestamps on or off (on by default).
    pub fn timestamps(mut self, on: bool) -> Self {
        self.timestamps = on;
        self
    }

    pub fn context(&self) -> &Context {
        &self.ctx
    }

    fn check_view(&self, v: &BufferView, what: &str) -> Result<()> {
        if !Arc::ptr_eq(&v.buffer.0.shared, &self.ctx.shared) {
            return Err(invalid!("{what}: buffer `{}` belongs to another context", v.buffer.label()));
        }
        if v.size == 0 || v.offset + v.size > v.buffer.size() {
            return Err(invalid!(
                "{what}: range {}..{} is outside buffer `{}` ({} bytes)",
                v.offset,
                v.offset + v.size,
                v.buffer.label(),
                v.buffer.size()
            ));
        }
        Ok(())
    }

    /// Adds a dispatch after checking it against the kernel's reflected layout.
    pub fn dispatch(&mut self, mut d: Dispatch) -> Result<()> {
        let info = d.kernel.info();
        let dev = &self.ctx.shared.info;
        let what = format!("dispatch `{}` ({})", d.label, info.name);
        d.bindings.sort_by_key(|(s, _)| *s);
        let bound: Vec<u32> = d.bindings.iter().map(|(s, _)| s.0).collect();
        let declared: Vec<u32> = info.bindings.iter().map(|b| b.binding).collect();
        if bound != declared {
            return Err(invalid!("{what}: bindings {bound:?} bound, kernel declares {declared:?}"));
        }
        for (slot, view) in &d.bindings {
            self.check_view(view, &what)?;
            if view.offset % dev.min_storage_buffer_offset_alignment != 0 {
                return Err(invalid!(
                    "{what}: binding {} offset {} is not a multiple of {}",
                    slot.0,
                    view.offset,
                    dev.min_storage_buffer_offset_alignment
                ));
            }
            let kind = info.bindings.iter().find(|b| b.binding == slot.0).map(|b| b.kind);
            if let Some(DescriptorKind::Texel(format)) = kind {
                if view.offset % dev.min_texel_buffer_offset_alignment != 0 {
                    return Err(invalid!(
                        "{what}: texel binding {} offset {} is not a multiple of {}",
                        slot.0,
                        view.offset,
                        dev.min_texel_buffer_offset_alignment
                    ));
                }
                if view.f16 && !matches!(format, TexelFormat::R32F | TexelFormat::Rgba32F) {
                    return Err(invalid!(
                        "{what}: binding {} (`{}`) holds f16 values; this kernel reads integer texels",
                        slot.0,
                        view.buffer.label()
                    ));
                }
                let texel = texel_size(view, format);
                let texels = texel_range(view, format) / texel;
                if texels > u64::from(dev.max_texel_buffer_elements) || view.offset + texel > view.buffer.size() {
                    return Err(invalid!(
                        "{what}: binding {} (`{}`) needs {texels} texels, the device allows {}",
                        slot.0,
                        view.buffer.label(),
                        dev.max_texel_buffer_elements
                    ));
                }
            } else if view.f16 {
                return Err(invalid!(
                    "{what}: binding {} (`{}`) holds f16 values; this kernel reads it as 32-bit storage",
                    slot.0,
                    view.buffer.label()
                ));
            } else if view.size > u64::from(dev.max_storage_buffer_range) {
                return Err(invalid!("{what}: binding {} range {} exceeds the device limit", slot.0, view.size));
            }
        }
        if d.push.len() != info.push_constant_size as usize {
            return Err(invalid!(
                "{what}: {} push-constant bytes given, kernel declares {}",
                d.push.len(),
                info.push_constant_size
            ));
        }
        for (i, &g) in d.groups.iter().enumerate() {
            if g == 0 || g > dev.max_workgroup_count[i] {
                return Err(invalid!(
                    "{what}: {g} workgroups in dimension {i} (device allows 1..={})",
                    dev.max_workgroup_count[i]
                ));
            }
        }
        let local = d.local_size();
        let invocations: u64 = local.iter().map(|&v| u64::from(v)).product();
        if invocations == 0
            || invocations > u64::from(dev.max_workgroup_invocations)
            || local.iter().zip(dev.max_workgroup_size).any(|(&l, m)| l > m)
        {
            return Err(invalid!("{what}: workgroup size {local:?} exceeds the device limits"));
        }
        if d.spec.len() != info.spec_constants.len() {
            return Err(invalid!(
                "{what}: {} specialization values given, {} declared",
                d.spec.len(),
                info.spec_constants.len()
            ));
        }
        self.commands.push(Command::Dispatch { d, pipeline: () });
        Ok(())
    }

    /// Copies `src` into `dst` (same size).
    pub fn copy(&mut self, src: &BufferView, dst: &BufferView) -> Result<()> {
        self.check_view(src, "copy source")?;
        self.check_view(dst, "copy destination")?;
        if src.size != dst.size {
            return Err(invalid!("copy: {} bytes into {} bytes", src.size, dst.size));
        }
        self.commands.push(Command::Copy { src: src.clone(), dst: dst.clone() });
        Ok(())
    }

    /// Fills `dst` with a repeated 32-bit pattern (offset and size multiples of 4).
    pub fn fill(&mut self, dst: &BufferView, value: u32) -> Result<()> {
        self.check_view(dst, "fill")?;
        if !dst.offset.is_multiple_of(4) || !dst.size.is_multiple_of(4) {
            return Err(invalid!("fill `{}`: offset and size must be multiples of 4", dst.buffer.label()));
        }
        self.commands.push(Command::Fill { dst: dst.clone(), value });
        Ok(())
    }

    /// Records the command buffer.
    pub fn finish(self) -> Result<CommandGraph> {
        let shared = self.ctx.shared.clone();
        let mut graph = CommandGraph {
            shared: shared.clone(),
            label: self.label,
            pool: vk::CommandPool::null(),
            cmd: vk::CommandBuffer::null(),
            desc_pool: vk::DescriptorPool::null(),
            buffer_views: Vec::new(),
            query_pool: vk::QueryPool::null(),
            fence: vk::Fence::null(),
            dispatches: Vec::new(),
            barriers: 0,
            keep_buffers: Vec::new(),
            keep_pipelines: Vec::new(),
            run_lock: Mutex::new(()),
            in_flight: AtomicBool::new(false),
        };
        // Pipelines are made here, all at once, so that new ones compile in parallel.
        let keys: Vec<(KernelId, &[u32])> = self
            .commands
            .iter()
            .filter_map(|c| match c {
                Command::Dispatch { d, .. } => Some((d.kernel, d.spec.as_slice())),
                _ => None,
            })
            .collect();
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let mut pipelines = shared.pipelines.get_many(&shared.device, &keys, threads)?.into_iter();
        let commands: Vec<Command> = self
            .commands
            .into_iter()
            .map(|c| match c {
                Command::Dispatch { d, .. } => {
                    Command::Dispatch { d, pipeline: pipelines.next().expect("one pipeline per dispatch") }
                }
                Command::Copy { src, dst } => Command::Copy { src, dst },
                Command::Fill { dst, value } => Command::Fill { dst, value },
            })
            .collect();
        // On error `graph` drops and destroys whatever was created so far.
        graph.build(commands, self.timestamps)?;
        Ok(graph)
    }
}

/// What the profiler knows about one recorded dispatch.
#[derive(Clone, Debug)]
pub(crate) struct DispatchRecord {
    pub(crate) label: String,
    pub(crate) kernel: KernelId,
    pub(crate) flops: u64,
    pub(crate) bytes: u64,
    /// Timestamp queries bounding the dispatch: the previous command's end, and its own.
    pub(crate) queries: [u32; 2],
}

/// A recorded command buffer with everything it references. Replay with [`CommandGraph::run`].
/// It holds every buffer and pipeline it uses, so none can be freed while it exists, and it
/// waits for its own submission before it is destroyed.
pub struct CommandGraph {
    shared: Arc<DeviceShared>,
    label: String,
    pool: vk::CommandPool,
    cmd: vk::CommandBuffer,
    desc_pool: vk::DescriptorPool,
    /// Views of the texel-buffer bindings, destroyed with the graph.
    buffer_views: Vec<vk::BufferView>,
    query_pool: vk::QueryPool,
    fence: vk::Fence,
    pub(crate) dispatches: Vec<DispatchRecord>,
    barriers: usize,
    keep_buffers: Vec<Buffer>,
    keep_pipelines: Vec<Arc<Pipeline>>,
    run_lock: Mutex<()>,
    in_flight: AtomicBool,
}

fn memory_barrier(device: &ash::Device, cmd: vk::CommandBuffer, b: Barrier) {
    let mb = [vk::MemoryBarrier::default().src_access_mask(b.src_access).dst_access_mask(b.dst_access)];
    // SAFETY: `cmd` is in the recording state.
    unsafe { device.cmd_pipeline_barrier(cmd, b.src_stage, b.dst_stage, vk::DependencyFlags::empty(), &mb, &[], &[]) };
}

impl CommandGraph {
    fn build(&mut self, commands: Vec<Command>, timestamps: bool) -> Result<()> {
        let device = &self.shared.device.clone();
        let n_dispatch = commands.iter().filter(|c| matches!(c, Command::Dispatch { .. })).count() as u32;
        let timestamps = timestamps && n_dispatch > 0 && self.shared.info.timestamp_valid_bits > 0;
        // Chained timestamps: one at the start and one after every command, so each dispatch
        // runs from the previous command's end to its own end (its barrier wait and launch
        // included) and the dispatches tile the command buffer's execution. Two per dispatch
        // left the launches and barrier waits unaccounted: on lavapipe about 30 us a dispatch,
        // much of it the timestamps' own cost (`cargo bench --bench sparse -- --overhead`).
        let n_queries = 1 + commands.len() as u32;

        // SAFETY (whole function): every handle is created on `device` and owned by `self`,
        // which destroys it in Drop; recording calls happen between begin and end.
        #[allow(clippy::undocumented_unsafe_blocks)]
        unsafe {
            self.pool = device
                .create_command_pool(
                    &vk::CommandPoolCreateInfo::default().queue_family_index(self.shared.queue_family),
                    None,
                )
                .call("vkCreateCommandPool")?;
            self.cmd = device
                .allocate_command_buffers(
                    &vk::CommandBufferAllocateInfo::default()
                        .command_pool(self.pool)
                        .level(vk::CommandBufferLevel::PRIMARY)
                        .command_buffer_count(1),
                )
                .call("vkAllocateCommandBuffers")?[0];
            self.fence = device.create_fence(&vk::FenceCreateInfo::default(), None).call("vkCreateFence")?;

            let mut counts: Vec<(vk::DescriptorType, u32)> = Vec::new();
            for c in &commands {
                if let Command::Dispatch { d, .. } = c {
                    for b in d.kernel.info().bindings {
                        let ty = descriptor_type(b.kind);
                        match counts.iter_mut().find(|(t, _)| *t == ty) {
                            Some((_, n)) => *n += 1,
                            None => counts.push((ty, 1)),
                        }
                    }
                }
            }
            let mut sets = Vec::new();
            if n_dispatch > 0 {
                let sizes: Vec<vk::DescriptorPoolSize> = counts
                    .iter()
                    .map(|&(ty, descriptor_count)| vk::DescriptorPoolSize { ty, descriptor_count })
                    .collect();
                self.desc_pool = device
                    .create_descriptor_pool(
                        &vk::DescriptorPoolCreateInfo::default().max_sets(n_dispatch).pool_sizes(&sizes),
                        None,
                    )
                    .call("vkCreateDescriptorPool")?;
                let layouts: Vec<vk::DescriptorSetLayout> = commands
                    .iter()
                    .filter_map(|c| match c {
                        Command::Dispatch { pipeline, .. } => Some(pipeline.layout.set_layout),
                        _ => None,
                    })
                    .collect();
                sets = device
                    .allocate_descriptor_sets(
                        &vk::DescriptorSetAllocateInfo::default().descriptor_pool(self.desc_pool).set_layouts(&layouts),
                    )
                    .call("vkAllocateDescriptorSets")?;
                // (set, binding, kind, buffer info, texel view); the infos must outlive `writes`.
                let mut infos = Vec::new();
                let mut dispatch_index = 0;
                for c in &commands {
                    if let Command::Dispatch { d, .. } = c {
                        for (slot, view) in &d.bindings {
                            let kind = d.kernel.info().bindings.iter().find(|b| b.binding == slot.0).map(|b| b.kind);
                            let kind = kind.unwrap_or(DescriptorKind::Storage);
                            let texel = match kind {
                                DescriptorKind::Texel(format) => {
                                    let range = texel_range(view, format);
                                    let info = vk::BufferViewCreateInfo::default()
                                        .buffer(view.raw())
                                        .format(vk_format(format, view.f16))
                                        .offset(view.offset)
                                        .range(range);
                                    let v = device.create_buffer_view(&info, None).call("vkCreateBufferView")?;
                                    self.buffer_views.push(v);
                                    [v]
                                }
                                _ => [vk::BufferView::null()],
                            };
                            infos.push((
                                dispatch_index,
                                slot.0,
                                kind,
                                [vk::DescriptorBufferInfo {
                                    buffer: view.raw(),
                                    offset: view.offset,
                                    range: view.size,
                                }],
                                texel,
                            ));
                        }
                        dispatch_index += 1;
                    }
                }
                let writes: Vec<vk::WriteDescriptorSet> = infos
                    .iter()
                    .map(|(i, binding, kind, info, texel)| {
                        let w = vk::WriteDescriptorSet::default()
                            .dst_set(sets[*i])
                            .dst_binding(*binding)
                            .descriptor_type(descriptor_type(*kind));
                        match kind {
                            DescriptorKind::Texel(_) => w.texel_buffer_view(texel),
                            _ => w.buffer_info(info),
                        }
                    })
                    .collect();
                device.update_descriptor_sets(&writes, &[]);
            }
            if timestamps {
                self.query_pool = device
                    .create_query_pool(
                        &vk::QueryPoolCreateInfo::default().query_type(vk::QueryType::TIMESTAMP).query_count(n_queries),
                        None,
                    )
                    .call("vkCreateQueryPool")?;
            }

            let cmd = self.cmd;
            device.begin_command_buffer(cmd, &vk::CommandBufferBeginInfo::default()).call("vkBeginCommandBuffer")?;
            if timestamps {
                device.cmd_reset_query_pool(cmd, self.query_pool, 0, n_queries);
            }
            // Order against earlier submissions and host writes; the tracker handles the rest.
            memory_barrier(
                device,
                cmd,
                Barrier {
                    src_stage: vk::PipelineStageFlags::ALL_COMMANDS | vk::PipelineStageFlags::HOST,
                    dst_stage: vk::PipelineStageFlags::ALL_COMMANDS,
                    src_access: vk::AccessFlags::MEMORY_WRITE | vk::AccessFlags::HOST_WRITE,
                    dst_access: vk::AccessFlags::MEMORY_READ | vk::AccessFlags::MEMORY_WRITE,
                },
            );
            let (pool, bottom) = (self.query_pool, vk::PipelineStageFlags::BOTTOM_OF_PIPE);
            let mut last_query = 0u32;
            let mut stamp = |cmd: vk::CommandBuffer| -> [u32; 2] {
                if !timestamps {
                    return [0, 0];
                }
                let q = last_query + 1;
                device.cmd_write_timestamp(cmd, bottom, pool, q);
                last_query = q;
                [q - 1, q]
            };
            if timestamps {
                device.cmd_write_timestamp(cmd, bottom, pool, 0);
            }
            let mut tracker = HazardTracker::default();
            let mut dispatch_index = 0u32;
            for c in commands {
                match c {
                    Command::Dispatch { d, pipeline } => {
                        let info = d.kernel.info();
                        let accesses: Vec<BufferAccess> = d
                            .bindings
                            .iter()
                            .map(|(slot, view)| {
                                let b =
                                    info.bindings.iter().find(|b| b.binding == slot.0).expect("checked in dispatch");
                                BufferAccess { buffer: view.raw(), range: view.range(), write: b.access.writes() }
                            })
                            .collect();
                        if let Some(b) = tracker.command(&accesses, Stage::Compute) {
                            memory_barrier(device, cmd, b);
                            self.barriers += 1;
                        }
                        device.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, pipeline.raw);
                        device.cmd_bind_descriptor_sets(
                            cmd,
                            vk::PipelineBindPoint::COMPUTE,
                            pipeline.layout.pipeline_layout,
                            0,
                            &[sets[dispatch_index as usize]],
                            &[],
                        );
                        if !d.push.is_empty() {
                            device.cmd_push_constants(
                                cmd,
                                pipeline.layout.pipeline_layout,
                                vk::ShaderStageFlags::COMPUTE,
                                0,
                                &d.push,
                            );
                        }
                        device.cmd_dispatch(cmd, d.groups[0], d.groups[1], d.groups[2]);
                        let queries = stamp(cmd);
                        dispatch_index += 1;
                        self.keep_buffers.extend(d.bindings.iter().map(|(_, v)| v.buffer.clone()));
                        self.keep_pipelines.push(pipeline);
                        self.dispatches.push(DispatchRecord {
                            label: d.label,
                            kernel: d.kernel,
                            flops: d.flops,
                            bytes: d.bytes,
                            queries,
                        });
                    }
                    Command::Copy { src, dst } => {
                        let acc = [
                            BufferAccess { buffer: src.raw(), range: src.range(), write: false },
                            BufferAccess { buffer: dst.raw(), range: dst.range(), write: true },
                        ];
                        if let Some(b) = tracker.command(&acc, Stage::Transfer) {
                            memory_barrier(device, cmd, b);
                            self.barriers += 1;
                        }
                        let region =
                            [vk::BufferCopy { src_offset: src.offset, dst_offset: dst.offset, size: src.size }];
                        device.cmd_copy_buffer(cmd, src.raw(), dst.raw(), &region);
                        stamp(cmd);
                        self.keep_buffers.push(src.buffer);
                        self.keep_buffers.push(dst.buffer);
                    }
                    Command::Fill { dst, value } => {
                        let acc = [BufferAccess { buffer: dst.raw(), range: dst.range(), write: true }];
                        if let Some(b) = tracker.command(&acc, Stage::Transfer) {
                            memory_barrier(device, cmd, b);
                            self.barriers += 1;
                        }
                        device.cmd_fill_buffer(cmd, dst.raw(), dst.offset, dst.size, value);
                        stamp(cmd);
                        self.keep_buffers.push(dst.buffer);
                    }
                }
            }
            // Make every write visible to the host (mapped readback buffers).
            memory_barrier(
                device,
                cmd,
                Barrier {
                    src_stage: vk::PipelineStageFlags::ALL_COMMANDS,
                    dst_stage: vk::PipelineStageFlags::HOST,
                    src_access: vk::AccessFlags::MEMORY_WRITE,
                    dst_access: vk::AccessFlags::HOST_READ,
                },
            );
            device.end_command_buffer(cmd).call("vkEndCommandBuffer")?;
        }
        self.keep_buffers.sort_by_key(|b| Arc::as_ptr(&b.0) as usize);
        self.keep_buffers.dedup_by_key(|b| Arc::as_ptr(&b.0) as usize);
        Ok(())
    }

    /// Submits the graph and waits for it to finish.
    pub fn run(&self) -> Result<()> {
        let t0 = std::time::Instant::now();
        self.submit_and_wait()?;
        let wall_ns = t0.elapsed().as_nanos() as f64;
        let observer = self.shared.run_observer.lock().unwrap_or_else(|p| p.into_inner()).clone();
        if let Some(observe) = observer {
            observe(self, wall_ns);
        }
        Ok(())
    }

    fn submit_and_wait(&self) -> Result<()> {
        let _running = self.run_lock.lock().unwrap_or_else(|p| p.into_inner());
        let device = &self.shared.device;
        let cmds = [self.cmd];
        let submit = [vk::SubmitInfo::default().command_buffers(&cmds)];
        // SAFETY: the fence is unsignalled (created so, and reset after each wait); the command
        // buffer is not pending (runs are serialised by `run_lock` and each waits).
        unsafe {
            let queue = self.shared.queue.lock().unwrap_or_else(|p| p.into_inner());
            device.queue_submit(*queue, &submit, self.fence).call("vkQueueSubmit")?;
        }
        self.in_flight.store(true, Ordering::SeqCst);
        // SAFETY: waits on our own fence, then resets it for the next run.
        let waited = unsafe { device.wait_for_fences(&[self.fence], true, u64::MAX) };
        if let Err(result) = waited {
            return Err(Error::Vulkan { call: "vkWaitForFences", result });
        }
        self.in_flight.store(false, Ordering::SeqCst);
        // SAFETY: the fence is signalled and not in use.
        unsafe { device.reset_fences(&[self.fence]) }.call("vkResetFences")?;
        Ok(())
    }

    /// Label given to the recorder.
    pub fn label(&self) -> &str {
        &self.label
    }

    /// Number of pipeline barriers the tracker inserted between commands.
    pub fn barrier_count(&self) -> usize {
        self.barriers
    }

    /// Number of dispatches.
    pub fn dispatch_count(&self) -> usize {
        self.dispatches.len()
    }

    /// GPU time of every dispatch of the last run (empty without timestamps).
    pub fn timings(&self) -> Result<Vec<DispatchTiming>> {
        if self.query_pool == vk::QueryPool::null() {
            return Ok(Vec::new());
        }
        let _running = self.run_lock.lock().unwrap_or_else(|p| p.into_inner());
        let n_queries = self.dispatches.last().map_or(0, |d| d.queries[1] as usize + 1);
        let mut raw = vec![0u64; n_queries];
        // SAFETY: the pool has exactly this many queries, all written by the last run (waited).
        unsafe {
            self.shared.device.get_query_pool_results(
                self.query_pool,
                0,
                &mut raw,
                vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
            )
        }
        .call("vkGetQueryPoolResults")?;
        let bits = self.shared.info.timestamp_valid_bits;
        let mask = if bits >= 64 { u64::MAX } else { (1u64 << bits) - 1 };
        let period = f64::from(self.shared.info.timestamp_period);
        Ok(self
            .dispatches
            .iter()
            .map(|d| {
                let start = raw[d.queries[0] as usize] & mask;
                let end = raw[d.queries[1] as usize] & mask;
                DispatchTiming {
                    label: d.label.clone(),
                    kernel: d.kernel,
                    start_ns: start as f64 * period,
                    ns: end.wrapping_sub(start) as f64 * period,
                    flops: d.flops,
                    bytes: d.bytes,
                }
            })
            .collect())
    }
}

impl Drop for CommandGraph {
    fn drop(&mut self) {
        let device = &self.shared.device;
        // SAFETY: `run` always waits, but a failed wait may leave a submission pending: wait
        // for the queue before destroying what it may use. All handles are ours.
        unsafe {
            let _running = self.run_lock.lock().unwrap_or_else(|p| p.into_inner());
            if self.in_flight.load(Ordering::SeqCst) {
                let queue = self.shared.queue.lock().unwrap_or_else(|p| p.into_inner());
                let _ = device.queue_wait_idle(*queue);
            }
            if self.query_pool != vk::QueryPool::null() {
                device.destroy_query_pool(self.query_pool, None);
            }
            if self.desc_pool != vk::DescriptorPool::null() {
                device.destroy_descriptor_pool(self.desc_pool, None);
            }
            for v in self.buffer_views.drain(..) {
                device.destroy_buffer_view(v, None);
            }
            if self.fence != vk::Fence::null() {
                device.destroy_fence(self.fence, None);
            }
            if self.pool != vk::CommandPool::null() {
                device.destroy_command_pool(self.pool, None);
            }
        }
    }
}

/// Bytes of a texel view over `view`: whole texels; a view smaller than one texel (a dummy
/// binding of an unused input) still gets one texel, which `Context::buffer` always allocates.
fn texel_range(view: &BufferView, format: TexelFormat) -> u64 {
    let t = texel_size(view, format);
    (view.size / t * t).max(t)
}

/// Bytes per texel of `format` over this view: half the size for f16 views.
fn texel_size(view: &BufferView, format: TexelFormat) -> u64 {
    if view.f16 {
        format.size() / 2
    } else {
        format.size()
    }
}

/// The view format: f16 views of float bindings read 16-bit floats (the checks in `dispatch`
/// refuse f16 views of integer bindings).
fn vk_format(format: TexelFormat, f16: bool) -> vk::Format {
    match format {
        TexelFormat::R32F if f16 => vk::Format::R16_SFLOAT,
        TexelFormat::Rgba32F if f16 => vk::Format::R16G16B16A16_SFLOAT,
        TexelFormat::R32F => vk::Format::R32_SFLOAT,
        TexelFormat::R32I => vk::Format::R32_SINT,
        TexelFormat::R32U => vk::Format::R32_UINT,
        TexelFormat::Rgba32F => vk::Format::R32G32B32A32_SFLOAT,
        TexelFormat::Rgba32I => vk::Format::R32G32B32A32_SINT,
        TexelFormat::Rgba32U => vk::Format::R32G32B32A32_UINT,
    }
}
