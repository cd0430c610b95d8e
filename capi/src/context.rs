//! Contexts: on las-vk's own Vulkan device, or attached to the host's.

use std::ffi::{c_char, c_void, CString};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use ash::vk;
use lasvk_engine::{Context, EngineConfig, HostDevice};

use crate::handles::{self, Object};
use crate::host::{LasvkHostFeatures, LasvkQueueLockFn};
use crate::status::{check_struct, fail, guard, opt_str, out_ptr, LasvkStatus, Outcome};
use crate::vk_types::{PFN_vkGetInstanceProcAddr, VkDevice, VkInstance, VkPhysicalDevice, VkQueue};

/// Opaque context.
#[allow(non_camel_case_types)]
pub struct LasvkContext_T {
    _private: [u8; 0],
}
/// A context handle (0 / NULL is never valid).
pub type LasvkContext = *mut LasvkContext_T;

/// Options of `lasvk_context_create`.
#[repr(C)]
pub struct LasvkContextOptions {
    /// sizeof(LasvkContextOptions).
    pub struct_size: u32,
    /// Nonzero: enable VK_LAYER_KHRONOS_validation; any message makes the next call fail
    /// with LASVK_ERROR_VALIDATION.
    pub validation: u32,
    /// Device index or case-insensitive name substring; NULL: discrete, then integrated,
    /// then CPU.
    pub device: *const c_char,
    /// Pipeline cache file to load and save; NULL: in memory only.
    pub pipeline_cache_path: *const c_char,
}

/// The host's Vulkan objects for `lasvk_context_attach`, borrowed until the context is
/// destroyed.
///
/// Queue rule: las-vk submits its work on `queue` (inside lasvk_models_load*,
/// lasvk_generate and the destroy calls, and waits on it when the context is destroyed).
/// Without `queue_lock`, the host must not use `queue` from any other thread during those
/// calls (Vulkan's external synchronisation rule); give las-vk a queue of its own, or set `queue_lock` and `queue_unlock`, which las-vk calls (in pairs, on the
/// calling thread) around every vkQueueSubmit and vkQueueWaitIdle on `queue`, so that the
/// host can share one queue by taking the same lock around its own submits. The callbacks
/// must not call las-vk, must be callable from any thread and stay valid, with
/// `queue_lock_user`, until lasvk_context_destroy returns.
#[repr(C)]
pub struct LasvkHostDevice {
    /// sizeof(LasvkHostDevice).
    pub struct_size: u32,
    /// The apiVersion the host created `instance` with (0: 1.1 is assumed; 1.1 is needed).
    pub instance_api_version: u32,
    pub get_instance_proc_addr: PFN_vkGetInstanceProcAddr,
    pub instance: VkInstance,
    pub physical_device: VkPhysicalDevice,
    pub device: VkDevice,
    /// A queue family with VK_QUEUE_COMPUTE_BIT and one of its queues.
    pub queue: VkQueue,
    pub queue_family_index: u32,
    /// Reserved, must be 0.
    pub reserved: u32,
    /// Pipeline cache file to load and save; NULL: in memory only.
    pub pipeline_cache_path: *const c_char,
    /// The optional features the host enabled on `device` (NULL: none; las-vk then uses
    /// nothing optional, and LASVK_PRECISION_F16 is refused).
    pub features: *const LasvkHostFeatures,
    /// Optional queue lock callbacks (see the queue rule above): both set or both NULL.
    pub queue_lock: LasvkQueueLockFn,
    pub queue_unlock: LasvkQueueLockFn,
    /// Passed to `queue_lock` and `queue_unlock`.
    pub queue_lock_user: *mut c_void,
}

/// Counters of a context: the last generation's stage times, and totals.
#[repr(C)]
#[derive(Clone, Copy, Default)]
pub struct LasvkStats {
    /// sizeof(LasvkStats), set by the caller.
    pub struct_size: u32,
    /// Generations finished on this context.
    pub generations: u32,
    /// Stage wall times of the last generation, in milliseconds.
    pub occupancy_ms: f64,
    pub handoff_ms: f64,
    pub sdf_ms: f64,
    pub mesh_ms: f64,
    /// Most GPU memory in use during the last generation, in bytes.
    pub peak_gpu_bytes: u64,
    /// Bytes of GPU memory las-vk holds now (models, results, caches).
    pub live_gpu_bytes: u64,
    /// Compute pipelines created so far, and the host time spent creating them.
    pub pipelines: u32,
    /// Whether the context runs on a host's device (1) or its own (0).
    pub attached: u32,
    pub pipeline_create_ms: f64,
}

