//! Parameters declared where modules are built (candle's VarBuilder is the model): a module's
//! constructor takes a [`Scope`], names each parameter with its shape (`s.push("ups").push(3)`,
//! `s.param("weight", [co, ci, 3, 3, 3], Init::FanIn(ci * 27))`) and keeps the [`Param`]
//! handle it gets back. One walk of a network's constructors yields its [`ParamList`]: the
//! expected tensors for loading, the checks for missing, unknown and mis-shaped tensors, and
//! random initialisation all come from it, so no second list of names exists.

use std::cell::RefCell;
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Display;

use lasvk_engine::Tensor;

use crate::error::{Error, Result};

/// How a random initialisation fills a parameter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Init {
    /// Uniform with variance 1 / fan-in (weights).
    FanIn(usize),
    /// Small uniform values (biases, norm shifts).
    Small,
    /// Ones (norm gains).
    One,
}

/// One declared parameter.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Spec {
    pub name: String,
    pub shape: Vec<usize>,
    pub init: Init,
}

/// A module's handle to one of its parameters.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Param {
    name: String,
}

impl Param {
    pub fn name(&self) -> &str {
        &self.name
    }
}

/// A position in a network's parameter tree; `push` descends, `param` declares.
pub struct Scope<'a> {
    prefix: String,
    list: &'a RefCell<Vec<Spec>>,
}

impl<'a> Scope<'a> {
    /// The scope one level down, `<prefix>.<part>`.
    pub fn push(&self, part: impl Display) -> Scope<'a> {
        let prefix = if self.prefix.is_empty() { part.to_string() } else { format!("{}.{part}", self.prefix) };
        Scope { prefix, list: self.list }
    }

    /// This scope's full name (labels of the nodes a module records).
    pub fn name(&self) -> &str {
        &self.prefix
    }

    /// Declares the parameter `<prefix>.<name>` with its official shape.
    pub fn param(&self, name: &str, shape: impl Into<Vec<usize>>, init: Init) -> Param {
        let full = self.push(name).prefix;
        self.list.borrow_mut().push(Spec { name: full.clone(), shape: shape.into(), init });
        Param { name: full }
    }
}

/// The parameters a network declared, in declaration order.
#[derive(Clone, Debug)]
pub struct ParamList {
    /// Names the network in errors.
    pub net: String,
    specs: Vec<Spec>,
}

/// Builds a network through `build`, collecting every parameter it declares; `net` names it
/// in errors.
pub fn declare<T>(net: &str, build: impl FnOnce(&Scope) -> Result<T>) -> Result<(T, ParamList)> {
    let list = RefCell::new(Vec::new());
    let built = build(&Scope { prefix: String::new(), list: &list })?;
    let specs = list.into_inner();
    let mut seen = BTreeSet::new();
    if let Some(dup) = specs.iter().find(|s| !seen.insert(s.name.as_str())) {
        return Err(Error::invalid(format!("{net}: parameter `{}` declared twice", dup.name)));
    }
    Ok((built, ParamList { net: net.to_string(), specs }))
}

impl ParamList {
    pub fn specs(&self) -> &[Spec] {
        &self.specs
    }

    /// (name, shape) of every parameter, in declaration order.
    pub fn shapes(&self) -> Vec<(String, Vec<usize>)> {
        self.specs.iter().map(|s| (s.name.clone(), s.shape.clone())).collect()
    }

    pub fn contains(&self, name: &str) -> bool {
        self.specs.iter().any(|s| s.name == name)
    }

    /// Checks `found` (name -> shape of what a file or checkpoint holds) against the
    /// declaration: every parameter present with its shape, nothing else; `label` turns a
    /// parameter name into the name the error shows (e.g. with the checkpoint's prefix).
    pub fn check<'n>(
        &self,
        found: impl IntoIterator<Item = (&'n str, &'n [usize])>,
        label: impl Fn(&str) -> String,
    ) -> Result<()> {
        let found: BTreeMap<&str, &[usize]> = found.into_iter().collect();
        for s in &self.specs {
            match found.get(s.name.as_str()) {
                None => return Err(Error::MissingParameter { net: self.net.clone(), name: label(&s.name) }),
                Some(&shape) if shape != s.shape.as_slice() => {
                    return Err(Error::ParameterShape {
                        net: self.net.clone(),
                        name: label(&s.name),
                        expected: s.shape.clone(),
                        found: shape.to_vec(),
                    })
                }
                Some(_) => {}
            }
        }
        self.check_known(found.keys().copied(), label)
    }

    /// Fails on the first of `names` that no parameter has.
    pub fn check_known<'n>(
        &self,
        names: impl IntoIterator<Item = &'n str>,
        label: impl Fn(&str) -> String,
    ) -> Result<()> {
        match names.into_iter().find(|n| !self.contains(n)) {
            Some(n) => Err(Error::UnknownParameter { net: self.net.clone(), name: label(n) }),
            None => Ok(()),
        }
    }

    /// Deterministic random values for every parameter (benchmarks and smoke tests: the
    /// timing does not depend on values), as a source for loading.
    pub fn random(&self, seed: u64) -> BTreeMap<String, (Vec<f32>, Vec<usize>)> {
        let mut state = seed;
        let mut next = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        };
        self.specs
            .iter()
            .map(|s| {
                let n: usize = s.shape.iter().product();
                let values = match s.init {
                    Init::FanIn(fan_in) => {
                        let scale = (3.0 / fan_in.max(1) as f32).sqrt();
                        (0..n).map(|_| scale * next()).collect()
                    }
                    Init::Small => (0..n).map(|_| 0.1 * next()).collect(),
                    Init::One => vec![1.0; n],
                };
                (s.name.clone(), (values, s.shape.clone()))
            })
            .collect()
    }
}

/// A network's parameters (and the tensors derived from them at load) on the device.
pub struct Tensors {
    net: String,
    map: BTreeMap<String, Tensor>,
}

impl Tensors {
    pub fn new(net: &str, map: BTreeMap<String, Tensor>) -> Self {
        Tensors { net: net.to_string(), map }
    }

    /// The tensor of a declared parameter.
    pub fn get(&self, p: &Param) -> Result<Tensor> {
        self.by_name(&p.name)
    }

    /// A tensor by name (derived tensors have no [`Param`]).
    pub fn by_name(&self, name: &str) -> Result<Tensor> {
        self.map
            .get(name)
            .cloned()
            .ok_or_else(|| Error::MissingParameter { net: self.net.clone(), name: name.to_string() })
    }

    /// A tensor by name, if present (optional derived tensors).
    pub fn find(&self, name: &str) -> Option<Tensor> {
        self.map.get(name).cloned()
    }

    /// Device bytes of the tensors whose names pass `pick`.
    pub fn bytes(&self, pick: impl Fn(&str) -> bool) -> u64 {
        self.map.iter().filter(|(n, _)| pick(n)).map(|(_, t)| t.view.size).sum()
    }
}
