//! Host <-> device transfers through staging buffers, and poisoning of outputs.

use crate::context::Context;
use crate::error::{invalid, Result};
use crate::memory::{DType, Location, Tensor};

/// NaN bit pattern written over outputs before a kernel runs, so unwritten elements fail.
pub const POISON_F32: u32 = 0x7FC0_DEAD;

impl Context {
    /// Uploads f32 data into a new device-local tensor.
    pub fn upload(&self, data: &[f32], shape: &[usize], label: &str) -> Result<Tensor> {
        let n: usize = shape.iter().product();
        if n != data.len() {
            return Err(invalid!("upload `{label}`: {} values for shape {shape:?} ({n} elements)", data.len()));
        }
        let t = self.tensor(shape, DType::F32, label)?;
        self.write(&t, data)?;
        Ok(t)
    }

    /// Overwrites an f32 tensor with host data.
    pub fn write(&self, t: &Tensor, data: &[f32]) -> Result<()> {
        t.expect_f32_len(data.len())?;
        self.stage_in(t, data.len(), |bytes| {
            for (chunk, v) in bytes.chunks_exact_mut(4).zip(data) {
                chunk.copy_from_slice(&v.to_ne_bytes());
            }
        })
    }

    /// Uploads 32-bit words (bit sets such as attention masks) into a new u32 tensor.
    pub fn upload_u32(&self, data: &[u32], shape: &[usize], label: &str) -> Result<Tensor> {
        let n: usize = shape.iter().product();
        if n != data.len() {
            return Err(invalid!("upload `{label}`: {} values for shape {shape:?} ({n} elements)", data.len()));
        }
        let t = self.tensor(shape, DType::U32, label)?;
        self.stage_in(&t, n, |bytes| {
            for (chunk, v) in bytes.chunks_exact_mut(4).zip(data) {
                chunk.copy_from_slice(&v.to_ne_bytes());
            }
        })?;
        Ok(t)
    }

    /// Uploads many f32 tensors into ONE device buffer (each at an offset aligned for storage
    /// and texel bindings) with one staging copy: model weights in one allocation.
    pub fn upload_packed(&self, parts: &[(&[f32], &[usize], &str)], label: &str) -> Result<Vec<Tensor>> {
        self.upload_packed_f16(parts, &vec![false; parts.len()], label)
    }

    /// As `upload_packed`, storing the parts flagged in `f16` as f16 (rounded to nearest
    /// even; DType::F16 tensors, for kernels that read them through texel buffers).
    pub fn upload_packed_f16(
        &self,
        parts: &[(&[f32], &[usize], &str)],
        f16: &[bool],
        label: &str,
    ) -> Result<Vec<Tensor>> {
        let info = self.info();
        if f16.len() != parts.len() {
            return Err(invalid!("upload `{label}`: {} f16 flags for {} parts", f16.len(), parts.len()));
        }
        if let Some(i) = f16.iter().position(|&h| h).filter(|_| !info.texel_f16) {
            return Err(crate::Error::Unsupported(format!(
                "upload `{}`: {} has no 16-bit float texel buffers for f16 weights",
                parts[i].2, info.name
            )));
        }
        let align = info.min_storage_buffer_offset_alignment.max(info.min_texel_buffer_offset_alignment).max(16);
        let mut offsets = Vec::with_capacity(parts.len());
        let mut total = 0u64;
        for ((data, shape, name), &half) in parts.iter().zip(f16) {
            let n: usize = shape.iter().product();
            if n != data.len() {
                return Err(invalid!("upload `{name}`: {} values for shape {shape:?} ({n} elements)", data.len()));
            }
            offsets.push(total);
            total = (total + (n as u64 * if half { 2 } else { 4 }).max(16)).next_multiple_of(align);
        }
        let buffer = self.buffer(total.max(16), Location::Device, label)?;
        let staging = self.buffer(total.max(16), Location::Upload, &format!("{label} (upload)"))?;
        staging.with_mapped(|bytes| {
            for (((data, _, _), &off), &half) in parts.iter().zip(&offsets).zip(f16) {
                if half {
                    for (chunk, &v) in bytes[off as usize..].chunks_exact_mut(2).zip(data.iter()) {
                        chunk.copy_from_slice(&crate::half::f32_to_f16(v).to_ne_bytes());
                    }
                } else {
                    for (chunk, v) in bytes[off as usize..].chunks_exact_mut(4).zip(data.iter()) {
                        chunk.copy_from_slice(&v.to_ne_bytes());
                    }
                }
            }
        })?;
        let mut rec = self.recorder("upload packed");
        rec.copy(&staging.view(), &buffer.view())?;
        rec.finish()?.run()?;
        Ok(parts
            .iter()
            .zip(&offsets)
            .zip(f16)
            .map(|(((data, shape, _), &off), &half)| {
                let dtype = if half { DType::F16 } else { DType::F32 };
                Tensor {
                    view: crate::memory::BufferView {
                        buffer: buffer.clone(),
                        offset: off,
                        size: (data.len() as u64 * dtype.size()).max(16),
                        f16: half,
                    },
                    shape: shape.to_vec(),
                    dtype,
                }
            })
            .collect())
    }

    /// Overwrites a u32 tensor with host words.
    pub fn upload_u32_into(&self, t: &Tensor, data: &[u32]) -> Result<()> {
        if t.dtype != DType::U32 || t.len() != data.len() {
            return Err(invalid!(
                "write `{}`: {} words for a {:?} tensor of {}",
                t.label(),
                data.len(),
                t.dtype,
                t.len()
            ));
        }
        self.stage_in(t, data.len(), |bytes| {
            for (chunk, v) in bytes.chunks_exact_mut(4).zip(data) {
                chunk.copy_from_slice(&v.to_ne_bytes());
            }
        })
    }

