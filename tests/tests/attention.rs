//! Attention: the official legacy QKV self-attention and AttentionBlock, nn.MultiheadAttention
//! with a boolean mask, and the view mask; against PyTorch fixtures and f64 CPU references.

use lasvk_engine::ops::attention::{multi_head_attention, qkv_attention, MhaScratch, MhaWeights};
use lasvk_engine::{DType, Tensor};
use lasvk_graph::ops::self_attention::{self_attention_block, SelfAttentionScratch, SelfAttentionWeights};
use lasvk_graph::ops::view_mask::view_mask;
use lasvk_tests::{assert_close_global, Fixture, Gpu, Rng};

/// Packs a (rows, s) 0/1 mask into rows of ceil(s/32) u32 words, as a u32 tensor.
fn upload_bits(gpu: &Gpu, mask: &[f32], shape: &[usize], label: &str) -> Tensor {
    let (rows, s) = (shape[..shape.len() - 1].iter().product::<usize>(), shape[shape.len() - 1]);
    let words = s.div_ceil(32);
    let mut bits = vec![0u32; rows * words];
    for r in 0..rows {
        for k in 0..s {
            if mask[r * s + k] != 0.0 {
                bits[r * words + k / 32] |= 1 << (k % 32);
            }
        }
    }
    let mut out_shape = shape.to_vec();
    *out_shape.last_mut().unwrap() = words;
    gpu.upload_u32(&bits, &out_shape, label)
}

/// f64 legacy attention for the listed queries of one sample: qkv (3C, T) -> (C, queries).
fn cpu_qkv_attention(qkv: &[f32], c: usize, heads: usize, t: usize, queries: &[usize]) -> Vec<Vec<f64>> {
    let d = c / heads;
    let at = |ch: usize, tok: usize| f64::from(qkv[ch * t + tok]);
    let mut out = vec![vec![0.0; queries.len()]; c];
    for h in 0..heads {
        let (qo, ko, vo) = (3 * h * d, 3 * h * d + d, 3 * h * d + 2 * d);
        for (qi, &n) in queries.iter().enumerate() {
            let scores: Vec<f64> = (0..t)
                .map(|k| (0..d).map(|ch| at(qo + ch, n) * at(ko + ch, k)).sum::<f64>() / (d as f64).sqrt())
                .collect();
            let m = scores.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let e: Vec<f64> = scores.iter().map(|s| (s - m).exp()).collect();
            let z: f64 = e.iter().sum();
            for ch in 0..d {
                out[h * d + ch][qi] = (0..t).map(|k| e[k] * at(vo + ch, k)).sum::<f64>() / z;
            }
        }
    }
    out
}

#[test]
fn qkv_attention_matches_pytorch() {
    let gpu = Gpu::new();
    for case in Fixture::load("self_attention").cases().into_iter().filter(|c| c.name.starts_with('c')) {
        let qkv = case.upload(&gpu, "qkv");
        let (want, os) = case.tensor("out");
        let out = gpu.poisoned(&os, "out");
        let mut rec = gpu.ctx().recorder("attention");
        qkv_attention(&mut rec, case.usize("heads"), &qkv, &out).unwrap();
        rec.finish().unwrap().run().unwrap();
        assert_close_global(&case.id(), &gpu.read(&out), &want, 1e-4);
    }
    gpu.finish();
}

