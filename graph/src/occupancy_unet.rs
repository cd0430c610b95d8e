//! The dense occupancy U-Net of LAS-Diffusion (`UNetModel`, las-diffusion.md section 3),
//! text-conditioned, sketch-conditioned (view-aware cross-attention at 8^3 and 4^3, in
//! `occupancy_cross_attention.rs`) or unconditional, with self-attention at the configured
//! resolutions: one forward recorded once into a command graph; x_t, the self-conditioning
//! input, the log-SNR and the condition are written into device tensors between steps.

use std::collections::BTreeMap;

use lasvk_engine::ops::attention::{self_attention_block, SelfAttentionScratch, SelfAttentionWeights};
use lasvk_engine::ops::conv3d::{
    fold_upsample_weights, folded_shape, pad_weight_rows, padded_shape, Conv3d, ConvInput,
};
use lasvk_engine::ops::conv3d_tune::conv3d_tuned;
use lasvk_engine::ops::conv3d_winograd::{self, transform_weights, transformed_shape};
use lasvk_engine::ops::embedding::time_embedding;
use lasvk_engine::ops::group_norm::{group_norm_fused, GroupNorm, Modulation, NormInput};
use lasvk_engine::ops::linear::{linear, Linear};
use lasvk_engine::{Columns, CommandGraph, Context, DType, Error, Result, Tensor};

use crate::plan::{Planner, V};
use crate::weights::{load_parameters, tensor_bytes, Derived, Precision, StackedLinears};

#[path = "occupancy_cross_attention.rs"]
mod cross_attention;
pub use cross_attention::{SketchInputs, SketchSetup};

/// Width of the text (CLIP) condition.
pub const TEXT_DIM: usize = 768;

/// Hyper-parameters of the occupancy U-Net.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OccupancyConfig {
    /// R: 8, 32 or 64.
    pub image_size: usize,
    pub base_channels: usize,
    /// Grids r with self-attention (official: 16, 8).
    pub attention_resolutions: Vec<usize>,
    pub num_heads: usize,
    pub text: bool,
    /// Sketch-conditioned: cross-attention to ViT patch features at grids 8^3 and 4^3.
    pub sketch: bool,
    /// Width of the ViT features a sketch model reads (1280 for the official ViT-H).
    pub sketch_dim: usize,
}

/// ViT patch tokens the sketch cross-attention attends to (16 x 16, CLS dropped).
pub const SKETCH_TOKENS: usize = 256;
/// Width of the official ViT's features.
pub const OFFICIAL_SKETCH_DIM: usize = 1280;

impl OccupancyConfig {
    /// The official category model: R = 64, b = 32, attention at 16^3 and 8^3, 4 heads, text.
    pub fn official_category() -> Self {
        OccupancyConfig {
            image_size: 64,
            base_channels: 32,
            attention_resolutions: vec![16, 8],
            num_heads: 4,
            text: true,
            sketch: false,
            sketch_dim: OFFICIAL_SKETCH_DIM,
        }
    }

    /// Whether the grid r (= R / ds) has a sketch cross-attention.
    pub(crate) fn cross_attention_at(&self, ds: usize) -> bool {
        self.sketch && matches!(self.image_size / ds, 4 | 8)
    }

