//! What can be wrong with a ViT checkpoint, its tensors or its configuration, each case
//! naming the tensor or value; [`Error::Vit`] adds the file. `Display` gives the line the CLI
//! prints.

use std::fmt;
use std::path::{Path, PathBuf};

use super::VitConfig;
use crate::checkpoint::CheckpointError;
use crate::error::Error;

/// What is wrong with a ViT checkpoint, its tensors or its configuration; the file it came
/// from is in [`Error::Vit`].
#[derive(Debug)]
pub enum VitError {
    /// A parameter the configuration has is absent.
    MissingParameter { name: String },
    /// A parameter's shape differs from the configuration's.
    ParameterShape { name: String, expected: Vec<usize>, found: Vec<usize> },
    /// A parameter holds NaN or Inf.
    NonFinite { name: String, index: usize, value: f32 },
    /// A tensor no parameter of the configuration uses.
    UnknownParameter { name: String, config: VitConfig },
    /// Sizes no ViT has (heads not dividing the width, a partial patch, ...).
    Config(VitConfig),
    /// The checkpoint lacks a tensor its layout needs (named as in the checkpoint).
    MissingTensor { name: String },
    /// A checkpoint tensor has the wrong number of dimensions.
    TensorRank { name: String, shape: Vec<usize>, rank: usize },
    /// No patch embedding under any of the three layouts' names.
    NotVit,
    /// `patch_embed.proj.weight` is not (C, 3, P, P).
    PatchShape { shape: Vec<usize> },
    /// `pos_embed` is not a class token plus a square grid.
    PositionTokens { tokens: usize },
    /// A safetensors tensor of a non-float type.
    TensorType { name: String, dtype: String },
    /// A safetensors tensor holding NaN or Inf.
    NonFiniteTensor { name: String, index: usize },
    /// The file cannot be read.
    Read(std::io::Error),
    /// A torch.save file that cannot be read.
    Checkpoint(CheckpointError),
    /// Not a safetensors file (the header does not parse).
    NotSafetensors(safetensors::SafeTensorError),
    /// A safetensors file whose tensors do not parse.
    Safetensors(safetensors::SafeTensorError),
}

impl fmt::Display for VitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            VitError::MissingParameter { name } => write!(f, "ViT parameter `{name}` is missing"),
            VitError::ParameterShape { name, expected, found } => {
                write!(f, "ViT parameter `{name}` has shape {found:?}, expected {expected:?}")
            }
            VitError::NonFinite { name, index, value } => {
                write!(f, "ViT parameter `{name}` element {index} is {value}")
            }
            VitError::UnknownParameter { name, config } => write!(f, "unexpected tensor `{name}` for {config:?}"),
            VitError::Config(config) => write!(f, "invalid ViT configuration {config:?}"),
            VitError::MissingTensor { name } => write!(f, "tensor `{name}` is missing"),
            VitError::TensorRank { name, shape, rank } => {
                write!(f, "tensor `{name}` has shape {shape:?}, expected {rank} dimensions")
            }
            VitError::NotVit => f.write_str(
                "not a ViT checkpoint in timm, OpenCLIP or Hugging Face CLIP layout (no patch embedding found)",
            ),
            VitError::PatchShape { shape } => {
                write!(f, "`patch_embed.proj.weight` has shape {shape:?}, expected (C, 3, P, P)")
            }
            VitError::PositionTokens { tokens } => {
                write!(f, "`pos_embed` has {tokens} tokens: not a class token plus a square patch grid")
            }
            VitError::TensorType { name, dtype } => write!(f, "tensor `{name}` is {dtype}, expected a float type"),
            VitError::NonFiniteTensor { name, index } => write!(f, "tensor `{name}` has a non-finite value at {index}"),
            VitError::Read(e) => e.fmt(f),
            VitError::Checkpoint(e) => e.fmt(f),
            VitError::NotSafetensors(e) => write!(f, "not safetensors: {e}"),
            VitError::Safetensors(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for VitError {}

impl VitError {
    /// This error in the file `path`.
    pub fn in_file(self, path: &Path) -> Error {
        Error::Vit { path: path.to_path_buf(), error: self }
    }
}

/// A ViT error of no particular file (weights given by name).
impl From<VitError> for Error {
    fn from(error: VitError) -> Self {
        Error::Vit { path: PathBuf::new(), error }
    }
}
