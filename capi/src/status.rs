//! Status codes, the thread-local last-error message, and the guard every exported function
//! runs in: no panic and no Rust error crosses the boundary.

use std::cell::RefCell;
use std::ffi::{c_char, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

use lasvk_engine::Error;

/// What a call returns. Anything but `LASVK_OK` leaves a message for `lasvk_last_error`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
// The variants carry the C prefix so that the header says LASVK_OK, LASVK_ERROR_...
#[allow(clippy::enum_variant_names)]
pub enum LasvkStatus {
    LasvkOk = 0,
    /// A null pointer, an unknown name or a value out of range.
    LasvkErrorInvalidArgument = 1,
    /// A null, destroyed or wrong-kind handle.
    LasvkErrorInvalidHandle = 2,
    /// An options struct whose `struct_size` this library does not know.
    LasvkErrorStructSize = 3,
    /// The device lacks something las-vk needs, or the feature is not available.
    LasvkErrorUnsupported = 4,
    /// A Vulkan call failed, or no Vulkan loader or device was found.
    LasvkErrorVulkan = 5,
    /// GPU or host memory ran out.
    LasvkErrorOutOfMemory = 6,
    /// A model file is missing, damaged or does not fit.
    LasvkErrorModel = 7,
    /// The generation was cancelled (`lasvk_cancel` or a progress callback).
    LasvkErrorCancelled = 8,
    /// The context still has models or results, or a call is running on it.
    LasvkErrorInUse = 9,
    /// A validation-layer message or a leak was detected (contexts with validation on).
    LasvkErrorValidation = 10,
    /// A bug in las-vk (a caught panic); the message says where.
    LasvkErrorInternal = 11,
}

/// A failed call: its status and message.
pub(crate) struct Failure(pub LasvkStatus, pub String);

pub(crate) type Outcome<T = ()> = Result<T, Failure>;

pub(crate) fn fail<T>(status: LasvkStatus, message: impl Into<String>) -> Outcome<T> {
    Err(Failure(status, message.into()))
}

impl From<Error> for Failure {
    fn from(e: Error) -> Self {
        let status = match &e {
            Error::NoLoader(_) | Error::NoDevice(_) | Error::DeviceNotFound { .. } | Error::Vulkan { .. } => {
                LasvkStatus::LasvkErrorVulkan
            }
            Error::Unsupported(_) => LasvkStatus::LasvkErrorUnsupported,
            Error::Alloc(_) => LasvkStatus::LasvkErrorOutOfMemory,
            Error::Invalid(_) => LasvkStatus::LasvkErrorInvalidArgument,
            Error::Validation(_) | Error::Leak(_) => LasvkStatus::LasvkErrorValidation,
            Error::Cancelled => LasvkStatus::LasvkErrorCancelled,
        };
        Failure(status, e.to_string())
    }
}

/// The graph layer's errors by variant: what a model file, its config or its tensors got
/// wrong (and an official checkpoint that cannot be read) is a model error; a request the
/// network cannot take, an unknown name and a bad input file (.npy, mesh) or output path an
/// invalid argument; the engine's own errors as above.
impl From<lasvk_graph::Error> for Failure {
    fn from(e: lasvk_graph::Error) -> Self {
        use lasvk_graph::Error as G;
        let status = match &e {
            G::MissingParameter { .. }
            | G::UnknownParameter { .. }
            | G::ParameterShape { .. }
            | G::NonFinite { .. }
            | G::ModelFile { .. }
            | G::ModelConfig { .. }
            | G::Checkpoint(_)
            | G::Vit { .. } => LasvkStatus::LasvkErrorModel,
            G::InvalidInput { .. } | G::UnknownChoice { .. } | G::Npy(_) | G::Mesh(_) | G::File(_) | G::Sketch(_) => {
                LasvkStatus::LasvkErrorInvalidArgument
            }
            G::UndeclaredAccess { .. } => LasvkStatus::LasvkErrorInternal,
            G::Engine(_) => {
                let G::Engine(inner) = e else { unreachable!("matched above") };
                return inner.into();
            }
        };
        Failure(status, e.to_string())
    }
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_last_error(message: &str) {
    let text = CString::new(message.replace('\0', " ")).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = text);
}

/// The message of the last failed call on this thread ("" if none). Valid until the next
/// las-vk call on the same thread.
pub(crate) fn last_error_ptr() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

/// Runs `f`, turning errors and panics into a status and the last-error message.
pub(crate) fn guard(what: &str, f: impl FnOnce() -> Outcome) -> LasvkStatus {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => LasvkStatus::LasvkOk,
        Ok(Err(Failure(status, message))) => {
            set_last_error(&format!("{what}: {message}"));
            status
        }
        Err(panic) => {
            let why = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            set_last_error(&format!("{what}: internal error (please report): {why}"));
            LasvkStatus::LasvkErrorInternal
        }
    }
}

