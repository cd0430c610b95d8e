//! SGEMM, C = A * B (+ bias), row-major: A (M x K), B (K x N), bias (N), C (M x N).
//! Two kernels: `gemm_regtile` for CPU-backed drivers and `gemm_tiled` for GPUs.

use crate::device::{DeviceInfo, DeviceKind};
use crate::error::{invalid, Result};
use crate::kernels::{slots, KernelId};
use crate::memory::Tensor;
use crate::ops::{div_up, spec_u32};
use crate::record::{Dispatch, Recorder};

/// Kernel and tiling of a GEMM.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GemmKernel {
    /// No shared memory; each invocation owns a `tm` x `tn` register tile, column tile shared
    /// by the whole workgroup (broadcast loads on SIMD-across-invocations CPU drivers).
    RegTile { wg: u32, tm: u32, tn: u32 },
    /// Shared-memory tiles of (wg_y*tm) x (wg_x*tn), `bk` deep.
    Tiled { wg_x: u32, wg_y: u32, tm: u32, tn: u32, bk: u32 },
    /// Subgroup-shuffle register tile: a subgroup owns `tm` rows x (subgroup size * `tj`)
    /// columns; needs subgroup shuffles and a fixed subgroup size.
    Subgroup { wg: u32, tm: u32, tj: u32 },
}

impl GemmKernel {
    /// The variant measured fastest for the device kind at 1024^3 (see docs/PERFORMANCE.md).
    pub fn for_device(info: &DeviceInfo) -> Self {
        Self::for_shape(info, usize::MAX)
    }

    /// The variant for a GEMM with `n` output columns: on CPU drivers the column tile of
    /// `gemm_subgroup` (subgroup size x 4 x `tj`) is narrowed so narrow layers waste no lanes.
    pub fn for_shape(info: &DeviceInfo, n: usize) -> Self {
        match info.kind {
            DeviceKind::Cpu if info.has_shuffle_kernels() => {
                let tj = if n <= 4 * info.subgroup_size as usize { 1 } else { 2 };
                GemmKernel::Subgroup { wg: 8 * info.subgroup_size, tm: 16, tj }
            }
            DeviceKind::Cpu => GemmKernel::RegTile { wg: 64, tm: 8, tn: 8 },
            _ => GemmKernel::Tiled { wg_x: 16, wg_y: 16, tm: 4, tn: 4, bk: 16 },
        }
    }

    /// Short name for reports.
    pub fn describe(&self) -> String {
        match *self {
            GemmKernel::RegTile { wg, tm, tn } => format!("gemm_regtile wg={wg} tile={tm}x{tn}"),
            GemmKernel::Subgroup { wg, tm, tj } => {
                format!("gemm_subgroup wg={wg} tile={tm}x(sg*{tj})")
            }
            GemmKernel::Tiled { wg_x, wg_y, tm, tn, bk } => {
                format!("gemm_tiled wg={wg_x}x{wg_y} tile={tm}x{tn} bk={bk}")
            }
        }
    }
}

