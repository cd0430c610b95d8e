//! Output files are written to a temporary file beside the target
//! (`<file>.<pid>.<n>.partial`, removed on failure) and renamed, so a failure never leaves a
//! half-written file under the requested name and concurrent runs never share one.

pub use lasvk_engine::files::write_atomic;
