//! GPU buffers through gpu-allocator, tensors (a buffer range with a shape and dtype), and
//! `Context`'s allocation entry points and memory accounting.

use std::sync::{Arc, Mutex};

use ash::vk;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};
use gpu_allocator::MemoryLocation;

use crate::context::{Context, DeviceShared};
use crate::error::{invalid, Error, Result, VkContext};

/// Where a buffer lives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Location {
    /// Device-local; reached by the host only through staging copies.
    Device,
    /// Host-visible, written by the host, read by the GPU (staging uploads).
    Upload,
    /// Host-visible, written by the GPU, read by the host (staging readback).
    Readback,
}

impl Location {
    fn to_allocator(self) -> MemoryLocation {
        match self {
            Location::Device => MemoryLocation::GpuOnly,
            Location::Upload => MemoryLocation::CpuToGpu,
            Location::Readback => MemoryLocation::GpuToCpu,
        }
    }
}

pub(crate) struct BufferInner {
    pub(crate) shared: Arc<DeviceShared>,
    pub(crate) raw: vk::Buffer,
    allocation: Mutex<Option<Allocation>>,
    pub(crate) size: u64,
    pub(crate) location: Location,
    pub(crate) label: String,
}

/// A Vulkan buffer with its memory. Cloning shares it; the memory is freed when the last clone
/// (including those held by recorded command graphs) is dropped.
#[derive(Clone)]
pub struct Buffer(pub(crate) Arc<BufferInner>);

impl std::fmt::Debug for Buffer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Buffer({:?}, {} bytes, {:?})", self.0.label, self.0.size, self.0.location)
    }
}

impl Buffer {
    pub(crate) fn new(shared: &Arc<DeviceShared>, size: u64, location: Location, label: &str) -> Result<Buffer> {
        if size == 0 {
            return Err(invalid!("buffer `{label}`: size must be > 0"));
        }
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER
            | vk::BufferUsageFlags::UNIFORM_BUFFER
            | vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER
            | vk::BufferUsageFlags::TRANSFER_SRC
            | vk::BufferUsageFlags::TRANSFER_DST
            // Hosts of the C ABI bind generated meshes directly.
            | vk::BufferUsageFlags::VERTEX_BUFFER
            | vk::BufferUsageFlags::INDEX_BUFFER;
        let info = vk::BufferCreateInfo::default()
            .size(crate::warmup::buffer_size(size))
            .usage(usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        let device = &shared.device;
        // SAFETY: valid device and create info.
        let raw = unsafe { device.create_buffer(&info, None) }.call("vkCreateBuffer")?;
        // SAFETY: `raw` was just created on this device.
        let requirements = unsafe { device.get_buffer_memory_requirements(raw) };
        let allocation = shared.allocator().allocate(&AllocationCreateDesc {
            name: label,
            requirements,
            location: location.to_allocator(),
            linear: true,
            allocation_scheme: AllocationScheme::GpuAllocatorManaged,
        });
        let allocation = match allocation {
            Ok(a) => a,
            Err(e) => {
                // SAFETY: the buffer is unused and unbound.
                unsafe { device.destroy_buffer(raw, None) };
                return Err(Error::Alloc(format!("`{label}` ({size} bytes, {location:?}): {e}")));
            }
        };
        // SAFETY: the allocation satisfies `requirements` and is not bound elsewhere.
        if let Err(result) = unsafe { device.bind_buffer_memory(raw, allocation.memory(), allocation.offset()) } {
            // SAFETY: unused buffer; allocation returned to the allocator.
            unsafe { device.destroy_buffer(raw, None) };
            let _ = shared.allocator().free(allocation);
            return Err(Error::Vulkan { call: "vkBindBufferMemory", result });
        }
        shared.note_alloc(allocation.size());
        Ok(Buffer(Arc::new(BufferInner {
            shared: shared.clone(),
            raw,
            allocation: Mutex::new(Some(allocation)),
            size,
            location,
            label: label.to_string(),
        })))
    }

    pub fn size(&self) -> u64 {
        self.0.size
    }

    /// The Vulkan handle, for hosts that share the device (the C ABI). It stays valid while
    /// any clone of this buffer lives.
    pub fn raw_handle(&self) -> vk::Buffer {
        self.0.raw
    }

    pub fn label(&self) -> &str {
        &self.0.label
    }

    pub fn location(&self) -> Location {
        self.0.location
    }

    /// The whole buffer as a view.
    pub fn view(&self) -> BufferView {
        BufferView { buffer: self.clone(), offset: 0, size: self.0.size, f16: false }
    }

    /// Runs `f` on the mapped bytes of a host-visible buffer. The caller must make sure the
    /// GPU is not using the buffer (every `Context::run` waits for completion).
    pub(crate) fn with_mapped<R>(&self, f: impl FnOnce(&mut [u8]) -> R) -> Result<R> {
        let mut guard = self.0.allocation.lock().unwrap_or_else(|p| p.into_inner());
        let alloc = guard.as_mut().expect("live buffer has its allocation");
        let slice =
            alloc.mapped_slice_mut().ok_or_else(|| invalid!("buffer `{}` is not host-visible", self.0.label))?;
        Ok(f(&mut slice[..self.0.size as usize]))
    }
}

impl Drop for BufferInner {
    fn drop(&mut self) {
        // Every command graph that used this buffer holds a clone and waits for its fence
        // before it drops, so the GPU is done with it here.
        // SAFETY: the buffer is no longer referenced by any pending GPU work (see above).
        unsafe { self.shared.device.destroy_buffer(self.raw, None) };
        if let Some(a) = self.allocation.lock().unwrap_or_else(|p| p.into_inner()).take() {
            self.shared.note_free(a.size());
            let _ = self.shared.allocator().free(a);
        }
    }
}

/// A byte range of a buffer, as bound to a kernel or copied.
#[derive(Clone, Debug)]
pub struct BufferView {
    pub buffer: Buffer,
    pub offset: u64,
    pub size: u64,
    /// The range holds f16 values: texel bindings read it through 16-bit float formats (the
    /// fetch still returns f32), and binding it as storage is refused.
    pub f16: bool,
}

impl BufferView {
    pub(crate) fn raw(&self) -> vk::Buffer {
        self.buffer.0.raw
    }
    pub(crate) fn range(&self) -> std::ops::Range<u64> {
        self.offset..self.offset + self.size
    }
}

/// Element type of a tensor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DType {
    F32,
    /// f16 storage: read through texel buffers (`DeviceInfo::texel_f16`), e.g. weights
    /// uploaded with `Context::upload_packed_f16`.
    F16,
    /// Bit sets (attention masks).
    U32,
}

