//! A recorded command buffer and what it holds: descriptor sets, texel views, chained
//! timestamp queries, and the barriers derived from each command's declared accesses. Made by
//! [`crate::Recorder::finish`]; replayed with [`CommandGraph::run`].

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use ash::vk;

use crate::context::DeviceShared;
use crate::error::{Error, Result, VkContext};
use crate::kernels::{DescriptorKind, KernelId, TexelFormat};
use crate::memory::Buffer;
use crate::pipeline::{descriptor_type, Pipeline};
use crate::profile::DispatchTiming;
use crate::record::Command;
use crate::sync::{Barrier, BufferAccess, HazardTracker, Stage};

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
    /// Pipeline variants to compile on warm-up devices before the first run (lavapipe).
    pub(crate) warmup: Mutex<crate::warmup::Pending>,
}

fn memory_barrier(device: &ash::Device, cmd: vk::CommandBuffer, b: Barrier) {
    let mb = [vk::MemoryBarrier::default().src_access_mask(b.src_access).dst_access_mask(b.dst_access)];
    // SAFETY: `cmd` is in the recording state.
    unsafe { device.cmd_pipeline_barrier(cmd, b.src_stage, b.dst_stage, vk::DependencyFlags::empty(), &mb, &[], &[]) };
}

impl CommandGraph {
    /// A graph with nothing recorded yet (`build` fills it; Drop destroys what exists).
    pub(crate) fn empty(shared: Arc<DeviceShared>, label: String) -> Self {
        CommandGraph {
            shared,
            label,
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
            warmup: Mutex::default(),
        }
    }

    pub(crate) fn build(&mut self, commands: Vec<Command>, timestamps: bool) -> Result<()> {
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
                                    let range = crate::warmup::view_range(
                                        view,
                                        format,
                                        self.shared.info.max_texel_buffer_elements,
                                    );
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
        crate::warmup::before_first_run(&self.shared, &self.warmup);
        let device = &self.shared.device;
        let cmds = [self.cmd];
        let submit = [vk::SubmitInfo::default().command_buffers(&cmds)];
        // SAFETY: the fence is unsignalled (created so, and reset after each wait); the command
        // buffer is not pending (runs are serialised by `run_lock` and each waits).
        unsafe {
            let queue = self.shared.lock_queue();
            device.queue_submit(*queue, &submit, self.fence).call("vkQueueSubmit")?;
            drop(queue);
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

    /// The kernel of every dispatch, in recording order (tests check which variant ran).
    pub fn kernels(&self) -> Vec<KernelId> {
        self.dispatches.iter().map(|d| d.kernel).collect()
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
                let _ = device.queue_wait_idle(*self.shared.lock_queue());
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

/// The view format: f16 views of float bindings read 16-bit floats (the checks in `dispatch`
/// refuse f16 views of integer bindings).
pub(crate) fn vk_format(format: TexelFormat, f16: bool) -> vk::Format {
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
