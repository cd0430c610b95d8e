//! The ViT image encoder of the sketch path (docs/spec-notes.md section 10): timm's
//! VisionTransformer `forward_features` for any width, depth, heads and patch size: patch
//! embedding, class token, position embedding, optional norm_pre (CLIP towers), pre-LN blocks
//! (attention, exact-erf GELU MLP), and the final norm over every token. Parameters under
//! timm's names; the official backbone is `vit_huge_patch14_clip_224.laion2b` (VitConfig::VIT_H14).

use lasvk_engine::ops::attention::packed_qkv_attention;
use lasvk_engine::ops::elementwise::{binary, unary, BinaryOp, UnaryOp};
use lasvk_engine::ops::gemm::{gemm, GemmKernel};
use lasvk_engine::ops::layer_norm::layer_norm;
use lasvk_engine::ops::patch_embed::{patch_embed, PatchEmbedWeights};
use lasvk_engine::{CommandGraph, Context, DType, Error, Result, Tensor};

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

    fn check(&self) -> Result<()> {
        let ok = self.patch > 0
            && self.image_size.is_multiple_of(self.patch)
            && self.heads > 0
            && self.width.is_multiple_of(self.heads)
            && self.depth > 0
            && self.mlp > 0;
        if ok {
            Ok(())
        } else {
            Err(Error::Invalid(format!("invalid ViT configuration {self:?}")))
        }
    }

    /// Every parameter (timm name, shape) this configuration has.
    pub fn parameters(&self) -> Vec<(String, Vec<usize>)> {
        let (c, p, h) = (self.width, self.patch, self.mlp);
        let mut v = vec![
            ("cls_token".to_string(), vec![1, 1, c]),
            ("pos_embed".to_string(), vec![1, self.tokens(), c]),
            ("patch_embed.proj.weight".to_string(), vec![c, 3, p, p]),
        ];
        if self.pre_norm {
            v.push(("norm_pre.weight".into(), vec![c]));
            v.push(("norm_pre.bias".into(), vec![c]));
        } else {
            v.push(("patch_embed.proj.bias".into(), vec![c]));
        }
        for i in 0..self.depth {
            let b = |s: &str| format!("blocks.{i}.{s}");
            for (name, shape) in [
                ("norm1.weight", vec![c]),
                ("norm1.bias", vec![c]),
                ("attn.qkv.weight", vec![3 * c, c]),
                ("attn.qkv.bias", vec![3 * c]),
                ("attn.proj.weight", vec![c, c]),
                ("attn.proj.bias", vec![c]),
                ("norm2.weight", vec![c]),
                ("norm2.bias", vec![c]),
                ("mlp.fc1.weight", vec![h, c]),
                ("mlp.fc1.bias", vec![h]),
                ("mlp.fc2.weight", vec![c, h]),
                ("mlp.fc2.bias", vec![c]),
            ] {
                v.push((b(name), shape));
            }
        }
        v.push(("norm.weight".into(), vec![c]));
        v.push(("norm.bias".into(), vec![c]));
        v
    }
}

/// A LayerNorm's affine parameters.
pub struct Norm {
    pub gamma: Tensor,
    pub beta: Tensor,
}

/// One pre-LN block; Linear weights stored transposed, (IN, OUT), for the GEMM.
pub struct VitBlock {
    pub norm1: Norm,
    pub qkv_t: Tensor,
    pub qkv_bias: Tensor,
    pub proj_t: Tensor,
    pub proj_bias: Tensor,
    pub norm2: Norm,
    pub fc1_t: Tensor,
    pub fc1_bias: Tensor,
    pub fc2_t: Tensor,
    pub fc2_bias: Tensor,
}

