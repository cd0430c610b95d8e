//! `las-vk convert` + `las-vk forward` on random-weight official-format sketch checkpoints
//! against the PyTorch reference of tools/fixtures/make_official_sketch_fixtures.py (every
//! predefined view, free views, kernel sizes 2 and 4, unmasked attention, with and without
//! self-attention, batch 1 and 2, the camera as --view or as a matrix), and forward's errors
//! for the sketch flags.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use lasvk_graph::npy;
use lasvk_tests::{assert_close_global, hash_uniform, Fixture};

/// The fixtures' grid, ViT width and token count (class token + 16 x 16 patches).
const R: usize = 32;
const WIDTH: usize = 32;
const TOKENS: usize = 257;

/// The CLI with validation on and a pipeline cache in `dir` (the forwards compile the same
/// pipelines; one cache per test, as concurrent writers would share its temporary file).
fn las_vk(dir: &Path) -> Command {
    let cache = dir.join("pipelines.bin");
    let mut c = Command::new(env!("CARGO_BIN_EXE_las-vk"));
    c.env_remove("LAS_VK_DEVICE").env("LAS_VK_VALIDATION", "true").arg("--pipeline-cache").arg(cache);
    c
}

fn one_error_line(out: &Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "expected failure, got success; stderr: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "expected one line, got:\n{err}");
    assert!(!err.contains("panicked"), "{err}");
    err
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lasvk-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `las-vk convert` of tests/fixtures/checkpoint/<name>.ckpt into `dir`.
fn convert(name: &str, dir: &Path) -> PathBuf {
    let ckpt = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/checkpoint").join(format!("{name}.ckpt"));
    let model = dir.join(format!("{name}.safetensors"));
    let out = las_vk(dir).arg("convert").arg(&ckpt).arg("-o").arg(&model).output().unwrap();
    assert!(out.status.success(), "{name}: {}", String::from_utf8_lossy(&out.stderr));
    model
}

fn npy_f32(dir: &Path, name: &str, shape: &[usize], values: &[f32]) -> PathBuf {
    let p = dir.join(format!("{name}.npy"));
    npy::write_f32(&p, shape, values).unwrap();
    p
}

/// `forward --model M --x --self-cond --log-snr --out` with hashed inputs for a batch.
fn forward(model: &Path, dir: &Path, batch: usize, seed: u64) -> Command {
    let n = batch * R * R * R;
    let x: Vec<f32> = hash_uniform(2500 + seed, n).iter().map(|v| v * 1.5).collect();
    let grid = [batch, 1, R, R, R];
    let mut c = las_vk(dir);
    c.arg("forward").arg("--model").arg(model);
    c.arg("--x").arg(npy_f32(dir, "x", &grid, &x));
    c.arg("--self-cond").arg(npy_f32(dir, "sc", &grid, &hash_uniform(2600 + seed, n)));
    c.arg("--out").arg(dir.join("y.npy"));
    c
}

/// Acceptance: convert + forward match the official U-Net's forward on the ViT tokens and P.
#[test]
fn convert_then_forward_sketch_checkpoints_match_pytorch() {
    let dir = temp_dir("forward-sketch");
    let models = ["sketch_attn", "sketch_noattn"].map(|n| (n, convert(n, &dir)));
    let fixture = Fixture::checkpoint("sketch_forward");
    let cases = fixture.cases();
    assert_eq!(cases.len(), 8);
    for case in cases {
        let (batch, seed) = (case.usize("batch"), case.usize("index") as u64);
        let ckpt = case.param_str("checkpoint");
        let model = &models.iter().find(|(n, _)| *n == ckpt).unwrap().1;
        let mut cmd = forward(model, &dir, batch, seed);
        let (log_snr, shape) = case.tensor("log_snr");
        cmd.arg("--log-snr").arg(npy_f32(&dir, "log_snr", &shape, &log_snr));
        let shared = case.flag("shared_tokens") || batch == 1;
        let tokens = hash_uniform(2700 + seed, if shared { 1 } else { batch } * TOKENS * WIDTH);
        let token_shape = if shared { vec![TOKENS, WIDTH] } else { vec![batch, TOKENS, WIDTH] };
        cmd.arg("--sketch-feature").arg(npy_f32(&dir, "tokens", &token_shape, &tokens));
        let kernel = case.f64("kernel");
        match case.param_str("camera") {
            "none" => {
                cmd.args(["--view", "none"]);
            }
            "view" => {
                cmd.args(["--view", case.param_str("view")]);
            }
            _ => {
                let (m, shape) = case.tensor("view_matrix");
                cmd.arg("--view-matrix").arg(npy_f32(&dir, "view", &shape, &m));
            }
        }
        // Kernel size 4 is the default: those cases leave the flag out.
        if case.param_str("camera") != "none" && kernel != 4.0 {
            cmd.arg("--kernel-size").arg(kernel.to_string());
        }
        let out = cmd.output().unwrap();
        assert!(out.status.success(), "{}: {}", case.name, String::from_utf8_lossy(&out.stderr));
        let y = npy::read(&dir.join("y.npy")).unwrap();
        assert_eq!(y.shape, vec![batch, 1, R, R, R], "{}", case.name);
        let got: Vec<f32> = y.floats.unwrap().into_iter().step_by(case.usize("stride")).collect();
        assert_close_global(&format!("forward {}", case.name), &got, &case.tensor("out_every3").0, 1e-4);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn forward_names_bad_sketch_input() {
    let dir = temp_dir("forward-sketch-errors");
    let sketch = convert("sketch_attn", &dir);
    let text = convert("occ_r32_text", &dir);
    let sdf = convert("sdf_r32", &dir);
    let tokens = |name: &str, shape: &[usize]| {
        let mut v = hash_uniform(1, shape.iter().product());
        if name.contains("nan") {
            v[7] = f32::NAN;
        }
        npy_f32(&dir, name, shape, &v)
    };
    let good = tokens("good", &[TOKENS, WIDTH]);
    let matrix = |name: &str, shape: &[usize]| {
        let mut v = vec![1.0f32; shape.iter().product()];
        if name.contains("nan") {
            v[3] = f32::NAN;
        }
        npy_f32(&dir, name, shape, &v)
    };
    // (extra arguments, what the one-line error must contain)
    let cases: Vec<(Vec<std::ffi::OsString>, &str)> = vec![
        (vec!["--view".into(), "front".into()], "give --sketch-feature"),
        (vec!["--sketch-feature".into(), good.clone().into()], "--view-matrix M.npy or --view V"),
        (
            vec!["--sketch-feature".into(), tokens("patches", &[256, WIDTH]).into(), "--view".into(), "0".into()],
            "expected (257, 32) or (2, 257, 32)",
        ),
        (
            vec!["--sketch-feature".into(), tokens("narrow", &[TOKENS, 16]).into(), "--view".into(), "0".into()],
            "shape [257, 16]",
        ),
        (
            vec!["--sketch-feature".into(), tokens("batch3", &[3, TOKENS, WIDTH]).into(), "--view".into(), "0".into()],
            "--sketch-feature",
        ),
        (
            vec!["--sketch-feature".into(), tokens("nan", &[TOKENS, WIDTH]).into(), "--view".into(), "0".into()],
            "element 7 is NaN",
        ),
        (
            vec!["--sketch-feature".into(), good.clone().into(), "--view-matrix".into(), matrix("m43", &[4, 3]).into()],
            "--view-matrix",
        ),
        (
            vec![
                "--sketch-feature".into(),
                good.clone().into(),
                "--view-matrix".into(),
                matrix("m3x44", &[3, 4, 4]).into(),
            ],
            "expected (4, 4), (3, 4), (2, 4, 4) or (2, 3, 4)",
        ),
        (
            vec![
                "--sketch-feature".into(),
                good.clone().into(),
                "--view-matrix".into(),
                matrix("nan_m", &[4, 4]).into(),
            ],
            "--view-matrix",
        ),
        (
            vec![
                "--sketch-feature".into(),
                good.clone().into(),
                "--view-matrix".into(),
                matrix("m44", &[4, 4]).into(),
                "--view".into(),
                "0".into(),
            ],
            "cannot be used with",
        ),
        (
            vec![
                "--sketch-feature".into(),
                good.clone().into(),
                "--view".into(),
                "0".into(),
                "--kernel-size".into(),
                "0.6".into(),
            ],
            "--kernel-size 0.6",
        ),
        (
            vec![
                "--sketch-feature".into(),
                good.clone().into(),
                "--view".into(),
                "0".into(),
                "--kernel-size".into(),
                "NaN".into(),
            ],
            "--kernel-size NaN",
        ),
        (
            vec![
                "--sketch-feature".into(),
                good.clone().into(),
                "--view".into(),
                "none".into(),
                "--kernel-size".into(),
                "2".into(),
            ],
            "no effect with --view none",
        ),
        (vec!["--sketch-feature".into(), good.clone().into(), "--view".into(), "7".into()], "out of range (0-4)"),
        (
            vec![
                "--sketch-feature".into(),
                good.clone().into(),
                "--view".into(),
                "0".into(),
                "--category".into(),
                "chair".into(),
            ],
            "--category cannot be used",
        ),
    ];
    for (args, want) in cases {
        let mut cmd = forward(&sketch, &dir, 2, 0);
        cmd.args(["--log-snr", "0.5"]).args(&args);
        let e = one_error_line(&cmd.output().unwrap());
        assert!(e.contains(want), "{args:?}: want `{want}` in: {e}");
    }
    // The sketch flags on other kinds of model, and --coords on an occupancy model.
    let mut cmd = forward(&text, &dir, 2, 0);
    cmd.args(["--log-snr", "0.5", "--category", "chair", "--view", "front"]);
    let e = one_error_line(&cmd.output().unwrap());
    assert!(e.contains("text-conditioned: --view cannot be used"), "{e}");
    let mut cmd = forward(&sketch, &dir, 2, 0);
    cmd.args(["--log-snr", "0.5", "--coords"]).arg(&good);
    let e = one_error_line(&cmd.output().unwrap());
    assert!(e.contains("--coords cannot be used"), "{e}");
    let x = npy_f32(&dir, "sdf_x", &[8, 1], &[0.0; 8]);
    let out = las_vk(&dir)
        .arg("forward")
        .arg("--model")
        .arg(&sdf)
        .arg("--x")
        .arg(&x)
        .args(["--log-snr", "0.5", "--view", "front", "--out"])
        .arg(dir.join("y.npy"))
        .output()
        .unwrap();
    let e = one_error_line(&out);
    assert!(e.contains("SDF model: --view cannot be used"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
