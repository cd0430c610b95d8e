//! Per-sample GroupNorm (+ SiLU) of sparse features (`glsl/sparse/sparse_group_norm.comp`,
//! the LAS OctreeGroupNorm with ocnn's eps inside the count) and the standalone nearest
//! upsample (`glsl/sparse/sparse_upsample.comp`; the U-Net fuses it into its conv instead).

use crate::error::{invalid, Result};
use crate::kernels::{slots, KernelId};
use crate::memory::{DType, Tensor};
use crate::ops::group_norm::GroupNorm;
use crate::ops::sparse_conv::SparseInput;
use crate::ops::{div_up, grid_stride_groups, spec_u32};
use crate::record::{Dispatch, Pod, Recorder};
use crate::sparse::SparseLevel;

/// Rows per chunk of the chunked statistics pass.
const GN_ROWS: usize = 32;

/// Push constants of sparse_gn_stats.comp (`Shape`): the sizes that change from level to level
/// of the same channels, so that those levels share a pipeline.
#[repr(C)]
#[derive(Clone, Copy)]
struct StatsShape {
    chunks: u32,
    batch: u32,
}

// SAFETY: repr(C), two u32 fields: no padding, no pointers.
unsafe impl Pod for StatsShape {}

/// out (rows, C) = GN(concat(x, x2)) * gamma + beta (then SiLU), statistics per sample over that
/// sample's rows of `level` (the structure level the rows belong to).
///
/// Channel counts that are multiples of 4 take two well-parallelised passes (chunk statistics,
/// whose last workgroup merges them per sample and group; a vec4 apply); others one workgroup
/// per (sample, channel block).
pub fn sparse_group_norm(
    rec: &mut Recorder,
    p: GroupNorm,
    input: SparseInput<'_>,
    level: &SparseLevel,
    gamma: &Tensor,
    beta: &Tensor,
    out: &Tensor,
) -> Result<()> {
    let (n, c1, c2) = input.shape("sparse_group_norm")?;
    let c = c1 + c2;
    if p.groups == 0 || c % p.groups != 0 {
        return Err(invalid!(
            "sparse_group_norm: {} groups do not divide {c} channels of `{}`",
            p.groups,
            input.x.label()
        ));
    }
    if n != level.count {
        return Err(invalid!(
            "sparse_group_norm: `{}` has {n} rows, depth {} has {}",
            input.x.label(),
            level.depth,
            level.count
        ));
    }
    out.expect_shape(&[n, c])?;
    out.expect_f32_len(n * c)?;
    gamma.expect_shape(&[c])?;
    beta.expect_shape(&[c])?;
    let batch = level.sample_rows.len();
    let x2 = input.x2.unwrap_or(input.x);
    let elems = (n * c) as u64;
    let cg = c / p.groups;
    let label = format!(
        "sparse_group_norm{} n={n} c={c}{} g={}",
        if p.silu { "+silu" } else { "" },
        if c2 > 0 { format!(" (+{c2} skip)") } else { String::new() },
        p.groups
    );
    if c1.is_multiple_of(4) && c2.is_multiple_of(4) {
        let ctx = rec.context().clone();
        let chunks = n.div_ceil(GN_ROWS);
        let nq = c / 4;
        let part_mean = ctx.tensor(&[batch * chunks, c], DType::F32, "gn chunk means")?;
        let part_m2 = ctx.tensor(&[batch * chunks, c], DType::F32, "gn chunk M2")?;
        let stats = ctx.tensor(&[batch * p.groups, 4], DType::F32, "gn stats")?;
        // The stats pass's ticket counter: zero now, and its last workgroup zeroes it again.
        let ticket = ctx.upload_u32(&[0], &[1], "gn ticket")?;
        let u = |v: usize, what: &str| spec_u32(v, what);
        {
            use slots::sparse_gn_stats as s;
            rec.dispatch(
                Dispatch::new(KernelId::SparseGnStats)
                    .spec(s::WG, 64)
                    .spec(s::C, u(c, "channels")?)
                    .spec(s::C1, u(c1, "channels")?)
                    .spec(s::ROWS, GN_ROWS as u32)
                    .spec(s::G, u(p.groups, "groups")?)
                    .spec(s::EPS, p.eps.to_bits())
                    .push(&StatsShape { chunks: u(chunks, "chunks")?, batch: u(batch, "batch")? })
                    .bind(s::X4, &input.x.view)
                    .bind(s::SKIP4, &x2.view)
                    .bind(s::SAMPLE_COUNT, &level.sample_counts.view)
                    .bind(s::PART_MEAN, &part_mean.view)
                    .bind(s::PART_M2, &part_m2.view)
                    .bind(s::STATS, &stats.view)
                    .bind(s::TICKET, &ticket.view)
                    .groups(u(div_up(chunks * nq, 64), "chunk groups")?, u(batch, "batch")?, 1)
                    .label(format!("{label} [stats]"))
                    .cost(4 * elems, 4 * elems + 8 * (chunks * c * batch) as u64),
            )?;
        }
        use slots::sparse_gn_apply as s;
        let kernel = if p.silu { KernelId::SparseGnApplySilu } else { KernelId::SparseGnApplyPlain };
        return rec.dispatch(
            Dispatch::new(kernel)
                .spec(s::WG, 64)
                .spec(s::C, u(c, "channels")?)
                .spec(s::C1, u(c1, "channels")?)
                .spec(s::G, u(p.groups, "groups")?)
                .push(&u(n, "rows")?)
                .bind(s::X4, &input.x.view)
                .bind(s::SKIP4, &x2.view)
                .bind(s::GAMMA4, &gamma.view)
                .bind(s::BETA4, &beta.view)
                .bind(s::COORDS4, &level.coords.view)
                .bind(s::STATS4, &stats.view)
                .bind(s::DST, &out.view)
                .groups(grid_stride_groups(n * nq, 64), 1, 1)
                .label(format!("{label} [apply]"))
                .cost(6 * elems, 8 * elems),
        );
    }
    let vec4 = cg.is_multiple_of(4) || 4 % cg == 0;
    let vec4 = vec4 && c1.is_multiple_of(4) && c2.is_multiple_of(4) && cg <= 16;
    let block = if vec4 { cg.max(4) } else { cg };
    let kernel = if p.silu { KernelId::SparseGroupNormSilu } else { KernelId::SparseGroupNormPlain };
    use slots::sparse_group_norm as s;
    rec.dispatch(
        Dispatch::new(kernel)
            .spec(s::WG, 256)
            .spec(s::C, spec_u32(c, "channels")?)
            .spec(s::C1, spec_u32(c1, "channels")?)
            .spec(s::G, spec_u32(p.groups, "groups")?)
            .spec(s::EPS, p.eps.to_bits())
            .spec(s::VEC4, u32::from(vec4))
            .bind(s::X1, &input.x.view)
            .bind(s::X4, &input.x.view)
            .bind(s::SKIP1, &x2.view)
            .bind(s::SKIP4, &x2.view)
            .bind(s::GAMMA, &gamma.view)
            .bind(s::BETA, &beta.view)
            .bind(s::SAMPLE_COUNT, &level.sample_counts.view)
            .bind(s::DST, &out.view)
            .bind(s::DST4, &out.view)
            .groups(spec_u32(batch * c / block, "batch x channel blocks")?, 1, 1)
            .label(label)
            .cost(10 * elems, 12 * elems),
    )
}

