//! The dense occupancy U-Net of LAS-Diffusion (`UNetModel`), text-conditioned,
//! sketch-conditioned (view-aware cross-attention at 8^3 and 4^3; the condition inputs in
//! `occupancy_cross_attention.rs`) or unconditional, with self-attention at the configured
//! resolutions. [`OccupancyUnet::new`] is the network's parameter tree and
//! [`OccupancyUnet::forward`] its forward, both in the order of the official code; one forward
//! is recorded once into a command graph, and x_t, the self-conditioning input, the log-SNR
//! and the condition are written into device tensors between steps.

use std::collections::BTreeSet;

use lasvk_engine::ops::conv3d::{fold_upsample_weights, folded_shape, pad_weight_rows, padded_shape, Conv3d};
use lasvk_engine::ops::conv3d_winograd::{self, transform_weights_of, transformed_shape_of};
use lasvk_engine::{CommandGraph, Context, DType, Tensor};

pub use crate::architecture::{OccupancyConfig, OFFICIAL_SKETCH_DIM, SKETCH_TOKENS, TEXT_DIM};
use crate::error::{Error, Result};
use crate::nn::{
    declare, folded_name, Builder, Conditioning, Conv, ConvExtra, CrossAttention, Mlp, Norm, ParamList, ResnetBlock,
    Scope, SelfAttention, StackedLinears, Tensors, TimeEmbedding,
};
use crate::plan::{Planner, V};
use crate::weights::{load_parameters, Derived, Precision};

#[path = "occupancy_cross_attention.rs"]
mod cross_attention;
use cross_attention::SketchValues;
pub use cross_attention::{SketchInputs, SketchSetup};

const NET: &str = "occupancy U-Net";

impl OccupancyConfig {
    /// Every parameter by official name with its shape, in declaration order.
    pub fn parameters(&self) -> Result<Vec<(String, Vec<usize>)>> {
        Ok(OccupancyUnet::declare(self)?.1.shapes())
    }
}

/// One level of the encoder or decoder: ResnetBlock (`.0`), sketch cross-attention (`.1`),
/// self-attention (`.2`) and the resample conv (`.3`: stride 2 down, nearest 2x up).
struct Level {
    /// The level's downsampling factor: its block runs on a (resolution / ds)^3 grid.
    ds: usize,
    block: ResnetBlock,
    cross: Option<CrossAttention>,
    attn: Option<SelfAttention>,
    resample: Option<Conv>,
}

impl Level {
    fn new(s: &Scope, cfg: &OccupancyConfig, ds: usize, cin: usize, cout: usize, resample: Option<Conv3d>) -> Self {
        let heads = cfg.num_heads;
        Level {
            ds,
            block: ResnetBlock::new(&s.push(0), cin, cout, cfg.emb_dim(), cfg.text),
            cross: cfg.cross_attention_at(ds).then(|| CrossAttention::new(&s.push(1), cout, cfg.sketch_dim, heads)),
            attn: cfg.attention_at(ds).then(|| SelfAttention::new(&s.push(2), cout, heads)),
            resample: resample.map(|op| match op {
                Conv3d::K3S2 => Conv::new(&s.push("3.op"), cout, cout, op),
                _ => Conv::upsampling(&s.push("3.conv"), cout, cout),
            }),
        }
    }

    /// Block, cross-attention and self-attention on h (or [h, skip]).
    fn forward(
        &self,
        b: &mut Builder,
        h: V,
        skip: Option<V>,
        cond: &Conditioning,
        sketch: Option<&SketchValues>,
    ) -> Result<V> {
        let mut h = self.block.forward(b, h, skip, cond)?;
        if let Some(cross) = &self.cross {
            h = cross.forward(b, h, SketchValues::at(sketch, b, h)?)?;
        }
        if let Some(attn) = &self.attn {
            h = attn.forward(b, h)?;
        }
        Ok(h)
    }
}

/// The network, module by module.
pub struct OccupancyUnet {
    time: TimeEmbedding,
    text_emb: Option<Mlp>,
    input_emb: Conv,
    downs: Vec<Level>,
    mid_block1: ResnetBlock,
    mid_cross_attn: Option<CrossAttention>,
    mid_attn: Option<SelfAttention>,
    mid_block2: ResnetBlock,
    ups: Vec<Level>,
    end: Norm,
    out: Conv,
}

