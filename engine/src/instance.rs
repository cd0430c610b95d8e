//! Vulkan instance, optional validation layer and the debug-utils messenger that collects
//! every validation message.

use std::ffi::{c_void, CStr};
use std::sync::{Arc, Mutex};

use ash::vk;

use crate::error::{Error, Result, VkContext};

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

/// Messages reported by the validation layer, shared with the messenger callback.
pub type MessageLog = Arc<Mutex<Vec<String>>>;

/// Owns the loader entry, the instance and (with validation) the messenger; or, attached to a
/// host's instance, only borrows it.
pub struct Instance {
    /// Keeps libvulkan loaded for as long as the instance exists.
    pub(crate) entry: ash::Entry,
    pub(crate) raw: ash::Instance,
    debug: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    /// Keeps the callback's user data alive for as long as the messenger exists.
    messages: MessageLog,
    pub(crate) api_version: u32,
    /// False for a host's instance: never destroyed here.
    owned: bool,
}

unsafe extern "system" fn on_message(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user: *mut c_void,
) -> vk::Bool32 {
    // SAFETY: the layer passes valid callback data for the duration of the call, and `user`
    // is the `Mutex` inside the `MessageLog` that the `Instance` keeps alive until the
    // messenger is destroyed.
    unsafe {
        let log = &*(user as *const Mutex<Vec<String>>);
        let text = if data.is_null() || (*data).p_message.is_null() {
            "(no message)".to_string()
        } else {
            CStr::from_ptr((*data).p_message).to_string_lossy().into_owned()
        };
        if let Ok(mut log) = log.lock() {
            log.push(format!("[{severity:?}] {text}"));
        }
    }
    vk::FALSE
}

impl Instance {
    /// Loads Vulkan and creates an instance; with `validation`, enables the Khronos layer.
    pub fn new(validation: bool) -> Result<Self> {
        // SAFETY: loading libvulkan runs its initialisers; we keep `entry` alive for as long
        // as anything created from it.
        let entry = unsafe { ash::Entry::load() }.map_err(|e| Error::NoLoader(e.to_string()))?;
        // SAFETY: plain query on a loaded entry.
        let loader_version = unsafe { entry.try_enumerate_instance_version() }
            .call("vkEnumerateInstanceVersion")?
            .unwrap_or(vk::API_VERSION_1_0);
        if loader_version < vk::API_VERSION_1_1 {
            return Err(Error::Unsupported(format!(
                "the Vulkan loader supports only {}; las-vk needs Vulkan 1.1",
                crate::device::version_string(loader_version)
            )));
        }
        let api_version = loader_version.min(vk::API_VERSION_1_3);

        let mut layers = Vec::new();
        let mut extensions = Vec::new();
        if validation {
            // SAFETY: plain query on a loaded entry.
            let available =
                unsafe { entry.enumerate_instance_layer_properties() }.call("vkEnumerateInstanceLayerProperties")?;
            let found = available.iter().any(|l| l.layer_name_as_c_str().is_ok_and(|n| n == VALIDATION_LAYER));
            if !found {
                return Err(Error::Unsupported(
                    "validation was requested but VK_LAYER_KHRONOS_validation is not installed \
                     (apt-get install vulkan-validationlayers)"
                        .into(),
                ));
            }
            layers.push(VALIDATION_LAYER.as_ptr());
            extensions.push(ash::ext::debug_utils::NAME.as_ptr());
        }

        let messages: MessageLog = Arc::new(Mutex::new(Vec::new()));
        let mut messenger_info = vk::DebugUtilsMessengerCreateInfoEXT::default()
            .message_severity(
                vk::DebugUtilsMessageSeverityFlagsEXT::WARNING | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR,
            )
            .message_type(
                vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                    | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                    | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
            )
            .pfn_user_callback(Some(on_message))
            .user_data(Arc::as_ptr(&messages) as *mut c_void);

        let app =
            vk::ApplicationInfo::default().application_name(c"las-vk").engine_name(c"las-vk").api_version(api_version);
        let mut info = vk::InstanceCreateInfo::default()
            .application_info(&app)
            .enabled_layer_names(&layers)
            .enabled_extension_names(&extensions);
        if validation {
            // Chained so that instance creation and destruction are validated too.
            info = info.push_next(&mut messenger_info);
        }
        // SAFETY: every pointer in `info` refers to locals that outlive the call.
        let raw = unsafe { entry.create_instance(&info, None) }.map_err(|result| match result {
            _ if broken_driver_manifest().is_some() => Error::NoDevice(format!(
                "vkCreateInstance failed ({result:?}): {}",
                broken_driver_manifest().unwrap_or_default()
            )),
            vk::Result::ERROR_INCOMPATIBLE_DRIVER => Error::NoDevice(
                "no Vulkan driver (ICD) is installed or loadable (vkCreateInstance: \
                 ERROR_INCOMPATIBLE_DRIVER); install mesa-vulkan-drivers for the CPU driver"
                    .into(),
            ),
            result => Error::Vulkan { call: "vkCreateInstance", result },
        })?;

        let debug = if validation {
            let loader = ash::ext::debug_utils::Instance::new(&entry, &raw);
            // SAFETY: valid instance; the user data outlives the messenger (see `messages`).
            match unsafe { loader.create_debug_utils_messenger(&messenger_info, None) } {
                Ok(m) => Some((loader, m)),
                Err(result) => {
                    // SAFETY: nothing else was created from this instance yet.
                    unsafe { raw.destroy_instance(None) };
                    return Err(Error::Vulkan { call: "vkCreateDebugUtilsMessengerEXT", result });
                }
            }
        } else {
            None
        };
        Ok(Instance { entry, raw, debug, messages, api_version, owned: true })
    }

