//! Tuned dense convolution: the kernel choice of `conv3d_fused` / `conv3d_upsample_folded` per
//! (geometry, channels, extents, batch, precision) from the context's tuning table
//! (`crate::tuning`). Candidates: the built-in choice (the reference: the variant the parity
//! tests check against PyTorch), the same without the upsample fold, `conv3d_igemm` with
//! CPU- and GPU-shaped tilings, whatever the shape allows, and for stride-1 k3 convs given their
//! transformed weights the fused Winograd kernel (`conv3d_winograd`) with channel tiles 4 to 32
//! and the three-stage one (`conv3d_winograd_gemm`), and with f16 weights on devices with
//! cooperative matrices (`DeviceInfo::cooperative_matrix`) the three-stage one with its products
//! on them (`conv3d_winograd_coop`, checked at its own f16 tolerance). Given transformed weights, the built-in
//! choice of a shape in `WINOGRAD_BUILTIN` is the three-stage Winograd conv; the direct kernel
//! stays the tuner's reference.

use crate::device::DeviceInfo;
use crate::error::Result;
use crate::memory::Tensor;
use crate::ops::conv3d::{conv3d_with, Conv3d, ConvInput, ConvKernel};
use crate::ops::conv3d_winograd::{conv3d_winograd, WinogradTile, WinogradTiling};
use crate::ops::conv3d_winograd_gemm::{conv3d_winograd_coop, conv3d_winograd_gemm, GemmTiling, COOP_TOLERANCE};
use crate::record::Recorder;
use crate::tuning::{Candidate, TuneMode};

/// Relative error (max |difference| / max |reference|) a candidate may have against the
/// reference: both accumulate the same f32 products in other orders.
const TOLERANCE: f64 = 1e-4;

/// One variant of a convolution.
#[derive(Clone, Copy, Debug)]
enum Choice {
    /// `conv3d_with` with this kernel, with the upsample fold or not.
    Direct(ConvKernel, bool),
    /// `conv3d_winograd` with this tiling.
    Winograd(WinogradTiling),
    /// `conv3d_winograd_gemm` with this tiling.
    WinogradGemm(GemmTiling),
    /// `conv3d_winograd_coop` (cooperative matrices, f16 operands) with this slab size.
    WinogradCoop(usize),
}

/// (C_in, C_out, cubic extent, tile) of the stride-1 k3 convs whose built-in choice on CPU
/// drivers is the three-stage Winograd conv (channel tile 16), where it measured faster than the
/// direct kernel in an alternating A/B (docs/PERFORMANCE.md). C_in counts the skip.
const WINOGRAD_BUILTIN: &[(usize, usize, usize, WinogradTile)] = &[
    // F(4) from 64^3 down to 16^3: 0.4-0.65x the direct kernel's time there.
    (32, 32, 64, WinogradTile::F4),
    (32, 32, 32, WinogradTile::F4),
    (32, 64, 32, WinogradTile::F4),
    (64, 64, 32, WinogradTile::F4),
    (128, 32, 32, WinogradTile::F4),
    (64, 128, 16, WinogradTile::F4),
    (128, 128, 16, WinogradTile::F4),
    (256, 64, 16, WinogradTile::F4),
    (64, 64, 16, WinogradTile::F4),
    // F(2) at 8^3, where a volume is 8 F(4) tiles (too few for the products' lanes) and F(2)
    // is 0.6-0.8x the direct kernel.
    (128, 128, 8, WinogradTile::F2),
    (128, 256, 8, WinogradTile::F2),
    (256, 256, 8, WinogradTile::F2),
    (512, 128, 8, WinogradTile::F2),
    (512, 256, 8, WinogradTile::F2),
];

/// Whether `WINOGRAD_BUILTIN` is consulted (on unless `set_winograd_builtin(false)`).
static WINOGRAD_BUILTIN_ON: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(true);

/// Turns the built-in Winograd choices off (or back on) for models loaded and convs recorded
/// afterwards in this process: for same-run A/B benchmarks against the direct kernels.
pub fn set_winograd_builtin(on: bool) {
    WINOGRAD_BUILTIN_ON.store(on, std::sync::atomic::Ordering::SeqCst);
}

/// The Winograd tile the built-in table picks (for the three-stage conv) for a conv C_in -> C_out
/// on a cubic `extent`^3 grid on this device, if any: where a model should store Winograd
/// weights without tuning.
pub fn winograd_builtin_tile(info: &DeviceInfo, cin: usize, cout: usize, extent: usize) -> Option<WinogradTile> {
    let on = WINOGRAD_BUILTIN_ON.load(std::sync::atomic::Ordering::SeqCst)
        && info.kind == crate::device::DeviceKind::Cpu
        && info.has_shuffle_kernels();
    WINOGRAD_BUILTIN.iter().find(|&&(ci, co, e, _)| on && (ci, co, e) == (cin, cout, extent)).map(|&(.., tile)| tile)
}