impl OccupancyUnet {
    /// The grid extent each level's (and the middle's) convs run at, by parameter-name prefix,
    /// for a network of resolution `r`; the input and output convs run at `r`.
    fn conv_extents(&self, r: usize) -> Vec<(String, usize)> {
        let mut out: Vec<(String, usize)> =
            self.downs.iter().enumerate().map(|(i, l)| (format!("downs.{i}."), r / l.ds)).collect();
        out.extend(self.ups.iter().enumerate().map(|(j, l)| (format!("ups.{j}."), r / l.ds)));
        let deepest = self.downs.last().map_or(1, |l| l.ds);
        out.push(("mid_".to_string(), r / deepest));
        out
    }

    /// The network of `cfg` and the parameters it declares.
    pub fn declare(cfg: &OccupancyConfig) -> Result<(Self, ParamList)> {
        declare(NET, |s| Self::new(cfg, s))
    }

    fn new(cfg: &OccupancyConfig, s: &Scope) -> Result<Self> {
        if cfg.text && cfg.sketch {
            return Err(Error::invalid(format!("{NET}: a model is text- or sketch-conditioned, not both")));
        }
        // The cross-attention sits at 8^3 and 4^3, the middle one at the last level's grid.
        if cfg.sketch && cfg.image_size == 8 {
            return Err(Error::invalid(format!("{NET}: a sketch-conditioned model needs image_size 32 or 64, not 8")));
        }
        let (b, emb, heads) = (cfg.base_channels, cfg.emb_dim(), cfg.num_heads);
        let levels = cfg.levels()?;
        let time = TimeEmbedding::new(s, b / 2, emb);
        let text_emb = cfg.text.then(|| Mlp::new(&s.push("text_emb"), TEXT_DIM, emb, emb));
        let input_emb = Conv::new(&s.push("input_emb"), 2, b, Conv3d::K3);
        let mut downs = Vec::new();
        let mut ds = 1;
        for (i, &(cin, cout)) in levels.iter().enumerate() {
            let last = i + 1 == levels.len();
            downs.push(Level::new(&s.push("downs").push(i), cfg, ds, cin, cout, (!last).then_some(Conv3d::K3S2)));
            ds *= if last { 1 } else { 2 };
        }
        let mid = levels[levels.len() - 1].1;
        let mid_block1 = ResnetBlock::new(&s.push("mid_block1"), mid, mid, emb, cfg.text);
        let mid_cross_attn =
            cfg.sketch.then(|| CrossAttention::new(&s.push("mid_cross_attn"), mid, cfg.sketch_dim, heads));
        let mid_attn = cfg.attention_at(ds).then(|| SelfAttention::new(&s.push("mid_attn"), mid, heads));
        let mid_block2 = ResnetBlock::new(&s.push("mid_block2"), mid, mid, emb, cfg.text);
        let mut ups = Vec::new();
        for (j, &(cin, cout)) in levels[1..].iter().rev().enumerate() {
            ups.push(Level::new(&s.push("ups").push(j), cfg, ds, 2 * cout, cin, Some(Conv3d::K3)));
            ds /= 2;
        }
        let end = Norm::new(&s.push("end.0"), b, true);
        let out = Conv::new(&s.push("out"), b, 1, Conv3d::K3);
        Ok(OccupancyUnet {
            time,
            text_emb,
            input_emb,
            downs,
            mid_block1,
            mid_cross_attn,
            mid_attn,
            mid_block2,
            ups,
            end,
            out,
        })
    }

    fn blocks(&self) -> impl Iterator<Item = &ResnetBlock> {
        let mid = [&self.mid_block1, &self.mid_block2];
        self.downs.iter().map(|l| &l.block).chain(mid).chain(self.ups.iter().map(|l| &l.block))
    }