/// All ViT parameters on the GPU.
pub struct VitWeights {
    pub config: VitConfig,
    pub patch: Tensor,
    pub patch_bias: Option<Tensor>,
    pub cls: Tensor,
    pub pos: Tensor,
    pub norm_pre: Option<Norm>,
    pub blocks: Vec<VitBlock>,
    pub norm: Norm,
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
    /// missing or wrongly shaped tensor is an error that names it.
    pub fn load(
        ctx: &Context,
        config: VitConfig,
        mut get: impl FnMut(&str) -> Option<(Vec<f32>, Vec<usize>)>,
    ) -> Result<Self> {
        config.check()?;
        let shapes: std::collections::HashMap<String, Vec<usize>> = config.parameters().into_iter().collect();
        let mut fetch = |name: &str| -> Result<Vec<f32>> {
            let want = &shapes[name];
            let (v, shape) = get(name).ok_or_else(|| Error::Invalid(format!("ViT parameter `{name}` is missing")))?;
            if &shape != want || v.len() != want.iter().product::<usize>() {
                return Err(Error::Invalid(format!("ViT parameter `{name}` has shape {shape:?}, expected {want:?}")));
            }
            Ok(v)
        };
        let c = config.width;
        let mut up = |name: &str, shape: &[usize]| -> Result<Tensor> { ctx.upload(&fetch(name)?, shape, name) };
        let patch = up("patch_embed.proj.weight", &[c, 3, config.patch, config.patch])?;
        let patch_bias = if config.pre_norm { None } else { Some(up("patch_embed.proj.bias", &[c])?) };
        let cls = up("cls_token", &[c])?;
        let pos = up("pos_embed", &[config.tokens(), c])?;
        let mut norm = |prefix: &str| -> Result<Norm> {
            Ok(Norm { gamma: up(&format!("{prefix}.weight"), &[c])?, beta: up(&format!("{prefix}.bias"), &[c])? })
        };
        let norm_pre = if config.pre_norm { Some(norm("norm_pre")?) } else { None };
        let final_norm = norm("norm")?;
        let mut blocks = Vec::new();
        for i in 0..config.depth {
            let b = |s: &str| format!("blocks.{i}.{s}");
            let mut linear_t = |name: &str, out: usize, inp: usize| -> Result<Tensor> {
                let w = fetch(&b(name))?;
                ctx.upload(&transpose(&w, out, inp), &[inp, out], &b(name))
            };
            let h = config.mlp;
            let qkv_t = linear_t("attn.qkv.weight", 3 * c, c)?;
            let proj_t = linear_t("attn.proj.weight", c, c)?;
            let fc1_t = linear_t("mlp.fc1.weight", h, c)?;
            let fc2_t = linear_t("mlp.fc2.weight", c, h)?;
            let mut vector = |name: &str, n: usize| -> Result<Tensor> { ctx.upload(&fetch(&b(name))?, &[n], &b(name)) };
            blocks.push(VitBlock {
                norm1: Norm { gamma: vector("norm1.weight", c)?, beta: vector("norm1.bias", c)? },
                qkv_bias: vector("attn.qkv.bias", 3 * c)?,
                proj_bias: vector("attn.proj.bias", c)?,
                norm2: Norm { gamma: vector("norm2.weight", c)?, beta: vector("norm2.bias", c)? },
                fc1_bias: vector("mlp.fc1.bias", h)?,
                fc2_bias: vector("mlp.fc2.bias", c)?,
                qkv_t,
                proj_t,
                fc1_t,
                fc2_t,
            });
        }
        Ok(VitWeights { config, patch, patch_bias, cls, pos, norm_pre, blocks, norm: final_norm })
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
    pub fn record(ctx: &Context, w: &VitWeights, batch: usize) -> Result<Self> {
        let cfg = w.config;
        if batch == 0 {
            return Err(Error::Invalid("ViT batch must be at least 1".into()));
        }
        let (c, h, t) = (cfg.width, cfg.mlp, cfg.tokens());
        let rows = batch * t;
        let s = cfg.image_size;
        let tensor = |shape: &[usize], label: &str| ctx.tensor(shape, DType::F32, label);
        let image = tensor(&[batch, 3, s, s], "vit image")?;
        let out = tensor(&[batch, t, c], "vit features")?;
        // The residual stream: `x` between blocks, `mid` between a block's attention and MLP.
        let stream = [tensor(&[rows, c], "vit stream a")?, tensor(&[rows, c], "vit stream b")?];
        let normed = tensor(&[rows, c], "vit normed")?;
        let qkv = tensor(&[rows, 3 * c], "vit qkv")?;
        let heads = tensor(&[rows, c], "vit heads")?;
        let branch = tensor(&[rows, c], "vit branch")?;
        let hidden = tensor(&[rows, h], "vit mlp hidden")?;
        let act = tensor(&[rows, h], "vit mlp act")?;

        let info = ctx.info().clone();
        let mut rec = ctx.recorder("vit forward");
        let embed = PatchEmbedWeights { proj: &w.patch, bias: w.patch_bias.as_ref(), cls: &w.cls, pos: &w.pos };
        let tokens3 = |x: &Tensor| x.reshape(&[batch, t, x.shape[1]]);
        match &w.norm_pre {
            Some(n) => {
                patch_embed(&mut rec, &image, &embed, &tokens3(&normed)?)?;
                layer_norm(&mut rec, cfg.eps, &normed, &n.gamma, &n.beta, &stream[0])?;
            }
            None => patch_embed(&mut rec, &image, &embed, &tokens3(&stream[0])?)?,
        }
        let lin = |rec: &mut lasvk_engine::Recorder, x: &Tensor, wt: &Tensor, b: &Tensor, y: &Tensor| {
            gemm(rec, x, wt, Some(b), y, GemmKernel::for_shape(&info, wt.shape[1]))
        };
        let (x, mid) = (&stream[0], &stream[1]);
        for blk in &w.blocks {
            layer_norm(&mut rec, cfg.eps, x, &blk.norm1.gamma, &blk.norm1.beta, &normed)?;
            lin(&mut rec, &normed, &blk.qkv_t, &blk.qkv_bias, &qkv)?;
            packed_qkv_attention(&mut rec, cfg.heads, &tokens3(&qkv)?, &tokens3(&heads)?)?;
            lin(&mut rec, &heads, &blk.proj_t, &blk.proj_bias, &branch)?;
            binary(&mut rec, BinaryOp::Add, x, &branch, mid)?;
            layer_norm(&mut rec, cfg.eps, mid, &blk.norm2.gamma, &blk.norm2.beta, &normed)?;
            lin(&mut rec, &normed, &blk.fc1_t, &blk.fc1_bias, &hidden)?;
            unary(&mut rec, UnaryOp::Gelu, &hidden, &act)?;
            lin(&mut rec, &act, &blk.fc2_t, &blk.fc2_bias, &branch)?;
            binary(&mut rec, BinaryOp::Add, mid, &branch, x)?;
        }
        layer_norm(&mut rec, cfg.eps, x, &w.norm.gamma, &w.norm.beta, &out.reshape(&[rows, c])?)?;
        let graph = rec.finish()?;
        Ok(VitForward { batch, image, out, graph })
    }

    /// Features of `images` (B x 3 x S x S normalised floats): (B, 1 + G^2, C) values.
    pub fn run(&self, ctx: &Context, images: &[f32]) -> Result<Vec<f32>> {
        ctx.write(&self.image, images)?;
        self.graph.run()?;
        ctx.read(&self.out)
    }
}

impl VitWeights {
    /// Loads a ViT file in timm, OpenCLIP or Hugging Face CLIP layout (safetensors or
    /// torch.save); the configuration comes from the shapes, `heads` from the argument, the
    /// file's metadata (las-vk ViT files) or the CLIP default (width / 80).
    pub fn open(ctx: &Context, path: &std::path::Path, heads: Option<usize>) -> Result<Self> {
        let (tensors, meta) = crate::vit_convert::read(path).map_err(Error::Invalid)?;
        Self::from_tensors(ctx, tensors, meta, path, heads)
    }

