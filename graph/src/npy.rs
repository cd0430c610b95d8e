//! NumPy `.npy` files (format versions 1-3, little endian, C order): f32 / f16 / f64 and
//! integer arrays in, f32 arrays out (written through a temporary file and a rename).

use std::path::Path;

/// An array read from a .npy file.
#[derive(Clone, Debug, PartialEq)]
pub struct NpyArray {
    pub shape: Vec<usize>,
    /// Float arrays as f32.
    pub floats: Option<Vec<f32>>,
    /// Integer arrays as i64.
    pub ints: Option<Vec<i64>>,
}

fn field<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let at = header.find(&format!("'{key}'"))? + key.len() + 2;
    let rest = header[at..].trim_start().strip_prefix(':')?.trim_start();
    Some(rest)
}

/// Reads `path`; errors name the file.
pub fn read(path: &Path) -> Result<NpyArray, String> {
    let e = |what: String| format!("{}: {what}", path.display());
    let bytes = lasvk_engine::files::read_limited(path, MAX_NPY_BYTES).map_err(|x| e(x.to_string()))?;
    parse(&bytes).map_err(e)
}

/// Largest .npy file read (the largest input, a 64^3 batch of 16 grids, is 16 MiB).
pub const MAX_NPY_BYTES: u64 = 4 << 30;

/// Decodes the bytes of a .npy file; errors do not name the file.
pub fn parse(bytes: &[u8]) -> Result<NpyArray, String> {
    let e = |what: String| what;
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(e("not a .npy file".into()));
    }
    let (hlen, start) = match bytes[6] {
        1 => (usize::from(u16::from_le_bytes([bytes[8], bytes[9]])), 10),
        2 | 3 if bytes.len() >= 12 => (u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize, 12),
        v => return Err(e(format!("unsupported .npy version {v}"))),
    };
    let header = std::str::from_utf8(bytes.get(start..start + hlen).ok_or_else(|| e("truncated header".into()))?)
        .map_err(|_| e("bad header".into()))?;
    let descr = field(header, "descr").and_then(|r| r.split('\'').nth(1)).ok_or_else(|| e("no descr".into()))?;
    if field(header, "fortran_order").is_some_and(|r| r.starts_with("True")) {
        return Err(e("Fortran-ordered arrays are not supported (save with np.ascontiguousarray)".into()));
    }
    let shape_text = field(header, "shape")
        .and_then(|r| r.strip_prefix('('))
        .and_then(|r| r.split(')').next())
        .ok_or_else(|| e("no shape".into()))?;
    let shape: Vec<usize> = shape_text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().map_err(|_| e(format!("bad shape ({shape_text})"))))
        .collect::<Result<_, _>>()?;
    let n = shape
        .iter()
        .try_fold(1usize, |n, &d| n.checked_mul(d))
        .ok_or_else(|| e(format!("shape {shape:?} has more elements than memory can hold")))?;
    let data = &bytes[start + hlen..];
    let width = match descr {
        "<f4" | "<i4" | "<u4" => 4,
        "<f2" | "<i2" | "<u2" => 2,
        "<f8" | "<i8" | "<u8" => 8,
        "|u1" | "|i1" | "|b1" => 1,
        other => return Err(e(format!("unsupported dtype {other} (use little-endian float or int)"))),
    };
    if n.checked_mul(width).is_none_or(|size| data.len() < size) {
        return Err(e(format!("truncated: {} data bytes for shape {shape:?}", data.len())));
    }
    let c = |i: usize| &data[i * width..(i + 1) * width];
    let mut out = NpyArray { shape, floats: None, ints: None };
    match descr {
        "<f4" => out.floats = Some((0..n).map(|i| f32::from_le_bytes(c(i).try_into().unwrap())).collect()),
        "<f8" => out.floats = Some((0..n).map(|i| f64::from_le_bytes(c(i).try_into().unwrap()) as f32).collect()),
        "<f2" => {
            out.floats = Some(
                (0..n).map(|i| crate::checkpoint::f16_to_f32(u16::from_le_bytes(c(i).try_into().unwrap()))).collect(),
            )
        }
        "<i4" => out.ints = Some((0..n).map(|i| i64::from(i32::from_le_bytes(c(i).try_into().unwrap()))).collect()),
        "<u4" => out.ints = Some((0..n).map(|i| i64::from(u32::from_le_bytes(c(i).try_into().unwrap()))).collect()),
        "<i8" | "<u8" => out.ints = Some((0..n).map(|i| i64::from_le_bytes(c(i).try_into().unwrap())).collect()),
        "<i2" => out.ints = Some((0..n).map(|i| i64::from(i16::from_le_bytes(c(i).try_into().unwrap()))).collect()),
        "<u2" => out.ints = Some((0..n).map(|i| i64::from(u16::from_le_bytes(c(i).try_into().unwrap()))).collect()),
        _ => out.ints = Some(data[..n].iter().map(|&b| i64::from(b)).collect()),
    }
    Ok(out)
}

impl NpyArray {
    /// The values as f32, or an error naming `what` for integer arrays.
    /// The float values; NaN or Inf is an error (`what` names the input in messages).
    pub fn into_floats(self, what: &str) -> Result<(Vec<usize>, Vec<f32>), String> {
        let Some(f) = self.floats else { return Err(format!("{what} must be a float array")) };
        if let Some(i) = f.iter().position(|v| !v.is_finite()) {
            return Err(format!("{what}: element {i} is {} (inputs must be finite)", f[i]));
        }
        Ok((self.shape, f))
    }
}

/// Writes an f32 array.
pub fn write_f32(path: &Path, shape: &[usize], values: &[f32]) -> Result<(), String> {
    write_raw(path, "<f4", shape, values.iter().flat_map(|v| v.to_le_bytes()))
}

/// Writes an i32 array (leaf coordinates).
pub fn write_i32(path: &Path, shape: &[usize], values: &[i32]) -> Result<(), String> {
    write_raw(path, "<i4", shape, values.iter().flat_map(|v| v.to_le_bytes()))
}

/// A version-1 header for `descr` and `shape` (padded to 64 bytes), the data, through a
/// temporary file.
fn write_raw(path: &Path, descr: &str, shape: &[usize], data: impl Iterator<Item = u8>) -> Result<(), String> {
    let dims: Vec<String> = shape.iter().map(usize::to_string).collect();
    let shape_text = if dims.len() == 1 { format!("({},)", dims[0]) } else { format!("({})", dims.join(", ")) };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape_text}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    bytes.extend(data);
    lasvk_engine::files::write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_errors() {
        let dir = std::env::temp_dir().join(format!("lasvk-npy-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.npy");
        write_f32(&p, &[2, 3], &[1.0, 2.0, 3.0, 4.0, 5.0, -6.5]).unwrap();
        let a = read(&p).unwrap();
        assert_eq!(a.shape, vec![2, 3]);
        assert_eq!(a.floats.unwrap()[5], -6.5);
        std::fs::write(dir.join("b.npy"), b"hello").unwrap();
        assert!(read(&dir.join("b.npy")).unwrap_err().contains("not a .npy file"));
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(dir.join("c.npy"), &bytes[..bytes.len() - 4]).unwrap();
        assert!(read(&dir.join("c.npy")).unwrap_err().contains("truncated"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
