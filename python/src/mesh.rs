//! Meshes across the boundary: out as little-endian byte buffers (numpy views them without a
//! copy), in again for `Mesh.save`, written by lasvk-graph's writers (the CLI's).

use std::path::PathBuf;

use lasvk_graph::mesh::Mesh;
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use crate::errors::invalid;

/// (vertices, normals, faces) as bytes: n x 3 f32, n x 3 f32, m x 3 u32.
pub fn to_bytes<'py>(py: Python<'py>, m: &Mesh) -> (Bound<'py, PyBytes>, Bound<'py, PyBytes>, Bound<'py, PyBytes>) {
    let floats = |v: &[[f32; 3]]| v.iter().flatten().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let faces: Vec<u8> = m.indices.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
    (PyBytes::new(py, &floats(&m.positions)), PyBytes::new(py, &floats(&m.normals)), PyBytes::new(py, &faces))
}

fn triples<T>(bytes: &[u8], what: &str, read: fn([u8; 4]) -> T) -> PyResult<Vec<[T; 3]>> {
    if !bytes.len().is_multiple_of(12) {
        return Err(invalid(format!("mesh {what}: {} bytes is not a whole number of (x, y, z) rows", bytes.len())));
    }
    Ok(bytes
        .chunks_exact(12)
        .map(|c| [0, 1, 2].map(|k| read([c[4 * k], c[4 * k + 1], c[4 * k + 2], c[4 * k + 3]])))
        .collect())
}

/// Writes a mesh given as little-endian buffers (n x 3 f32 vertices and normals, m x 3 u32
/// faces) in the format of `path`'s extension (.glb, .obj or .ply), atomically.
#[pyfunction]
pub fn write_mesh(py: Python<'_>, vertices: &[u8], normals: &[u8], faces: &[u8], path: PathBuf) -> PyResult<()> {
    let mesh = Mesh {
        positions: triples(vertices, "vertices", f32::from_le_bytes)?,
        normals: triples(normals, "normals", f32::from_le_bytes)?,
        indices: triples(faces, "faces", u32::from_le_bytes)?,
    };
    if mesh.normals.len() != mesh.positions.len() {
        return Err(invalid(format!("mesh has {} vertices but {} normals", mesh.positions.len(), mesh.normals.len())));
    }
    let n = mesh.positions.len() as u32;
    if let Some(bad) = mesh.indices.iter().flatten().find(|&&i| i >= n) {
        return Err(invalid(format!("mesh face index {bad} is out of range ({n} vertices)")));
    }
    if mesh.positions.iter().flatten().any(|v| !v.is_finite()) {
        return Err(invalid("mesh vertices must be finite"));
    }
    py.detach(|| lasvk_graph::mesh::export::write_mesh(&mesh, &path)).map_err(crate::errors::mesh)
}
