//! PyTorch parity fixtures written by `tools/fixtures/make_dense_fixtures.py`: one safetensors
//! file per op family, tensors named `<case>.<name>`, case parameters in the metadata as
//! `key=value` words.

use std::collections::BTreeMap;
use std::path::PathBuf;

use safetensors::{Dtype, SafeTensors};

/// All cases of one fixture file.
pub struct Fixture {
    pub op: String,
    bytes: Vec<u8>,
    cases: BTreeMap<String, BTreeMap<String, String>>,
}

/// One case: its parameters and a handle on the file.
pub struct Case<'a> {
    pub name: String,
    params: &'a BTreeMap<String, String>,
    fixture: &'a Fixture,
}

impl Fixture {
    /// Loads `tests/fixtures/dense/<op>.safetensors` (PyTorch dense-op fixtures).
    pub fn load(op: &str) -> Fixture {
        Self::load_from("dense", "make_dense_fixtures.py", op)
    }

    /// Loads `tests/fixtures/unet/<op>.safetensors` (whole-network PyTorch fixtures).
    pub fn unet(op: &str) -> Fixture {
        Self::load_from("unet", "make_occupancy_fixtures.py", op)
    }

    /// Loads `tests/fixtures/sparse/<op>.safetensors` (ocnn fixtures).
    pub fn sparse(op: &str) -> Fixture {
        Self::load_from("sparse", "make_sparse_fixtures.py", op)
    }

    /// Loads `tests/fixtures/sketch/<op>.safetensors` (Pillow / torchvision fixtures).
    pub fn sketch(op: &str) -> Fixture {
        Self::load_from("sketch", "make_sketch_fixtures.py", op)
    }

    /// Loads `tests/fixtures/vit/<op>.safetensors` (timm fixtures).
    pub fn vit(op: &str) -> Fixture {
        Self::load_from("vit", "make_vit_fixtures.py", op)
    }

    /// Loads `tests/fixtures/checkpoint/<op>.safetensors` (references of official-format
    /// sketch checkpoints).
    pub fn checkpoint(op: &str) -> Fixture {
        Self::load_from("checkpoint", "make_official_sketch_fixtures.py", op)
    }

    /// Loads `tests/fixtures/<dir>/<op>.safetensors`; a missing file names the script that makes it.
    fn load_from(dir: &str, script: &str, op: &str) -> Fixture {
        let path =
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures").join(dir).join(format!("{op}.safetensors"));
        let bytes = std::fs::read(&path)
            .unwrap_or_else(|e| panic!("{}: {e} (regenerate with `python3 tools/fixtures/{script}`)", path.display()));
        let (_, meta) = SafeTensors::read_metadata(&bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut cases = BTreeMap::new();
        for (name, words) in meta.metadata().clone().unwrap_or_default() {
            let params = words
                .split_whitespace()
                .map(|w| {
                    let (k, v) = w.split_once('=').unwrap_or_else(|| panic!("{op}: bad parameter `{w}` in {name}"));
                    (k.to_string(), v.to_string())
                })
                .collect();
            cases.insert(name, params);
        }
        assert!(!cases.is_empty(), "{}: no cases", path.display());
        Fixture { op: op.to_string(), bytes, cases }
    }

    /// Cases in name order.
    pub fn cases(&self) -> Vec<Case<'_>> {
        self.cases.iter().map(|(name, params)| Case { name: name.clone(), params, fixture: self }).collect()
    }
}