    /// [`VitWeights::open`] on a file's bytes in memory (the bundled ViT); `name` labels errors.
    pub fn open_bytes(ctx: &Context, bytes: &[u8], name: &std::path::Path, heads: Option<usize>) -> Result<Self> {
        let (tensors, meta) = crate::vit_convert::read_bytes(bytes.to_vec(), name).map_err(Error::Invalid)?;
        Self::from_tensors(ctx, tensors, meta, name, heads)
    }

    fn from_tensors(
        ctx: &Context,
        tensors: crate::vit_convert::Tensors,
        meta: std::collections::BTreeMap<String, String>,
        path: &std::path::Path,
        heads: Option<usize>,
    ) -> Result<Self> {
        use crate::vit_convert::{infer_config, to_timm};
        let invalid = |e: String| Error::Invalid(format!("{}: {e}", path.display()));
        let mut t = to_timm(tensors).map_err(invalid)?;
        let heads = heads.or_else(|| meta.get("heads").and_then(|h| h.parse().ok()));
        let eps = meta.get("eps").and_then(|e| e.parse().ok());
        let cfg = infer_config(&t, heads, eps).map_err(invalid)?;
        Self::load(ctx, cfg, |name| t.remove(name).map(|(s, v)| (v, s))).map_err(|e| invalid(e.to_string()))
    }
}
