//! Helpers of the CLI tests: the binary with validation on, error checks, fixture models.
#![allow(dead_code)]

use std::process::Command;

/// `las-vk` with validation on, no pipeline cache and the device from the machine's default.
pub fn las_vk() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_las-vk"));
    c.env_remove("LAS_VK_DEVICE").env("LAS_VK_VALIDATION", "true").arg("--no-pipeline-cache");
    c
}

pub fn stderr_is_one_error_line(out: &std::process::Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "expected failure, got success; stderr: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "expected one line, got:\n{err}");
    assert!(err.starts_with("error: ") && !err.contains("panicked"), "{err}");
    err
}

pub fn fixture(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/checkpoint").join(name)
}

/// The R = 32 unconditional occupancy fixture model as a model file.
pub fn occupancy_model(path: &std::path::Path) {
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