    fn multipliers(&self) -> Result<&'static [usize]> {
        match self.image_size {
            64 => Ok(&[1, 2, 4, 8, 8]),
            32 => Ok(&[1, 2, 4, 8]),
            8 => Ok(&[1, 4, 8]),
            r => Err(Error::Invalid(format!("occupancy U-Net: image_size {r} is not one of 8, 32, 64"))),
        }
    }

    /// (c_in, c_out) per level.
    pub fn levels(&self) -> Result<Vec<(usize, usize)>> {
        let b = self.base_channels;
        let mut ch = vec![b];
        ch.extend(self.multipliers()?.iter().map(|m| b * m));
        Ok(ch.windows(2).map(|w| (w[0], w[1])).collect())
    }

    fn attention_at(&self, ds: usize) -> bool {
        self.attention_resolutions.iter().any(|&r| r * ds == self.image_size)
    }

    pub fn emb_dim(&self) -> usize {
        4 * self.base_channels
    }

    /// Every parameter by official name with its shape.
    pub fn parameters(&self) -> Result<Vec<(String, Vec<usize>)>> {
        let b = self.base_channels;
        let emb = self.emb_dim();
        let mut p: Vec<(String, Vec<usize>)> = vec![
            ("time_pos_emb.weights".into(), vec![b / 2]),
            ("time_emb.0.weight".into(), vec![emb, b + 1]),
            ("time_emb.0.bias".into(), vec![emb]),
            ("time_emb.2.weight".into(), vec![emb, emb]),
            ("time_emb.2.bias".into(), vec![emb]),
        ];
        if self.text {
            p.push(("text_emb.0.weight".into(), vec![emb, TEXT_DIM]));
            p.push(("text_emb.0.bias".into(), vec![emb]));
            p.push(("text_emb.2.weight".into(), vec![emb, emb]));
            p.push(("text_emb.2.bias".into(), vec![emb]));
        }
        let conv = |p: &mut Vec<(String, Vec<usize>)>, name: String, cin: usize, cout: usize, k: usize| {
            p.push((format!("{name}.weight"), vec![cout, cin, k, k, k]));
            p.push((format!("{name}.bias"), vec![cout]));
        };
        let vec1 = |p: &mut Vec<(String, Vec<usize>)>, name: String, c: usize| {
            p.push((format!("{name}.weight"), vec![c]));
            p.push((format!("{name}.bias"), vec![c]));
        };
        let block = |p: &mut Vec<(String, Vec<usize>)>, name: &str, cin: usize, cout: usize| {
            p.push((format!("{name}.time_mlp.1.weight"), vec![cout, emb]));
            p.push((format!("{name}.time_mlp.1.bias"), vec![cout]));
            if self.text {
                p.push((format!("{name}.text_mlp.1.weight"), vec![cout, emb]));
                p.push((format!("{name}.text_mlp.1.bias"), vec![cout]));
            }
            vec1(p, format!("{name}.block1.0"), cin);
            conv(p, format!("{name}.block1.2"), cin, cout, 3);
            vec1(p, format!("{name}.block2.0"), cout);
            conv(p, format!("{name}.block2.3"), cout, cout, 3);
            if cin != cout {
                conv(p, format!("{name}.res_conv"), cin, cout, 1);
            }
        };
        let attn = |p: &mut Vec<(String, Vec<usize>)>, name: &str, c: usize| {
            vec1(p, format!("{name}.0"), c);
            vec1(p, format!("{name}.2.norm"), c);
            p.push((format!("{name}.2.qkv.weight"), vec![3 * c, c, 1]));
            p.push((format!("{name}.2.qkv.bias"), vec![3 * c]));
            p.push((format!("{name}.2.proj_out.weight"), vec![c, c, 1]));
            p.push((format!("{name}.2.proj_out.bias"), vec![c]));
        };
        let cross = |p: &mut Vec<(String, Vec<usize>)>, name: &str, c: usize| {
            vec1(p, format!("{name}.q.0"), c);
            conv(p, format!("{name}.q.2"), c, c, 3);
            for kv in ["k", "v"] {
                p.push((format!("{name}.{kv}.weight"), vec![c, self.sketch_dim]));
                p.push((format!("{name}.{kv}.bias"), vec![c]));
            }
            p.push((format!("{name}.attn.in_proj_weight"), vec![3 * c, c]));
            p.push((format!("{name}.attn.in_proj_bias"), vec![3 * c]));
            p.push((format!("{name}.attn.out_proj.weight"), vec![c, c]));
            p.push((format!("{name}.attn.out_proj.bias"), vec![c]));
        };
        if self.text && self.sketch {
            return Err(Error::Invalid("occupancy U-Net: a model is text- or sketch-conditioned, not both".into()));
        }
        // The cross-attention sits at 8^3 and 4^3, the middle one at the last level's grid.
        if self.sketch && self.image_size == 8 {
            return Err(Error::Invalid(
                "occupancy U-Net: a sketch-conditioned model needs image_size 32 or 64, not 8".into(),
            ));
        }
        conv(&mut p, "input_emb".into(), 2, b, 3);
        let levels = self.levels()?;
        let mut ds = 1;
        for (i, &(cin, cout)) in levels.iter().enumerate() {
            block(&mut p, &format!("downs.{i}.0"), cin, cout);
            if self.cross_attention_at(ds) {
                cross(&mut p, &format!("downs.{i}.1"), cout);
            }
            if self.attention_at(ds) {
                attn(&mut p, &format!("downs.{i}.2"), cout);
            }
            if i + 1 < levels.len() {
                conv(&mut p, format!("downs.{i}.3.op"), cout, cout, 3);
                ds *= 2;
            }
        }
        let mid = levels.last().unwrap().1;
        block(&mut p, "mid_block1", mid, mid);
        if self.sketch {
            cross(&mut p, "mid_cross_attn", mid);
        }
        if self.attention_at(ds) {
            attn(&mut p, "mid_attn", mid);
        }
        block(&mut p, "mid_block2", mid, mid);
        for (j, &(cin, cout)) in levels[1..].iter().rev().enumerate() {
            block(&mut p, &format!("ups.{j}.0"), 2 * cout, cin);
            if self.cross_attention_at(ds) {
                cross(&mut p, &format!("ups.{j}.1"), cin);
            }
            if self.attention_at(ds) {
                attn(&mut p, &format!("ups.{j}.2"), cin);
            }
            conv(&mut p, format!("ups.{j}.3.conv"), cin, cin, 3);
            ds /= 2;
        }
        vec1(&mut p, "end.0".into(), b);
        conv(&mut p, "out".into(), b, 1, 3);
        Ok(p)
    }
}

