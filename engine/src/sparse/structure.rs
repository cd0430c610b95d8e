//! The sparse structure of one batch of shapes, built on the GPU from its occupied coarse
//! cells and reused by every denoising step: per depth, from the leaves (depth D) down to the
//! U-Net's coarsest depth, exactly ocnn's non-empty node sets, a hash table, and the kernel
//! maps of the convolutions that run there.
//!
//! Build, per level, all in one submission (no host round trip between levels):
//! 1. `sparse_insert`: candidates (8 children per cell for the leaves, else the cell's ancestor)
//!    go into the level's open-addressing hash table (atomic compare-and-swap on packed keys);
//!    each slot remembers its smallest candidate index (atomicMin).
//! 2. `sparse_owner_flags` + `scan_blocks` + `scan_top`: the owners are prefix-summed into rows,
//!    so rows follow the first occurrence in the cell list (deterministic, independent of how
//!    atomics interleave) and rows of one sample are contiguous.
//! 3. `sparse_emit`: coordinates per row, rows into the hash slots, per-sample counts.
//! 4. `sparse_neighbors`: the maps (stride 1, stride 2, upsample + conv, parent).
//!
//! Every level d < D is derived from the cells directly (the ancestors at d of the leaves are
//! the ancestors of the cells, since clipping never removes all 8 children of a cell), so all
//! levels build in parallel and each has capacity M; the leaves have capacity 8M.

use crate::context::Context;
use crate::error::{invalid, Result};
use crate::kernels::{slots, KernelId};
use crate::memory::{DType, Tensor};
use crate::ops::scan::{Scan, SCAN_BLOCK};
use crate::ops::{grid_stride_groups, spec_u32};
use crate::record::{Dispatch, Recorder};
use crate::sparse::cells::{clip_bounds, CoarseCells};
use crate::sparse::TAPS;

const EMPTY: u32 = u32::MAX;
const WG: u32 = 64;

/// Which kernel map of a level.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapKind {
    /// Stride-1 3x3x3 conv at this depth: rows of this level.
    Same,
    /// Stride-2 conv from depth + 1 into this depth: rows of the finer level.
    Down,
    /// Nearest upsample from depth - 1 fused with the stride-1 conv at this depth: rows of the
    /// coarser level.
    Up,
}

/// One depth of the structure. Maps hold i32 row indices (-1: no node) in u32 tensors.
/// Cloning shares the tensors.
#[derive(Clone)]
pub struct SparseLevel {
    pub depth: u32,
    /// Non-empty nodes at this depth, all samples.
    pub count: usize,
    /// (count, 4): (b, x, y, z) per row.
    pub coords: Tensor,
    /// (batch): rows per sample (samples are contiguous, in order).
    pub sample_counts: Tensor,
    /// Host copy of `sample_counts`.
    pub sample_rows: Vec<usize>,
    /// (count, 27) stride-1 neighbours.
    pub neighbors: Tensor,
    /// (count, 27) taps of the stride-2 conv producing this level (not on the leaves).
    pub down: Option<Tensor>,
    /// (count, 27) taps of upsample + conv into this level (not on the coarsest level).
    pub up: Option<Tensor>,
    /// (count) row of each node's parent (not on the coarsest level).
    pub parent: Option<Tensor>,
    /// Valid (node, tap) pairs of the Same, Down and Up maps (0 where the map is absent).
    pub valid_taps: [u64; 3],
    /// (count) u32: the order in which stride-1 convolutions visit the rows (`order`).
    pub conv_order: Tensor,
}

impl SparseLevel {
    /// The kernel map of `kind`, or a clear error where this level has none.
    pub fn map(&self, kind: MapKind) -> Result<&Tensor> {
        let map = match kind {
            MapKind::Same => Some(&self.neighbors),
            MapKind::Down => self.down.as_ref(),
            MapKind::Up => self.up.as_ref(),
        };
        map.ok_or_else(|| invalid!("depth {}: no {kind:?} map (first or last level of the structure)", self.depth))
    }
}

/// All levels of one batch, leaves first.
pub struct SparseStructure {
    pub batch: usize,
    pub r0: usize,
    pub levels: Vec<SparseLevel>,
}

