//! The ViT encoder against timm's `forward_features` (tools/fixtures/make_vit_fixtures.py:
//! a CLIP-style tower at odd sizes with batch 2, a plain ViT, one block at the official
//! width), and its new kernels (LayerNorm, exact-erf GELU, patch embedding) against plain-Rust
//! references on fresh random inputs.

use lasvk_engine::ops::elementwise::{unary, UnaryOp};
use lasvk_engine::ops::layer_norm::layer_norm;
use lasvk_engine::ops::patch_embed::{patch_embed, PatchEmbedWeights};
use lasvk_graph::vit::{VitConfig, VitForward, VitWeights};
use lasvk_tests::reference;
use lasvk_tests::{assert_close_global, hash_uniform, Fixture, Gpu, Rng};

/// f32 against timm's f32 (different summation orders): max |out-ref| / max |ref|.
const TOL_TIMM: f64 = 1e-4;
/// f32 kernels against f64 references.
const TOL: f64 = 1e-5;

/// The fixture's weights: the same hash, per tensor in sorted-name order, as the script.
fn hashed_weights(cfg: &VitConfig, seed: u64) -> std::collections::HashMap<String, (Vec<f32>, Vec<usize>)> {
    let mut params = cfg.parameters();
    params.sort();
    params
        .into_iter()
        .enumerate()
        .map(|(i, (name, shape))| {
            let n: usize = shape.iter().product();
            let u = hash_uniform(seed * 1000 + i as u64, n);
            let is_gamma = ["norm1.weight", "norm2.weight"].iter().any(|s| name.ends_with(s))
                || name == "norm.weight"
                || name == "norm_pre.weight";
            let v: Vec<f32> = if is_gamma {
                u.iter().map(|&x| 1.0 + 0.1 * x).collect()
            } else if name.ends_with(".bias") {
                u.iter().map(|&x| 0.1 * x).collect()
            } else if name == "cls_token" || name == "pos_embed" {
                u.iter().map(|&x| 0.5 * x).collect()
            } else {
                let fan_in: usize = shape[1..].iter().product();
                let s = 1.0 / (fan_in as f64).sqrt();
                u.iter().map(|&x| (f64::from(x) * s) as f32).collect()
            };
            (name, (v, shape))
        })
        .collect()
}

/// The ViT configuration of a fixture case.
fn case_config(case: &lasvk_tests::fixtures::Case<'_>) -> VitConfig {
    VitConfig {
        image_size: case.usize("image"),
        patch: case.usize("patch"),
        width: case.usize("width"),
        depth: case.usize("depth"),
        heads: case.usize("heads"),
        mlp: case.usize("mlp"),
        pre_norm: case.flag("pre_norm"),
        eps: case.f64("eps") as f32,
    }
}

#[test]
fn vit_matches_timm() {
    let gpu = Gpu::new();
    let fixture = Fixture::vit("vit");
    let cases = fixture.cases();
    assert_eq!(cases.len(), 3, "clip_small, plain_small, vit_h_block");
    for case in cases {
        let cfg = case_config(&case);
        let seed = case.usize("seed") as u64;
        let mut weights = hashed_weights(&cfg, seed);
        // Parameter shapes follow timm's (cls (1, 1, C), pos (1, T, C)); the loader wants those.
        let w = VitWeights::load(gpu.ctx(), cfg, |name| weights.remove(name)).unwrap();
        assert!(weights.is_empty(), "unused parameters: {:?}", weights.keys().collect::<Vec<_>>());
        let batch = case.usize("batch");
        let fwd = VitForward::record(gpu.ctx(), &w, batch).unwrap();
        let (image, shape) = case.tensor("image");
        assert_eq!(shape, [batch, 3, cfg.image_size, cfg.image_size]);
        gpu.ctx().poison(&fwd.out).unwrap();
        let got = fwd.run(gpu.ctx(), &image).unwrap();
        let (want, out_shape) = case.tensor("out");
        assert_eq!(out_shape, [batch, cfg.tokens(), cfg.width]);
        assert_close_global(&format!("vit {} {cfg:?}", case.id()), &got, &want, TOL_TIMM);
        drop((fwd, w));
    }
    gpu.finish();
}

