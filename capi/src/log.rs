//! The host's log callback: warnings (e.g. from sketch preprocessing) and progress text.

use std::ffi::{c_char, c_void, CString};

use crate::context::{context_state, ContextState, LasvkContext};
use crate::status::{fail, guard, LasvkStatus};

/// `LasvkLogFn` level: progress text (a stage begins, a generation ends).
pub const LASVK_LOG_INFO: u32 = 1;
/// `LasvkLogFn` level: something the host may not expect (e.g. a sketch's transparency dropped).
pub const LASVK_LOG_WARNING: u32 = 2;

/// Receives one message (a line without a newline, valid during the call) at a LASVK_LOG_*
/// level, on the thread of the las-vk call that logs it.
pub type LasvkLogFn = Option<unsafe extern "C" fn(user: *mut c_void, level: u32, message: *const c_char)>;

/// A host callback and its user pointer.
#[derive(Clone, Copy)]
pub(crate) struct LogSink {
    callback: unsafe extern "C" fn(*mut c_void, u32, *const c_char),
    user: *mut c_void,
}

// SAFETY: the host promises (header) that its callback may be called from the threads that
// call las-vk with its user pointer; las-vk only passes the pointer back.
unsafe impl Send for LogSink {}

impl ContextState {
    /// Sends `message` to the host's log callback, if it set one.
    pub(crate) fn log(&self, level: u32, message: &str) {
        let sink = *self.log.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(s) = sink {
            let text = CString::new(message.replace('\0', " ")).unwrap_or_default();
            // SAFETY: the host's callback with its own user pointer (contract).
            unsafe { (s.callback)(s.user, level, text.as_ptr()) };
        }
    }
}

/// Sets the context's log callback (NULL: none, the default). It receives warnings and
/// progress text of every later call on the context, on the calling thread; it must not call
/// las-vk functions on the same context.
///
/// # Safety
/// `callback` must be null or a function safe to call with `user` from any thread that calls
/// las-vk, until it is replaced or the context is destroyed.
#[no_mangle]
pub unsafe extern "C" fn lasvk_context_set_log(
    context: LasvkContext,
    callback: LasvkLogFn,
    user: *mut c_void,
) -> LasvkStatus {
    guard("lasvk_context_set_log", || {
        let state = context_state(context)?;
        if callback.is_none() && !user.is_null() {
            return fail(LasvkStatus::LasvkErrorInvalidArgument, "`user` is set but `callback` is NULL");
        }
        let sink = callback.map(|callback| LogSink { callback, user });
        *state.log.lock().unwrap_or_else(|p| p.into_inner()) = sink;
        Ok(())
    })
}