    /// Reads an f32 tensor back to the host.
    pub fn read(&self, t: &Tensor) -> Result<Vec<f32>> {
        if t.dtype != DType::F32 {
            return Err(invalid!("read `{}`: expected an f32 tensor, found {:?}", t.label(), t.dtype));
        }
        self.stage_out(t, |bytes| bytes.chunks_exact(4).map(|c| f32::from_ne_bytes([c[0], c[1], c[2], c[3]])).collect())
    }

    /// Reads a u32 tensor back to the host.
    pub fn read_u32(&self, t: &Tensor) -> Result<Vec<u32>> {
        if t.dtype != DType::U32 {
            return Err(invalid!("read `{}`: expected a u32 tensor, found {:?}", t.label(), t.dtype));
        }
        self.stage_out(t, |bytes| bytes.chunks_exact(4).map(|c| u32::from_ne_bytes([c[0], c[1], c[2], c[3]])).collect())
    }

    /// Copies `n` 4-byte elements, written by `fill` into a staging buffer, to the start of `t`.
    fn stage_in(&self, t: &Tensor, n: usize, fill: impl FnOnce(&mut [u8])) -> Result<()> {
        if n == 0 {
            return Ok(());
        }
        let staging = self.buffer(t.view.size, Location::Upload, &format!("{} (upload)", t.label()))?;
        staging.with_mapped(fill)?;
        let mut rec = self.recorder("upload");
        let mut src = staging.view();
        src.size = (n * 4) as u64;
        let mut dst = t.view.clone();
        dst.size = src.size;
        rec.copy(&src, &dst)?;
        rec.finish()?.run()
    }

    /// Copies the 4-byte elements of `t` to a readback buffer and hands its bytes to `take`.
    fn stage_out<R: Default>(&self, t: &Tensor, take: impl FnOnce(&[u8]) -> R) -> Result<R> {
        let n = t.len();
        if n == 0 {
            return Ok(R::default());
        }
        let staging = self.buffer((n * 4) as u64, Location::Readback, &format!("{} (readback)", t.label()))?;
        let mut rec = self.recorder("readback");
        let mut src = t.view.clone();
        src.size = (n * 4) as u64;
        rec.copy(&src, &staging.view())?;
        rec.finish()?.run()?;
        staging.with_mapped(|bytes| take(bytes))
    }

    /// Fills a tensor with [`POISON_F32`] (NaN).
    pub fn poison(&self, t: &Tensor) -> Result<()> {
        let mut rec = self.recorder("poison");
        rec.fill(&t.view, POISON_F32)?;
        rec.finish()?.run()
    }
}

/// Small tensors rewritten before every run of a graph (a sampler's per-step values): one
/// host-visible staging buffer and one copy graph, both made once, so an update is a write into
/// mapped memory plus one submission for all targets, instead of an allocation, a recording and
/// a submission per tensor.
pub struct StagedWrites {
    staging: crate::memory::Buffer,
    /// Per target: byte offset in `staging`, element count, dtype.
    slots: Vec<(u64, usize, DType)>,
    graph: crate::record::CommandGraph,
}

impl Context {
    /// Staged writes into `targets` (f32 or u32 tensors).
    pub fn staged_writes(&self, targets: &[&Tensor], label: &str) -> Result<StagedWrites> {
        let mut slots = Vec::with_capacity(targets.len());
        let mut size = 0u64;
        for t in targets {
            if !matches!(t.dtype, DType::F32 | DType::U32) || t.view.f16 {
                return Err(invalid!("staged write `{}`: only f32 and u32 tensors", t.label()));
            }
            slots.push((size, t.len(), t.dtype));
            size += (4 * t.len() as u64).next_multiple_of(16);
        }
        let staging = self.buffer(size.max(16), Location::Upload, &format!("{label} (staged)"))?;
        let mut rec = self.recorder(label);
        for (t, &(offset, n, _)) in targets.iter().zip(&slots) {
            let mut src = staging.view();
            src.offset = offset;
            src.size = 4 * n as u64;
            let mut dst = t.view.clone();
            dst.size = src.size;
            rec.copy(&src, &dst)?;
        }
        Ok(StagedWrites { staging, slots, graph: rec.finish()? })
    }
}

impl StagedWrites {
    fn set(&self, i: usize, dtype: DType, words: impl ExactSizeIterator<Item = [u8; 4]>) -> Result<()> {
        let &(offset, n, want) = self.slots.get(i).ok_or_else(|| invalid!("staged write: no target {i}"))?;
        if want != dtype || words.len() != n {
            return Err(invalid!("staged write {i}: {} {dtype:?} values for {n} {want:?}", words.len()));
        }
        // The copy graph's runs wait for completion, so between runs the GPU does not read the
        // staging buffer.
        self.staging.with_mapped(|bytes| {
            let dst = &mut bytes[offset as usize..offset as usize + 4 * n];
            for (chunk, w) in dst.chunks_exact_mut(4).zip(words) {
                chunk.copy_from_slice(&w);
            }
        })
    }

    /// Sets target `i` (an f32 tensor) for the next `run`.
    pub fn set_f32(&self, i: usize, data: &[f32]) -> Result<()> {
        self.set(i, DType::F32, data.iter().map(|v| v.to_ne_bytes()))
    }

    /// Sets target `i` (a u32 tensor) for the next `run`.
    pub fn set_u32(&self, i: usize, data: &[u32]) -> Result<()> {
        self.set(i, DType::U32, data.iter().map(|v| v.to_ne_bytes()))
    }

    /// Copies every target's staged values to the device (one submission, waited for).
    pub fn run(&self) -> Result<()> {
        self.graph.run()
    }
}