#[test]
fn vit_rejects_missing_and_misshapen_parameters() {
    let gpu = Gpu::new();
    let cfg =
        VitConfig { image_size: 28, patch: 14, width: 16, depth: 1, heads: 2, mlp: 32, pre_norm: true, eps: 1e-5 };
    let mut weights = hashed_weights(&cfg, 1);
    weights.remove("blocks.0.mlp.fc2.bias");
    let e = VitWeights::load(gpu.ctx(), cfg, |n| weights.get(n).cloned()).err().unwrap().to_string();
    assert!(e.contains("`blocks.0.mlp.fc2.bias` is missing"), "{e}");
    let mut weights = hashed_weights(&cfg, 1);
    weights.get_mut("pos_embed").unwrap().1 = vec![1, 4, 16];
    let e = VitWeights::load(gpu.ctx(), cfg, |n| weights.get(n).cloned()).err().unwrap().to_string();
    assert!(e.contains("`pos_embed` has shape [1, 4, 16], expected [1, 5, 16]"), "{e}");
    let bad = VitConfig { heads: 3, ..cfg };
    assert!(VitWeights::load(gpu.ctx(), bad, |_| None).is_err(), "16 channels do not split into 3 heads");
    gpu.finish();
}

#[test]
fn layer_norm_and_gelu_match_reference() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("layer_norm_and_gelu_match_reference");
    for (rows, c, eps) in [(1, 1, 1e-5), (257, 48, 1e-5), (5, 1280, 1e-6), (3, 67, 1e-5)] {
        // Offset 2: a naive E[x^2] - E[x]^2 in f32 would lose digits.
        let x: Vec<f32> = rng.vec(rows * c, 1.5).into_iter().map(|v| v + 2.0).collect();
        let (gamma, beta) = (rng.vec(c, 1.0), rng.vec(c, 0.5));
        let (tx, tg, tb) =
            (gpu.upload(&x, &[rows, c], "x"), gpu.upload(&gamma, &[c], "gamma"), gpu.upload(&beta, &[c], "beta"));
        let out = gpu.poisoned(&[rows, c], "out");
        let mut rec = gpu.ctx().recorder("layer_norm");
        layer_norm(&mut rec, eps, &tx, &tg, &tb, &out).unwrap();
        rec.finish().unwrap().run().unwrap();
        let want = reference::layer_norm(&x, c, eps, &gamma, &beta);
        assert_close_global(&format!("layer_norm {rows}x{c}"), &gpu.read(&out), &want, TOL);
    }
    for n in [1, 1000, 4099] {
        let x = rng.vec(n, 6.0);
        let tx = gpu.upload(&x, &[n], "x");
        let out = gpu.poisoned(&[n], "out");
        let mut rec = gpu.ctx().recorder("gelu");
        unary(&mut rec, UnaryOp::Gelu, &tx, &out).unwrap();
        rec.finish().unwrap().run().unwrap();
        let got = gpu.read(&out);
        let want = reference::gelu(&x);
        assert_close_global(&format!("gelu n={n}"), &got, &want, TOL);
        // Elementwise too: the negative tail keeps its relative precision. 1e-5: f32 rounding
        // of z^2 inside exp(-z^2) alone costs z^2 * 1.2e-7 relative, ~4e-6 at x = -6.
        for (i, (&g, &r)) in got.iter().zip(&want).enumerate() {
            assert!((g - r).abs() <= 1e-5 * r.abs().max(1e-3), "gelu({}) = {g}, reference {r} (index {i})", x[i]);
        }
    }
    gpu.finish();
}