#[test]
fn self_attention_block_matches_pytorch() {
    let gpu = Gpu::new();
    for case in Fixture::load("self_attention").cases().into_iter().filter(|c| c.name.starts_with("block")) {
        let x = case.upload(&gpu, "x");
        let t = ["norm_weight", "norm_bias", "qkv_weight", "qkv_bias", "proj_weight", "proj_bias"]
            .map(|k| case.upload(&gpu, k));
        let w = SelfAttentionWeights {
            norm_weight: &t[0],
            norm_bias: &t[1],
            qkv_weight: &t[2],
            qkv_bias: &t[3],
            proj_weight: &t[4],
            proj_bias: &t[5],
        };
        let (want, os) = case.tensor("out");
        let mut qkv_shape = os.clone();
        qkv_shape[1] *= 3;
        let (normed, qkv, heads) =
            (gpu.poisoned(&os, "normed"), gpu.poisoned(&qkv_shape, "qkv"), gpu.poisoned(&os, "heads"));
        let out = gpu.poisoned(&os, "out");
        let mut rec = gpu.ctx().recorder("attention block");
        let scratch = SelfAttentionScratch { normed: &normed, qkv: &qkv, heads: &heads };
        self_attention_block(&mut rec, case.usize("heads"), &x, &w, &scratch, &out).unwrap();
        rec.finish().unwrap().run().unwrap();
        assert_close_global(&case.id(), &gpu.read(&out), &want, 1e-4);
    }
    gpu.finish();
}

/// The official 16^3 level: T = 4096, C = 128, 4 heads, batch 2. Only qkv and out exist on the
/// device (no T x T scores, memory O(T)); sampled queries against f64.
#[test]
fn qkv_attention_at_16_cubed_is_linear_in_memory() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("qkv_attention_at_16_cubed_is_linear_in_memory");
    let (b, c, heads, t) = (2, 128, 4, 4096);
    let qkv_host = rng.vec(b * 3 * c * t, 2.0);
    let qkv = gpu.upload(&qkv_host, &[b, 3 * c, 16, 16, 16], "qkv");
    let out = gpu.poisoned(&[b, c, 16, 16, 16], "out");
    let before = gpu.ctx().memory_report().0;
    let mut rec = gpu.ctx().recorder("attention 16^3");
    qkv_attention(&mut rec, heads, &qkv, &out).unwrap();
    let graph = rec.finish().unwrap();
    graph.run().unwrap();
    let during = gpu.ctx().memory_report().0;
    // The graph may hold descriptor and query pools, but no buffer near T^2 floats per head.
    assert!(during - before < (t * t * 4 / 16) as u64, "attention allocated {} bytes", during - before);
    let got = gpu.read(&out);
    let queries: Vec<usize> = (0..24).map(|_| (rng.next_u64() % t as u64) as usize).chain([0, t - 1]).collect();
    for n in 0..b {
        let want = cpu_qkv_attention(&qkv_host[n * 3 * c * t..(n + 1) * 3 * c * t], c, heads, t, &queries);
        let g: Vec<f32> = (0..c)
            .flat_map(|ch| queries.iter().map(move |&q| (ch, q)))
            .map(|(ch, q)| got[(n * c + ch) * t + q])
            .collect();
        let w: Vec<f32> = want.iter().flatten().map(|&v| v as f32).collect();
        assert_close_global(&format!("T=4096 sample {n}"), &g, &w, 1e-4);
    }
    drop((graph, qkv, out));
    gpu.finish();
}

#[test]
fn view_mask_matches_official_views() {
    let gpu = Gpu::new();
    for case in Fixture::load("view_mask").cases() {
        let (p, _) = case.tensor("projection");
        let (want, ws) = case.tensor("mask");
        let r = case.usize("r");
        let proj = gpu.upload(&p, &[1, 3, 4], "projection");
        let out = gpu.poisoned_as(&[1, r * r * r, 8], DType::U32, "mask");
        let mut rec = gpu.ctx().recorder("mask");
        view_mask(&mut rec, &proj, r, case.f64("kernel") as f32, &out).unwrap();
        rec.finish().unwrap().run().unwrap();
        let bits = gpu.read_u32(&out);
        let mut wrong = 0;
        for n in 0..ws[0] {
            for k in 0..256 {
                let got = bits[n * 8 + k / 32] >> (k % 32) & 1;
                wrong += usize::from(got != want[n * 256 + k] as u32);
            }
        }
        assert_eq!(wrong, 0, "{}: {wrong} mask entries differ from the official mask", case.id());
    }
    gpu.finish();
}

