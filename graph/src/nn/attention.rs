//! Attention units of the occupancy U-Net: the official self-attention block (GN + SiLU, then
//! a residual multi-head attention over the voxels) and the sketch model's view-aware
//! cross-attention (q = Conv3x3(SiLU(GN(x))) as tokens plus the voxel position encoding, k and
//! v = Linear(patch features) plus the patch position encoding, nn.MultiheadAttention with the
//! view mask (True = blocked; none for view-agnostic models); the output replaces x, no
//! residual).

use lasvk_engine::ops::attention::{multi_head_attention, MhaScratch, MhaWeights};
use lasvk_engine::ops::conv3d::Conv3d;
use lasvk_engine::ops::embedding::position_encoding;
use lasvk_engine::ops::linear::Linear as LinearOp;
use lasvk_engine::ops::tokens::{add_position, grid_to_tokens, tokens_to_grid};
use lasvk_engine::Tensor;

use super::layers::{Builder, Conv, ConvExtra, Linear, Norm};
use super::scope::{Init, Param, Scope};
use crate::error::Result;
use crate::ops::self_attention::{self_attention_block, SelfAttentionScratch, SelfAttentionWeights};
use crate::plan::V;

/// Self-attention unit: y = SiLU(GN(x)) at `.0`; y + proj_out(attn(qkv(GN'(y)))) at `.2`.
pub struct SelfAttention {
    norm: Norm,
    attn_norm: Norm,
    qkv_weight: Param,
    qkv_bias: Param,
    proj_weight: Param,
    proj_bias: Param,
    heads: usize,
}

impl SelfAttention {
    pub fn new(s: &Scope, c: usize, heads: usize) -> Self {
        let a = s.push(2);
        SelfAttention {
            norm: Norm::new(&s.push(0), c, true),
            attn_norm: Norm::new(&a.push("norm"), c, false),
            qkv_weight: a.param("qkv.weight", [3 * c, c, 1], Init::FanIn(c)),
            qkv_bias: a.param("qkv.bias", [3 * c], Init::Small),
            proj_weight: a.param("proj_out.weight", [c, c, 1], Init::FanIn(c)),
            proj_bias: a.param("proj_out.bias", [c], Init::Small),
            heads,
        }
    }

    pub fn forward(&self, b: &mut Builder, x: V) -> Result<V> {
        let y = self.norm.forward(b, x, None, None, None)?;
        let shape = b.p.shape(x).to_vec();
        let mut qkv_shape = shape.clone();
        qkv_shape[1] *= 3;
        let (normed, qkv, heads, out) =
            (b.p.value(&shape), b.p.value(&qkv_shape), b.p.value(&shape), b.p.value(&shape));
        let ws = [
            &self.attn_norm.weight,
            &self.attn_norm.bias,
            &self.qkv_weight,
            &self.qkv_bias,
            &self.proj_weight,
            &self.proj_bias,
        ]
        .map(|p| b.w.get(p));
        let [nw, nb, qw, qb, pw, pb] = ws;
        let (nw, nb, qw, qb, pw, pb) = (nw?, nb?, qw?, qb?, pw?, pb?);
        let nh = self.heads;
        let mut n = b.p.node(self.qkv_weight.name());
        let (sy, sn, sq, sh, so) = (n.read(y), n.write(normed), n.write(qkv), n.write(heads), n.write(out));
        n.record(move |rec, io| {
            let weights = SelfAttentionWeights {
                norm_weight: &nw,
                norm_bias: &nb,
                qkv_weight: &qw,
                qkv_bias: &qb,
                proj_weight: &pw,
                proj_bias: &pb,
            };
            let scratch = SelfAttentionScratch { normed: io.get(sn)?, qkv: io.get(sq)?, heads: io.get(sh)? };
            self_attention_block(rec, nh, io.get(sy)?, &weights, &scratch, io.get(so)?)
        });
        Ok(out)
    }
}

/// What a cross-attention attends to: (B, S, width) patch features and, with a view mask, the
/// (B, r^3, S / 32) u32 mask of its grid.
#[derive(Clone, Copy)]
pub struct CrossInputs {
    pub features: V,
    pub mask: Option<V>,
}

/// The sketch cross-attention unit (`q.0`, `q.2`, `k`, `v`, `attn`).
pub struct CrossAttention {
    q_norm: Norm,
    q_conv: Conv,
    k: Linear,
    v: Linear,
    in_proj_weight: Param,
    in_proj_bias: Param,
    out_proj: Linear,
    heads: usize,
}

