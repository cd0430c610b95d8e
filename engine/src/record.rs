//! Recording: a [`Recorder`] collects dispatches, copies and fills as data, checking each
//! against its kernel's reflected layout and the device limits; `finish` creates the
//! pipelines (in parallel) and hands the commands to a [`CommandGraph`], which records one
//! command buffer that can be replayed any number of times.

use std::sync::Arc;

pub use crate::command_graph::CommandGraph;
use crate::context::Context;
use crate::error::{invalid, Error, Result};
use crate::kernels::{DescriptorKind, KernelId, Slot, SpecId, TexelFormat};
use crate::memory::BufferView;
use crate::pipeline::Pipeline;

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
    pub(crate) kernel: KernelId,
    pub(crate) spec: Vec<u32>,
    pub(crate) bindings: Vec<(Slot, BufferView)>,
    pub(crate) push: Vec<u8>,
    pub(crate) groups: [u32; 3],
    pub(crate) label: String,
    pub(crate) flops: u64,
    pub(crate) bytes: u64,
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
pub(crate) enum Command<P = Arc<Pipeline>> {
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
    /// Scratch buffers shared by the commands of this graph, one per name (`scratch`).
    scratch: Vec<(&'static str, crate::memory::Buffer)>,
}

impl Context {
    /// Starts recording a command graph.
    pub fn recorder(&self, label: &str) -> Recorder {
        Recorder {
            ctx: self.clone(),
            label: label.to_string(),
            commands: Vec::new(),
            timestamps: true,
            scratch: Vec::new(),
        }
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

    /// An f32 tensor of `shape` at the start of this graph's scratch buffer `name`: every op of
    /// the graph that asks for the same name gets the same memory (the buffer grows to the
    /// largest request; a smaller one already handed out stays alive with its commands). Ops
    /// use it for intermediates that live within one op, such as the Winograd conv's transformed
    /// tensors; the barriers derived from the declared accesses order the reuses.
    pub fn scratch(&mut self, name: &'static str, shape: &[usize]) -> Result<crate::memory::Tensor> {
        let bytes = (shape.iter().product::<usize>() as u64 * 4).max(16);
        let slot = self.scratch.iter().position(|(n, _)| *n == name);
        let buffer = match slot {
            Some(i) if self.scratch[i].1.size() >= bytes => self.scratch[i].1.clone(),
            _ => {
                let buffer = self.ctx.buffer(bytes, crate::memory::Location::Device, name)?;
                match slot {
                    Some(i) => self.scratch[i].1 = buffer.clone(),
                    None => self.scratch.push((name, buffer.clone())),
                }
                buffer
            }
        };
        Ok(crate::memory::Tensor {
            view: BufferView { buffer, offset: 0, size: bytes, f16: false },
            shape: shape.to_vec(),
            dtype: crate::memory::DType::F32,
        })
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
        if info.cooperative_matrix && !dev.cooperative_matrix {
            return Err(Error::Unsupported(format!(
                "{what}: needs VK_KHR_cooperative_matrix (16x16x16 f16, f32 accumulation), which {} lacks",
                dev.name
            )));
        }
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
        let mut graph = CommandGraph::empty(shared.clone(), self.label);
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
        let dispatches: Vec<&Dispatch> = self
            .commands
            .iter()
            .filter_map(|c| match c {
                Command::Dispatch { d, .. } => Some(d),
                _ => None,
            })
            .collect();
        *graph.warmup.get_mut().unwrap_or_else(|p| p.into_inner()) = shared.pipelines.warmup.plan(&shared, &dispatches);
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

/// Bytes of a texel view over `view`: whole texels; a view smaller than one texel (a dummy
/// binding of an unused input) still gets one texel, which `Context::buffer` always allocates.
pub(crate) fn texel_range(view: &BufferView, format: TexelFormat) -> u64 {
    let t = texel_size(view, format);
    (view.size / t * t).max(t)
}

/// Bytes per texel of `format` over this view: half the size for f16 views.
pub(crate) fn texel_size(view: &BufferView, format: TexelFormat) -> u64 {
    if view.f16 {
        format.size() / 2
    } else {
        format.size()
    }
}
