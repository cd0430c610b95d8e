//! The C ABI, called from Rust: model sources, and misuse (null, destroyed and wrong-kind
//! handles, wrong struct sizes, bad options, cancellation mid-run, concurrent use), and two
//! contexts in one process. Every misuse must return its error code with a message, never
//! crash. Contexts run with validation on.

use std::ffi::{c_char, c_void, CStr};
use std::ptr::{null, null_mut};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc;

use las_vk::*;

mod common;
use common::{context, expect, last_error};

fn bundled(ctx: LasvkContext) -> LasvkModels {
    let mut models = null_mut();
    // SAFETY: live context, bundled models.
    let status = unsafe { lasvk_models_load(ctx, null(), 0, &mut models) };
    assert_eq!(status, LasvkStatus::LasvkOk, "{}", last_error());
    models
}

fn options(category: &'static CStr) -> LasvkGenerateOptions {
    // SAFETY: zeroed is a valid bit pattern for this plain C struct (null pointers, no callback).
    let mut o: LasvkGenerateOptions = unsafe { std::mem::zeroed() };
    o.struct_size = size_of::<LasvkGenerateOptions>() as u32;
    // SAFETY: valid struct.
    assert_eq!(unsafe { lasvk_generate_options_init(&mut o) }, LasvkStatus::LasvkOk);
    assert_eq!((o.steps, o.sdf_steps, o.count, o.guidance), (50, 20, 1, 1.0));
    o.category = category.as_ptr();
    o.steps = 2;
    o.sdf_steps = 1;
    o
}

fn destroy(ctx: LasvkContext, models: LasvkModels) {
    // SAFETY: live handles.
    unsafe {
        assert_eq!(lasvk_models_destroy(models), LasvkStatus::LasvkOk, "{}", last_error());
        assert_eq!(lasvk_context_destroy(ctx), LasvkStatus::LasvkOk, "{}", last_error());
    }
}

#[test]
fn null_destroyed_and_wrong_kind_handles_are_errors() {
    use LasvkStatus::*;
    // SAFETY: (whole test) every call gets valid or deliberately null/stale handles, which the
    // library must reject.
    unsafe {
        let mut count = 0u32;
        let mut models = null_mut();
        let mut result = null_mut();
        expect(lasvk_cancel(null_mut()), LasvkErrorInvalidHandle, "null");
        expect(lasvk_context_destroy(null_mut()), LasvkErrorInvalidHandle, "null");
        expect(lasvk_models_load(null_mut(), null(), 0, &mut models), LasvkErrorInvalidHandle, "context");
        expect(lasvk_result_count(null_mut(), &mut count), LasvkErrorInvalidHandle, "result");
        expect(lasvk_result_destroy(null_mut()), LasvkErrorInvalidHandle, "result");
        expect(lasvk_models_destroy(null_mut()), LasvkErrorInvalidHandle, "models");
        // A handle value that was never issued.
        expect(lasvk_cancel(0xdead_beef as LasvkContext), LasvkErrorInvalidHandle, "not live");

        let ctx = context();
        let models = bundled(ctx);
        // Wrong kind: a models handle where a context goes, and the reverse.
        expect(lasvk_cancel(models as LasvkContext), LasvkErrorInvalidHandle, "is a models, not a context");
        let o = options(c"chair");
        expect(
            lasvk_generate(ctx, ctx as LasvkModels, &o, &mut result),
            LasvkErrorInvalidHandle,
            "is a context, not a models",
        );
        // Null outputs and options.
        expect(lasvk_generate(ctx, models, &o, null_mut()), LasvkErrorInvalidArgument, "output `result` is null");
        expect(lasvk_generate(ctx, models, null(), &mut result), LasvkErrorInvalidArgument, "is null");
        expect(lasvk_context_create(null(), null_mut()), LasvkErrorInvalidArgument, "null");
        // The context refuses to go while models exist.
        expect(lasvk_context_destroy(ctx), LasvkErrorInUse, "destroy them first");
        destroy(ctx, models);
        // Destroyed handles.
        expect(lasvk_cancel(ctx), LasvkErrorInvalidHandle, "not live");
        expect(lasvk_context_destroy(ctx), LasvkErrorInvalidHandle, "not live");
        expect(lasvk_models_destroy(models), LasvkErrorInvalidHandle, "not live");
        expect(lasvk_generate(ctx, models, &o, &mut result), LasvkErrorInvalidHandle, "not live");
    }
}

