//! Loading a network's parameters: every expected tensor fetched by name from a source,
//! checked (present, shape, finite) with errors naming the tensor, and uploaded into one device
//! allocation.

use std::collections::BTreeMap;

use lasvk_engine::{Context, Error, Result, Tensor};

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
    pub fn parse(s: &str) -> std::result::Result<Self, String> {
        match s {
            "f32" => Ok(Precision::F32),
            "f16" => Ok(Precision::F16),
            _ => Err(format!("unknown precision `{s}` (valid: f32, f16)")),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F16 => "f16",
        }
    }
}

/// Uploads `expected` (name, shape) from `source` (name -> (values, shape)); `net` names the
/// network in errors; `device_shape` may change the shape the kernels see (same element count);
/// `conv_weight` picks, by name and device shape, the tensors stored as f16 under
/// `Precision::F16` (those only convolution kernels read).
pub fn load_parameters(
    ctx: &Context,
    net: &str,
    expected: Vec<(String, Vec<usize>)>,
    mut source: impl FnMut(&str) -> Option<(Vec<f32>, Vec<usize>)>,
    device_shape: impl Fn(&str, Vec<usize>) -> Vec<usize>,
    precision: Precision,
    conv_weight: impl Fn(&str, &[usize]) -> bool,
) -> Result<BTreeMap<String, Tensor>> {
    let mut parts: Vec<(String, Vec<usize>, Vec<f32>)> = Vec::new();
    for (name, shape) in expected {
        let (values, found) = source(&name).ok_or_else(|| Error::Invalid(format!("{net}: missing tensor `{name}`")))?;
        if found != shape {
            return Err(Error::Invalid(format!("{net}: `{name}` has shape {found:?}, expected {shape:?}")));
        }
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(Error::Invalid(format!("{net}: `{name}` element {i} is {}", values[i])));
        }
        let shape = device_shape(&name, shape);
        parts.push((name, shape, values));
    }
    let refs: Vec<(&[f32], &[usize], &str)> =
        parts.iter().map(|(n, s, v)| (v.as_slice(), s.as_slice(), n.as_str())).collect();
    let f16: Vec<bool> = parts.iter().map(|(n, s, _)| precision == Precision::F16 && conv_weight(n, s)).collect();
    let uploaded = ctx.upload_packed_f16(&refs, &f16, &format!("{net} weights"))?;
    Ok(parts.into_iter().map(|(n, _, _)| n).zip(uploaded).collect())
}
