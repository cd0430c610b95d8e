//! Several layers' Linears with the same input stacked into one (every ResnetBlock's
//! `time_mlp`, every `text_mlp`): one dispatch computes all of them, each block reads its
//! columns.

use std::collections::BTreeMap;

use lasvk_engine::ops::linear::{linear, Linear as LinearOp};
use lasvk_engine::{Context, Tensor};

use super::layers::{Builder, Linear};
use super::scope::Tensors;
use crate::error::{Error, Result};
use crate::plan::V;

/// The stacked layers: weight (sum of C_out, IN), bias (sum of C_out), in the order given.
pub struct StackedLinears {
    pub weight: Tensor,
    pub bias: Tensor,
    /// Layer (by weight name) -> its first output column.
    columns: BTreeMap<String, usize>,
}

impl StackedLinears {
    /// Stacks `layers` (all with the same input width) of `tensors`; `label` names the result.
    pub fn new(ctx: &Context, tensors: &Tensors, layers: &[&Linear], label: &str) -> Result<Self> {
        let weights = layers.iter().map(|l| tensors.get(&l.weight)).collect::<Result<Vec<_>>>()?;
        let biases = layers.iter().map(|l| tensors.get(&l.bias)).collect::<Result<Vec<_>>>()?;
        let (weight, starts) = stack_rows(ctx, &weights.iter().collect::<Vec<_>>(), label)?;
        let (bias, _) = stack_rows(ctx, &biases.iter().collect::<Vec<_>>(), &format!("{label} bias"))?;
        let columns = layers.iter().map(|l| l.weight.name().to_string()).zip(starts).collect();
        Ok(StackedLinears { weight, bias, columns })
    }

    /// Adds the node y = Linear(SiLU(x)) over every stacked layer; returns y (batch, sum of
    /// C_out), whose columns each layer reads from [`Self::column`].
    pub fn project(&self, b: &mut Builder, x: V) -> V {
        let batch = b.p.shape(x)[0];
        let y = b.p.value(&[batch, self.weight.shape[0]]);
        let (w, bias) = (self.weight.clone(), self.bias.clone());
        let mut n = b.p.node(format!("{} (stacked)", w.label()));
        let (sx, sy) = (n.read(x), n.write(y));
        n.record(move |rec, io| {
            linear(rec, LinearOp { silu_in: true, silu_out: false }, io.get(sx)?, &w, Some(&bias), io.get(sy)?)
        });
        y
    }

    /// The first output column of `layer`.
    pub fn column(&self, layer: &Linear) -> Result<usize> {
        self.columns
            .get(layer.weight.name())
            .copied()
            .ok_or_else(|| Error::invalid(format!("no stacked Linear for `{}`", layer.weight.name())))
    }
}

/// `parts` (each (rows_i, ...) or (rows_i), f32, the same trailing shape) stacked along their
/// first axis into one new device tensor by device copies, with each part's first row: several
/// layers' Linear weights become one Linear, one dispatch instead of one each.
pub fn stack_rows(ctx: &Context, parts: &[&Tensor], label: &str) -> Result<(Tensor, Vec<usize>)> {
    let Some(first) = parts.first() else {
        return Err(Error::invalid(format!("{label}: nothing to stack")));
    };
    let tail = &first.shape[1..];
    let mut starts = Vec::with_capacity(parts.len());
    let mut rows = 0;
    for p in parts {
        if p.shape.len() != first.shape.len() || &p.shape[1..] != tail {
            return Err(Error::invalid(format!(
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
