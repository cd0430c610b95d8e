//! The sparse layers of the SDF U-Net over a [`SparseStructure`] (ocnn semantics): the 3x3x3
//! conv through a neighbour map, the pointwise Linear, and GroupNorm + SiLU per sample.

use lasvk_engine::ops::group_norm::GroupNorm;
use lasvk_engine::ops::sparse_conv::{sparse_conv, SampleAdd, SparseConv, SparseInput};
use lasvk_engine::ops::sparse_norm::sparse_group_norm;
use lasvk_engine::sparse::{MapKind, SparseStructure, TAPS};
use lasvk_engine::Columns;

use super::layers::{Builder, ColumnsOf};
use super::scope::{Init, Param, Scope};
use crate::error::Result;
use crate::plan::V;

/// ocnn's OctreeConv (weights (27, C_in, C_out), bias (C_out)).
pub struct SparseConvLayer {
    pub weight: Param,
    pub bias: Param,
    pub cout: usize,
}

/// What a sparse conv adds besides its input.
#[derive(Clone, Copy, Default)]
pub struct SparseExtra {
    /// The per-sample time projection, added to every row of its sample.
    pub temb: Option<ColumnsOf>,
    pub residual: Option<V>,
    /// Write into this value instead of a new one.
    pub into: Option<V>,
}

impl SparseConvLayer {
    pub fn new(s: &Scope, cin: usize, cout: usize) -> Self {
        SparseConvLayer {
            weight: s.param("weights", [TAPS, cin, cout], Init::FanIn(TAPS * cin)),
            bias: s.param("bias", [cout], Init::Small),
            cout,
        }
    }

    /// The conv into depth `depth` through the map `kind`.
    pub fn forward(
        &self,
        b: &mut Builder,
        s: &SparseStructure,
        kind: MapKind,
        depth: u32,
        x: V,
        extra: SparseExtra,
    ) -> Result<V> {
        let level = s.level(depth)?;
        let (weight, bias) = (b.w.get(&self.weight)?, b.w.get(&self.bias)?);
        let map = level.map(kind)?.clone();
        let coords = level.coords.clone();
        let valid = level.valid_taps[kind as usize];
        // Stride-1 convs visit rows grouped by neighbour mask; the strided and upsampling maps
        // keep the structure's order (siblings, which share their taps, are adjacent there).
        let order = (kind == MapKind::Same).then(|| level.conv_order.clone());
        let out = extra.into.unwrap_or_else(|| b.p.value(&[level.count, self.cout]));
        let mut n = b.p.node(self.weight.name());
        let (sx, sout, sres) = (n.read(x), n.write(out), n.read_opt(extra.residual));
        let temb = extra.temb.map(|(v, start)| (n.read(v), start));
        n.record(move |rec, io| {
            let sample_add = match temb {
                Some((v, start)) => Some(SampleAdd { values: Columns { tensor: io.get(v)?, start }, coords: &coords }),
                None => None,
            };
            let conv = SparseConv {
                map: Some(&map),
                bias: Some(&bias),
                sample_add,
                residual: io.opt(sres)?,
                valid_taps: Some(valid),
                order: order.as_ref(),
            };
            sparse_conv(rec, &conv, SparseInput::plain(io.get(sx)?), &weight, io.get(sout)?)
        });
        Ok(out)
    }
}

/// A per-row Linear (weight (C_out, C_in), bias (C_out)): the blocks' `res_conv`.
pub struct SparsePointwise {
    pub weight: Param,
    pub bias: Param,
    pub cout: usize,
}

impl SparsePointwise {
    pub fn new(s: &Scope, cin: usize, cout: usize) -> Self {
        SparsePointwise {
            weight: s.param("weight", [cout, cin], Init::FanIn(cin)),
            bias: s.param("bias", [cout], Init::Small),
            cout,
        }
    }

    /// The Linear of every row of x (or [x, x2]).
    pub fn forward(&self, b: &mut Builder, x: V, x2: Option<V>) -> Result<V> {
        let rows = b.p.shape(x)[0];
        let out = b.p.value(&[rows, self.cout]);
        let (w, bias) = (b.w.get(&self.weight)?, b.w.get(&self.bias)?);
        let mut n = b.p.node(self.weight.name());
        let (sx, sx2, sout) = (n.read(x), n.read_opt(x2), n.write(out));
        n.record(move |rec, io| {
            let conv = SparseConv { bias: Some(&bias), ..Default::default() };
            sparse_conv(rec, &conv, SparseInput { x: io.get(sx)?, x2: io.opt(sx2)? }, &w, io.get(sout)?)
        });
        Ok(out)
    }
}

/// ocnn's OctreeGroupNorm (official groups) + SiLU; affine parameters stored (1, C).
pub struct SparseNorm {
    pub weight: Param,
    pub bias: Param,
}

impl SparseNorm {
    pub fn new(s: &Scope, c: usize) -> Self {
        SparseNorm { weight: s.param("weights", [1, c], Init::One), bias: s.param("bias", [1, c], Init::Small) }
    }

    pub fn forward(&self, b: &mut Builder, s: &SparseStructure, depth: u32, x: V, x2: Option<V>) -> Result<V> {
        let level = s.level(depth)?.clone();
        let c = b.channels(x, x2);
        let out = b.p.value(&[level.count, c]);
        let (gamma, beta) = (b.w.get(&self.weight)?, b.w.get(&self.bias)?);
        let mut n = b.p.node(self.weight.name());
        let (sx, sx2, sout) = (n.read(x), n.read_opt(x2), n.write(out));
        n.record(move |rec, io| {
            let input = SparseInput { x: io.get(sx)?, x2: io.opt(sx2)? };
            sparse_group_norm(rec, GroupNorm::official(c, true), input, &level, &gamma, &beta, io.get(sout)?)
        });
        Ok(out)
    }
}
