//! f64 references of the attention ops and the view mask, for debugging without Python.

/// nn.MultiheadAttention (eval) for one sample: q (N, C), k / v (S, C), in_proj (3C, C) + bias,
/// out_proj (C, C) + bias, mask (N, S) true = blocked; returns (N, C).
#[allow(clippy::too_many_arguments)]
pub fn multi_head_attention(
    q: &[f32],
    k: &[f32],
    v: &[f32],
    c: usize,
    heads: usize,
    in_w: &[f32],
    in_b: &[f32],
    out_w: &[f32],
    out_b: &[f32],
    mask: Option<&[bool]>,
) -> Vec<f32> {
    let project = |x: &[f32], part: usize| -> Vec<f64> {
        let rows = x.len() / c;
        let mut y = vec![0.0; rows * c];
        for r in 0..rows {
            for o in 0..c {
                let w = &in_w[(part * c + o) * c..(part * c + o + 1) * c];
                y[r * c + o] = f64::from(in_b[part * c + o])
                    + (0..c).map(|i| f64::from(x[r * c + i]) * f64::from(w[i])).sum::<f64>();
            }
        }
        y
    };
    let (qp, kp, vp) = (project(q, 0), project(k, 1), project(v, 2));
    let (n, s, d) = (q.len() / c, k.len() / c, c / heads);
    let mut heads_out = vec![0.0; n * c];
    for h in 0..heads {
        for i in 0..n {
            let scores: Vec<f64> = (0..s)
                .map(|j| {
                    if mask.is_some_and(|m| m[i * s + j]) {
                        f64::NEG_INFINITY
                    } else {
                        (0..d).map(|e| qp[i * c + h * d + e] * kp[j * c + h * d + e]).sum::<f64>() / (d as f64).sqrt()
                    }
                })
                .collect();
            let m = scores.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let p: Vec<f64> = scores.iter().map(|x| (x - m).exp()).collect();
            let z: f64 = p.iter().sum();
            for e in 0..d {
                heads_out[i * c + h * d + e] = (0..s).map(|j| p[j] * vp[j * c + h * d + e]).sum::<f64>() / z;
            }
        }
    }
    let mut out = Vec::with_capacity(n * c);
    for i in 0..n {
        for o in 0..c {
            let acc: f64 = (0..c).map(|e| heads_out[i * c + e] * f64::from(out_w[o * c + e])).sum();
            out.push((acc + f64::from(out_b[o])) as f32);
        }
    }
    out
}

/// The official view mask (docs/spec-notes.md section 13) of an R^3 grid for one 3x4 projection,
/// projected in f64: (R^3, 256), true = blocked.
pub fn view_mask(p: &[f64; 12], r: usize, kernel_size: f64) -> Vec<bool> {
    let mut mask = Vec::with_capacity(r * r * r * 256);
    let centre = |i: usize| (2 * i + 1) as f64 / r as f64 - 1.0;
    for n in 0..r * r * r {
        let xyz = [centre(n / (r * r)), centre((n / r) % r), centre(n % r), 1.0];
        let row = |k: usize| (0..4).map(|j| p[4 * k + j] * xyz[j]).sum::<f64>();
        let h = [row(0), row(1), row(2)];
        let (u, v) =
            ((h[0] / h[2]).round_ties_even().clamp(0.0, 223.0), (h[1] / h[2]).round_ties_even().clamp(0.0, 223.0));
        let prow = ((2.0 * v + 1.0) / 224.0 * 8.0 - 0.5) as f32;
        let pcol = ((2.0 * (223.0 - u) + 1.0) / 224.0 * 8.0 - 0.5) as f32;
        for patch in 0..256 {
            let (a, b) = ((patch / 16) as f32, (patch % 16) as f32);
            let dist = ((prow - a).powi(2) + (pcol - b).powi(2)).sqrt();
            mask.push(dist > (kernel_size - 1e-6) as f32);
        }
    }
    mask
}
