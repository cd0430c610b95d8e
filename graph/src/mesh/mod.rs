//! From SDF leaves to a triangle mesh (docs/spec-notes.md section 7): the dense SDF grid with
//! enclosed background filled, marching cubes at level 0 with gradient normals, the largest
//! component, normalisation to the unit sphere; exports in `export`.

pub mod cubes;
mod error;
pub mod export;
pub mod gltf_import;
pub mod grid;
pub mod import;
pub mod marching_cubes;

pub use error::Error;

/// An indexed triangle mesh.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub positions: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
    pub indices: Vec<[u32; 3]>,
}

impl Mesh {
    /// Keeps the connected component (triangles sharing vertices) whose bounding box has the
    /// largest diagonal.
    pub fn largest_component(&self) -> Mesh {
        let n = self.positions.len();
        let mut parent: Vec<u32> = (0..n as u32).collect();
        fn find(p: &mut [u32], mut i: u32) -> u32 {
            while p[i as usize] != i {
                p[i as usize] = p[p[i as usize] as usize];
                i = p[i as usize];
            }
            i
        }
        for t in &self.indices {
            for k in 1..3 {
                let (a, b) = (find(&mut parent, t[0]), find(&mut parent, t[k]));
                if a != b {
                    parent[a as usize] = b;
                }
            }
        }
        let mut boxes: std::collections::HashMap<u32, ([f32; 3], [f32; 3])> = std::collections::HashMap::new();
        for t in &self.indices {
            let root = find(&mut parent, t[0]);
            let e = boxes.entry(root).or_insert(([f32::MAX; 3], [f32::MIN; 3]));
            for &v in t {
                for (d, &c) in self.positions[v as usize].iter().enumerate() {
                    e.0[d] = e.0[d].min(c);
                    e.1[d] = e.1[d].max(c);
                }
            }
        }
        let diag = |b: &([f32; 3], [f32; 3])| (0..3).map(|d| (b.1[d] - b.0[d]).powi(2)).sum::<f32>();
        let Some(best) = boxes.iter().max_by(|a, b| diag(a.1).total_cmp(&diag(b.1))).map(|(k, _)| *k) else {
            return Mesh::default();
        };
        let mut remap = vec![u32::MAX; n];
        let mut out = Mesh::default();
        for t in &self.indices {
            if find(&mut parent, t[0]) != best {
                continue;
            }
            let mut nt = [0u32; 3];
            for (k, &v) in t.iter().enumerate() {
                if remap[v as usize] == u32::MAX {
                    remap[v as usize] = out.positions.len() as u32;
                    out.positions.push(self.positions[v as usize]);
                    out.normals.push(self.normals[v as usize]);
                }
                nt[k] = remap[v as usize];
            }
            out.indices.push(nt);
        }
        out
    }

    /// Centres the mesh on its bounding-box centre and scales it so the farthest vertex is at
    /// distance 1.
    pub fn normalise(&mut self) {
        if self.positions.is_empty() {
            return;
        }
        let mut lo = [f32::MAX; 3];
        let mut hi = [f32::MIN; 3];
        for p in &self.positions {
            for d in 0..3 {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
        }
        let c = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, (lo[2] + hi[2]) / 2.0];
        let r = self
            .positions
            .iter()
            .map(|p| ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt())
            .fold(0f32, f32::max);
        let s = if r > 0.0 { 1.0 / r } else { 1.0 };
        for p in &mut self.positions {
            *p = [(p[0] - c[0]) * s, (p[1] - c[1]) * s, (p[2] - c[2]) * s];
        }
    }
}
