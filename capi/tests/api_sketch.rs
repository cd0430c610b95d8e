//! The C ABI's sketch path and the `sample` options it reaches: a ViT handle loaded once and
//! reused (the file is deleted before the generations, so they cannot read it), sketches as
//! pixels in memory (the same mesh as the file), mix, free and no view, DDIM, keep-all,
//! occupancy-only models, the log callback, the version string; and misuse of every new entry
//! point (null, wrong-kind and destroyed handles, struct sizes, bad enum values).

use std::ffi::{c_char, c_void, CStr, CString};
use std::path::Path;
use std::ptr::{null, null_mut};
use std::sync::Mutex;

use las_vk::*;

mod common;
use common::{context, expect, last_error};
use LasvkStatus::*;

fn ok(status: LasvkStatus) {
    assert_eq!(status, LasvkOk, "{}", last_error());
}

fn source(path: &CStr) -> LasvkModelSource {
    LasvkModelSource {
        struct_size: size_of::<LasvkModelSource>() as u32,
        reserved: 0,
        path: path.as_ptr(),
        data: null(),
        size: 0,
        name: null(),
    }
}

fn cstring(p: &Path) -> CString {
    CString::new(p.to_str().unwrap()).unwrap()
}

/// Defaults with few steps and a sketch view.
fn options() -> LasvkGenerateOptions {
    // SAFETY: zeroed is a valid bit pattern for this plain C struct.
    let mut o: LasvkGenerateOptions = unsafe { std::mem::zeroed() };
    o.struct_size = size_of::<LasvkGenerateOptions>() as u32;
    // SAFETY: valid struct.
    ok(unsafe { lasvk_generate_options_init(&mut o) });
    assert_eq!((o.flags, o.mix, o.view_kind, o.kernel_size), (0, LASVK_MIX_NONE, LASVK_VIEW_NAMED, 4.0));
    (o.steps, o.sdf_steps) = (2, 1);
    o.view = c"front".as_ptr();
    o
}

fn image(format: u32, width: u32, height: u32, stride: u32, pixels: &[u8]) -> LasvkSketchImage {
    LasvkSketchImage {
        struct_size: size_of::<LasvkSketchImage>() as u32,
        format,
        width,
        height,
        stride,
        reserved: 0,
        pixels: pixels.as_ptr(),
    }
}

/// A 224 x 224 gray sketch: white with a black frame and a diagonal.
fn gray_sketch() -> Vec<u8> {
    let mut px = vec![255u8; 224 * 224];
    for i in 40..184 {
        for (x, y) in [(i, 40), (i, 183), (40, i), (183, i), (i, i)] {
            px[y * 224 + x] = 0;
        }
    }
    px
}

/// Generates with `o`, returns every mesh's positions.
///
/// # Safety
/// Live handles; `o`'s pointers valid.
unsafe fn run(ctx: LasvkContext, models: LasvkModels, o: &LasvkGenerateOptions) -> Vec<Vec<f32>> {
    let mut result = null_mut();
    // SAFETY: the caller's contract.
    unsafe {
        ok(lasvk_generate(ctx, models, o, &mut result));
        let mut count = 0;
        ok(lasvk_result_count(result, &mut count));
        let meshes = (0..count)
            .map(|i| {
                let mut mesh: LasvkMesh = std::mem::zeroed();
                mesh.struct_size = size_of::<LasvkMesh>() as u32;
                ok(lasvk_result_mesh(result, i, &mut mesh));
                std::slice::from_raw_parts(mesh.positions, mesh.vertex_count as usize * 3).to_vec()
            })
            .collect();
        ok(lasvk_result_destroy(result));
        meshes
    }
}

static LOG: Mutex<Vec<(u32, String)>> = Mutex::new(Vec::new());

unsafe extern "C" fn on_log(user: *mut c_void, level: u32, message: *const c_char) {
    assert_eq!(user as usize, 0x5EED, "the user pointer comes back");
    // SAFETY: a NUL-terminated message, valid during the call.
    let text = unsafe { CStr::from_ptr(message) }.to_string_lossy().into_owned();
    LOG.lock().unwrap().push((level, text));
}