#[test]
fn wrong_struct_sizes_and_bad_options_are_errors() {
    use LasvkStatus::*;
    // SAFETY: (whole test) valid pointers to structs with deliberately wrong contents.
    unsafe {
        let mut ctx = null_mut();
        let bad = LasvkContextOptions { struct_size: 8, validation: 1, device: null(), pipeline_cache_path: null() };
        expect(lasvk_context_create(&bad, &mut ctx), LasvkErrorStructSize, "struct_size` is 8");
        let nowhere = LasvkContextOptions {
            struct_size: size_of::<LasvkContextOptions>() as u32,
            validation: 1,
            device: c"no such device".as_ptr(),
            pipeline_cache_path: null(),
        };
        expect(lasvk_context_create(&nowhere, &mut ctx), LasvkErrorVulkan, "no such device");
        let mut host: LasvkHostDevice = std::mem::zeroed();
        host.struct_size = size_of::<LasvkHostDevice>() as u32;
        expect(lasvk_context_attach(&host, &mut ctx), LasvkErrorInvalidArgument, "get_instance_proc_addr");

        let ctx = context();
        let models = bundled(ctx);
        let mut result = null_mut();
        let mut o = options(c"chair");
        o.struct_size -= 4;
        expect(lasvk_generate(ctx, models, &o, &mut result), LasvkErrorStructSize, "LasvkGenerateOptions");
        let mut o = options(c"sofa");
        expect(lasvk_generate(ctx, models, &o, &mut result), LasvkErrorInvalidArgument, "sofa");
        o = options(c"chair");
        o.count = 0;
        expect(lasvk_generate(ctx, models, &o, &mut result), LasvkErrorInvalidArgument, "`count` is 0");
        o = options(c"chair");
        o.outputs = LASVK_OUTPUT_VULKAN_BUFFERS;
        expect(lasvk_generate(ctx, models, &o, &mut result), LasvkErrorInvalidArgument, "lasvk_context_attach");
        o = options(c"chair");
        o.sketch_path = c"chair.png".as_ptr();
        expect(lasvk_generate(ctx, models, &o, &mut result), LasvkErrorInvalidArgument, "not both");
        o.view = c"side-left".as_ptr();
        o.vit_path = c"/nonexistent/vit.safetensors".as_ptr();
        expect(lasvk_generate(ctx, models, &o, &mut result), LasvkErrorInvalidArgument, "not both");
        o.category = null();
        expect(lasvk_generate(ctx, models, &o, &mut result), LasvkErrorInvalidArgument, "not sketch-conditioned");
        o.view = c"upside-down".as_ptr();
        expect(lasvk_generate(ctx, models, &o, &mut result), LasvkErrorInvalidArgument, "unknown sketch view");
        o = options(c"chair");
        o.guidance = f32::NAN;
        expect(lasvk_generate(ctx, models, &o, &mut result), LasvkErrorInvalidArgument, "guidance");

        // Model sources: damaged memory, a missing file, a wrong struct size.
        let junk = [7u8; 64];
        let mut src = LasvkModelSource {
            struct_size: size_of::<LasvkModelSource>() as u32,
            reserved: 0,
            path: null(),
            data: junk.as_ptr(),
            size: junk.len(),
            name: c"junk.safetensors".as_ptr(),
        };
        let mut m = null_mut();
        expect(lasvk_models_load(ctx, &src, 1, &mut m), LasvkErrorModel, "junk.safetensors");
        src.path = c"/nonexistent/occupancy.safetensors".as_ptr();
        expect(lasvk_models_load(ctx, &src, 1, &mut m), LasvkErrorModel, "/nonexistent/occupancy.safetensors");
        src.struct_size = 4;
        expect(lasvk_models_load(ctx, &src, 1, &mut m), LasvkErrorStructSize, "sources[0]");
        expect(lasvk_models_load(ctx, null(), 2, &mut m), LasvkErrorInvalidArgument, "`count` is 2");

        // Status names and the API version.
        assert_eq!(CStr::from_ptr(lasvk_status_name(2)).to_str().unwrap(), "LASVK_ERROR_INVALID_HANDLE");
        assert_eq!(CStr::from_ptr(lasvk_status_name(99)).to_str().unwrap(), "(unknown status)");
        assert_eq!(lasvk_api_version(), LASVK_API_VERSION);
        destroy(ctx, models);
    }
}

unsafe extern "C" fn cancel_at_second_step(user: *mut c_void, _stage: *const c_char, step: u32, _total: u32) -> i32 {
    // SAFETY: the test passes a live AtomicU32.
    let calls = unsafe { &*(user as *const AtomicU32) };
    calls.fetch_add(1, Ordering::SeqCst);
    i32::from(step == 1)
}

/// Reports each step on a channel, then waits for a go-ahead on another.
struct Gate {
    steps: mpsc::Sender<u32>,
    go: std::sync::Mutex<mpsc::Receiver<()>>,
}

