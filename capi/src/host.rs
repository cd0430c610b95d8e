//! What an attached context's host declares: the features it enabled on its device
//! (`LasvkHostFeatures`) and an optional lock around las-vk's use of its queue.

use std::ffi::c_void;
use std::sync::Arc;

use lasvk_engine::{HostFeatures, QueueLock};

use crate::status::{check_struct, fail, LasvkStatus, Outcome};

/// The optional device features and extensions the host enabled on its VkDevice, chained
/// from `LasvkHostDevice.features`. las-vk uses an optional feature only when it is declared
/// here; declaring one the device does not support fails the attach (LASVK_ERROR_UNSUPPORTED).
/// Each field: 0 not enabled, 1 enabled (other values are refused).
#[repr(C)]
pub struct LasvkHostFeatures {
    /// sizeof(LasvkHostFeatures).
    pub struct_size: u32,
    /// `VkPhysicalDeviceVulkan12Features::shaderFloat16` (or VK_KHR_shader_float16_int8).
    pub shader_float16: u32,
    /// `storageBuffer16BitAccess` (Vulkan 1.1 / VK_KHR_16bit_storage).
    pub storage_buffer_16bit_access: u32,
    /// las-vk may create R16_SFLOAT and R16G16B16A16_SFLOAT uniform texel buffers (needs no
    /// enabling in Vulkan, but the host opts in). Needed by LASVK_PRECISION_F16 weights.
    pub uniform_texel_buffer_f16: u32,
    /// las-vk may use subgroup arithmetic (reductions) in compute shaders.
    pub subgroup_arithmetic: u32,
    /// `shaderInt8`.
    pub shader_int8: u32,
    /// `storageBuffer8BitAccess`.
    pub storage_buffer_8bit_access: u32,
    /// Next extension struct (none defined yet): must be NULL.
    pub next: *const c_void,
}

/// A host queue lock or unlock callback (`LasvkHostDevice.queue_lock` / `queue_unlock`),
/// called with `queue_lock_user`.
pub type LasvkQueueLockFn = Option<unsafe extern "C" fn(user: *mut c_void)>;

/// The declared features (NULL: none).
///
/// # Safety
/// `ptr` must be null or point at a LasvkHostFeatures (whose struct_size is checked).
pub(crate) unsafe fn features(ptr: *const LasvkHostFeatures) -> Outcome<HostFeatures> {
    if ptr.is_null() {
        return Ok(HostFeatures::default());
    }
    // SAFETY: non-null, a LasvkHostFeatures by the caller's contract (size checked).
    let f = unsafe { check_struct(ptr, "LasvkHostFeatures") }?;
    if !f.next.is_null() {
        return fail(
            LasvkStatus::LasvkErrorInvalidArgument,
            "`LasvkHostFeatures.next` must be NULL (no extension is defined)",
        );
    }
    let flag = |value: u32, name: &str| match value {
        0 => Ok(false),
        1 => Ok(true),
        other => {
            fail(LasvkStatus::LasvkErrorInvalidArgument, format!("`LasvkHostFeatures.{name}` is {other}, not 0 or 1"))
        }
    };
    Ok(HostFeatures {
        shader_float16: flag(f.shader_float16, "shader_float16")?,
        storage_buffer_16bit_access: flag(f.storage_buffer_16bit_access, "storage_buffer_16bit_access")?,
        uniform_texel_buffer_f16: flag(f.uniform_texel_buffer_f16, "uniform_texel_buffer_f16")?,
        subgroup_arithmetic: flag(f.subgroup_arithmetic, "subgroup_arithmetic")?,
        shader_int8: flag(f.shader_int8, "shader_int8")?,
        storage_buffer_8bit_access: flag(f.storage_buffer_8bit_access, "storage_buffer_8bit_access")?,
    })
}

/// The host's queue lock callbacks.
struct HostQueueLock {
    lock: unsafe extern "C" fn(*mut c_void),
    unlock: unsafe extern "C" fn(*mut c_void),
    user: *mut c_void,
}

// SAFETY: the header requires the callbacks to be callable from any thread with `user`.
unsafe impl Send for HostQueueLock {}
// SAFETY: as above.
unsafe impl Sync for HostQueueLock {}

impl QueueLock for HostQueueLock {
    fn lock(&self) {
        // SAFETY: the host's callback and pointer, valid until the context is destroyed.
        unsafe { (self.lock)(self.user) }
    }
    fn unlock(&self) {
        // SAFETY: as above.
        unsafe { (self.unlock)(self.user) }
    }
}

/// The queue lock from the callback pair: both or neither.
pub(crate) fn queue_lock(
    lock: LasvkQueueLockFn,
    unlock: LasvkQueueLockFn,
    user: *mut c_void,
) -> Outcome<Option<Arc<dyn QueueLock>>> {
    match (lock, unlock) {
        (None, None) => Ok(None),
        (Some(lock), Some(unlock)) => Ok(Some(Arc::new(HostQueueLock { lock, unlock, user }))),
        (Some(_), None) => fail(
            LasvkStatus::LasvkErrorInvalidArgument,
            "`queue_lock` is set but `queue_unlock` is NULL: set both or neither",
        ),
        (None, Some(_)) => fail(
            LasvkStatus::LasvkErrorInvalidArgument,
            "`queue_unlock` is set but `queue_lock` is NULL: set both or neither",
        ),
    }
}
