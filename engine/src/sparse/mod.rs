//! The sparse side of the SDF stage: a GPU hash-grid structure that reproduces ocnn's octree
//! node sets, row maps and kernel maps (`structure`), and the host-side description of the
//! occupied coarse cells it is built from (`cells`).

pub mod cells;
pub mod order;
pub mod structure;

pub use cells::{clip_bounds, CoarseCells};
pub use structure::{MapKind, SparseLevel, SparseStructure};

/// Taps of a 3x3x3 sparse kernel: k = 9(dx+1) + 3(dy+1) + (dz+1), z fastest (ocnn's order).
pub const TAPS: usize = 27;

/// The (dx, dy, dz) offset of tap `k`.
pub fn tap_offset(k: usize) -> [i32; 3] {
    [(k / 9) as i32 - 1, (k / 3 % 3) as i32 - 1, (k % 3) as i32 - 1]
}
