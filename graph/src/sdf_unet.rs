//! The sparse SDF U-Net of LAS-Diffusion (`Sparsity_UNetModel`, ocnn semantics) over a
//! [`SparseStructure`]: one forward recorded once into a command graph and replayed for every
//! denoising step, the log-SNR written into a small device tensor between steps.
//!
//! [`SdfUnet::new`] declares the network (base b, channels [b, b, 2b, 4b, 8b, 8b], leaves at
//! depth D) and [`SdfUnet::forward`] walks it: input_emb conv at D; down i = 0..4: ResnetBlock
//! at D - i, skip, stride-2 conv to D - i - 1 (not after the last); two mid blocks at D - 4;
//! up i = 0..3: ResnetBlock on [x, skip] (current first), nearest upsample fused into its conv
//! (the `Up` map) to the next depth; end: GroupNorm + SiLU, conv to 1 channel. Every sample
//! gets its own time embedding (the official batched sampler's sample-0-only quirk is not
//! reproduced).

use lasvk_engine::sparse::{MapKind, SparseStructure};
use lasvk_engine::{CommandGraph, Context, DType, Tensor};

pub use crate::architecture::{SdfUnetConfig, LEVELS};
use crate::error::{Error, Result};
use crate::nn::{
    declare, Builder, Conditioning, ParamList, Scope, SparseConvLayer, SparseExtra, SparseNorm, SparseResnetBlock,
    StackedLinears, Tensors, TimeEmbedding,
};
use crate::plan::{Planner, V};
use crate::weights::{load_parameters, Precision};

const NET: &str = "SDF U-Net";

impl SdfUnetConfig {
    /// Every parameter by its official name (without `ema_model.denoise_fn.`), with the
    /// official shape, in declaration order.
    pub fn parameters(&self) -> Vec<(String, Vec<usize>)> {
        SdfUnet::declare(self).1.shapes()
    }
}

/// The network, module by module.
pub struct SdfUnet {
    time: TimeEmbedding,
    input_emb: SparseConvLayer,
    /// ResnetBlock (`.0`) and the stride-2 conv (`.1.op`, not after the last).
    downs: Vec<(SparseResnetBlock, Option<SparseConvLayer>)>,
    mid_block1: SparseResnetBlock,
    mid_block2: SparseResnetBlock,
    /// ResnetBlock (`.0`) and the upsampling conv (`.1.conv`).
    ups: Vec<(SparseResnetBlock, SparseConvLayer)>,
    end_norm: SparseNorm,
    out: SparseConvLayer,
}

impl SdfUnet {
    /// The network of `cfg` and the parameters it declares.
    pub fn declare(cfg: &SdfUnetConfig) -> (Self, ParamList) {
        declare(NET, |s| Ok(Self::new(cfg, s))).expect("the SDF U-Net declares each parameter once")
    }

    fn new(cfg: &SdfUnetConfig, s: &Scope) -> Self {
        let (ch, emb) = (cfg.channels(), cfg.emb_dim());
        let time = TimeEmbedding::new(s, cfg.time_freqs, emb);
        let input_emb = SparseConvLayer::new(&s.push("input_emb"), 1, ch[0]);
        let downs = (0..LEVELS)
            .map(|i| {
                let s = s.push("downs").push(i);
                let block = SparseResnetBlock::new(&s.push(0), ch[i], ch[i + 1], emb);
                (block, (i + 1 < LEVELS).then(|| SparseConvLayer::new(&s.push("1.op"), ch[i + 1], ch[i + 1])))
            })
            .collect();
        let mid_block1 = SparseResnetBlock::new(&s.push("mid_block1"), ch[LEVELS], ch[LEVELS], emb);
        let mid_block2 = SparseResnetBlock::new(&s.push("mid_block2"), ch[LEVELS], ch[LEVELS], emb);
        let ups = (0..LEVELS - 1)
            .map(|i| {
                let (s, cin, cout) = (s.push("ups").push(i), ch[LEVELS - i], ch[LEVELS - i - 1]);
                (
                    SparseResnetBlock::new(&s.push(0), 2 * cin, cout, emb),
                    SparseConvLayer::new(&s.push("1.conv"), cout, cout),
                )
            })
            .collect();
        let end_norm = SparseNorm::new(&s.push("end_norm"), ch[0]);
        let out = SparseConvLayer::new(&s.push("out"), ch[0], 1);
        SdfUnet { time, input_emb, downs, mid_block1, mid_block2, ups, end_norm, out }
    }

