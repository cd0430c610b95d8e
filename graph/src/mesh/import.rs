//! Mesh files by extension, for `las-vk render` and `las-vk eval`: `.glb` / `.gltf` (every
//! triangle primitive of the default scene, node transforms applied), `.obj` (v / f lines,
//! polygons fanned) and `.ply` (ASCII or binary little endian; float or double x y z; face
//! lists). Normals are not read (renderers recompute them).

use std::path::Path;

use super::error::Malformed;
use super::{Error, Mesh};

/// Largest mesh file read.
pub const MAX_MESH_BYTES: u64 = 1 << 30;

/// Reads the triangles of a mesh file; errors name the file and what is wrong. A file
/// without a triangle is an error: nothing could be rendered or measured.
pub fn read_mesh(path: &Path) -> Result<Mesh, Error> {
    let bytes = lasvk_engine::files::read_limited(path, MAX_MESH_BYTES)
        .map_err(|source| Error::Read { path: path.to_path_buf(), source })?;
    decode_mesh(&bytes, path)
}

/// [`read_mesh`] on the bytes of the file at `path` (its extension picks the format; a
/// glTF file's external buffers are looked up beside it).
pub fn decode_mesh(bytes: &[u8], path: &Path) -> Result<Mesh, Error> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).unwrap_or_default();
    let fail = |e: Malformed| Error::Malformed { path: path.to_path_buf(), reason: e.0 };
    let mesh = match ext.as_str() {
        "glb" | "gltf" => super::gltf_import::read(bytes, path).map_err(fail)?,
        "obj" => obj(bytes).map_err(fail)?,
        "ply" => ply(bytes).map_err(fail)?,
        other => {
            return Err(Error::UnknownFormat {
                path: path.to_path_buf(),
                ext: other.to_string(),
                formats: ".glb, .gltf, .obj or .ply",
            })
        }
    };
    let n = mesh.positions.len();
    if let Some(t) = mesh.indices.iter().position(|t| t.iter().any(|&v| v as usize >= n)) {
        return Err(Error::FaceOutOfRange { path: path.to_path_buf(), face: t, vertices: n });
    }
    if mesh.positions.iter().flatten().any(|c| !c.is_finite()) {
        return Err(Error::NonFinite { path: path.to_path_buf() });
    }
    if mesh.indices.is_empty() {
        return Err(Error::NoTriangles { path: path.to_path_buf() });
    }
    Ok(mesh)
}

fn obj(bytes: &[u8]) -> Result<Mesh, Malformed> {
    let text = std::str::from_utf8(bytes).map_err(|_| Malformed::from("not a text OBJ file"))?;
    let mut mesh = Mesh::default();
    for (ln, line) in text.lines().enumerate() {
        let mut it = line.split_whitespace();
        let bad = || format!("line {}: cannot read `{line}`", ln + 1);
        match it.next() {
            Some("v") => {
                let c: Vec<f32> = it.take(3).map(|s| s.parse().map_err(|_| bad())).collect::<Result<_, _>>()?;
                if c.len() != 3 {
                    return Err(bad().into());
                }
                mesh.positions.push([c[0], c[1], c[2]]);
            }
            Some("f") => {
                let n = mesh.positions.len() as i64;
                let idx: Vec<u32> = it
                    .map(|s| {
                        let i: i64 = s.split('/').next().unwrap_or("").parse().map_err(|_| bad())?;
                        // Negative indices count back from the latest vertex (-1 is the last).
                        let i = if i < 0 { n + i } else { i - 1 };
                        u32::try_from(i).map_err(|_| format!("line {}: vertex index {s} is out of range", ln + 1))
                    })
                    .collect::<Result<_, _>>()?;
                if idx.len() < 3 {
                    return Err(bad().into());
                }
                for k in 1..idx.len() - 1 {
                    mesh.indices.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    Ok(mesh)
}

#[derive(Clone, Copy, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Result<Scalar, Malformed> {
        Ok(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return Err(format!("unknown PLY type `{s}`").into()),
        })
    }
    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
    fn read(self, b: &[u8]) -> f64 {
        match self {
            Scalar::I8 => f64::from(b[0] as i8),
            Scalar::U8 => f64::from(b[0]),
            Scalar::I16 => f64::from(i16::from_le_bytes([b[0], b[1]])),
            Scalar::U16 => f64::from(u16::from_le_bytes([b[0], b[1]])),
            Scalar::I32 => f64::from(i32::from_le_bytes(b[..4].try_into().unwrap())),
            Scalar::U32 => f64::from(u32::from_le_bytes(b[..4].try_into().unwrap())),
            Scalar::F32 => f64::from(f32::from_le_bytes(b[..4].try_into().unwrap())),
            Scalar::F64 => f64::from_le_bytes(b[..8].try_into().unwrap()),
        }
    }
}

/// A property: a scalar, or a list (count type, item type).
struct Property {
    name: String,
    kind: Scalar,
    list: Option<Scalar>,
}

struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

/// Values of one element record from either encoding.
trait Values {
    fn next(&mut self, kind: Scalar) -> Result<f64, Malformed>;
}

struct Ascii<'a>(std::str::SplitAsciiWhitespace<'a>);
impl Values for Ascii<'_> {
    fn next(&mut self, _: Scalar) -> Result<f64, Malformed> {
        self.0.next().ok_or("the data ends early")?.parse().map_err(|_| "a value is not a number".into())
    }
}

struct Binary<'a>(&'a [u8]);
impl Values for Binary<'_> {
    fn next(&mut self, kind: Scalar) -> Result<f64, Malformed> {
        let n = kind.size();
        if self.0.len() < n {
            return Err("truncated: the data ends early".into());
        }
        let v = kind.read(self.0);
        self.0 = &self.0[n..];
        Ok(v)
    }
}