/// Parameters on the device by official name.
pub struct OccupancyWeights {
    pub config: OccupancyConfig,
    tensors: BTreeMap<String, Tensor>,
    /// Every ResnetBlock's `time_mlp.1` (and `text_mlp.1` for text models), stacked: one
    /// dispatch each a forward.
    time_mlps: StackedLinears,
    text_mlps: Option<StackedLinears>,
}

impl OccupancyWeights {
    /// Uploads every parameter from `source`, checking names, shapes and finiteness.
    pub fn load(
        ctx: &Context,
        config: OccupancyConfig,
        source: impl FnMut(&str) -> Option<(Vec<f32>, Vec<usize>)>,
    ) -> Result<Self> {
        Self::load_with(ctx, config, Precision::F32, source)
    }

    /// As `load`, storing the Conv3d weights (5-D) as f16 under `Precision::F16`.
    pub fn load_with(
        ctx: &Context,
        config: OccupancyConfig,
        precision: Precision,
        source: impl FnMut(&str) -> Option<(Vec<f32>, Vec<usize>)>,
    ) -> Result<Self> {
        let expected = config.parameters()?;
        let winograd = conv3d_winograd::wanted(ctx);
        // Each upsample conv also gets its weights folded with the nearest-2x upsample (8 taps
        // per output instead of 27), stored beside the parameters as `<name>.folded`.
        let tensors = load_parameters(
            ctx,
            "occupancy U-Net",
            expected.clone(),
            source,
            // k3 conv weights with their rows padded to 4 taps: one vec4 load a row.
            |_, shape, values| match shape[..] {
                [cout, cin, 3, 3, 3] => Ok((padded_shape(cout, cin).to_vec(), pad_weight_rows(&values, cout, cin)?)),
                _ => Ok((shape, values)),
            },
            precision,
            |_, shape| shape.len() >= 5,
            |name, shape, values| {
                // Stride-1 k3 convs get Winograd weights where the tuner may pick them.
                if winograd
                    && shape.len() == 5
                    && shape[2..] == [3, 3, 3]
                    && !name.ends_with(".3.op.weight")
                    && !is_upsample_conv_weight(name)
                {
                    let (shape, values) = (
                        transformed_shape(shape[0], shape[1]).to_vec(),
                        transform_weights(values, shape[0], shape[1])?,
                    );
                    return Ok(Some(Derived { name: conv3d_winograd::transformed_name(name), shape, values }));
                }
                if !is_upsample_conv_weight(name) {
                    return Ok(None);
                }
                let (cout, cin) = (shape[0], shape[1]);
                Ok(Some(Derived {
                    name: folded_name(name),
                    shape: folded_shape(cout, cin).to_vec(),
                    values: fold_upsample_weights(values, cout, cin)?,
                }))
            },
        )?;
        let net = "occupancy U-Net";
        let time_mlps = StackedLinears::new(ctx, &tensors, &expected, ".time_mlp.1", net)?;
        let text_mlps =
            config.text.then(|| StackedLinears::new(ctx, &tensors, &expected, ".text_mlp.1", net)).transpose()?;
        Ok(OccupancyWeights { config, tensors, time_mlps, text_mlps })
    }

