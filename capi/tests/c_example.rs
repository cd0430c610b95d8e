//! examples/c/attach_chair.c, built against include/las_vk.h only and linked with the cdylib,
//! runs on the default Vulkan device with the validation layer on and AddressSanitizer's leak
//! checker, and checks the mesh it gets back (as host arrays and as Vulkan buffers). The leak
//! check links capi/tests/keep_libraries_loaded.c, so a driver's bookkeeping held in its
//! globals is not reported once the loader unloads it.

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
