//! The sketch model's view-aware cross-attention (vit-and-sketch.md section 4): q =
//! Conv3x3(SiLU(GN(x))) as tokens plus the voxel position encoding, k and v = Linear(patch
//! features) plus the patch position encoding, nn.MultiheadAttention with the view mask (True
//! = blocked; none for view-agnostic models), and the output replaces x (no residual).

use lasvk_engine::ops::attention::{multi_head_attention, view_mask, MhaScratch, MhaWeights};
use lasvk_engine::ops::conv3d::Conv3d;
use lasvk_engine::ops::embedding::position_encoding;
use lasvk_engine::ops::linear::{linear, Linear};
use lasvk_engine::ops::tokens::{add_position, grid_to_tokens, tokens_to_grid};
use lasvk_engine::{Context, DType, Result, Tensor};

use super::{Builder, SKETCH_TOKENS};
use crate::plan::{Planner, V};

/// How a sketch model's forward attends: the view mask's kernel size, or no mask.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SketchSetup {
    /// The mask's radius in patches (the official default 4.0; must exceed 0.657).
    pub kernel_size: f32,
    /// False: view-agnostic attention (no mask, no projection).
    pub masked: bool,
}

impl Default for SketchSetup {
    fn default() -> Self {
        SketchSetup { kernel_size: 4.0, masked: true }
    }
}

/// A sketch model's condition tensors, written between steps.
pub struct SketchInputs {
    /// (B, 256, ViT width) patch features (forward_features without the class token).
    pub features: Tensor,
    /// (B, 3, 4) camera projection per sample (with a mask).
    pub projection: Option<Tensor>,
}

/// The planner values the cross-attention blocks read.
#[derive(Clone, Copy)]
pub(super) struct SketchValues {
    features: V,
    /// Masks at 8^3 and 4^3, (B, r^3, 8) u32 bits.
    masks: Option<[V; 2]>,
}

/// Creates the condition tensors and, with a mask, the nodes that compute the masks from the
/// projections at the start of every forward.
pub(super) fn sketch_inputs(
    ctx: &Context,
    p: &mut Planner,
    batch: usize,
    dim: usize,
    setup: SketchSetup,
) -> Result<(SketchInputs, SketchValues)> {
    let features = ctx.tensor(&[batch, SKETCH_TOKENS, dim], DType::F32, "sketch features")?;
    let vf = p.external(&features);
    if !setup.masked {
        return Ok((SketchInputs { features, projection: None }, SketchValues { features: vf, masks: None }));
    }
    let projection = ctx.tensor(&[batch, 3, 4], DType::F32, "sketch projection")?;
    let vp = p.external(&projection);
    let mut masks = Vec::new();
    for r in [8usize, 4] {
        let m = ctx.tensor(&[batch, r * r * r, SKETCH_TOKENS / 32], DType::U32, &format!("view mask {r}^3"))?;
        let vm = p.external(&m);
        let k = setup.kernel_size;
        p.node(&[vp, vm], move |rec, t| view_mask(rec, t.get(vp), r, k, t.get(vm)));
        masks.push(vm);
    }
    let values = SketchValues { features: vf, masks: Some([masks[0], masks[1]]) };
    Ok((SketchInputs { features, projection: Some(projection) }, values))
}

impl Builder<'_> {
    /// Cross-attention unit `name` on x (B, C, r, r, r), r = 8 or 4: the new x.
    pub(super) fn cross_attention(&mut self, name: &str, x: V) -> Result<V> {
        let sketch = self.sketch.expect("cross-attention only in sketch models");
        let y = self.norm(&format!("{name}.q.0"), true, x, None, None, None)?;
        let qg = self.conv(&format!("{name}.q.2"), Conv3d::K3, y, None, false, None)?;
        let shape = self.p.shape(x).to_vec();
        let (b, c, r) = (shape[0], shape[1], shape[2]);
        let n = r * r * r;
        let s = SKETCH_TOKENS;
        let (voxel_pe, patch_pe) = (self.p.value(&[n, c]), self.p.value(&[s, c]));
        self.p.node(&[voxel_pe], move |rec, t| position_encoding(rec, t.get(voxel_pe)));
        self.p.node(&[patch_pe], move |rec, t| position_encoding(rec, t.get(patch_pe)));
        let q = self.p.value(&[b, n, c]);
        self.p.node(&[qg, voxel_pe, q], move |rec, t| grid_to_tokens(rec, t.get(qg), t.get(voxel_pe), t.get(q)));
        let mut kv = Vec::new();
        for part in ["k", "v"] {
            let (w, bias) =
                (self.param(&format!("{name}.{part}.weight"))?, self.param(&format!("{name}.{part}.bias"))?);
            let (raw, with_pe) = (self.p.value(&[b, s, c]), self.p.value(&[b, s, c]));
            let f = sketch.features;
            let dim = self.w.config.sketch_dim;
            self.p.node(&[f, raw], move |rec, t| {
                let flat = |v: &Tensor, w: usize| v.reshape(&[b * s, w]);
                linear(rec, Linear::default(), &flat(t.get(f), dim)?, &w, Some(&bias), &flat(t.get(raw), c)?)
            });
            self.p.node(&[raw, patch_pe, with_pe], move |rec, t| {
                add_position(rec, t.get(raw), t.get(patch_pe), t.get(with_pe))
            });
            kv.push(with_pe);
        }
        let (k, v) = (kv[0], kv[1]);
        let ws = [
            self.param(&format!("{name}.attn.in_proj_weight"))?,
            self.param(&format!("{name}.attn.in_proj_bias"))?,
            self.param(&format!("{name}.attn.out_proj.weight"))?,
            self.param(&format!("{name}.attn.out_proj.bias"))?,
        ];
        let scratch =
            [self.p.value(&[b, n, c]), self.p.value(&[b, s, c]), self.p.value(&[b, s, c]), self.p.value(&[b, n, c])];
        let out_t = self.p.value(&[b, n, c]);
        let mask = sketch.masks.map(|m| if r == 8 { m[0] } else { m[1] });
        let heads = self.w.config.num_heads;
        let mut uses = vec![q, k, v, out_t];
        uses.extend(scratch);
        uses.extend(mask);
        self.p.node(&uses, move |rec, t| {
            let w = MhaWeights {
                in_proj_weight: &ws[0],
                in_proj_bias: &ws[1],
                out_proj_weight: &ws[2],
                out_proj_bias: &ws[3],
            };
            let sc = MhaScratch {
                q: t.get(scratch[0]),
                k: t.get(scratch[1]),
                v: t.get(scratch[2]),
                heads: t.get(scratch[3]),
            };
            let m = mask.map(|m| t.get(m));
            multi_head_attention(rec, heads, t.get(q), t.get(k), t.get(v), &w, m, &sc, t.get(out_t))
        });
        let out = self.p.value(&shape);
        self.p.node(&[out_t, out], move |rec, t| tokens_to_grid(rec, t.get(out_t), t.get(out)));
        Ok(out)
    }
}