    /// x0 of x_t `x` with the self-condition `self_cond`, written into `out`.
    fn forward(
        &self,
        b: &mut Builder,
        x: V,
        self_cond: V,
        cond: &Conditioning,
        sketch: Option<&SketchValues>,
        out: V,
    ) -> Result<()> {
        let mut h = self.input_emb.forward(b, x, ConvExtra { x2: Some(self_cond), ..Default::default() })?;
        let mut skips = Vec::new();
        for level in &self.downs {
            h = level.forward(b, h, None, cond, sketch)?;
            skips.push(h);
            if let Some(down) = &level.resample {
                h = down.forward(b, h, ConvExtra::default())?;
            }
        }
        h = self.mid_block1.forward(b, h, None, cond)?;
        if let Some(cross) = &self.mid_cross_attn {
            h = cross.forward(b, h, SketchValues::at(sketch, b, h)?)?;
        }
        if let Some(attn) = &self.mid_attn {
            h = attn.forward(b, h)?;
        }
        h = self.mid_block2.forward(b, h, None, cond)?;
        for level in &self.ups {
            let skip = skips.pop().ok_or_else(|| Error::invalid(format!("{NET}: more up levels than skips")))?;
            h = level.forward(b, h, Some(skip), cond, sketch)?;
            if let Some(up) = &level.resample {
                h = up.forward(b, h, ConvExtra::default())?;
            }
        }
        let h = self.end.forward(b, h, None, None, None)?;
        self.out.forward(b, h, ConvExtra { into: Some(out), ..Default::default() })?;
        Ok(())
    }
}

/// Parameters on the device by official name.
pub struct OccupancyWeights {
    pub config: OccupancyConfig,
    net: OccupancyUnet,
    params: ParamList,
    tensors: Tensors,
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
        let (net, params) = OccupancyUnet::declare(&config)?;
        let upsample: BTreeSet<&str> =
            net.ups.iter().filter_map(|l| l.resample.as_ref()).map(|c| c.weight.name()).collect();
        let strided: BTreeSet<&str> =
            net.downs.iter().filter_map(|l| l.resample.as_ref()).map(|c| c.weight.name()).collect();
        let extents = net.conv_extents(config.image_size);
        let extent_of = |name: &str| {
            extents.iter().find(|(prefix, _)| name.starts_with(prefix.as_str())).map_or(config.image_size, |&(_, e)| e)
        };
        let tensors = load_parameters(
            ctx,
            &params,
            source,
            // k3 conv weights with their rows padded to 4 taps: one vec4 load a row.
            |_, shape, values| match shape[..] {
                [cout, cin, 3, 3, 3] => Ok((padded_shape(cout, cin).to_vec(), pad_weight_rows(&values, cout, cin)?)),
                _ => Ok((shape, values)),
            },
            precision,
            |_, shape| shape.len() >= 5,
            // Each upsample conv also gets its weights folded with the nearest-2x upsample (8
            // taps per output instead of 27); stride-1 k3 convs get Winograd-domain weights
            // where the tuner or the built-in table may pick a Winograd kernel.
            |name, shape, values| {
                let winograd = (shape.len() == 5
                    && shape[2..] == [3, 3, 3]
                    && !strided.contains(name)
                    && !upsample.contains(name))
                .then(|| conv3d_winograd::wanted(ctx, shape[1], shape[0], extent_of(name)))
                .flatten();
                if let Some(tile) = winograd {
                    let (cout, cin) = (shape[0], shape[1]);
                    let values = transform_weights_of(tile, values, cout, cin)?;
                    let shape = transformed_shape_of(tile, cout, cin).to_vec();
                    return Ok(Some(Derived { name: conv3d_winograd::transformed_name(name), shape, values }));
                }
                if !upsample.contains(name) {
                    return Ok(None);
                }
                let (cout, cin) = (shape[0], shape[1]);
                let values = fold_upsample_weights(values, cout, cin)?;
                Ok(Some(Derived { name: folded_name(name), shape: folded_shape(cout, cin).to_vec(), values }))
            },
        )?;
        let stack = |pick: &dyn Fn(&ResnetBlock) -> Option<&crate::nn::Linear>, what: &str| {
            let layers: Vec<_> = net.blocks().filter_map(pick).collect();
            StackedLinears::new(ctx, &tensors, &layers, &format!("{NET}.{what} (stacked)"))
        };
        let time_mlps = stack(&|b| Some(&b.time_mlp), "time_mlp.1")?;
        let text_mlps = config.text.then(|| stack(&|b| b.text_mlp.as_ref(), "text_mlp.1")).transpose()?;
        Ok(OccupancyWeights { config, net, params, tensors, time_mlps, text_mlps })
    }

    /// Deterministic random weights (benchmarks: the timing does not depend on values).
    pub fn random(ctx: &Context, config: OccupancyConfig, seed: u64, precision: Precision) -> Result<Self> {
        let mut values = OccupancyUnet::declare(&config)?.1.random(seed);
        Self::load_with(ctx, config, precision, |name| values.remove(name))
    }

    /// Device bytes of the parameters, and of the weights derived from them at load (the folded
    /// upsample convs, and the Winograd weights where the built-in table or the tuner uses them).
    pub fn bytes(&self) -> (u64, u64) {
        let derived = self.tensors.bytes(|n| !self.params.contains(n));
        (self.tensors.bytes(|_| true) - derived, derived)
    }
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