/// The built-in Winograd tiling for this conv, if the table has its shape and `tile` is its tile.
fn winograd_builtin(
    info: &DeviceInfo,
    cin: usize,
    cout: usize,
    dhw: &[usize],
    tile: WinogradTile,
) -> Option<GemmTiling> {
    let cubic = dhw.len() == 3 && dhw.iter().all(|&e| e == dhw[0]);
    (cubic && winograd_builtin_tile(info, cin, cout, dhw[0]) == Some(tile))
        .then(|| GemmTiling::for_shape(info.subgroup_size, cout))
}

/// Name of the three-stage Winograd variant with channel tile `tm`.
fn gemm_name(tile: WinogradTile, tm: u32) -> String {
    match tile {
        WinogradTile::F2 => format!("winograd-gemm tm{tm}"),
        WinogradTile::F4 => format!("winograd-gemm f4 tm{tm}"),
    }
}

/// Name of the cooperative-matrix variant.
const COOP_NAME: &str = "winograd-coop f16";

/// Names of the variants of one convolution; the first is the built-in choice. `f16`: the
/// weights are stored as f16 (`--precision f16`), which makes the cooperative-matrix variant a
/// candidate on devices that have them.
fn variants(
    info: &DeviceInfo,
    cout: usize,
    folded: bool,
    winograd: Option<WinogradTile>,
    f16: bool,
) -> Vec<(String, Choice)> {
    let builtin = ConvKernel::for_shape(info, cout);
    let mut v = vec![("builtin".to_string(), Choice::Direct(builtin, folded))];
    if folded {
        v.push(("builtin-unfolded".to_string(), Choice::Direct(builtin, false)));
    }
    if info.has_shuffle_kernels() {
        let sg = info.subgroup_size;
        let tm = (cout.next_power_of_two() as u32).min(16);
        for (wg, tm, tj) in [(8 * sg, tm, 2), (4 * sg, tm, 1), (4 * sg, tm.min(8), 4), (8 * sg, (2 * tm).min(32), 1)] {
            v.push((
                format!("igemm wg{wg} tm{tm} tj{tj}"),
                Choice::Direct(ConvKernel::IgemmOnly { wg, tm, tj }, false),
            ));
        }
        if winograd == Some(WinogradTile::F2) {
            // Channel tiles past C_out only repeat work; CPU drivers (where a candidate costs
            // seconds) time only the two tilings that came near the direct kernel there.
            let tiles: &[u32] = if info.kind == crate::device::DeviceKind::Cpu { &[16, 32] } else { &[4, 8, 16, 32] };
            let mut tms: Vec<u32> = tiles.iter().map(|&t: &u32| t.min(cout.next_power_of_two() as u32)).collect();
            tms.dedup();
            for &tm in &tms {
                v.push((format!("winograd wg{} tm{tm}", 8 * sg), Choice::Winograd(WinogradTiling { wg: 8 * sg, tm })));
            }
        }
        if let Some(tile) = winograd {
            let base = GemmTiling::for_shape(sg, cout);
            // The built-in channel tile and the other of 16 / 32 (or twice a narrow layer's).
            let other = if base.tm > 16 { 16 } else { (2 * base.tm).min(32) };
            let mut gemm_tms = vec![base.tm, other];
            gemm_tms.dedup();
            for tm in gemm_tms {
                v.push((gemm_name(tile, tm), Choice::WinogradGemm(GemmTiling { tm, ..base })));
            }
        }
    }
    // F(2) weights only: F(4)'s transforms would amplify the f16 rounding about 30x.
    if winograd == Some(WinogradTile::F2) && f16 && info.cooperative_matrix {
        v.push((COOP_NAME.to_string(), Choice::WinogradCoop(crate::ops::conv3d_winograd_gemm::SLAB_BYTES)));
    }
    v
}