/// Kernel sizes <= 0.657 are refused; just above, no voxel of any official view is fully masked.
#[test]
fn view_mask_kernel_size_boundary() {
    let gpu = Gpu::new();
    let fixture = Fixture::load("view_mask");
    for case in fixture.cases().into_iter().filter(|c| c.f64("kernel") == 4.0) {
        let (p, _) = case.tensor("projection");
        let r = case.usize("r");
        let proj = gpu.upload(&p, &[1, 3, 4], "projection");
        let out = gpu.poisoned_as(&[1, r * r * r, 8], DType::U32, "mask");
        let mut rec = gpu.ctx().recorder("mask");
        for bad in [0.657f32, 0.6, 0.0, -1.0, f32::NAN] {
            let err = view_mask(&mut rec, &proj, r, bad, &out).unwrap_err().to_string();
            assert!(err.contains("kernel size") && err.contains("0.657"), "{err}");
        }
        view_mask(&mut rec, &proj, r, 0.6575, &out).unwrap();
        rec.finish().unwrap().run().unwrap();
        let bits = gpu.read_u32(&out);
        for n in 0..r * r * r {
            let blocked: u32 = bits[n * 8..n * 8 + 8].iter().map(|w| w.count_ones()).sum();
            assert!(blocked < 256, "{}: voxel {n} sees no patch at kernel 0.6575", case.id());
        }
    }
    gpu.finish();
}

#[test]
fn multi_head_attention_matches_pytorch() {
    let gpu = Gpu::new();
    for case in Fixture::load("mha").cases() {
        let (b, c, n, s) = (case.usize("b"), case.usize("c"), case.usize("n"), case.usize("s"));
        let heads = case.usize("heads");
        let t = ["q", "k", "v", "in_proj_weight", "in_proj_bias", "out_proj_weight", "out_proj_bias"]
            .map(|k| case.upload(&gpu, k));
        let w = MhaWeights { in_proj_weight: &t[3], in_proj_bias: &t[4], out_proj_weight: &t[5], out_proj_bias: &t[6] };
        let (want, os) = case.tensor("out");
        let scratch_q = gpu.poisoned(&[b, n, c], "q'");
        let scratch_k = gpu.poisoned(&[b, s, c], "k'");
        let scratch_v = gpu.poisoned(&[b, s, c], "v'");
        let scratch_h = gpu.poisoned(&[b, n, c], "heads");
        let scratch = MhaScratch { q: &scratch_q, k: &scratch_k, v: &scratch_v, heads: &scratch_h };
        // The fixture's mask, and the same mask computed on the GPU from the projections.
        let mut masks = vec![None];
        if case.flag("masked") {
            let (m, ms) = case.tensor("mask");
            masks.push(Some(upload_bits(&gpu, &m, &ms, "mask")));
            let (p, _) = case.tensor("projection");
            let proj = gpu.upload(&p, &[b, 3, 4], "projection");
            let gm = gpu.poisoned_as(&[b, n, 8], DType::U32, "gpu mask");
            let mut rec = gpu.ctx().recorder("mask");
            view_mask(&mut rec, &proj, case.usize("r"), case.f64("kernel") as f32, &gm).unwrap();
            rec.finish().unwrap().run().unwrap();
            masks[0] = Some(gm);
        }
        for mask in &masks {
            let out = gpu.poisoned(&os, "out");
            let mut rec = gpu.ctx().recorder("mha");
            multi_head_attention(&mut rec, heads, &t[0], &t[1], &t[2], &w, mask.as_ref(), &scratch, &out).unwrap();
            rec.finish().unwrap().run().unwrap();
            let what = format!("{} mask={}", case.id(), mask.as_ref().map_or("none", |m| m.label()));
            assert_close_global(&what, &gpu.read(&out), &want, 1e-4);
        }
    }
    gpu.finish();
}

