//! Plain-Rust CPU references for every kernel, used by the tests and benchmarks (never by the
//! product). They favour clarity and accumulate in f64.
pub mod attention;
pub mod raster;
pub mod rng;
pub mod sparse;

/// C = A * B (+ bias), row-major, f64 accumulation.
pub fn gemm(a: &[f32], b: &[f32], bias: Option<&[f32]>, m: usize, n: usize, k: usize) -> Vec<f32> {
    assert_eq!(a.len(), m * k);
    assert_eq!(b.len(), k * n);
    let mut acc = vec![0f64; m * n];
    for i in 0..m {
        let row = &mut acc[i * n..(i + 1) * n];
        for p in 0..k {
            let av = f64::from(a[i * k + p]);
            for (r, &bv) in row.iter_mut().zip(&b[p * n..(p + 1) * n]) {
                *r += av * f64::from(bv);
            }
        }
        if let Some(bias) = bias {
            for (r, &bv) in row.iter_mut().zip(bias) {
                *r += f64::from(bv);
            }
        }
    }
    acc.into_iter().map(|v| v as f32).collect()
}

pub fn add(x: &[f32], y: &[f32]) -> Vec<f32> {
    x.iter().zip(y).map(|(a, b)| a + b).collect()
}

pub fn mul(x: &[f32], y: &[f32]) -> Vec<f32> {
    x.iter().zip(y).map(|(a, b)| a * b).collect()
}

/// SiLU in f64: x * sigmoid(x).
pub fn silu(x: &[f32]) -> Vec<f32> {
    x.iter()
        .map(|&v| {
            let v = f64::from(v);
            (v / (1.0 + (-v).exp())) as f32
        })
        .collect()
}

/// GroupNorm over (B, C, S) with per-channel affine, optional SiLU; f64 statistics.
#[allow(clippy::too_many_arguments)]
pub fn group_norm(
    x: &[f32],
    b: usize,
    c: usize,
    s: usize,
    groups: usize,
    eps: f64,
    gamma: &[f32],
    beta: &[f32],
    silu: bool,
) -> Vec<f32> {
    assert_eq!(x.len(), b * c * s);
    let cg = c / groups;
    let mut out = vec![0f32; x.len()];
    for seg in 0..b * groups {
        let range = seg * cg * s..(seg + 1) * cg * s;
        let vals = &x[range.clone()];
        let n = vals.len() as f64;
        let mean = vals.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
        let var = vals.iter().map(|&v| (f64::from(v) - mean).powi(2)).sum::<f64>() / n;
        let rstd = 1.0 / (var + eps).sqrt();
        let c0 = (seg % groups) * cg;
        for (i, o) in out[range].iter_mut().enumerate() {
            let ch = c0 + i / s;
            let mut v = (f64::from(vals[i]) - mean) * rstd * f64::from(gamma[ch]) + f64::from(beta[ch]);
            if silu {
                v /= 1.0 + (-v).exp();
            }
            *o = v as f32;
        }
    }
    out
}

/// 3D convolution, PyTorch semantics: x (B, Cin, D, H, W), w (Cout, Cin, k, k, k), zero
/// padding; f64 accumulation. `dims` = (B, Cin, Cout, D, H, W), `geom` = (k, stride, pad).
pub fn conv3d(x: &[f32], w: &[f32], bias: Option<&[f32]>, dims: [usize; 6], geom: [usize; 3]) -> Vec<f32> {
    let [b, cin, cout, d, h, wd] = dims;
    let [k, stride, pad] = geom;
    let out = |n: usize| (n + 2 * pad - k) / stride + 1;
    let (od, oh, ow) = (out(d), out(h), out(wd));
    let mut y = vec![0f32; b * cout * od * oh * ow];
    for bi in 0..b {
        for co in 0..cout {
            for z in 0..od {
                for yy in 0..oh {
                    for xx in 0..ow {
                        let mut acc = bias.map_or(0.0, |bs| f64::from(bs[co]));
                        for ci in 0..cin {
                            for kd in 0..k {
                                for kh in 0..k {
                                    for kw in 0..k {
                                        let (id, ih, iw) = (z * stride + kd, yy * stride + kh, xx * stride + kw);
                                        if id < pad
                                            || ih < pad
                                            || iw < pad
                                            || id - pad >= d
                                            || ih - pad >= h
                                            || iw - pad >= wd
                                        {
                                            continue;
                                        }
                                        let xv = x[(((bi * cin + ci) * d + id - pad) * h + ih - pad) * wd + iw - pad];
                                        let wv = w[(((co * cin + ci) * k + kd) * k + kh) * k + kw];
                                        acc += f64::from(xv) * f64::from(wv);
                                    }
                                }
                            }
                        }
                        y[(((bi * cout + co) * od + z) * oh + yy) * ow + xx] = acc as f32;
                    }
                }
            }
        }
    }
    y
}