    fn blocks(&self) -> impl Iterator<Item = &SparseResnetBlock> {
        let mid = [&self.mid_block1, &self.mid_block2];
        self.downs.iter().map(|d| &d.0).chain(mid).chain(self.ups.iter().map(|u| &u.0))
    }

    /// x0 of the leaves' x_t `x`, written into `out`.
    fn forward(&self, b: &mut Builder, s: &SparseStructure, x: V, cond: &Conditioning, out: V) -> Result<()> {
        let leaf = s.leaf_depth();
        let mut h = self.input_emb.forward(b, s, MapKind::Same, leaf, x, SparseExtra::default())?;
        let mut skips = Vec::new();
        for (depth, (block, down)) in (0..).map(|i| leaf - i).zip(&self.downs) {
            h = block.forward(b, s, depth, h, None, cond)?;
            skips.push(h);
            if let Some(down) = down {
                h = down.forward(b, s, MapKind::Down, depth - 1, h, SparseExtra::default())?;
            }
        }
        let coarsest = leaf + 1 - LEVELS as u32;
        h = self.mid_block1.forward(b, s, coarsest, h, None, cond)?;
        h = self.mid_block2.forward(b, s, coarsest, h, None, cond)?;
        for (depth, (block, up)) in (coarsest..).zip(&self.ups) {
            let skip = skips.pop().ok_or_else(|| Error::invalid(format!("{NET}: more up levels than skips")))?;
            h = block.forward(b, s, depth, h, Some(skip), cond)?;
            h = up.forward(b, s, MapKind::Up, depth + 1, h, SparseExtra::default())?;
        }
        let h = self.end_norm.forward(b, s, leaf, h, None)?;
        self.out.forward(b, s, MapKind::Same, leaf, h, SparseExtra { into: Some(out), ..Default::default() })?;
        Ok(())
    }
}

/// The U-Net's parameters on the device, by official name.
pub struct SdfUnetWeights {
    pub config: SdfUnetConfig,
    net: SdfUnet,
    tensors: Tensors,
    /// Every ResnetBlock's `time_mlp.1`, stacked: one dispatch a forward.
    time_mlps: StackedLinears,
}

impl SdfUnetWeights {
    /// Uploads every parameter from `source` (name -> (values, shape)), checking names and
    /// shapes; errors name the tensor.
    pub fn load(
        ctx: &Context,
        config: SdfUnetConfig,
        source: impl FnMut(&str) -> Option<(Vec<f32>, Vec<usize>)>,
    ) -> Result<Self> {
        Self::load_with(ctx, config, Precision::F32, source)
    }

    /// As `load`, storing the sparse-conv weights (taps x Cin x Cout) as f16 under
    /// `Precision::F16`.
    pub fn load_with(
        ctx: &Context,
        config: SdfUnetConfig,
        precision: Precision,
        source: impl FnMut(&str) -> Option<(Vec<f32>, Vec<usize>)>,
    ) -> Result<Self> {
        let (net, params) = SdfUnet::declare(&config);
        // GroupNorm affine parameters are stored [1, C]; the kernels take [C].
        let device_shape = |name: &str, shape: Vec<usize>| match shape[..] {
            [1, c] if name.contains("norm") => vec![c],
            _ => shape,
        };
        let tensors = load_parameters(
            ctx,
            &params,
            source,
            |name, shape, values| Ok((device_shape(name, shape), values)),
            precision,
            |_, s| s.len() == 3,
            |_, _, _| Ok(None),
        )?;
        let layers: Vec<_> = net.blocks().map(|b| &b.time_mlp).collect();
        let time_mlps = StackedLinears::new(ctx, &tensors, &layers, &format!("{NET}.time_mlp.1 (stacked)"))?;
        Ok(SdfUnetWeights { config, net, tensors, time_mlps })
    }

