//! The shapes an evaluation compares: meshes from a folder (category from the parent folder
//! or the `<category>_` file prefix), or one split of a `las-vk dataset procedural` folder
//! (SDF grids, meshed at level 0); each normalised to the unit sphere and sampled.

use std::path::{Path, PathBuf};

use lasvk_graph::conditioning::CATEGORIES;
use lasvk_graph::mesh::grid::SdfGrid;
use lasvk_graph::mesh::import::read_mesh;
use lasvk_graph::mesh::marching_cubes::marching_cubes;
use lasvk_graph::mesh::Mesh;

use super::chamfer::Cloud;
use crate::error::{CliError, Result};

const MESH_EXTENSIONS: [&str; 4] = ["glb", "gltf", "obj", "ply"];

/// One shape to compare.
pub struct Shape {
    pub name: String,
    pub category: String,
    pub cloud: Cloud,
}

/// Where a set's shapes are, before loading.
pub struct Source {
    pub path: PathBuf,
    pub category: String,
    grid: bool,
}

/// Lists a set: a procedural dataset's `split` when `dir` has `<category>_<split>.lst` files,
/// else the mesh files in `dir` and its sub-folders. At most `max` per category (in order).
pub fn list(dir: &Path, split: &str, max: Option<usize>) -> Result<Vec<Source>> {
    let entries = |d: &Path| -> Result<Vec<PathBuf>> {
        let mut v: Vec<PathBuf> =
            std::fs::read_dir(d).map_err(|e| CliError::io(d, e))?.filter_map(|e| e.ok().map(|e| e.path())).collect();
        v.sort();
        Ok(v)
    };
    let top = entries(dir)?;
    let mut out = Vec::new();
    if top.iter().any(|p| p.extension().is_some_and(|e| e == "lst")) {
        for c in CATEGORIES {
            let lst = dir.join(format!("{c}_{split}.lst"));
            let Ok(text) = std::fs::read_to_string(&lst) else { continue };
            for stem in text.split_whitespace().take(max.unwrap_or(usize::MAX)) {
                out.push(Source { path: dir.join(c).join(format!("{stem}.npy")), category: c.to_string(), grid: true });
            }
        }
        if out.is_empty() {
            return Err(format!("{}: a dataset folder without `<category>_{split}.lst` lists", dir.display()).into());
        }
        return Ok(out);
    }
    let mut files = Vec::new();
    for p in top {
        if p.is_dir() {
            files.extend(entries(&p)?);
        } else {
            files.push(p);
        }
    }
    let mut counts = std::collections::BTreeMap::<String, usize>::new();
    for p in files {
        let is_mesh = p
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| MESH_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()));
        if !is_mesh {
            continue;
        }
        let parent = p.parent().and_then(|d| d.file_name()).and_then(|n| n.to_str()).unwrap_or("");
        let stem = p.file_stem().and_then(|n| n.to_str()).unwrap_or("");
        let prefix = stem.split('_').next().unwrap_or("");
        let category = [parent, prefix].into_iter().find(|c| CATEGORIES.contains(c)).map(str::to_string).ok_or_else(|| {
            format!(
                "{}: no category (name mesh files `<category>_*.glb` or put them in `<category>/` folders; categories: {})",
                p.display(),
                CATEGORIES.join(", ")
            )
        })?;
        let n = counts.entry(category.clone()).or_default();
        if max.is_none_or(|m| *n < m) {
            *n += 1;
            out.push(Source { path: p, category, grid: false });
        }
    }
    if out.is_empty() {
        return Err(format!("{}: no mesh files (.glb, .gltf, .obj, .ply) and no dataset lists", dir.display()).into());
    }
    Ok(out)
}

impl Source {
    /// Loads, meshes if needed, normalises to the unit sphere and samples `points` points.
    pub fn load(&self, points: usize, seed: u64) -> Result<Shape> {
        let mut mesh = if self.grid {
            let (shape, values) = lasvk_graph::npy::read(&self.path)?.into_floats(&self.path.display().to_string())?;
            if shape.len() != 3 || shape[0] != shape[1] || shape[1] != shape[2] {
                return Err(format!("{}: expected an (n, n, n) SDF grid, found {shape:?}", self.path.display()).into());
            }
            marching_cubes(&SdfGrid { n: shape[0], values })
        } else {
            read_mesh(&self.path)?
        };
        if mesh.indices.is_empty() {
            return Err(format!("{}: the shape has no surface (no triangles)", self.path.display()).into());
        }
        mesh.normalise();
        Ok(Shape {
            name: self.path.display().to_string(),
            category: self.category.clone(),
            cloud: sample_surface(&mesh, points, seed),
        })
    }
}

/// `n` points uniformly on the surface (area-weighted triangles, uniform barycentrics).
pub fn sample_surface(mesh: &Mesh, n: usize, seed: u64) -> Cloud {
    let mut state = seed ^ 0x5DEE_CE66_D1CE_4E5B;
    let mut uniform = move || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let p = |v: u32| mesh.positions[v as usize].map(f64::from);
    let mut cumulative = Vec::with_capacity(mesh.indices.len());
    let mut total = 0f64;
    for t in &mesh.indices {
        let (a, b, c) = (p(t[0]), p(t[1]), p(t[2]));
        let (e1, e2) = ([0, 1, 2].map(|d| b[d] - a[d]), [0, 1, 2].map(|d| c[d] - a[d]));
        let cr = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
        total += 0.5 * (cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2]).sqrt();
        cumulative.push(total);
    }
    let mut cloud = Cloud { x: Vec::with_capacity(n), y: Vec::with_capacity(n), z: Vec::with_capacity(n) };
    for _ in 0..n {
        let r = uniform() * total;
        let t = cumulative.partition_point(|&c| c <= r).min(mesh.indices.len() - 1);
        let (a, b, c) = (p(mesh.indices[t][0]), p(mesh.indices[t][1]), p(mesh.indices[t][2]));
        let (mut u, mut v) = (uniform(), uniform());
        if u + v > 1.0 {
            (u, v) = (1.0 - u, 1.0 - v);
        }
        let q = [0, 1, 2].map(|d| a[d] + u * (b[d] - a[d]) + v * (c[d] - a[d]));
        cloud.x.push(q[0] as f32);
        cloud.y.push(q[1] as f32);
        cloud.z.push(q[2] as f32);
    }
    cloud
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_lie_on_the_surface_in_proportion_to_area() {
        // Two triangles in the plane z = 0: areas 0.5 and 4.5.
        let mesh = Mesh {
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [2.0, 0.0, 0.0],
                [5.0, 0.0, 0.0],
                [2.0, 3.0, 0.0],
            ],
            normals: vec![],
            indices: vec![[0, 1, 2], [3, 4, 5]],
        };
        let c = sample_surface(&mesh, 20000, 7);
        assert!(c.z.iter().all(|&z| z == 0.0));
        let small = (0..c.len()).filter(|&i| c.x[i] + c.y[i] <= 1.0 + 1e-6 && c.x[i] <= 1.0 + 1e-6).count();
        let big = (0..c.len()).filter(|&i| c.x[i] >= 2.0 - 1e-6 && (c.x[i] - 2.0) + c.y[i] <= 3.0 + 1e-5).count();
        assert_eq!(small + big, c.len(), "every sample inside a triangle");
        let frac = small as f64 / c.len() as f64;
        assert!((frac - 0.1).abs() < 0.01, "area share {frac}");
        assert_eq!(sample_surface(&mesh, 10, 7).x, sample_surface(&mesh, 10, 7).x, "deterministic");
    }
}
