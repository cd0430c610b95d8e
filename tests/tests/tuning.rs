//! The tuning file: first use tunes and writes it, a second context reuses it without timing,
//! corrupt, truncated and foreign files are ignored with a warning and rewritten, and a variant
//! that fails its check against the reference is never chosen. Each tuned conv is also checked
//! against the f64 CPU reference.

use std::path::{Path, PathBuf};

use lasvk_engine::ops::conv3d::{pad_weight_rows, padded_shape, Conv3d, ConvInput};
use lasvk_engine::ops::conv3d_tune::conv3d_tuned;
use lasvk_engine::ops::elementwise::BinaryOp;
use lasvk_engine::tuning::{Candidate, TuneMode, TuningConfig};
use lasvk_engine::{Context, EngineConfig};
use lasvk_tests::reference;
use lasvk_tests::{assert_close_global, Rng};

fn context(path: &Path, mode: TuneMode) -> Context {
    let config = EngineConfig {
        validation: true,
        device: lasvk_tests::env_var("TEST_DEVICE").map(|s| s.parse().unwrap()),
        pipeline_cache: None,
        tuning: TuningConfig { mode: Some(mode), path: Some(path.to_path_buf()) },
    };
    Context::new(&config).unwrap()
}

fn close(ctx: Context) {
    let messages = ctx.take_validation_messages();
    assert!(messages.is_empty(), "validation messages: {messages:?}");
    ctx.shutdown().unwrap();
}

fn temp_file(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lasvk-tuning-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir.join("tuning.json")
}