    /// The weights of an SDF model file (architecture from its config; unknown tensors fail).
    pub fn from_model(ctx: &Context, model: &crate::model_file::ModelFile, precision: Precision) -> Result<Self> {
        if model.stage != crate::model_file::Stage::Sdf {
            return Err(Error::invalid(format!("model file holds a {} model, not an SDF model", model.stage.name())));
        }
        let config = SdfUnetConfig::from_model(model)?;
        SdfUnet::declare(&config).1.check_known(model.tensors.keys().map(String::as_str), str::to_string)?;
        Self::load_with(ctx, config, precision, |name| model.tensors.get(name).map(|(s, v)| (v.clone(), s.clone())))
    }

    /// Random weights of O(1)-output scale (benchmarks: the timing does not depend on values).
    pub fn random(ctx: &Context, config: SdfUnetConfig, seed: u64) -> Result<Self> {
        Self::random_with(ctx, config, seed, Precision::F32)
    }

    /// `random` with a weight precision.
    pub fn random_with(ctx: &Context, config: SdfUnetConfig, seed: u64, precision: Precision) -> Result<Self> {
        let mut values = SdfUnet::declare(&config).1.random(seed);
        Self::load_with(ctx, config, precision, |name| values.remove(name))
    }
}

/// One recorded forward: write `input` (leaves, 1) and `log_snr` (batch), run, read `output`.
pub struct SdfUnetForward {
    pub graph: CommandGraph,
    pub input: Tensor,
    pub log_snr: Tensor,
    pub output: Tensor,
    /// Bytes of the planned activation arena, and what one buffer per activation would take.
    pub arena_bytes: u64,
    pub unplanned_bytes: u64,
}

impl SdfUnetForward {
    /// Records the forward over `s` (which must have at least 5 levels), activations planned
    /// into one arena.
    pub fn record(ctx: &Context, w: &SdfUnetWeights, s: &SparseStructure) -> Result<Self> {
        if s.levels.len() < LEVELS {
            return Err(Error::invalid(format!("{NET} needs {LEVELS} structure levels, found {}", s.levels.len())));
        }
        let input = ctx.tensor(&[s.levels[0].count, 1], DType::F32, "sdf input x_t")?;
        let log_snr = ctx.tensor(&[s.batch], DType::F32, "sdf log-SNR")?;
        let output = ctx.tensor(&[s.levels[0].count, 1], DType::F32, "sdf output x0")?;
        let mut b = Builder { p: Planner::new(ctx, "sdf unet forward"), w: &w.tensors };
        let (xin, ls, xout) = (b.p.external(&input), b.p.external(&log_snr), b.p.external(&output));
        let temb = w.net.time.forward(&mut b, ls)?;
        // All blocks' time MLPs (SiLU, then Linear) in one dispatch.
        let cond = Conditioning { time: (w.time_mlps.project(&mut b, temb), &w.time_mlps), text: None };
        w.net.forward(&mut b, s, xin, &cond, xout)?;
        let planned = b.p.finish()?;
        Ok(SdfUnetForward {
            graph: planned.graph,
            input,
            log_snr,
            output,
            arena_bytes: planned.arena_bytes,
            unplanned_bytes: planned.unplanned_bytes,
        })
    }

    /// One forward: x_t in las-vk row order, one log-SNR per sample; returns (leaves) values.
    pub fn run(&self, ctx: &Context, x: &[f32], log_snr: &[f32]) -> Result<Vec<f32>> {
        ctx.write(&self.input, x)?;
        ctx.write(&self.log_snr, log_snr)?;
        self.graph.run()?;
        Ok(ctx.read(&self.output)?)
    }
}
