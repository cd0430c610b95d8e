//! `torch._utils._rebuild_tensor_v2` records: validated against their storage before any
//! element is read, so a hostile record can neither index outside the storage nor make the
//! output larger than the storage it views.

use super::pickle::Value;
use super::{CheckpointError as E, CkptTensor};

/// Highest tensor rank accepted (the models use at most 5).
pub const MAX_RANK: usize = 8;

/// The parts of a tensor record.
pub struct Record<'a> {
    /// Storage type name (`FloatStorage`, ...).
    pub storage: String,
    /// The storage's key in the archive (`data/<key>`).
    pub key: &'a str,
    offset: usize,
    shape: Vec<usize>,
    strides: Vec<usize>,
}

fn bad(what: &str) -> E {
    E::Format(format!("unexpected tensor record ({what})"))
}

/// Non-negative integers of a tuple, named `what` in errors.
fn counts(v: &Value, what: &str) -> Result<Vec<usize>, E> {
    let items = v.as_tuple().ok_or_else(|| bad(what))?;
    if items.len() > MAX_RANK {
        return Err(E::Format(format!("tensor {what} has rank {}, more than {MAX_RANK}", items.len())));
    }
    items
        .iter()
        .map(|x| {
            let i = x.as_int().ok_or_else(|| bad(what))?;
            usize::try_from(i).map_err(|_| E::Format(format!("tensor {what} has a negative entry {i}")))
        })
        .collect()
}

impl<'a> Record<'a> {
    /// Reads the arguments of a `_rebuild_tensor_v2` call.
    pub fn parse(args: &'a [Value]) -> Result<Self, E> {
        let [storage, offset, size, stride, ..] = args else { return Err(bad("argument count")) };
        let Value::PersId(pid) = storage else { return Err(bad("storage")) };
        let pid = pid.items[0].as_tuple().ok_or_else(|| bad("storage id"))?;
        let [_, kind, key, _location, _numel] = pid else { return Err(bad("storage id length")) };
        let storage = match kind {
            Value::Global(_, n) => n.to_string(),
            Value::Str(s) => s.to_string(),
            _ => return Err(bad("storage type")),
        };
        let key = key.as_str().ok_or_else(|| bad("storage key"))?;
        let offset = offset.as_int().ok_or_else(|| bad("offset"))?;
        let offset =
            usize::try_from(offset).map_err(|_| E::Format(format!("tensor storage offset {offset} is negative")))?;
        let shape = counts(size, "shape")?;
        let strides = counts(stride, "strides")?;
        if strides.len() != shape.len() {
            return Err(E::Format(format!("tensor shape {shape:?} and strides {strides:?} differ in rank")));
        }
        Ok(Record { storage, key, offset, shape, strides })
    }

    /// Number of elements (checked).
    pub fn numel(&self) -> Result<usize, E> {
        self.shape
            .iter()
            .try_fold(1usize, |n, &d| n.checked_mul(d))
            .ok_or_else(|| E::Format(format!("tensor shape {:?} has more elements than memory can hold", self.shape)))
    }

    /// Decodes the tensor from its storage bytes `data`.
    pub fn decode(&self, data: &[u8]) -> Result<CkptTensor, E> {
        let (width, read): (usize, fn(&[u8]) -> f32) = match self.storage.as_str() {
            "FloatStorage" => (4, |c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])),
            "DoubleStorage" => (8, |c| f64::from_le_bytes(std::array::from_fn(|i| c[i])) as f32),
            "HalfStorage" => (2, |c| super::f16_to_f32(u16::from_le_bytes([c[0], c[1]]))),
            "BFloat16Storage" => (2, |c| f32::from_bits(u32::from(u16::from_le_bytes([c[0], c[1]])) << 16)),
            other => return Err(E::Format(format!("element type {other} is not a float type"))),
        };
        let elements = data.len() / width;
        let n = self.numel()?;
        // A tensor with more elements than its storage would have to overlap itself (stride
        // 0, an expand): parameters never do, and that bound keeps the output as small as
        // the file.
        if n > elements {
            return Err(E::Format(format!(
                "shape {:?} has {n} elements, more than its storage's {elements}",
                self.shape
            )));
        }
        if n > 0 {
            let last = self
                .shape
                .iter()
                .zip(&self.strides)
                .try_fold(self.offset, |at, (&d, &s)| (d - 1).checked_mul(s).and_then(|v| at.checked_add(v)));
            if last.is_none_or(|l| l >= elements) {
                return Err(E::Format(format!(
                    "shape {:?}, strides {:?} and offset {} address beyond the storage's {elements} elements",
                    self.shape, self.strides, self.offset
                )));
            }
        }
        let mut values = Vec::with_capacity(n);
        let mut idx = vec![0usize; self.shape.len()];
        for _ in 0..n {
            // In range: the largest index was checked above.
            let e = self.offset + idx.iter().zip(&self.strides).map(|(&i, &s)| i * s).sum::<usize>();
            values.push(read(&data[e * width..(e + 1) * width]));
            for d in (0..self.shape.len()).rev() {
                idx[d] += 1;
                if idx[d] < self.shape[d] {
                    break;
                }
                idx[d] = 0;
            }
        }
        Ok(CkptTensor { shape: self.shape.clone(), values, storage: self.storage.clone() })
    }
}