/// Checks an options struct: non-null and a `struct_size` this library knows.
///
/// # Safety
/// `ptr` must be null or point at a readable `u32` (the struct's first field).
pub(crate) unsafe fn check_struct<'a, T>(ptr: *const T, name: &str) -> Outcome<&'a T> {
    if ptr.is_null() {
        return fail(LasvkStatus::LasvkErrorInvalidArgument, format!("`{name}` is null"));
    }
    // SAFETY: non-null and, by the caller, pointing at the leading struct_size field.
    let size = unsafe { *ptr.cast::<u32>() } as usize;
    if size != size_of::<T>() {
        return fail(
            LasvkStatus::LasvkErrorStructSize,
            format!(
                "`{name}.struct_size` is {size}, this library's {name} has {} bytes (header and library versions differ?)",
                size_of::<T>()
            ),
        );
    }
    // SAFETY: the size matches, so the whole struct is there; the caller keeps it alive
    // for the lifetime it chooses (the duration of the exported call).
    Ok(unsafe { &*ptr })
}

/// A C string argument as UTF-8; None for null.
///
/// # Safety
/// `ptr` must be null or a NUL-terminated string.
pub(crate) unsafe fn opt_str(ptr: *const c_char, name: &str) -> Outcome<Option<String>> {
    if ptr.is_null() {
        return Ok(None);
    }
    // SAFETY: non-null and NUL-terminated by the caller's contract.
    let s = unsafe { std::ffi::CStr::from_ptr(ptr) };
    match s.to_str() {
        Ok(s) => Ok(Some(s.to_string())),
        Err(_) => fail(LasvkStatus::LasvkErrorInvalidArgument, format!("`{name}` is not UTF-8")),
    }
}

/// Checks an output pointer and returns it.
pub(crate) fn out_ptr<T>(ptr: *mut T, name: &str) -> Outcome<*mut T> {
    if ptr.is_null() {
        return fail(LasvkStatus::LasvkErrorInvalidArgument, format!("output `{name}` is null"));
    }
    Ok(ptr)
}

#[cfg(test)]
mod tests {
    use super::*;
    use lasvk_graph::Error as G;

    fn status(e: G) -> LasvkStatus {
        Failure::from(e).0
    }

    #[test]
    fn graph_errors_map_by_variant() {
        let config = G::ModelConfig {
            path: "m.safetensors".into(),
            key: "num_heads".into(),
            value: Some("0".into()),
            reason: "expected a whole number from 1 to 64".into(),
        };
        assert_eq!(status(config), LasvkStatus::LasvkErrorModel);
        let missing = G::MissingParameter { net: "occupancy U-Net".into(), name: "out.weight".into() };
        assert_eq!(status(missing), LasvkStatus::LasvkErrorModel);
        let category = G::UnknownChoice { what: "category", value: "sofa".into(), choices: "valid: chair".into() };
        let failure = Failure::from(category);
        assert_eq!(
            (failure.0, failure.1.as_str()),
            (LasvkStatus::LasvkErrorInvalidArgument, "unknown category `sofa` (valid: chair)")
        );
        assert_eq!(status(G::invalid("--num must be at least 1")), LasvkStatus::LasvkErrorInvalidArgument);
        assert_eq!(status(G::Engine(Error::Cancelled)), LasvkStatus::LasvkErrorCancelled);
        assert_eq!(status(G::Engine(Error::Alloc("x".into()))), LasvkStatus::LasvkErrorOutOfMemory);
        assert_eq!(status(G::UndeclaredAccess { node: "n".into() }), LasvkStatus::LasvkErrorInternal);
    }
}
