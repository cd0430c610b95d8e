//! The ViT image encoder of the sketch path (docs/spec-notes.md section 10): timm's
//! VisionTransformer `forward_features` for any width, depth, heads and patch size: patch
//! embedding, class token, position embedding, optional norm_pre (CLIP towers), pre-LN blocks
//! (attention, exact-erf GELU MLP), and the final norm over every token. [`Vit::declare`]
//! names the parameters under timm's names (the official backbone is
//! `vit_huge_patch14_clip_224.laion2b`, [`VitConfig::VIT_H14`]); the expected list, the load
//! and converter checks and the tensors the forward reads all come from that one walk.

use std::collections::BTreeMap;
use std::path::Path;

use lasvk_engine::ops::attention::packed_qkv_attention;
use lasvk_engine::ops::elementwise::{binary, unary, BinaryOp, UnaryOp};
use lasvk_engine::ops::patch_embed::{patch_embed, PatchEmbedWeights};
use lasvk_engine::{CommandGraph, Context, DType, Tensor};

use crate::error::{Error, Result};
use crate::nn::{declare, transposed_name, Builder, Init, LayerNorm, Linear, Param, ParamList, Scope, Tensors};
use crate::plan::{Planner, V};

mod error;
#[cfg(test)]
mod tests;

pub use error::VitError;

const NET: &str = "ViT";

/// Architecture of one ViT.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VitConfig {
    pub image_size: usize,
    pub patch: usize,
    pub width: usize,
    pub depth: usize,
    pub heads: usize,
    /// Hidden width of the MLP (mlp_ratio x width).
    pub mlp: usize,
    /// CLIP-style: norm_pre after the embedding, and no patch-projection bias.
    pub pre_norm: bool,
    pub eps: f32,
}

impl VitConfig {
    /// OpenCLIP ViT-H/14 at 224 px (timm `vit_huge_patch14_clip_224`).
    pub const VIT_H14: VitConfig = VitConfig {
        image_size: 224,
        patch: 14,
        width: 1280,
        depth: 32,
        heads: 16,
        mlp: 5120,
        pre_norm: true,
        eps: 1e-5,
    };

    /// Patches per side.
    pub fn grid(&self) -> usize {
        self.image_size / self.patch
    }

    /// Tokens: the class token and the patches.
    pub fn tokens(&self) -> usize {
        1 + self.grid() * self.grid()
    }

    fn check(&self) -> Result<(), VitError> {
        let ok = self.patch > 0
            && self.image_size.is_multiple_of(self.patch)
            && self.heads > 0
            && self.width.is_multiple_of(self.heads)
            && self.depth > 0
            && self.mlp > 0;
        if ok {
            Ok(())
        } else {
            Err(VitError::Config(*self))
        }
    }

    /// Every parameter (timm name, shape) this configuration has, in declaration order.
    pub fn parameters(&self) -> Vec<(String, Vec<usize>)> {
        Vit::declare(self).1.shapes()
    }

    /// Checks `found` (timm name -> shape) against the declaration: every parameter present
    /// with its shape, nothing else (the converter's check before it writes a file); and the
    /// configuration itself.
    pub fn check_tensors<'n>(&self, found: impl IntoIterator<Item = (&'n str, &'n [usize])>) -> Result<(), VitError> {
        self.check()?;
        let params = Vit::declare(self).1;
        let found: BTreeMap<&str, &[usize]> = found.into_iter().collect();
        for s in params.specs() {
            match found.get(s.name.as_str()) {
                None => return Err(VitError::MissingParameter { name: s.name.clone() }),
                Some(&shape) if shape != s.shape.as_slice() => {
                    let (expected, found) = (s.shape.clone(), shape.to_vec());
                    return Err(VitError::ParameterShape { name: s.name.clone(), expected, found });
                }
                Some(_) => {}
            }
        }
        match found.keys().find(|n| !params.contains(n)) {
            Some(n) => Err(VitError::UnknownParameter { name: n.to_string(), config: *self }),
            None => Ok(()),
        }
    }
}

/// timm's PatchEmbed (a stride-P conv, here one matmul per patch), the class token and the
/// position embedding.
struct Embedding {
    cls: Param,
    pos: Param,
    proj: Param,
    /// Only without norm_pre (CLIP towers have none).
    bias: Option<Param>,
}