impl CrossAttention {
    /// On C channels, attending to features of width `dim`.
    pub fn new(s: &Scope, c: usize, dim: usize, heads: usize) -> Self {
        let attn = s.push("attn");
        CrossAttention {
            q_norm: Norm::new(&s.push("q.0"), c, true),
            q_conv: Conv::new(&s.push("q.2"), c, c, Conv3d::K3),
            k: Linear::new(&s.push("k"), dim, c),
            v: Linear::new(&s.push("v"), dim, c),
            in_proj_weight: attn.param("in_proj_weight", [3 * c, c], Init::FanIn(c)),
            in_proj_bias: attn.param("in_proj_bias", [3 * c], Init::Small),
            out_proj: Linear::new(&attn.push("out_proj"), c, c),
            heads,
        }
    }

    /// The unit on x (B, C, r, r, r): the new x.
    pub fn forward(&self, b: &mut Builder, x: V, inputs: CrossInputs) -> Result<V> {
        let y = self.q_norm.forward(b, x, None, None, None)?;
        let qg = self.q_conv.forward(b, y, ConvExtra::default())?;
        let shape = b.p.shape(x).to_vec();
        let (batch, c, r) = (shape[0], shape[1], shape[2]);
        let tokens = b.p.shape(inputs.features)[1];
        let n = r * r * r;
        let label = self.in_proj_weight.name().to_string();
        let (voxel_pe, patch_pe) = (b.p.value(&[n, c]), b.p.value(&[tokens, c]));
        for pe in [voxel_pe, patch_pe] {
            let mut node = b.p.node(format!("{label} position encoding"));
            let s = node.write(pe);
            node.record(move |rec, io| position_encoding(rec, io.get(s)?));
        }
        let q = b.p.value(&[batch, n, c]);
        let mut node = b.p.node(format!("{label} q tokens"));
        let (sg, spe, sq) = (node.read(qg), node.read(voxel_pe), node.write(q));
        node.record(move |rec, io| grid_to_tokens(rec, io.get(sg)?, io.get(spe)?, io.get(sq)?));
        let mut kv = Vec::new();
        for layer in [&self.k, &self.v] {
            let (w, bias) = (b.w.get(&layer.weight)?, b.w.get(&layer.bias)?);
            let (raw, with_pe) = (b.p.value(&[batch, tokens, c]), b.p.value(&[batch, tokens, c]));
            let dim = layer.cin;
            let mut node = b.p.node(layer.weight.name());
            let (sf, sr) = (node.read(inputs.features), node.write(raw));
            node.record(move |rec, io| {
                let flat = |v: &Tensor, w: usize| v.reshape(&[batch * tokens, w]);
                let (f, out) = (flat(io.get(sf)?, dim)?, flat(io.get(sr)?, c)?);
                lasvk_engine::ops::linear::linear(rec, LinearOp::default(), &f, &w, Some(&bias), &out)
            });
            let mut node = b.p.node(format!("{} position", layer.weight.name()));
            let (sr, spe, so) = (node.read(raw), node.read(patch_pe), node.write(with_pe));
            node.record(move |rec, io| add_position(rec, io.get(sr)?, io.get(spe)?, io.get(so)?));
            kv.push(with_pe);
        }
        let ws =
            [&self.in_proj_weight, &self.in_proj_bias, &self.out_proj.weight, &self.out_proj.bias].map(|p| b.w.get(p));
        let [iw, ib, ow, ob] = ws;
        let (iw, ib, ow, ob) = (iw?, ib?, ow?, ob?);
        let scratch = [
            b.p.value(&[batch, n, c]),
            b.p.value(&[batch, tokens, c]),
            b.p.value(&[batch, tokens, c]),
            b.p.value(&[batch, n, c]),
        ];
        let out_t = b.p.value(&[batch, n, c]);
        let heads = self.heads;
        let mut node = b.p.node(label.as_str());
        let (sq, sk, sv, so) = (node.read(q), node.read(kv[0]), node.read(kv[1]), node.write(out_t));
        let ss = scratch.map(|v| node.write(v));
        let sm = node.read_opt(inputs.mask);
        node.record(move |rec, io| {
            let w = MhaWeights { in_proj_weight: &iw, in_proj_bias: &ib, out_proj_weight: &ow, out_proj_bias: &ob };
            let sc = MhaScratch { q: io.get(ss[0])?, k: io.get(ss[1])?, v: io.get(ss[2])?, heads: io.get(ss[3])? };
            let (q, k, v) = (io.get(sq)?, io.get(sk)?, io.get(sv)?);
            multi_head_attention(rec, heads, q, k, v, &w, io.opt(sm)?, &sc, io.get(so)?)
        });
        let out = b.p.value(&shape);
        let mut node = b.p.node(format!("{label} to grid"));
        let (st, so) = (node.read(out_t), node.write(out));
        node.record(move |rec, io| tokens_to_grid(rec, io.get(st)?, io.get(so)?));
        Ok(out)
    }
}
