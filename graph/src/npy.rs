//! NumPy `.npy` files (format versions 1-3): f16 / f32 / f64, integer and bool arrays in either
//! byte order and in C or Fortran order in, f32 and i32 arrays out (written through a
//! temporary file and a rename). The header is a Python dict literal, parsed here as one
//! (`header`): exactly the keys `descr`, `fortran_order` and `shape`, each once.

use std::path::Path;

mod error;
mod header;

pub use error::Error;

use header::{Dtype, Header, Kind};

/// An array read from a .npy file, in C order.
#[derive(Clone, Debug, PartialEq)]
pub struct NpyArray {
    pub shape: Vec<usize>,
    /// Float arrays as f32.
    pub floats: Option<Vec<f32>>,
    /// Integer and bool arrays as i64.
    pub ints: Option<Vec<i64>>,
}

/// Reads `path`; errors name the file.
pub fn read(path: &Path) -> Result<NpyArray, Error> {
    let bytes = lasvk_engine::files::read_limited(path, MAX_NPY_BYTES)
        .map_err(|source| Error::Read { path: path.to_path_buf(), source })?;
    parse(&bytes).map_err(|e| Error::InFile { path: path.to_path_buf(), error: Box::new(e) })
}

/// Largest .npy file read (the largest input, a 64^3 batch of 16 grids, is 16 MiB).
pub const MAX_NPY_BYTES: u64 = 4 << 30;

/// Decodes the bytes of a .npy file; errors do not name the file.
pub fn parse(bytes: &[u8]) -> Result<NpyArray, Error> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(Error::NotNpy);
    }
    let (header_len, start) = match (bytes[6], bytes[7]) {
        (1, 0) => (usize::from(u16::from_le_bytes([bytes[8], bytes[9]])), 10usize),
        (2 | 3, 0) if bytes.len() >= 12 => (u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize, 12),
        (major, minor) => return Err(Error::Version { major, minor }),
    };
    let text = start
        .checked_add(header_len)
        .and_then(|end| bytes.get(start..end))
        .ok_or(Error::TruncatedHeader { declared: header_len })?;
    let text = std::str::from_utf8(text).map_err(|_| Error::HeaderNotText)?;
    let Header { dtype, fortran_order, shape } = header::parse(text).map_err(|e| Error::Header(e.0))?;
    let n = shape
        .iter()
        .try_fold(1usize, |n, &d| n.checked_mul(d))
        .ok_or_else(|| Error::TooManyElements { shape: shape.clone() })?;
    let data = &bytes[start + header_len..];
    let size = n.checked_mul(dtype.width).ok_or_else(|| Error::TooLarge { shape: shape.clone() })?;
    if data.len() < size {
        return Err(Error::TruncatedData { bytes: data.len(), shape, descr: dtype.descr });
    }
    if data.len() > size {
        return Err(Error::TrailingData { extra: data.len() - size, shape, descr: dtype.descr });
    }
    let order = if fortran_order { fortran_to_c(&shape) } else { Vec::new() };
    // Element `i` in C order: the file's element `order[i]` for Fortran-ordered arrays.
    let at = |i: usize| {
        let j = if fortran_order { order[i] } else { i };
        &data[j * dtype.width..(j + 1) * dtype.width]
    };
    let mut out = NpyArray { shape, floats: None, ints: None };
    match dtype.kind {
        Kind::Float => out.floats = Some((0..n).map(|i| dtype.float(at(i))).collect()),
        Kind::Signed | Kind::Unsigned | Kind::Bool => {
            out.ints = Some((0..n).map(|i| dtype.int(at(i))).collect::<Result<_, _>>()?)
        }
    }
    Ok(out)
}

/// For each C-order index of `shape`, the Fortran-order (first axis fastest) index of the
/// same element.
fn fortran_to_c(shape: &[usize]) -> Vec<usize> {
    let n: usize = shape.iter().product();
    let mut fortran_stride = vec![1usize; shape.len()];
    for d in 1..shape.len() {
        fortran_stride[d] = fortran_stride[d - 1] * shape[d - 1];
    }
    let mut index = vec![0usize; shape.len()];
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        out.push(index.iter().zip(&fortran_stride).map(|(i, s)| i * s).sum());
        for d in (0..shape.len()).rev() {
            index[d] += 1;
            if index[d] < shape[d] {
                break;
            }
            index[d] = 0;
        }
    }
    out
}

