//! Python exceptions: one class per kind of failure, each message the CLI's one-line error.

use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::PyErr;

create_exception!(_las_vk, LasVkError, PyException, "Base class of every las_vk error.");
create_exception!(
    _las_vk,
    InvalidArgument,
    LasVkError,
    "A bad argument: a value out of range, a wrong type of sketch, a missing view."
);
create_exception!(
    _las_vk,
    ModelError,
    LasVkError,
    "A model or ViT file that cannot be read or does not fit the request."
);
create_exception!(
    _las_vk,
    DeviceError,
    LasVkError,
    "No usable Vulkan device, or the device failed or lacks a feature."
);
create_exception!(
    _las_vk,
    Cancelled,
    LasVkError,
    "The generation was cancelled (progress callback or Session.cancel())."
);

/// The exception for an engine error.
pub fn engine(e: lasvk_engine::Error) -> PyErr {
    use lasvk_engine::Error as E;
    let text = e.to_string();
    match e {
        E::Invalid(_) => InvalidArgument::new_err(text),
        E::Cancelled => Cancelled::new_err("cancelled"),
        E::NoLoader(_)
        | E::NoDevice(_)
        | E::DeviceNotFound { .. }
        | E::Unsupported(_)
        | E::Vulkan { .. }
        | E::Alloc(_) => DeviceError::new_err(text),
        _ => LasVkError::new_err(text),
    }
}

pub fn invalid(text: impl std::fmt::Display) -> PyErr {
    InvalidArgument::new_err(text.to_string())
}

pub fn model(text: impl std::fmt::Display) -> PyErr {
    ModelError::new_err(text.to_string())
}

/// The exception for a graph error, by variant: a model file, its config or its tensors
/// (and an official checkpoint) give ModelError; a request, an unknown name or a bad input
/// file InvalidArgument; an output that cannot be written OSError; engine errors as above.
pub fn graph(e: lasvk_graph::Error) -> PyErr {
    use lasvk_graph::Error as G;
    match e {
        G::Engine(e) => engine(e),
        G::MissingParameter { .. }
        | G::UnknownParameter { .. }
        | G::ParameterShape { .. }
        | G::NonFinite { .. }
        | G::ModelFile { .. }
        | G::ModelConfig { .. }
        | G::Checkpoint(_)
        | G::Vit { .. } => model(e),
        G::Mesh(m) => mesh(m),
        G::File(_) => pyo3::exceptions::PyOSError::new_err(e.to_string()),
        G::InvalidInput { .. } | G::UnknownChoice { .. } | G::Npy(_) | G::Sketch(_) => invalid(e),
        G::UndeclaredAccess { .. } => LasVkError::new_err(e.to_string()),
    }
}

/// The exception for a mesh file error: an unusable file name or content is an
/// InvalidArgument, a failed read or write an OSError.
pub fn mesh(e: lasvk_graph::mesh::Error) -> PyErr {
    use lasvk_graph::mesh::Error as M;
    match e {
        M::Read { .. } | M::Write(_) => pyo3::exceptions::PyOSError::new_err(e.to_string()),
        _ => invalid(e),
    }
}

/// The exception for a failed model load, by the graph error's variant: the engine's own
/// failures (device, memory) keep their class; everything about the files is a ModelError.
pub fn model_load(e: lasvk_graph::Error) -> PyErr {
    match e {
        lasvk_graph::Error::Engine(e) => engine(e),
        other => model(other),
    }
}
