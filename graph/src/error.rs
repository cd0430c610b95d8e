//! The graph layer's errors, as data: each variant names what was wrong (the network, the
//! parameter, the file), so callers (the CLI, the C ABI) can tell cases apart without reading
//! messages. `Display` gives the one line the CLI prints.

use std::fmt;
use std::path::{Path, PathBuf};

use lasvk_engine::files::FileError;

use crate::checkpoint::CheckpointError;

/// What went wrong building, loading or converting a model.
#[derive(Debug)]
pub enum Error {
    /// A parameter the network declares is absent from the source.
    MissingParameter { net: String, name: String },
    /// A tensor no parameter of the network uses.
    UnknownParameter { net: String, name: String },
    /// A parameter's shape differs from the one the network declares.
    ParameterShape { net: String, name: String, expected: Vec<usize>, found: Vec<usize> },
    /// A parameter holds NaN or Inf.
    NonFinite { net: String, name: String, index: usize, value: f32 },
    /// A model file that cannot be used (`path` empty where the file has no name).
    ModelFile { path: PathBuf, reason: String },
    /// An architecture value (`config.<key>`) out of range or malformed; `value` is the text
    /// given (None where the message does not repeat it), `path` the model file (empty when
    /// the value is not from a file).
    ModelConfig { path: PathBuf, key: String, value: Option<String>, reason: String },
    /// A name that is not one of a setting's choices (precision, noise schedule, category);
    /// `choices` lists them as the message shows them.
    UnknownChoice { what: &'static str, value: String, choices: String },
    /// An official checkpoint that cannot be read.
    Checkpoint(CheckpointError),
    /// A `.npy` file or array that cannot be used.
    Npy(crate::npy::Error),
    /// A mesh file that cannot be read or written.
    Mesh(crate::mesh::Error),
    /// An output file that could not be written.
    File(FileError),
    /// A configuration or request the network cannot take.
    InvalidInput { what: String },
    /// A graph node used a tensor it did not declare.
    UndeclaredAccess { node: String },
    /// The engine failed (device, memory, an op's own checks).
    Engine(lasvk_engine::Error),
    /// A ViT checkpoint, its tensors or its configuration (`path` empty for weights not read
    /// from a file).
    Vit { path: PathBuf, error: crate::vit::VitError },
    /// A sketch image, sketch view or sketch request that cannot be used.
    Sketch(crate::sketch::SketchError),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub fn invalid(what: impl Into<String>) -> Self {
        Error::InvalidInput { what: what.into() }
    }

    /// A model config error as found in the model file `path` (other errors unchanged).
    pub fn in_model_file(self, file: &Path) -> Self {
        match self {
            Error::ModelConfig { path, key, value, reason } if path.as_os_str().is_empty() => {
                Error::ModelConfig { path: file.to_path_buf(), key, value, reason }
            }
            other => other,
        }
    }

    /// True for the engine's `Cancelled` (a progress callback or a cancel request stopped
    /// the work).
    pub fn is_cancelled(&self) -> bool {
        matches!(self, Error::Engine(lasvk_engine::Error::Cancelled))
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::MissingParameter { net, name } => write!(f, "{net}: missing tensor `{name}`"),
            Error::UnknownParameter { net, name } => write!(f, "{net} has an unknown tensor `{name}`"),
            Error::ParameterShape { net, name, expected, found } => {
                write!(f, "{net}: `{name}` has shape {found:?}, expected {expected:?}")
            }
            Error::NonFinite { net, name, index, value } => write!(f, "{net}: `{name}` element {index} is {value}"),
            Error::ModelFile { path, reason } if path.as_os_str().is_empty() => f.write_str(reason),
            Error::ModelFile { path, reason } => write!(f, "{}: {reason}", path.display()),
            Error::ModelConfig { path, key, value, reason } => {
                if !path.as_os_str().is_empty() {
                    write!(f, "{}: ", path.display())?;
                }
                match value {
                    Some(v) => write!(f, "model config `{key}` = `{v}`: {reason}"),
                    None => write!(f, "model config `{key}`: {reason}"),
                }
            }
            Error::UnknownChoice { what, value, choices } => write!(f, "unknown {what} `{value}` ({choices})"),
            Error::Checkpoint(e) => e.fmt(f),
            Error::Npy(e) => e.fmt(f),
            Error::Mesh(e) => e.fmt(f),
            Error::File(e) => e.fmt(f),
            Error::InvalidInput { what } => f.write_str(what),
            Error::UndeclaredAccess { node } => {
                write!(f, "graph node `{node}` reads or writes a tensor it did not declare")
            }
            Error::Engine(e) => e.fmt(f),
            Error::Vit { path, error } if path.as_os_str().is_empty() => error.fmt(f),
            Error::Vit { path, error } => write!(f, "{}: {error}", path.display()),
            Error::Sketch(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Engine(e) => Some(e),
            Error::Checkpoint(e) => Some(e),
            Error::Npy(e) => Some(e),
            Error::Mesh(e) => Some(e),
            Error::File(e) => Some(e),
            Error::Vit { error, .. } => Some(error),
            Error::Sketch(e) => Some(e),
            _ => None,
        }
    }
}

impl From<lasvk_engine::Error> for Error {
    fn from(e: lasvk_engine::Error) -> Self {
        Error::Engine(e)
    }
}

impl From<CheckpointError> for Error {
    fn from(e: CheckpointError) -> Self {
        Error::Checkpoint(e)
    }
}

impl From<crate::npy::Error> for Error {
    fn from(e: crate::npy::Error) -> Self {
        Error::Npy(e)
    }
}

impl From<crate::mesh::Error> for Error {
    fn from(e: crate::mesh::Error) -> Self {
        Error::Mesh(e)
    }
}

impl From<FileError> for Error {
    fn from(e: FileError) -> Self {
        Error::File(e)
    }
}

/// For the callers still on the engine's error type (the pipeline, the C ABI): engine errors
/// pass through; the model layer's become `Invalid` with the same message.
impl From<Error> for lasvk_engine::Error {
    fn from(e: Error) -> Self {
        match e {
            Error::Engine(e) => e,
            other => lasvk_engine::Error::Invalid(other.to_string()),
        }
    }
}
