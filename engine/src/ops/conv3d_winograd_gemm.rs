//! Dense 3x3x3 stride-1 pad-1 convolution as three-stage Winograd F(2x2x2, 3x3x3) or
//! F(4x4x4, 3x3x3), whichever the transformed weights are for: an input transform
//! (`conv3d_winograd_input.comp`, `conv3d_winograd_f4_input.comp`) into a scratch buffer, 64 or
//! 216 batched GEMMs
//! (`conv3d_winograd_gemm.comp`: one per transform-domain point, (C_out, C_in) x (C_in, tiles),
//! register-tiled so each broadcast weight feeds 8 or 16 multiply-adds a lane) into a second
//! scratch buffer (both laid out as `glsl/include/winograd_layout.glsl` says), and an output
//! transform fused with the bias and the residual
//! (`conv3d_winograd_output.comp`). Same weights (`conv3d_winograd::transform_weights`) and the
//! same fusions (skip concat, bias, residual) as the fused Winograd kernel. The volume is taken
//! in slabs of whole z planes of tiles (and one batch element) so that each scratch buffer
//! stays within `SLAB_BYTES`, far below any device's maxStorageBufferRange (128 MiB on
//! lavapipe), whatever the layer.

use crate::error::{invalid, Result};
use crate::kernels::{slots, KernelId};
use crate::memory::Tensor;
use crate::ops::conv3d::ConvInput;
use crate::ops::conv3d_winograd::{check_shapes, WinogradShapes, WinogradTile};
use crate::ops::{div_up, spec_u32};
use crate::record::{Dispatch, Pod, Recorder};

/// Most bytes of each of the two scratch buffers (transformed input, transformed output) by
/// default.
pub const SLAB_BYTES: usize = 32 << 20;

/// Tiles a GEMM lane owns (`VPL` in the kernel): 8, or `WIDE_LANE_TILES` on large slabs.
const TILES_PER_LANE: usize = 8;
const WIDE_LANE_TILES: usize = 16;

/// Tiles of one block of the scratch layout (`WINO_BLOCK` in glsl/include/winograd_layout.glsl):
/// a block holds one (channel, point)'s tiles contiguously, and a transform lane's values of all
/// points one block apart, so that its stores form one stream.
const LAYOUT_BLOCK: usize = 64;

/// Floats between consecutive channels' matrices beyond `points * np` (`WINO_CHANNEL_PAD`): a
/// power-of-two channel stride maps a GEMM subgroup's reads onto a few cache sets.
const CHANNEL_PAD: usize = 16;

/// Tiles a slab of `ntiles` stores: a multiple of a GEMM lane's 8 up to one block, of whole
/// blocks above (the layout's `NP`).
fn stored_tiles(ntiles: usize) -> usize {
    if ntiles <= LAYOUT_BLOCK {
        ntiles.next_multiple_of(TILES_PER_LANE)
    } else {
        ntiles.next_multiple_of(LAYOUT_BLOCK)
    }
}

/// The F(4) transform kernels have the bindings and workgroup-size constant of their F(2)
/// counterparts, so the op binds both through the F(2) slot names.
const _: () = {
    use slots::*;
    const fn same(a: crate::kernels::Slot, b: crate::kernels::Slot) -> bool {
        a.0 == b.0
    }
    assert!(
        same(conv3d_winograd_input::X1, conv3d_winograd_f4_input::X1)
            && same(conv3d_winograd_input::SKIP1, conv3d_winograd_f4_input::SKIP1)
            && same(conv3d_winograd_input::V, conv3d_winograd_f4_input::V)
            && same(conv3d_winograd_input4::X1, conv3d_winograd_f4_input4::X1)
            && same(conv3d_winograd_input4::X4, conv3d_winograd_f4_input4::X4)
            && same(conv3d_winograd_input4::SKIP1, conv3d_winograd_f4_input4::SKIP1)
            && same(conv3d_winograd_input4::SKIP4, conv3d_winograd_f4_input4::SKIP4)
            && same(conv3d_winograd_input4::V4, conv3d_winograd_f4_input4::V4)
            && same(conv3d_winograd_output::Y1, conv3d_winograd_f4_output::Y1)
            && same(conv3d_winograd_output::BIAS, conv3d_winograd_f4_output::BIAS)
            && same(conv3d_winograd_output::RESIDUAL, conv3d_winograd_f4_output::RESIDUAL)
            && same(conv3d_winograd_output::DST, conv3d_winograd_f4_output::DST)
            && same(conv3d_winograd_output4::Y4, conv3d_winograd_f4_output4::Y4)
            && same(conv3d_winograd_output4::BIAS, conv3d_winograd_f4_output4::BIAS)
            && same(conv3d_winograd_output4::RESIDUAL4, conv3d_winograd_f4_output4::RESIDUAL4)
            && same(conv3d_winograd_output4::DST4, conv3d_winograd_f4_output4::DST4)
            && conv3d_winograd_input::LOCAL_SIZE_X.0 == conv3d_winograd_f4_input::LOCAL_SIZE_X.0
            && conv3d_winograd_input4::LOCAL_SIZE_X.0 == conv3d_winograd_f4_input4::LOCAL_SIZE_X.0
            && conv3d_winograd_output::LOCAL_SIZE_X.0 == conv3d_winograd_f4_output::LOCAL_SIZE_X.0
            && conv3d_winograd_output4::LOCAL_SIZE_X.0 == conv3d_winograd_f4_output4::LOCAL_SIZE_X.0,
        "an F(4) Winograd transform kernel binds differently from its F(2) counterpart"
    );
};

