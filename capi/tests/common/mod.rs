//! Helpers shared by the C ABI test binaries.
#![allow(dead_code)]

use std::ffi::CStr;
use std::mem::size_of;
use std::ptr::{null, null_mut};

use las_vk::*;

/// The last error message of this thread.
pub fn last_error() -> String {
    // SAFETY: the library returns a valid NUL-terminated string.
    unsafe { CStr::from_ptr(lasvk_last_error()) }.to_string_lossy().into_owned()
}

/// Asserts `status` and that the last error mentions `needle`.
pub fn expect(status: LasvkStatus, want: LasvkStatus, needle: &str) {
    let message = last_error();
    assert_eq!(status, want, "message: {message}");
    assert!(message.contains(needle), "`{message}` should mention `{needle}`");
}

/// A context on the default device with validation on.
pub fn context() -> LasvkContext {
    let options = LasvkContextOptions {
        struct_size: size_of::<LasvkContextOptions>() as u32,
        validation: 1,
        device: null(),
        pipeline_cache_path: null(),
    };
    let mut ctx = null_mut();
    // SAFETY: valid options and output.
    let status = unsafe { lasvk_context_create(&options, &mut ctx) };
    assert_eq!(status, LasvkStatus::LasvkOk, "{}", last_error());
    ctx
}
