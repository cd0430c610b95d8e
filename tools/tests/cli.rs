//! The `las-vk` binary: device listing and its errors.

mod common;

use common::{fixture, las_vk, occupancy_model, stderr_is_one_error_line};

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
    // Mesa 22.3's lavapipe has no VK_KHR_cooperative_matrix.
    assert!(text.contains("cooperative matrices (16x16x16 f16, f32 accumulation):"), "{text}");
    let lavapipe = text.lines().skip_while(|l| !l.contains("llvmpipe")).take(8).collect::<Vec<_>>().join("\n");
    if !lavapipe.is_empty() {
        assert!(lavapipe.contains("f32 accumulation): no"), "{lavapipe}");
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
            cmd.args(["--precision", "f16"]);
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
    // The coarse preview needs only the occupancy model.
    let out = las_vk()
        .arg("sample")
        .arg("--model")
        .arg(&occ)
        .args(["--stage", "occupancy", "--steps", "2", "--format", "obj", "--seed", "9"])
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let cubes = std::fs::read_to_string(dir.join("out").join("shape_0009_0.obj")).unwrap();
    assert!(cubes.lines().filter(|l| l.starts_with("f ")).count() % 2 == 0 && cubes.contains("vn 0 0 1"), "cube faces");
    // Bad inputs: one line each, non-zero exit.
    let e = stderr_is_one_error_line(&sample(&["--category", "sofa"]));
    assert!(e.contains("'sofa'") && e.contains("--category") && e.contains("chair, table"), "{e}");
    let e = stderr_is_one_error_line(&sample(&["--category", "chair"]));
    assert!(e.contains("unconditional"), "{e}");
    let e = stderr_is_one_error_line(&sample(&["--steps", "0"]));
    assert!(e.contains("--steps") && e.contains("1..=1000"), "{e}");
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
    assert!(e.contains("text-conditioned: give --category"), "bundled model: {e}");
    let e = stderr_is_one_error_line(&las_vk().args(["sample", "--model"]).arg(&sdf).output().unwrap());
    assert!(e.contains("pass both stages"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bundled_model_samples_renders_and_evaluates() {
    let dir = std::env::temp_dir().join(format!("lasvk-cli-bundled-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = las_vk()
        .args([
            "sample",
            "--category",
            "chair",
            "--num",
            "2",
            "--steps",
            "3",
            "--sdf-steps",
            "2",
            "--preview",
            "--grid",
            "--size",
            "96",
        ])
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for f in ["chair_0000_0.glb", "chair_0000_1.glb", "chair_0000_0.png", "chair_0000_1.png", "chair_0000_grid.png"] {
        assert!(dir.join(f).is_file(), "{f} written");
    }
    let png = std::fs::read(dir.join("chair_0000_0.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), 96, "image width");
    assert!(!std::fs::read_dir(&dir).unwrap().any(|e| e.unwrap().file_name().to_string_lossy().contains("partial")));
    // `render` on the written meshes: one image, then a contact sheet of two.
    let render = |args: &[&str]| las_vk().arg("render").args(args).current_dir(&dir).output().unwrap();
    let out = render(&["chair_0000_0.glb", "-o", "one.png", "--camera", "front", "--size", "64"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = render(&["chair_0000_0.glb", "chair_0000_1.glb", "-o", "two.png", "--size", "40", "--columns", "2"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let sheet = std::fs::read(dir.join("two.png")).unwrap();
    assert_eq!(u32::from_be_bytes(sheet[16..20].try_into().unwrap()), 2 * 40 + 3 * 8, "sheet width");
    let e = stderr_is_one_error_line(&render(&["missing.glb", "-o", "x.png"]));
    assert!(e.contains("missing.glb"), "{e}");
    let e = stderr_is_one_error_line(&render(&["chair_0000_0.glb", "-o", "x.jpg"]));
    assert!(e.contains("x.jpg"), "{e}");
    let e = stderr_is_one_error_line(&render(&["chair_0000_0.glb", "-o", "x.png", "--camera", "sideways"]));
    assert!(e.contains("sideways"), "{e}");
    // `eval` of the two chairs against themselves: every nearest reference is a chair.
    let json = dir.join("eval.json");
    let out = las_vk().args(["eval"]).arg(&dir).arg(&dir).args(["--points", "256", "-o"]).arg(&json).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).expect("valid JSON");
    let chair = &v["categories"]["chair"];
    assert_eq!((chair["generated"].as_u64(), chair["reference"].as_u64()), (Some(2), Some(2)), "{v}");
    assert_eq!(chair["category_accuracy"].as_f64(), Some(1.0), "{v}");
    assert_eq!(v["mean"]["category_accuracy"].as_f64(), Some(1.0), "{v}");
    let e = stderr_is_one_error_line(&las_vk().args(["eval"]).arg(&dir).arg(dir.join("nowhere")).output().unwrap());
    assert!(e.contains("nowhere"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Tensors of one fixture case ("<case>.<name>", f32 / i32) from a safetensors file.
fn fixture_case(
    file: &str,
    case: &str,
) -> std::collections::BTreeMap<String, (Vec<usize>, Vec<u8>, safetensors::Dtype)> {
    let bytes =
        std::fs::read(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures").join(file)).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    st.tensors()
        .into_iter()
        .filter_map(|(n, v)| {
            let rest = n.strip_prefix(&format!("{case}."))?.to_string();
            Some((rest, (v.shape().to_vec(), v.data().to_vec(), v.dtype())))
        })
        .collect()
}

fn f32s(b: &[u8]) -> Vec<f32> {
    b.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect()
}

fn write_npy_i32(path: &std::path::Path, shape: &[usize], data: &[u8]) {
    let values: Vec<i32> = data.chunks_exact(4).map(|c| i32::from_le_bytes(c.try_into().unwrap())).collect();
    lasvk_graph::npy::write_i32(path, shape, &values).unwrap();
}

fn max_rel(got: &[f32], want: &[f32]) -> f64 {
    let m = want.iter().fold(0f64, |m, &v| m.max(f64::from(v).abs()));
    got.iter().zip(want).map(|(&g, &w)| (f64::from(g) - f64::from(w)).abs()).fold(0.0, f64::max) / m
}

#[test]
fn forward_reproduces_the_reference_networks() {
    use lasvk_graph::model_file::{ModelFile, Stage};
    use lasvk_graph::npy;
    let dir = std::env::temp_dir().join(format!("lasvk-forward-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let model_file = |case: &std::collections::BTreeMap<String, (Vec<usize>, Vec<u8>, safetensors::Dtype)>,
                      stage,
                      config: &[(&str, &str)],
                      path: &std::path::Path| {
        let tensors = case
            .iter()
            .filter_map(|(k, (s, b, _))| Some((k.strip_prefix("param.")?.to_string(), (s.clone(), f32s(b)))))
            .collect();
        let config = config.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        ModelFile { stage, config, info: Default::default(), tensors }.write(path, false).unwrap();
    };
    // SDF: the ocnn base-8 U-Net on two shapes, rows in ocnn's order.
    let c = fixture_case("sparse/unet.safetensors", "batch2");
    model_file(&c, Stage::Sdf, &[("base_channels", "8"), ("base_size", "32")], &dir.join("sdf.safetensors"));
    write_npy_i32(&dir.join("coords.npy"), &c["x_coords"].0, &c["x_coords"].1);
    npy::write_f32(&dir.join("x.npy"), &c["x"].0, &f32s(&c["x"].1)).unwrap();
    npy::write_f32(&dir.join("t.npy"), &c["t"].0, &f32s(&c["t"].1)).unwrap();
    let out = las_vk()
        .arg("forward")
        .arg("--model")
        .arg(dir.join("sdf.safetensors"))
        .arg("--coords")
        .arg(dir.join("coords.npy"))
        .arg("--x")
        .arg(dir.join("x.npy"))
        .arg("--log-snr")
        .arg(dir.join("t.npy"))
        .arg("--out")
        .arg(dir.join("y.npy"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let y = npy::read(&dir.join("y.npy")).unwrap().floats.unwrap();
    let e = max_rel(&y, &f32s(&c["out"].1));
    assert!(e <= 1e-4, "SDF forward: max rel error {e:.2e}");
    // A leaf set missing one leaf of a block is rejected.
    let (shape, bytes) = (&c["x_coords"].0, &c["x_coords"].1);
    write_npy_i32(&dir.join("partial.npy"), &[shape[0] - 1, 4], &bytes[16..]);
    npy::write_f32(&dir.join("x1.npy"), &[shape[0] - 1, 1], &f32s(&c["x"].1)[1..]).unwrap();
    let out = las_vk()
        .arg("forward")
        .arg("--model")
        .arg(dir.join("sdf.safetensors"))
        .arg("--coords")
        .arg(dir.join("partial.npy"))
        .arg("--x")
        .arg(dir.join("x1.npy"))
        .args(["--log-snr", "-1.5", "--out"])
        .arg(dir.join("y1.npy"))
        .output()
        .unwrap();
    let err = stderr_is_one_error_line(&out);
    assert!(err.contains("not a union of complete 2x2x2 blocks"), "{err}");

    // Occupancy: R = 8, text-conditioned, attention, batch 2.
    let c = fixture_case("unet/occupancy.safetensors", "r8_text");
    let cfg = [
        ("image_size", "8"),
        ("base_channels", "8"),
        ("attention_resolutions", "4"),
        ("num_heads", "2"),
        ("use_text_condition", "true"),
    ];
    model_file(&c, Stage::Occupancy, &cfg, &dir.join("occ.safetensors"));
    for k in ["x", "self_cond", "log_snr", "text"] {
        npy::write_f32(&dir.join(format!("{k}.npy")), &c[k].0, &f32s(&c[k].1)).unwrap();
    }
    let out = las_vk()
        .arg("forward")
        .arg("--model")
        .arg(dir.join("occ.safetensors"))
        .arg("--x")
        .arg(dir.join("x.npy"))
        .arg("--self-cond")
        .arg(dir.join("self_cond.npy"))
        .arg("--log-snr")
        .arg(dir.join("log_snr.npy"))
        .arg("--text-feature")
        .arg(dir.join("text.npy"))
        .arg("--out")
        .arg(dir.join("occ_y.npy"))
        .args(["--repeat", "3", "--timing"])
        .arg(dir.join("timing.json"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let y = npy::read(&dir.join("occ_y.npy")).unwrap();
    assert_eq!(y.shape, vec![2, 1, 8, 8, 8]);
    let e = max_rel(&y.floats.unwrap(), &f32s(&c["out"].1));
    assert!(e <= 1e-4, "occupancy forward: max rel error {e:.2e}");
    // --repeat 3 --timing: three wall and three GPU times, each positive.
    let timing: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("timing.json")).unwrap()).unwrap();
    for key in ["forward_ms", "gpu_ms"] {
        let v = timing[key].as_array().unwrap_or_else(|| panic!("{key} in {timing}"));
        assert_eq!(v.len(), 3, "{key}: {timing}");
        assert!(v.iter().all(|t| t.as_f64().is_some_and(|t| t > 0.0)), "{key}: {timing}");
    }
    let out = las_vk()
        .args(["forward", "--model", "m", "--x", "x", "--log-snr", "0", "--out", "y", "--repeat", "10001"])
        .output()
        .unwrap();
    let err = stderr_is_one_error_line(&out);
    assert!(err.contains("--repeat") && err.contains("10001"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Acceptance: `las-vk convert` + `las-vk forward` reproduce the PyTorch / ocnn forward of
/// random-weight official-format checkpoints (occupancy R = 32 unconditional and
/// text-conditioned, batch 2; R = 64 text-conditioned with attention at 16^3 and 8^3, batch 1;
/// SDF Rb = 64 with clipped boundary leaves, batch 1; SDF Rb = 32, batch 2).
#[test]
fn convert_then_forward_matches_the_references() {
    use lasvk_graph::npy;
    let dir = std::env::temp_dir().join(format!("lasvk-convert-forward-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for case in ["occ_r32_uncond", "occ_r32_text", "occ_r64_text", "sdf_r64", "sdf_r32"] {
        let model = dir.join(format!("{case}.safetensors"));
        let out = las_vk().arg("convert").arg(fixture(&format!("{case}.ckpt"))).arg("-o").arg(&model).output().unwrap();
        assert!(out.status.success(), "{case}: {}", String::from_utf8_lossy(&out.stderr));
        let bytes = std::fs::read(fixture(&format!("{case}.io.safetensors"))).unwrap();
        let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
        let t = |k: &str| st.tensor(k).map(|v| (v.shape().to_vec(), v.data().to_vec())).ok();
        let mut cmd = las_vk();
        cmd.arg("forward").arg("--model").arg(&model).arg("--out").arg(dir.join("y.npy"));
        for (key, flag) in [
            ("x", "--x"),
            ("self_cond", "--self-cond"),
            ("log_snr", "--log-snr"),
            ("t", "--log-snr"),
            ("text", "--text-feature"),
        ] {
            if let Some((shape, data)) = t(key) {
                let p = dir.join(format!("{key}.npy"));
                npy::write_f32(&p, &shape, &f32s(&data)).unwrap();
                cmd.arg(flag).arg(&p);
            }
        }
        if let Some((shape, data)) = t("coords") {
            let p = dir.join("coords.npy");
            write_npy_i32(&p, &shape, &data);
            cmd.arg("--coords").arg(&p);
        }
        let out = cmd.output().unwrap();
        assert!(out.status.success(), "{case}: {}", String::from_utf8_lossy(&out.stderr));
        let y = npy::read(&dir.join("y.npy")).unwrap().floats.unwrap();
        let e = max_rel(&y, &f32s(&t("out").unwrap().1));
        assert!(e <= 1e-4, "{case}: max |out - ref| / max |ref| = {e:.2e}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn profile_prints_tables_and_writes_a_valid_trace() {
    let dir = std::env::temp_dir().join(format!("lasvk-cli-profile-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let trace = dir.join("t.json");
    let out = las_vk()
        .args(["profile", "--category", "table", "--steps", "2", "--sdf-steps", "2", "--no-peak", "--trace"])
        .arg(&trace)
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for want in ["stage", "occupancy", "handoff", "sdf", "kernel family", "conv3d", "sparse_conv", "layer"] {
        assert!(text.contains(want), "`{want}` in:\n{text}");
    }
    // The dispatches account for the stage's time (measured about 97-99 % on lavapipe; the
    // bound leaves room for a loaded machine): chained timestamps charge every launch, and the
    // warm-up run leaves no shader compile in the profiled run.
    for stage in ["occupancy", "handoff", "sdf"] {
        let row = text.lines().find(|l| l.split_whitespace().next() == Some(stage)).expect("stage row");
        let share: f64 = row.split_whitespace().nth(6).and_then(|v| v.strip_suffix('%')).unwrap().parse().unwrap();
        assert!(share >= 80.0, "{stage}: dispatches cover {share} % of the stage:\n{text}");
    }
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&trace).unwrap()).expect("valid JSON");
    let events = v["traceEvents"].as_array().expect("traceEvents");
    let complete: Vec<_> = events.iter().filter(|e| e["ph"] == "X").collect();
    assert!(complete.len() > 100, "{} dispatch events", complete.len());
    assert!(complete
        .iter()
        .all(|e| e["ts"].as_f64().is_some_and(|t| t >= 0.0) && e["dur"].as_f64().is_some_and(|d| d >= 0.0)));
    assert!(events.iter().any(|e| e["ph"] == "M" && e["args"]["name"] == "sdf"), "a track per stage");
    let e = stderr_is_one_error_line(
        &las_vk().args(["profile", "--category", "chair", "--trace", "t.txt"]).output().unwrap(),
    );
    assert!(e.contains("t.txt"), "{e}");
    // --json: the summary as one object on stdout (a one-step occupancy run keeps it short).
    let out = las_vk()
        .args(["profile", "--category", "chair", "--stage", "occupancy", "--steps", "1", "--warmup", "0", "--no-peak"])
        .args(["--json", "-o"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object on stdout");
    let occ = v["stages"].as_array().unwrap().iter().find(|s| s["stage"] == "occupancy").expect("occupancy stage");
    assert!(occ["dispatches"].as_u64().unwrap() > 10 && occ["gpu_ms"].as_f64().unwrap() > 0.0, "{v}");
    assert!(
        v["kernel_families"]
            .as_array()
            .unwrap()
            .iter()
            .any(|f| f["name"].as_str().is_some_and(|n| n.starts_with("conv3d"))),
        "{v}"
    );
    assert!(v["peak_fma_gflops"].is_null() && v["device"].is_string(), "{v}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn convert_vit_then_features_of_the_white_image() {
    let dir = std::env::temp_dir().join(format!("lasvk_cli_vit_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = dir.join("open_clip.safetensors");
    lasvk_tests::models::write_vit(&src, 56, true);
    let vit = dir.join("vit.safetensors");
    let out = las_vk()
        .arg("convert-vit")
        .arg(&src)
        .arg("-o")
        .arg(&vit)
        .args(["--precision", "f16", "--vit-heads", "2"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("OpenCLIP layout") && stdout.contains("2 heads") && stdout.contains("f16"), "{stdout}");
    let feats = dir.join("white.npy");
    let out = las_vk().args(["vit-features", "--white", "--vit"]).arg(&vit).arg("-o").arg(&feats).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let arr = lasvk_graph::npy::read(&feats).unwrap();
    let (shape, v) = arr.into_floats("white.npy").unwrap();
    assert_eq!(shape, [17, 16]);
    assert!(v.iter().all(|x| x.is_finite()) && v.iter().any(|&x| x != 0.0));
    // Errors: a non-ViT file, and neither a sketch nor --white.
    let junk = dir.join("junk.safetensors");
    std::fs::write(&junk, b"not a file").unwrap();
    let e = stderr_is_one_error_line(
        &las_vk().arg("convert-vit").arg(&junk).arg("-o").arg(dir.join("x.safetensors")).output().unwrap(),
    );
    assert!(e.contains("junk.safetensors"), "{e}");
    assert!(!dir.join("x.safetensors").exists(), "no output on failure");
    let e = stderr_is_one_error_line(
        &las_vk().args(["vit-features", "--vit"]).arg(&vit).arg("-o").arg(&feats).output().unwrap(),
    );
    assert!(e.contains("--white"), "{e}");
    let e = stderr_is_one_error_line(
        &las_vk()
            .args(["vit-features", "--vit"])
            .arg(&vit)
            .arg(dir.join("nope.png"))
            .arg("-o")
            .arg(&feats)
            .output()
            .unwrap(),
    );
    assert!(e.contains("nope.png"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sample_with_a_sketch_a_view_and_a_mix() {
    let dir = std::env::temp_dir().join(format!("lasvk_cli_sketch_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let vit_src = dir.join("open_clip.safetensors");
    lasvk_tests::models::write_vit(&vit_src, 14, true);
    let vit = dir.join("vit.safetensors");
    assert!(las_vk()
        .arg("convert-vit")
        .arg(&vit_src)
        .arg("-o")
        .arg(&vit)
        .args(["--vit-heads", "2"])
        .status()
        .unwrap()
        .success());
    let occ = dir.join("sketch_occ.safetensors");
    lasvk_tests::models::write_sketch_occupancy_model(&occ, 16);
    let sketches = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/sketch");
    let (a, b) = (sketches.join("rgba_224.png"), sketches.join("gray_150.png"));
    let out = dir.join("out");
    let sample = |extra: &[&str]| {
        let mut c = las_vk();
        c.args(["sample", "--stage", "occupancy", "--steps", "2", "--guidance", "2"]).arg("--model").arg(&occ);
        c.arg("--vit").arg(&vit).arg("--out").arg(&out).args(extra);
        c.output().unwrap()
    };
    for (extra, file) in [
        (vec!["--sketch", a.to_str().unwrap(), "--view", "side-left"], "sketch_rgba_224_0000_0.glb"),
        (vec!["--sketch", a.to_str().unwrap(), "--view", "none"], "sketch_rgba_224_0000_0.glb"),
        (vec!["--sketch", a.to_str().unwrap(), "--view", "30,10", "--kernel-size", "2"], "sketch_rgba_224_0000_0.glb"),
    ] {
        let o = sample(&extra);
        assert!(o.status.success(), "{extra:?}: {}", String::from_utf8_lossy(&o.stderr));
        assert!(out.join(file).exists(), "{extra:?}: no {file}");
    }
    let mix = format!("top:{},bottom:{}", a.display(), b.display());
    let o = sample(&["--mix", &mix, "--view", "front"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("mix_rgba_224_gray_150_0000_0.glb").exists());
    // Errors name what is missing or wrong.
    let e = stderr_is_one_error_line(&sample(&["--sketch", a.to_str().unwrap()]));
    assert!(e.contains("--view"), "{e}");
    let e = stderr_is_one_error_line(&sample(&["--sketch", a.to_str().unwrap(), "--view", "top"]));
    assert!(e.contains("unknown sketch view `top`"), "{e}");
    let e = stderr_is_one_error_line(&sample(&[
        "--sketch",
        a.to_str().unwrap(),
        "--view",
        "front",
        "--kernel-size",
        "0.5",
    ]));
    assert!(e.contains("--kernel-size 0.5") && e.contains("0.657"), "{e}");
    let e = stderr_is_one_error_line(&sample(&["--mix", "top:a.png", "--view", "front"]));
    assert!(e.contains("--mix"), "{e}");
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let front_sketch = |extra: &[&std::ffi::OsStr]| {
        let mut c = las_vk();
        c.args(["sample", "--stage", "occupancy", "--steps", "1", "--view", "front", "--sketch"]).arg(&a).args(extra);
        stderr_is_one_error_line(&c.output().unwrap())
    };
    let text_model = repo.join("models/occupancy.safetensors");
    let e = front_sketch(&["--model".as_ref(), text_model.as_ref(), "--vit".as_ref(), vit.as_ref()]);
    assert!(e.contains("not sketch-conditioned"), "the text model with a sketch: {e}");
    let e = front_sketch(&["--vit".as_ref(), vit.as_ref()]);
    assert!(e.contains("--vit needs --model"), "the bundled sketch model with another ViT: {e}");
    let e = front_sketch(&["--model".as_ref(), occ.as_ref()]);
    assert!(e.contains("--vit is needed with --model"), "{e}");
    // The bundled sketch model needs nothing but the sketch and its view.
    let o = las_vk()
        .args(["sample", "--stage", "occupancy", "--steps", "2", "--view", "side-left", "--sketch"])
        .arg(repo.join("examples/sketches/chair_side-left.png"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("bundled sketch model"));
    assert!(out.join("sketch_chair_side-left_0000_0.glb").exists());
    let e = stderr_is_one_error_line(&sample(&[]));
    assert!(e.contains("--view and --vit need --sketch"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sketch_draws_a_mesh_and_a_dataset() {
    let dir = std::env::temp_dir().join(format!("lasvk_cli_sketchcmd_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A box 1.0 x 0.6 x 0.8 as OBJ.
    let (x, y, z) = (0.5f32, 0.3f32, 0.4f32);
    let mut obj = String::new();
    for i in 0..8 {
        let p = [if i & 4 != 0 { x } else { -x }, if i & 2 != 0 { y } else { -y }, if i & 1 != 0 { z } else { -z }];
        obj.push_str(&format!("v {} {} {}\n", p[0], p[1], p[2]));
    }
    for f in [[1, 3, 7, 5], [2, 6, 8, 4], [1, 5, 6, 2], [3, 4, 8, 7], [1, 2, 4, 3], [5, 7, 8, 6]] {
        obj.push_str(&format!("f {} {} {}\nf {} {} {}\n", f[0], f[1], f[2], f[0], f[2], f[3]));
    }
    let mesh = dir.join("box.obj");
    std::fs::write(&mesh, obj).unwrap();
    let png = dir.join("box.png");
    let out = las_vk().arg("sketch").arg(&mesh).args(["--view", "side-right", "-o"]).arg(&png).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let img = image::open(&png).unwrap();
    assert_eq!((img.width(), img.height(), img.color()), (224, 224, image::ColorType::L8));
    let px = img.to_luma8().into_raw();
    let black = px.iter().filter(|&&v| v == 0).count();
    assert!(px.iter().all(|&v| v == 0 || v == 255), "binary lines");
    assert!((300..20_000).contains(&black), "{black} black pixels: the box's outline and creases");
    assert_eq!(px[0], 255, "white background");
    // The training set of one shape.
    let ds = dir.join("ds");
    let out = las_vk().arg("sketch").arg(&mesh).arg("--dataset").arg("-o").arg(&ds).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let tsv = std::fs::read_to_string(ds.join("cameras.tsv")).unwrap();
    assert_eq!(tsv.lines().count(), 51);
    for line in tsv.lines().skip(1) {
        let f: Vec<&str> = line.split('\t').collect();
        let (view, az, el): (f64, f64, f64) = (f[1].parse().unwrap(), f[2].parse().unwrap(), f[3].parse().unwrap());
        assert!((az - 45.0 * view).abs() <= 22.5 && (el - 20.0).abs() <= 5.0, "{line}");
        assert!(ds.join(f[0]).exists());
    }
    let e = stderr_is_one_error_line(
        &las_vk().arg("sketch").arg(&mesh).args(["--view", "none", "-o"]).arg(&png).output().unwrap(),
    );
    assert!(e.contains("--view none"), "{e}");
    let e = stderr_is_one_error_line(
        &las_vk().arg("sketch").arg(dir.join("nope.obj")).arg("-o").arg(&png).output().unwrap(),
    );
    assert!(e.contains("nope.obj"), "{e}");
    // Scored against its own sketch the box is perfect on the mask IoU and Sketch-CD; the raw
    // silhouette is thinner than the sketch's lines; a smaller box scores lower.
    let (small, json, masks) = (dir.join("small.obj"), dir.join("scores.json"), dir.join("masks"));
    let shrunk: String = std::fs::read_to_string(&mesh)
        .unwrap()
        .lines()
        .map(|l| match l.strip_prefix("v ") {
            Some(v) => format!(
                "v {}\n",
                v.split(' ').map(|c| (c.parse::<f32>().unwrap() * 0.6).to_string()).collect::<Vec<_>>().join(" ")
            ),
            None => format!("{l}\n"),
        })
        .collect();
    std::fs::write(&small, shrunk).unwrap();
    let out = las_vk()
        .args(["eval-sketch", "--view", "side-right", "--sketch"])
        .arg(&png)
        .arg(&mesh)
        .arg(&small)
        .arg("-o")
        .arg(&json)
        .arg("--masks")
        .arg(&masks)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let j = std::fs::read_to_string(&json).unwrap();
    let field = |name: &str, nth: usize| -> f64 {
        let at = j.match_indices(&format!("\"{name}\": ")).nth(nth).unwrap().0 + name.len() + 4;
        j[at..].split([',', '}']).next().unwrap().trim().parse().unwrap()
    };
    // nth 0 is the mean's field for the mean_* names; per mesh: iou 0 = box, 1 = small box.
    assert_eq!((field("iou", 0), field("sketch_cd", 0)), (1.0, 0.0), "{j}");
    assert!(field("silhouette_iou", 0) < 1.0 && field("silhouette_iou", 0) > 0.7, "{j}");
    assert!(field("iou", 1) < 0.6 && field("sketch_cd", 1) > 0.01, "{j}");
    assert!((field("mean_iou", 0) - (1.0 + field("iou", 1)) / 2.0).abs() < 1e-5, "{j}");
    for f in ["sketch_mask.png", "box_mask.png", "box_silhouette.png", "small_mask.png"] {
        assert!(masks.join(f).exists(), "no {f}");
    }
    let e = stderr_is_one_error_line(
        &las_vk().args(["eval-sketch", "--view", "none", "--sketch"]).arg(&png).arg(&mesh).output().unwrap(),
    );
    assert!(e.contains("--view none"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn dataset_variant_filter_keeps_the_unfiltered_shapes() {
    let dir = std::env::temp_dir().join(format!("lasvk_cli_dataset_{}", std::process::id()));
    let run = |out: &str, extra: &[&str]| {
        las_vk()
            .args(["dataset", "procedural", "--categories", "table", "--res", "16", "--table-bar-levels", "3", "--out"])
            .arg(dir.join(out))
            .args(extra)
            .output()
            .unwrap()
    };
    let out = run(
        "some",
        &["--per-category", "3", "--held-out", "1", "--variant", "3 bar levels", "--variant", "2 bar levels"],
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let read = |p: &str| std::fs::read_to_string(dir.join(p)).unwrap();
    let kept: Vec<(String, String)> = read("some/table_variants.tsv")
        .lines()
        .skip(1)
        .map(|l| {
            let (s, v) = l.split_once('\t').unwrap();
            (s.to_string(), v.to_string())
        })
        .collect();
    assert_eq!(kept.len(), 4);
    // Seed 0's first tables with 2 or 3 bar levels (both flags match some).
    assert_eq!(
        kept.iter().map(|(_, v)| v.as_str()).collect::<Vec<_>>(),
        ["four-legs, 2 bar levels", "four-legs, 2 bar levels", "four-legs, 2 bar levels", "four-legs, 3 bar levels"]
    );
    let stems: Vec<&str> = kept.iter().map(|(s, _)| s.as_str()).collect();
    assert_eq!(read("some/table_train.lst").split_whitespace().collect::<Vec<_>>(), stems[..3]);
    assert_eq!(read("some/table_heldout.lst").split_whitespace().collect::<Vec<_>>(), stems[3..]);
    // The unfiltered set up to the last kept index has the same shapes under the same names.
    let last: usize = stems[3]["table_".len()..].parse().unwrap();
    let out = run("all", &["--per-category", &(last + 1).to_string(), "--held-out", "0"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let all = read("all/table_variants.tsv");
    for (stem, variant) in &kept {
        assert!(all.lines().any(|l| l == format!("{stem}\t{variant}")), "{stem} {variant}");
        let grid = |set: &str| std::fs::read(dir.join(set).join("table").join(format!("{stem}.npy"))).unwrap();
        assert_eq!(grid("some"), grid("all"), "{stem}");
    }
    let e = stderr_is_one_error_line(&run("none", &["--per-category", "1", "--held-out", "0", "--variant", "sofa"]));
    assert!(e.contains("--variant sofa") && e.contains("pedestal"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// A garbage driver manifest is named in the one-line error (the loader alone says only
/// ERROR_OUT_OF_HOST_MEMORY or ERROR_INCOMPATIBLE_DRIVER).
#[test]
fn a_garbage_driver_manifest_is_named() {
    let dir = std::env::temp_dir().join(format!("lasvk-icd-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let icd = dir.join("garbage_icd.json");
    std::fs::write(&icd, b"\x00{ this is not json").unwrap();
    for var in ["VK_DRIVER_FILES", "VK_ICD_FILENAMES"] {
        let out = las_vk().env(var, &icd).arg("devices").output().unwrap();
        let err = stderr_is_one_error_line(&out);
        assert!(err.contains("garbage_icd.json") && err.contains(var), "{var}: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
