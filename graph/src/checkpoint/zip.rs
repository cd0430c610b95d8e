//! A minimal reader for the zip archives `torch.save` writes: stored (uncompressed) entries,
//! zip64 sizes and offsets. Entries are located through the central directory; their data is
//! returned as slices of the file bytes after its CRC-32 is checked.
//!
//! Hand-written because torch.save's layout is tiny and every field must be checked against
//! the file: each offset and size is validated with checked arithmetic before it is used.

use std::cell::RefCell;
use std::collections::{BTreeMap, BTreeSet};

use super::CheckpointError as E;

/// Where one entry's data lies, and its recorded checksum.
#[derive(Clone, Copy)]
struct Entry {
    start: usize,
    end: usize,
    crc32: u32,
}

/// Entry name -> its data in the archive.
pub struct ZipIndex {
    entries: BTreeMap<String, Entry>,
    /// Entries whose CRC-32 has been checked.
    verified: RefCell<BTreeSet<String>>,
}

/// `n` bytes at `at`, or a truncation error naming `what`.
fn field<'a>(b: &'a [u8], at: usize, n: usize, what: &'static str) -> Result<&'a [u8], E> {
    at.checked_add(n).and_then(|end| b.get(at..end)).ok_or(E::Truncated(what))
}

fn u16_at(b: &[u8], at: usize) -> Result<u16, E> {
    field(b, at, 2, "zip header").map(|s| u16::from_le_bytes([s[0], s[1]]))
}

fn u32_at(b: &[u8], at: usize) -> Result<u32, E> {
    field(b, at, 4, "zip header").map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
}

fn u64_at(b: &[u8], at: usize) -> Result<u64, E> {
    let s = field(b, at, 8, "zip header")?;
    Ok(u64::from_le_bytes(std::array::from_fn(|i| s[i])))
}

/// A 64-bit offset or size that must lie within a file of `len` bytes.
fn within(v: u64, len: usize, what: &str) -> Result<usize, E> {
    match usize::try_from(v) {
        Ok(v) if v <= len => Ok(v),
        _ => Err(E::Format(format!("zip {what} {v} lies beyond the end of the {len}-byte file"))),
    }
}

impl ZipIndex {
    /// Reads the central directory of `bytes`.
    pub fn new(bytes: &[u8]) -> Result<Self, E> {
        let len = bytes.len();
        if len < 22 || &bytes[..4] != b"PK\x03\x04" {
            return Err(E::Format("not a zip archive (PyTorch checkpoints since 1.6 are zip files)".into()));
        }
        // End of central directory: the last "PK\x05\x06" within the final 64 KiB + 22 bytes.
        let search_from = len.saturating_sub(65_557);
        let eocd = (search_from..=len - 22)
            .rev()
            .find(|&i| &bytes[i..i + 4] == b"PK\x05\x06")
            .ok_or(E::Truncated("zip end-of-directory record"))?;
        let mut count = u64::from(u16_at(bytes, eocd + 10)?);
        let mut dir = u64::from(u32_at(bytes, eocd + 16)?);
        // Zip64: a locator right before the EOCD points at the zip64 EOCD record.
        if eocd >= 20 && &bytes[eocd - 20..eocd - 16] == b"PK\x06\x07" {
            let rec = within(u64_at(bytes, eocd - 20 + 8)?, len, "zip64 record offset")?;
            if field(bytes, rec, 4, "zip64 end-of-directory record")? != b"PK\x06\x06" {
                return Err(E::Format("bad zip64 end-of-directory record".into()));
            }
            count = u64_at(bytes, rec + 32)?;
            dir = u64_at(bytes, rec + 48)?;
        }
        let mut at = within(dir, len, "central directory offset")?;
        // Each directory record takes at least 46 bytes, so the count is bounded by the file.
        if count > ((len - at) / 46) as u64 {
            return Err(E::Format(format!("zip directory claims {count} entries, more than the file can hold")));
        }
        let mut entries = BTreeMap::new();
        for _ in 0..count {
            let (name, entry, next) = Self::record(bytes, at)?;
            entries.insert(name, entry);
            at = next;
        }
        Ok(ZipIndex { entries, verified: RefCell::default() })
    }

