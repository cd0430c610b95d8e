//! The `las-vk` binary: device listing and its errors.

use std::process::Command;

fn las_vk() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_las-vk"));
    c.env_remove("LAS_VK_DEVICE").env("LAS_VK_VALIDATION", "true").arg("--no-pipeline-cache");
    c
}

fn stderr_is_one_error_line(out: &std::process::Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "expected failure, got success; stderr: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "expected one line, got:\n{err}");
    assert!(err.starts_with("error: ") && !err.contains("panicked"), "{err}");
    err
}

#[test]
fn devices_lists_llvmpipe_as_chosen_on_cpu_only_machines() {
    let out = las_vk().arg("devices").output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "stdout: {text}\nstderr: {}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("<- chosen"), "{text}");
    assert!(text.contains("subgroup size") && text.contains("memory heaps"), "{text}");
    // Where Mesa's CPU driver is installed (as the README's setup does), it must be listed.
    let lavapipe_installed = std::fs::read_dir("/usr/share/vulkan/icd.d")
        .map(|d| d.flatten().any(|e| e.file_name().to_string_lossy().starts_with("lvp_icd")))
        .unwrap_or(false);
    if lavapipe_installed {
        assert!(text.contains("llvmpipe"), "{text}");
    }
}

#[test]
fn no_driver_is_a_clear_error() {
    let out = las_vk()
        .arg("devices")
        .env("VK_ICD_FILENAMES", "/nonexistent")
        .env("VK_DRIVER_FILES", "/nonexistent")
        .output()
        .unwrap();
    let err = stderr_is_one_error_line(&out);
    assert!(err.contains("Vulkan"), "{err}");
}

#[test]
fn unknown_device_lists_what_exists() {
    let out = las_vk().args(["devices", "--device", "no-such-gpu"]).output().unwrap();
    let err = stderr_is_one_error_line(&out);
    assert!(err.contains("no-such-gpu") && err.contains("available:"), "{err}");
}