    fn get(&self, name: &str) -> Result<&Tensor> {
        self.tensors.get(name).ok_or_else(|| Error::Invalid(format!("occupancy U-Net: no parameter `{name}`")))
    }

    /// Device bytes of the parameters, and of the weights derived from them at load (the folded
    /// upsample convs, and the Winograd weights when tuning).
    pub fn bytes(&self) -> (u64, u64) {
        let derived = tensor_bytes(&self.tensors, |n| {
            n.ends_with(FOLDED_SUFFIX) || n.ends_with(conv3d_winograd::TRANSFORMED_SUFFIX)
        });
        (tensor_bytes(&self.tensors, |_| true) - derived, derived)
    }
}

const FOLDED_SUFFIX: &str = ".folded";

/// `ups.<j>.3.conv.weight`: the conv after each nearest-2x upsample of the decoder.
fn is_upsample_conv_weight(name: &str) -> bool {
    name.strip_prefix("ups.").and_then(|r| r.strip_suffix(".3.conv.weight")).is_some_and(|j| j.parse::<usize>().is_ok())
}

fn folded_name(weight: &str) -> String {
    format!("{weight}{FOLDED_SUFFIX}")
}

/// One recorded forward for batch `B`.
pub struct OccupancyForward {
    pub graph: CommandGraph,
    /// (B, 1, R, R, R)
    pub x: Tensor,
    /// (B, 1, R, R, R), zeros when self-conditioning is off.
    pub self_cond: Tensor,
    /// (B)
    pub log_snr: Tensor,
    /// (B, 768) when text-conditioned.
    pub text: Option<Tensor>,
    /// Patch features and cameras when sketch-conditioned.
    pub sketch: Option<SketchInputs>,
    /// (B, 1, R, R, R): the predicted x0.
    pub output: Tensor,
    /// Bytes of the planned activation arena, and what one buffer per activation would take.
    pub arena_bytes: u64,
    pub unplanned_bytes: u64,
}

struct Builder<'a> {
    p: Planner,
    w: &'a OccupancyWeights,
    /// (batch, sum of C_out): every block's time (shift) and text (scale) projections, each
    /// from one stacked Linear.
    time_proj: V,
    text_proj: Option<V>,
    sketch: Option<cross_attention::SketchValues>,
}