#[test]
fn patch_embed_matches_reference() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("patch_embed_matches_reference");
    for (b, c, p, g, bias) in [(2, 5, 3, 4, true), (1, 33, 14, 2, false), (3, 8, 1, 3, true)] {
        let s = p * g;
        let t = 1 + g * g;
        let img = rng.vec(b * 3 * s * s, 1.0);
        let w = rng.vec(c * 3 * p * p, 0.3);
        let bvec = rng.vec(c, 0.5);
        let cls = rng.vec(c, 0.5);
        let pos = rng.vec(t * c, 0.5);
        let (ti, tw, tbias, tc, tp) = (
            gpu.upload(&img, &[b, 3, s, s], "image"),
            gpu.upload(&w, &[c, 3, p, p], "proj"),
            gpu.upload(&bvec, &[c], "bias"),
            gpu.upload(&cls, &[c], "cls"),
            gpu.upload(&pos, &[t, c], "pos"),
        );
        let out = gpu.poisoned(&[b, t, c], "tokens");
        let weights = PatchEmbedWeights { proj: &tw, bias: bias.then_some(&tbias), cls: &tc, pos: &tp };
        let mut rec = gpu.ctx().recorder("patch_embed");
        patch_embed(&mut rec, &ti, &weights, &out).unwrap();
        rec.finish().unwrap().run().unwrap();
        let mut want = vec![0f32; b * t * c];
        for bi in 0..b {
            for tok in 0..t {
                for ch in 0..c {
                    let mut v =
                        if tok == 0 { f64::from(cls[ch]) } else { f64::from(if bias { bvec[ch] } else { 0.0 }) };
                    if tok > 0 {
                        let (py, px) = ((tok - 1) / g, (tok - 1) % g);
                        for ci in 0..3 {
                            for ky in 0..p {
                                for kx in 0..p {
                                    let iv = img[((bi * 3 + ci) * s + py * p + ky) * s + px * p + kx];
                                    v += f64::from(w[((ch * 3 + ci) * p + ky) * p + kx]) * f64::from(iv);
                                }
                            }
                        }
                    }
                    want[(bi * t + tok) * c + ch] = (v + f64::from(pos[tok * c + ch])) as f32;
                }
            }
        }
        assert_close_global(&format!("patch_embed b={b} c={c} p={p} g={g}"), &gpu.read(&out), &want, TOL);
    }
    gpu.finish();
}

/// The key layouts of docs/spec-notes.md section 10, written from the timm side: timm tensors renamed to OpenCLIP's
/// (`visual.*`) or Hugging Face's (`vision_model.*`, qkv split into q/k/v) layout.
fn relayout(
    timm: &std::collections::HashMap<String, (Vec<f32>, Vec<usize>)>,
    hf: bool,
    depth: usize,
) -> lasvk_graph::vit_convert::Tensors {
    let mut out = lasvk_graph::vit_convert::Tensors::new();
    let get = |n: &str| timm[n].clone();
    let mut put = |n: String, (v, s): (Vec<f32>, Vec<usize>)| {
        out.insert(n, (s, v));
    };
    let (cls, cs) = get("cls_token");
    let (pos, ps) = get("pos_embed");
    let (root, emb) = if hf { ("vision_model.", "vision_model.embeddings.") } else { ("visual.", "visual.") };
    put(format!("{emb}class_embedding"), (cls, vec![cs[2]]));
    put(
        if hf { format!("{emb}position_embedding.weight") } else { format!("{emb}positional_embedding") },
        (pos, ps[1..].to_vec()),
    );
    put(
        if hf { format!("{emb}patch_embedding.weight") } else { format!("{emb}conv1.weight") },
        get("patch_embed.proj.weight"),
    );
    for p in ["weight", "bias"] {
        put(format!("{root}{}.{p}", if hf { "pre_layrnorm" } else { "ln_pre" }), get(&format!("norm_pre.{p}")));
        put(format!("{root}{}.{p}", if hf { "post_layernorm" } else { "ln_post" }), get(&format!("norm.{p}")));
    }
    for i in 0..depth {
        let t = |s: &str| get(&format!("blocks.{i}.{s}"));
        let b =
            if hf { format!("vision_model.encoder.layers.{i}.") } else { format!("visual.transformer.resblocks.{i}.") };
        let pairs: &[(&str, &str, &str)] = &[
            ("norm1.weight", "ln_1.weight", "layer_norm1.weight"),
            ("norm1.bias", "ln_1.bias", "layer_norm1.bias"),
            ("attn.proj.weight", "attn.out_proj.weight", "self_attn.out_proj.weight"),
            ("attn.proj.bias", "attn.out_proj.bias", "self_attn.out_proj.bias"),
            ("norm2.weight", "ln_2.weight", "layer_norm2.weight"),
            ("norm2.bias", "ln_2.bias", "layer_norm2.bias"),
            ("mlp.fc1.weight", "mlp.c_fc.weight", "mlp.fc1.weight"),
            ("mlp.fc1.bias", "mlp.c_fc.bias", "mlp.fc1.bias"),
            ("mlp.fc2.weight", "mlp.c_proj.weight", "mlp.fc2.weight"),
            ("mlp.fc2.bias", "mlp.c_proj.bias", "mlp.fc2.bias"),
        ];
        for (timm_name, clip, hfn) in pairs {
            put(format!("{b}{}", if hf { hfn } else { clip }), t(timm_name));
        }
        for p in ["weight", "bias"] {
            let (v, s) = t(&format!("attn.qkv.{p}"));
            if hf {
                let c = s[0] / 3;
                let per = v.len() / 3;
                for (k, part) in ["q_proj", "k_proj", "v_proj"].iter().enumerate() {
                    let mut shape = s.clone();
                    shape[0] = c;
                    put(format!("{b}self_attn.{part}.{p}"), (v[k * per..(k + 1) * per].to_vec(), shape));
                }
            } else {
                put(format!("{b}attn.in_proj_{p}"), (v, s));
            }
        }
    }
    // Things the converter must drop: a projection head and a text tower.
    put(format!("{root}{}", if hf { "visual_projection.weight" } else { "proj" }), (vec![0.0; 4], vec![2, 2]));
    put("transformer.resblocks.0.ln_1.weight".into(), (vec![1.0; 2], vec![2]));
    out
}