unsafe extern "C" fn gated(user: *mut c_void, _stage: *const c_char, step: u32, _total: u32) -> i32 {
    // SAFETY: the test passes a live Gate.
    let gate = unsafe { &*(user as *const Gate) };
    let _ = gate.steps.send(step);
    let _ = gate.go.lock().unwrap().recv();
    0
}

#[test]
fn cancellation_mid_run_and_concurrent_use() {
    use LasvkStatus::*;
    let ctx = context();
    let models = bundled(ctx);
    let mut result = null_mut();
    // SAFETY: (whole test) live handles; callbacks get the user data they expect, which
    // outlives each generate call.
    unsafe {
        // A progress callback that returns nonzero cancels.
        let calls = AtomicU32::new(0);
        let mut o = options(c"chair");
        o.progress = Some(cancel_at_second_step);
        o.progress_user = std::ptr::from_ref(&calls).cast_mut().cast();
        expect(lasvk_generate(ctx, models, &o, &mut result), LasvkErrorCancelled, "cancelled");
        assert_eq!(calls.load(Ordering::SeqCst), 2, "stopped right after step 1");

        // lasvk_cancel from another thread while the run waits in its callback; a second
        // generate on the same context meanwhile is refused, and stats are refused too.
        let (steps_tx, steps_rx) = mpsc::channel();
        let (go_tx, go_rx) = mpsc::channel();
        let gate = Gate { steps: steps_tx, go: std::sync::Mutex::new(go_rx) };
        let mut o = options(c"chair");
        o.progress = Some(gated);
        o.progress_user = std::ptr::from_ref(&gate).cast_mut().cast();
        let (ctx_id, models_id) = (ctx as usize, models as usize);
        let opts_addr = std::ptr::from_ref(&o) as usize;
        std::thread::scope(|s| {
            let runner = s.spawn(move || {
                let mut r = null_mut();
                let status = lasvk_generate(
                    ctx_id as LasvkContext,
                    models_id as LasvkModels,
                    opts_addr as *const LasvkGenerateOptions,
                    &mut r,
                );
                (status, last_error())
            });
            assert_eq!(steps_rx.recv().unwrap(), 0, "the occupancy stage began");
            let plain = options(c"chair");
            expect(lasvk_generate(ctx, models, &plain, &mut result), LasvkErrorInUse, "already running");
            let mut stats: LasvkStats = std::mem::zeroed();
            stats.struct_size = size_of::<LasvkStats>() as u32;
            expect(lasvk_context_stats(ctx, &mut stats), LasvkErrorInUse, "running");
            expect(lasvk_context_destroy(ctx), LasvkErrorInUse, "destroy them first");
            assert_eq!(lasvk_cancel(ctx), LasvkOk);
            go_tx.send(()).unwrap();
            let (status, message) = runner.join().unwrap();
            assert_eq!(status, LasvkErrorCancelled, "{message}");
            assert!(message.contains("cancelled"), "{message}");
        });

        // The context works normally afterwards.
        let o = options(c"table");
        assert_eq!(lasvk_generate(ctx, models, &o, &mut result), LasvkOk, "{}", last_error());
        let mut count = 0;
        assert_eq!(lasvk_result_count(result, &mut count), LasvkOk);
        assert_eq!(count, 1);
        let mut mesh: LasvkMesh = std::mem::zeroed();
        mesh.struct_size = size_of::<LasvkMesh>() as u32;
        expect(lasvk_result_mesh(result, 1, &mut mesh), LasvkErrorInvalidArgument, "mesh 1 of a result with 1");
        assert_eq!(lasvk_result_mesh(result, 0, &mut mesh), LasvkOk);
        assert!(mesh.vertex_count > 0 && mesh.index_count > 0);
        let mut buffers: LasvkMeshBuffers = std::mem::zeroed();
        buffers.struct_size = size_of::<LasvkMeshBuffers>() as u32;
        expect(lasvk_result_buffers(result, 0, &mut buffers), LasvkErrorInvalidArgument, "LASVK_OUTPUT_VULKAN_BUFFERS");
        let mut stats: LasvkStats = std::mem::zeroed();
        stats.struct_size = size_of::<LasvkStats>() as u32;
        assert_eq!(lasvk_context_stats(ctx, &mut stats), LasvkOk);
        assert_eq!((stats.generations, stats.attached), (1, 0));
        assert!(stats.occupancy_ms > 0.0 && stats.sdf_ms > 0.0 && stats.peak_gpu_bytes > 0 && stats.pipelines > 0);
        expect(lasvk_context_destroy(ctx), LasvkErrorInUse, "destroy them first");
        assert_eq!(lasvk_result_destroy(result), LasvkOk);
        expect(lasvk_result_count(result, &mut count), LasvkErrorInvalidHandle, "not live");
    }
    destroy(ctx, models);
}