/// One pre-LN block: x + proj(attn(qkv(norm1(x)))), then + fc2(GELU(fc1(norm2(.)))).
struct Block {
    name: String,
    norm1: LayerNorm,
    qkv: Linear,
    proj: Linear,
    norm2: LayerNorm,
    fc1: Linear,
    fc2: Linear,
}

/// The network, module by module.
pub struct Vit {
    embed: Embedding,
    norm_pre: Option<LayerNorm>,
    blocks: Vec<Block>,
    norm: LayerNorm,
}

impl Vit {
    /// The network of `cfg` and the parameters it declares.
    pub fn declare(cfg: &VitConfig) -> (Self, ParamList) {
        declare(NET, |s| Ok(Self::new(cfg, s))).expect("the ViT declares each parameter once")
    }

    fn new(cfg: &VitConfig, s: &Scope) -> Self {
        let (c, p, eps) = (cfg.width, cfg.patch, cfg.eps);
        let proj = s.push("patch_embed.proj");
        let embed = Embedding {
            cls: s.param("cls_token", [1, 1, c], Init::Small),
            pos: s.param("pos_embed", [1, cfg.tokens(), c], Init::Small),
            proj: proj.param("weight", [c, 3, p, p], Init::FanIn(3 * p * p)),
            bias: (!cfg.pre_norm).then(|| proj.param("bias", [c], Init::Small)),
        };
        let norm_pre = cfg.pre_norm.then(|| LayerNorm::new(&s.push("norm_pre"), c, eps));
        let blocks = (0..cfg.depth)
            .map(|i| {
                let s = s.push("blocks").push(i);
                Block {
                    name: s.name().to_string(),
                    norm1: LayerNorm::new(&s.push("norm1"), c, eps),
                    qkv: Linear::new(&s.push("attn.qkv"), c, 3 * c),
                    proj: Linear::new(&s.push("attn.proj"), c, c),
                    norm2: LayerNorm::new(&s.push("norm2"), c, eps),
                    fc1: Linear::new(&s.push("mlp.fc1"), c, cfg.mlp),
                    fc2: Linear::new(&s.push("mlp.fc2"), cfg.mlp, c),
                }
            })
            .collect();
        Vit { embed, norm_pre, blocks, norm: LayerNorm::new(&s.push("norm"), c, eps) }
    }

    fn linears(&self) -> impl Iterator<Item = &Linear> {
        self.blocks.iter().flat_map(|b| [&b.qkv, &b.proj, &b.fc1, &b.fc2])
    }

    /// Features (B * T, C) of `image` (B, 3, S, S) written into `out`.
    fn forward(&self, b: &mut Builder, cfg: &VitConfig, image: V, out: V) -> Result<()> {
        let mut x = self.embed.forward(b, cfg, image)?;
        if let Some(n) = &self.norm_pre {
            x = n.forward(b, x)?;
        }
        for block in &self.blocks {
            x = block.forward(b, cfg, x)?;
        }
        self.norm.forward_into(b, x, out)
    }
}

impl Embedding {
    /// The tokens (B * T, C) of `image` (B, 3, S, S).
    fn forward(&self, b: &mut Builder, cfg: &VitConfig, image: V) -> Result<V> {
        let (batch, t, c) = (b.p.shape(image)[0], cfg.tokens(), cfg.width);
        let out = b.p.value(&[batch * t, c]);
        let (proj, cls, pos) = (b.w.get(&self.proj)?, b.w.get(&self.cls)?, b.w.get(&self.pos)?);
        let bias = self.bias.as_ref().map(|p| b.w.get(p)).transpose()?;
        let mut n = b.p.node(self.proj.name());
        let (si, so) = (n.read(image), n.write(out));
        n.record(move |rec, io| {
            let w = PatchEmbedWeights { proj: &proj, bias: bias.as_ref(), cls: &cls, pos: &pos };
            patch_embed(rec, io.get(si)?, &w, &io.get(so)?.reshape(&[batch, t, c])?)
        });
        Ok(out)
    }
}

