//! The graph layer's errors, as data: each variant names what was wrong (the network, the
//! parameter, the file), so callers (the CLI, the C ABI) can tell cases apart without reading
//! messages. `Display` gives the one line the CLI prints.

use std::fmt;
use std::path::PathBuf;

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