#[test]
fn two_contexts_generate_at_once() {
    let contexts: Vec<(usize, usize)> = (0..2)
        .map(|_| {
            let ctx = context();
            (ctx as usize, bundled(ctx) as usize)
        })
        .collect();
    let meshes: Vec<u32> = std::thread::scope(|s| {
        let runs: Vec<_> = contexts
            .iter()
            .zip([c"car", c"airplane"])
            .map(|(&(ctx, models), category)| {
                s.spawn(move || {
                    let o = options(category);
                    let mut result = null_mut();
                    // SAFETY: a plain C struct; all-zero (null pointers) is valid.
                    let mut mesh: LasvkMesh = unsafe { std::mem::zeroed() };
                    mesh.struct_size = size_of::<LasvkMesh>() as u32;
                    // SAFETY: live handles owned by this thread's context.
                    unsafe {
                        let status = lasvk_generate(ctx as LasvkContext, models as LasvkModels, &o, &mut result);
                        assert_eq!(status, LasvkStatus::LasvkOk, "{}", last_error());
                        assert_eq!(lasvk_result_mesh(result, 0, &mut mesh), LasvkStatus::LasvkOk);
                        assert_eq!(lasvk_result_destroy(result), LasvkStatus::LasvkOk);
                    }
                    mesh.vertex_count
                })
            })
            .collect();
        runs.into_iter().map(|r| r.join().unwrap()).collect()
    });
    assert!(meshes.iter().all(|&v| v > 0), "{meshes:?}");
    for (ctx, models) in contexts {
        destroy(ctx as LasvkContext, models as LasvkModels);
    }
}

#[test]
fn models_load_from_paths_and_from_memory() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models");
    let occupancy = std::ffi::CString::new(root.join("occupancy.safetensors").to_str().unwrap()).unwrap();
    let sdf_bytes = std::fs::read(root.join("sdf.safetensors")).unwrap();
    let size = size_of::<LasvkModelSource>() as u32;
    // The SDF stage first: any order works.
    let sources = [
        LasvkModelSource {
            struct_size: size,
            reserved: 0,
            path: null(),
            data: sdf_bytes.as_ptr(),
            size: sdf_bytes.len(),
            name: c"sdf (memory)".as_ptr(),
        },
        LasvkModelSource {
            struct_size: size,
            reserved: 0,
            path: occupancy.as_ptr(),
            data: null(),
            size: 0,
            name: null(),
        },
    ];
    let ctx = context();
    let mut models = null_mut();
    let mut result = null_mut();
    // SAFETY: live context; sources and their data outlive the calls.
    unsafe {
        assert_eq!(lasvk_models_load(ctx, sources.as_ptr(), 2, &mut models), LasvkStatus::LasvkOk, "{}", last_error());
        drop(sdf_bytes); // copied during the call
        let o = options(c"rifle");
        assert_eq!(lasvk_generate(ctx, models, &o, &mut result), LasvkStatus::LasvkOk, "{}", last_error());
        let mut mesh: LasvkMesh = std::mem::zeroed();
        mesh.struct_size = size_of::<LasvkMesh>() as u32;
        assert_eq!(lasvk_result_mesh(result, 0, &mut mesh), LasvkStatus::LasvkOk);
        assert!(mesh.vertex_count > 0);
        assert_eq!(lasvk_result_destroy(result), LasvkStatus::LasvkOk);
        // The SDF stage alone (an occupancy model alone serves occupancy-only generation).
        let sdf_path = std::ffi::CString::new(root.join("sdf.safetensors").to_str().unwrap()).unwrap();
        let sdf_only = LasvkModelSource { path: sdf_path.as_ptr(), ..sources[1] };
        let mut only = null_mut();
        expect(lasvk_models_load(ctx, &sdf_only, 1, &mut only), LasvkStatus::LasvkErrorModel, "one SDF");
        // Three files: refused as the CLI refuses a third --model, never silently ignored.
        let by_path = |p: &std::ffi::CString| LasvkModelSource {
            struct_size: size,
            reserved: 0,
            path: p.as_ptr(),
            data: null(),
            size: 0,
            name: null(),
        };
        let three = [by_path(&occupancy), by_path(&sdf_path), by_path(&sdf_path)];
        let mut extra = null_mut();
        expect(lasvk_models_load(ctx, three.as_ptr(), 3, &mut extra), LasvkStatus::LasvkErrorModel, "3 given");
    }
    destroy(ctx, models);
}

