//! The official AttentionBlock of the LAS-Diffusion U-Net: GroupNorm, a 1x1 QKV conv, the legacy
//! QKV attention and a 1x1 output conv with the residual, composed from the engine's ops.

use lasvk_engine::ops::attention::qkv_attention;
use lasvk_engine::ops::conv3d::{conv3d_fused, Conv3d, ConvInput, ConvKernel};
use lasvk_engine::ops::group_norm::{group_norm, GroupNorm};
use lasvk_engine::{Recorder, Result, Tensor};

use super::invalid;

/// Weights of the official AttentionBlock (`norm`, `qkv` Conv1d, `proj_out` Conv1d).
pub struct SelfAttentionWeights<'a> {
    pub norm_weight: &'a Tensor,
    pub norm_bias: &'a Tensor,
    /// (3C, C) or (3C, C, 1).
    pub qkv_weight: &'a Tensor,
    pub qkv_bias: &'a Tensor,
    /// (C, C) or (C, C, 1).
    pub proj_weight: &'a Tensor,
    pub proj_bias: &'a Tensor,
}

/// Intermediates of the block, shaped like x (normed, heads) and (B, 3C, ...) (qkv).
pub struct SelfAttentionScratch<'a> {
    pub normed: &'a Tensor,
    pub qkv: &'a Tensor,
    pub heads: &'a Tensor,
}

/// out = x + proj_out(qkv_attention(qkv(GN(x)))), x (B, C, D, H, W): the official
/// AttentionBlock (the U-Net applies GN + SiLU before it; x is that result).
pub fn self_attention_block(
    rec: &mut Recorder,
    heads: usize,
    x: &Tensor,
    w: &SelfAttentionWeights<'_>,
    scratch: &SelfAttentionScratch<'_>,
    out: &Tensor,
) -> Result<()> {
    let [_, c, _, _, _] = x.shape[..] else {
        return Err(invalid!("self_attention_block: `{}` must be (B, C, D, H, W), found {:?}", x.label(), x.shape));
    };
    let point = |t: &Tensor, rows: usize| t.reshape(&[rows, c, 1, 1, 1]);
    let (qkv_w, proj_w) = (point(w.qkv_weight, 3 * c)?, point(w.proj_weight, c)?);
    group_norm(rec, GroupNorm::official(c, false), x, w.norm_weight, w.norm_bias, scratch.normed)?;
    let info = rec.context().info().clone();
    let input = ConvInput::plain(scratch.normed);
    let k3c = ConvKernel::for_shape(&info, 3 * c);
    conv3d_fused(rec, Conv3d::K1, input, &qkv_w, Some(w.qkv_bias), None, scratch.qkv, k3c)?;
    qkv_attention(rec, heads, scratch.qkv, scratch.heads)?;
    let input = ConvInput::plain(scratch.heads);
    let kc = ConvKernel::for_shape(&info, c);
    conv3d_fused(rec, Conv3d::K1, input, &proj_w, Some(w.proj_bias), Some(x), out, kc)?;
    Ok(())
}
