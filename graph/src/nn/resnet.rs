//! The official ResnetBlock, dense and sparse: GN + SiLU, conv, GN modulated by the time (and
//! text) projection + SiLU, conv plus the residual (a 1x1 conv / Linear where the width
//! changes). The block's `time_mlp.1` (and `text_mlp.1`) Linear is declared here and computed
//! for all blocks at once by a [`StackedLinears`].

use lasvk_engine::ops::conv3d::Conv3d;
use lasvk_engine::sparse::{MapKind, SparseStructure};

use super::layers::{Builder, ColumnsOf, Conv, ConvExtra, Linear, Norm};
use super::scope::Scope;
use super::sparse::{SparseConvLayer, SparseExtra, SparseNorm, SparsePointwise};
use super::stacked::StackedLinears;
use crate::error::Result;
use crate::plan::V;

/// The per-sample conditioning every block of a network reads: the stacked projections'
/// outputs (batch, sum of C_out) and the stacks that say where each block's columns are.
#[derive(Clone, Copy)]
pub struct Conditioning<'a> {
    pub time: (V, &'a StackedLinears),
    pub text: Option<(V, &'a StackedLinears)>,
}

impl Conditioning<'_> {
    fn columns(&self, time_mlp: &Linear, text_mlp: Option<&Linear>) -> Result<(ColumnsOf, Option<ColumnsOf>)> {
        let shift = (self.time.0, self.time.1.column(time_mlp)?);
        let scale = match (self.text, text_mlp) {
            (Some((v, stack)), Some(l)) => Some((v, stack.column(l)?)),
            _ => None,
        };
        Ok((shift, scale))
    }
}

/// The dense ResnetBlock (`block1.0/2`, `block2.0/3`, `res_conv`).
pub struct ResnetBlock {
    pub time_mlp: Linear,
    pub text_mlp: Option<Linear>,
    norm1: Norm,
    conv1: Conv,
    norm2: Norm,
    conv2: Conv,
    res_conv: Option<Conv>,
}

impl ResnetBlock {
    pub fn new(s: &Scope, cin: usize, cout: usize, emb: usize, text: bool) -> Self {
        ResnetBlock {
            time_mlp: Linear::new(&s.push("time_mlp.1"), emb, cout),
            text_mlp: text.then(|| Linear::new(&s.push("text_mlp.1"), emb, cout)),
            norm1: Norm::new(&s.push("block1.0"), cin, true),
            conv1: Conv::new(&s.push("block1.2"), cin, cout, Conv3d::K3),
            norm2: Norm::new(&s.push("block2.0"), cout, true),
            conv2: Conv::new(&s.push("block2.3"), cout, cout, Conv3d::K3),
            res_conv: (cin != cout).then(|| Conv::new(&s.push("res_conv"), cin, cout, Conv3d::K1)),
        }
    }

    /// The block on x (or [x, skip]).
    pub fn forward(&self, b: &mut Builder, x: V, skip: Option<V>, cond: &Conditioning) -> Result<V> {
        let (shift, scale) = cond.columns(&self.time_mlp, self.text_mlp.as_ref())?;
        let h = self.norm1.forward(b, x, skip, None, None)?;
        let h = self.conv1.forward(b, h, ConvExtra::default())?;
        let h = self.norm2.forward(b, h, None, scale, Some(shift))?;
        let residual = match &self.res_conv {
            Some(conv) => conv.forward(b, x, ConvExtra { x2: skip, ..Default::default() })?,
            None => x,
        };
        self.conv2.forward(b, h, ConvExtra { residual: Some(residual), ..Default::default() })
    }
}

/// The sparse ResnetBlock (`block1_norm`, `block1`, `block2_norm`, `block2`, `res_conv`); the
/// time projection is added in block1's conv epilogue.
pub struct SparseResnetBlock {
    pub time_mlp: Linear,
    norm1: SparseNorm,
    norm2: SparseNorm,
    conv1: SparseConvLayer,
    conv2: SparseConvLayer,
    res_conv: Option<SparsePointwise>,
}

impl SparseResnetBlock {
    pub fn new(s: &Scope, cin: usize, cout: usize, emb: usize) -> Self {
        SparseResnetBlock {
            time_mlp: Linear::new(&s.push("time_mlp.1"), emb, cout),
            norm1: SparseNorm::new(&s.push("block1_norm"), cin),
            norm2: SparseNorm::new(&s.push("block2_norm"), cout),
            conv1: SparseConvLayer::new(&s.push("block1"), cin, cout),
            conv2: SparseConvLayer::new(&s.push("block2"), cout, cout),
            res_conv: (cin != cout).then(|| SparsePointwise::new(&s.push("res_conv.linear"), cin, cout)),
        }
    }

    /// The block at `depth` of `s` on x (or [x, skip]).
    pub fn forward(
        &self,
        b: &mut Builder,
        s: &SparseStructure,
        depth: u32,
        x: V,
        skip: Option<V>,
        cond: &Conditioning,
    ) -> Result<V> {
        let (shift, _) = cond.columns(&self.time_mlp, None)?;
        let h = self.norm1.forward(b, s, depth, x, skip)?;
        let temb = SparseExtra { temb: Some(shift), ..Default::default() };
        let h = self.conv1.forward(b, s, MapKind::Same, depth, h, temb)?;
        let h = self.norm2.forward(b, s, depth, h, None)?;
        let residual = match &self.res_conv {
            Some(linear) => linear.forward(b, x, skip)?,
            None => x,
        };
        let extra = SparseExtra { residual: Some(residual), ..Default::default() };
        self.conv2.forward(b, s, MapKind::Same, depth, h, extra)
    }
}