/// Names of the variants the tuner weighs for a convolution with `cout` output channels on
/// `info`: with the upsample fold (`folded`), Winograd weights (`winograd`) and f16 weights
/// (`f16`) or not. The first is the built-in choice.
pub fn candidate_names(info: &DeviceInfo, cout: usize, folded: bool, winograd: bool, f16: bool) -> Vec<String> {
    let tile = winograd.then_some(WinogradTile::F2);
    variants(info, cout, folded, tile, f16).into_iter().map(|(n, _)| n).collect()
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

/// `conv3d_fused` (or, with `derived` folded weights, `conv3d_upsample_folded`) with the kernel
/// the tuning table picks for this shape; in `TuneMode::Tune` a new shape is tuned here on random
/// inputs (the real weights), before it is recorded into `rec`. `derived`: for an upsampled input
/// the folded weights (`conv3d::fold_upsample_weights`); for a stride-1 k3 conv, optionally the
/// Winograd-transformed weights (`conv3d_winograd::transform_weights`), which make the Winograd
/// kernel a candidate.
#[allow(clippy::too_many_arguments)]
pub fn conv3d_tuned(
    rec: &mut Recorder,
    p: Conv3d,
    input: ConvInput<'_>,
    weight: &Tensor,
    derived: Option<&Tensor>,
    bias: Option<&Tensor>,
    residual: Option<&Tensor>,
    out: &Tensor,
) -> Result<()> {
    let (folded, transformed) = match derived {
        Some(t) if input.upsample => (Some(t), None),
        Some(t) if p == Conv3d::K3 && t.shape.len() == 4 => (None, Some(t)),
        Some(t) => {
            return Err(crate::error::invalid!(
                "conv3d: derived weights `{}` {:?} are neither folded ones for an upsampled input nor \
                 Winograd ones for a stride-1 k3 conv",
                t.label(),
                t.shape
            ))
        }
        None => (None, None),
    };
    let ctx = rec.context().clone();
    let info = ctx.info();
    let cout = weight.shape.first().copied().unwrap_or(1);
    let tile = transformed.and_then(|t| WinogradTile::of_transformed(&t.shape));
    let options = variants(info, cout, folded.is_some(), tile, weight.view.f16);
    // The key does not say whether Winograd weights exist: a cached Winograd choice without
    // them falls back to the built-in one (`cached` only returns names on offer).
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
    let record = move |r: &mut Recorder, choice: Choice, input: ConvInput<'_>, res: Option<&Tensor>, out: &Tensor| {
        match choice {
            Choice::Direct(kernel, fold) => {
                conv3d_with(r, p, input, weight, folded.filter(|_| fold), bias, res, out, kernel)
            }
            Choice::Winograd(tiling) => match transformed {
                Some(u) => conv3d_winograd(r, input, u, bias, res, out, tiling),
                None => Err(crate::error::invalid!("conv3d: Winograd chosen without transformed weights")),
            },
            Choice::WinogradGemm(tiling) => match transformed {
                Some(u) => conv3d_winograd_gemm(r, input, u, bias, res, out, tiling),
                None => Err(crate::error::invalid!("conv3d: Winograd chosen without transformed weights")),
            },
            Choice::WinogradCoop(slab_bytes) => match transformed {
                Some(u) => conv3d_winograd_coop(r, input, u, bias, res, out, slab_bytes),
                None => Err(crate::error::invalid!("conv3d: Winograd chosen without transformed weights")),
            },
        }
    };
    let tuning = ctx.tuning();
    let names: Vec<&str> = options.iter().map(|(n, _)| n.as_str()).collect();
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
                .map(|(name, choice)| {
                    let (x, x2, res, scratch) = (&x, x2.as_ref(), res.as_ref(), &scratch);
                    let choice = *choice;
                    Candidate {
                        name: name.clone(),
                        record: Box::new(move |r: &mut Recorder| {
                            record(r, choice, ConvInput { x, x2, upsample: input.upsample }, res, scratch)
                        }),
                        tolerance: matches!(choice, Choice::WinogradCoop(_)).then_some(COOP_TOLERANCE),
                    }
                })
                .collect();
            tuning.tune(&ctx, &key, &candidates, &scratch, TOLERANCE)?
        }
        // Not tuned: the built-in table (the direct kernel, or where it measured slower, the
        // three-stage Winograd conv given its weights).
        None => {
            let cin = weight.shape.get(1).copied().unwrap_or(0);
            let builtin =
                tile.and_then(|tile| Some((tile, winograd_builtin(info, cin, cout, &input.x.shape[2..], tile)?)));
            match builtin {
                Some((tile, t)) if names.contains(&gemm_name(tile, t.tm).as_str()) => gemm_name(tile, t.tm),
                _ => names[0].to_string(),
            }
        }
    };
    let (_, choice) = options.iter().find(|(n, _)| *n == chosen).unwrap_or(&options[0]);
    record(rec, *choice, input, residual, out)
}
