//! Official LAS-Diffusion checkpoints: PyTorch Lightning `.ckpt` files (a `torch.save` zip of a
//! pickle plus one file per tensor storage), read in Rust without Python. Nothing in the pickle
//! is executed: tensors are recognised by their `torch._utils._rebuild_tensor_v2` records and
//! read from the archive's storage files.

mod pickle;
mod tensor;
mod zip;

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

pub use lasvk_engine::half::f16_to_f32;

pub use pickle::{Value, MAX_DEPTH};
pub use tensor::MAX_RANK;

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

/// Largest checkpoint file read (the official checkpoints and ViT-H are under 4 GiB).
pub const MAX_CHECKPOINT_BYTES: u64 = 16 << 30;

/// Most hyper-parameter values read (official checkpoints have about 50); a bound because
/// shared pickle values could otherwise expand into an exponential tree.
pub const MAX_HYPER_VALUES: usize = 100_000;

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
        let bytes = lasvk_engine::files::read_limited(path, MAX_CHECKPOINT_BYTES)
            .map_err(|e| CheckpointError::Io(format!("{}: {e}", path.display())))?;
        Self::from_bytes(bytes).map_err(|e| CheckpointError::Format(format!("{}: {e}", path.display())))
    }

    pub fn from_bytes(bytes: Vec<u8>) -> Result<Self> {
        let index = zip::ZipIndex::new(&bytes)?;
        let root = index
            .root()
            .ok_or_else(|| CheckpointError::Format("no data.pkl in the archive: not a torch.save file".into()))?;
        if let Some(order) = index.read(&bytes, &format!("{root}byteorder"))? {
            if order != b"little" {
                return Err(CheckpointError::Format("big-endian checkpoints are not supported".into()));
            }
        }
        let pkl = index.read(&bytes, &format!("{root}data.pkl"))?.expect("root found from data.pkl");
        let object = pickle::load(pkl)?;
        Ok(Checkpoint { bytes, index, root, object })
    }

    /// The top-level object (a dict for Lightning checkpoints).
    pub fn object(&self) -> &Value {
        &self.object
    }

    /// `hyper_parameters`, as JSON-like values.
    pub fn hyper_parameters(&self) -> Result<BTreeMap<String, Hyper>> {
        let mut out = BTreeMap::new();
        let mut budget = MAX_HYPER_VALUES;
        if let Some(items) = self.object.get("hyper_parameters").and_then(|h| h.dict_items()) {
            for (k, v) in items {
                if let Some(k) = k.as_str() {
                    out.insert(k.to_string(), Hyper::from_value(&v, &mut budget)?);
                }
            }
        }
        Ok(out)
    }

    /// Names of the `state_dict` entries.
    pub fn state_dict_names(&self) -> Result<Vec<String>> {
        Ok(self.state_dict()?.into_iter().filter_map(|(k, _)| k.as_str().map(str::to_string)).collect())
    }

    fn state_dict(&self) -> Result<Vec<(Value, Value)>> {
        let sd = self.object.get("state_dict").unwrap_or_else(|| self.object.clone());
        sd.dict_items().ok_or_else(|| CheckpointError::Format("no `state_dict` in the checkpoint".into()))
    }

    /// Every state_dict tensor whose name starts with `prefix`, with the prefix removed. All
    /// of them together hold at most one element per byte of the file (tensors sharing a
    /// storage included), so the output stays within a few times the file size.
    pub fn tensors(&self, prefix: &str) -> Result<BTreeMap<String, CkptTensor>> {
        let mut out = BTreeMap::new();
        let mut budget = self.bytes.len();
        for (k, v) in self.state_dict()? {
            let Some(name) = k.as_str().and_then(|n| n.strip_prefix(prefix)) else { continue };
            let named = |e: CheckpointError| CheckpointError::Format(format!("tensor `{prefix}{name}`: {e}"));
            let t = self.tensor(&v, &mut budget).map_err(named)?;
            out.insert(name.to_string(), t);
        }
        Ok(out)
    }

    /// Decodes a `_rebuild_tensor_v2` (or `_rebuild_parameter`) record.
    fn tensor(&self, v: &Value, budget: &mut usize) -> Result<CkptTensor> {
        let bad = |what: &str| CheckpointError::Format(format!("unexpected tensor record ({what})"));
        let Value::Call(call) = v else { return Err(bad("not a reduce")) };
        let Value::Global(module, name) = &call.func else { return Err(bad("no global")) };
        let args = call.args.as_tuple().ok_or_else(|| bad("arguments"))?;
        match (&**module, &**name) {
            ("torch._utils", "_rebuild_parameter") => {
                return self.tensor(args.first().ok_or_else(|| bad("parameter"))?, budget)
            }
            ("torch._utils", "_rebuild_tensor_v2") | ("torch._utils", "_rebuild_tensor") => {}
            _ => return Err(bad(&format!("{module}.{name}"))),
        }
        let record = tensor::Record::parse(args)?;
        let n = record.numel()?;
        if n > *budget {
            return Err(CheckpointError::Format(format!(
                "its {n} elements exceed what the {}-byte file can hold (shared storages repeated?)",
                self.bytes.len()
            )));
        }
        *budget -= n;
        let key = record.key;
        let data = self
            .index
            .read(&self.bytes, &format!("{}data/{key}", self.root))?
            .ok_or_else(|| CheckpointError::Format(format!("storage {key} missing from the archive")))?;
        record.decode(data)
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
    /// Converts `v`, counting every value against `budget`.
    fn from_value(v: &Value, budget: &mut usize) -> Result<Hyper> {
        *budget = budget.checked_sub(1).ok_or_else(|| {
            CheckpointError::Format(format!("hyper_parameters hold more than {MAX_HYPER_VALUES} values"))
        })?;
        let list = |items: &[Value], budget: &mut usize| -> Result<Hyper> {
            Ok(Hyper::List(items.iter().map(|x| Hyper::from_value(x, budget)).collect::<Result<_>>()?))
        };
        Ok(match v {
            Value::None => Hyper::Null,
            Value::Bool(b) => Hyper::Bool(*b),
            Value::Int(i) => Hyper::Int(*i),
            Value::Float(f) => Hyper::Float(*f),
            Value::Str(s) => Hyper::Str(s.to_string()),
            Value::Tuple(t) => list(&t.items, budget)?,
            Value::List(l) => list(&l.items(), budget)?,
            other => match other.dict_items() {
                Some(items) => {
                    let mut map = BTreeMap::new();
                    for (k, v) in &items {
                        if let Some(k) = k.as_str() {
                            map.insert(k.to_string(), Hyper::from_value(v, budget)?);
                        }
                    }
                    Hyper::Map(map)
                }
                None => {
                    let callee = match other {
                        Value::Call(c) => Some(&c.func),
                        Value::Build(b) => Some(&b.items[0]),
                        _ => None,
                    };
                    Hyper::Other(match (other, callee) {
                        (Value::Global(m, n), _) => format!("{m}.{n}"),
                        (_, Some(Value::Global(m, n))) => format!("{m}.{n}(...)"),
                        _ => "object".into(),
                    })
                }
            },
        })
    }

    /// The value as JSON (non-finite floats become null, other objects their type name).
    pub fn to_value(&self) -> serde_json::Value {
        use serde_json::Value as J;
        match self {
            Hyper::Null => J::Null,
            Hyper::Bool(b) => J::Bool(*b),
            Hyper::Int(i) => J::from(*i),
            Hyper::Float(f) => serde_json::Number::from_f64(*f).map_or(J::Null, J::Number),
            Hyper::Str(s) | Hyper::Other(s) => J::String(s.clone()),
            Hyper::List(l) => J::Array(l.iter().map(Hyper::to_value).collect()),
            Hyper::Map(m) => J::Object(m.iter().map(|(k, v)| (k.clone(), v.to_value())).collect()),
        }
    }

    /// JSON text.
    pub fn to_json(&self) -> String {
        self.to_value().to_string()
    }
}

/// A JSON string literal.
pub fn json_string(s: &str) -> String {
    serde_json::Value::from(s).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hyper_parameters_as_json() {
        let map = BTreeMap::from([
            (
                "b".to_string(),
                Hyper::List(vec![Hyper::Int(-3), Hyper::Float(0.05), Hyper::Float(f64::NAN), Hyper::Null]),
            ),
            ("a \"q\"\n".to_string(), Hyper::Str("tab\there \u{1} \\".into())),
            ("c".to_string(), Hyper::Map(BTreeMap::from([("x".to_string(), Hyper::Bool(true))]))),
            ("d".to_string(), Hyper::Other("torch.float32".into())),
        ]);
        let text = Hyper::Map(map).to_json();
        assert_eq!(
            text,
            r#"{"a \"q\"\n":"tab\there \u0001 \\","b":[-3,0.05,null,null],"c":{"x":true},"d":"torch.float32"}"#
        );
        let back: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(back["b"][1], 0.05);
        assert_eq!(json_string("é\u{7f}"), "\"é\u{7f}\"");
    }
}
