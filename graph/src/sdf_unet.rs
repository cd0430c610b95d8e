//! The sparse SDF U-Net of LAS-Diffusion (`Sparsity_UNetModel`, ocnn-semantics.md section 7)
//! over a [`SparseStructure`]: one forward recorded once into a command graph and replayed for
//! every denoising step, the log-SNR written into a small device tensor between steps.
//!
//! Walk (base b, channels [b, b, 2b, 4b, 8b, 8b], leaves at depth D):
//! input_emb conv at D; down i = 0..4: ResnetBlock at D - i, skip, stride-2 conv to D - i - 1
//! (not after the last); two mid blocks at D - 4; up i = 0..3: ResnetBlock on [x, skip]
//! (current first), nearest upsample fused into its conv (the `Up` map) to the next depth;
//! end: GroupNorm + SiLU, conv to 1 channel. Every sample gets its own time embedding (the
//! official batched sampler's sample-0-only quirk is not reproduced).

use std::collections::BTreeMap;

use lasvk_engine::ops::embedding::time_embedding;
use lasvk_engine::ops::group_norm::GroupNorm;
use lasvk_engine::ops::linear::{linear, Linear};
use lasvk_engine::ops::sparse_conv::{sparse_conv, SampleAdd, SparseConv, SparseInput};
use lasvk_engine::ops::sparse_norm::sparse_group_norm;
use lasvk_engine::sparse::{MapKind, SparseStructure, TAPS};
use lasvk_engine::{Columns, CommandGraph, Context, DType, Error, Result, Tensor};

use crate::plan::{Planner, V};
use crate::weights::{load_parameters, Precision, StackedLinears};

/// Hyper-parameters of the SDF U-Net.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SdfUnetConfig {
    pub base_channels: usize,
    /// Learned sinusoidal frequencies of the time embedding (16 official).
    pub time_freqs: usize,
}

/// Depths the U-Net spans below the leaves: log2(upfactor 2) + 4 = 5 levels.
pub const LEVELS: usize = 5;

impl SdfUnetConfig {
    /// The official SDF model: base 32.
    pub const OFFICIAL: SdfUnetConfig = SdfUnetConfig { base_channels: 32, time_freqs: 16 };

    /// Channels per level, [b, b, 2b, 4b, 8b, 8b].
    pub fn channels(&self) -> [usize; LEVELS + 1] {
        let b = self.base_channels;
        [b, b, 2 * b, 4 * b, 8 * b, 8 * b]
    }

    /// Width of the time embedding, 4b.
    pub fn emb_dim(&self) -> usize {
        4 * self.base_channels
    }

    /// Every parameter by its official name (without `ema_model.denoise_fn.`), with the
    /// official shape.
    pub fn parameters(&self) -> Vec<(String, Vec<usize>)> {
        let ch = self.channels();
        let emb = self.emb_dim();
        let mut p: Vec<(String, Vec<usize>)> = vec![
            ("time_pos_emb.weights".into(), vec![self.time_freqs]),
            ("time_emb.0.weight".into(), vec![emb, 2 * self.time_freqs + 1]),
            ("time_emb.0.bias".into(), vec![emb]),
            ("time_emb.2.weight".into(), vec![emb, emb]),
            ("time_emb.2.bias".into(), vec![emb]),
        ];
        let conv = |p: &mut Vec<(String, Vec<usize>)>, name: &str, cin: usize, cout: usize| {
            p.push((format!("{name}.weights"), vec![TAPS, cin, cout]));
            p.push((format!("{name}.bias"), vec![cout]));
        };
        let block = |p: &mut Vec<(String, Vec<usize>)>, name: &str, cin: usize, cout: usize| {
            p.push((format!("{name}.time_mlp.1.weight"), vec![cout, emb]));
            p.push((format!("{name}.time_mlp.1.bias"), vec![cout]));
            for (norm, c) in [("block1_norm", cin), ("block2_norm", cout)] {
                p.push((format!("{name}.{norm}.weights"), vec![1, c]));
                p.push((format!("{name}.{norm}.bias"), vec![1, c]));
            }
            conv(p, &format!("{name}.block1"), cin, cout);
            conv(p, &format!("{name}.block2"), cout, cout);
            if cin != cout {
                p.push((format!("{name}.res_conv.linear.weight"), vec![cout, cin]));
                p.push((format!("{name}.res_conv.linear.bias"), vec![cout]));
            }
        };
        conv(&mut p, "input_emb", 1, ch[0]);
        for i in 0..LEVELS {
            block(&mut p, &format!("downs.{i}.0"), ch[i], ch[i + 1]);
            if i + 1 < LEVELS {
                conv(&mut p, &format!("downs.{i}.1.op"), ch[i + 1], ch[i + 1]);
            }
        }
        block(&mut p, "mid_block1", ch[LEVELS], ch[LEVELS]);
        block(&mut p, "mid_block2", ch[LEVELS], ch[LEVELS]);
        for i in 0..LEVELS - 1 {
            let (cin, cout) = (ch[LEVELS - i], ch[LEVELS - i - 1]);
            block(&mut p, &format!("ups.{i}.0"), 2 * cin, cout);
            conv(&mut p, &format!("ups.{i}.1.conv"), cout, cout);
        }
        p.push(("end_norm.weights".into(), vec![1, ch[0]]));
        p.push(("end_norm.bias".into(), vec![1, ch[0]]));
        conv(&mut p, "out", ch[0], 1);
        p
    }
}

