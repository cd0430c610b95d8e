//! Official LAS-Diffusion checkpoints: PyTorch Lightning `.ckpt` files (a `torch.save` zip of a
//! pickle plus one file per tensor storage), read in Rust without Python. Nothing in the pickle
//! is executed: tensors are recognised by their `torch._utils._rebuild_tensor_v2` records and
//! read from the archive's storage files.

mod pickle;
mod zip;

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

pub use lasvk_engine::half::f16_to_f32;

pub use pickle::Value;

/// A checkpoint that cannot be read, with what is wrong.
#[derive(Debug)]
pub enum CheckpointError {
    Io(String),
    Truncated(&'static str),
    Format(String),
}

impl fmt::Display for CheckpointError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CheckpointError::Io(e) => write!(f, "{e}"),
            CheckpointError::Truncated(what) => write!(f, "file is truncated ({what} cut off)"),
            CheckpointError::Format(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for CheckpointError {}

type Result<T> = std::result::Result<T, CheckpointError>;

/// One tensor of the checkpoint, converted to f32, contiguous, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct CkptTensor {
    pub shape: Vec<usize>,
    pub values: Vec<f32>,
    /// Element type in the file (`FloatStorage`, `HalfStorage`, ...).
    pub storage: String,
}

/// A loaded checkpoint: the unpickled object and the archive bytes.
pub struct Checkpoint {
    bytes: Vec<u8>,
    index: zip::ZipIndex,
    root: String,
    object: Value,
}

impl Checkpoint {
    /// Reads a checkpoint file; every error starts with the path.
    pub fn open(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| CheckpointError::Io(format!("{}: {e}", path.display())))?;
        Self::from_bytes(bytes).map_err(|e| CheckpointError::Format(format!("{}: {e}", path.display())))
    }

    pub fn from_bytes(bytes: Vec<u8>) -> Result<Self> {
        let index = zip::ZipIndex::new(&bytes)?;
        let root = index
            .root()
            .ok_or_else(|| CheckpointError::Format("no data.pkl in the archive: not a torch.save file".into()))?;
        if let Some((a, b)) = index.get(&format!("{root}byteorder")) {
            if &bytes[a..b] != b"little" {
                return Err(CheckpointError::Format("big-endian checkpoints are not supported".into()));
            }
        }
        let (a, b) = index.get(&format!("{root}data.pkl")).expect("root found from data.pkl");
        let object = pickle::load(&bytes[a..b])?;
        Ok(Checkpoint { bytes, index, root, object })
    }

    /// The top-level object (a dict for Lightning checkpoints).
    pub fn object(&self) -> &Value {
        &self.object
    }

    /// `hyper_parameters`, as JSON-like values.
    pub fn hyper_parameters(&self) -> BTreeMap<String, Hyper> {
        let mut out = BTreeMap::new();
        if let Some(items) = self.object.get("hyper_parameters").and_then(|h| h.dict_items()) {
            for (k, v) in items {
                if let Some(k) = k.as_str() {
                    out.insert(k.to_string(), Hyper::from_value(&v));
                }
            }
        }
        out
    }

    /// Names of the `state_dict` entries.
    pub fn state_dict_names(&self) -> Result<Vec<String>> {
        Ok(self.state_dict()?.into_iter().filter_map(|(k, _)| k.as_str().map(str::to_string)).collect())
    }

    fn state_dict(&self) -> Result<Vec<(Value, Value)>> {
        let sd = self.object.get("state_dict").unwrap_or_else(|| self.object.clone());
        sd.dict_items().ok_or_else(|| CheckpointError::Format("no `state_dict` in the checkpoint".into()))
    }

    /// Every state_dict tensor whose name starts with `prefix`, with the prefix removed.
    pub fn tensors(&self, prefix: &str) -> Result<BTreeMap<String, CkptTensor>> {
        let mut out = BTreeMap::new();
        for (k, v) in self.state_dict()? {
            let Some(name) = k.as_str().and_then(|n| n.strip_prefix(prefix)) else { continue };
            let t = self.tensor(&v).map_err(|e| CheckpointError::Format(format!("tensor `{prefix}{name}`: {e}")))?;
            out.insert(name.to_string(), t);
        }
        Ok(out)
    }