#[test]
fn one_vit_handle_pixels_in_memory_and_every_sample_option() {
    let dir = std::env::temp_dir().join(format!("lasvk_capi_sketch2_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (occ, vit) = (dir.join("occ.safetensors"), dir.join("vit.safetensors"));
    lasvk_tests::models::write_sketch_occupancy_model(&occ, 16);
    lasvk_tests::models::write_vit(&vit, 14, false);
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let (occ_c, vit_c, sdf_c) = (cstring(&occ), cstring(&vit), cstring(&root.join("models/sdf.safetensors")));
    let rgba_png = root.join("tests/fixtures/sketch/rgba_224.png");
    let palette = cstring(&root.join("tests/fixtures/sketch/palette_200x180.png"));
    let decoded = image::open(&rgba_png).unwrap().to_rgba8();
    let rgba = decoded.as_raw();
    let gray = gray_sketch();
    let ctx = context();
    // SAFETY: (whole test) live handles; every pointer outlives the calls that read it.
    unsafe {
        ok(lasvk_context_set_log(ctx, Some(on_log), 0x5EED as *mut c_void));
        let mut models = null_mut();
        ok(lasvk_models_load(ctx, [source(&occ_c), source(&sdf_c)].as_ptr(), 2, &mut models));
        let mut vit_h = null_mut();
        ok(lasvk_vit_load(ctx, &source(&vit_c), 0, &mut vit_h));
        // From here on no call can read the ViT file.
        std::fs::remove_file(&vit).unwrap();

        // The same pixels from a file and from memory give the same mesh.
        let mut o = options();
        o.vit = vit_h;
        let png_c = cstring(&rgba_png);
        o.sketch_path = png_c.as_ptr();
        let from_file = run(ctx, models, &o);
        let img = image(LASVK_PIXELS_RGBA8, 224, 224, 224 * 4, rgba);
        o.sketch_path = null();
        o.sketch_image = &img;
        assert_eq!(run(ctx, models, &o), from_file, "RGBA pixels in memory vs the PNG file");

        // DDIM, keep-all and the grid frame, a free view, gray pixels with a padded stride.
        let mut padded = vec![0u8; 230 * 224];
        for y in 0..224 {
            padded[y * 230..y * 230 + 224].copy_from_slice(&gray[y * 224..(y + 1) * 224]);
        }
        let gray_img = image(LASVK_PIXELS_GRAY8, 224, 224, 230, &padded);
        o.sketch_image = &gray_img;
        o.flags = LASVK_GENERATE_DDIM | LASVK_GENERATE_KEEP_ALL | LASVK_GENERATE_GRID_FRAME;
        (o.view, o.view_kind, o.view_azimuth, o.view_elevation) = (null(), LASVK_VIEW_FREE, 30.0, 10.0);
        o.count = 2;
        let meshes = run(ctx, models, &o);
        assert_eq!(meshes.len(), 2);
        // The grid frame: every vertex inside [-1, 1]^3.
        assert!(meshes.iter().flatten().all(|v| v.abs() <= 1.0 + 1e-5));
        // No view and a mix of the two sketches (left / right), kernel size 2.
        o.view_kind = LASVK_VIEW_NONE;
        o.mix = LASVK_MIX_LEFT_RIGHT;
        o.mix_image = &img;
        (o.count, o.kernel_size, o.flags) = (1, 2.0, LASVK_GENERATE_KEEP_ALL);
        run(ctx, models, &o);
        let generations =
            LOG.lock().unwrap().iter().filter(|(l, m)| *l == LASVK_LOG_INFO && m.contains("shapes in")).count();
        assert_eq!(generations, 4, "one summary line per generation: {:?}", LOG.lock().unwrap());
        assert!(LOG.lock().unwrap().iter().any(|(l, m)| *l == LASVK_LOG_INFO && m == "occupancy: 2 steps"));

        // A palette PNG with transparency: the preprocessing warning reaches the log.
        (o.mix, o.mix_image, o.sketch_image, o.sketch_path) = (LASVK_MIX_NONE, null(), null(), palette.as_ptr());
        run(ctx, models, &o);
        assert!(LOG.lock().unwrap().iter().any(|(l, m)| *l == LASVK_LOG_WARNING && m.contains("palette PNG")));

        // The ViT handle keeps the context alive; destroying it twice is an error.
        expect(lasvk_context_destroy(ctx), LasvkErrorInUse, "ViTs");
        ok(lasvk_vit_destroy(vit_h));
        expect(lasvk_vit_destroy(vit_h), LasvkErrorInvalidHandle, "not live");
        o.vit = vit_h;
        expect(lasvk_generate(ctx, models, &o, &mut null_mut()), LasvkErrorInvalidHandle, "vit handle");
        ok(lasvk_models_destroy(models));

        // Occupancy-only models: one occupancy source, LASVK_GENERATE_OCCUPANCY_ONLY needed.
        let occ_only = cstring(&root.join("models/occupancy.safetensors"));
        ok(lasvk_models_load(ctx, &source(&occ_only), 1, &mut models));
        let mut o = options();
        (o.view, o.category) = (null(), c"chair".as_ptr());
        expect(lasvk_generate(ctx, models, &o, &mut null_mut()), LasvkErrorInvalidArgument, "OCCUPANCY_ONLY");
        o.flags = LASVK_GENERATE_OCCUPANCY_ONLY;
        let cubes = run(ctx, models, &o);
        assert!(!cubes[0].is_empty() && cubes[0].len().is_multiple_of(3));
        ok(lasvk_models_destroy(models));
        ok(lasvk_context_set_log(ctx, None, null_mut()));
        ok(lasvk_context_destroy(ctx));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn new_entry_points_reject_misuse() {
    // SAFETY: (whole test) valid pointers to deliberately wrong contents.
    unsafe {
        let version = CStr::from_ptr(lasvk_version()).to_str().unwrap();
        assert_eq!(version, env!("CARGO_PKG_VERSION"));
        assert_eq!(lasvk_api_version(), LASVK_API_VERSION);
        assert_eq!(LASVK_API_VERSION, 3);
        let ctx = context();
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let mut models = null_mut();
        ok(lasvk_models_load(ctx, null(), 0, &mut models));
        let mut vit = null_mut();
        let nowhere = source(c"/nonexistent/vit.safetensors");
        // lasvk_vit_load: handles, struct sizes, sources, output.
        expect(lasvk_vit_load(null_mut(), &nowhere, 0, &mut vit), LasvkErrorInvalidHandle, "null");
        expect(lasvk_vit_load(models.cast(), &nowhere, 0, &mut vit), LasvkErrorInvalidHandle, "not a context");
        expect(lasvk_vit_load(ctx, null(), 0, &mut vit), LasvkErrorInvalidArgument, "is null");
        expect(lasvk_vit_load(ctx, &nowhere, 0, null_mut()), LasvkErrorInvalidArgument, "output `vit`");
        for size in [0, size_of::<LasvkModelSource>() as u32 + 8] {
            let bad = LasvkModelSource { struct_size: size, ..source(c"x") };
            expect(lasvk_vit_load(ctx, &bad, 0, &mut vit), LasvkErrorStructSize, "struct_size");
        }
        expect(lasvk_vit_load(ctx, &nowhere, 0, &mut vit), LasvkErrorModel, "/nonexistent/vit.safetensors");
        let empty = LasvkModelSource { path: null(), ..nowhere };
        expect(lasvk_vit_load(ctx, &empty, 0, &mut vit), LasvkErrorInvalidArgument, "neither a path nor data");
        let reserved = LasvkModelSource { reserved: 1, ..nowhere };
        expect(lasvk_vit_load(ctx, &reserved, 0, &mut vit), LasvkErrorInvalidArgument, "reserved");
        let junk = [3u8; 40];
        let memory = LasvkModelSource {
            path: null(),
            data: junk.as_ptr(),
            size: junk.len(),
            name: c"junk.vit".as_ptr(),
            ..nowhere
        };
        expect(lasvk_vit_load(ctx, &memory, 0, &mut vit), LasvkErrorModel, "junk.vit");
        // lasvk_vit_destroy and lasvk_context_set_log: null, wrong-kind and destroyed handles.
        expect(lasvk_vit_destroy(null_mut()), LasvkErrorInvalidHandle, "null");
        expect(lasvk_vit_destroy(models.cast()), LasvkErrorInvalidHandle, "not a vit");
        expect(lasvk_context_set_log(null_mut(), Some(on_log), null_mut()), LasvkErrorInvalidHandle, "null");
        expect(lasvk_context_set_log(models.cast(), None, null_mut()), LasvkErrorInvalidHandle, "not a context");
        expect(lasvk_context_set_log(ctx, None, 8 as *mut c_void), LasvkErrorInvalidArgument, "`callback` is NULL");

        // Generate options: flags, enums, images and handles.
        let chair = CString::new(root.join("examples/sketches/chair_side-left.png").to_str().unwrap()).unwrap();
        let mut sketch_models = null_mut();
        ok(lasvk_models_load_bundled_sketch(ctx, LASVK_PRECISION_F32, &mut sketch_models));
        let gray = gray_sketch();
        let good = image(LASVK_PIXELS_GRAY8, 224, 224, 224, &gray);
        let try_options = |edit: &dyn Fn(&mut LasvkGenerateOptions), want: LasvkStatus, needle: &str| {
            let mut o = options();
            o.sketch_path = chair.as_ptr();
            edit(&mut o);
            let mut result = null_mut();
            expect(lasvk_generate(ctx, sketch_models, &o, &mut result), want, needle);
        };
        try_options(&|o| o.flags = 16, LasvkErrorInvalidArgument, "`flags` 0x10");
        try_options(&|o| o.view_kind = 7, LasvkErrorInvalidArgument, "`view_kind` 7");
        try_options(&|o| o.view_kind = LASVK_VIEW_FREE, LasvkErrorInvalidArgument, "leave it NULL");
        try_options(
            &|o| (o.view, o.view_kind, o.view_elevation) = (null(), LASVK_VIEW_FREE, 95.0),
            LasvkErrorInvalidArgument,
            "strictly between -90 and 90",
        );
        try_options(
            &|o| (o.view, o.view_kind, o.view_azimuth) = (null(), LASVK_VIEW_FREE, f64::NAN),
            LasvkErrorInvalidArgument,
            "finite",
        );
        try_options(&|o| o.kernel_size = f32::NAN, LasvkErrorInvalidArgument, "`kernel_size` NaN");
        try_options(&|o| o.mix = 3, LasvkErrorInvalidArgument, "`mix` 3");
        try_options(&|o| o.mix = LASVK_MIX_TOP_BOTTOM, LasvkErrorInvalidArgument, "needs the second sketch");
        try_options(&|o| o.mix_image = &good, LasvkErrorInvalidArgument, "needs `mix` TOP_BOTTOM or LEFT_RIGHT");
        try_options(&|o| o.sketch_image = &good, LasvkErrorInvalidArgument, "not both");
        try_options(&|o| o.category = c"chair".as_ptr(), LasvkErrorInvalidArgument, "not both");
        try_options(&|o| o.vit = ctx.cast(), LasvkErrorInvalidHandle, "not a vit");
        try_options(&|o| o.vit_path = c"/x.safetensors".as_ptr(), LasvkErrorInvalidArgument, "its own ViT");
        let mut o = options();
        o.view = c"side-left".as_ptr();
        for (img, status, needle) in [
            (image(0, 224, 224, 224, &gray), LasvkErrorInvalidArgument, "`sketch_image.format` 0"),
            (image(LASVK_PIXELS_GRAY8, 224, 224, 100, &gray), LasvkErrorInvalidArgument, "stride 100 is below"),
            (image(LASVK_PIXELS_GRAY8, 0, 224, 224, &gray), LasvkErrorInvalidArgument, "empty"),
            (LasvkSketchImage { pixels: null(), ..good }, LasvkErrorInvalidArgument, "`sketch_image.pixels` is null"),
            (LasvkSketchImage { reserved: 2, ..good }, LasvkErrorInvalidArgument, "reserved"),
            (LasvkSketchImage { struct_size: 0, ..good }, LasvkErrorStructSize, "sketch_image"),
            (LasvkSketchImage { struct_size: 4096, ..good }, LasvkErrorStructSize, "sketch_image"),
        ] {
            o.sketch_image = &img;
            let mut result = null_mut();
            expect(lasvk_generate(ctx, sketch_models, &o, &mut result), status, needle);
        }
        // Sketch options without a sketch.
        let mut o = options();
        o.category = c"chair".as_ptr();
        let mut result = null_mut();
        expect(lasvk_generate(ctx, models, &o, &mut result), LasvkErrorInvalidArgument, "need a sketch");
        ok(lasvk_models_destroy(sketch_models));
        ok(lasvk_models_destroy(models));
        ok(lasvk_context_destroy(ctx));
        // A destroyed context.
        expect(lasvk_vit_load(ctx, &nowhere, 0, &mut vit), LasvkErrorInvalidHandle, "not live");
        expect(lasvk_context_set_log(ctx, None, null_mut()), LasvkErrorInvalidHandle, "not live");
    }
}
