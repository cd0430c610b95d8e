//! Exclusive prefix sum of u32 flags (`glsl/sparse/scan_blocks.comp` + `scan_top.comp`), the
//! compaction step of the sparse structure build and of the occupancy -> SDF handoff.

use crate::context::Context;
use crate::error::Result;
use crate::kernels::{slots, KernelId};
use crate::memory::{DType, Tensor};
use crate::ops::{div_up, spec_u32};
use crate::record::{Dispatch, Recorder};

/// Values per scan block (workgroup 256 x 8 per invocation).
pub const SCAN_BLOCK: usize = 256 * 8;

/// Buffers of one scan over `n` values.
pub struct Scan {
    pub n: usize,
    /// (n) in-block exclusive prefixes.
    pub prefix: Tensor,
    /// (blocks): after the scan, each block's exclusive offset.
    pub block_sums: Tensor,
}

impl Scan {
    pub fn new(ctx: &Context, n: usize, label: &str) -> Result<Self> {
        let blocks = div_up(n.max(1), SCAN_BLOCK);
        Ok(Scan {
            n,
            prefix: ctx.tensor(&[n.max(1)], DType::U32, &format!("{label} prefix"))?,
            block_sums: ctx.tensor(&[blocks], DType::U32, &format!("{label} scan blocks"))?,
        })
    }

    /// Records the scan of `values` (n u32); writes the grand total to `total[index]`. The row of
    /// element i is prefix[i] + block_sums[i / SCAN_BLOCK].
    pub fn record(&self, rec: &mut Recorder, values: &Tensor, total: &Tensor, index: u32, label: &str) -> Result<()> {
        let blocks = div_up(self.n.max(1), SCAN_BLOCK);
        let n = spec_u32(self.n, "scan length")?;
        {
            use slots::scan_blocks as s;
            rec.dispatch(
                Dispatch::new(KernelId::ScanBlocks)
                    .spec(s::WG, 256)
                    .spec(s::ITEMS, 8)
                    .spec(s::N, n)
                    .bind(s::VALUES, &values.view)
                    .bind(s::PREFIX, &self.prefix.view)
                    .bind(s::BLOCK_SUMS, &self.block_sums.view)
                    .groups(spec_u32(blocks, "scan blocks")?, 1, 1)
                    .label(format!("{label} scan blocks")),
            )?;
        }
        use slots::scan_top as s;
        rec.dispatch(
            Dispatch::new(KernelId::ScanTop)
                .spec(s::WG, 256)
                .spec(s::NBLOCKS, spec_u32(blocks, "scan blocks")?)
                .spec(s::TOTAL_INDEX, index)
                .bind(s::BLOCK_SUMS, &self.block_sums.view)
                .bind(s::TOTAL, &total.view)
                .label(format!("{label} scan top")),
        )
    }
}