/// nn.Linear (+ SiLU on input / output), weight (OUT, IN).
pub fn linear(
    x: &[f32],
    w: &[f32],
    bias: Option<&[f32]>,
    m: usize,
    fin: usize,
    silu_in: bool,
    silu_out: bool,
) -> Vec<f32> {
    let fout = w.len() / fin;
    let act = |v: f64| v / (1.0 + (-v).exp());
    let mut y = Vec::with_capacity(m * fout);
    for r in 0..m {
        for o in 0..fout {
            let mut acc = bias.map_or(0.0, |b| f64::from(b[o]));
            for i in 0..fin {
                let v = f64::from(x[r * fin + i]);
                acc += if silu_in { act(v) } else { v } * f64::from(w[o * fin + i]);
            }
            y.push(if silu_out { act(acc) } else { acc } as f32);
        }
    }
    y
}

/// LearnedSinusoidalPosEmb: [s, sin(2 pi s w), cos(2 pi s w)] per sample; the argument is
/// rounded to f32 in PyTorch's order, then sin / cos are exact.
pub fn time_embedding(log_snr: &[f32], weights: &[f32]) -> Vec<f32> {
    let mut out = Vec::new();
    for &s in log_snr {
        let args: Vec<f64> = weights.iter().map(|&w| f64::from(s * w * 2.0 * std::f32::consts::PI)).collect();
        out.push(s);
        out.extend(args.iter().map(|a| a.sin() as f32));
        out.extend(args.iter().map(|a| a.cos() as f32));
    }
    out
}

/// The cross-attention position encoding (LEN, C), f32 rounding of PyTorch's intermediates.
pub fn position_encoding(len: usize, c: usize) -> Vec<f32> {
    let step = (-(10000f64.ln()) / c as f64) as f32;
    let mut out = vec![0.0; len * c];
    for n in 0..len {
        for i in (0..c).step_by(2) {
            let d = f64::from(i as f32 * step).exp() as f32;
            let arg = f64::from(n as f32 * d);
            out[n * c + i] = arg.sin() as f32;
            if i + 1 < c {
                out[n * c + i + 1] = arg.cos() as f32;
            }
        }
    }
    out
}

/// LayerNorm over the last axis of (rows, c) in f64: biased variance, affine.
pub fn layer_norm(x: &[f32], c: usize, eps: f32, gamma: &[f32], beta: &[f32]) -> Vec<f32> {
    let mut out = vec![0f32; x.len()];
    for (row, o) in x.chunks_exact(c).zip(out.chunks_exact_mut(c)) {
        let mean = row.iter().map(|&v| f64::from(v)).sum::<f64>() / c as f64;
        let var = row.iter().map(|&v| (f64::from(v) - mean).powi(2)).sum::<f64>() / c as f64;
        let rstd = 1.0 / (var + f64::from(eps)).sqrt();
        for i in 0..c {
            o[i] = ((f64::from(row[i]) - mean) * rstd * f64::from(gamma[i]) + f64::from(beta[i])) as f32;
        }
    }
    out
}

/// erfc in f64 to about 1e-15 relative for every z: the Maclaurin series of erf for |z| < 2
/// (its cancellation costs at most e^4 ulp), the continued fraction
/// erfc z = e^(-z^2) / sqrt(pi) / (z + (1/2) / (z + 1 / (z + (3/2) / (z + ...)))) beyond, which
/// keeps the far tail's relative precision (1 - erf would lose it all).
pub fn erfc(z: f64) -> f64 {
    if z < -2.0 {
        return 2.0 - erfc(-z);
    }
    if z < 2.0 {
        let (mut term, mut sum) = (z, z);
        for n in 1..200 {
            term *= -z * z / n as f64;
            let add = term / (2 * n + 1) as f64;
            sum += add;
            if add.abs() < 1e-17 * sum.abs().max(1e-300) {
                break;
            }
        }
        return 1.0 - sum * 2.0 / std::f64::consts::PI.sqrt();
    }
    let mut fraction = z;
    for k in (1..=200).rev() {
        fraction = z + f64::from(k) / 2.0 / fraction;
    }
    (-z * z).exp() / std::f64::consts::PI.sqrt() / fraction
}

/// GELU with the exact erf: x * (1 + erf(x / sqrt 2)) / 2, written x erfc(-x / sqrt 2) / 2 so
/// the negative tail is exact too.
pub fn gelu(x: &[f32]) -> Vec<f32> {
    x.iter().map(|&v| (0.5 * f64::from(v) * erfc(-f64::from(v) / std::f64::consts::SQRT_2)) as f32).collect()
}

#[cfg(test)]
mod tests {
    /// Values from CPython's math.erfc (libm), both sides of the series/fraction switch.
    #[test]
    fn erfc_matches_libm_in_both_branches_and_the_tail() {
        let known = [
            (-3.0, 1.9999779095030015),
            (-0.5, 1.5204998778130465),
            (0.0, 1.0),
            (0.3, 0.6713732405408726),
            (1.9, 0.0072095707647425325),
            (2.0, 0.004677734981047265),
            (2.1, 0.002979466656332984),
            (4.2, 2.8554941795921843e-09),
            (6.5, 3.8421483271206475e-20),
        ];
        for (z, want) in known {
            let got = super::erfc(z);
            assert!((got - want).abs() <= 1e-13 * want, "erfc({z}) = {got}, libm {want}");
        }
    }
}
