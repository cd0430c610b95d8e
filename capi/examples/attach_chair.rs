//! The Rust twin of examples/c/attach_chair.c: a host creates its own Vulkan device (validation
//! on), attaches las-vk to it through the Rust API, generates a chair with the bundled model,
//! checks the mesh, and tears everything down in the right order.
//!
//!   cargo run --release -p lasvk-capi --example attach_chair -- [steps] [sdf_steps]

use std::ffi::{c_void, CStr};
use std::sync::atomic::{AtomicUsize, Ordering};

use ash::vk;
use lasvk_engine::{Context, HostDevice};
use lasvk_graph::pipeline::{generate, Models, Request};

static VALIDATION_MESSAGES: AtomicUsize = AtomicUsize::new(0);

unsafe extern "system" fn on_message(
    _severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    _user: *mut c_void,
) -> vk::Bool32 {
    // SAFETY: the layer passes valid callback data with a NUL-terminated message.
    let text = unsafe { CStr::from_ptr((*data).p_message) }.to_string_lossy();
    eprintln!("validation: {text}");
    VALIDATION_MESSAGES.fetch_add(1, Ordering::SeqCst);
    vk::FALSE
}

fn main() -> Result<(), String> {
    let mut args = std::env::args().skip(1).map(|a| a.parse::<usize>().map_err(|e| format!("bad step count {a}: {e}")));
    let steps = args.next().transpose()?.unwrap_or(50);
    let sdf_steps = args.next().transpose()?.unwrap_or(20);

    // SAFETY: the host side of the example: plain Vulkan object creation and destruction in
    // order, every object destroyed after its users (las-vk's context goes first).
    unsafe {
        let entry = ash::Entry::load().map_err(|e| format!("no Vulkan loader: {e}"))?;
        let layers = [c"VK_LAYER_KHRONOS_validation".as_ptr()];
        let extensions = [ash::ext::debug_utils::NAME.as_ptr()];
        let mut messenger_info = vk::DebugUtilsMessengerCreateInfoEXT::default()
            .message_severity(
                vk::DebugUtilsMessageSeverityFlagsEXT::WARNING | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR,
            )
            .message_type(
                vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                    | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                    | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
            )
            .pfn_user_callback(Some(on_message));
        let app = vk::ApplicationInfo::default().application_name(c"attach_chair").api_version(vk::API_VERSION_1_2);
        let info = vk::InstanceCreateInfo::default()
            .application_info(&app)
            .enabled_layer_names(&layers)
            .enabled_extension_names(&extensions)
            .push_next(&mut messenger_info);
        let instance = entry.create_instance(&info, None).map_err(|e| format!("vkCreateInstance: {e}"))?;
        let debug = ash::ext::debug_utils::Instance::new(&entry, &instance);
        let messenger = debug.create_debug_utils_messenger(&messenger_info, None).map_err(|e| e.to_string())?;

        let physical = *instance.enumerate_physical_devices().map_err(|e| e.to_string())?.first().ok_or("no device")?;
        let family = instance
            .get_physical_device_queue_family_properties(physical)
            .iter()
            .position(|f| f.queue_flags.contains(vk::QueueFlags::COMPUTE))
            .ok_or("no compute queue family")? as u32;
        let priorities = [1.0];
        let queues = [vk::DeviceQueueCreateInfo::default().queue_family_index(family).queue_priorities(&priorities)];
        let device = instance
            .create_device(physical, &vk::DeviceCreateInfo::default().queue_create_infos(&queues), None)
            .map_err(|e| format!("vkCreateDevice: {e}"))?;
        let queue = device.get_device_queue(family, 0);

        let host = HostDevice {
            get_instance_proc_addr: entry.static_fn().get_instance_proc_addr,
            instance: instance.handle(),
            instance_api_version: vk::API_VERSION_1_2,
            physical_device: physical,
            device: device.handle(),
            queue_family_index: family,
            queue,
            features: Default::default(),
        };
        let outcome = (|| -> Result<(), String> {
            let ctx = Context::attach(&host, None).map_err(|e| e.to_string())?;
            println!("las-vk attached to {}", ctx.info().name);
            let files = lasvk_graph::bundled::models().map_err(|e| e.to_string())?;
            let models = Models::load(&ctx, &files).map_err(|e| e.to_string())?;
            let req = Request { category: Some("chair".into()), steps, sdf_steps, ..Request::default() };
            let mut progress = |stage: &str, step: usize, total: usize| {
                if step == 0 {
                    println!("  {stage} ({total})");
                }
                Ok(())
            };
            let (shapes, t) = generate(&ctx, &models, &req, &mut progress).map_err(|e| e.to_string())?;
            let mesh = &shapes[0].mesh;
            let n = mesh.positions.len() as u32;
            let finite = mesh.positions.iter().flatten().all(|v| v.is_finite());
            let in_range = mesh.indices.iter().flatten().all(|&i| i < n);
            if n == 0 || mesh.indices.is_empty() || !finite || !in_range {
                return Err(format!("bad mesh: {n} vertices, finite {finite}, indices in range {in_range}"));
            }
            println!(
                "chair: {n} vertices, {} triangles; occupancy {:.0} ms, sdf {:.0} ms",
                mesh.indices.len(),
                t.occupancy_s * 1e3,
                t.sdf_s * 1e3
            );
            drop(models);
            // Destroys every object las-vk made on the host's device; the device stays.
            ctx.shutdown().map_err(|e| e.to_string())
        })();

        device.destroy_device(None);
        debug.destroy_debug_utils_messenger(messenger, None);
        instance.destroy_instance(None);
        outcome?;
    }
    match VALIDATION_MESSAGES.load(Ordering::SeqCst) {
        0 => {
            println!("ok");
            Ok(())
        }
        n => Err(format!("{n} validation messages")),
    }
}
