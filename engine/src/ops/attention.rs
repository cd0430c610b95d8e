//! Attention (`glsl/attention/attention.comp`, online softmax, memory O(T)): the legacy
//! channel-major QKV layout, the ViT's packed token layout, and nn.MultiheadAttention with a
//! boolean mask.

use crate::device::DeviceKind;
use crate::error::{invalid, Result};
use crate::kernels::{slots, KernelId};
use crate::memory::{DType, Tensor};
use crate::ops::linear::{linear, Linear};
use crate::ops::{div_up, spec_u32};
use crate::record::{Dispatch, Recorder};

/// Element strides of one operand: token, channel, head, batch, and a base offset.
#[derive(Clone, Copy)]
struct Layout {
    tok: usize,
    ch: usize,
    head: usize,
    batch: usize,
    offset: usize,
}

struct Problem<'a> {
    b: usize,
    heads: usize,
    d: usize,
    nq: usize,
    nk: usize,
    scale_q: f32,
    scale_k: f32,
    q: (&'a Tensor, Layout),
    k: (&'a Tensor, Layout),
    v: (&'a Tensor, Layout),
    out: (&'a Tensor, Layout),
    mask: Option<&'a Tensor>,
}

fn attention(rec: &mut Recorder, p: Problem<'_>, label: String) -> Result<()> {
    let info = rec.context().info();
    let sg = info.subgroup_size;
    if !info.has_shuffle_kernels() {
        return Err(invalid!("attention: needs subgroup shuffles with subgroups of at most 64 lanes"));
    }
    if p.k.1.tok != p.v.1.tok || p.k.1.ch != p.v.1.ch || p.k.1.head != p.v.1.head || p.k.1.batch != p.v.1.batch {
        return Err(invalid!("attention: k and v must share their layout"));
    }
    let wg = (2 * sg).max(64);
    // Queries per lane on CPU drivers: each shuffled key and value serves QPL queries
    // (attention.comp; 1 -> 8 was 2.4x at T = 4096 on lavapipe, 16 slower again), as long as the
    // queries fill a workgroup. GPUs keep one: the per-lane state grows with QPL * D.
    let qpl = match info.kind {
        DeviceKind::Cpu => [8, 4, 2].into_iter().find(|&q| p.nq >= (wg * q) as usize).unwrap_or(1),
        _ => 1,
    };
    let u = |v: usize, what: &str| spec_u32(v, what);
    // Keys and values 4 tokens a texel where their rows are token-contiguous and every offset
    // a block reads is a whole texel (attention.comp, TOKEN_VEC).
    let kl = p.k.1;
    let whole_texels = |other_stride: usize| {
        [other_stride, kl.head, kl.batch, kl.offset, p.v.1.offset].iter().all(|v| v.is_multiple_of(4))
    };
    let token_vec = kl.tok == 1 && sg % 4 == 0 && p.nk.is_multiple_of(sg as usize) && whole_texels(kl.ch);
    // Or 4 channels a texel where they are contiguous (CHANNEL_VEC).
    let channel_vec = !token_vec && kl.ch == 1 && p.d.is_multiple_of(4) && whole_texels(kl.tok);
    let s = |l: Layout| [l.tok, l.ch, l.head, l.batch];
    let (q, k, o) = (s(p.q.1), s(p.k.1), s(p.out.1));
    use slots::attention as a;
    let flops = (4 * p.b * p.heads * p.nq * p.nk * p.d) as u64;
    let bytes = 4 * (p.q.0.len() + p.k.0.len() + p.v.0.len() + p.out.0.len()) as u64;
    rec.dispatch(
        Dispatch::new(KernelId::Attention)
            .spec(a::WG, wg)
            .spec(a::SG, sg)
            .spec(a::NQ, u(p.nq, "queries")?)
            .spec(a::NK, u(p.nk, "keys")?)
            .spec(a::D, u(p.d, "head channels")?)
            .spec(a::SCALE_Q, p.scale_q.to_bits())
            .spec(a::SCALE_K, p.scale_k.to_bits())
            .spec(a::Q_TOK, u(q[0], "stride")?)
            .spec(a::Q_CH, u(q[1], "stride")?)
            .spec(a::Q_HEAD, u(q[2], "stride")?)
            .spec(a::Q_BATCH, u(q[3], "stride")?)
            .spec(a::K_TOK, u(k[0], "stride")?)
            .spec(a::K_CH, u(k[1], "stride")?)
            .spec(a::K_HEAD, u(k[2], "stride")?)
            .spec(a::K_BATCH, u(k[3], "stride")?)
            .spec(a::K_OFFSET, u(p.k.1.offset, "offset")?)
            .spec(a::V_OFFSET, u(p.v.1.offset, "offset")?)
            .spec(a::O_TOK, u(o[0], "stride")?)
            .spec(a::O_CH, u(o[1], "stride")?)
            .spec(a::O_HEAD, u(o[2], "stride")?)
            .spec(a::O_BATCH, u(o[3], "stride")?)
            .spec(a::HAS_MASK, u32::from(p.mask.is_some()))
            .spec(a::QPL, qpl)
            .spec(a::TOKEN_VEC, u32::from(token_vec))
            .spec(a::CHANNEL_VEC, u32::from(channel_vec))
            .bind(a::Q, &p.q.0.view)
            .bind(a::K, &p.k.0.view)
            .bind(a::V, &p.v.0.view)
            .bind(a::K4, &p.k.0.view)
            .bind(a::V4, &p.v.0.view)
            .bind(a::MASK, &p.mask.unwrap_or(p.q.0).view)
            .bind(a::DST, &p.out.0.view)
            .groups(u(div_up(p.nq, (wg * qpl) as usize), "query groups")?, u(p.heads, "heads")?, u(p.b, "batch")?)
            .label(label)
            .cost(flops, bytes),
    )
}

/// The official legacy QKV attention: qkv (B, 3C, spatial...) with head h at channels
/// [3hD, 3(h+1)D) = q | k | v, scale D^(-1/4) on q and on k; out (B, C, spatial...).
pub fn qkv_attention(rec: &mut Recorder, heads: usize, qkv: &Tensor, out: &Tensor) -> Result<()> {
    if qkv.shape.len() < 3 || heads == 0 || !qkv.shape[1].is_multiple_of(3 * heads) {
        return Err(invalid!(
            "qkv_attention: `{}` must be (B, 3C, ...) with 3C divisible by 3 x {heads} heads, found {:?}",
            qkv.label(),
            qkv.shape
        ));
    }
    let (b, c) = (qkv.shape[0], qkv.shape[1] / 3);
    let t: usize = qkv.shape[2..].iter().product();
    let mut out_shape = qkv.shape.clone();
    out_shape[1] = c;
    out.expect_shape(&out_shape)?;
    qkv.expect_f32_len(qkv.len())?;
    out.expect_f32_len(out.len())?;
    let d = c / heads;
    let rows = |offset| Layout { tok: 1, ch: t, head: 3 * d * t, batch: 3 * c * t, offset };
    let scale = (d as f64).powf(-0.25) as f32;
    let problem = Problem {
        b,
        heads,
        d,
        nq: t,
        nk: t,
        scale_q: scale,
        scale_k: scale,
        q: (qkv, rows(0)),
        k: (qkv, rows(d * t)),
        v: (qkv, rows(2 * d * t)),
        out: (out, Layout { tok: 1, ch: t, head: d * t, batch: c * t, offset: 0 }),
        mask: None,
    };
    attention(rec, problem, format!("self_attention T={t} C={c} heads={heads} b={b}"))
}

/// The ViT's attention (timm `Attention`): qkv (B, N, 3C) packed [q | k | v], each split
/// into heads of C / heads channels; out (B, N, C) = softmax(q k^T / sqrt(d)) v per head, no
/// mask.
pub fn packed_qkv_attention(rec: &mut Recorder, heads: usize, qkv: &Tensor, out: &Tensor) -> Result<()> {
    let [b, n, c3] = qkv.shape[..] else {
        return Err(invalid!("packed_qkv_attention: `{}` must be (B, N, 3C), found {:?}", qkv.label(), qkv.shape));
    };
    if heads == 0 || !c3.is_multiple_of(3 * heads) {
        return Err(invalid!("packed_qkv_attention: 3C = {c3} is not divisible by 3 x {heads} heads"));
    }
    let c = c3 / 3;
    out.expect_shape(&[b, n, c])?;
    qkv.expect_f32_len(qkv.len())?;
    out.expect_f32_len(out.len())?;
    let d = c / heads;
    let packed = |offset| Layout { tok: c3, ch: 1, head: d, batch: n * c3, offset };
    let problem = Problem {
        b,
        heads,
        d,
        nq: n,
        nk: n,
        scale_q: (1.0 / (d as f64).sqrt()) as f32,
        scale_k: 1.0,
        q: (qkv, packed(0)),
        k: (qkv, packed(c)),
        v: (qkv, packed(2 * c)),
        out: (out, Layout { tok: c, ch: 1, head: d, batch: n * c, offset: 0 }),
        mask: None,
    };
    attention(rec, problem, format!("vit_attention N={n} C={c} heads={heads} b={b}"))
}

/// nn.MultiheadAttention parameters (batch_first, kdim = vdim = embed dim).
pub struct MhaWeights<'a> {
    /// (3C, C): q, k, v projection rows.
    pub in_proj_weight: &'a Tensor,
    /// (3C).
    pub in_proj_bias: &'a Tensor,
    pub out_proj_weight: &'a Tensor,
    pub out_proj_bias: &'a Tensor,
}

/// Projected q (B, N, C), k and v (B, S, C), and the concatenated heads (B, N, C).
pub struct MhaScratch<'a> {
    pub q: &'a Tensor,
    pub k: &'a Tensor,
    pub v: &'a Tensor,
    pub heads: &'a Tensor,
}

/// out (B, N, C) = nn.MultiheadAttention(q, k, v, attn_mask) in eval mode, q (B, N, C),
/// k / v (B, S, C); `mask` (B, N, ceil(S/32)) u32 bits, set = blocked (the same mask for
/// every head, as the official repeat_interleave builds it).
#[allow(clippy::too_many_arguments)]
pub fn multi_head_attention(
    rec: &mut Recorder,
    heads: usize,
    q: &Tensor,
    k: &Tensor,
    v: &Tensor,
    w: &MhaWeights<'_>,
    mask: Option<&Tensor>,
    scratch: &MhaScratch<'_>,
    out: &Tensor,
) -> Result<()> {
    let [b, n, c] = q.shape[..] else {
        return Err(invalid!("multi_head_attention: `{}` must be (B, N, C), found {:?}", q.label(), q.shape));
    };
    let s = k.shape.get(1).copied().unwrap_or(0);
    k.expect_shape(&[b, s, c])?;
    v.expect_shape(&[b, s, c])?;
    if heads == 0 || c % heads != 0 || s == 0 {
        return Err(invalid!("multi_head_attention: {heads} heads do not divide {c} channels"));
    }
    w.in_proj_weight.expect_shape(&[3 * c, c])?;
    w.in_proj_bias.expect_shape(&[3 * c])?;
    w.out_proj_weight.expect_shape(&[c, c])?;
    w.out_proj_bias.expect_shape(&[c])?;
    out.expect_shape(&[b, n, c])?;
    if let Some(m) = mask {
        m.expect_shape(&[b, n, s.div_ceil(32)])?;
        if m.dtype != DType::U32 {
            return Err(invalid!("multi_head_attention: mask `{}` must be u32 bits", m.label()));
        }
    }
    for (t, rows) in [(scratch.q, n), (scratch.k, s), (scratch.v, s), (scratch.heads, n)] {
        t.expect_shape(&[b, rows, c])?;
    }
    let flat = |t: &Tensor| t.reshape(&[t.shape[0] * t.shape[1], c]);
    let part = |i: usize| -> Result<(Tensor, Tensor)> {
        Ok((w.in_proj_weight.rows(i * c, c)?, w.in_proj_bias.rows(i * c, c)?))
    };
    for (i, (src, dst)) in [(q, scratch.q), (k, scratch.k), (v, scratch.v)].into_iter().enumerate() {
        let (wt, bias) = part(i)?;
        linear(rec, Linear::default(), &flat(src)?, &wt, Some(&bias), &flat(dst)?)?;
    }
    let d = c / heads;
    let tokens = |len: usize| Layout { tok: c, ch: 1, head: d, batch: len * c, offset: 0 };
    let problem = Problem {
        b,
        heads,
        d,
        nq: n,
        nk: s,
        scale_q: (1.0 / (d as f64).sqrt()) as f32,
        scale_k: 1.0,
        q: (scratch.q, tokens(n)),
        k: (scratch.k, tokens(s)),
        v: (scratch.v, tokens(s)),
        out: (scratch.heads, tokens(n)),
        mask,
    };
    attention(rec, problem, format!("cross_attention N={n} S={s} C={c} heads={heads} b={b}"))?;
    linear(rec, Linear::default(), &flat(scratch.heads)?, w.out_proj_weight, Some(w.out_proj_bias), &flat(out)?)
}
