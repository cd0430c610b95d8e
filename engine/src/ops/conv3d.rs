//! Dense 3D convolution with PyTorch semantics: kernel 1 or 3, stride 1 or 2, zero padding,
//! optional bias, any channel counts, batch >= 1, with the U-Net's neighbours fused in: the
//! skip concat (a second input), the nearest-2x upsample of the input and a residual add.
//! Three kernels: `conv3d_row4` (rows of whole vec4s, variants for stride 1, the fused
//! upsample, stride 2 and 1x1; wherever shuffles exist and the shape allows it), `conv3d_igemm`
//! (implicit GEMM with subgroup shuffles, any shape) and `conv3d_direct` (any device).

use crate::device::{DeviceInfo, DeviceKind};
use crate::error::{invalid, Result};
use crate::kernels::{slots, KernelId};
use crate::memory::Tensor;
use crate::ops::{div_up, spec_u32};
use crate::record::{Dispatch, Pod, Recorder};

/// Push constants of conv3d_igemm and conv3d_row4 (`Shape` in conv3d_io.glsl).
#[repr(C)]
#[derive(Clone, Copy)]
struct ConvShape {
    cin: u32,
    cin1: u32,
    cout: u32,
    /// d, h, w (logical input, after the upsample), od, oh, ow.
    extents: [u32; 6],
    /// Bit 0: add the bias; bit 1: add the residual.
    epilogue: u32,
}

// SAFETY: repr(C), u32 fields only: no padding, no pointers.
unsafe impl Pod for ConvShape {}

/// Geometry of one convolution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Conv3d {
    pub kernel: usize,
    pub stride: usize,
    pub pad: usize,
}

impl Conv3d {
    /// Kernel 3, stride 1, pad 1: the U-Net's default conv.
    pub const K3: Conv3d = Conv3d { kernel: 3, stride: 1, pad: 1 };
    /// Kernel 3, stride 2, pad 1: the downsample.
    pub const K3S2: Conv3d = Conv3d { kernel: 3, stride: 2, pad: 1 };
    /// Kernel 1: res_conv, qkv and proj_out.
    pub const K1: Conv3d = Conv3d { kernel: 1, stride: 1, pad: 0 };

    /// Output extent along one axis.
    pub fn out_size(&self, n: usize) -> usize {
        (n + 2 * self.pad - self.kernel) / self.stride + 1
    }
}

/// What the convolution reads: `x`, optionally concatenated with `x2` along channels, optionally
/// upsampled 2x (nearest) on the fly.
#[derive(Clone, Copy, Debug)]
pub struct ConvInput<'a> {
    pub x: &'a Tensor,
    pub x2: Option<&'a Tensor>,
    pub upsample: bool,
}

impl<'a> ConvInput<'a> {
    pub fn plain(x: &'a Tensor) -> Self {
        ConvInput { x, x2: None, upsample: false }
    }
}

/// Kernel and tiling of a convolution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConvKernel {
    /// One voxel x 4 output channels per invocation; no subgroup operations.
    Direct,
    /// Implicit GEMM: a subgroup owns `tm` output channels x (subgroup size * `tj`) voxels; the
    /// `conv3d_row4` variants instead where the shape allows them.
    Igemm { wg: u32, tm: u32, tj: u32 },
    /// `conv3d_igemm` with this tiling whatever the shape (a tuning candidate).
    IgemmOnly { wg: u32, tm: u32, tj: u32 },
}

impl ConvKernel {
    /// The kernel for a convolution with `cout` output channels on this device.
    pub fn for_shape(info: &DeviceInfo, cout: usize) -> Self {
        if !info.has_shuffle_kernels() {
            return ConvKernel::Direct;
        }
        // Narrow layers (the C_out = 1 output conv) get a channel tile that wastes no lanes.
        let tm = (cout.next_power_of_two() as u32).min(16);
        match info.kind {
            DeviceKind::Cpu => ConvKernel::Igemm { wg: 8 * info.subgroup_size, tm, tj: 2 },
            _ => ConvKernel::Igemm { wg: 4 * info.subgroup_size, tm, tj: 1 },
        }
    }
}

