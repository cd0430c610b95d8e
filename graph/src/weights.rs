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
/// network in errors; `device_layout` may change the layout the kernels see (shape and values,
/// e.g. padded conv rows);
/// `conv_weight` picks, by name and device shape, the tensors stored as f16 under
/// `Precision::F16` (those only convolution kernels read). `derive` may add tensors computed
/// from a checked one (name, shape, values as in the source), uploaded with the others (e.g. the folded
/// weights of an upsample conv).
#[allow(clippy::too_many_arguments)]
pub fn load_parameters(
    ctx: &Context,
    net: &str,
    expected: Vec<(String, Vec<usize>)>,
    mut source: impl FnMut(&str) -> Option<(Vec<f32>, Vec<usize>)>,
    device_layout: impl Fn(&str, Vec<usize>, Vec<f32>) -> Result<(Vec<usize>, Vec<f32>)>,
    precision: Precision,
    conv_weight: impl Fn(&str, &[usize]) -> bool,
    derive: impl Fn(&str, &[usize], &[f32]) -> Result<Option<Derived>>,
) -> Result<BTreeMap<String, Tensor>> {
    let mut parts: Vec<(String, Vec<usize>, Vec<f32>)> = Vec::new();
    let mut derived = Vec::new();
    for (name, shape) in expected {
        let (values, found) = source(&name).ok_or_else(|| Error::Invalid(format!("{net}: missing tensor `{name}`")))?;
        if found != shape {
            return Err(Error::Invalid(format!("{net}: `{name}` has shape {found:?}, expected {shape:?}")));
        }
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(Error::Invalid(format!("{net}: `{name}` element {i} is {}", values[i])));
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
    Ok(parts.into_iter().map(|(n, _, _)| n).zip(uploaded).collect())
}

/// A tensor computed at load from a parameter, stored beside the parameters.
pub struct Derived {
    pub name: String,
    pub shape: Vec<usize>,
    pub values: Vec<f32>,
}

/// Bytes of the tensors of `tensors` whose names pass `pick`.
pub fn tensor_bytes(tensors: &BTreeMap<String, Tensor>, pick: impl Fn(&str) -> bool) -> u64 {
    tensors.iter().filter(|(n, _)| pick(n)).map(|(_, t)| t.view.size).sum()
}

/// Several layers' Linears with the same input stacked into one: the layers `<block><suffix>`
/// (weight (C_out, IN), bias (C_out)) for every block that has one, in parameter order. One
/// dispatch computes all of them into (batch, sum of C_out); each block reads its columns.
pub struct StackedLinears {
    pub weight: Tensor,
    pub bias: Tensor,
    /// Block name -> its first output column.
    columns: BTreeMap<String, usize>,
}

impl StackedLinears {
    /// Stacks `<block><suffix>.weight` / `.bias` of `tensors` for every such weight in
    /// `parameters` (the network's (name, shape) list); `net` names the network in errors.
    pub fn new(
        ctx: &Context,
        tensors: &BTreeMap<String, Tensor>,
        parameters: &[(String, Vec<usize>)],
        suffix: &str,
        net: &str,
    ) -> Result<Self> {
        let weight_suffix = format!("{suffix}.weight");
        let blocks: Vec<String> =
            parameters.iter().filter_map(|(n, _)| n.strip_suffix(weight_suffix.as_str()).map(str::to_string)).collect();
        let get = |b: &str, what: &str| {
            let name = format!("{b}{suffix}.{what}");
            tensors.get(&name).ok_or_else(|| Error::Invalid(format!("{net}: no parameter `{name}`")))
        };
        let weights = blocks.iter().map(|b| get(b, "weight")).collect::<Result<Vec<_>>>()?;
        let biases = blocks.iter().map(|b| get(b, "bias")).collect::<Result<Vec<_>>>()?;
        let label = format!("{net}{suffix} (stacked)");
        let (weight, starts) = stack_rows(ctx, &weights, &label)?;
        let (bias, _) = stack_rows(ctx, &biases, &format!("{label} bias"))?;
        Ok(StackedLinears { weight, bias, columns: blocks.into_iter().zip(starts).collect() })
    }

    /// Adds the node y = Linear(SiLU(x)) over every stacked layer to `p`; returns y
    /// (batch, sum of C_out), whose columns each block reads from [`Self::column`].
    pub fn project(&self, p: &mut crate::plan::Planner, batch: usize, x: crate::plan::V) -> crate::plan::V {
        use lasvk_engine::ops::linear::{linear, Linear};
        let y = p.value(&[batch, self.weight.shape[0]]);
        let (w, b) = (self.weight.clone(), self.bias.clone());
        p.node(&[x, y], move |rec, t| {
            linear(rec, Linear { silu_in: true, silu_out: false }, t.get(x), &w, Some(&b), t.get(y))
        });
        y
    }

    /// Block `block`'s first output column.
    pub fn column(&self, block: &str) -> Result<usize> {
        self.columns.get(block).copied().ok_or_else(|| Error::Invalid(format!("no stacked Linear for `{block}`")))
    }
}

/// `parts` (each (rows_i, ...) or (rows_i), f32, the same trailing shape) stacked along their
/// first axis into one new device tensor by device copies, with each part's first row: several
/// layers' Linear weights become one Linear, one dispatch instead of one each.
pub fn stack_rows(ctx: &Context, parts: &[&Tensor], label: &str) -> Result<(Tensor, Vec<usize>)> {
    let Some(first) = parts.first() else {
        return Err(Error::Invalid(format!("{label}: nothing to stack")));
    };
    let tail = &first.shape[1..];
    let mut starts = Vec::with_capacity(parts.len());
    let mut rows = 0;
    for p in parts {
        if p.shape.len() != first.shape.len() || &p.shape[1..] != tail {
            return Err(Error::Invalid(format!(
                "{label}: `{}` {:?} does not stack with {:?}",
                p.label(),
                p.shape,
                first.shape
            )));
        }
        p.expect_f32_len(p.len())?;
        starts.push(rows);
        rows += p.shape[0];
    }
    let shape: Vec<usize> = std::iter::once(rows).chain(tail.iter().copied()).collect();
    let stacked = ctx.tensor(&shape, lasvk_engine::DType::F32, label)?;
    let mut rec = ctx.recorder(label).timestamps(false);
    let row_bytes = 4 * tail.iter().product::<usize>() as u64;
    for (p, &start) in parts.iter().zip(&starts) {
        let size = p.len() as u64 * 4;
        let src = lasvk_engine::BufferView { size, ..p.view.clone() };
        let dst = lasvk_engine::BufferView {
            buffer: stacked.view.buffer.clone(),
            offset: stacked.view.offset + start as u64 * row_bytes,
            size,
            f16: false,
        };
        rec.copy(&src, &dst)?;
    }
    rec.finish()?.run()?;
    Ok((stacked, starts))
}