/// out (rows_{d+1}, C) = x[parent] (nearest upsample d -> d + 1); `parent` (rows_{d+1}) u32.
pub fn sparse_upsample(rec: &mut Recorder, parent: &Tensor, x: &Tensor, out: &Tensor) -> Result<()> {
    let [_, c] = x.shape[..] else {
        return Err(invalid!("sparse_upsample: `{}` must be (rows, C), found {:?}", x.label(), x.shape));
    };
    let [n] = parent.shape[..] else {
        return Err(invalid!("sparse_upsample: parent map `{}` must be (rows)", parent.label()));
    };
    if parent.dtype != DType::U32 {
        return Err(invalid!("sparse_upsample: parent map `{}` must be u32", parent.label()));
    }
    x.expect_f32_len(x.len())?;
    out.expect_shape(&[n, c])?;
    out.expect_f32_len(n * c)?;
    use slots::sparse_upsample as s;
    rec.dispatch(
        Dispatch::new(KernelId::SparseUpsample)
            .spec(s::WG, 64)
            .spec(s::N, spec_u32(n, "rows")?)
            .spec(s::C, spec_u32(c, "channels")?)
            .bind(s::X, &x.view)
            .bind(s::PARENT, &parent.view)
            .bind(s::DST, &out.view)
            .groups(grid_stride_groups(n * c, 64), 1, 1)
            .label(format!("sparse_upsample n={n} c={c}"))
            .cost(0, 8 * (n * c) as u64),
    )
}