/// out = conv3d(x, weight) + bias; shapes: x (B, Cin, D, H, W), weight (Cout, Cin, k, k, k).
pub fn conv3d(
    rec: &mut Recorder,
    p: Conv3d,
    x: &Tensor,
    weight: &Tensor,
    bias: Option<&Tensor>,
    out: &Tensor,
) -> Result<()> {
    let kernel = ConvKernel::for_shape(rec.context().info(), weight.shape.first().copied().unwrap_or(1));
    conv3d_fused(rec, p, ConvInput::plain(x), weight, bias, None, out, kernel)
}

/// Shape of k3 weights with their (kd, kh) rows padded to 4 taps.
pub fn padded_shape(cout: usize, cin: usize) -> [usize; 5] {
    [cout, cin, 3, 3, 4]
}

/// k3 weights (C_out, C_in, 3, 3, 3) with each (kd, kh) row padded to 4 taps (kw = 3 zero):
/// `conv3d_row4` then loads a row's three taps as one vec4 gather instead of three scalar ones.
/// Every conv kernel reads either layout.
pub fn pad_weight_rows(w: &[f32], cout: usize, cin: usize) -> Result<Vec<f32>> {
    if w.len() != cout * cin * 27 {
        return Err(invalid!("pad_weight_rows: {} values for ({cout}, {cin}, 3, 3, 3)", w.len()));
    }
    Ok(w.chunks_exact(3).flat_map(|row| [row[0], row[1], row[2], 0.0]).collect())
}

/// Shape of the folded weights of a k3 conv of C_in -> C_out after a nearest-2x upsample: 4
/// (z, y) output phases, then for each (C_out, C_in) 2 x 2 stored rows x (2 x-phases x 2 taps).
pub fn folded_shape(cout: usize, cin: usize) -> [usize; 6] {
    [4, cout, cin, 2, 2, 4]
}

/// Folds a nearest-2x upsample into the following 3x3x3 conv (weights (C_out, C_in, 3, 3, 3)).
/// Along each axis an output of parity p reads the stored voxels o/2 - 1 + p + a, a in {0, 1},
/// with taps kd summed as p = 0: a = 0 {0}, a = 1 {1, 2}; p = 1: a = 0 {0, 1}, a = 1 {2}: exact
/// algebra (sums in f64), 8 taps per output instead of 27. Layout as `folded_shape`.
pub fn fold_upsample_weights(w: &[f32], cout: usize, cin: usize) -> Result<Vec<f32>> {
    if w.len() != cout * cin * 27 {
        return Err(invalid!("fold_upsample_weights: {} values for ({cout}, {cin}, 3, 3, 3)", w.len()));
    }
    const TAPS: [[&[usize]; 2]; 2] = [[&[0], &[1, 2]], [&[0, 1], &[2]]];
    let mut out = Vec::with_capacity(64 * cout * cin);
    for q in 0..4 {
        let (pz, py) = (q >> 1, q & 1);
        for co in 0..cout {
            for ci in 0..cin {
                let wk = &w[(co * cin + ci) * 27..][..27];
                for zs in TAPS[pz] {
                    for ys in TAPS[py] {
                        for (px, ax) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                            let mut sum = 0.0f64;
                            for &kd in zs {
                                for &kh in ys {
                                    for &kw in TAPS[px][ax] {
                                        sum += f64::from(wk[(kd * 3 + kh) * 3 + kw]);
                                    }
                                }
                            }
                            out.push(sum as f32);
                        }
                    }
                }
            }
        }
    }
    Ok(out)
}

/// out = conv3d(upsample?(concat(x, x2)), weight) + bias + residual.
#[allow(clippy::too_many_arguments)]
pub fn conv3d_fused(
    rec: &mut Recorder,
    p: Conv3d,
    input: ConvInput<'_>,
    weight: &Tensor,
    bias: Option<&Tensor>,
    residual: Option<&Tensor>,
    out: &Tensor,
    kernel: ConvKernel,
) -> Result<()> {
    conv3d_with(rec, p, input, weight, None, bias, residual, out, kernel)
}

