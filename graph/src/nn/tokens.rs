//! The transformer layers over token rows (the ViT): LayerNorm, and a Linear as a tiled GEMM
//! on its weight stored transposed at load. Built from a [`Scope`] like the other modules;
//! `forward` records into a [`Builder`] on values of shape (rows, C).

use lasvk_engine::ops::gemm::{gemm, GemmKernel};
use lasvk_engine::ops::layer_norm::layer_norm;

use super::layers::{Builder, Linear};
use super::scope::{Init, Param, Scope};
use crate::error::Result;
use crate::plan::V;

/// Name of a Linear's weight stored transposed, (C_in, C_out), for the GEMM over token rows
/// (derived at load; the (C_out, C_in) original is not kept, so [`Linear::forward`] cannot
/// read it by mistake).
pub fn transposed_name(weight: &str) -> String {
    format!("{weight}.t")
}

impl Linear {
    /// y = x W^T + b on token rows x (rows, C_in) by the tiled GEMM, reading the weight
    /// stored under [`transposed_name`].
    pub fn forward_rows(&self, b: &mut Builder, x: V) -> Result<V> {
        let rows = b.p.shape(x)[0];
        let y = b.p.value(&[rows, self.cout]);
        let (w, bias) = (b.w.by_name(&transposed_name(self.weight.name()))?, b.w.get(&self.bias)?);
        let mut n = b.p.node(self.weight.name());
        let (sx, sy) = (n.read(x), n.write(y));
        n.record(move |rec, io| {
            let kernel = GemmKernel::for_shape(rec.context().info(), w.shape[1]);
            gemm(rec, io.get(sx)?, &w, Some(&bias), io.get(sy)?, kernel)
        });
        Ok(y)
    }
}

/// nn.LayerNorm over the last axis (weight (C), bias (C)).
pub struct LayerNorm {
    pub weight: Param,
    pub bias: Param,
    pub eps: f32,
}

impl LayerNorm {
    pub fn new(s: &Scope, c: usize, eps: f32) -> Self {
        LayerNorm { weight: s.param("weight", [c], Init::One), bias: s.param("bias", [c], Init::Small), eps }
    }

    /// LN(x) into a new value.
    pub fn forward(&self, b: &mut Builder, x: V) -> Result<V> {
        let shape = b.p.shape(x).to_vec();
        let out = b.p.value(&shape);
        self.forward_into(b, x, out)?;
        Ok(out)
    }

    /// LN(x) into `out` (of x's shape).
    pub fn forward_into(&self, b: &mut Builder, x: V, out: V) -> Result<()> {
        let (g, beta, eps) = (b.w.get(&self.weight)?, b.w.get(&self.bias)?, self.eps);
        let mut n = b.p.node(self.weight.name());
        let (sx, so) = (n.read(x), n.write(out));
        n.record(move |rec, io| layer_norm(rec, eps, io.get(sx)?, &g, &beta, io.get(so)?));
        Ok(())
    }
}