    /// Decodes a `_rebuild_tensor_v2` (or `_rebuild_parameter`) record.
    fn tensor(&self, v: &Value) -> Result<CkptTensor> {
        let bad = |what: &str| CheckpointError::Format(format!("unexpected tensor record ({what})"));
        let Value::Call(func, args, _) = v else { return Err(bad("not a reduce")) };
        let Value::Global(module, name) = func.as_ref() else { return Err(bad("no global")) };
        let Value::Tuple(args) = args.as_ref() else { return Err(bad("arguments")) };
        match (module.as_str(), name.as_str()) {
            ("torch._utils", "_rebuild_parameter") => {
                return self.tensor(args.first().ok_or_else(|| bad("parameter"))?)
            }
            ("torch._utils", "_rebuild_tensor_v2") | ("torch._utils", "_rebuild_tensor") => {}
            _ => return Err(bad(&format!("{module}.{name}"))),
        }
        let [storage, offset, size, stride, ..] = &args[..] else { return Err(bad("argument count")) };
        let Value::PersId(pid) = storage else { return Err(bad("storage")) };
        let Value::Tuple(pid) = pid.as_ref() else { return Err(bad("storage id")) };
        let [_, kind, key, _location, _numel] = &pid[..] else { return Err(bad("storage id length")) };
        let storage = match kind {
            Value::Global(_, n) => n.clone(),
            Value::Str(s) => s.clone(),
            _ => return Err(bad("storage type")),
        };
        let key = key.as_str().ok_or_else(|| bad("storage key"))?;
        let ints = |v: &Value| -> Result<Vec<i64>> {
            match v {
                Value::Tuple(t) => t.iter().map(|x| x.as_int().ok_or_else(|| bad("shape"))).collect(),
                _ => Err(bad("shape")),
            }
        };
        let shape: Vec<usize> = ints(size)?.into_iter().map(|v| v as usize).collect();
        let strides = ints(stride)?;
        let offset = offset.as_int().ok_or_else(|| bad("offset"))?;
        let (a, b) = self
            .index
            .get(&format!("{}data/{key}", self.root))
            .ok_or_else(|| CheckpointError::Format(format!("storage {key} missing from the archive")))?;
        let data = &self.bytes[a..b];
        let (width, decode): (usize, fn(&[u8]) -> f32) = match storage.as_str() {
            "FloatStorage" => (4, |c| f32::from_le_bytes(c.try_into().unwrap())),
            "DoubleStorage" => (8, |c| f64::from_le_bytes(c.try_into().unwrap()) as f32),
            "HalfStorage" => (2, |c| f16_to_f32(u16::from_le_bytes([c[0], c[1]]))),
            "BFloat16Storage" => (2, |c| f32::from_bits(u32::from(u16::from_le_bytes([c[0], c[1]])) << 16)),
            other => return Err(CheckpointError::Format(format!("element type {other} is not a float type"))),
        };
        let n: usize = shape.iter().product();
        let mut values = Vec::with_capacity(n);
        let mut idx = vec![0usize; shape.len()];
        for _ in 0..n {
            let e = offset + idx.iter().zip(&strides).map(|(&i, &s)| i as i64 * s).sum::<i64>();
            let at = usize::try_from(e).map_err(|_| bad("negative index"))? * width;
            let chunk = data.get(at..at + width).ok_or(CheckpointError::Truncated("tensor storage"))?;
            values.push(decode(chunk));
            for d in (0..shape.len()).rev() {
                idx[d] += 1;
                if idx[d] < shape[d] {
                    break;
                }
                idx[d] = 0;
            }
        }
        Ok(CkptTensor { shape, values, storage })
    }
}

/// A hyper-parameter value, JSON-like.
#[derive(Clone, Debug, PartialEq)]
pub enum Hyper {
    Null,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    List(Vec<Hyper>),
    Map(BTreeMap<String, Hyper>),
    /// Anything else (an object), by its type name.
    Other(String),
}

impl Hyper {
    fn from_value(v: &Value) -> Hyper {
        match v {
            Value::None => Hyper::Null,
            Value::Bool(b) => Hyper::Bool(*b),
            Value::Int(i) => Hyper::Int(*i),
            Value::Float(f) => Hyper::Float(*f),
            Value::Str(s) => Hyper::Str(s.clone()),
            Value::Tuple(t) => Hyper::List(t.iter().map(Hyper::from_value).collect()),
            Value::List(l) => Hyper::List(l.borrow().iter().map(Hyper::from_value).collect()),
            other => match other.dict_items() {
                Some(items) => Hyper::Map(
                    items.iter().filter_map(|(k, v)| Some((k.as_str()?.to_string(), Hyper::from_value(v)))).collect(),
                ),
                None => Hyper::Other(match other {
                    Value::Global(m, n) => format!("{m}.{n}"),
                    Value::Call(f, ..) | Value::Build(f, _) => match f.as_ref() {
                        Value::Global(m, n) => format!("{m}.{n}(...)"),
                        _ => "object".into(),
                    },
                    _ => "object".into(),
                }),
            },
        }
    }

    /// JSON text.
    pub fn to_json(&self) -> String {
        match self {
            Hyper::Null => "null".into(),
            Hyper::Bool(b) => b.to_string(),
            Hyper::Int(i) => i.to_string(),
            Hyper::Float(f) if f.is_finite() => format!("{f:?}"),
            Hyper::Float(_) => "null".into(),
            Hyper::Str(s) | Hyper::Other(s) => json_string(s),
            Hyper::List(l) => format!("[{}]", l.iter().map(Hyper::to_json).collect::<Vec<_>>().join(",")),
            Hyper::Map(m) => {
                format!(
                    "{{{}}}",
                    m.iter().map(|(k, v)| format!("{}:{}", json_string(k), v.to_json())).collect::<Vec<_>>().join(",")
                )
            }
        }
    }
}

/// A JSON string literal.
pub fn json_string(s: &str) -> String {
    let mut out = String::from('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}
