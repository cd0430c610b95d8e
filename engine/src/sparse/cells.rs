//! Occupied coarse cells, the input of the sparse structure: (batch, x, y, z) at resolution
//! `r0`; their 8 children at 2 * r0 are the leaves. Host-side checks give one-line errors
//! naming the offending cell.

use crate::error::{invalid, Result};

/// A validated list of occupied cells, rows of one sample contiguous and in sample order
/// (the per-sample GroupNorm relies on it).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CoarseCells {
    pub r0: usize,
    pub batch: usize,
    pub cells: Vec<[u32; 4]>,
}

impl CoarseCells {
    /// Checks resolution, ranges and sample order. Duplicates are allowed (the build merges them).
    pub fn new(r0: usize, batch: usize, cells: Vec<[u32; 4]>) -> Result<Self> {
        if !r0.is_power_of_two() || !(2..=512).contains(&r0) {
            return Err(invalid!("coarse resolution {r0} must be a power of two in 2..=512"));
        }
        if batch == 0 {
            return Err(invalid!("batch size must be at least 1"));
        }
        if cells.is_empty() {
            return Err(invalid!("no occupied cells: the sparse stage needs at least one"));
        }
        let leaf_depth = (2 * r0).trailing_zeros();
        if ((batch as u64) << (3 * leaf_depth)) >= u64::from(u32::MAX) {
            return Err(invalid!("batch {batch} at leaf resolution {} does not fit 32-bit node keys", 2 * r0));
        }
        let mut last = 0;
        for (i, c) in cells.iter().enumerate() {
            if c[0] as usize >= batch {
                return Err(invalid!("cell {i} {c:?}: sample {} is outside batch {batch}", c[0]));
            }
            if c[1..].iter().any(|&v| v as usize >= r0) {
                return Err(invalid!("cell {i} {c:?}: coordinate outside 0..{r0}"));
            }
            if c[0] < last {
                return Err(invalid!("cell {i} {c:?}: cells must be grouped by sample in ascending order"));
            }
            last = c[0];
        }
        Ok(CoarseCells { r0, batch, cells })
    }

    /// Cells in (b, x, y, z) order from a list in any order.
    pub fn sorted(r0: usize, batch: usize, mut cells: Vec<[u32; 4]>) -> Result<Self> {
        cells.sort_unstable();
        cells.dedup();
        Self::new(r0, batch, cells)
    }

    /// Depth of the leaves: log2(2 * r0).
    pub fn leaf_depth(&self) -> u32 {
        (2 * self.r0).trailing_zeros()
    }

    /// The cells as (M, 4) words for upload.
    pub fn words(&self) -> Vec<u32> {
        self.cells.iter().flatten().copied().collect()
    }
}

/// Fine indices kept by ocnn's `Points.clip(min=-1, max=1)` at leaf resolution `res`: a leaf at
/// centre p = (2f + 1) / res - 1 survives iff -0.99 < p < 0.99 on every axis (esp = 0.01),
/// evaluated in f64 as ocnn does. Returns the inclusive range [lo, hi]. At res 128 this drops
/// indices 0 and 127; at res <= 64 it drops nothing.
pub fn clip_bounds(res: usize) -> (u32, u32) {
    let keep = |f: usize| {
        let p = (2 * f + 1) as f64 / res as f64 - 1.0;
        p > -1.0 + 0.01 && p < 1.0 - 0.01
    };
    let lo = (0..res).find(|&f| keep(f)).unwrap_or(res);
    let hi = (0..res).rev().find(|&f| keep(f)).unwrap_or(0);
    (lo as u32, hi as u32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_bounds_match_ocnn() {
        assert_eq!(clip_bounds(128), (1, 126));
        assert_eq!(clip_bounds(64), (0, 63));
        assert_eq!(clip_bounds(32), (0, 31));
    }

    #[test]
    fn bad_cells_are_named() {
        let e = CoarseCells::new(4, 1, vec![[0, 1, 4, 0]]).unwrap_err().to_string();
        assert!(e.contains("cell 0 [0, 1, 4, 0]: coordinate outside 0..4"), "{e}");
        let e = CoarseCells::new(4, 2, vec![[1, 0, 0, 0], [0, 0, 0, 0]]).unwrap_err().to_string();
        assert!(e.contains("grouped by sample"), "{e}");
        let e = CoarseCells::new(4, 1, vec![[1, 0, 0, 0]]).unwrap_err().to_string();
        assert!(e.contains("outside batch 1"), "{e}");
        assert!(CoarseCells::new(3, 1, vec![[0, 0, 0, 0]]).is_err());
        assert!(CoarseCells::new(4, 1, vec![]).is_err());
    }
}
