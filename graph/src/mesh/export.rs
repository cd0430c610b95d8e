//! Mesh files by extension: `.obj` (text), `.ply` (binary little endian) and `.glb` (binary
//! glTF 2.0: positions, normals, u32 indices, one triangle primitive). Written to a temporary
//! file and renamed, so a failure never leaves a partial file.

use std::path::Path;

use serde::Serialize;

use super::{Error, Mesh};

/// Writes `mesh` in the format of `path`'s extension.
pub fn write_mesh(mesh: &Mesh, path: &Path) -> Result<(), Error> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).unwrap_or_default();
    let bytes = match ext.as_str() {
        "obj" => obj(mesh),
        "ply" => ply(mesh),
        "glb" => glb(mesh),
        other => {
            return Err(Error::UnknownFormat {
                path: path.to_path_buf(),
                ext: other.to_string(),
                formats: ".glb, .obj or .ply",
            })
        }
    };
    Ok(lasvk_engine::files::write_atomic(path, &bytes)?)
}

pub fn obj(m: &Mesh) -> Vec<u8> {
    let mut s = String::from("# las-vk\n");
    for p in &m.positions {
        s.push_str(&format!("v {} {} {}\n", p[0], p[1], p[2]));
    }
    for n in &m.normals {
        s.push_str(&format!("vn {} {} {}\n", n[0], n[1], n[2]));
    }
    for t in &m.indices {
        let [a, b, c] = t.map(|v| v + 1);
        s.push_str(&format!("f {a}//{a} {b}//{b} {c}//{c}\n"));
    }
    s.into_bytes()
}

