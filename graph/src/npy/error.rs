//! Errors of `.npy` files and arrays: each names what was wrong (the file, the shape, the
//! dtype, the value); `Display` gives the CLI's one line.

use std::fmt;
use std::io;
use std::path::PathBuf;

use lasvk_engine::files::FileError;

/// What went wrong reading, decoding or writing a `.npy` array.
#[derive(Debug)]
pub enum Error {
    /// The file could not be read (missing, not a regular file, too large).
    Read { path: PathBuf, source: io::Error },
    /// The output could not be written.
    Write(FileError),
    /// A decoding error in the file at `path`.
    InFile { path: PathBuf, error: Box<Error> },
    /// No `\x93NUMPY` magic.
    NotNpy,
    /// A format version other than 1, 2 or 3.
    Version { major: u8, minor: u8 },
    /// The header length field points past the end of the file.
    TruncatedHeader { declared: usize },
    /// The header bytes are not UTF-8.
    HeaderNotText,
    /// The header dict is malformed or describes an array this reader does not take.
    Header(String),
    /// The element count overflows.
    TooManyElements { shape: Vec<usize> },
    /// The byte count overflows.
    TooLarge { shape: Vec<usize> },
    /// Fewer data bytes than the shape needs.
    TruncatedData { bytes: usize, shape: Vec<usize>, descr: String },
    /// More data bytes than the shape needs.
    TrailingData { extra: usize, shape: Vec<usize>, descr: String },
    /// A bool element other than 0 or 1.
    BoolByte { value: u64 },
    /// An unsigned element beyond i64.
    IntRange { descr: String, value: u64 },
    /// An integer array where floats are needed (`what` names the input).
    NotFloat { what: String },
    /// A NaN or Inf element (`what` names the input).
    NonFinite { what: String, index: usize, value: f32 },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Read { path, source } => write!(f, "{}: {source}", path.display()),
            Error::Write(e) => e.fmt(f),
            Error::InFile { path, error } => write!(f, "{}: {error}", path.display()),
            Error::NotNpy => f.write_str("not a .npy file"),
            Error::Version { major, minor } => write!(f, "unsupported .npy version {major}.{minor}"),
            Error::TruncatedHeader { declared } => write!(f, "truncated header ({declared} bytes declared)"),
            Error::HeaderNotText => f.write_str("header is not UTF-8 text"),
            Error::Header(what) => f.write_str(what),
            Error::TooManyElements { shape } => write!(f, "shape {shape:?} has more elements than memory can hold"),
            Error::TooLarge { shape } => write!(f, "shape {shape:?} is too large"),
            Error::TruncatedData { bytes, shape, descr } => {
                write!(f, "truncated: {bytes} data bytes for shape {shape:?} of {descr}")
            }
            Error::TrailingData { extra, shape, descr } => {
                write!(f, "{extra} bytes after the data of shape {shape:?} of {descr}")
            }
            Error::BoolByte { value } => write!(f, "bool array holds the byte {value}"),
            Error::IntRange { descr, value } => write!(f, "{descr} value {value} is beyond the i64 range"),
            Error::NotFloat { what } => write!(f, "{what} must be a float array"),
            Error::NonFinite { what, index, value } => {
                write!(f, "{what}: element {index} is {value} (inputs must be finite)")
            }
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Read { source, .. } => Some(source),
            Error::Write(e) => Some(e),
            Error::InFile { error, .. } => Some(error.as_ref()),
            _ => None,
        }
    }
}

impl From<FileError> for Error {
    fn from(e: FileError) -> Self {
        Error::Write(e)
    }
}