#[test]
fn f16_weights_load_and_generate() {
    let ctx = context();
    let stats = |ctx| {
        // SAFETY: zeroed is valid for this plain struct.
        let mut s: LasvkStats = unsafe { std::mem::zeroed() };
        s.struct_size = size_of::<LasvkStats>() as u32;
        // SAFETY: live context, writable stats.
        assert_eq!(unsafe { lasvk_context_stats(ctx, &mut s) }, LasvkStatus::LasvkOk);
        s.live_gpu_bytes
    };
    let mut f16_models = null_mut();
    // SAFETY: live context, bundled models; every handle is destroyed below.
    unsafe {
        let before = stats(ctx);
        let mut m = null_mut();
        expect(
            lasvk_models_load_precision(ctx, null(), 0, 7, &mut m),
            LasvkStatus::LasvkErrorInvalidArgument,
            "`precision` 7",
        );
        let mut f32_models = null_mut();
        assert_eq!(
            lasvk_models_load_precision(ctx, null(), 0, LASVK_PRECISION_F32, &mut f32_models),
            LasvkStatus::LasvkOk
        );
        let f32_bytes = stats(ctx) - before;
        let status = lasvk_models_load_precision(ctx, null(), 0, LASVK_PRECISION_F16, &mut f16_models);
        assert_eq!(status, LasvkStatus::LasvkOk, "{}", last_error());
        let f16_bytes = stats(ctx) - before - f32_bytes;
        // Convolution weights are nearly all of both networks' parameters.
        assert!(f16_bytes * 10 < f32_bytes * 6, "f16 models hold {f16_bytes} bytes, f32 {f32_bytes}");
        let mut result = null_mut();
        let o = options(c"chair");
        assert_eq!(lasvk_generate(ctx, f16_models, &o, &mut result), LasvkStatus::LasvkOk, "{}", last_error());
        let mut mesh: LasvkMesh = std::mem::zeroed();
        mesh.struct_size = size_of::<LasvkMesh>() as u32;
        assert_eq!(lasvk_result_mesh(result, 0, &mut mesh), LasvkStatus::LasvkOk);
        assert!(mesh.vertex_count > 0);
        assert_eq!(lasvk_result_destroy(result), LasvkStatus::LasvkOk);
        assert_eq!(lasvk_models_destroy(f32_models), LasvkStatus::LasvkOk);
    }
    destroy(ctx, f16_models);
}

/// A bare host: its own instance and device on the first physical device, no validation
/// (las-vk's attach checks are what is under test).
struct Host {
    entry: ash::Entry,
    instance: ash::Instance,
    physical: ash::vk::PhysicalDevice,
    device: ash::Device,
    family: u32,
}

impl Host {
    fn new() -> Host {
        Host::with_f16(false)
    }

    /// With `f16`: shaderFloat16 and storageBuffer16BitAccess enabled on the device.
    fn with_f16(f16: bool) -> Host {
        use ash::vk;
        // SAFETY: plain object creation; `Host::drop` destroys in reverse order.
        unsafe {
            let entry = ash::Entry::load().unwrap();
            let app = vk::ApplicationInfo::default().api_version(vk::API_VERSION_1_2);
            let instance =
                entry.create_instance(&vk::InstanceCreateInfo::default().application_info(&app), None).unwrap();
            let physical = instance.enumerate_physical_devices().unwrap()[0];
            let family = instance
                .get_physical_device_queue_family_properties(physical)
                .iter()
                .position(|f| f.queue_flags.contains(vk::QueueFlags::COMPUTE))
                .unwrap() as u32;
            let priorities = [1.0];
            let queues =
                [vk::DeviceQueueCreateInfo::default().queue_family_index(family).queue_priorities(&priorities)];
            let mut f11 = vk::PhysicalDeviceVulkan11Features::default().storage_buffer16_bit_access(f16);
            let mut f12 = vk::PhysicalDeviceVulkan12Features::default().shader_float16(f16);
            let mut create = vk::DeviceCreateInfo::default().queue_create_infos(&queues);
            if f16 {
                create = create.push_next(&mut f11).push_next(&mut f12);
            }
            let device = instance.create_device(physical, &create, None).unwrap();
            Host { entry, instance, physical, device, family }
        }
    }

    fn description(&self) -> LasvkHostDevice {
        LasvkHostDevice {
            struct_size: size_of::<LasvkHostDevice>() as u32,
            instance_api_version: ash::vk::API_VERSION_1_2,
            get_instance_proc_addr: Some(self.entry.static_fn().get_instance_proc_addr),
            instance: self.instance.handle(),
            physical_device: self.physical,
            device: self.device.handle(),
            // SAFETY: the family and index were created with the device.
            queue: unsafe { self.device.get_device_queue(self.family, 0) },
            queue_family_index: self.family,
            reserved: 0,
            pipeline_cache_path: null(),
            features: null(),
            queue_lock: None,
            queue_unlock: None,
            queue_lock_user: null_mut(),
        }
    }
}

