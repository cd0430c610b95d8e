//! Upper bounds of every count and size flag. Clap checks them while parsing, so a value out
//! of range is a one-line usage error naming the flag and the range (exit code 2).

use clap::builder::RangedU64ValueParser;

/// `sample --num`: shapes per batch.
pub const MAX_NUM: u64 = 64;
/// `--steps`, `--sdf-steps`: the official models are trained with 1000 diffusion steps.
pub const MAX_STEPS: u64 = 1000;
/// Attention heads (`--vit-heads`, `--heads`).
pub const MAX_HEADS: u64 = 256;
/// `dataset procedural --res`: a 256^3 f32 grid is 64 MiB per shape.
pub const MAX_RES: u64 = 256;
/// `dataset procedural --per-category` / `--held-out`.
pub const MAX_SHAPES: u64 = 100_000;
/// `eval --points`: the Chamfer distance costs points^2 per pair of shapes.
pub const MAX_POINTS: u64 = 16_384;
/// `eval --threads`.
pub const MAX_THREADS: u64 = 256;
/// `render --columns`.
pub const MAX_COLUMNS: u64 = 256;
/// `profile --top`.
pub const MAX_TOP: u64 = 10_000;
/// `profile --warmup`.
pub const MAX_WARMUP: u64 = 100;

/// A usize flag from `lo` to `hi`.
pub fn count(lo: u64, hi: u64) -> RangedU64ValueParser<usize> {
    RangedU64ValueParser::<usize>::new().range(lo..=hi)
}

/// A u32 flag from `lo` to `hi`.
pub fn count32(lo: u64, hi: u64) -> RangedU64ValueParser<u32> {
    RangedU64ValueParser::<u32>::new().range(lo..=hi)
}