/// GPU buffers of one level while it is being built.
struct Build {
    depth: u32,
    candidates: usize,
    hash_bits: u32,
    keys: Tensor,
    owner: Tensor,
    rows: Tensor,
    cand_slot: Tensor,
    flags: Tensor,
    scan: Scan,
    coords: Tensor,
    sample_counts: Tensor,
}

impl SparseStructure {
    /// Uploads `cells` and builds `levels` depths (leaves first) on the GPU.
    pub fn from_cells(ctx: &Context, cells: &CoarseCells, levels: usize) -> Result<Self> {
        let t = ctx.upload_u32(&cells.words(), &[cells.cells.len(), 4], "coarse cells")?;
        Self::build(ctx, &t, cells.r0, cells.batch, levels)
    }

    /// Builds the structure from a device tensor of occupied cells (M, 4) u32 (b, x, y, z) at
    /// resolution `r0`, grouped by sample in ascending order (as the occupancy handoff writes
    /// them; `CoarseCells` checks host lists). Blocks until the GPU has finished.
    pub fn build(ctx: &Context, cells: &Tensor, r0: usize, batch: usize, levels: usize) -> Result<Self> {
        let [m, 4] = cells.shape[..] else {
            return Err(invalid!("sparse build: `{}` must be (M, 4), found {:?}", cells.label(), cells.shape));
        };
        if cells.dtype != DType::U32 || m == 0 {
            return Err(invalid!("sparse build: `{}` must be a non-empty u32 tensor", cells.label()));
        }
        if !r0.is_power_of_two() || r0 < 2 || batch == 0 {
            return Err(invalid!("sparse build: bad resolution {r0} or batch {batch}"));
        }
        let leaf_depth = (2 * r0).trailing_zeros();
        if levels == 0 || levels as u32 > leaf_depth {
            return Err(invalid!("sparse build: {levels} levels requested, leaves at depth {leaf_depth}"));
        }
        if ((batch as u64) << (3 * leaf_depth)) >= u64::from(EMPTY) {
            return Err(invalid!("sparse build: batch {batch} does not fit 32-bit keys at depth {leaf_depth}"));
        }
        let mut rec = ctx.recorder("sparse structure build");
        let counts = ctx.tensor(&[levels], DType::U32, "sparse level counts")?;
        let valid = ctx.tensor(&[levels * 4], DType::U32, "sparse valid taps")?;
        rec.fill(&valid.view, 0)?;
        let mut builds = Vec::with_capacity(levels);
        for l in 0..levels {
            let b = Self::record_level(ctx, &mut rec, cells, m, r0, batch, l, &counts)?;
            builds.push(b);
        }
        // Maps, once every level's hash table holds rows.
        let mut maps = Vec::with_capacity(levels);
        for l in 0..levels {
            let me = &builds[l];
            let finer = l.checked_sub(1).map(|f| &builds[f]);
            let coarser = builds.get(l + 1);
            let cap = me.candidates;
            let t = [&counts, &valid];
            let same = Self::record_map(ctx, &mut rec, 0, [me, me, me], t, l, cap, "neighbors")?;
            let down = finer.map(|f| Self::record_map(ctx, &mut rec, 1, [me, f, f], t, l, cap, "down")).transpose()?;
            let up = coarser.map(|c| Self::record_map(ctx, &mut rec, 2, [me, me, c], t, l, cap, "up")).transpose()?;
            let parent =
                coarser.map(|c| Self::record_map(ctx, &mut rec, 3, [me, me, c], t, l, cap, "parent")).transpose()?;
            maps.push((same, down, up, parent));
        }
        rec.finish()?.run()?;

        let counts = ctx.read_u32(&counts)?;
        let valid = ctx.read_u32(&valid)?;
        let mut out = Vec::with_capacity(levels);
        for (l, ((b, (same, down, up, parent)), &n)) in builds.into_iter().zip(maps).zip(&counts).enumerate() {
            let n = n as usize;
            if n == 0 || n > b.candidates {
                return Err(invalid!("sparse build: depth {} produced {n} nodes (capacity {})", b.depth, b.candidates));
            }
            let sample_rows: Vec<usize> = ctx.read_u32(&b.sample_counts)?.into_iter().map(|v| v as usize).collect();
            if sample_rows.iter().sum::<usize>() != n {
                return Err(invalid!("sparse build: depth {} per-sample counts do not add up to {n}", b.depth));
            }
            let neighbors = same.rows(0, n)?;
            let order = super::order::conv_order(&ctx.read_u32(&neighbors)?);
            let conv_order = ctx.upload_u32(&order, &[n], "sparse conv row order")?;
            out.push(SparseLevel {
                depth: b.depth,
                count: n,
                conv_order,
                coords: b.coords.rows(0, n)?,
                sample_counts: b.sample_counts,
                sample_rows,
                neighbors,
                down: down.map(|t| t.rows(0, n)).transpose()?,
                up: up.map(|t| t.rows(0, n)).transpose()?,
                parent: parent.map(|t| t.rows(0, n)).transpose()?,
                valid_taps: [0, 1, 2].map(|m| u64::from(valid[4 * l + m])),
            });
        }
        Ok(SparseStructure { batch, r0, levels: out })
    }

