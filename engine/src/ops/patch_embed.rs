//! ViT token embedding (`glsl/vit/patch_embed.comp`): the patch projection (Conv2d with
//! kernel = stride = patch), the class token in front, and the position embedding.

use crate::error::{invalid, Result};
use crate::kernels::{slots, KernelId};
use crate::memory::Tensor;
use crate::ops::{div_up, spec_u32};
use crate::record::{Dispatch, Recorder};

/// Weights of the embedding: proj (C, 3, P, P), optional proj bias (C), cls (C), pos (T, C).
pub struct PatchEmbedWeights<'a> {
    pub proj: &'a Tensor,
    pub bias: Option<&'a Tensor>,
    pub cls: &'a Tensor,
    pub pos: &'a Tensor,
}

/// out (B, 1 + G^2, C) from images (B, 3, G*P, G*P).
pub fn patch_embed(rec: &mut Recorder, image: &Tensor, w: &PatchEmbedWeights<'_>, out: &Tensor) -> Result<()> {
    let [c, 3, p, p2] = w.proj.shape[..] else {
        return Err(invalid!("patch_embed: `{}` must be (C, 3, P, P), found {:?}", w.proj.label(), w.proj.shape));
    };
    let [b, 3, h, wd] = image.shape[..] else {
        return Err(invalid!("patch_embed: image `{}` must be (B, 3, H, W), found {:?}", image.label(), image.shape));
    };
    if p != p2 || p == 0 || h != wd || h % p != 0 {
        return Err(invalid!(
            "patch_embed: a {h}x{wd} image does not split into {p}x{p2} patches (`{}`)",
            image.label()
        ));
    }
    let g = h / p;
    let tokens = 1 + g * g;
    w.cls.expect_shape(&[c])?;
    w.pos.expect_shape(&[tokens, c])?;
    if let Some(bias) = w.bias {
        bias.expect_shape(&[c])?;
    }
    out.expect_shape(&[b, tokens, c])?;
    for t in [image, w.proj, w.cls, w.pos, out] {
        t.expect_f32_len(t.len())?;
    }
    let wg = 64u32;
    rec.dispatch(
        Dispatch::new(KernelId::PatchEmbed)
            .spec(slots::patch_embed::LOCAL_SIZE_X, wg)
            .spec(slots::patch_embed::C, spec_u32(c, "width")?)
            .spec(slots::patch_embed::P, spec_u32(p, "patch")?)
            .spec(slots::patch_embed::G, spec_u32(g, "patches per side")?)
            .spec(slots::patch_embed::HAS_BIAS, u32::from(w.bias.is_some()))
            .bind(slots::patch_embed::IMG, &image.view)
            .bind(slots::patch_embed::WEIGHT, &w.proj.view)
            .bind(slots::patch_embed::BIAS, w.bias.map_or(&w.cls.view, |t| &t.view))
            .bind(slots::patch_embed::CLS, &w.cls.view)
            .bind(slots::patch_embed::POS, &w.pos.view)
            .bind(slots::patch_embed::DST, &out.view)
            .groups(
                spec_u32(div_up(c, wg as usize), "width groups")?,
                spec_u32(tokens, "tokens")?,
                spec_u32(b, "batch")?,
            )
            .label(format!("patch_embed {b}x{tokens}x{c} p={p}"))
            .cost(2 * (b * g * g * c * 3 * p * p) as u64, 4 * (image.len() + w.proj.len() + out.len()) as u64),
    )
}
