//! `.glb` / `.gltf` meshes: every triangle primitive of the default scene, node transforms
//! applied. Buffers are loaded here rather than by `gltf::import`, which follows any URI
//! (absolute paths, `..`, device files) and reads without a size limit: only embedded data,
//! `data:` URIs and relative files inside the glTF file's own folder are read, regular files
//! only, each at most [`MAX_BUFFER_BYTES`]. The node hierarchy is walked with a visited set
//! (glTF requires disjoint trees; a cycle or a shared child is an error) and every instance
//! counts against [`MAX_VERTICES`] / [`MAX_TRIANGLES`].

use std::collections::HashSet;
use std::path::{Component, Path};

use glam::{Mat4, Vec3};

use super::error::Malformed;
use super::Mesh;

/// Largest external buffer read.
pub const MAX_BUFFER_BYTES: u64 = 1 << 30;
/// Most vertices of a whole scene, instances included.
pub const MAX_VERTICES: usize = 1 << 24;
/// Most triangles of a whole scene, instances included.
pub const MAX_TRIANGLES: usize = 1 << 25;

/// The data of buffer `buffer` of the document at `path`.
fn buffer_data(buffer: &gltf::Buffer, blob: Option<&[u8]>, path: &Path) -> Result<Vec<u8>, Malformed> {
    let want = buffer.length();
    let data = match buffer.source() {
        gltf::buffer::Source::Bin => blob.ok_or("the buffer refers to a missing binary chunk")?.to_vec(),
        gltf::buffer::Source::Uri(uri) => read_uri(uri, path)?,
    };
    if data.len() < want {
        return Err(format!("buffer {} holds {} bytes, its byteLength says {want}", buffer.index(), data.len()).into());
    }
    Ok(data)
}

/// A `data:` URI or a relative file inside the folder of `path`.
fn read_uri(uri: &str, path: &Path) -> Result<Vec<u8>, Malformed> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let (_, b64) = rest.split_once(";base64,").ok_or("a data: URI that is not base64")?;
        return base64::decode(b64).map_err(|e| format!("a data: URI does not decode: {e}").into());
    }
    let refused = |why: &str| format!("buffer URI `{uri}` refused: {why}");
    let decoded = percent_decode(uri).ok_or_else(|| refused("bad percent escape"))?;
    if decoded.contains(':') || decoded.contains('\\') || decoded.contains('\0') {
        return Err(refused("only relative file paths inside the glTF file's folder are read").into());
    }
    let rel = Path::new(&decoded);
    if !rel.components().all(|c| matches!(c, Component::Normal(_) | Component::CurDir)) {
        return Err(refused("only relative file paths inside the glTF file's folder are read").into());
    }
    let folder = path.parent().unwrap_or(Path::new("."));
    let file = folder.join(rel);
    // A symlink must not lead out of the folder either.
    let (real_folder, real_file) = (folder.canonicalize(), file.canonicalize());
    match (real_folder, real_file) {
        (Ok(d), Ok(f)) if f.starts_with(&d) => {}
        (Ok(_), Ok(_)) => return Err(refused("it leads outside the glTF file's folder").into()),
        (_, Err(e)) | (Err(e), _) => return Err(format!("buffer `{}`: {e}", file.display()).into()),
    }
    lasvk_engine::files::read_limited(&file, MAX_BUFFER_BYTES)
        .map_err(|e| format!("buffer `{}`: {e}", file.display()).into())
}