/// The U-Net's parameters on the device, by official name.
pub struct SdfUnetWeights {
    pub config: SdfUnetConfig,
    tensors: BTreeMap<String, Tensor>,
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
        // GroupNorm affine parameters are stored [1, C]; the kernels take [C].
        let device_shape = |name: &str, shape: Vec<usize>| {
            if shape.len() == 2 && shape[0] == 1 && name.contains("norm") {
                vec![shape[1]]
            } else {
                shape
            }
        };
        let tensors = load_parameters(
            ctx,
            "SDF U-Net",
            config.parameters(),
            source,
            |name, shape, values| Ok((device_shape(name, shape), values)),
            precision,
            |_, s| s.len() == 3,
            |_, _, _| Ok(None),
        )?;
        let time_mlps = StackedLinears::new(ctx, &tensors, &config.parameters(), ".time_mlp.1", "SDF U-Net")?;
        Ok(SdfUnetWeights { config, tensors, time_mlps })
    }

    /// The weights of an SDF model file (architecture from its config; unknown tensors fail).
    pub fn from_model(ctx: &Context, model: &crate::model_file::ModelFile, precision: Precision) -> Result<Self> {
        if model.stage != crate::model_file::Stage::Sdf {
            return Err(Error::Invalid(format!("model file holds a {} model, not an SDF model", model.stage.name())));
        }
        let base = model.config_usize("base_channels").map_err(|e| Error::Invalid(e.to_string()))?;
        let freqs = model.tensors.get("time_pos_emb.weights").map_or(16, |t| t.0.first().copied().unwrap_or(16));
        let config = SdfUnetConfig { base_channels: base, time_freqs: freqs };
        let names: Vec<String> = config.parameters().into_iter().map(|(n, _)| n).collect();
        model.check_no_unknown(&names).map_err(|e| Error::Invalid(e.to_string()))?;
        Self::load_with(ctx, config, precision, |name| model.tensors.get(name).map(|(s, v)| (v.clone(), s.clone())))
    }

    /// Random weights of O(1)-output scale (benchmarks: the timing does not depend on values).
    pub fn random(ctx: &Context, config: SdfUnetConfig, seed: u64) -> Result<Self> {
        Self::random_with(ctx, config, seed, Precision::F32)
    }

    /// `random` with a weight precision.
    pub fn random_with(ctx: &Context, config: SdfUnetConfig, seed: u64, precision: Precision) -> Result<Self> {
        let mut state = seed;
        let mut next = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        };
        Self::load_with(ctx, config, precision, |name| {
            let shape = config.parameters().into_iter().find(|(n, _)| n == name)?.1;
            let n: usize = shape.iter().product();
            let fan_in = if shape.len() == 3 { shape[0] * shape[1] } else { *shape.last().unwrap() };
            let scale = if name.contains("norm.weights") { 0.0 } else { (3.0 / fan_in as f32).sqrt() };
            let base = if name.contains("norm.weights") { 1.0 } else { 0.0 };
            Some(((0..n).map(|_| base + scale * next()).collect(), shape))
        })
    }

    fn get(&self, name: &str) -> Result<&Tensor> {
        self.tensors.get(name).ok_or_else(|| Error::Invalid(format!("SDF U-Net: no parameter `{name}`")))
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

struct Builder<'a> {
    p: Planner,
    w: &'a SdfUnetWeights,
    s: &'a SparseStructure,
    /// (batch, sum of C_out): every block's time projection, from one stacked Linear.
    time_proj: V,
}