/// A whole number from 0 to u32::MAX (a negative or fractional index is an error, not 0).
fn index(v: f64) -> Option<u32> {
    (v >= 0.0 && v <= f64::from(u32::MAX) && v.fract() == 0.0).then_some(v as u32)
}

fn ply(bytes: &[u8]) -> Result<Mesh, Malformed> {
    let end = bytes.windows(11).position(|w| w == b"end_header\n").ok_or("not a PLY file (no end_header)")? + 11;
    let header = std::str::from_utf8(&bytes[..end]).map_err(|_| Malformed::from("PLY header is not text"))?;
    let mut lines = header.lines();
    if lines.next() != Some("ply") {
        return Err("not a PLY file".into());
    }
    let mut binary = false;
    let mut elements: Vec<Element> = Vec::new();
    for line in lines {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["format", "ascii", _] => binary = false,
            ["format", "binary_little_endian", _] => binary = true,
            ["format", f, _] => {
                return Err(format!("PLY format `{f}` is not supported (ascii or binary_little_endian)").into())
            }
            ["element", name, count] => elements.push(Element {
                name: name.to_string(),
                count: count.parse().map_err(|_| format!("bad element count `{count}`"))?,
                props: Vec::new(),
            }),
            ["property", "list", c, t, name] => elements
                .last_mut()
                .ok_or("property before element")?
                .props
                .push(Property { name: name.to_string(), kind: Scalar::parse(t)?, list: Some(Scalar::parse(c)?) }),
            ["property", t, name] => elements.last_mut().ok_or("property before element")?.props.push(Property {
                name: name.to_string(),
                kind: Scalar::parse(t)?,
                list: None,
            }),
            _ => {}
        }
    }
    let body = &bytes[end..];
    let mut ascii;
    let mut bin;
    let values: &mut dyn Values = if binary {
        bin = Binary(body);
        &mut bin
    } else {
        ascii = Ascii(
            std::str::from_utf8(body)
                .map_err(|_| Malformed::from("PLY ASCII data is not text"))?
                .split_ascii_whitespace(),
        );
        &mut ascii
    };
    let mut mesh = Mesh::default();
    for el in &elements {
        // Every record takes at least one byte, so a larger count cannot be real.
        if el.count > body.len() {
            return Err(format!(
                "element `{}` claims {} records, more than the file's {} data bytes",
                el.name,
                el.count,
                body.len()
            )
            .into());
        }
        for _ in 0..el.count {
            let mut xyz = [0f32; 3];
            for p in &el.props {
                match p.list {
                    Some(count_kind) => {
                        let n = index(values.next(count_kind)?).ok_or("a list length is not a count")? as usize;
                        let idx: Vec<u32> = (0..n)
                            .map(|_| {
                                let v = values.next(p.kind)?;
                                index(v).ok_or_else(|| format!("face index {v} is not a vertex index").into())
                            })
                            .collect::<Result<_, Malformed>>()?;
                        if el.name == "face" && n >= 3 && (p.name == "vertex_indices" || p.name == "vertex_index") {
                            for k in 1..n - 1 {
                                mesh.indices.push([idx[0], idx[k], idx[k + 1]]);
                            }
                        }
                    }
                    None => {
                        let v = values.next(p.kind)? as f32;
                        if let Some(d) = ["x", "y", "z"].iter().position(|&c| c == p.name) {
                            xyz[d] = v;
                        }
                    }
                }
            }
            if el.name == "vertex" {
                mesh.positions.push(xyz);
            }
        }
    }
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::export::write_mesh;

    fn tetra() -> Mesh {
        Mesh {
            positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.5, 0.0], [0.0, 0.0, -2.25]],
            normals: vec![[0.0, 0.0, 1.0]; 4],
            indices: vec![[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]],
        }
    }

    #[test]
    fn round_trips_every_format() {
        let dir = std::env::temp_dir().join(format!("lasvk-import-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for ext in ["glb", "obj", "ply"] {
            let path = dir.join(format!("t.{ext}"));
            write_mesh(&tetra(), &path).unwrap();
            let m = read_mesh(&path).unwrap();
            assert_eq!((m.positions, m.indices), (tetra().positions, tetra().indices), "{ext}");
        }
        std::fs::write(dir.join("q.obj"), "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1/1 2/2 3/3 -1\n").unwrap();
        assert_eq!(
            read_mesh(&dir.join("q.obj")).unwrap().indices,
            vec![[0, 1, 2], [0, 2, 3]],
            "quad fanned, negative index"
        );
        std::fs::write(dir.join("a.ply"), "ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n").unwrap();
        assert_eq!(read_mesh(&dir.join("a.ply")).unwrap().indices, vec![[0, 1, 2]]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_files_are_named() {
        let dir = std::env::temp_dir().join(format!("lasvk-import-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let cases = [
            ("f.obj", &b"v 0 0 0\nf 1 2 3\n"[..], "face 0 refers to a vertex beyond the 1 vertices"),
            ("g.obj", b"v 0 zero 0\n", "line 1"),
            (
                "t.ply",
                b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nend_header\n\0\0",
                "truncated",
            ),
            ("n.ply", b"plx\n", "no end_header"),
            ("x.glb", b"glTF garbage", "not a readable glTF file"),
            ("m.stl", b"solid", "unknown mesh format"),
        ];
        for (name, bytes, want) in cases {
            std::fs::write(dir.join(name), bytes).unwrap();
            let e = read_mesh(&dir.join(name)).unwrap_err().to_string();
            assert!(e.contains(name) && e.contains(want), "{name}: {e}");
        }
        assert!(read_mesh(&dir.join("missing.obj")).unwrap_err().to_string().contains("missing.obj"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