    #[allow(clippy::too_many_arguments)]
    fn record_level(
        ctx: &Context,
        rec: &mut Recorder,
        cells: &Tensor,
        m: usize,
        r0: usize,
        batch: usize,
        l: usize,
        counts: &Tensor,
    ) -> Result<Build> {
        let leaf_depth = (2 * r0).trailing_zeros();
        let depth = leaf_depth - l as u32;
        let leaves = l == 0;
        let candidates = if leaves { 8 * m } else { m };
        let hash_bits = (2 * candidates).next_power_of_two().trailing_zeros().max(1);
        let slots = 1usize << hash_bits;
        let name = |what: &str| format!("sparse d{depth} {what}");
        let u32t = |n: usize, what: &str| ctx.tensor(&[n], DType::U32, &name(what));
        let b = Build {
            depth,
            candidates,
            hash_bits,
            keys: u32t(slots, "hash keys")?,
            owner: u32t(slots, "hash owners")?,
            rows: u32t(slots, "hash rows")?,
            cand_slot: u32t(candidates, "candidate slots")?,
            flags: u32t(candidates, "owner flags")?,
            scan: Scan::new(ctx, candidates, &name("rows"))?,
            coords: ctx.tensor(&[candidates, 4], DType::U32, &name("coords"))?,
            sample_counts: u32t(batch, "sample counts")?,
        };
        rec.fill(&b.keys.view, EMPTY)?;
        rec.fill(&b.owner.view, EMPTY)?;
        rec.fill(&b.rows.view, EMPTY)?;
        rec.fill(&b.sample_counts.view, 0)?;
        let (lo, hi) = clip_bounds(2 * r0);
        let n = spec_u32(candidates, "candidates")?;
        {
            use slots::sparse_insert as s;
            rec.dispatch(
                Dispatch::new(KernelId::SparseInsert)
                    .spec(s::WG, WG)
                    .spec(s::NCELLS, spec_u32(m, "cells")?)
                    .spec(s::LEAVES, u32::from(leaves))
                    .spec(s::SHIFT, l.saturating_sub(1) as u32)
                    .spec(s::DEPTH, depth)
                    .spec(s::HASH_BITS, hash_bits)
                    .spec(s::CLIP_LO, lo)
                    .spec(s::CLIP_HI, hi)
                    .bind(s::CELLS, &cells.view)
                    .bind(s::KEYS, &b.keys.view)
                    .bind(s::OWNER, &b.owner.view)
                    .bind(s::CAND_SLOT, &b.cand_slot.view)
                    .groups(grid_stride_groups(candidates, WG), 1, 1)
                    .label(name("insert")),
            )?;
        }
        {
            use slots::sparse_owner_flags as s;
            rec.dispatch(
                Dispatch::new(KernelId::SparseOwnerFlags)
                    .spec(s::WG, WG)
                    .spec(s::N, n)
                    .bind(s::CAND_SLOT, &b.cand_slot.view)
                    .bind(s::OWNER, &b.owner.view)
                    .bind(s::FLAGS, &b.flags.view)
                    .groups(grid_stride_groups(candidates, WG), 1, 1)
                    .label(name("owner flags")),
            )?;
        }
        b.scan.record(rec, &b.flags, counts, l as u32, &name("rows"))?;
        {
            use slots::sparse_emit as s;
            rec.dispatch(
                Dispatch::new(KernelId::SparseEmit)
                    .spec(s::WG, WG)
                    .spec(s::N, n)
                    .spec(s::BLOCK, SCAN_BLOCK as u32)
                    .spec(s::DEPTH, depth)
                    .bind(s::FLAGS, &b.flags.view)
                    .bind(s::PREFIX, &b.scan.prefix.view)
                    .bind(s::BLOCK_SUMS, &b.scan.block_sums.view)
                    .bind(s::CAND_SLOT, &b.cand_slot.view)
                    .bind(s::KEYS, &b.keys.view)
                    .bind(s::ROWS, &b.rows.view)
                    .bind(s::COORDS, &b.coords.view)
                    .bind(s::SAMPLE_COUNT, &b.sample_counts.view)
                    .groups(grid_stride_groups(candidates, WG), 1, 1)
                    .label(name("emit")),
            )?;
        }
        Ok(b)
    }

