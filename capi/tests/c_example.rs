//! The C examples, built against include/las_vk.h only and linked with the cdylib, run on the
//! default Vulkan device with the validation layer on and AddressSanitizer's leak checker:
//! examples/c/attach_chair.c checks the mesh it gets back (as host arrays and as Vulkan
//! buffers); examples/c/sketch_memory.c (also under UndefinedBehaviorSanitizer) generates from
//! a sketch in memory with one ViT handle. The leak check links
//! capi/tests/keep_libraries_loaded.c, so a driver's bookkeeping held in its globals is not
//! reported once the loader unloads it.

use std::path::{Path, PathBuf};

use std::process::Command;

/// target/<profile>/deps: where `cargo test` writes the liblas_vk.so it builds with this
/// test (it copies it up to target/<profile> only on `cargo build`).
fn library_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    exe.parent().expect("test binary in target/<profile>/deps").to_path_buf()
}

#[test]
fn c_example_attaches_generates_and_reads_back_buffers() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let lib = library_dir();
    assert!(
        lib.join("liblas_vk.so").exists(),
        "{} has no liblas_vk.so (cargo builds the cdylib with the tests)",
        lib.display()
    );
    let out = std::env::temp_dir().join(format!("lasvk_attach_chair_{}", std::process::id()));
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let build = Command::new(&cc)
        .args(["-std=c11", "-Wall", "-Wextra", "-Werror", "-g", "-fsanitize=address", "-fno-omit-frame-pointer"])
        .arg("-I")
        .arg(root.join("include"))
        .arg(root.join("examples/c/attach_chair.c"))
        // Keeps the driver libraries mapped for the leak check (why: the file's comment).
        .arg(root.join("capi/tests/keep_libraries_loaded.c"))
        .arg("-L")
        .arg(&lib)
        .args(["-llas_vk", "-lvulkan", "-lm"])
        .arg(format!("-Wl,-rpath,{}", lib.display()))
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap_or_else(|e| panic!("running {cc}: {e} (install build-essential)"));
    assert!(build.status.success(), "building the C example failed:\n{}", String::from_utf8_lossy(&build.stderr));

    // Few steps: this checks the plumbing, not the shape.
    let run = Command::new(&out)
        .args(["3", "2"])
        // cargo's LD_LIBRARY_PATH also lists target/<profile>, where a stale copy may lie;
        // the example finds the fresh library through its rpath.
        .env_remove("LD_LIBRARY_PATH")
        .env("ASAN_OPTIONS", "detect_leaks=1:abort_on_error=0")
        .output()
        .expect("running the C example");
    let _ = std::fs::remove_file(&out);
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        run.status.success() && stdout.contains("\nok\n"),
        "C example failed ({}):\n{stdout}\n{stderr}",
        run.status
    );
    assert!(!stderr.contains("LeakSanitizer") && !stderr.contains("validation:"), "{stderr}");
    assert!(stdout.contains("chair: ") && stdout.contains("las-vk attached to"), "{stdout}");
}

/// examples/c/sketch_memory.c under AddressSanitizer and UndefinedBehaviorSanitizer with the
/// validation layer on: pixels from memory, one ViT handle whose file is deleted after
/// loading (so the two generations provably do not read it), keep-all and DDIM.
#[test]
fn c_sketch_example_reuses_one_vit_under_sanitizers() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let lib = library_dir();
    let dir = std::env::temp_dir().join(format!("lasvk_sketch_memory_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (occ, vit, exe) = (dir.join("occ.safetensors"), dir.join("vit.safetensors"), dir.join("sketch_memory"));
    lasvk_tests::models::write_sketch_occupancy_model(&occ, 16);
    lasvk_tests::models::write_vit(&vit, 14, false);
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let build = Command::new(&cc)
        .args(["-std=c11", "-Wall", "-Wextra", "-Werror", "-g", "-fno-omit-frame-pointer"])
        .args(["-fsanitize=address,undefined", "-fno-sanitize-recover=undefined"])
        .arg("-I")
        .arg(root.join("include"))
        .arg(root.join("examples/c/sketch_memory.c"))
        .arg(root.join("capi/tests/keep_libraries_loaded.c"))
        .arg("-L")
        .arg(&lib)
        .args(["-llas_vk", "-lvulkan"])
        .arg(format!("-Wl,-rpath,{}", lib.display()))
        .arg("-o")
        .arg(&exe)
        .output()
        .unwrap_or_else(|e| panic!("running {cc}: {e} (install build-essential)"));
    assert!(build.status.success(), "building the C example failed:\n{}", String::from_utf8_lossy(&build.stderr));
    let run = Command::new(&exe)
        .arg(&occ)
        .arg(root.join("models/sdf.safetensors"))
        .arg(&vit)
        .args(["2", "1", "--unlink-vit"])
        .env_remove("LD_LIBRARY_PATH")
        .env("ASAN_OPTIONS", "detect_leaks=1:abort_on_error=0")
        .env("UBSAN_OPTIONS", "print_stacktrace=1")
        .output()
        .expect("running the C sketch example");
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        run.status.success() && stdout.contains("\nok\n"),
        "C sketch example failed ({}):\n{stdout}\n{stderr}",
        run.status
    );
    assert!(!vit.exists(), "the example deletes the ViT file after loading it");
    for finding in ["LeakSanitizer", "AddressSanitizer", "runtime error", "validation:"] {
        assert!(!stderr.contains(finding), "{finding}: {stderr}");
    }
    assert_eq!(stdout.matches("generation ").count(), 2, "{stdout}");
    assert!(stdout.contains("info: occupancy: 2 steps"), "{stdout}");
    let _ = std::fs::remove_dir_all(&dir);
}
