//! A minimal reader for the zip archives `torch.save` writes: stored (uncompressed) entries,
//! zip64 sizes and offsets. Entries are located through the central directory; their data is
//! returned as slices of the file bytes.

use std::collections::BTreeMap;

use super::CheckpointError as E;

/// Entry name -> byte range of its data in the archive.
pub struct ZipIndex {
    entries: BTreeMap<String, (usize, usize)>,
}

fn u16_at(b: &[u8], at: usize) -> Result<u16, E> {
    b.get(at..at + 2).map(|s| u16::from_le_bytes([s[0], s[1]])).ok_or(E::Truncated("zip header"))
}

fn u32_at(b: &[u8], at: usize) -> Result<u32, E> {
    b.get(at..at + 4).map(|s| u32::from_le_bytes(s.try_into().unwrap())).ok_or(E::Truncated("zip header"))
}

fn u64_at(b: &[u8], at: usize) -> Result<u64, E> {
    b.get(at..at + 8).map(|s| u64::from_le_bytes(s.try_into().unwrap())).ok_or(E::Truncated("zip header"))
}

impl ZipIndex {
    /// Reads the central directory of `bytes`.
    pub fn new(bytes: &[u8]) -> Result<Self, E> {
        if bytes.len() < 22 || &bytes[..4] != b"PK\x03\x04" {
            return Err(E::Format("not a zip archive (PyTorch checkpoints since 1.6 are zip files)".into()));
        }
        // End of central directory: the last "PK\x05\x06" within the final 64 KiB + 22 bytes.
        let search_from = bytes.len().saturating_sub(65_557);
        let eocd = (search_from..=bytes.len() - 22)
            .rev()
            .find(|&i| &bytes[i..i + 4] == b"PK\x05\x06")
            .ok_or(E::Truncated("zip end-of-directory record"))?;
        let mut count = u64::from(u16_at(bytes, eocd + 10)?);
        let mut dir = u64::from(u32_at(bytes, eocd + 16)?);
        // Zip64: a locator right before the EOCD points at the zip64 EOCD record.
        if eocd >= 20 && &bytes[eocd - 20..eocd - 16] == b"PK\x06\x07" {
            let rec = u64_at(bytes, eocd - 20 + 8)? as usize;
            if bytes.get(rec..rec + 4) != Some(b"PK\x06\x06") {
                return Err(E::Format("bad zip64 end-of-directory record".into()));
            }
            count = u64_at(bytes, rec + 32)?;
            dir = u64_at(bytes, rec + 48)?;
        }
        let mut entries = BTreeMap::new();
        let mut at = dir as usize;
        for _ in 0..count {
            if u32_at(bytes, at)? != 0x0201_4b50 {
                return Err(E::Format(format!("bad zip central directory entry at byte {at}")));
            }
            let method = u16_at(bytes, at + 10)?;
            let mut csize = u64::from(u32_at(bytes, at + 20)?);
            let mut usize_ = u64::from(u32_at(bytes, at + 24)?);
            let name_len = usize::from(u16_at(bytes, at + 28)?);
            let extra_len = usize::from(u16_at(bytes, at + 30)?);
            let comment_len = usize::from(u16_at(bytes, at + 32)?);
            let mut local = u64::from(u32_at(bytes, at + 42)?);
            let name = bytes.get(at + 46..at + 46 + name_len).ok_or(E::Truncated("zip entry name"))?;
            let name = String::from_utf8_lossy(name).into_owned();
            // Zip64 extra field: the 0xFFFFFFFF fields, in order.
            let mut e = at + 46 + name_len;
            let extra_end = e + extra_len;
            while e + 4 <= extra_end {
                let (id, len) = (u16_at(bytes, e)?, usize::from(u16_at(bytes, e + 2)?));
                if id == 1 {
                    let mut p = e + 4;
                    for field in [&mut usize_, &mut csize, &mut local] {
                        if *field == 0xFFFF_FFFF {
                            *field = u64_at(bytes, p)?;
                            p += 8;
                        }
                    }
                }
                e += 4 + len;
            }
            if method != 0 {
                return Err(E::Format(format!(
                    "zip entry `{name}` is compressed (method {method}); torch.save stores entries"
                )));
            }
            if csize != usize_ {
                return Err(E::Format(format!("zip entry `{name}`: stored sizes differ")));
            }
            let l = local as usize;
            if u32_at(bytes, l)? != 0x0403_4b50 {
                return Err(E::Format(format!("zip entry `{name}`: bad local header")));
            }
            let start = l + 30 + usize::from(u16_at(bytes, l + 26)?) + usize::from(u16_at(bytes, l + 28)?);
            let end = start + csize as usize;
            if end > bytes.len() {
                return Err(E::Truncated("zip entry data"));
            }
            entries.insert(name, (start, end));
            at += 46 + name_len + extra_len + comment_len;
        }
        Ok(ZipIndex { entries })
    }

    /// The archive folder: the part of `…/data.pkl` before `data.pkl`.
    pub fn root(&self) -> Option<String> {
        self.entries.keys().find_map(|n| n.strip_suffix("data.pkl").map(str::to_string))
    }

    pub fn get(&self, name: &str) -> Option<(usize, usize)> {
        self.entries.get(name).copied()
    }
}