impl DType {
    pub fn size(self) -> u64 {
        match self {
            DType::F32 => 4,
            DType::F16 => 2,
            DType::U32 => 4,
        }
    }
}

/// Columns [start, start + count) of every row of a 2-D (rows, width) tensor, where a kernel
/// reads per-sample vectors: several layers' time-MLP outputs computed by one Linear each read
/// their own columns. The count is the reader's channel count.
#[derive(Clone, Copy, Debug)]
pub struct Columns<'a> {
    pub tensor: &'a Tensor,
    pub start: usize,
}

impl<'a> From<&'a Tensor> for Columns<'a> {
    /// All of a tensor's columns, from column 0.
    fn from(tensor: &'a Tensor) -> Self {
        Columns { tensor, start: 0 }
    }
}

impl Columns<'_> {
    /// The row width, after checking that the tensor is (rows, width), f32, with `count`
    /// columns from `start`.
    pub fn width_for(&self, rows: usize, count: usize) -> Result<usize> {
        let t = self.tensor;
        match t.shape[..] {
            [r, w] if r == rows && self.start + count <= w && t.dtype == DType::F32 => Ok(w),
            _ => Err(invalid!(
                "tensor `{}` {:?} {:?}: expected ({rows}, >= {}) f32 for columns {}..{}",
                t.label(),
                t.shape,
                t.dtype,
                self.start + count,
                self.start,
                self.start + count
            )),
        }
    }
}

/// A dense, row-major tensor stored in a buffer range.
#[derive(Clone, Debug)]
pub struct Tensor {
    pub view: BufferView,
    pub shape: Vec<usize>,
    pub dtype: DType,
}