/// Records C = A * B (+ bias). Shapes are taken from the tensors.
pub fn gemm(
    rec: &mut Recorder,
    a: &Tensor,
    b: &Tensor,
    bias: Option<&Tensor>,
    c: &Tensor,
    kernel: GemmKernel,
) -> Result<()> {
    let (m, k) = match a.shape[..] {
        [m, k] => (m, k),
        _ => return Err(invalid!("gemm: A `{}` must be 2-D (M x K), found {:?}", a.label(), a.shape)),
    };
    let n = match b.shape[..] {
        [kb, n] if kb == k => n,
        _ => return Err(invalid!("gemm: B `{}` must be {k} x N, found {:?}", b.label(), b.shape)),
    };
    if m == 0 || n == 0 || k == 0 {
        return Err(invalid!("gemm: empty shape M={m} N={n} K={k}"));
    }
    c.expect_shape(&[m, n])?;
    a.expect_f32_len(m * k)?;
    b.expect_f32_len(k * n)?;
    c.expect_f32_len(m * n)?;
    if let Some(bias) = bias {
        bias.expect_shape(&[n])?;
        bias.expect_f32_len(n)?;
    }
    // Without a bias the slot is bound to A; HAS_BIAS = 0 means it is never read.
    let bias_view = bias.map_or(&a.view, |t| &t.view);
    let (m32, n32, k32) = (spec_u32(m, "M")?, spec_u32(n, "N")?, spec_u32(k, "K")?);
    let flops = 2 * (m * n * k) as u64;
    let bytes = 4 * (m * k + k * n + m * n) as u64;
    let label = format!("gemm {m}x{n}x{k}");
    let d = match kernel {
        GemmKernel::RegTile { wg, tm, tn } => Dispatch::new(KernelId::GemmRegtile)
            .spec(slots::gemm_regtile::WG, wg)
            .spec(slots::gemm_regtile::M, m32)
            .spec(slots::gemm_regtile::N, n32)
            .spec(slots::gemm_regtile::K, k32)
            .spec(slots::gemm_regtile::HAS_BIAS, u32::from(bias.is_some()))
            .spec(slots::gemm_regtile::TM, tm)
            .spec(slots::gemm_regtile::TN, tn)
            .bind(slots::gemm_regtile::A, &a.view)
            .bind(slots::gemm_regtile::B, &b.view)
            .bind(slots::gemm_regtile::BIAS, bias_view)
            .bind(slots::gemm_regtile::C, &c.view)
            .groups(div_up(m, (wg * tm) as usize) as u32, div_up(n, tn as usize) as u32, 1),
        GemmKernel::Subgroup { wg, tm, tj } => {
            let sg = rec.context().info().subgroup_size;
            if !rec.context().info().subgroup_shuffle {
                return Err(invalid!("gemm: gemm_subgroup needs subgroup shuffles, which the device lacks"));
            }
            if wg % sg != 0 {
                return Err(invalid!("gemm: workgroup {wg} is not a multiple of the subgroup size {sg}"));
            }
            // Four columns per load when rows of B stay 16-byte aligned.
            let vec4 = n.is_multiple_of(4) && b.view.offset.is_multiple_of(16);
            let (kernel_id, cw) =
                if vec4 { (KernelId::GemmSubgroupVec4b, 4) } else { (KernelId::GemmSubgroupScalar, 1) };
            Dispatch::new(kernel_id)
                .spec(slots::gemm_subgroup::WG, wg)
                .spec(slots::gemm_subgroup::M, m32)
                .spec(slots::gemm_subgroup::N, n32)
                .spec(slots::gemm_subgroup::K, k32)
                .spec(slots::gemm_subgroup::HAS_BIAS, u32::from(bias.is_some()))
                .spec(slots::gemm_subgroup::TM, tm)
                .spec(slots::gemm_subgroup::TJ, tj)
                .spec(slots::gemm_subgroup::SG, sg)
                .bind(slots::gemm_subgroup::A, &a.view)
                .bind(slots::gemm_subgroup::B, &b.view)
                .bind(slots::gemm_subgroup::BIAS, bias_view)
                .bind(slots::gemm_subgroup::C, &c.view)
                .groups(div_up(m, (wg / sg * tm) as usize) as u32, div_up(n, (sg * tj * cw) as usize) as u32, 1)
        }
        GemmKernel::Tiled { wg_x, wg_y, tm, tn, bk } => {
            let shared = 4 * bk * (wg_y * tm + wg_x * tn);
            let limit = rec.context().info().max_shared_memory;
            if shared > limit {
                return Err(invalid!(
                    "gemm: tiling {kernel:?} needs {shared} bytes of shared memory, device has {limit}"
                ));
            }
            Dispatch::new(KernelId::GemmTiled)
                .spec(slots::gemm_tiled::WG_X, wg_x)
                .spec(slots::gemm_tiled::WG_Y, wg_y)
                .spec(slots::gemm_tiled::M, m32)
                .spec(slots::gemm_tiled::N, n32)
                .spec(slots::gemm_tiled::K, k32)
                .spec(slots::gemm_tiled::HAS_BIAS, u32::from(bias.is_some()))
                .spec(slots::gemm_tiled::TM, tm)
                .spec(slots::gemm_tiled::TN, tn)
                .spec(slots::gemm_tiled::BK, bk)
                .bind(slots::gemm_tiled::A, &a.view)
                .bind(slots::gemm_tiled::B, &b.view)
                .bind(slots::gemm_tiled::BIAS, bias_view)
                .bind(slots::gemm_tiled::C, &c.view)
                .groups(div_up(n, (wg_x * tn) as usize) as u32, div_up(m, (wg_y * tm) as usize) as u32, 1)
        }
    };
    rec.dispatch(d.label(label).cost(flops, bytes))
}