fn percent_decode(s: &str) -> Option<String> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            let hex = std::str::from_utf8(b.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

/// Checks what gltf-json 1.4's validation indexes without checking: a primitive's POSITION
/// accessor (an index beyond the accessors panics inside the crate).
fn check_primitive_accessors(bytes: &[u8]) -> Result<(), Malformed> {
    let json = if bytes.starts_with(b"glTF") {
        match gltf::Glb::from_slice(bytes) {
            Ok(glb) => glb.json.into_owned(),
            Err(_) => return Ok(()), // gltf reports it
        }
    } else {
        bytes.to_vec()
    };
    let Ok(doc) = serde_json::from_slice::<serde_json::Value>(&json) else { return Ok(()) };
    let accessors = doc.get("accessors").and_then(|a| a.as_array()).map_or(0, Vec::len);
    let meshes = doc.get("meshes").and_then(|m| m.as_array()).into_iter().flatten();
    let primitives = meshes.filter_map(|m| m.get("primitives")?.as_array()).flatten();
    for p in primitives {
        let attributes = p.get("attributes").and_then(|a| a.as_object()).into_iter().flatten();
        let named = attributes.map(|(k, v)| (k.as_str(), v)).chain(p.get("indices").map(|i| ("indices", i)));
        for (name, index) in named {
            if index.as_u64().is_none_or(|i| i >= accessors as u64) {
                return Err(
                    format!("not a readable glTF file: primitive {name} accessor {index} does not exist").into()
                );
            }
        }
    }
    Ok(())
}

/// Reads the triangles of the glTF document `bytes` (the file at `path`).
pub(super) fn read(bytes: &[u8], path: &Path) -> Result<Mesh, Malformed> {
    check_primitive_accessors(bytes)?;
    let gltf = gltf::Gltf::from_slice(bytes).map_err(|e| format!("not a readable glTF file: {e}"))?;
    let blob = gltf.blob.as_deref();
    let buffers: Vec<Vec<u8>> =
        gltf.document.buffers().map(|b| buffer_data(&b, blob, path)).collect::<Result<_, _>>()?;
    let doc = &gltf.document;
    let mut mesh = Mesh::default();
    let scene = doc.default_scene().or_else(|| doc.scenes().next()).ok_or("the file has no scene")?;
    let mut visited = HashSet::new();
    let mut stack: Vec<(gltf::Node, Mat4)> = scene.nodes().map(|n| (n, Mat4::IDENTITY)).collect();
    while let Some((node, parent)) = stack.pop() {
        if !visited.insert(node.index()) {
            return Err(format!(
                "node {} occurs twice in the scene's hierarchy (a cycle or a shared child; glTF nodes form disjoint trees)",
                node.index()
            )
            .into());
        }
        let world = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        if let Some(m) = node.mesh() {
            for prim in m.primitives() {
                if prim.mode() != gltf::mesh::Mode::Triangles {
                    continue;
                }
                add_primitive(&mut mesh, &prim, &buffers, &world)?;
            }
        }
        stack.extend(node.children().map(|c| (c, world)));
    }
    Ok(mesh)
}

fn add_primitive(mesh: &mut Mesh, prim: &gltf::Primitive, buffers: &[Vec<u8>], world: &Mat4) -> Result<(), Malformed> {
    let too_many = || format!("the scene has more than {MAX_VERTICES} vertices or {MAX_TRIANGLES} triangles");
    let Some(accessor) = prim.get(&gltf::Semantic::Positions) else { return Ok(()) };
    let count = accessor.count();
    if count == 0 {
        return Ok(());
    }
    if mesh.positions.len() + count > MAX_VERTICES {
        return Err(too_many().into());
    }
    let index_count = prim.indices().map_or(count, |a| a.count());
    if mesh.indices.len() + index_count / 3 > MAX_TRIANGLES {
        return Err(too_many().into());
    }
    let reader = prim.reader(|b| buffers.get(b.index()).map(Vec::as_slice));
    let positions = reader.read_positions().ok_or("a POSITION accessor lies outside its buffer")?;
    let base = mesh.positions.len() as u32;
    mesh.positions.extend(positions.map(|p| world.transform_point3(Vec3::from_array(p)).to_array()));
    let added = mesh.positions.len() as u32 - base;
    let idx: Vec<u32> = match reader.read_indices() {
        Some(i) => i.into_u32().collect(),
        None if prim.indices().is_some() => return Err("an index accessor lies outside its buffer".into()),
        None => (0..added).collect(),
    };
    if let Some(bad) = idx.iter().find(|&&i| i >= added) {
        return Err(format!("a primitive's index {bad} is beyond its {added} vertices").into());
    }
    mesh.indices.extend(idx.chunks_exact(3).map(|t| [base + t[0], base + t[1], base + t[2]]));
    Ok(())
}