#[test]
fn openclip_and_hugging_face_layouts_convert_to_timm_and_files_load() {
    use lasvk_graph::vit_convert::{infer_config, to_timm, write, VitLayout};
    let gpu = Gpu::new();
    let fixture = Fixture::vit("vit");
    let case = fixture.cases().into_iter().find(|c| c.id().ends_with("clip_small")).unwrap();
    let cfg = case_config(&case);
    let timm = hashed_weights(&cfg, case.usize("seed") as u64);
    let want: lasvk_graph::vit_convert::Tensors =
        timm.iter().map(|(k, (v, s))| (k.clone(), (s.clone(), v.clone()))).collect();
    for hf in [false, true] {
        let src = relayout(&timm, hf, cfg.depth);
        let layout = VitLayout::detect(&src).unwrap();
        assert_eq!(layout, if hf { VitLayout::HuggingFace } else { VitLayout::OpenClip });
        let mut got = to_timm(src).unwrap();
        got.retain(|k, _| !k.starts_with("transformer."));
        assert_eq!(got.keys().collect::<Vec<_>>(), want.keys().collect::<Vec<_>>(), "{layout:?}: names");
        assert!(got == want, "{layout:?}: values or shapes differ from timm's");
    }
    // heads = 3 is not the CLIP default (48 / 80 does not divide): the file records it.
    assert_eq!(infer_config(&want, Some(3), None).unwrap(), cfg);
    let dir = std::env::temp_dir().join(format!("lasvk_vit_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (image, _) = case.tensor("image");
    let (expected, _) = case.tensor("out");
    for (half, tol) in [(false, TOL_TIMM), (true, 1e-2)] {
        let path = dir.join(format!("vit_half{half}.safetensors"));
        write(&path, &want, &cfg, "test", half).unwrap();
        let w = VitWeights::open(gpu.ctx(), &path, None).unwrap();
        assert_eq!(w.config, cfg, "config from the shapes and the metadata");
        let fwd = VitForward::record(gpu.ctx(), &w, 2).unwrap();
        let got = fwd.run(gpu.ctx(), &image).unwrap();
        assert_close_global(&format!("vit from a file, f16 weights {half}"), &got, &expected, tol);
        drop((fwd, w));
    }
    let e = VitWeights::open(gpu.ctx(), &dir.join("missing.safetensors"), None).err().unwrap().to_string();
    assert!(e.contains("missing.safetensors"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
    gpu.finish();
}