/// Inputs of a node: x and an optional skip.
#[derive(Clone, Copy)]
struct In {
    x: V,
    x2: Option<V>,
}

impl In {
    fn plain(x: V) -> Self {
        In { x, x2: None }
    }
}

impl Builder<'_> {
    fn channels(&self, i: In) -> usize {
        self.p.shape(i.x)[1] + i.x2.map_or(0, |v| self.p.shape(v)[1])
    }

    /// 3x3x3 conv `name` into depth `depth` through the map `kind`.
    fn conv(&mut self, name: &str, kind: MapKind, depth: u32, x: In, extra: Extra) -> Result<V> {
        let level = self.s.level(depth)?;
        let weight = self.w.get(&format!("{name}.weights"))?.clone();
        let bias = self.w.get(&format!("{name}.bias"))?.clone();
        let map = level.map(kind)?.clone();
        let coords = level.coords.clone();
        let valid = level.valid_taps[kind as usize];
        // Stride-1 convs visit rows grouped by neighbour mask; the strided and upsampling maps
        // keep the structure's order (siblings, which share their taps, are adjacent there).
        let order = (kind == MapKind::Same).then(|| level.conv_order.clone());
        let out = self.p.value(&[level.count, weight.shape[2]]);
        let uses: Vec<V> =
            [Some(x.x), x.x2, extra.temb.map(|t| t.0), extra.residual, Some(out)].into_iter().flatten().collect();
        self.p.node(&uses, move |rec, t| {
            let conv = SparseConv {
                map: Some(&map),
                bias: Some(&bias),
                sample_add: extra
                    .temb
                    .map(|(v, start)| SampleAdd { values: Columns { tensor: t.get(v), start }, coords: &coords }),
                residual: extra.residual.map(|v| t.get(v)),
                valid_taps: Some(valid),
                order: order.as_ref(),
            };
            sparse_conv(rec, &conv, SparseInput { x: t.get(x.x), x2: x.x2.map(|v| t.get(v)) }, &weight, t.get(out))
        });
        Ok(out)
    }

    fn norm_silu(&mut self, name: &str, depth: u32, x: In) -> Result<V> {
        let level = self.s.level(depth)?;
        let c = self.channels(x);
        let out = self.p.value(&[level.count, c]);
        let gamma = self.w.get(&format!("{name}.weights"))?.clone();
        let beta = self.w.get(&format!("{name}.bias"))?.clone();
        let level = level.clone();
        let uses: Vec<V> = [Some(x.x), x.x2, Some(out)].into_iter().flatten().collect();
        self.p.node(&uses, move |rec, t| {
            let input = SparseInput { x: t.get(x.x), x2: x.x2.map(|v| t.get(v)) };
            sparse_group_norm(rec, GroupNorm::official(c, true), input, &level, &gamma, &beta, t.get(out))
        });
        Ok(out)
    }

    /// Block `name`'s time projection: its columns of the stacked time MLPs' output.
    fn time_mlp(&self, name: &str) -> Result<(V, usize)> {
        Ok((self.time_proj, self.w.time_mlps.column(name)?))
    }

    /// ResnetBlock `name` at `depth` on x (or [x, skip]).
    fn block(&mut self, name: &str, depth: u32, x: In) -> Result<V> {
        let cin = self.channels(x);
        let cout = self.w.get(&format!("{name}.block1.bias"))?.shape[0];
        let tproj = self.time_mlp(name)?;
        let n1 = self.norm_silu(&format!("{name}.block1_norm"), depth, x)?;
        let h = self.conv(
            &format!("{name}.block1"),
            MapKind::Same,
            depth,
            In::plain(n1),
            Extra { temb: Some(tproj), residual: None },
        )?;
        let n2 = self.norm_silu(&format!("{name}.block2_norm"), depth, In::plain(h))?;
        let res = if cin != cout {
            let rows = self.p.shape(x.x)[0];
            let out = self.p.value(&[rows, cout]);
            let w = self.w.get(&format!("{name}.res_conv.linear.weight"))?.clone();
            let b = self.w.get(&format!("{name}.res_conv.linear.bias"))?.clone();
            let uses: Vec<V> = [Some(x.x), x.x2, Some(out)].into_iter().flatten().collect();
            self.p.node(&uses, move |rec, t| {
                let conv = SparseConv { bias: Some(&b), ..Default::default() };
                sparse_conv(rec, &conv, SparseInput { x: t.get(x.x), x2: x.x2.map(|v| t.get(v)) }, &w, t.get(out))
            });
            out
        } else {
            x.x
        };
        self.conv(
            &format!("{name}.block2"),
            MapKind::Same,
            depth,
            In::plain(n2),
            Extra { temb: None, residual: Some(res) },
        )
    }
}

