//! The sketch model's condition inputs: the ViT patch features and, with a view mask, the
//! camera projection, from which the masks at 8^3 and 4^3 are computed at the start of every
//! forward (the cross-attention units themselves are [`crate::nn::CrossAttention`]).

use lasvk_engine::{Context, DType, Tensor};

use super::SKETCH_TOKENS;
use crate::error::{Error, Result};
use crate::nn::{Builder, CrossInputs};
use crate::ops::view_mask::view_mask;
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

/// The planner values the cross-attention units read.
#[derive(Clone, Copy)]
pub(super) struct SketchValues {
    features: V,
    /// Masks at 8^3 and 4^3, (B, r^3, 8) u32 bits.
    masks: Option<[V; 2]>,
}

impl SketchValues {
    /// What the cross-attention on `h` (grid 8^3 or 4^3) attends to.
    pub(super) fn at(values: Option<&SketchValues>, b: &Builder, h: V) -> Result<CrossInputs> {
        let values = values.ok_or_else(|| Error::invalid("cross-attention only in sketch models"))?;
        let mask = match (values.masks, b.p.shape(h)[2]) {
            (Some([m8, _]), 8) => Some(m8),
            (Some([_, m4]), 4) => Some(m4),
            (Some(_), r) => {
                return Err(Error::invalid(format!("sketch cross-attention at {r}^3: only at 8^3 and 4^3")))
            }
            (None, _) => None,
        };
        Ok(CrossInputs { features: values.features, mask })
    }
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
        let mut n = p.node(format!("view mask {r}^3"));
        let (sp, sm) = (n.read(vp), n.write(vm));
        n.record(move |rec, io| view_mask(rec, io.get(sp)?, r, k, io.get(sm)?));
        masks.push(vm);
    }
    let values = SketchValues { features: vf, masks: Some([masks[0], masks[1]]) };
    Ok((SketchInputs { features, projection: Some(projection) }, values))
}