    /// Records one map of level `l`: `[me, a, b]` are the target level and the two tables the
    /// mode reads, `[counts, valid]` the level counts and the valid-tap counters.
    #[allow(clippy::too_many_arguments)]
    fn record_map(
        ctx: &Context,
        rec: &mut Recorder,
        mode: u32,
        [me, a, b]: [&Build; 3],
        [counts, valid]: [&Tensor; 2],
        l: usize,
        cap: usize,
        what: &str,
    ) -> Result<Tensor> {
        use slots::sparse_neighbors as s;
        let taps = if mode == 3 { 1 } else { TAPS };
        let shape: Vec<usize> = if mode == 3 { vec![cap] } else { vec![cap, TAPS] };
        let map = ctx.tensor(&shape, DType::U32, &format!("sparse d{} {what} map", me.depth))?;
        rec.dispatch(
            Dispatch::new(KernelId::SparseNeighbors)
                .spec(s::WG, WG)
                .spec(s::MODE, mode)
                .spec(s::CAPACITY, spec_u32(cap, "capacity")?)
                .spec(s::COUNT_INDEX, l as u32)
                .spec(s::DEPTH_A, a.depth)
                .spec(s::BITS_A, a.hash_bits)
                .spec(s::DEPTH_B, b.depth)
                .spec(s::BITS_B, b.hash_bits)
                .spec(s::VALID_INDEX, (4 * l) as u32 + mode)
                .bind(s::COORDS, &me.coords.view)
                .bind(s::COUNTS, &counts.view)
                .bind(s::KEYS_A, &a.keys.view)
                .bind(s::ROWS_A, &a.rows.view)
                .bind(s::KEYS_B, &b.keys.view)
                .bind(s::ROWS_B, &b.rows.view)
                .bind(s::MAP, &map.view)
                .bind(s::VALID, &valid.view)
                .groups(grid_stride_groups(cap * taps, WG), 1, 1)
                .label(format!("sparse d{} {what} map", me.depth)),
        )?;
        Ok(map)
    }

    /// Depth of the leaves.
    pub fn leaf_depth(&self) -> u32 {
        self.levels[0].depth
    }

    /// The level at `depth`, or an error naming the depths the structure has.
    pub fn level(&self, depth: u32) -> Result<&SparseLevel> {
        let leaf = self.leaf_depth();
        leaf.checked_sub(depth).and_then(|i| self.levels.get(i as usize)).ok_or_else(|| {
            invalid!("sparse structure has depths {}..={leaf}, not {depth}", leaf + 1 - self.levels.len() as u32)
        })
    }

    /// Valid (node, tap) pairs of the map `kind` into `depth` (FLOP reports count only those).
    pub fn valid_taps(&self, depth: u32, kind: MapKind) -> Result<u64> {
        let level = self.level(depth)?;
        level.map(kind)?;
        Ok(level.valid_taps[kind as usize])
    }

    /// Node counts per level, leaves first.
    pub fn counts(&self) -> Vec<usize> {
        self.levels.iter().map(|l| l.count).collect()
    }
}
