//! Reading and writing user files safely: only regular files are read, never more than a
//! stated limit (a device file or a file that keeps growing cannot exhaust memory), and
//! outputs go through a temporary file beside the target that a guard removes on every path
//! that does not end in the final rename.

use std::io::{self, Read};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Binary byte counts as the messages show them (`4 GiB`, `512 MiB`, `1000 bytes`).
pub fn format_bytes(n: u64) -> String {
    match n {
        n if n >= 1 << 30 && n % (1 << 30) == 0 => format!("{} GiB", n >> 30),
        n if n >= 1 << 20 && n % (1 << 20) == 0 => format!("{} MiB", n >> 20),
        n if n >= 1 << 10 && n % (1 << 10) == 0 => format!("{} KiB", n >> 10),
        n => format!("{n} bytes"),
    }
}

/// The whole content of the regular file `path`, refused beyond `max` bytes. Errors do not
/// name the path (callers add it).
pub fn read_limited(path: &Path, max: u64) -> io::Result<Vec<u8>> {
    // Checked before opening: opening a FIFO would block until a writer appears.
    if !std::fs::metadata(path)?.is_file() {
        return Err(io::Error::new(io::ErrorKind::InvalidInput, "not a regular file"));
    }
    let file = std::fs::File::open(path)?;
    let meta = file.metadata()?;
    if !meta.is_file() {
        return Err(io::Error::new(io::ErrorKind::InvalidInput, "not a regular file"));
    }
    let too_big =
        || io::Error::new(io::ErrorKind::InvalidData, format!("larger than the {} accepted", format_bytes(max)));
    if meta.len() > max {
        return Err(too_big());
    }
    let mut bytes = Vec::new();
    bytes.try_reserve_exact(meta.len() as usize).map_err(|_| io::Error::from(io::ErrorKind::OutOfMemory))?;
    // `take` bounds a file that grows while it is read.
    file.take(max + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max {
        return Err(too_big());
    }
    Ok(bytes)
}

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// A temporary file beside an output (`<file>.<pid>.<n>.partial`: unique per process and
/// call, so concurrent runs never share one), removed when dropped unless committed.
pub struct TempFile {
    tmp: PathBuf,
    target: PathBuf,
    committed: bool,
}

impl TempFile {
    /// Reserves the temporary name for `target` (nothing is created yet).
    pub fn new(target: &Path) -> Self {
        let n = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
        let mut tmp = target.as_os_str().to_owned();
        tmp.push(format!(".{}.{n}.partial", std::process::id()));
        TempFile { tmp: PathBuf::from(tmp), target: target.to_path_buf(), committed: false }
    }

    /// The temporary path to write to.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Renames the temporary file onto the target.
    pub fn commit(mut self) -> io::Result<()> {
        std::fs::rename(&self.tmp, &self.target)?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// An I/O error on a named file; displays as `<path>: <error>`.
#[derive(Debug)]
pub struct FileError {
    pub path: PathBuf,
    pub source: io::Error,
}

impl FileError {
    pub fn new(path: &Path, source: io::Error) -> Self {
        FileError { path: path.to_path_buf(), source }
    }
}

impl std::fmt::Display for FileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.source)
    }
}

impl std::error::Error for FileError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.source)
    }
}

/// Writes `bytes` to `path` through a [`TempFile`]; errors name the file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), FileError> {
    let tmp = TempFile::new(path);
    std::fs::write(tmp.path(), bytes).map_err(|e| FileError::new(path, e))?;
    tmp.commit().map_err(|e| FileError::new(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn device_files_and_oversized_files_are_refused() {
        let e = read_limited(Path::new("/dev/zero"), 1 << 20).unwrap_err();
        assert_eq!(e.to_string(), "not a regular file");
        let dir = std::env::temp_dir().join(format!("lasvk-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("f.bin");
        std::fs::write(&p, [7u8; 2048]).unwrap();
        assert!(read_limited(&p, 1024).unwrap_err().to_string().contains("larger than the 1 KiB"));
        assert_eq!(read_limited(&p, 2048).unwrap().len(), 2048);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn temporary_files_are_unique_and_removed_on_failure() {
        let dir = std::env::temp_dir().join(format!("lasvk-tmp-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let target = dir.join("out.bin");
        let (a, b) = (TempFile::new(&target), TempFile::new(&target));
        assert_ne!(a.path(), b.path());
        std::fs::write(a.path(), b"x").unwrap();
        drop(a);
        // A rename onto a directory fails: the temporary file must go too.
        std::fs::create_dir_all(dir.join("d")).unwrap();
        std::fs::write(dir.join("d").join("x"), b"").unwrap();
        assert!(write_atomic(&dir.join("d"), b"y").is_err());
        write_atomic(&target, b"z").unwrap();
        let mut names: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
        names.sort();
        assert_eq!(names, ["d", "out.bin"]);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