/// `conv3d_fused` of a nearest-2x upsampled input with the conv's folded weights too
/// (`fold_upsample_weights`): the folded `conv3d_row4` variant where the shape allows it, else
/// the unfolded conv with `weight`.
#[allow(clippy::too_many_arguments)]
pub fn conv3d_upsample_folded(
    rec: &mut Recorder,
    input: ConvInput<'_>,
    weight: &Tensor,
    folded: &Tensor,
    bias: Option<&Tensor>,
    residual: Option<&Tensor>,
    out: &Tensor,
    kernel: ConvKernel,
) -> Result<()> {
    if !input.upsample {
        return Err(invalid!("conv3d: folded weights `{}` need an upsampled input", folded.label()));
    }
    conv3d_with(rec, Conv3d::K3, input, weight, Some(folded), bias, residual, out, kernel)
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn conv3d_with(
    rec: &mut Recorder,
    p: Conv3d,
    input: ConvInput<'_>,
    weight: &Tensor,
    folded: Option<&Tensor>,
    bias: Option<&Tensor>,
    residual: Option<&Tensor>,
    out: &Tensor,
    kernel: ConvKernel,
) -> Result<()> {
    let x = input.x;
    let [b, cin1, xd, xh, xw] = x.shape[..] else {
        return Err(invalid!("conv3d: `{}` must be (B, C, D, H, W), found {:?}", x.label(), x.shape));
    };
    let cin2 = match input.x2 {
        None => 0,
        Some(x2) => match x2.shape[..] {
            [b2, c2, d2, h2, w2] if b2 == b && [d2, h2, w2] == [xd, xh, xw] => c2,
            _ => {
                return Err(invalid!(
                    "conv3d: skip `{}` {:?} does not match `{}` {:?} outside the channel axis",
                    x2.label(),
                    x2.shape,
                    x.label(),
                    x.shape
                ))
            }
        },
    };
    let cin = cin1 + cin2;
    let up = if input.upsample { 2 } else { 1 };
    let (d, h, w) = (xd * up, xh * up, xw * up);
    let cout = weight.shape.first().copied().unwrap_or(0);
    let k = p.kernel;
    // k3 weights may have their rows padded to 4 taps (`pad_weight_rows`).
    let padded = k == 3 && weight.shape == [cout, cin, 3, 3, 4];
    if !padded {
        weight.expect_shape(&[cout, cin, k, k, k])?;
    }
    if cout == 0 || k == 0 || p.stride == 0 || d + 2 * p.pad < k || h + 2 * p.pad < k || w + 2 * p.pad < k {
        return Err(invalid!("conv3d: invalid geometry {p:?} for `{}` {:?}", x.label(), x.shape));
    }
    let (od, oh, ow) = (p.out_size(d), p.out_size(h), p.out_size(w));
    out.expect_shape(&[b, cout, od, oh, ow])?;
    x.expect_f32_len(x.len())?;
    weight.expect_float_len(weight.len())?;
    out.expect_f32_len(out.len())?;
    if let Some(bias) = bias {
        bias.expect_shape(&[cout])?;
    }
    if let Some(r) = residual {
        r.expect_shape(&out.shape)?;
    }
    if let Some(f) = folded {
        f.expect_shape(&folded_shape(cout, cin))?;
        f.expect_float_len(f.len())?;
    }
    let osize = od * oh * ow;
    let bytes = 4 * (b * cin * xd * xh * xw + weight.len() + out.len() * (1 + usize::from(residual.is_some()))) as u64;
    let u = |v: usize, what: &str| spec_u32(v, what);
    let sg = rec.context().info().subgroup_size as usize;
    let aligned =
        [Some(x), input.x2, Some(out), residual].into_iter().flatten().all(|t| t.view.offset.is_multiple_of(16));
    // The folded variant visits output rows phase by phase: each phase's block of rows must be
    // whole subgroups (8 voxels a lane), so that a subgroup's lanes share the phase's weights.
    let folded = folded.filter(|_| {
        matches!(kernel, ConvKernel::Igemm { .. })
            && aligned
            && w.is_multiple_of(8)
            && ((od / 2) * (oh / 2) * ow).is_multiple_of(8 * sg)
    });
    let taps = if folded.is_some() { 8 } else { k * k * k };
    let flops = 2 * (b * cout * osize * cin * taps) as u64;
    let label = format!(
        "conv3d k{k}s{} {cin}->{cout} {d}x{h}x{w}{}{}{}",
        p.stride,
        if cin2 > 0 { " concat" } else { "" },
        if folded.is_some() {
            " up2 folded"
        } else if input.upsample {
            " up2"
        } else {
            ""
        },
        if residual.is_some() { " +res" } else { "" }
    );
    let x2 = input.x2.unwrap_or(x);
    let residual_view = residual.map_or(&x.view, |t| &t.view);
    // Spec constants and bindings every conv kernel shares (same names in each file);
    // conv3d_igemm and conv3d_row4 take the shape as push constants (conv3d_io.glsl).
    macro_rules! shared {
        ($dispatch:expr, $s:ident) => {{
            use slots::$s as s;
            $dispatch
                .spec(s::KS, u(k, "kernel")?)
                .spec(s::UPSAMPLE, u32::from(input.upsample))
                .spec(s::ROW4W, u32::from(padded || folded.is_some()))
                .bind(s::BIAS, bias.map_or(&x.view, |t| &t.view))
        }};
    }
    macro_rules! shape_specs {
        ($dispatch:expr, $s:ident) => {{
            use slots::$s as s;
            $dispatch
                .spec(s::CIN, u(cin, "C_in")?)
                .spec(s::CIN1, u(cin1, "C_in")?)
                .spec(s::COUT, u(cout, "C_out")?)
                .spec(s::D, u(d, "D")?)
                .spec(s::H, u(h, "H")?)
                .spec(s::W, u(w, "W")?)
                .spec(s::OD, u(od, "OD")?)
                .spec(s::OH, u(oh, "OH")?)
                .spec(s::OW, u(ow, "OW")?)
        }};
    }
    let shape = ConvShape {
        cin: u(cin, "C_in")?,
        cin1: u(cin1, "C_in")?,
        cout: u(cout, "C_out")?,
        extents: [u(d, "D")?, u(h, "H")?, u(w, "W")?, u(od, "OD")?, u(oh, "OH")?, u(ow, "OW")?],
        epilogue: u32::from(bias.is_some()) | (u32::from(residual.is_some()) << 1),
    };
    let dispatch = match kernel {
        ConvKernel::Direct => {
            use slots::conv3d_direct as s;
            let (wg, cot) = (64u32, 4u32);
            let d = Dispatch::new(KernelId::Conv3dDirect)
                .spec(s::LOCAL_SIZE_X, wg)
                .spec(s::STRIDE, u(p.stride, "stride")?)
                .spec(s::PAD, u(p.pad, "pad")?)
                .spec(s::COT, cot);
            shape_specs!(shared!(d, conv3d_direct), conv3d_direct)
                .spec(s::HAS_BIAS, u32::from(bias.is_some()))
                .spec(s::HAS_RESIDUAL, u32::from(residual.is_some()))
                .bind(s::RESIDUAL, residual_view)
                .bind(s::DST, &out.view)
                .bind(s::X, &x.view)
                .bind(s::X2, &x2.view)
                .bind(s::WEIGHT, &weight.view)
                .groups(
                    u(div_up(osize, wg as usize), "output groups")?,
                    u(div_up(cout, cot as usize), "channel groups")?,
                    u(b, "batch")?,
                )
        }
        ConvKernel::Igemm { wg, tm, tj } | ConvKernel::IgemmOnly { wg, tm, tj } => {
            let info = rec.context().info();
            let sg = info.subgroup_size;
            if !info.subgroup_shuffle {
                return Err(invalid!("conv3d: conv3d_igemm needs subgroup shuffles, which the device lacks"));
            }
            if wg % sg != 0 || tm == 0 || tj == 0 {
                return Err(invalid!("conv3d: bad tiling {kernel:?} for subgroup size {sg}"));
            }
            let full_slices = cin1.is_multiple_of(sg as usize) && cin2.is_multiple_of(sg as usize);
            // Vector rows: k3 p1, rows of whole vec4s (stored rows for the upsample, output rows of
            // 8 for the stride 2, whose input rows are twice as long).
            let row = match (p, input.upsample) {
                _ if folded.is_some() => Some((KernelId::Conv3dRow4Fold, 8)),
                (Conv3d::K3, true) if w.is_multiple_of(8) => Some((KernelId::Conv3dRow4Up2, 8)),
                (Conv3d::K3, false) if w.is_multiple_of(8) => Some((KernelId::Conv3dRow4Plain8, 8)),
                (Conv3d::K3, false) if w.is_multiple_of(4) => Some((KernelId::Conv3dRow4Plain, 4)),
                (Conv3d::K3S2, false) if w.is_multiple_of(16) && w == 2 * ow => Some((KernelId::Conv3dRow4Down2, 8)),
                (Conv3d::K1, false) if w.is_multiple_of(8) => Some((KernelId::Conv3dRow4K1, 8)),
                _ => None,
            }
            .filter(|_| aligned && matches!(kernel, ConvKernel::Igemm { .. }));
            // Volumes smaller than a workgroup's voxels (4^3) get as many subgroups as they fill:
            // the others would compute clamped duplicates.
            let fit =
                |per_lane: u32| wg.min(sg * u32::try_from(div_up(osize, (per_lane * sg) as usize)).unwrap_or(u32::MAX));
            let groups = |per_group: u32| -> Result<[u32; 3]> {
                Ok([
                    u(div_up(osize, per_group as usize), "output groups")?,
                    u(div_up(cout, tm as usize), "channel groups")?,
                    u(b, "batch")?,
                ])
            };
            if let Some((id, per_lane)) = row {
                use slots::conv3d_row4 as s;
                let wg = fit(per_lane);
                let [gx, gy, gz] = groups(wg * per_lane)?;
                let d = Dispatch::new(id)
                    .spec(s::WG, wg)
                    .spec(s::TM, tm)
                    .spec(s::SG, sg)
                    // 1x1 row kernels always take the skip path (a loop over no channels without
                    // a skip): most of a U-Net's 1x1 convs are skip projections, and one
                    // pipeline fewer saves about a second of LLVM on a CPU device's first run
                    // (measured no slower; conv3d_igemm was 20 % slower that way, so it is not).
                    .spec(s::HAS_SKIP, u32::from(cin2 > 0 || id == KernelId::Conv3dRow4K1))
                    .spec(s::FULL_SLICES, u32::from(full_slices))
                    .spec(s::UPSAMPLE, u32::from(input.upsample))
                    .spec(s::STRIDE, u(p.stride, "stride")?)
                    .spec(s::PAD, u(p.pad, "pad")?)
                    .spec(s::WEIGHTS_BY_TAP, u32::from(cin1 < sg as usize && cin2 < sg as usize))
                    .push(&shape);
                shared!(d, conv3d_row4)
                    .bind(s::RESIDUAL4, residual_view)
                    .bind(s::DST4, &out.view)
                    .bind(s::X4, &x.view)
                    .bind(s::SKIP4, &x2.view)
                    .bind(s::W1, &folded.unwrap_or(weight).view)
                    .bind(s::W4, &folded.unwrap_or(weight).view)
                    .groups(gx, gy, gz)
            } else {
                use slots::conv3d_igemm as s;
                let wg = fit(tj);
                let [gx, gy, gz] = groups(wg * tj)?;
                let d = Dispatch::new(KernelId::Conv3dIgemm)
                    .spec(s::WG, wg)
                    .spec(s::TM, tm)
                    .spec(s::SG, sg)
                    .spec(s::TJ, tj)
                    .spec(s::STRIDE, u(p.stride, "stride")?)
                    .spec(s::PAD, u(p.pad, "pad")?)
                    .spec(s::HAS_SKIP, u32::from(cin2 > 0))
                    .spec(s::FULL_SLICES, u32::from(full_slices))
                    .push(&shape);
                shared!(d, conv3d_igemm)
                    .bind(s::RESIDUAL, residual_view)
                    .bind(s::DST, &out.view)
                    .bind(s::X1, &x.view)
                    .bind(s::SKIP1, &x2.view)
                    .bind(s::W1, &weight.view)
                    .groups(gx, gy, gz)
            }
        }
    };
    rec.dispatch(dispatch.label(label).cost(flops, bytes))
}