impl Drop for Host {
    fn drop(&mut self) {
        // SAFETY: las-vk's contexts on this device are destroyed before the host drops.
        unsafe {
            self.device.destroy_device(None);
            self.instance.destroy_instance(None);
        }
    }
}

#[test]
fn attach_checks_the_host_device_and_returns_vulkan_buffers() {
    use LasvkStatus::*;
    let host = Host::new();
    let mut ctx = null_mut();
    // SAFETY: (whole test) the host's handles are valid (or deliberately wrong where tested)
    // and outlive the context, which is destroyed first.
    unsafe {
        let mut bad = host.description();
        bad.queue_family_index = 99;
        expect(lasvk_context_attach(&bad, &mut ctx), LasvkErrorUnsupported, "queue family 99");
        bad = host.description();
        bad.physical_device = ash::vk::PhysicalDevice::null();
        expect(lasvk_context_attach(&bad, &mut ctx), LasvkErrorInvalidArgument, "VkPhysicalDevice is null");
        bad = host.description();
        bad.instance_api_version = ash::vk::API_VERSION_1_0;
        expect(lasvk_context_attach(&bad, &mut ctx), LasvkErrorUnsupported, "needs 1.1");
        bad = host.description();
        bad.struct_size += 8;
        expect(lasvk_context_attach(&bad, &mut ctx), LasvkErrorStructSize, "LasvkHostDevice");
        assert!(ctx.is_null(), "no context on failure");

        let good = host.description();
        assert_eq!(lasvk_context_attach(&good, &mut ctx), LasvkOk, "{}", last_error());
        let models = bundled(ctx);
        let mut o = options(c"car");
        o.outputs = LASVK_OUTPUT_VULKAN_BUFFERS;
        o.count = 2;
        let mut result = null_mut();
        assert_eq!(lasvk_generate(ctx, models, &o, &mut result), LasvkOk, "{}", last_error());
        let mut count = 0;
        assert_eq!(lasvk_result_count(result, &mut count), LasvkOk);
        assert_eq!(count, 2);
        for i in 0..2 {
            let mut b: LasvkMeshBuffers = std::mem::zeroed();
            b.struct_size = size_of::<LasvkMeshBuffers>() as u32;
            assert_eq!(lasvk_result_buffers(result, i, &mut b), LasvkOk, "{}", last_error());
            assert!(b.vertex_count > 0 && b.index_count > 0);
            assert!(b.positions != ash::vk::Buffer::null() && b.indices != ash::vk::Buffer::null());
            assert_eq!(host.device.get_fence_status(b.ready), Ok(true), "the fence is signalled");
        }
        let mut stats: LasvkStats = std::mem::zeroed();
        stats.struct_size = size_of::<LasvkStats>() as u32;
        assert_eq!(lasvk_context_stats(ctx, &mut stats), LasvkOk);
        assert_eq!(stats.attached, 1);
        assert_eq!(lasvk_result_destroy(result), LasvkOk);
        destroy(ctx, models);
    }
}