impl Block {
    fn forward(&self, b: &mut Builder, cfg: &VitConfig, x: V) -> Result<V> {
        let h = self.norm1.forward(b, x)?;
        let qkv = self.qkv.forward_rows(b, h)?;
        let heads = self.attention(b, cfg, qkv);
        let branch = self.proj.forward_rows(b, heads)?;
        let mid = self.add(b, x, branch);
        let h = self.norm2.forward(b, mid)?;
        let h = self.fc1.forward_rows(b, h)?;
        let h = self.gelu(b, h);
        let branch = self.fc2.forward_rows(b, h)?;
        Ok(self.add(b, mid, branch))
    }

    /// Multi-head self-attention of packed qkv (B * T, 3C): the heads (B * T, C).
    fn attention(&self, b: &mut Builder, cfg: &VitConfig, qkv: V) -> V {
        let rows = b.p.shape(qkv)[0];
        let (t, c, heads) = (cfg.tokens(), cfg.width, cfg.heads);
        let out = b.p.value(&[rows, c]);
        let mut n = b.p.node(format!("{}.attn", self.name));
        let (sq, so) = (n.read(qkv), n.write(out));
        n.record(move |rec, io| {
            let tokens = |x: &Tensor| x.reshape(&[rows / t, t, x.shape[1]]);
            packed_qkv_attention(rec, heads, &tokens(io.get(sq)?)?, &tokens(io.get(so)?)?)
        });
        out
    }

    /// The residual x + y.
    fn add(&self, b: &mut Builder, x: V, y: V) -> V {
        let out = b.p.value(&b.p.shape(x).to_vec());
        let mut n = b.p.node(format!("{} residual", self.name));
        let (sx, sy, so) = (n.read(x), n.read(y), n.write(out));
        n.record(move |rec, io| binary(rec, BinaryOp::Add, io.get(sx)?, io.get(sy)?, io.get(so)?));
        out
    }

    /// The MLP's exact-erf GELU.
    fn gelu(&self, b: &mut Builder, x: V) -> V {
        let out = b.p.value(&b.p.shape(x).to_vec());
        let mut n = b.p.node(format!("{}.mlp.act", self.name));
        let (sx, so) = (n.read(x), n.write(out));
        n.record(move |rec, io| unary(rec, UnaryOp::Gelu, io.get(sx)?, io.get(so)?));
        out
    }
}

/// All ViT parameters on the GPU: the Linear weights transposed, (IN, OUT), for the GEMM; the
/// class token (C) and position embedding (T, C) without timm's leading ones.
pub struct VitWeights {
    pub config: VitConfig,
    net: Vit,
    tensors: Tensors,
}

fn transpose(v: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    let mut t = vec![0f32; v.len()];
    for r in 0..rows {
        for c in 0..cols {
            t[c * rows + r] = v[r * cols + c];
        }
    }
    t
}

impl VitWeights {
    /// Loads every parameter of `config` through `get(timm name) -> (values, shape)`; a
    /// missing, wrongly shaped or non-finite tensor is an error that names it. Each tensor is
    /// its own upload (ViT-H is 2.5 GB in f32).
    pub fn load(
        ctx: &Context,
        config: VitConfig,
        mut get: impl FnMut(&str) -> Option<(Vec<f32>, Vec<usize>)>,
    ) -> Result<Self> {
        config.check()?;
        let (net, params) = Vit::declare(&config);
        let transposed: Vec<&str> = net.linears().map(|l| l.weight.name()).collect();
        let mut map = BTreeMap::new();
        for spec in params.specs() {
            let name = spec.name.clone();
            let (values, found) = get(&name).ok_or_else(|| VitError::MissingParameter { name: name.clone() })?;
            if found != spec.shape || values.len() != found.iter().product::<usize>() {
                return Err(VitError::ParameterShape { name, expected: spec.shape.clone(), found }.into());
            }
            if let Some(index) = values.iter().position(|v| !v.is_finite()) {
                return Err(VitError::NonFinite { name, index, value: values[index] }.into());
            }
            let (key, tensor) = match spec.shape[..] {
                [out, inp] if transposed.contains(&name.as_str()) => {
                    let key = transposed_name(&name);
                    (key.clone(), ctx.upload(&transpose(&values, out, inp), &[inp, out], &key)?)
                }
                // cls_token (1, 1, C) and pos_embed (1, T, C).
                [1, t, c] => {
                    let shape = if name == net.embed.cls.name() { vec![c] } else { vec![t, c] };
                    let t = ctx.upload(&values, &shape, &name)?;
                    (name, t)
                }
                _ => {
                    let t = ctx.upload(&values, &spec.shape, &name)?;
                    (name, t)
                }
            };
            map.insert(key, tensor);
        }
        Ok(VitWeights { config, net, tensors: Tensors::new(NET, map) })
    }
}

