//! Engine errors. Every variant renders as one line that names what went wrong.

use ash::vk;
use std::fmt;

/// Result alias used across the engine.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything the engine can report.
#[derive(Debug)]
pub enum Error {
    /// The Vulkan loader (libvulkan.so.1) could not be opened.
    NoLoader(String),
    /// No usable Vulkan driver (ICD) or physical device.
    NoDevice(String),
    /// `--device` matched nothing; lists what exists.
    DeviceNotFound { query: String, available: Vec<String> },
    /// The chosen device lacks something las-vk needs.
    Unsupported(String),
    /// A Vulkan call failed.
    Vulkan { call: &'static str, result: vk::Result },
    /// GPU memory allocation failed.
    Alloc(String),
    /// Bad arguments from the caller: shapes, bindings, sizes.
    Invalid(String),
    /// Validation-layer messages were reported.
    Validation(Vec<String>),
    /// GPU objects were still alive at teardown.
    Leak(Vec<String>),
    /// The caller cancelled the work (a progress callback or a cancel request).
    Cancelled,
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::NoLoader(why) => write!(
                f,
                "cannot load the Vulkan loader (libvulkan.so.1): {why}; install libvulkan1 and a driver (mesa-vulkan-drivers)"
            ),
            Error::NoDevice(why) => write!(f, "no usable Vulkan device: {why}"),
            Error::DeviceNotFound { query, available } => write!(
                f,
                "no Vulkan device matches `{query}`; available: {}",
                if available.is_empty() { "none".to_string() } else { available.join(", ") }
            ),
            Error::Unsupported(what) => write!(f, "unsupported device: {what}"),
            Error::Vulkan { call, result } => write!(f, "Vulkan call {call} failed: {result:?}"),
            Error::Alloc(what) => write!(f, "GPU memory allocation failed: {what}"),
            Error::Invalid(what) => write!(f, "{what}"),
            Error::Validation(msgs) => write!(
                f,
                "{} Vulkan validation message(s); first: {}",
                msgs.len(),
                msgs.first().map_or("", String::as_str)
            ),
            Error::Leak(what) => write!(f, "GPU objects still alive at teardown: {}", what.join(", ")),
            Error::Cancelled => write!(f, "cancelled"),
        }
    }
}

impl std::error::Error for Error {}

/// Attaches the failing call's name to a raw Vulkan result.
pub(crate) trait VkContext<T> {
    fn call(self, call: &'static str) -> Result<T>;
}

impl<T> VkContext<T> for Result<T, vk::Result> {
    fn call(self, call: &'static str) -> Result<T> {
        self.map_err(|result| Error::Vulkan { call, result })
    }
}

/// Shorthand for an `Error::Invalid` with a formatted message.
macro_rules! invalid {
    ($($arg:tt)*) => { $crate::error::Error::Invalid(format!($($arg)*)) };
}
pub(crate) use invalid;
