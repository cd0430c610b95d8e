//! The dense layers: Conv3d, GroupNorm (+ SiLU, modulation), Linear, the two-Linear MLP and the
//! learned sinusoidal time embedding. Each is built from a [`Scope`] (declaring its
//! parameters) and records its nodes into a [`Builder`].

use lasvk_engine::ops::conv3d::{Conv3d, ConvInput};
use lasvk_engine::ops::conv3d_tune::conv3d_tuned;
use lasvk_engine::ops::conv3d_winograd;
use lasvk_engine::ops::embedding::time_embedding;
use lasvk_engine::ops::group_norm::{group_norm_fused, GroupNorm, Modulation, NormInput};
use lasvk_engine::ops::linear::{linear, Linear as LinearOp};
use lasvk_engine::Columns;

use super::scope::{Init, Param, Scope, Tensors};
use crate::error::Result;
use crate::plan::{Planner, V};

/// Records a network's forward: the planner and the network's device tensors.
pub struct Builder<'w> {
    pub p: Planner,
    pub w: &'w Tensors,
}

impl Builder<'_> {
    /// Channels of x, or of [x, x2] concatenated.
    pub fn channels(&self, x: V, x2: Option<V>) -> usize {
        self.p.shape(x)[1] + x2.map_or(0, |v| self.p.shape(v)[1])
    }
}

/// Name of the weights derived at load from an upsample conv's weight (folded with the
/// nearest-2x upsample: 8 taps per output instead of 27).
pub fn folded_name(weight: &str) -> String {
    format!("{weight}.folded")
}

/// nn.Conv3d (weight (C_out, C_in, k, k, k), bias (C_out)).
pub struct Conv {
    pub weight: Param,
    pub bias: Param,
    pub cout: usize,
    pub op: Conv3d,
    /// A nearest-2x upsample fused before the conv (reads the folded weights).
    pub upsample: bool,
}

/// What a conv reads besides its input.
#[derive(Clone, Copy, Default)]
pub struct ConvExtra {
    /// Channels concatenated after x's.
    pub x2: Option<V>,
    /// Added to the output.
    pub residual: Option<V>,
    /// Write into this value instead of a new one.
    pub into: Option<V>,
}

impl Conv {
    pub fn new(s: &Scope, cin: usize, cout: usize, op: Conv3d) -> Self {
        let k = op.kernel;
        Conv {
            weight: s.param("weight", [cout, cin, k, k, k], Init::FanIn(cin * k * k * k)),
            bias: s.param("bias", [cout], Init::Small),
            cout,
            op,
            upsample: false,
        }
    }

    /// A conv after a nearest-2x upsample, fused.
    pub fn upsampling(s: &Scope, cin: usize, cout: usize) -> Self {
        Conv { upsample: true, ..Conv::new(s, cin, cout, Conv3d::K3) }
    }

    pub fn forward(&self, b: &mut Builder, x: V, extra: ConvExtra) -> Result<V> {
        let (w, bias) = (b.w.get(&self.weight)?, b.w.get(&self.bias)?);
        // Weights derived at load: folded for an upsample conv, else the Winograd-domain weights
        // where the tuner or the built-in table may pick a Winograd kernel.
        let folded = if self.upsample {
            Some(b.w.by_name(&folded_name(self.weight.name()))?)
        } else {
            b.w.find(&conv3d_winograd::transformed_name(self.weight.name()))
        };
        let xs = b.p.shape(x).to_vec();
        let o = self.op.out_size(if self.upsample { 2 * xs[2] } else { xs[2] });
        let out = extra.into.unwrap_or_else(|| b.p.value(&[xs[0], self.cout, o, o, o]));
        let (op, upsample) = (self.op, self.upsample);
        let mut n = b.p.node(self.weight.name());
        let (sx, sx2, sres, sout) = (n.read(x), n.read_opt(extra.x2), n.read_opt(extra.residual), n.write(out));
        n.record(move |rec, io| {
            let input = ConvInput { x: io.get(sx)?, x2: io.opt(sx2)?, upsample };
            conv3d_tuned(rec, op, input, &w, folded.as_ref(), Some(&bias), io.opt(sres)?, io.get(sout)?)
        });
        Ok(out)
    }
}

/// Per-sample modulation of a norm's input: a value and the first of its columns to read.
pub type ColumnsOf = (V, usize);

/// nn.GroupNorm (official groups, eps 1e-5) with an optional fused SiLU.
pub struct Norm {
    pub weight: Param,
    pub bias: Param,
    pub silu: bool,
}

impl Norm {
    pub fn new(s: &Scope, c: usize, silu: bool) -> Self {
        Norm { weight: s.param("weight", [c], Init::One), bias: s.param("bias", [c], Init::Small), silu }
    }