impl OccupancyForward {
    /// Records the forward for `batch` samples, activations planned into one arena (sketch
    /// models: masked attention with the official kernel size 4).
    pub fn record(ctx: &Context, w: &OccupancyWeights, batch: usize) -> Result<Self> {
        Self::record_with(ctx, w, batch, SketchSetup::default())
    }

    /// `record` with the sketch attention's kernel size, or without the view mask.
    pub fn record_with(ctx: &Context, w: &OccupancyWeights, batch: usize, setup: SketchSetup) -> Result<Self> {
        let min = crate::ops::view_mask::MIN_KERNEL_SIZE;
        if setup.masked && setup.kernel_size <= min {
            return Err(Error::invalid(format!(
                "kernel size {} is too small: at or below {min} a voxel can see no patch",
                setup.kernel_size
            )));
        }
        let cfg = &w.config;
        let r = cfg.image_size;
        let grid = [batch, 1, r, r, r];
        let x = ctx.tensor(&grid, DType::F32, "occupancy x_t")?;
        let self_cond = ctx.tensor(&grid, DType::F32, "occupancy self-condition")?;
        let log_snr = ctx.tensor(&[batch], DType::F32, "occupancy log-SNR")?;
        let output = ctx.tensor(&grid, DType::F32, "occupancy output x0")?;
        let text = cfg.text.then(|| ctx.tensor(&[batch, TEXT_DIM], DType::F32, "text condition")).transpose()?;
        let mut b = Builder { p: Planner::new(ctx, "occupancy unet forward"), w: &w.tensors };
        let (vx, vsc, vls, vout) =
            (b.p.external(&x), b.p.external(&self_cond), b.p.external(&log_snr), b.p.external(&output));
        let vtext = text.as_ref().map(|t| b.p.external(t));
        let temb = w.net.time.forward(&mut b, vls)?;
        let text_emb = match (vtext, &w.net.text_emb) {
            (Some(v), Some(mlp)) => Some(mlp.forward(&mut b, v)?),
            _ => None,
        };
        let (sketch, sketch_values) = match cfg.sketch {
            true => {
                let (inputs, values) = cross_attention::sketch_inputs(ctx, &mut b.p, batch, cfg.sketch_dim, setup)?;
                (Some(inputs), Some(values))
            }
            false => (None, None),
        };
        // SiLU, then every block's time (and text) projection in one Linear each.
        let time = (w.time_mlps.project(&mut b, temb), &w.time_mlps);
        let text_proj = match (text_emb, &w.text_mlps) {
            (Some(v), Some(stack)) => Some((stack.project(&mut b, v), stack)),
            _ => None,
        };
        let cond = Conditioning { time, text: text_proj };
        w.net.forward(&mut b, vx, vsc, &cond, sketch_values.as_ref(), vout)?;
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
            (Some(_), None) => return Err(Error::invalid(format!("{NET}: this model needs a text condition"))),
            (None, Some(_)) => return Err(Error::invalid(format!("{NET}: this model takes no text condition"))),
        }
        self.graph.run()?;
        Ok(ctx.read(&self.output)?)
    }
}

impl OccupancyWeights {
    /// The weights of an occupancy model file (unknown tensors fail).
    pub fn from_model(ctx: &Context, model: &crate::model_file::ModelFile, precision: Precision) -> Result<Self> {
        if model.stage != crate::model_file::Stage::Occupancy {
            return Err(Error::invalid(format!(
                "model file holds a {} model, not an occupancy model",
                model.stage.name()
            )));
        }
        let config = OccupancyConfig::from_model(model)?;
        OccupancyUnet::declare(&config)?.1.check_known(model.tensors.keys().map(String::as_str), str::to_string)?;
        Self::load_with(ctx, config, precision, |name| model.tensors.get(name).map(|(s, v)| (v.clone(), s.clone())))
    }
}