impl Case<'_> {
    fn raw(&self, key: &str) -> Option<(Dtype, Vec<usize>, Vec<u8>)> {
        let st = SafeTensors::deserialize(&self.fixture.bytes).expect("fixture parses");
        let view = st.tensor(&format!("{}.{key}", self.name)).ok()?;
        Some((view.dtype(), view.shape().to_vec(), view.data().to_vec()))
    }

    /// Whether the case has tensor `key`.
    pub fn has(&self, key: &str) -> bool {
        self.raw(key).is_some()
    }

    /// Tensor `key` as f32 (F64 and U8 are converted) and its shape.
    pub fn tensor(&self, key: &str) -> (Vec<f32>, Vec<usize>) {
        let (dtype, shape, data) =
            self.raw(key).unwrap_or_else(|| panic!("{}/{}: no tensor `{key}`", self.fixture.op, self.name));
        let values = match dtype {
            Dtype::F32 => data.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect(),
            Dtype::F64 => data.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap()) as f32).collect(),
            Dtype::U8 => data.iter().map(|&b| f32::from(b)).collect(),
            other => panic!("{}/{}: `{key}` has unsupported dtype {other:?}", self.fixture.op, self.name),
        };
        (values, shape)
    }

    /// Tensor `key` uploaded as an f32 device tensor labelled `key`.
    pub fn upload(&self, gpu: &crate::Gpu, key: &str) -> lasvk_engine::Tensor {
        let (values, shape) = self.tensor(key);
        gpu.upload(&values, &shape, key)
    }

    /// Tensor `key` as i32 (only I32 tensors: coordinates and neighbour tables) and its shape.
    pub fn tensor_i32(&self, key: &str) -> (Vec<i32>, Vec<usize>) {
        let (dtype, shape, data) =
            self.raw(key).unwrap_or_else(|| panic!("{}/{}: no tensor `{key}`", self.fixture.op, self.name));
        assert_eq!(dtype, Dtype::I32, "{}/{}: `{key}` is not i32", self.fixture.op, self.name);
        (data.chunks_exact(4).map(|c| i32::from_le_bytes(c.try_into().unwrap())).collect(), shape)
    }

    /// (rows, 4) i32 coordinates `key` as (b, x, y, z) words.
    pub fn coords(&self, key: &str) -> Vec<[u32; 4]> {
        let (v, shape) = self.tensor_i32(key);
        assert_eq!(shape.get(1), Some(&4), "{}/{}: `{key}` is not (rows, 4)", self.fixture.op, self.name);
        v.chunks_exact(4).map(|c| [c[0] as u32, c[1] as u32, c[2] as u32, c[3] as u32]).collect()
    }

    /// Tensor `key` as f64 (only F64 tensors).
    pub fn tensor_f64(&self, key: &str) -> Vec<f64> {
        let (dtype, _, data) =
            self.raw(key).unwrap_or_else(|| panic!("{}/{}: no tensor `{key}`", self.fixture.op, self.name));
        assert_eq!(dtype, Dtype::F64, "{}/{}: `{key}` is not f64", self.fixture.op, self.name);
        data.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect()
    }

    /// Integer parameter `key`.
    pub fn usize(&self, key: &str) -> usize {
        self.param(key)
            .parse()
            .unwrap_or_else(|_| panic!("{}/{}: `{key}` is not an integer", self.fixture.op, self.name))
    }

    /// Boolean (0/1) parameter `key`.
    pub fn flag(&self, key: &str) -> bool {
        self.usize(key) != 0
    }

    /// Comma-separated list of numbers `key` ("16,8").
    pub fn f64_list(&self, key: &str) -> Vec<f64> {
        self.param(key)
            .split(',')
            .map(|v| {
                v.parse()
                    .unwrap_or_else(|_| panic!("{}/{}: `{key}` is not a list of numbers", self.fixture.op, self.name))
            })
            .collect()
    }

    /// Real parameter `key`.
    pub fn f64(&self, key: &str) -> f64 {
        self.param(key).parse().unwrap_or_else(|_| panic!("{}/{}: `{key}` is not a number", self.fixture.op, self.name))
    }

    /// Parameter `key` as text.
    pub fn param_str(&self, key: &str) -> &str {
        self.param(key)
    }

    fn param(&self, key: &str) -> &str {
        self.params.get(key).unwrap_or_else(|| panic!("{}/{}: no parameter `{key}`", self.fixture.op, self.name))
    }

    /// "op/case" for messages.
    pub fn id(&self) -> String {
        format!("{}/{}", self.fixture.op, self.name)
    }
}