impl Dtype {
    fn float(&self, b: &[u8]) -> f32 {
        let le = self.little_endian;
        match self.width {
            2 => lasvk_engine::half::f16_to_f32(if le {
                u16::from_le_bytes([b[0], b[1]])
            } else {
                u16::from_be_bytes([b[0], b[1]])
            }),
            4 => {
                let a = b.try_into().unwrap();
                if le {
                    f32::from_le_bytes(a)
                } else {
                    f32::from_be_bytes(a)
                }
            }
            _ => {
                let a = b.try_into().unwrap();
                (if le { f64::from_le_bytes(a) } else { f64::from_be_bytes(a) }) as f32
            }
        }
    }

    fn int(&self, b: &[u8]) -> Result<i64, Error> {
        let mut wide = [0u8; 8];
        if self.little_endian {
            wide[..b.len()].copy_from_slice(b);
        } else {
            wide[..b.len()].iter_mut().zip(b.iter().rev()).for_each(|(w, v)| *w = *v);
        }
        let raw = u64::from_le_bytes(wide);
        let bits = 8 * self.width as u32;
        Ok(match self.kind {
            Kind::Bool if raw > 1 => return Err(Error::BoolByte { value: raw }),
            // Sign-extend from the element's width.
            Kind::Signed => ((raw << (64 - bits)) as i64) >> (64 - bits),
            _ => i64::try_from(raw).map_err(|_| Error::IntRange { descr: self.descr.clone(), value: raw })?,
        })
    }
}

impl NpyArray {
    /// The values as f32, or an error naming `what` for integer arrays.
    /// The float values; NaN or Inf is an error (`what` names the input in messages).
    pub fn into_floats(self, what: &str) -> Result<(Vec<usize>, Vec<f32>), Error> {
        let Some(f) = self.floats else { return Err(Error::NotFloat { what: what.to_string() }) };
        if let Some(index) = f.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite { what: what.to_string(), index, value: f[index] });
        }
        Ok((self.shape, f))
    }
}

/// Writes an f32 array.
pub fn write_f32(path: &Path, shape: &[usize], values: &[f32]) -> Result<(), Error> {
    write_raw(path, "<f4", shape, values.iter().flat_map(|v| v.to_le_bytes()))
}

/// Writes an i32 array (leaf coordinates).
pub fn write_i32(path: &Path, shape: &[usize], values: &[i32]) -> Result<(), Error> {
    write_raw(path, "<i4", shape, values.iter().flat_map(|v| v.to_le_bytes()))
}