impl Builder<'_> {
    fn param(&self, name: &str) -> Result<Tensor> {
        self.w.get(name).cloned()
    }

    /// Conv `name` into a new value (or into `into`).
    #[allow(clippy::too_many_arguments)]
    fn conv_into(
        &mut self,
        name: &str,
        p: Conv3d,
        x: V,
        x2: Option<V>,
        upsample: bool,
        residual: Option<V>,
        into: Option<V>,
    ) -> Result<V> {
        let w = self.param(&format!("{name}.weight"))?;
        let bias = self.param(&format!("{name}.bias"))?;
        let cout = w.shape[0];
        let xs = self.p.shape(x).to_vec();
        let r = if upsample { 2 * xs[2] } else { xs[2] };
        let o = p.out_size(r);
        let out = into.unwrap_or_else(|| self.p.value(&[xs[0], cout, o, o, o]));
        let uses: Vec<V> = [Some(x), x2, residual, Some(out)].into_iter().flatten().collect();
        let folded = if upsample {
            Some(self.param(&folded_name(&format!("{name}.weight")))?)
        } else {
            self.w.tensors.get(&conv3d_winograd::transformed_name(&format!("{name}.weight"))).cloned()
        };
        self.p.node(&uses, move |rec, t| {
            let input = ConvInput { x: t.get(x), x2: x2.map(|v| t.get(v)), upsample };
            conv3d_tuned(rec, p, input, &w, folded.as_ref(), Some(&bias), residual.map(|v| t.get(v)), t.get(out))
        });
        Ok(out)
    }

    fn conv(&mut self, name: &str, p: Conv3d, x: V, x2: Option<V>, upsample: bool, residual: Option<V>) -> Result<V> {
        self.conv_into(name, p, x, x2, upsample, residual, None)
    }

    /// GN (+ SiLU) of [x, skip], optionally modulated by per-sample (scale,) shift, each given as
    /// (value, first column).
    fn norm(
        &mut self,
        name: &str,
        silu: bool,
        x: V,
        x2: Option<V>,
        scale: Option<(V, usize)>,
        shift: Option<(V, usize)>,
    ) -> Result<V> {
        let mut shape = self.p.shape(x).to_vec();
        shape[1] += x2.map_or(0, |v| self.p.shape(v)[1]);
        let c = shape[1];
        let out = self.p.value(&shape);
        let (g, b) = (self.param(&format!("{name}.weight"))?, self.param(&format!("{name}.bias"))?);
        let uses: Vec<V> =
            [Some(x), x2, scale.map(|s| s.0), shift.map(|s| s.0), Some(out)].into_iter().flatten().collect();
        self.p.node(&uses, move |rec, t| {
            let cols = |(v, start): (V, usize)| Columns { tensor: t.get(v), start };
            let modulation = match (scale, shift) {
                (Some(sc), Some(sh)) => Some(Modulation::ScaleShift { scale: cols(sc), shift: cols(sh) }),
                (None, Some(sh)) => Some(Modulation::Shift(cols(sh))),
                _ => None,
            };
            let input = NormInput { x: t.get(x), x2: x2.map(|v| t.get(v)), modulation };
            group_norm_fused(rec, GroupNorm::official(c, silu), input, &g, &b, t.get(out))
        });
        Ok(out)
    }

    /// ResnetBlock `name` on x (or [x, skip]).
    fn block(&mut self, name: &str, x: V, skip: Option<V>) -> Result<V> {
        let shift = Some((self.time_proj, self.w.time_mlps.column(name)?));
        let scale = match (self.text_proj, &self.w.text_mlps) {
            (Some(v), Some(stacked)) => Some((v, stacked.column(name)?)),
            _ => None,
        };
        let n1 = self.norm(&format!("{name}.block1.0"), true, x, skip, None, None)?;
        let h = self.conv(&format!("{name}.block1.2"), Conv3d::K3, n1, None, false, None)?;
        let n2 = self.norm(&format!("{name}.block2.0"), true, h, None, scale, shift)?;
        let cin = self.p.shape(x)[1] + skip.map_or(0, |s| self.p.shape(s)[1]);
        let cout = self.p.shape(h)[1];
        let res =
            if cin != cout { self.conv(&format!("{name}.res_conv"), Conv3d::K1, x, skip, false, None)? } else { x };
        self.conv(&format!("{name}.block2.3"), Conv3d::K3, n2, None, false, Some(res))
    }

    /// Self-attention unit `name`: y = SiLU(GN(x)); y + proj_out(attn(GN'(y))).
    fn attention(&mut self, name: &str, x: V) -> Result<V> {
        let y = self.norm(&format!("{name}.0"), true, x, None, None, None)?;
        let shape = self.p.shape(x).to_vec();
        let mut qkv_shape = shape.clone();
        qkv_shape[1] *= 3;
        let (normed, qkv, heads, out) =
            (self.p.value(&shape), self.p.value(&qkv_shape), self.p.value(&shape), self.p.value(&shape));
        let g = |s: &str| self.param(&format!("{name}.2.{s}"));
        let ws = [
            g("norm.weight")?,
            g("norm.bias")?,
            g("qkv.weight")?,
            g("qkv.bias")?,
            g("proj_out.weight")?,
            g("proj_out.bias")?,
        ];
        let nh = self.w.config.num_heads;
        self.p.node(&[y, normed, qkv, heads, out], move |rec, t| {
            let weights = SelfAttentionWeights {
                norm_weight: &ws[0],
                norm_bias: &ws[1],
                qkv_weight: &ws[2],
                qkv_bias: &ws[3],
                proj_weight: &ws[4],
                proj_bias: &ws[5],
            };
            let scratch = SelfAttentionScratch { normed: t.get(normed), qkv: t.get(qkv), heads: t.get(heads) };
            self_attention_block(rec, nh, t.get(y), &weights, &scratch, t.get(out))
        });
        Ok(out)
    }
}

