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

/// The R = 32 unconditional occupancy fixture model as a model file.
fn occupancy_model(path: &std::path::Path) {
    use lasvk_graph::model_file::{ModelFile, Stage};
    let bytes = std::fs::read(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/unet/occupancy.safetensors"),
    )
    .unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut tensors = std::collections::BTreeMap::new();
    for (name, view) in st.tensors() {
        if let Some(n) = name.strip_prefix("r32_uncond.param.") {
            let v: Vec<f32> = view.data().chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect();
            tensors.insert(n.to_string(), (view.shape().to_vec(), v));
        }
    }
    let config = [
        ("image_size", "32"),
        ("base_channels", "4"),
        ("attention_resolutions", "8"),
        ("num_heads", "1"),
        ("use_text_condition", "false"),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect();
    ModelFile { stage: Stage::Occupancy, config, info: Default::default(), tensors }.write(path, false).unwrap();
}

#[test]
fn sample_writes_meshes_and_rejects_bad_input() {
    let dir = std::env::temp_dir().join(format!("lasvk-sample-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (occ, sdf) = (dir.join("occ.safetensors"), dir.join("sdf.safetensors"));
    occupancy_model(&occ);
    let out = las_vk().arg("convert").arg(fixture("sdf_base2.ckpt")).arg("-o").arg(&sdf).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let sample = |extra: &[&str]| {
        let mut c = las_vk();
        c.arg("sample").arg("--model").arg(&occ).arg("--model").arg(&sdf).args(["--sdf-steps", "2"]);
        if !extra.contains(&"--steps") {
            c.args(["--steps", "3"]);
        }
        if !extra.contains(&"--out") {
            c.arg("--out").arg(dir.join("out"));
        }
        c.args(extra);
        c.output().unwrap()
    };
    for format in ["glb", "obj", "ply"] {
        let out = sample(&["--format", format, "--seed", "5"]);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{format}: {}\n{stdout}", String::from_utf8_lossy(&out.stderr));
        assert!(stdout.contains("triangles"), "{stdout}");
        let file = dir.join("out").join(format!("shape_0005_0.{format}"));
        let bytes = std::fs::read(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        match format {
            "glb" => {
                assert_eq!(&bytes[..4], b"glTF");
                assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize, bytes.len());
            }
            "obj" => assert!(String::from_utf8_lossy(&bytes).lines().any(|l| l.starts_with("f "))),
            _ => assert!(bytes.starts_with(b"ply\nformat binary_little_endian")),
        }
    }
    // Bad inputs: one line each, non-zero exit.
    let e = stderr_is_one_error_line(&sample(&["--category", "sofa"]));
    assert!(e.contains("unknown category `sofa`"), "{e}");
    let e = stderr_is_one_error_line(&sample(&["--category", "chair"]));
    assert!(e.contains("unconditional"), "{e}");
    let e = stderr_is_one_error_line(&sample(&["--steps", "0"]));
    assert!(e.contains("at least 1"), "{e}");
    let e = stderr_is_one_error_line(&sample(&["--guidance=-1"]));
    assert!(e.contains("guidance"), "{e}");
    std::fs::write(dir.join("afile"), b"x").unwrap();
    let e = stderr_is_one_error_line(&sample(&["--out", dir.join("afile").join("sub").to_str().unwrap()]));
    assert!(e.contains("afile"), "{e}");
    std::fs::write(dir.join("bad.safetensors"), b"garbage!garbage!").unwrap();
    let out = las_vk()
        .arg("sample")
        .arg("--model")
        .arg(dir.join("bad.safetensors"))
        .arg("--model")
        .arg(&sdf)
        .output()
        .unwrap();
    let e = stderr_is_one_error_line(&out);
    assert!(e.contains("bad.safetensors"), "{e}");
    let e = stderr_is_one_error_line(&las_vk().arg("sample").output().unwrap());
    assert!(e.contains("no model given"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