impl Tensor {
    /// Number of elements.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn label(&self) -> &str {
        self.view.buffer.label()
    }

    /// The same elements seen with another shape (same element count).
    pub fn reshape(&self, shape: &[usize]) -> Result<Tensor> {
        if shape.iter().product::<usize>() != self.len() {
            return Err(invalid!("tensor `{}`: cannot view shape {:?} as {:?}", self.label(), self.shape, shape));
        }
        Ok(Tensor { view: self.view.clone(), shape: shape.to_vec(), dtype: self.dtype })
    }

    /// Rows [start, start + count) along the first axis, sharing the buffer.
    pub fn rows(&self, start: usize, count: usize) -> Result<Tensor> {
        let total = self.shape.first().copied().unwrap_or(0);
        if count == 0 || start + count > total {
            return Err(invalid!("tensor `{}`: rows {start}..{} out of {total}", self.label(), start + count));
        }
        let row = (self.len() / total) as u64 * self.dtype.size();
        let mut shape = self.shape.clone();
        shape[0] = count;
        let view = BufferView {
            buffer: self.view.buffer.clone(),
            offset: self.view.offset + start as u64 * row,
            size: count as u64 * row,
            f16: self.view.f16,
        };
        Ok(Tensor { view, shape, dtype: self.dtype })
    }

    /// Fails unless the tensor has exactly this shape; names the tensor.
    pub fn expect_shape(&self, shape: &[usize]) -> Result<()> {
        if self.shape != shape {
            return Err(invalid!("tensor `{}`: expected shape {:?}, found {:?}", self.label(), shape, self.shape));
        }
        Ok(())
    }

    /// Fails unless the tensor has `n` float elements: f32, or f16 for the operands that
    /// kernels read through texel buffers (convolution weights).
    pub fn expect_float_len(&self, n: usize) -> Result<()> {
        if !matches!(self.dtype, DType::F32 | DType::F16) || self.len() != n {
            return Err(invalid!(
                "tensor `{}`: expected {n} f32 or f16 elements, found {} {:?} (shape {:?})",
                self.label(),
                self.len(),
                self.dtype,
                self.shape
            ));
        }
        Ok(())
    }

    /// Fails unless the tensor has `n` elements of type f32.
    pub fn expect_f32_len(&self, n: usize) -> Result<()> {
        if self.dtype != DType::F32 || self.len() != n {
            return Err(invalid!(
                "tensor `{}`: expected {n} f32 elements, found {} {:?} (shape {:?})",
                self.label(),
                self.len(),
                self.dtype,
                self.shape
            ));
        }
        Ok(())
    }
}

/// Allocation: buffers and tensors on a context's device, and its memory accounting.
impl Context {
    /// A raw buffer.
    pub fn buffer(&self, size: u64, location: Location, label: &str) -> Result<Buffer> {
        Buffer::new(&self.shared, size, location, label)
    }

    /// An uninitialised device-local tensor.
    pub fn tensor(&self, shape: &[usize], dtype: DType, label: &str) -> Result<Tensor> {
        if dtype == DType::F16 && !self.shared.info.texel_f16 {
            return Err(Error::Unsupported(format!(
                "tensor `{label}`: {} has no 16-bit float texel buffers",
                self.shared.info.name
            )));
        }
        let len: usize = shape.iter().product();
        // At least one 16-byte texel, so any tensor can back a 4-channel texel view.
        let bytes = (len as u64 * dtype.size()).max(16).next_multiple_of(4);
        let buffer = self.buffer(bytes, Location::Device, label)?;
        let view = BufferView { f16: dtype == DType::F16, ..buffer.view() };
        Ok(Tensor { view, shape: shape.to_vec(), dtype })
    }

    /// The most bytes of buffers alive at once since the context was created or
    /// `reset_peak_memory` was called.
    pub fn peak_memory(&self) -> u64 {
        self.shared.peak_bytes.load(std::sync::atomic::Ordering::SeqCst)
    }

    /// Starts a new peak-memory measurement from the bytes alive now.
    pub fn reset_peak_memory(&self) {
        use std::sync::atomic::Ordering::SeqCst;
        self.shared.peak_bytes.store(self.shared.live_bytes.load(SeqCst), SeqCst);
    }

    /// Bytes currently allocated from the device, and names of the live allocations.
    pub fn memory_report(&self) -> (u64, Vec<String>) {
        let report = self.shared.allocator().generate_report();
        let names = report.allocations.iter().map(|a| format!("`{}` ({} bytes)", a.name, a.size)).collect();
        (report.total_allocated_bytes, names)
    }
}