/// Push constants of conv3d_winograd_input (`Slab` in the kernel).
#[repr(C)]
#[derive(Clone, Copy)]
struct InputSlab {
    cin: u32,
    cin1: u32,
    extents: [u32; 3],
    batch: u32,
    tz0: u32,
    ntiles: u32,
    np: u32,
}

/// Push constants of conv3d_winograd_gemm (`Shape` in the kernel).
#[repr(C)]
#[derive(Clone, Copy)]
struct GemmShape {
    cin: u32,
    cout: u32,
    np: u32,
    points: u32,
}

/// Push constants of conv3d_winograd_output (`Slab` in the kernel).
#[repr(C)]
#[derive(Clone, Copy)]
struct OutputSlab {
    cout: u32,
    extents: [u32; 3],
    batch: u32,
    tz0: u32,
    ntiles: u32,
    np: u32,
    epilogue: u32,
}

// SAFETY: repr(C), u32 fields only: no padding, no pointers.
unsafe impl Pod for InputSlab {}
// SAFETY: as above.
unsafe impl Pod for GemmShape {}
// SAFETY: as above.
unsafe impl Pod for OutputSlab {}

/// Tiling of the GEMM stage: `wg` invocations a workgroup (8 tiles each), `tm` output channels
/// a subgroup; `slab_bytes`: the most bytes of each scratch buffer (the slab is at least one z
/// plane of tiles).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GemmTiling {
    pub wg: u32,
    pub tm: u32,
    pub slab_bytes: usize,
}

impl GemmTiling {
    /// The tiling for `cout` output channels with subgroups of `sg` lanes: 32 channels a
    /// subgroup where there are as many (with 8 input channels an update, 3-14 % faster than 16
    /// on lavapipe at every official shape).
    pub fn for_shape(sg: u32, cout: usize) -> Self {
        GemmTiling { wg: 8 * sg, tm: (cout.next_power_of_two() as u32).min(32), slab_bytes: SLAB_BYTES }
    }
}

/// z planes of tiles a slab holds: as many as keep `points * channels * tiles` f32 within
/// `slab_bytes` (at least one).
fn slab_planes(slab_bytes: usize, points: usize, channels: usize, plane_tiles: usize, planes: usize) -> usize {
    let bytes = |k: usize| (points * stored_tiles(k * plane_tiles) + CHANNEL_PAD) * channels * 4;
    let mut k = (slab_bytes / bytes(1).max(1)).clamp(1, planes);
    // Rounding a slab's tiles up to whole blocks can take it past the estimate.
    while k > 1 && bytes(k) > slab_bytes {
        k -= 1;
    }
    k
}

/// How the products of one slab are computed.
#[derive(Clone, Copy, Debug)]
enum Products {
    /// `conv3d_winograd_gemm.comp` with this tiling's `wg` and `tm`.
    Shuffle(GemmTiling),
    /// `conv3d_winograd_coop.comp`: cooperative matrices, f16 operands, f32 accumulation.
    Coop,
}