/// Small random MHA cases against the f64 CPU reference, with a random mask that leaves every
/// row at least one key (odd key counts: the mask words and key blocks end mid-way; 300 queries:
/// several queries a lane on CPU drivers, the last workgroup part-filled).
#[test]
fn multi_head_attention_matches_cpu_reference() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("multi_head_attention_matches_cpu_reference");
    for (b, n, s, c, heads) in [(2, 5, 37, 8, 2), (1, 9, 256, 16, 4), (2, 3, 1, 4, 1), (2, 300, 37, 8, 2)] {
        let host = |len: usize, scale: f32, rng: &mut Rng| rng.vec(len, scale);
        let (q, k, v) =
            (host(b * n * c, 1.0, &mut rng), host(b * s * c, 1.0, &mut rng), host(b * s * c, 1.0, &mut rng));
        let (iw, ib) = (host(3 * c * c, 0.5, &mut rng), host(3 * c, 0.1, &mut rng));
        let (ow, ob) = (host(c * c, 0.5, &mut rng), host(c, 0.1, &mut rng));
        let mask: Vec<bool> =
            (0..b * n * s).map(|i| i % s != (i / s) % s && rng.next_u64().is_multiple_of(3)).collect();
        let t = [
            gpu.upload(&q, &[b, n, c], "q"),
            gpu.upload(&k, &[b, s, c], "k"),
            gpu.upload(&v, &[b, s, c], "v"),
            gpu.upload(&iw, &[3 * c, c], "in_proj_weight"),
            gpu.upload(&ib, &[3 * c], "in_proj_bias"),
            gpu.upload(&ow, &[c, c], "out_proj_weight"),
            gpu.upload(&ob, &[c], "out_proj_bias"),
        ];
        let w = MhaWeights { in_proj_weight: &t[3], in_proj_bias: &t[4], out_proj_weight: &t[5], out_proj_bias: &t[6] };
        let mask_f: Vec<f32> = mask.iter().map(|&m| f32::from(u8::from(m))).collect();
        let tm = upload_bits(&gpu, &mask_f, &[b, n, s], "mask");
        let sq = [
            gpu.poisoned(&[b, n, c], "q'"),
            gpu.poisoned(&[b, s, c], "k'"),
            gpu.poisoned(&[b, s, c], "v'"),
            gpu.poisoned(&[b, n, c], "h"),
        ];
        let scratch = MhaScratch { q: &sq[0], k: &sq[1], v: &sq[2], heads: &sq[3] };
        let out = gpu.poisoned(&[b, n, c], "out");
        let mut rec = gpu.ctx().recorder("mha");
        multi_head_attention(&mut rec, heads, &t[0], &t[1], &t[2], &w, Some(&tm), &scratch, &out).unwrap();
        rec.finish().unwrap().run().unwrap();
        let mut want = Vec::new();
        for i in 0..b {
            let (qs, ks) = (&q[i * n * c..(i + 1) * n * c], &k[i * s * c..(i + 1) * s * c]);
            let vs = &v[i * s * c..(i + 1) * s * c];
            let ms = &mask[i * n * s..(i + 1) * n * s];
            want.extend(lasvk_tests::reference::attention::multi_head_attention(
                qs,
                ks,
                vs,
                c,
                heads,
                &iw,
                &ib,
                &ow,
                &ob,
                Some(ms),
            ));
        }
        assert_close_global(&format!("mha b={b} n={n} s={s} c={c} heads={heads}"), &gpu.read(&out), &want, 1e-5);
    }
    gpu.finish();
}

/// The f64 CPU mask equals the official masks too (the reference the GPU kernel can be
/// debugged against without Python).
#[test]
fn cpu_view_mask_matches_official_views() {
    for case in Fixture::load("view_mask").cases() {
        let p: [f64; 12] = case.tensor_f64("projection").try_into().unwrap();
        let (want, _) = case.tensor("mask");
        let got = lasvk_tests::reference::attention::view_mask(&p, case.usize("r"), case.f64("kernel"));
        let wrong = got.iter().zip(&want).filter(|(g, w)| u8::from(**g) as f32 != **w).count();
        assert_eq!(wrong, 0, "{}: {wrong} entries differ", case.id());
    }
}
