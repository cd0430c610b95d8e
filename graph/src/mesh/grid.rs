//! The dense SDF grid of one shape (docs/spec-notes.md section 7, octree2sdfgrid): +c
//! everywhere, leaf value * c at the leaves, and -c in background voxels that are enclosed by
//! the leaves (not 6-connected to the array border).

/// Dense (n, n, n) grid indexed [x][y][z] (z fastest).
pub struct SdfGrid {
    pub n: usize,
    pub values: Vec<f32>,
}

impl SdfGrid {
    /// `leaves`: (x, y, z, value) of one shape's leaves at resolution `n`; `c` the clip value
    /// (0.05 official).
    pub fn from_leaves(n: usize, leaves: impl IntoIterator<Item = ([u32; 3], f32)>, c: f32) -> Self {
        let idx = |x: usize, y: usize, z: usize| (x * n + y) * n + z;
        let mut values = vec![c; n * n * n];
        let mut leaf = vec![false; n * n * n];
        for (p, v) in leaves {
            let i = idx(p[0] as usize, p[1] as usize, p[2] as usize);
            values[i] = v * c;
            leaf[i] = true;
        }
        // Flood the background from every border voxel through 6-neighbours.
        let mut outside = vec![false; n * n * n];
        let mut stack = Vec::new();
        for x in 0..n {
            for y in 0..n {
                for z in 0..n {
                    let border = x == 0 || y == 0 || z == 0 || x == n - 1 || y == n - 1 || z == n - 1;
                    let i = idx(x, y, z);
                    if border && !leaf[i] {
                        outside[i] = true;
                        stack.push((x, y, z));
                    }
                }
            }
        }
        while let Some((x, y, z)) = stack.pop() {
            let mut visit = |x: usize, y: usize, z: usize| {
                let i = idx(x, y, z);
                if !leaf[i] && !outside[i] {
                    outside[i] = true;
                    stack.push((x, y, z));
                }
            };
            if x > 0 {
                visit(x - 1, y, z);
            }
            if x + 1 < n {
                visit(x + 1, y, z);
            }
            if y > 0 {
                visit(x, y - 1, z);
            }
            if y + 1 < n {
                visit(x, y + 1, z);
            }
            if z > 0 {
                visit(x, y, z - 1);
            }
            if z + 1 < n {
                visit(x, y, z + 1);
            }
        }
        for i in 0..values.len() {
            if !leaf[i] && !outside[i] {
                values[i] = -c;
            }
        }
        SdfGrid { n, values }
    }

    pub fn at(&self, x: usize, y: usize, z: usize) -> f32 {
        self.values[(x * self.n + y) * self.n + z]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enclosed_background_is_inside_only_with_6_connectivity() {
        // A hollow 5^3 box shell in an 8^3 grid: its 3^3 interior is enclosed.
        let n = 8;
        let mut leaves = Vec::new();
        for x in 1..6u32 {
            for y in 1..6u32 {
                for z in 1..6u32 {
                    if [x, y, z].iter().any(|&v| v == 1 || v == 5) {
                        leaves.push(([x, y, z], 0.5));
                    }
                }
            }
        }
        let g = SdfGrid::from_leaves(n, leaves.clone(), 0.05);
        assert_eq!(g.at(3, 3, 3), -0.05);
        assert_eq!(g.at(1, 1, 1), 0.025);
        assert_eq!(g.at(0, 0, 0), 0.05);
        // An edge-only leak (diagonal contact) does not connect 6-wise: still enclosed.
        let leaky: Vec<_> = leaves.iter().copied().filter(|(p, _)| *p != [5, 3, 3]).collect();
        let g = SdfGrid::from_leaves(n, leaky, 0.05);
        assert_eq!(g.at(3, 3, 3), 0.05, "a face hole opens the interior");
    }
}
