//! Errors of mesh files: each names the file; `Display` gives the CLI's one line.

use std::fmt;
use std::io;
use std::path::PathBuf;

use lasvk_engine::files::FileError;

/// What went wrong reading or writing a mesh file.
#[derive(Debug)]
pub enum Error {
    /// The file could not be read (missing, not a regular file, too large).
    Read { path: PathBuf, source: io::Error },
    /// The output could not be written.
    Write(FileError),
    /// The extension names no format this reader (or writer) handles; `formats` lists those.
    UnknownFormat { path: PathBuf, ext: String, formats: &'static str },
    /// The content cannot be decoded as its format; `reason` says where (line, element,
    /// accessor, buffer).
    Malformed { path: PathBuf, reason: String },
    /// A face refers to a vertex the file does not have.
    FaceOutOfRange { path: PathBuf, face: usize, vertices: usize },
    /// A vertex coordinate is NaN or Inf.
    NonFinite { path: PathBuf },
    /// The file holds no triangle.
    NoTriangles { path: PathBuf },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Read { path, source } => write!(f, "{}: {source}", path.display()),
            Error::Write(e) => e.fmt(f),
            Error::UnknownFormat { path, ext, formats } => {
                write!(f, "{}: unknown mesh format `.{ext}` (use {formats})", path.display())
            }
            Error::Malformed { path, reason } => write!(f, "{}: {reason}", path.display()),
            Error::FaceOutOfRange { path, face, vertices } => {
                write!(f, "{}: face {face} refers to a vertex beyond the {vertices} vertices", path.display())
            }
            Error::NonFinite { path } => write!(f, "{}: a vertex has a non-finite coordinate", path.display()),
            Error::NoTriangles { path } => write!(f, "{}: the mesh has no triangles", path.display()),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Read { source, .. } => Some(source),
            Error::Write(e) => Some(e),
            _ => None,
        }
    }
}

impl From<FileError> for Error {
    fn from(e: FileError) -> Self {
        Error::Write(e)
    }
}

/// A decoder's reason, before the file's path is attached (`Error::Malformed`).
#[derive(Debug)]
pub(super) struct Malformed(pub String);

impl From<&str> for Malformed {
    fn from(s: &str) -> Self {
        Malformed(s.to_string())
    }
}

impl From<String> for Malformed {
    fn from(s: String) -> Self {
        Malformed(s)
    }
}

impl fmt::Display for Malformed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}