pub fn ply(m: &Mesh) -> Vec<u8> {
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment las-vk\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\nelement face {}\nproperty list uchar uint vertex_indices\nend_header\n",
        m.positions.len(),
        m.indices.len()
    );
    let mut out = header.into_bytes();
    for (p, n) in m.positions.iter().zip(&m.normals) {
        for v in p.iter().chain(n) {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    for t in &m.indices {
        out.push(3);
        for v in t {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

pub fn glb(m: &Mesh) -> Vec<u8> {
    let nv = m.positions.len();
    let mut bin = Vec::with_capacity(nv * 24 + m.indices.len() * 12);
    for p in &m.positions {
        p.iter().for_each(|v| bin.extend_from_slice(&v.to_le_bytes()));
    }
    for n in &m.normals {
        n.iter().for_each(|v| bin.extend_from_slice(&v.to_le_bytes()));
    }
    for t in &m.indices {
        t.iter().for_each(|v| bin.extend_from_slice(&v.to_le_bytes()));
    }
    let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
    for p in &m.positions {
        for d in 0..3 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    if nv == 0 {
        (lo, hi) = ([0.0; 3], [0.0; 3]);
    }
    let (pos_len, idx_len) = (nv * 12, m.indices.len() * 12);
    let view = |byte_offset, byte_length, target| BufferView { buffer: 0, byte_offset, byte_length, target };
    let accessor = |buffer_view, component_type, count, kind, bounds: Option<([f32; 3], [f32; 3])>| Accessor {
        buffer_view,
        component_type,
        count,
        kind,
        min: bounds.map(|b| b.0),
        max: bounds.map(|b| b.1),
    };
    let doc = Document {
        asset: Asset { version: "2.0", generator: "las-vk" },
        scene: 0,
        scenes: [Scene { nodes: [0] }],
        nodes: [Node { mesh: 0 }],
        meshes: [GltfMesh {
            primitives: [Primitive { attributes: Attributes { position: 0, normal: 1 }, indices: 2, mode: TRIANGLES }],
        }],
        buffers: [Buffer { byte_length: bin.len() }],
        buffer_views: [
            view(0, pos_len, ARRAY_BUFFER),
            view(pos_len, pos_len, ARRAY_BUFFER),
            view(2 * pos_len, idx_len, ELEMENT_ARRAY_BUFFER),
        ],
        accessors: [
            accessor(0, FLOAT, nv, "VEC3", Some((lo, hi))),
            accessor(1, FLOAT, nv, "VEC3", None),
            accessor(2, UNSIGNED_INT, 3 * m.indices.len(), "SCALAR", None),
        ],
    };
    let json = serde_json::to_string(&doc).expect("a glTF document of numbers and fixed strings serialises");
    let mut json = json.into_bytes();
    while json.len() % 4 != 0 {
        json.push(b' ');
    }
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

// glTF 2.0 constants: primitive mode, buffer-view targets, accessor component types.
const TRIANGLES: u32 = 4;
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
const FLOAT: u32 = 5126;
const UNSIGNED_INT: u32 = 5125;

/// The JSON chunk of a .glb: one scene, one node, one mesh of one triangle primitive (fields in
/// the order they are written).
#[derive(Serialize)]
struct Document {
    asset: Asset,
    scene: u32,
    scenes: [Scene; 1],
    nodes: [Node; 1],
    meshes: [GltfMesh; 1],
    buffers: [Buffer; 1],
    #[serde(rename = "bufferViews")]
    buffer_views: [BufferView; 3],
    accessors: [Accessor; 3],
}

#[derive(Serialize)]
struct Asset {
    version: &'static str,
    generator: &'static str,
}

#[derive(Serialize)]
struct Scene {
    nodes: [u32; 1],
}

#[derive(Serialize)]
struct Node {
    mesh: u32,
}

#[derive(Serialize)]
struct GltfMesh {
    primitives: [Primitive; 1],
}

#[derive(Serialize)]
struct Primitive {
    attributes: Attributes,
    indices: u32,
    mode: u32,
}

#[derive(Serialize)]
#[serde(rename_all = "UPPERCASE")]
struct Attributes {
    position: u32,
    normal: u32,
}

#[derive(Serialize)]
#[serde(rename_all = "camelCase")]
struct Buffer {
    byte_length: usize,
}

#[derive(Serialize)]
#[serde(rename_all = "camelCase")]
struct BufferView {
    buffer: u32,
    byte_offset: usize,
    byte_length: usize,
    target: u32,
}

#[derive(Serialize)]
#[serde(rename_all = "camelCase")]
struct Accessor {
    buffer_view: u32,
    component_type: u32,
    count: usize,
    #[serde(rename = "type")]
    kind: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    min: Option<[f32; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    max: Option<[f32; 3]>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetra() -> Mesh {
        Mesh {
            positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            normals: vec![[0.0, 0.0, 1.0]; 4],
            indices: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        }
    }

    #[test]
    fn glb_layout_is_valid() {
        let b = glb(&tetra());
        assert_eq!(&b[..4], b"glTF");
        assert_eq!(u32::from_le_bytes(b[8..12].try_into().unwrap()) as usize, b.len());
        let jl = u32::from_le_bytes(b[12..16].try_into().unwrap()) as usize;
        assert_eq!(&b[16..20], b"JSON");
        assert_eq!(jl % 4, 0);
        let json = std::str::from_utf8(&b[20..20 + jl]).unwrap();
        let want = concat!(
            "{\"asset\":{\"version\":\"2.0\",\"generator\":\"las-vk\"},\"scene\":0,\"scenes\":[{\"nodes\":[0]}],",
            "\"nodes\":[{\"mesh\":0}],\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0,\"NORMAL\":1},\"indices\":2,\"mode\":4}]}],",
            "\"buffers\":[{\"byteLength\":144}],\"bufferViews\":[",
            "{\"buffer\":0,\"byteOffset\":0,\"byteLength\":48,\"target\":34962},",
            "{\"buffer\":0,\"byteOffset\":48,\"byteLength\":48,\"target\":34962},",
            "{\"buffer\":0,\"byteOffset\":96,\"byteLength\":48,\"target\":34963}],",
            "\"accessors\":[",
            "{\"bufferView\":0,\"componentType\":5126,\"count\":4,\"type\":\"VEC3\",\"min\":[0.0,0.0,0.0],\"max\":[1.0,1.0,1.0]},",
            "{\"bufferView\":1,\"componentType\":5126,\"count\":4,\"type\":\"VEC3\"},",
            "{\"bufferView\":2,\"componentType\":5125,\"count\":12,\"type\":\"SCALAR\"}]}"
        );
        // The document as the writer has always laid it out (padding spaces after it).
        assert_eq!(json.trim_end(), want);
        let bl = u32::from_le_bytes(b[20 + jl..24 + jl].try_into().unwrap()) as usize;
        assert_eq!(&b[24 + jl..28 + jl], b"BIN\0");
        assert_eq!(bl, 4 * 24 + 4 * 12);
        assert_eq!(28 + jl + bl, b.len());
    }

    #[test]
    fn ply_and_obj_counts() {
        let p = ply(&tetra());
        let text = String::from_utf8_lossy(&p[..p.len().min(400)]);
        assert!(text.contains("element vertex 4") && text.contains("element face 4"));
        let head = text.find("end_header\n").unwrap() + 11;
        assert_eq!(p.len(), head + 4 * 24 + 4 * 13);
        let o = String::from_utf8(obj(&tetra())).unwrap();
        assert_eq!(o.lines().filter(|l| l.starts_with("f ")).count(), 4);
        assert!(o.contains("f 1//1 3//3 2//2"));
    }

    #[test]
    fn unknown_extension_is_an_error() {
        let e = write_mesh(&tetra(), Path::new("/tmp/x.stl")).unwrap_err().to_string();
        assert!(e.contains("unknown mesh format `.stl`"), "{e}");
    }
}