pub(crate) struct ContextState {
    pub(crate) ctx: Context,
    pub(crate) attached: bool,
    /// Set by `lasvk_cancel`; checked after every sampling step.
    pub(crate) cancel: AtomicBool,
    /// Held for the whole of a generation (one at a time per context), with the counters.
    pub(crate) work: Mutex<LasvkStats>,
    /// The host's log callback (`lasvk_context_set_log`).
    pub(crate) log: Mutex<Option<crate::log::LogSink>>,
    device_name: CString,
}

impl ContextState {
    fn new(ctx: Context, attached: bool) -> Self {
        let device_name = CString::new(ctx.info().name.replace('\0', " ")).unwrap_or_default();
        ContextState {
            ctx,
            attached,
            cancel: AtomicBool::new(false),
            work: Mutex::default(),
            log: Mutex::new(None),
            device_name,
        }
    }
}

/// The live context behind `handle`.
pub(crate) fn context_state(handle: LasvkContext) -> Outcome<Arc<ContextState>> {
    match handles::get(handle as u64, "context")? {
        Object::Context(c) => Ok(c),
        _ => unreachable!("handles::get checks the kind"),
    }
}

fn publish(out: *mut LasvkContext, state: ContextState) {
    let id = handles::insert(Object::Context(Arc::new(state)));
    // SAFETY: `out` was checked non-null by the caller of `publish`, and is writable by the
    // function's contract.
    unsafe { *out = id as LasvkContext };
}

/// Creates a context on its own Vulkan instance and device.
///
/// # Safety
/// `options` must be null or point at a LasvkContextOptions; `out` must be null or writable.
#[no_mangle]
pub unsafe extern "C" fn lasvk_context_create(
    options: *const LasvkContextOptions,
    out: *mut LasvkContext,
) -> LasvkStatus {
    guard("lasvk_context_create", || {
        let out = out_ptr(out, "context")?;
        // SAFETY: the caller passes a valid struct or null (checked).
        let o = unsafe { check_struct(options, "LasvkContextOptions") }?;
        // SAFETY: strings are null or NUL-terminated (contract).
        let device = unsafe { opt_str(o.device, "device") }?;
        // SAFETY: as above.
        let cache = unsafe { opt_str(o.pipeline_cache_path, "pipeline_cache_path") }?;
        let config = EngineConfig {
            validation: o.validation != 0,
            device: device.map(|d| d.parse().unwrap_or_else(|never| match never {})),
            pipeline_cache: cache.map(Into::into),
            ..Default::default()
        };
        let ctx = Context::new(&config)?;
        publish(out, ContextState::new(ctx, false));
        Ok(())
    })
}

/// Creates a context on the host's device.
///
/// # Safety
/// `host` must be null or point at a LasvkHostDevice whose handles are valid and belong
/// together (see the header); `out` must be null or writable.
#[no_mangle]
pub unsafe extern "C" fn lasvk_context_attach(host: *const LasvkHostDevice, out: *mut LasvkContext) -> LasvkStatus {
    guard("lasvk_context_attach", || {
        let out = out_ptr(out, "context")?;
        // SAFETY: valid struct or null (checked).
        let h = unsafe { check_struct(host, "LasvkHostDevice") }?;
        let Some(gipa) = h.get_instance_proc_addr else {
            return fail(LasvkStatus::LasvkErrorInvalidArgument, "`get_instance_proc_addr` is null");
        };
        if h.instance == vk::Instance::null() {
            return fail(LasvkStatus::LasvkErrorInvalidArgument, "`instance` is null");
        }
        if h.reserved != 0 {
            return fail(LasvkStatus::LasvkErrorInvalidArgument, "`reserved` must be 0");
        }
        // SAFETY: string or null (contract).
        let cache = unsafe { opt_str(h.pipeline_cache_path, "pipeline_cache_path") }?;
        // SAFETY: null or a LasvkHostFeatures (contract; size checked).
        let features = unsafe { crate::host::features(h.features) }?;
        let queue_lock = crate::host::queue_lock(h.queue_lock, h.queue_unlock, h.queue_lock_user)?;
        let host = HostDevice {
            get_instance_proc_addr: gipa,
            instance: h.instance,
            instance_api_version: h.instance_api_version,
            physical_device: h.physical_device,
            device: h.device,
            queue_family_index: h.queue_family_index,
            queue: h.queue,
            features,
        };
        // SAFETY: the host guarantees valid handles (with the declared features enabled) and
        // callbacks that outlive the context (contract).
        let ctx = unsafe { Context::attach_with(&host, cache.map(Into::into), queue_lock) }?;
        publish(out, ContextState::new(ctx, true));
        Ok(())
    })
}

