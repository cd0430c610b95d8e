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

fn fixture(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/checkpoint").join(name)
}

#[test]
fn convert_writes_a_model_file_and_names_problems() {
    use lasvk_graph::model_file::{ModelFile, Stage};
    let dir = std::env::temp_dir().join(format!("lasvk-convert-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (half, name) in [(false, "sdf.safetensors"), (true, "sdf16.safetensors")] {
        let out_path = dir.join(name);
        let mut cmd = las_vk();
        cmd.arg("convert").arg(fixture("sdf_base2.ckpt")).arg("-o").arg(&out_path);
        if half {
            cmd.arg("--half");
        }
        let out = cmd.output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("sdf model, EMA weights, 151 tensors") && text.contains("base_channels=2"), "{text}");
        let m = ModelFile::open(&out_path).unwrap();
        assert_eq!(m.stage, Stage::Sdf);
        assert_eq!(m.config["sdf_clip_value"], "0.05");
        assert_eq!(m.info["weights"], "ema");
        assert!(m.info["hyper_parameters"].contains("\"noise_schedule\":\"linear\""));
        let (shape, values) = &m.tensors["out.weights"];
        assert_eq!(shape, &vec![27, 2, 1]);
        assert!(values.iter().all(|v| v.is_finite()));
    }
    // f16 storage is half the size.
    let full = std::fs::metadata(dir.join("sdf.safetensors")).unwrap().len();
    let half = std::fs::metadata(dir.join("sdf16.safetensors")).unwrap().len();
    assert!(half * 10 < full * 6, "{half} vs {full}");

    let err = stderr_is_one_error_line(
        &las_vk().arg("convert").arg(dir.join("nope.ckpt")).arg("-o").arg(dir.join("x")).output().unwrap(),
    );
    assert!(err.contains("nope.ckpt") && err.contains("No such file"), "{err}");
    // Not a checkpoint: a model file fed back in.
    let err = stderr_is_one_error_line(
        &las_vk().arg("convert").arg(dir.join("sdf.safetensors")).arg("-o").arg(dir.join("y")).output().unwrap(),
    );
    assert!(err.contains("not a zip archive"), "{err}");
    assert!(!dir.join("y").exists() && !dir.join("y.tmp-partial").exists(), "no output on failure");
    // A truncated model file is named as such.
    let bytes = std::fs::read(dir.join("sdf.safetensors")).unwrap();
    std::fs::write(dir.join("cut.safetensors"), &bytes[..bytes.len() / 2]).unwrap();
    let e = ModelFile::open(&dir.join("cut.safetensors")).unwrap_err().to_string();
    assert!(e.contains("cut.safetensors") && e.contains("truncated"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
