//! The CLI's error: what a command can fail with, each kind kept as the library's typed error
//! so that `main` prints the one line its `Display` gives (`error: ...`, exit code 1).

use std::fmt;
use std::path::{Path, PathBuf};

use lasvk_engine::files::FileError;

/// Why a command failed.
#[derive(Debug)]
pub enum CliError {
    /// A flag, value or combination the command cannot take; the message names it.
    Usage(String),
    /// The graph layer: models, requests, `.npy` and mesh files.
    Graph(lasvk_graph::Error),
    /// The engine: device, memory, an op's own checks.
    Engine(lasvk_engine::Error),
    /// A file that could not be read or written.
    File(FileError),
    /// An image that could not be encoded or written.
    Image { path: PathBuf, source: image::ImageError },
    /// An error of one step of the command (`what` names it: a file, the warm-up run).
    Context { what: String, error: Box<CliError> },
    /// A file whose content this command cannot use (`reason` says why).
    BadFile { path: PathBuf, reason: String },
    /// JSON that could not be produced.
    Json(serde_json::Error),
    /// A progress-bar template indicatif refused (a defect of the CLI).
    Progress(indicatif::style::TemplateError),
    /// Validation-layer messages were reported (each was printed before).
    Validation(usize),
}

pub type Result<T, E = CliError> = std::result::Result<T, E>;

impl CliError {
    /// A usage error with its message.
    pub fn usage(what: impl Into<String>) -> Self {
        CliError::Usage(what.into())
    }

    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        CliError::File(FileError::new(path, source))
    }

    /// `error`, as the failure of `what`.
    pub fn context(what: impl Into<String>, error: impl Into<CliError>) -> Self {
        CliError::Context { what: what.into(), error: Box::new(error.into()) }
    }

    /// A file whose content cannot be used.
    pub fn bad_file(path: &Path, reason: impl Into<String>) -> Self {
        CliError::BadFile { path: path.to_path_buf(), reason: reason.into() }
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CliError::Usage(what) => f.write_str(what),
            CliError::Graph(e) => e.fmt(f),
            CliError::Engine(e) => e.fmt(f),
            CliError::File(e) => e.fmt(f),
            CliError::Image { path, source } => write!(f, "{}: {source}", path.display()),
            CliError::Context { what, error } => write!(f, "{what}: {error}"),
            CliError::BadFile { path, reason } => write!(f, "{}: {reason}", path.display()),
            CliError::Json(e) => e.fmt(f),
            CliError::Progress(e) => e.fmt(f),
            CliError::Validation(n) => write!(f, "{n} Vulkan validation message(s)"),
        }
    }
}

impl std::error::Error for CliError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            CliError::Graph(e) => Some(e),
            CliError::Engine(e) => Some(e),
            CliError::File(e) => Some(e),
            CliError::Image { source, .. } => Some(source),
            CliError::Context { error, .. } => Some(error.as_ref()),
            CliError::Json(e) => Some(e),
            _ => None,
        }
    }
}

/// The messages the CLI composes itself (usage errors).
impl From<String> for CliError {
    fn from(what: String) -> Self {
        CliError::Usage(what)
    }
}

impl From<&str> for CliError {
    fn from(what: &str) -> Self {
        CliError::Usage(what.to_string())
    }
}

impl From<lasvk_graph::Error> for CliError {
    fn from(e: lasvk_graph::Error) -> Self {
        CliError::Graph(e)
    }
}

impl From<lasvk_engine::Error> for CliError {
    fn from(e: lasvk_engine::Error) -> Self {
        CliError::Engine(e)
    }
}

impl From<lasvk_graph::npy::Error> for CliError {
    fn from(e: lasvk_graph::npy::Error) -> Self {
        CliError::Graph(e.into())
    }
}

impl From<lasvk_graph::mesh::Error> for CliError {
    fn from(e: lasvk_graph::mesh::Error) -> Self {
        CliError::Graph(e.into())
    }
}

impl From<lasvk_graph::checkpoint::CheckpointError> for CliError {
    fn from(e: lasvk_graph::checkpoint::CheckpointError) -> Self {
        CliError::Graph(e.into())
    }
}

impl From<FileError> for CliError {
    fn from(e: FileError) -> Self {
        CliError::File(e)
    }
}

impl From<indicatif::style::TemplateError> for CliError {
    fn from(e: indicatif::style::TemplateError) -> Self {
        CliError::Progress(e)
    }
}

impl From<serde_json::Error> for CliError {
    fn from(e: serde_json::Error) -> Self {
        CliError::Json(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_kind_prints_the_librarys_line() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "gone");
        assert_eq!(CliError::io(Path::new("out/a.obj"), io).to_string(), "out/a.obj: gone");
        let npy = lasvk_graph::npy::Error::NotFloat { what: "--x x.npy".into() };
        let e = CliError::from(npy);
        assert!(matches!(e, CliError::Graph(lasvk_graph::Error::Npy(_))));
        assert_eq!(e.to_string(), "--x x.npy must be a float array");
        let engine = CliError::from(lasvk_engine::Error::Invalid("bad shape".into()));
        assert_eq!(CliError::context("warm-up run", engine).to_string(), "warm-up run: bad shape");
        assert_eq!(CliError::Validation(2).to_string(), "2 Vulkan validation message(s)");
        assert_eq!(CliError::usage("--num must be at least 1").to_string(), "--num must be at least 1");
    }
}