    /// GN(+SiLU) of x (or [x, x2]), its input modulated by `scale` and `shift` when given.
    pub fn forward(
        &self,
        b: &mut Builder,
        x: V,
        x2: Option<V>,
        scale: Option<ColumnsOf>,
        shift: Option<ColumnsOf>,
    ) -> Result<V> {
        let mut shape = b.p.shape(x).to_vec();
        shape[1] = b.channels(x, x2);
        let (c, silu) = (shape[1], self.silu);
        let out = b.p.value(&shape);
        let (g, beta) = (b.w.get(&self.weight)?, b.w.get(&self.bias)?);
        let mut n = b.p.node(self.weight.name());
        let (sx, sx2, sout) = (n.read(x), n.read_opt(x2), n.write(out));
        let scale = scale.map(|(v, col)| (n.read(v), col));
        let shift = shift.map(|(v, col)| (n.read(v), col));
        n.record(move |rec, io| {
            let cols = |(s, start)| io.get(s).map(|tensor| Columns { tensor, start });
            let modulation = match (scale, shift) {
                (Some(sc), Some(sh)) => Some(Modulation::ScaleShift { scale: cols(sc)?, shift: cols(sh)? }),
                (None, Some(sh)) => Some(Modulation::Shift(cols(sh)?)),
                _ => None,
            };
            let input = NormInput { x: io.get(sx)?, x2: io.opt(sx2)?, modulation };
            group_norm_fused(rec, GroupNorm::official(c, silu), input, &g, &beta, io.get(sout)?)
        });
        Ok(out)
    }
}

/// nn.Linear (weight (C_out, C_in), bias (C_out)).
pub struct Linear {
    pub weight: Param,
    pub bias: Param,
    pub cin: usize,
    pub cout: usize,
}

impl Linear {
    pub fn new(s: &Scope, cin: usize, cout: usize) -> Self {
        Linear {
            weight: s.param("weight", [cout, cin], Init::FanIn(cin)),
            bias: s.param("bias", [cout], Init::Small),
            cin,
            cout,
        }
    }

    /// y = Linear(x) on (batch, C_in), with the SiLUs of `op`.
    pub fn forward(&self, b: &mut Builder, op: LinearOp, x: V) -> Result<V> {
        let batch = b.p.shape(x)[0];
        let y = b.p.value(&[batch, self.cout]);
        let (w, bias) = (b.w.get(&self.weight)?, b.w.get(&self.bias)?);
        let mut n = b.p.node(self.weight.name());
        let (sx, sy) = (n.read(x), n.write(y));
        n.record(move |rec, io| linear(rec, op, io.get(sx)?, &w, Some(&bias), io.get(sy)?));
        Ok(y)
    }
}

/// nn.Sequential(Linear, SiLU, Linear) at `.0` and `.2` (the time and text embeddings).
pub struct Mlp {
    pub first: Linear,
    pub second: Linear,
}

impl Mlp {
    pub fn new(s: &Scope, cin: usize, hidden: usize, cout: usize) -> Self {
        Mlp { first: Linear::new(&s.push(0), cin, hidden), second: Linear::new(&s.push(2), hidden, cout) }
    }

    pub fn forward(&self, b: &mut Builder, x: V) -> Result<V> {
        let h = self.first.forward(b, LinearOp { silu_in: false, silu_out: true }, x)?;
        self.second.forward(b, LinearOp::default(), h)
    }
}

/// The learned sinusoidal time embedding (`time_pos_emb.weights`, F frequencies: [t, sin,
/// cos] of width 2F + 1) followed by the `time_emb` MLP.
pub struct TimeEmbedding {
    pub frequencies: Param,
    pub mlp: Mlp,
}

impl TimeEmbedding {
    /// Declares `time_pos_emb` and `time_emb` in `s`.
    pub fn new(s: &Scope, freqs: usize, emb: usize) -> Self {
        TimeEmbedding {
            frequencies: s.push("time_pos_emb").param("weights", [freqs], Init::Small),
            mlp: Mlp::new(&s.push("time_emb"), 2 * freqs + 1, emb, emb),
        }
    }

    /// The embedding (batch, emb) of the log-SNR `log_snr` (batch).
    pub fn forward(&self, b: &mut Builder, log_snr: V) -> Result<V> {
        let batch = b.p.shape(log_snr)[0];
        let freqs = b.w.get(&self.frequencies)?;
        let pe = b.p.value(&[batch, 2 * freqs.shape[0] + 1]);
        let mut n = b.p.node(self.frequencies.name());
        let (sl, spe) = (n.read(log_snr), n.write(pe));
        n.record(move |rec, io| time_embedding(rec, io.get(sl)?, &freqs, io.get(spe)?));
        self.mlp.forward(b, pe)
    }
}