/// A version-1 header for `descr` and `shape` as numpy writes it (padded to a multiple of 64
/// bytes), then the data, through a temporary file.
fn write_raw(path: &Path, descr: &str, shape: &[usize], data: impl Iterator<Item = u8>) -> Result<(), Error> {
    let dims: Vec<String> = shape.iter().map(usize::to_string).collect();
    let shape_text = if dims.len() == 1 { format!("({},)", dims[0]) } else { format!("({})", dims.join(", ")) };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape_text}, }}");
    // numpy leaves room for the first dimension to grow to 21 digits (so a header can be
    // rewritten in place); doing the same makes the files equal numpy's byte for byte.
    if let Some(first) = dims.first() {
        header.extend(std::iter::repeat_n(' ', 21usize.saturating_sub(first.len())));
    }
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    bytes.extend(data);
    Ok(lasvk_engine::files::write_atomic(path, &bytes)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A file of `tests/fixtures/npy/` (written by numpy: tools/fixtures/make_npy_fixtures.py).
    fn fixture(name: &str) -> Vec<u8> {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/npy").join(name);
        std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
    }

    /// The values the fixture script writes at C-order index i.
    fn expected_float(i: usize) -> f32 {
        (i as f32 - 2.5) / 4.0
    }
    fn expected_int(code: &str, i: usize) -> i64 {
        match &code[..1] {
            "i" => i as i64 - 3,
            "b" => i as i64 % 2,
            _ => i as i64,
        }
    }

    #[test]
    fn numpy_files_of_every_dtype_and_order() {
        for code in ["f2", "f4", "f8", "i1", "i2", "i4", "i8", "u1", "u2", "u4", "u8", "b1"] {
            for (name, shape) in
                [(format!("c_{code}_2x3.npy"), vec![2, 3]), (format!("fortran_{code}_2x3x2.npy"), vec![2, 3, 2])]
            {
                let a = parse(&fixture(&name)).unwrap_or_else(|e| panic!("{name}: {e}"));
                assert_eq!(a.shape, shape, "{name}");
                let n = shape.iter().product::<usize>();
                if code.starts_with('f') {
                    let want: Vec<f32> = (0..n).map(expected_float).collect();
                    assert_eq!(a.floats.as_deref(), Some(&want[..]), "{name}");
                    assert!(a.ints.is_none());
                } else {
                    let want: Vec<i64> = (0..n).map(|i| expected_int(code, i)).collect();
                    assert_eq!(a.ints.as_deref(), Some(&want[..]), "{name}");
                }
            }
        }
        let floats = |name: &str| parse(&fixture(name)).unwrap().floats.unwrap();
        let six: Vec<f32> = (0..6).map(expected_float).collect();
        for name in ["big_f4_2x3.npy", "v2_f4_2x3.npy", "v3_f4_2x3.npy"] {
            assert_eq!(floats(name), six, "{name}");
        }
        assert_eq!(parse(&fixture("big_i8_3.npy")).unwrap().ints.unwrap(), vec![-3, -2, -1]);
        let scalar = parse(&fixture("scalar_f4.npy")).unwrap();
        assert_eq!((scalar.shape, scalar.floats.unwrap()), (vec![], vec![-0.625]));
        let empty = parse(&fixture("empty_f4_0x3.npy")).unwrap();
        assert_eq!((empty.shape, empty.floats.unwrap()), (vec![0, 3], vec![]));
        assert_eq!(floats("long_f8_7.npy"), (0..7).map(expected_float).collect::<Vec<_>>());
    }

    #[test]
    fn unsupported_numpy_files_are_refused_by_name() {
        for (name, want) in [
            ("u8_large.npy", "beyond the i64 range"),
            ("structured.npy", "structured arrays"),
            ("complex_c8.npy", "unsupported dtype <c8"),
        ] {
            let e = parse(&fixture(name)).unwrap_err().to_string();
            assert!(e.contains(want), "{name}: {e}");
        }
    }

    #[test]
    fn written_files_equal_numpys_byte_for_byte() {
        let dir = std::env::temp_dir().join(format!("lasvk-npy-w-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f: Vec<f32> = (0..6).map(expected_float).collect();
        write_f32(&dir.join("f.npy"), &[2, 3], &f).unwrap();
        assert_eq!(std::fs::read(dir.join("f.npy")).unwrap(), fixture("c_f4_2x3.npy"));
        let i: Vec<i32> = (0..16).map(|i| i - 3).collect();
        write_i32(&dir.join("i.npy"), &[4, 4], &i).unwrap();
        assert_eq!(std::fs::read(dir.join("i.npy")).unwrap(), fixture("c_i4_4x4.npy"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn round_trip_and_errors() {
        let dir = std::env::temp_dir().join(format!("lasvk-npy-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.npy");
        write_f32(&p, &[2, 3], &[1.0, 2.0, 3.0, 4.0, 5.0, -6.5]).unwrap();
        let a = read(&p).unwrap();
        assert_eq!(a.shape, vec![2, 3]);
        assert_eq!(a.floats.unwrap()[5], -6.5);
        write_f32(&p, &[1], &[0.5]).unwrap();
        assert_eq!(read(&p).unwrap().shape, vec![1]);
        std::fs::write(dir.join("b.npy"), b"hello").unwrap();
        assert!(read(&dir.join("b.npy")).unwrap_err().to_string().contains("not a .npy file"));
        let bytes = fixture("c_f4_2x3.npy");
        let cut = |n: usize| parse(&bytes[..bytes.len() - n]).unwrap_err().to_string();
        assert!(cut(4).contains("truncated"), "{}", cut(4));
        assert!(cut(bytes.len() - 20).contains("truncated header"), "{}", cut(bytes.len() - 20));
        let mut extra = bytes.clone();
        extra.push(0);
        assert!(parse(&extra).unwrap_err().to_string().contains("1 bytes after the data"));
        let mut v4 = bytes.clone();
        v4[6] = 4;
        assert!(parse(&v4).unwrap_err().to_string().contains("unsupported .npy version 4.0"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
