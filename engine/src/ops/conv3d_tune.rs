//! Tuned dense convolution: the kernel choice of `conv3d_fused` / `conv3d_upsample_folded` per
//! (geometry, channels, extents, batch, precision) from the context's tuning table
//! (`crate::tuning`). Candidates: the built-in choice (the reference: the variant the parity
//! tests check against PyTorch), the same without the upsample fold, and `conv3d_igemm` with
//! CPU- and GPU-shaped tilings, whatever the shape allows.

use crate::device::DeviceInfo;
use crate::error::Result;
use crate::memory::Tensor;
use crate::ops::conv3d::{conv3d_with, Conv3d, ConvInput, ConvKernel};
use crate::record::Recorder;
use crate::tuning::{Candidate, TuneMode};

/// Relative error (max |difference| / max |reference|) a candidate may have against the
/// reference: both accumulate the same f32 products in other orders.
const TOLERANCE: f64 = 1e-4;

/// Names of the variants of one convolution; the first is the built-in choice.
fn variants(info: &DeviceInfo, cout: usize, folded: bool) -> Vec<(String, ConvKernel, bool)> {
    let builtin = ConvKernel::for_shape(info, cout);
    let mut v = vec![("builtin".to_string(), builtin, folded)];
    if folded {
        v.push(("builtin-unfolded".to_string(), builtin, false));
    }
    if info.has_shuffle_kernels() {
        let sg = info.subgroup_size;
        let tm = (cout.next_power_of_two() as u32).min(16);
        for (wg, tm, tj) in [(8 * sg, tm, 2), (4 * sg, tm, 1), (4 * sg, tm.min(8), 4), (8 * sg, (2 * tm).min(32), 1)] {
            v.push((format!("igemm wg{wg} tm{tm} tj{tj}"), ConvKernel::IgemmOnly { wg, tm, tj }, false));
        }
    }
    v
}

/// Deterministic values in [-1, 1) for the tuning inputs.
fn pseudo_random(seed: u64, n: usize) -> Vec<f32> {
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 40) as f32 / (1u64 << 23) as f32 - 1.0
        })
        .collect()
}

/// `conv3d_fused` (or, with `folded`, `conv3d_upsample_folded`) with the kernel the tuning
/// table picks for this shape; in `TuneMode::Tune` a new shape is tuned here on random inputs
/// (the real weights), before it is recorded into `rec`.
#[allow(clippy::too_many_arguments)]
pub fn conv3d_tuned(
    rec: &mut Recorder,
    p: Conv3d,
    input: ConvInput<'_>,
    weight: &Tensor,
    folded: Option<&Tensor>,
    bias: Option<&Tensor>,
    residual: Option<&Tensor>,
    out: &Tensor,
) -> Result<()> {
    if let (Some(f), false) = (folded, input.upsample) {
        return Err(crate::error::invalid!("conv3d: folded weights `{}` need an upsampled input", f.label()));
    }
    let ctx = rec.context().clone();
    let info = ctx.info();
    let cout = weight.shape.first().copied().unwrap_or(1);
    let options = variants(info, cout, folded.is_some());
    let key = format!(
        "conv3d k{} s{} x{:?}{} w{:?}{}{}{}{} {}",
        p.kernel,
        p.stride,
        input.x.shape,
        input.x2.map_or(String::new(), |t| format!(" skip{:?}", t.shape)),
        weight.shape,
        if input.upsample { " up2" } else { "" },
        if folded.is_some() { " folded" } else { "" },
        if bias.is_some() { " bias" } else { "" },
        if residual.is_some() { " res" } else { "" },
        if weight.view.f16 { "f16" } else { "f32" },
    );
    let tuning = ctx.tuning();
    let names: Vec<&str> = options.iter().map(|(n, _, _)| n.as_str()).collect();
    let chosen = match tuning.cached(&key, &names) {
        Some(v) => v,
        None if tuning.mode() == TuneMode::Tune => {
            // Random activations of the real shapes; the real weights.
            let upload = |t: &Tensor, seed: u64| ctx.upload(&pseudo_random(seed, t.len()), &t.shape, "tuning input");
            let x = upload(input.x, 1)?;
            let x2 = input.x2.map(|t| upload(t, 2)).transpose()?;
            let res = residual.map(|t| upload(t, 3)).transpose()?;
            let scratch = ctx.tensor(&out.shape, out.dtype, "tuning output")?;
            let candidates: Vec<Candidate<'_>> = options
                .iter()
                .map(|(name, kernel, fold)| {
                    let (x, x2, res, scratch) = (&x, x2.as_ref(), res.as_ref(), &scratch);
                    let (kernel, fold) = (*kernel, *fold);
                    Candidate {
                        name: name.clone(),
                        record: Box::new(move |r: &mut Recorder| {
                            let input = ConvInput { x, x2, upsample: input.upsample };
                            conv3d_with(r, p, input, weight, folded.filter(|_| fold), bias, res, scratch, kernel)
                        }),
                    }
                })
                .collect();
            tuning.tune(&ctx, &key, &candidates, &scratch, TOLERANCE)?
        }
        None => names[0].to_string(),
    };
    let (_, kernel, fold) = options.iter().find(|(n, _, _)| *n == chosen).unwrap_or(&options[0]);
    conv3d_with(rec, p, input, weight, folded.filter(|_| *fold), bias, residual, out, *kernel)
}