/// Destroys a context and every Vulkan object las-vk created for it. Fails with
/// LASVK_ERROR_IN_USE (and destroys nothing) while models, ViTs or results of the context
/// exist or a call runs on it.
///
/// # Safety
/// Any value may be passed as the handle.
#[no_mangle]
pub unsafe extern "C" fn lasvk_context_destroy(context: LasvkContext) -> LasvkStatus {
    guard("lasvk_context_destroy", || {
        let removed = handles::remove(context as u64, "context", |o| match o {
            // One reference in the table; any other is a model, a ViT, a result or a running call.
            Object::Context(c) if Arc::strong_count(c) > 1 => fail(
                LasvkStatus::LasvkErrorInUse,
                format!(
                    "{} models, ViTs, results or running calls still use this context; destroy them first",
                    Arc::strong_count(c) - 1
                ),
            ),
            _ => Ok(()),
        })?;
        let Object::Context(state) = removed else { unreachable!("kind checked") };
        let state = Arc::into_inner(state).expect("the only reference, checked under the table lock");
        state.ctx.shutdown()?;
        Ok(())
    })
}

/// Asks the generation running on `context` (if any) to stop after its current step; that
/// call then returns LASVK_ERROR_CANCELLED. Callable from any thread; never waits.
///
/// # Safety
/// Any value may be passed as the handle.
#[no_mangle]
pub unsafe extern "C" fn lasvk_cancel(context: LasvkContext) -> LasvkStatus {
    guard("lasvk_cancel", || {
        context_state(context)?.cancel.store(true, Ordering::SeqCst);
        Ok(())
    })
}

/// The counters of `context` into `stats` (whose struct_size the caller sets).
///
/// # Safety
/// `stats` must be null or point at a LasvkStats.
#[no_mangle]
pub unsafe extern "C" fn lasvk_context_stats(context: LasvkContext, stats: *mut LasvkStats) -> LasvkStatus {
    guard("lasvk_context_stats", || {
        let state = context_state(context)?;
        // SAFETY: valid struct or null (checked).
        unsafe { check_struct(stats.cast_const(), "LasvkStats") }?;
        let Ok(last) = state.work.try_lock().map(|s| *s) else {
            return fail(
                LasvkStatus::LasvkErrorInUse,
                "a generation is running on this context; ask again when it returns",
            );
        };
        let ctx = &state.ctx;
        let s = LasvkStats {
            live_gpu_bytes: ctx.memory_report().0,
            pipelines: ctx.pipeline_count() as u32,
            pipeline_create_ms: ctx.pipeline_create_ns() as f64 * 1e-6,
            attached: u32::from(state.attached),
            struct_size: size_of::<LasvkStats>() as u32,
            ..last
        };
        // SAFETY: checked non-null with the right size above.
        unsafe { *stats = s };
        Ok(())
    })
}

/// The context's device name into `*name` (valid until the context is destroyed).
///
/// # Safety
/// `name` must be null or writable.
#[no_mangle]
pub unsafe extern "C" fn lasvk_context_device_name(context: LasvkContext, name: *mut *const c_char) -> LasvkStatus {
    guard("lasvk_context_device_name", || {
        let state = context_state(context)?;
        let name = out_ptr(name, "name")?;
        // SAFETY: checked non-null; the string lives in the context state, which the table
        // keeps alive until lasvk_context_destroy.
        unsafe { *name = state.device_name.as_ptr() };
        Ok(())
    })
}