/// out = conv3d_k3s1p1(concat(x, x2), weight) + bias + residual in three Winograd stages, with
/// `transformed` the weights from `conv3d_winograd::transform_weights_of`. Its two scratch
/// tensors (each at most `tiling.slab_bytes`, or one z plane of tiles where that is more) are the
/// graph's shared scratch (`Recorder::scratch`): every Winograd conv of one graph uses the same
/// two buffers, as large as its largest slab.
pub fn conv3d_winograd_gemm(
    rec: &mut Recorder,
    input: ConvInput<'_>,
    transformed: &Tensor,
    bias: Option<&Tensor>,
    residual: Option<&Tensor>,
    out: &Tensor,
    tiling: GemmTiling,
) -> Result<()> {
    stages(rec, input, transformed, bias, residual, out, Products::Shuffle(tiling), tiling.slab_bytes)
}

/// As `conv3d_winograd_gemm`, with the products on cooperative matrices (f16 operands, f32
/// accumulation; `DeviceInfo::cooperative_matrix`): the f16 rounding of the transformed
/// input and weights makes it less exact than the f32 variants (`COOP_TOLERANCE`).
pub fn conv3d_winograd_coop(
    rec: &mut Recorder,
    input: ConvInput<'_>,
    transformed: &Tensor,
    bias: Option<&Tensor>,
    residual: Option<&Tensor>,
    out: &Tensor,
    slab_bytes: usize,
) -> Result<()> {
    stages(rec, input, transformed, bias, residual, out, Products::Coop, slab_bytes)
}

/// Output channels and tiles of one workgroup of `conv3d_winograd_coop.comp` (`T`, `BN`).
const COOP_TILE: (usize, usize) = (16, 64);

/// Relative error of the cooperative-matrix variant against the f32 reference a tuning check
/// allows: both operands are rounded to f16 (2^-11 relative), and the transforms sum up to 64
/// such products per output. A NumPy emulation of that rounding (f16 weights, C_in 2 to 512)
/// gave 6-7e-4 against an f64 direct conv; no device has run the kernel yet.
pub const COOP_TOLERANCE: f64 = 5e-3;