    /// The central directory record at `at`: name, data location, offset of the next record.
    fn record(bytes: &[u8], at: usize) -> Result<(String, Entry, usize), E> {
        let len = bytes.len();
        if u32_at(bytes, at)? != 0x0201_4b50 {
            return Err(E::Format(format!("bad zip central directory entry at byte {at}")));
        }
        let method = u16_at(bytes, at + 10)?;
        let crc32 = u32_at(bytes, at + 16)?;
        let mut csize = u64::from(u32_at(bytes, at + 20)?);
        let mut usize_ = u64::from(u32_at(bytes, at + 24)?);
        let name_len = usize::from(u16_at(bytes, at + 28)?);
        let extra_len = usize::from(u16_at(bytes, at + 30)?);
        let comment_len = usize::from(u16_at(bytes, at + 32)?);
        let mut local = u64::from(u32_at(bytes, at + 42)?);
        let name = field(bytes, at + 46, name_len, "zip entry name")?;
        let name = String::from_utf8_lossy(name).into_owned();
        // Zip64 extra field: the 0xFFFFFFFF fields, in order.
        let mut e = at + 46 + name_len;
        let extra_end = e + extra_len;
        field(bytes, e, extra_len, "zip extra field")?;
        while e + 4 <= extra_end {
            let (id, size) = (u16_at(bytes, e)?, usize::from(u16_at(bytes, e + 2)?));
            if e + 4 + size > extra_end {
                return Err(E::Format(format!("zip entry `{name}`: extra field overruns its record")));
            }
            if id == 1 {
                let mut p = e + 4;
                for f in [&mut usize_, &mut csize, &mut local] {
                    if *f == 0xFFFF_FFFF {
                        if p + 8 > e + 4 + size {
                            return Err(E::Format(format!("zip entry `{name}`: zip64 field missing")));
                        }
                        *f = u64_at(bytes, p)?;
                        p += 8;
                    }
                }
            }
            e += 4 + size;
        }
        if method != 0 {
            return Err(E::Format(format!(
                "zip entry `{name}` is compressed (method {method}); torch.save stores entries"
            )));
        }
        if csize != usize_ {
            return Err(E::Format(format!("zip entry `{name}`: stored sizes differ")));
        }
        let l = within(local, len, "local header offset")?;
        if u32_at(bytes, l)? != 0x0403_4b50 {
            return Err(E::Format(format!("zip entry `{name}`: bad local header")));
        }
        let start = l + 30 + usize::from(u16_at(bytes, l + 26)?) + usize::from(u16_at(bytes, l + 28)?);
        let end = usize::try_from(csize).ok().and_then(|s| start.checked_add(s)).filter(|&end| end <= len);
        let Some(end) = end else {
            return Err(E::Format(format!(
                "zip entry `{name}`: {csize} bytes at byte {start} run past the end of the {len}-byte file (truncated?)"
            )));
        };
        Ok((name, Entry { start, end, crc32 }, extra_end + comment_len))
    }

    /// The archive folder: the part of `…/data.pkl` before `data.pkl`.
    pub fn root(&self) -> Option<String> {
        self.entries.keys().find_map(|n| n.strip_suffix("data.pkl").map(str::to_string))
    }

    /// The data of entry `name` (`None` if absent), after checking its CRC-32.
    pub fn read<'a>(&self, bytes: &'a [u8], name: &str) -> Result<Option<&'a [u8]>, E> {
        let Some(entry) = self.entries.get(name) else { return Ok(None) };
        let data = &bytes[entry.start..entry.end];
        if !self.verified.borrow().contains(name) {
            let actual = crc32fast::hash(data);
            if actual != entry.crc32 {
                return Err(E::Format(format!(
                    "zip entry `{name}` is damaged: CRC-32 {actual:08x}, the archive records {:08x}",
                    entry.crc32
                )));
            }
            self.verified.borrow_mut().insert(name.to_string());
        }
        Ok(Some(data))
    }
}