    /// Borrows a host's instance: loads its functions through the host's
    /// `vkGetInstanceProcAddr`. Validation messages go to the host's own messenger.
    ///
    /// # Safety
    /// `instance` must be a valid instance created through `get_instance_proc_addr` with
    /// `api_version` (its VkApplicationInfo::apiVersion), and must outlive this value.
    pub unsafe fn attach(
        get_instance_proc_addr: vk::PFN_vkGetInstanceProcAddr,
        instance: vk::Instance,
        api_version: u32,
    ) -> Result<Self> {
        if instance == vk::Instance::null() {
            return Err(Error::Invalid("the host's VkInstance is null".into()));
        }
        // SAFETY: the caller guarantees a valid loader function and instance.
        let (entry, raw) = unsafe {
            let entry = ash::Entry::from_static_fn(ash::StaticFn { get_instance_proc_addr });
            let raw = ash::Instance::load(entry.static_fn(), instance);
            (entry, raw)
        };
        let api_version = api_version.clamp(vk::API_VERSION_1_0, vk::API_VERSION_1_3);
        if api_version < vk::API_VERSION_1_1 {
            return Err(Error::Unsupported(format!(
                "the host's instance targets Vulkan {}; las-vk needs 1.1",
                crate::device::version_string(api_version)
            )));
        }
        Ok(Instance { entry, raw, debug: None, messages: MessageLog::default(), api_version, owned: false })
    }

    /// Takes every validation message reported so far.
    pub fn take_messages(&self) -> Vec<String> {
        std::mem::take(&mut *self.messages.lock().unwrap_or_else(|p| p.into_inner()))
    }

    /// Whether the validation layer is on.
    pub fn validation(&self) -> bool {
        self.debug.is_some()
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        // SAFETY: every child object (devices) was destroyed by its owner, which holds the
        // instance alive through `DeviceShared`.
        unsafe {
            if let Some((loader, messenger)) = self.debug.take() {
                loader.destroy_debug_utils_messenger(messenger, None);
            }
            if self.owned {
                self.raw.destroy_instance(None);
            }
        }
    }
}

/// The first driver manifest named by `VK_DRIVER_FILES` / `VK_ICD_FILENAMES` that is broken:
/// missing, not a regular file, or not JSON with an `ICD` object. The loader
/// reports such a file only as a generic error (seen: ERROR_OUT_OF_HOST_MEMORY for a garbage
/// manifest), so the error names it instead.
fn broken_driver_manifest() -> Option<String> {
    let (var, list) =
        ["VK_DRIVER_FILES", "VK_ICD_FILENAMES"].iter().find_map(|v| std::env::var_os(v).map(|l| (*v, l)))?;
    for path in std::env::split_paths(&list) {
        let shown = path.display();
        let meta = match std::fs::metadata(&path) {
            Ok(m) => m,
            Err(e) => return Some(format!("driver manifest {shown} (from {var}): {e}")),
        };
        if meta.is_dir() {
            continue;
        }
        if !meta.is_file() || meta.len() > 1 << 20 {
            return Some(format!("driver manifest {shown} (from {var}) is not a regular JSON file"));
        }
        let text = std::fs::read_to_string(&path).unwrap_or_default();
        let json: Option<serde_json::Value> = serde_json::from_str(&text).ok();
        if !json.as_ref().is_some_and(|j| j.get("ICD").is_some_and(serde_json::Value::is_object)) {
            return Some(format!(
                "driver manifest {shown} (from {var}) is not a Vulkan ICD manifest (JSON with an \"ICD\" object)"
            ));
        }
    }
    None
}