/// A recorded `forward_features` for `batch` images: write `image` (B, 3, S, S), run
/// `graph`, read `out` (B, 1 + G^2, C).
pub struct VitForward {
    pub batch: usize,
    pub image: Tensor,
    pub out: Tensor,
    pub graph: CommandGraph,
}

impl VitForward {
    /// Records the forward, its activations planned into one arena.
    pub fn record(ctx: &Context, w: &VitWeights, batch: usize) -> Result<Self> {
        let cfg = w.config;
        if batch == 0 {
            return Err(Error::invalid("ViT batch must be at least 1"));
        }
        let (s, t, c) = (cfg.image_size, cfg.tokens(), cfg.width);
        let image = ctx.tensor(&[batch, 3, s, s], DType::F32, "vit image")?;
        let out = ctx.tensor(&[batch, t, c], DType::F32, "vit features")?;
        let mut b = Builder { p: Planner::new(ctx, "vit forward"), w: &w.tensors };
        let (xin, xout) = (b.p.external(&image), b.p.external(&out.reshape(&[batch * t, c])?));
        w.net.forward(&mut b, &cfg, xin, xout)?;
        let graph = b.p.finish()?.graph;
        Ok(VitForward { batch, image, out, graph })
    }

    /// Features of `images` (B x 3 x S x S normalised floats): (B, 1 + G^2, C) values.
    pub fn run(&self, ctx: &Context, images: &[f32]) -> Result<Vec<f32>> {
        ctx.write(&self.image, images)?;
        self.graph.run()?;
        Ok(ctx.read(&self.out)?)
    }
}

impl VitWeights {
    /// Loads a ViT file in timm, OpenCLIP or Hugging Face CLIP layout (safetensors or
    /// torch.save); the configuration comes from the shapes, `heads` from the argument, the
    /// file's metadata (las-vk ViT files) or the CLIP default (width / 80). Tensors the
    /// configuration does not use fail.
    pub fn open(ctx: &Context, path: &Path, heads: Option<usize>) -> Result<Self> {
        let (tensors, meta) = crate::vit_convert::read(path)?;
        Self::from_tensors(ctx, tensors, meta, path, heads)
    }

    /// [`VitWeights::open`] on a file's bytes in memory (the bundled ViT); `name` labels errors.
    pub fn open_bytes(ctx: &Context, bytes: &[u8], name: &Path, heads: Option<usize>) -> Result<Self> {
        let (tensors, meta) = crate::vit_convert::read_bytes(bytes.to_vec(), name)?;
        Self::from_tensors(ctx, tensors, meta, name, heads)
    }

    fn from_tensors(
        ctx: &Context,
        tensors: crate::vit_convert::Tensors,
        meta: BTreeMap<String, String>,
        path: &Path,
        heads: Option<usize>,
    ) -> Result<Self> {
        use crate::vit_convert::{infer_config, to_timm};
        let mut t = to_timm(tensors).map_err(|e| e.in_file(path))?;
        let heads = heads.or_else(|| meta.get("heads").and_then(|h| h.parse().ok()));
        let eps = meta.get("eps").and_then(|e| e.parse().ok());
        let cfg = infer_config(&t, heads, eps).map_err(|e| e.in_file(path))?;
        cfg.check_tensors(t.iter().map(|(k, (s, _))| (k.as_str(), s.as_slice()))).map_err(|e| e.in_file(path))?;
        let in_file = |e: Error| match e {
            Error::Vit { error, .. } => error.in_file(path),
            other => other,
        };
        Self::load(ctx, cfg, |name| t.remove(name).map(|(s, v)| (v, s))).map_err(in_file)
    }
}
