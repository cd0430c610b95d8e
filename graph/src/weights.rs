//! Loading a network's parameters: every declared tensor fetched by name from a source,
//! checked (present, shape, finite) with errors naming the tensor, and uploaded into one device
//! allocation.

use lasvk_engine::Context;

use crate::error::{Error, Result};
use crate::nn::{ParamList, Tensors};

/// How parameters are stored on the device.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Precision {
    /// Everything f32: the reference numerics.
    #[default]
    F32,
    /// Convolution weights (the bulk of every network's parameters) stored as f16 and read
    /// through 16-bit float texel buffers; arithmetic, activations, biases, norms and linears
    /// stay f32. Needs `DeviceInfo::texel_f16`.
    F16,
}

impl Precision {
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "f32" => Ok(Precision::F32),
            "f16" => Ok(Precision::F16),
            _ => {
                Err(Error::UnknownChoice { what: "precision", value: s.to_string(), choices: "valid: f32, f16".into() })
            }
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F16 => "f16",
        }
    }
}

/// Uploads every parameter `expected` declares from `source` (name -> (values, shape)),
/// checked present, of the declared shape and finite, errors naming the network and the
/// tensor; `device_layout` may change the layout the kernels see (shape and values, e.g.
/// padded conv rows); `conv_weight` picks, by name and device shape, the tensors stored as f16
/// under `Precision::F16` (those only convolution kernels read). `derive` may add tensors
/// computed from a checked one (name, shape, values as in the source), uploaded with the
/// others (e.g. the folded weights of an upsample conv).
pub fn load_parameters(
    ctx: &Context,
    expected: &ParamList,
    mut source: impl FnMut(&str) -> Option<(Vec<f32>, Vec<usize>)>,
    device_layout: impl Fn(&str, Vec<usize>, Vec<f32>) -> Result<(Vec<usize>, Vec<f32>)>,
    precision: Precision,
    conv_weight: impl Fn(&str, &[usize]) -> bool,
    derive: impl Fn(&str, &[usize], &[f32]) -> Result<Option<Derived>>,
) -> Result<Tensors> {
    let net = expected.net.as_str();
    let mut parts: Vec<(String, Vec<usize>, Vec<f32>)> = Vec::new();
    let mut derived = Vec::new();
    for spec in expected.specs() {
        let (name, shape) = (spec.name.clone(), spec.shape.clone());
        let missing = || Error::MissingParameter { net: net.to_string(), name: name.clone() };
        let (values, found) = source(&name).ok_or_else(missing)?;
        if found != shape {
            return Err(Error::ParameterShape { net: net.to_string(), name, expected: shape, found });
        }
        if let Some(index) = values.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite { net: net.to_string(), name, index, value: values[index] });
        }
        if let Some(d) = derive(&name, &shape, &values)? {
            derived.push((d.name, d.shape, d.values));
        }
        let (shape, values) = device_layout(&name, shape, values)?;
        parts.push((name, shape, values));
    }
    parts.extend(derived);
    let refs: Vec<(&[f32], &[usize], &str)> =
        parts.iter().map(|(n, s, v)| (v.as_slice(), s.as_slice(), n.as_str())).collect();
    let f16: Vec<bool> = parts.iter().map(|(n, s, _)| precision == Precision::F16 && conv_weight(n, s)).collect();
    let uploaded = ctx.upload_packed_f16(&refs, &f16, &format!("{net} weights"))?;
    Ok(Tensors::new(net, parts.into_iter().map(|(n, _, _)| n).zip(uploaded).collect()))
}

/// A tensor computed at load from a parameter, stored beside the parameters.
pub struct Derived {
    pub name: String,
    pub shape: Vec<usize>,
    pub values: Vec<f32>,
}

pub use crate::nn::StackedLinears;