#[test]
fn sketch_generation_through_the_c_abi() {
    use LasvkStatus::*;
    let dir = std::env::temp_dir().join(format!("lasvk_capi_sketch_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (occ, vit) = (dir.join("sketch_occ.safetensors"), dir.join("vit.safetensors"));
    lasvk_tests::models::write_sketch_occupancy_model(&occ, 16);
    lasvk_tests::models::write_vit(&vit, 14, false);
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let sdf = std::ffi::CString::new(root.join("models/sdf.safetensors").to_str().unwrap()).unwrap();
    let occ_c = std::ffi::CString::new(occ.to_str().unwrap()).unwrap();
    let vit_c = std::ffi::CString::new(vit.to_str().unwrap()).unwrap();
    let sketch = std::ffi::CString::new(root.join("tests/fixtures/sketch/rgba_224.png").to_str().unwrap()).unwrap();
    let source = |path: &std::ffi::CString| LasvkModelSource {
        struct_size: size_of::<LasvkModelSource>() as u32,
        reserved: 0,
        path: path.as_ptr(),
        data: null(),
        size: 0,
        name: null(),
    };
    let sources = [source(&occ_c), source(&sdf)];
    let ctx = context();
    let mut models = null_mut();
    // SAFETY: (whole test) live handles; every string outlives the calls.
    unsafe {
        assert_eq!(lasvk_models_load(ctx, sources.as_ptr(), 2, &mut models), LasvkOk, "{}", last_error());
        for (view, kernel) in [(c"front", 4.0), (c"30,10", 2.0)] {
            let mut o = options(c"chair");
            o.category = null();
            o.sketch_path = sketch.as_ptr();
            o.view = view.as_ptr();
            o.vit_path = vit_c.as_ptr();
            o.kernel_size = kernel;
            o.guidance = 2.0;
            let mut result = null_mut();
            assert_eq!(lasvk_generate(ctx, models, &o, &mut result), LasvkOk, "{view:?}: {}", last_error());
            let mut count = 0;
            assert_eq!(lasvk_result_count(result, &mut count), LasvkOk);
            assert_eq!(count, 1);
            assert_eq!(lasvk_result_destroy(result), LasvkOk);
        }
        let mut o = options(c"chair");
        o.category = null();
        o.sketch_path = sketch.as_ptr();
        o.view = c"front".as_ptr();
        o.vit_path = vit_c.as_ptr();
        o.kernel_size = 0.5;
        let mut result = null_mut();
        expect(lasvk_generate(ctx, models, &o, &mut result), LasvkErrorInvalidArgument, "too small");
        // The bundled sketch model brings its ViT: no vit_path, and one given is refused.
        let mut bundled = null_mut();
        expect(lasvk_models_load_bundled_sketch(ctx, 9, &mut bundled), LasvkErrorInvalidArgument, "`precision` 9");
        let status = lasvk_models_load_bundled_sketch(ctx, LASVK_PRECISION_F32, &mut bundled);
        assert_eq!(status, LasvkOk, "{}", last_error());
        let chair =
            std::ffi::CString::new(root.join("examples/sketches/chair_side-left.png").to_str().unwrap()).unwrap();
        o.sketch_path = chair.as_ptr();
        o.view = c"side-left".as_ptr();
        o.kernel_size = 4.0;
        expect(lasvk_generate(ctx, bundled, &o, &mut result), LasvkErrorInvalidArgument, "comes with its own ViT");
        o.vit_path = null();
        o.view = null();
        expect(lasvk_generate(ctx, bundled, &o, &mut result), LasvkErrorInvalidArgument, "needs its `view`");
        o.view = c"side-left".as_ptr();
        (o.steps, o.sdf_steps, o.guidance) = (10, 2, 1.0);
        assert_eq!(lasvk_generate(ctx, bundled, &o, &mut result), LasvkOk, "{}", last_error());
        let mut mesh: LasvkMesh = std::mem::zeroed();
        mesh.struct_size = size_of::<LasvkMesh>() as u32;
        assert_eq!(lasvk_result_mesh(result, 0, &mut mesh), LasvkOk);
        assert!(mesh.vertex_count > 0, "the bundled sketch model made no mesh from a chair sketch");
        assert_eq!(lasvk_result_destroy(result), LasvkOk);
        assert_eq!(lasvk_models_destroy(bundled), LasvkOk);
    }
    destroy(ctx, models);
    std::fs::remove_dir_all(&dir).unwrap();
}

fn host_features() -> LasvkHostFeatures {
    LasvkHostFeatures {
        struct_size: size_of::<LasvkHostFeatures>() as u32,
        shader_float16: 0,
        storage_buffer_16bit_access: 0,
        uniform_texel_buffer_f16: 0,
        subgroup_arithmetic: 0,
        shader_int8: 0,
        storage_buffer_8bit_access: 0,
        next: null(),
    }
}

unsafe extern "C" fn no_op(_: *mut c_void) {}

#[test]
fn attach_refuses_bad_features_and_half_set_queue_locks() {
    use LasvkStatus::*;
    let host = Host::new();
    let mut ctx = null_mut();
    // SAFETY: (whole test) valid host handles; the structs are deliberately wrong where tested,
    // and the one context made is destroyed before the host.
    unsafe {
        let mut features = host_features();
        let mut h = host.description();
        h.features = &features;
        for size in [0, size_of::<LasvkHostFeatures>() as u32 + 8] {
            features.struct_size = size;
            h.features = &features;
            expect(lasvk_context_attach(&h, &mut ctx), LasvkErrorStructSize, "LasvkHostFeatures.struct_size");
        }
        features = host_features();
        features.shader_float16 = 2;
        h.features = &features;
        expect(
            lasvk_context_attach(&h, &mut ctx),
            LasvkErrorInvalidArgument,
            "`LasvkHostFeatures.shader_float16` is 2",
        );
        features = host_features();
        features.next = std::ptr::from_ref(&features).cast();
        h.features = &features;
        expect(lasvk_context_attach(&h, &mut ctx), LasvkErrorInvalidArgument, "LasvkHostFeatures.next");

        let mut h = host.description();
        h.queue_lock = Some(no_op);
        expect(lasvk_context_attach(&h, &mut ctx), LasvkErrorInvalidArgument, "`queue_unlock` is NULL");
        h.queue_lock = None;
        h.queue_unlock = Some(no_op);
        expect(lasvk_context_attach(&h, &mut ctx), LasvkErrorInvalidArgument, "`queue_lock` is NULL");
        assert!(ctx.is_null(), "no context on failure");

        // No features declared: f16 weights are refused, naming the field to set.
        let h = host.description();
        assert_eq!(lasvk_context_attach(&h, &mut ctx), LasvkOk, "{}", last_error());
        let mut models = null_mut();
        expect(
            lasvk_models_load_precision(ctx, null(), 0, LASVK_PRECISION_F16, &mut models),
            LasvkErrorUnsupported,
            "uniform_texel_buffer_f16",
        );
        assert!(models.is_null());
        assert_eq!(lasvk_context_destroy(ctx), LasvkOk, "{}", last_error());
    }
}

/// Counts the host's queue lock calls; `depth` catches nesting or unbalanced pairs.
#[derive(Default)]
struct QueueLockCounts {
    locks: AtomicU32,
    unlocks: AtomicU32,
    depth: std::sync::atomic::AtomicI32,
    bad: std::sync::atomic::AtomicBool,
}

unsafe extern "C" fn count_lock(user: *mut c_void) {
    // SAFETY: the test passes a QueueLockCounts that outlives the context.
    let c = unsafe { &*(user as *const QueueLockCounts) };
    c.locks.fetch_add(1, Ordering::SeqCst);
    if c.depth.fetch_add(1, Ordering::SeqCst) != 0 {
        c.bad.store(true, Ordering::SeqCst);
    }
}

unsafe extern "C" fn count_unlock(user: *mut c_void) {
    // SAFETY: as count_lock.
    let c = unsafe { &*(user as *const QueueLockCounts) };
    c.unlocks.fetch_add(1, Ordering::SeqCst);
    if c.depth.fetch_sub(1, Ordering::SeqCst) != 1 {
        c.bad.store(true, Ordering::SeqCst);
    }
}

#[test]
fn attached_context_with_f16_declared_generates_with_f16_weights_under_the_host_queue_lock() {
    use LasvkStatus::*;
    let host = Host::with_f16(true);
    let counts = QueueLockCounts::default();
    let mut ctx = null_mut();
    // SAFETY: (whole test) valid host handles with the declared features enabled; `counts`
    // outlives the context, which is destroyed before the host.
    unsafe {
        let mut features = host_features();
        features.shader_float16 = 1;
        features.storage_buffer_16bit_access = 1;
        features.uniform_texel_buffer_f16 = 1;
        let mut h = host.description();
        h.features = &features;
        h.queue_lock = Some(count_lock);
        h.queue_unlock = Some(count_unlock);
        h.queue_lock_user = std::ptr::from_ref(&counts).cast_mut().cast();
        assert_eq!(lasvk_context_attach(&h, &mut ctx), LasvkOk, "{}", last_error());
        let mut models = null_mut();
        let status = lasvk_models_load_precision(ctx, null(), 0, LASVK_PRECISION_F16, &mut models);
        assert_eq!(status, LasvkOk, "{}", last_error());
        let after_load = counts.locks.load(Ordering::SeqCst);
        assert!(after_load > 0, "loading the models submits uploads under the lock");
        let mut result = null_mut();
        let o = options(c"chair");
        assert_eq!(lasvk_generate(ctx, models, &o, &mut result), LasvkOk, "{}", last_error());
        let mut mesh: LasvkMesh = std::mem::zeroed();
        mesh.struct_size = size_of::<LasvkMesh>() as u32;
        assert_eq!(lasvk_result_mesh(result, 0, &mut mesh), LasvkOk);
        assert!(mesh.vertex_count > 0);
        assert!(counts.locks.load(Ordering::SeqCst) > after_load, "generation submits under the lock");
        assert_eq!(counts.locks.load(Ordering::SeqCst), counts.unlocks.load(Ordering::SeqCst));
        assert_eq!(lasvk_result_destroy(result), LasvkOk);
        destroy(ctx, models);
    }
    let (locks, unlocks) = (counts.locks.load(Ordering::SeqCst), counts.unlocks.load(Ordering::SeqCst));
    assert_eq!(locks, unlocks, "lock and unlock calls balance");
    assert!(!counts.bad.load(Ordering::SeqCst), "a lock was nested or an unlock came without a lock");
    assert_eq!(counts.depth.load(Ordering::SeqCst), 0);
}