#[derive(Clone, Copy, Default)]
struct Extra {
    /// The time projection: (value, first column).
    temb: Option<(V, usize)>,
    residual: Option<V>,
}

impl SdfUnetForward {
    /// Records the forward over `s` (which must have at least 5 levels), activations planned
    /// into one arena.
    pub fn record(ctx: &Context, w: &SdfUnetWeights, s: &SparseStructure) -> Result<Self> {
        if s.levels.len() < LEVELS {
            return Err(Error::Invalid(format!("SDF U-Net needs {LEVELS} structure levels, found {}", s.levels.len())));
        }
        let cfg = w.config;
        let leaf = s.leaf_depth();
        let input = ctx.tensor(&[s.levels[0].count, 1], DType::F32, "sdf input x_t")?;
        let log_snr = ctx.tensor(&[s.batch], DType::F32, "sdf log-SNR")?;
        let output = ctx.tensor(&[s.levels[0].count, 1], DType::F32, "sdf output x0")?;
        let emb = cfg.emb_dim();
        let mut p = Planner::new(ctx, "sdf unet forward");
        let (xin, ls, xout) = (p.external(&input), p.external(&log_snr), p.external(&output));
        let pe = p.value(&[s.batch, 2 * cfg.time_freqs + 1]);
        let t1 = p.value(&[s.batch, emb]);
        let temb = p.value(&[s.batch, emb]);
        {
            let pw = w.get("time_pos_emb.weights")?.clone();
            p.node(&[ls, pe], move |rec, t| time_embedding(rec, t.get(ls), &pw, t.get(pe)));
            for (name, src, dst, silu_out) in [("time_emb.0", pe, t1, true), ("time_emb.2", t1, temb, false)] {
                let (wt, b) = (w.get(&format!("{name}.weight"))?.clone(), w.get(&format!("{name}.bias"))?.clone());
                p.node(&[src, dst], move |rec, t| {
                    linear(rec, Linear { silu_in: false, silu_out }, t.get(src), &wt, Some(&b), t.get(dst))
                });
            }
        }
        // All blocks' time MLPs (SiLU, then Linear) in one dispatch.
        let time_proj = w.time_mlps.project(&mut p, s.batch, temb);
        let mut b = Builder { p, w, s, time_proj };
        let mut h = b.conv("input_emb", MapKind::Same, leaf, In::plain(xin), Extra::default())?;
        let mut skips = Vec::new();
        for i in 0..LEVELS {
            let depth = leaf - i as u32;
            h = b.block(&format!("downs.{i}.0"), depth, In::plain(h))?;
            skips.push(h);
            if i + 1 < LEVELS {
                h = b.conv(&format!("downs.{i}.1.op"), MapKind::Down, depth - 1, In::plain(h), Extra::default())?;
            }
        }
        let coarsest = leaf + 1 - LEVELS as u32;
        h = b.block("mid_block1", coarsest, In::plain(h))?;
        h = b.block("mid_block2", coarsest, In::plain(h))?;
        for i in 0..LEVELS - 1 {
            let depth = coarsest + i as u32;
            let skip = skips.pop().expect("one skip per level");
            h = b.block(&format!("ups.{i}.0"), depth, In { x: h, x2: Some(skip) })?;
            h = b.conv(&format!("ups.{i}.1.conv"), MapKind::Up, depth + 1, In::plain(h), Extra::default())?;
        }
        let n = b.norm_silu("end_norm", leaf, In::plain(h))?;
        // The last conv writes the external output.
        {
            let level = s.level(leaf)?;
            let (weight, bias) = (w.get("out.weights")?.clone(), w.get("out.bias")?.clone());
            let (map, valid, order) = (level.neighbors.clone(), level.valid_taps[0], level.conv_order.clone());
            b.p.node(&[n, xout], move |rec, t| {
                let conv = SparseConv {
                    map: Some(&map),
                    bias: Some(&bias),
                    valid_taps: Some(valid),
                    order: Some(&order),
                    ..Default::default()
                };
                sparse_conv(rec, &conv, SparseInput::plain(t.get(n)), &weight, t.get(xout))
            });
        }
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
        ctx.read(&self.output)
    }
}