/// One tuned k3 conv (B 2, 5 -> 6 channels, 4 x 4 x 8, padded weights, bias), checked against
/// the CPU reference.
fn tuned_conv(ctx: &Context) {
    let mut rng = Rng::fresh("tuned_conv");
    let (b, cin, cout, [d, h, w]) = (2, 5, 6, [4, 4, 8]);
    let x = rng.vec(b * cin * d * h * w, 1.0);
    let wt = rng.vec(cout * cin * 27, 0.5);
    let bias = rng.vec(cout, 1.0);
    let tx = ctx.upload(&x, &[b, cin, d, h, w], "x").unwrap();
    let tw = ctx.upload(&pad_weight_rows(&wt, cout, cin).unwrap(), &padded_shape(cout, cin), "w").unwrap();
    let tb = ctx.upload(&bias, &[cout], "bias").unwrap();
    let out = ctx.tensor(&[b, cout, d, h, w], lasvk_engine::DType::F32, "out").unwrap();
    ctx.poison(&out).unwrap();
    let mut rec = ctx.recorder("tuned conv");
    conv3d_tuned(&mut rec, Conv3d::K3, ConvInput::plain(&tx), &tw, None, Some(&tb), None, &out).unwrap();
    rec.finish().unwrap().run().unwrap();
    let want = reference::conv3d(&x, &wt, Some(&bias), [b, cin, cout, d, h, w], [3, 1, 1]);
    assert_close_global("tuned conv", &ctx.read(&out).unwrap(), &want, 1e-5);
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn first_use_tunes_then_the_file_is_reused() {
    let path = temp_file("reuse");
    let ctx = context(&path, TuneMode::Tune);
    assert!(ctx.tuning().take_warnings().is_empty(), "no file yet is not a warning");
    tuned_conv(&ctx);
    assert_eq!(ctx.tuning().tuned_count(), 1);
    let entries = ctx.tuning().entries();
    assert_eq!(entries.len(), 1);
    let (key, entry) = entries.iter().next().unwrap();
    assert!(entry.times_ms.len() >= 2, "several variants timed: {entry:?}");
    assert!(entry.rejected.is_empty(), "no correct variant rejected: {entry:?}");
    close(ctx);
    let doc = read_json(&path);
    assert_eq!(doc["format"], "las-vk tuning");
    assert_eq!(doc["entries"][key.as_str()]["variant"], entry.variant.as_str());
    assert!(doc["identity"]["device_uuid"].as_str().is_some_and(|u| u.len() == 32));
    assert_eq!(doc["identity"]["kernel_build"], lasvk_engine::kernels::KERNEL_BUILD_HASH);

    // A second context reads the choice and times nothing; so does the cached mode.
    for mode in [TuneMode::Tune, TuneMode::Cached] {
        let ctx = context(&path, mode);
        assert!(ctx.tuning().take_warnings().is_empty());
        assert_eq!(ctx.tuning().entries().get(key), Some(entry));
        tuned_conv(&ctx);
        assert_eq!(ctx.tuning().tuned_count(), 0, "{mode:?}: reused, not re-tuned");
        close(ctx);
    }
    // Built-in mode neither reads nor writes the file.
    let ctx = context(&path, TuneMode::Builtin);
    assert!(ctx.tuning().entries().is_empty());
    tuned_conv(&ctx);
    assert_eq!(ctx.tuning().tuned_count(), 0);
    close(ctx);
    let _ = std::fs::remove_dir_all(path.parent().unwrap());
}

#[test]
fn untrusted_files_are_ignored_with_a_warning_and_rewritten() {
    let path = temp_file("untrusted");
    let ctx = context(&path, TuneMode::Tune);
    tuned_conv(&ctx);
    close(ctx);
    let good = std::fs::read_to_string(&path).unwrap();
    let mut foreign = read_json(&path);
    foreign["identity"]["device_uuid"] = "00112233445566778899aabbccddeeff".into();
    let mut other_build = read_json(&path);
    other_build["identity"]["kernel_build"] = "0000000000000000".into();
    let cases: [(&str, String, &str); 5] = [
        ("garbage", "\u{0}\u{1}not json at all".into(), "not JSON"),
        ("truncated", good[..good.len() / 2].to_string(), "not JSON"),
        ("another device", foreign.to_string(), "another device"),
        ("another kernel build", other_build.to_string(), "another device, driver or kernel build"),
        ("another format", r#"{"format": "something else", "entries": {}}"#.into(), "not a version 1"),
    ];
    for (what, text, reason) in cases {
        std::fs::write(&path, text).unwrap();
        let ctx = context(&path, TuneMode::Tune);
        let warnings = ctx.tuning().take_warnings();
        assert_eq!(warnings.len(), 1, "{what}: {warnings:?}");
        assert!(warnings[0].contains("ignored") && warnings[0].contains(reason), "{what}: {}", warnings[0]);
        assert!(!warnings[0].contains('\n'), "{what}: one line");
        assert!(ctx.tuning().entries().is_empty(), "{what}: nothing trusted");
        tuned_conv(&ctx);
        assert_eq!(ctx.tuning().tuned_count(), 1, "{what}: tuned again");
        close(ctx);
        let doc = read_json(&path);
        assert_eq!(doc["identity"], read_json_str(&good)["identity"], "{what}: rewritten for this device");
    }
    // No temporary files are left in the folder.
    let names: Vec<_> = std::fs::read_dir(path.parent().unwrap()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names, vec![std::ffi::OsString::from("tuning.json")]);
    let _ = std::fs::remove_dir_all(path.parent().unwrap());
}

fn read_json_str(text: &str) -> serde_json::Value {
    serde_json::from_str(text).unwrap()
}

#[test]
fn a_variant_that_fails_its_check_is_never_chosen() {
    let path = temp_file("reject");
    let ctx = context(&path, TuneMode::Tune);
    reject_wrong_variants(&ctx);
    close(ctx);
    let _ = std::fs::remove_dir_all(path.parent().unwrap());
}

fn reject_wrong_variants(ctx: &Context) {
    let (b, cin, cout, r) = (1, 8, 8, 8);
    let mut rng = Rng::fresh("reject");
    let x = ctx.upload(&rng.vec(b * cin * r * r * r, 1.0), &[b, cin, r, r, r], "x").unwrap();
    let w = ctx.upload(&rng.vec(cout * cin * 27, 0.5), &[cout, cin, 3, 3, 3], "w").unwrap();
    let out = ctx.tensor(&[b, cout, r, r, r], lasvk_engine::DType::F32, "out").unwrap();
    let tmp = ctx.tensor(&out.shape, lasvk_engine::DType::F32, "tmp").unwrap();
    let bump = ctx.upload(&vec![0.01; out.len()], &out.shape, "bump").unwrap();
    let conv =
        |rec: &mut lasvk_engine::Recorder| lasvk_engine::ops::conv3d::conv3d(rec, Conv3d::K3, &x, &w, None, &out);
    let bumped = |rec: &mut lasvk_engine::Recorder| {
        lasvk_engine::ops::conv3d::conv3d(rec, Conv3d::K3, &x, &w, None, &tmp)?;
        lasvk_engine::ops::elementwise::binary(rec, BinaryOp::Add, &tmp, &bump, &out)
    };
    let candidates = [
        Candidate { name: "reference".into(), record: Box::new(conv), tolerance: None },
        // Far faster and wrong: zeros.
        Candidate {
            name: "zeros".into(),
            record: Box::new(|rec: &mut lasvk_engine::Recorder| rec.fill(&out.view, 0)),
            tolerance: None,
        },
        // Right values plus an error above the tolerance.
        Candidate { name: "off by 1e-2".into(), record: Box::new(&bumped), tolerance: None },
        // The same error within the candidate's own tolerance (as f16-operand variants have).
        Candidate { name: "off by 1e-2, own tolerance".into(), record: Box::new(&bumped), tolerance: Some(0.5) },
    ];
    let chosen = ctx.tuning().tune(ctx, "test op", &candidates, &out, 1e-4).unwrap();
    assert!(["reference", "off by 1e-2, own tolerance"].contains(&chosen.as_str()), "{chosen}");
    let entry = ctx.tuning().entries()["test op"].clone();
    let rejected: Vec<&str> = entry.rejected.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(rejected, ["off by 1e-2", "zeros"], "{entry:?}");
    assert!(entry.times_ms.iter().any(|(n, _)| n == "off by 1e-2, own tolerance"), "{entry:?}");
    assert!(entry.rejected.iter().all(|(_, why)| why.contains("relative error")), "{entry:?}");
}