#[allow(clippy::too_many_arguments)]
fn stages(
    rec: &mut Recorder,
    input: ConvInput<'_>,
    transformed: &Tensor,
    bias: Option<&Tensor>,
    residual: Option<&Tensor>,
    out: &Tensor,
    products: Products,
    slab_bytes: usize,
) -> Result<()> {
    let WinogradShapes { tile, b, cin1, cin2, cout, dhw: [d, h, w] } =
        check_shapes(input, transformed, bias, residual, out)?;
    let cin = cin1 + cin2;
    let x = input.x;
    let ctx = rec.context().clone();
    let info = ctx.info();
    let sg = info.subgroup_size;
    match products {
        Products::Shuffle(tiling) => {
            if !info.subgroup_shuffle {
                return Err(invalid!("winograd conv: needs subgroup shuffles, which the device lacks"));
            }
            let GemmTiling { wg, tm, .. } = tiling;
            // The products fold 4 or 8 input channels a step over the subgroup's lanes.
            if wg == 0 || wg % sg != 0 || tm == 0 || tm > 32 || sg % 4 != 0 {
                return Err(invalid!("winograd gemm conv: bad tiling {tiling:?} for subgroup size {sg}"));
            }
        }
        Products::Coop if !info.cooperative_matrix => {
            return Err(crate::error::Error::Unsupported(format!(
                "winograd coop conv: {} has no VK_KHR_cooperative_matrix 16x16x16 f16 configuration",
                info.name
            )))
        }
        Products::Coop if tile != WinogradTile::F2 => {
            return Err(invalid!(
                "winograd coop conv: takes F(2) weights (F(4) would amplify the f16 rounding), `{}` are {tile:?}",
                transformed.label()
            ))
        }
        Products::Coop => {}
    }
    let u = |v: usize, what: &str| spec_u32(v, what);
    let (m, points) = (tile.edge(), tile.points());
    let (td, plane_tiles) = (div_up(d, m), div_up(h, m) * div_up(w, m));
    let planes = slab_planes(slab_bytes, points, cin.max(cout), plane_tiles, td);
    let np_max = stored_tiles(planes * plane_tiles);
    let channel_stride = points * np_max + CHANNEL_PAD;
    let scratch_v = rec.scratch("winograd transformed input", &[cin, channel_stride])?;
    let scratch_y = rec.scratch("winograd transformed output", &[cout, channel_stride])?;
    let max_bytes = u64::from(info.max_storage_buffer_range);
    if scratch_v.view.size > max_bytes || scratch_y.view.size > max_bytes {
        return Err(invalid!(
            "winograd gemm conv: one z plane of {plane_tiles} tiles x {} channels exceeds the device's storage range",
            cin.max(cout)
        ));
    }
    let groups = |n: usize, what: &str| -> Result<u32> {
        let g = u(n, what)?;
        if g > 65535 {
            return Err(invalid!("winograd gemm conv: {g} {what} exceed 65535 workgroups"));
        }
        Ok(g)
    };
    let extents = [u(d, "D")?, u(h, "H")?, u(w, "W")?];
    let epilogue = u32::from(bias.is_some()) | (u32::from(residual.is_some()) << 1);
    let x2 = input.x2.unwrap_or(x);
    let name = format!(
        "conv3d k3s1 {cin}->{cout} {d}x{h}x{w}{} winograd-gemm{}",
        if cin2 > 0 { " concat" } else { "" },
        if tile == WinogradTile::F4 { " f4" } else { "" }
    );
    const XFORM_WG: u32 = 64;
    // Rows of whole tile quads: the transforms move vec4s (4 tiles a lane).
    let quads = w % (4 * m) == 0;
    let f4 = tile == WinogradTile::F4;
    let pts = points as u32;
    for batch in 0..b {
        for tz0 in (0..td).step_by(planes) {
            let ntiles = planes.min(td - tz0) * plane_tiles;
            let np = stored_tiles(ntiles);
            let slab = |what: &str| format!("{name} b{batch} z{tz0} {what}");
            {
                let push = InputSlab {
                    cin: u(cin, "C_in")?,
                    cin1: u(cin1, "C_in")?,
                    extents,
                    batch: u(batch, "batch")?,
                    tz0: u(tz0, "tile plane")?,
                    ntiles: u(ntiles, "tiles")?,
                    np: u(np, "tiles")?,
                };
                let bytes = 4 * (cin * ntiles * ((m + 2) * (m + 2) * (m + 2) + points)) as u64;
                // The F(4) kernels bind as their F(2) counterparts (checked at compile time).
                let dispatch = if quads {
                    use slots::conv3d_winograd_input4 as s;
                    Dispatch::new(if f4 { KernelId::Conv3dWinogradF4Input4 } else { KernelId::Conv3dWinogradInput4 })
                        .spec(s::LOCAL_SIZE_X, XFORM_WG)
                        .bind(s::X1, &x.view)
                        .bind(s::X4, &x.view)
                        .bind(s::SKIP1, &x2.view)
                        .bind(s::SKIP4, &x2.view)
                        .bind(s::V4, &scratch_v.view)
                } else {
                    use slots::conv3d_winograd_input as s;
                    Dispatch::new(if f4 { KernelId::Conv3dWinogradF4Input } else { KernelId::Conv3dWinogradInput })
                        .spec(s::LOCAL_SIZE_X, XFORM_WG)
                        .bind(s::X1, &x.view)
                        .bind(s::SKIP1, &x2.view)
                        .bind(s::V, &scratch_v.view)
                };
                // A quad kernel's invocation takes 4 tiles.
                let lanes = if quads { np / 4 } else { np };
                let dispatch = dispatch.groups(
                    groups(div_up(lanes, XFORM_WG as usize), "tile groups")?,
                    groups(cin, "channels")?,
                    1,
                );
                rec.dispatch(dispatch.push(&push).label(slab("input transform")).cost(0, bytes))?;
            }
            if let Products::Coop = products {
                use slots::conv3d_winograd_coop as s;
                let push =
                    GemmShape { cin: u(cin, "C_in")?, cout: u(cout, "C_out")?, np: u(np, "tiles")?, points: pts };
                let flops = 2 * (cout * cin * 27 * m * m * m * ntiles) as u64;
                let bytes = 4 * (points * (cin + cout) * np + transformed.len()) as u64;
                rec.dispatch(
                    Dispatch::new(KernelId::Conv3dWinogradCoop)
                        .spec(s::SG, sg)
                        .push(&push)
                        .bind(s::V1, &scratch_v.view)
                        .bind(s::U1, &transformed.view)
                        .bind(s::Y1, &scratch_y.view)
                        .groups(
                            groups(div_up(np, COOP_TILE.1), "tile groups")?,
                            groups(div_up(cout, COOP_TILE.0), "channel groups")?,
                            pts,
                        )
                        .label(slab("products (cooperative matrices)"))
                        .cost(flops, bytes),
                )?;
            } else if let Products::Shuffle(GemmTiling { wg, tm, .. }) = products {
                use slots::conv3d_winograd_gemm as s;
                // Slabs of at least 4 subgroups' worth of 16-tile lanes: 16 tiles a lane and half
                // the channels (the same accumulators), so that each weight shuffle and
                // accumulator update feeds 16 tiles (64^3 32->32 F(4) products 100 -> 80 ms);
                // smaller slabs keep 8, so that their tiles fill the lanes (16^3 F(4) and 8^3
                // F(2): 16 would be 1.4-1.5x slower).
                let (vpl, tm) = if np / WIDE_LANE_TILES >= 4 * sg as usize {
                    (WIDE_LANE_TILES, (tm / 2).max(1))
                } else {
                    (TILES_PER_LANE, tm)
                };
                let lanes = np / vpl;
                // Slabs of fewer tiles than a workgroup covers get as many subgroups as they fill.
                let wg = wg.min(sg * u32::try_from(div_up(lanes, sg as usize)).unwrap_or(u32::MAX));
                let push =
                    GemmShape { cin: u(cin, "C_in")?, cout: u(cout, "C_out")?, np: u(np, "tiles")?, points: pts };
                // FLOPs as the direct conv counts them for this slab's outputs (so that rates
                // compare); bytes: both scratch matrices and the weights once.
                let flops = 2 * (cout * cin * 27 * m * m * m * ntiles) as u64;
                let bytes = 4 * (points * (cin + cout) * np + transformed.len()) as u64;
                rec.dispatch(
                    Dispatch::new(KernelId::Conv3dWinogradGemm)
                        .spec(s::WG, wg)
                        .spec(s::TM, tm)
                        .spec(s::SG, sg)
                        .spec(s::VPL, u(vpl, "tiles a lane")?)
                        .push(&push)
                        .bind(s::V4, &scratch_v.view)
                        .bind(s::U1, &transformed.view)
                        .bind(s::Y4, &scratch_y.view)
                        .groups(
                            groups(div_up(lanes, wg as usize), "tile groups")?,
                            groups(div_up(cout, tm as usize), "channel groups")?,
                            pts,
                        )
                        .label(slab("products"))
                        .cost(flops, bytes),
                )?;
            }
            {
                let push = OutputSlab {
                    cout: u(cout, "C_out")?,
                    extents,
                    batch: u(batch, "batch")?,
                    tz0: u(tz0, "tile plane")?,
                    ntiles: u(ntiles, "tiles")?,
                    np: u(np, "tiles")?,
                    epilogue,
                };
                let bytes = 4 * (cout * ntiles * (points + m * m * m * (1 + usize::from(residual.is_some())))) as u64;
                let (bias_v, res_v) = (bias.map_or(&x.view, |t| &t.view), residual.map_or(&x.view, |t| &t.view));
                let dispatch = if quads {
                    use slots::conv3d_winograd_output4 as s;
                    Dispatch::new(if f4 { KernelId::Conv3dWinogradF4Output4 } else { KernelId::Conv3dWinogradOutput4 })
                        .spec(s::LOCAL_SIZE_X, XFORM_WG)
                        .bind(s::Y4, &scratch_y.view)
                        .bind(s::BIAS, bias_v)
                        .bind(s::RESIDUAL4, res_v)
                        .bind(s::DST4, &out.view)
                } else {
                    use slots::conv3d_winograd_output as s;
                    Dispatch::new(if f4 { KernelId::Conv3dWinogradF4Output } else { KernelId::Conv3dWinogradOutput })
                        .spec(s::LOCAL_SIZE_X, XFORM_WG)
                        .bind(s::Y1, &scratch_y.view)
                        .bind(s::BIAS, bias_v)
                        .bind(s::RESIDUAL, res_v)
                        .bind(s::DST, &out.view)
                };
                let lanes = if quads { ntiles / 4 } else { ntiles };
                let dispatch = dispatch.groups(
                    groups(div_up(lanes, XFORM_WG as usize), "tile groups")?,
                    groups(cout, "channels")?,
                    1,
                );
                rec.dispatch(dispatch.push(&push).label(slab("output transform")).cost(0, bytes))?;
            }
        }
    }
    Ok(())
}
