//! Loading a network's parameters: every expected tensor fetched by name from a source,
//! checked (present, shape, finite) with errors naming the tensor, and uploaded into one device
//! allocation.

use std::collections::BTreeMap;

use lasvk_engine::{Context, Error, Result, Tensor};

/// Uploads `expected` (name, shape) from `source` (name -> (values, shape)); `net` names the
/// network in errors; `device_shape` may change the shape the kernels see (same element count).
pub fn load_parameters(
    ctx: &Context,
    net: &str,
    expected: Vec<(String, Vec<usize>)>,
    mut source: impl FnMut(&str) -> Option<(Vec<f32>, Vec<usize>)>,
    device_shape: impl Fn(&str, Vec<usize>) -> Vec<usize>,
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
    let uploaded = ctx.upload_packed(&refs, &format!("{net} weights"))?;
    Ok(parts.into_iter().map(|(n, _, _)| n).zip(uploaded).collect())
}