impl OccupancyForward {
    /// Records the forward for `batch` samples, activations planned into one arena (sketch
    /// models: masked attention with the official kernel size 4).
    pub fn record(ctx: &Context, w: &OccupancyWeights, batch: usize) -> Result<Self> {
        Self::record_with(ctx, w, batch, SketchSetup::default())
    }

    /// `record` with the sketch attention's kernel size, or without the view mask.
    pub fn record_with(ctx: &Context, w: &OccupancyWeights, batch: usize, setup: SketchSetup) -> Result<Self> {
        if setup.masked && setup.kernel_size <= lasvk_engine::ops::attention::MIN_KERNEL_SIZE {
            return Err(Error::Invalid(format!(
                "kernel size {} is too small: at or below {} a voxel can see no patch",
                setup.kernel_size,
                lasvk_engine::ops::attention::MIN_KERNEL_SIZE
            )));
        }
        let cfg = w.config.clone();
        let r = cfg.image_size;
        let grid = [batch, 1, r, r, r];
        let x = ctx.tensor(&grid, DType::F32, "occupancy x_t")?;
        let self_cond = ctx.tensor(&grid, DType::F32, "occupancy self-condition")?;
        let log_snr = ctx.tensor(&[batch], DType::F32, "occupancy log-SNR")?;
        let output = ctx.tensor(&grid, DType::F32, "occupancy output x0")?;
        let text = cfg.text.then(|| ctx.tensor(&[batch, TEXT_DIM], DType::F32, "text condition")).transpose()?;
        let emb = cfg.emb_dim();
        let mut p = Planner::new(ctx, "occupancy unet forward");
        let (vx, vsc, vls, vout) = (p.external(&x), p.external(&self_cond), p.external(&log_snr), p.external(&output));
        let vtext = text.as_ref().map(|t| p.external(t));
        let pe = p.value(&[batch, cfg.base_channels + 1]);
        {
            let pw = w.get("time_pos_emb.weights")?.clone();
            p.node(&[vls, pe], move |rec, t| time_embedding(rec, t.get(vls), &pw, t.get(pe)));
        }
        let mlp2 = |p: &mut Planner, name: &str, input: V| -> Result<V> {
            let (t1, t2) = (p.value(&[batch, emb]), p.value(&[batch, emb]));
            let (w0, b0) = (w.get(&format!("{name}.0.weight"))?.clone(), w.get(&format!("{name}.0.bias"))?.clone());
            let (w2, b2) = (w.get(&format!("{name}.2.weight"))?.clone(), w.get(&format!("{name}.2.bias"))?.clone());
            p.node(&[input, t1], move |rec, t| {
                linear(rec, Linear { silu_in: false, silu_out: true }, t.get(input), &w0, Some(&b0), t.get(t1))
            });
            p.node(&[t1, t2], move |rec, t| linear(rec, Linear::default(), t.get(t1), &w2, Some(&b2), t.get(t2)));
            Ok(t2)
        };
        let temb = mlp2(&mut p, "time_emb", pe)?;
        let text_e = match vtext {
            Some(v) => Some(mlp2(&mut p, "text_emb", v)?),
            None => None,
        };
        let (sketch, sketch_v) = if cfg.sketch {
            let (inputs, values) = cross_attention::sketch_inputs(ctx, &mut p, batch, cfg.sketch_dim, setup)?;
            (Some(inputs), Some(values))
        } else {
            (None, None)
        };
        // SiLU, then every block's time (and text) projection in one Linear each.
        let time_proj = w.time_mlps.project(&mut p, batch, temb);
        let text_proj = match (text_e, &w.text_mlps) {
            (Some(v), Some(s)) => Some(s.project(&mut p, batch, v)),
            _ => None,
        };
        let mut b = Builder { p, w, time_proj, text_proj, sketch: sketch_v };

        let mut h = b.conv("input_emb", Conv3d::K3, vx, Some(vsc), false, None)?;
        let levels = cfg.levels()?;
        let mut skips = Vec::new();
        let mut ds = 1;
        for i in 0..levels.len() {
            h = b.block(&format!("downs.{i}.0"), h, None)?;
            if cfg.cross_attention_at(ds) {
                h = b.cross_attention(&format!("downs.{i}.1"), h)?;
            }
            if cfg.attention_at(ds) {
                h = b.attention(&format!("downs.{i}.2"), h)?;
            }
            skips.push(h);
            if i + 1 < levels.len() {
                h = b.conv(&format!("downs.{i}.3.op"), Conv3d::K3S2, h, None, false, None)?;
                ds *= 2;
            }
        }
        h = b.block("mid_block1", h, None)?;
        if cfg.sketch {
            h = b.cross_attention("mid_cross_attn", h)?;
        }
        if cfg.attention_at(ds) {
            h = b.attention("mid_attn", h)?;
        }
        h = b.block("mid_block2", h, None)?;
        for j in 0..levels.len() - 1 {
            let skip = skips.pop().expect("one skip per level");
            h = b.block(&format!("ups.{j}.0"), h, Some(skip))?;
            if cfg.cross_attention_at(ds) {
                h = b.cross_attention(&format!("ups.{j}.1"), h)?;
            }
            if cfg.attention_at(ds) {
                h = b.attention(&format!("ups.{j}.2"), h)?;
            }
            h = b.conv(&format!("ups.{j}.3.conv"), Conv3d::K3, h, None, true, None)?;
            ds /= 2;
        }
        let n = b.norm("end.0", true, h, None, None, None)?;
        b.conv_into("out", Conv3d::K3, n, None, false, None, Some(vout))?;
        let planned = b.p.finish()?;
        Ok(OccupancyForward {
            graph: planned.graph,
            x,
            self_cond,
            log_snr,
            text,
            sketch,
            output,
            arena_bytes: planned.arena_bytes,
            unplanned_bytes: planned.unplanned_bytes,
        })
    }

    /// One forward: returns x0 (B * R^3 values).
    pub fn run(
        &self,
        ctx: &Context,
        x: &[f32],
        self_cond: &[f32],
        log_snr: &[f32],
        text: Option<&[f32]>,
    ) -> Result<Vec<f32>> {
        ctx.write(&self.x, x)?;
        ctx.write(&self.self_cond, self_cond)?;
        ctx.write(&self.log_snr, log_snr)?;
        match (&self.text, text) {
            (Some(t), Some(v)) => ctx.write(t, v)?,
            (None, None) => {}
            (Some(_), None) => return Err(Error::Invalid("occupancy U-Net: this model needs a text condition".into())),
            (None, Some(_)) => {
                return Err(Error::Invalid("occupancy U-Net: this model takes no text condition".into()))
            }
        }
        self.graph.run()?;
        ctx.read(&self.output)
    }
}

impl OccupancyConfig {
    /// The architecture recorded in a converted model file (`config.*` from the checkpoint's
    /// hyper_parameters: image_size, base_channels, attention_resolutions ("16,8" or a JSON
    /// list), with_attention, num_heads, use_text_condition, use_sketch_condition, vit_global,
    /// vit_local).
    pub fn from_model(model: &crate::model_file::ModelFile) -> Result<Self> {
        let bad = |e: crate::model_file::ModelFileError| Error::Invalid(e.to_string());
        let flag = |k: &str| model.config.get(k).is_some_and(|v| v == "true" || v == "1" || v == "True");
        let attention_resolutions = if model.config.contains_key("with_attention") && !flag("with_attention") {
            Vec::new()
        } else {
            let size = model.config_usize("image_size").map_err(bad)?;
            let text = model.config.get("attention_resolutions").map_or("16,8", String::as_str);
            crate::model_config::attention_resolutions(text, size).map_err(Error::Invalid)?
        };
        let sketch = flag("use_sketch_condition");
        // Global ViT features (the class token) take another attention layout.
        let local_only = !flag("vit_global") && (!model.config.contains_key("vit_local") || flag("vit_local"));
        if sketch && !local_only {
            return Err(Error::Invalid(
                "sketch model with vit_global or without vit_local: only local ViT features (vit_local=True, vit_global=False, as the official sketch model) are supported".into(),
            ));
        }
        Ok(OccupancyConfig {
            image_size: model.config_usize("image_size").map_err(bad)?,
            base_channels: model.config_usize("base_channels").map_err(bad)?,
            attention_resolutions,
            // Official default when absent; a present value was checked by model_config.
            num_heads: if model.config.contains_key("num_heads") {
                model.config_usize("num_heads").map_err(bad)?
            } else {
                4
            },
            text: flag("use_text_condition"),
            sketch,
            // The ViT width is in the cross-attention's key projection.
            sketch_dim: model
                .tensors
                .get("mid_cross_attn.k.weight")
                .map_or(OFFICIAL_SKETCH_DIM, |(s, _)| s.get(1).copied().unwrap_or(0)),
        })
    }
}

impl OccupancyWeights {
    /// The weights of an occupancy model file (unknown tensors fail).
    pub fn from_model(ctx: &Context, model: &crate::model_file::ModelFile, precision: Precision) -> Result<Self> {
        if model.stage != crate::model_file::Stage::Occupancy {
            return Err(Error::Invalid(format!(
                "model file holds a {} model, not an occupancy model",
                model.stage.name()
            )));
        }
        let config = OccupancyConfig::from_model(model)?;
        let names: Vec<String> = config.parameters()?.into_iter().map(|(n, _)| n).collect();
        model.check_no_unknown(&names).map_err(|e| Error::Invalid(e.to_string()))?;
        Self::load_with(ctx, config, precision, |name| model.tensors.get(name).map(|(s, v)| (v.clone(), s.clone())))
    }
}
