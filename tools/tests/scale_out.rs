//! `sample --seeds` / `--shard`: the union of the shards is the unsharded request, file for
//! file and byte for byte; each shape has a settings record, and the manifests list every
//! shape once. Also `--json`, `--quiet`, the old `LASVK_` variable names, `devices --json`
//! and `completions`.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use common::{las_vk, stderr_is_one_error_line};

/// The mesh files of a folder, by name.
fn meshes(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .filter(|e| e.path().extension().is_some_and(|x| x == "obj"))
        .map(|e| (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap()))
        .collect()
}

/// Every line of every manifest in a folder, parsed.
fn manifest_lines(dir: &Path) -> Vec<serde_json::Value> {
    let mut lines = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with("manifest") && name.ends_with(".jsonl") {
            for l in std::fs::read_to_string(e.path()).unwrap().lines() {
                lines.push(serde_json::from_str(l).unwrap_or_else(|err| panic!("{name}: {err}: {l}")));
            }
        }
    }
    lines
}

fn sha256_hex(path: &Path) -> String {
    let out = std::process::Command::new("sha256sum").arg(path).output().unwrap();
    String::from_utf8_lossy(&out.stdout).split_whitespace().next().unwrap().to_string()
}

#[test]
fn shards_union_is_the_whole_request_byte_for_byte() {
    let dir = std::env::temp_dir().join(format!("lasvk-scale-out-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // The bundled model: its shapes have about 12 k leaves (an untrained fixture model's
    // have 100 k, which makes the SDF stage several times slower).
    let sample = |out: &PathBuf, extra: &[&str]| {
        let mut c = las_vk();
        c.args(["sample", "--category", "chair", "--steps", "2", "--sdf-steps", "2", "--format", "obj", "-o"]);
        c.arg(out).args(extra);
        let o = c.output().unwrap();
        assert!(o.status.success(), "{extra:?}: {}", String::from_utf8_lossy(&o.stderr));
        o
    };
    let (whole, sharded) = (dir.join("whole"), dir.join("sharded"));
    let o = sample(&whole, &["--seeds", "0..3", "--json"]);
    sample(&sharded, &["--seeds", "0..3", "--shard", "0/2", "--quiet"]);
    let o1 = sample(&sharded, &["--seeds", "0..3", "--shard", "1/2", "--quiet"]);
    assert!(o1.stdout.is_empty(), "--quiet: {}", String::from_utf8_lossy(&o1.stdout));
    let (a, b) = (meshes(&whole), meshes(&sharded));
    let names: Vec<&str> = a.keys().map(String::as_str).collect();
    assert_eq!(names, ["chair_0000.obj", "chair_0001.obj", "chair_0002.obj", "chair_0003.obj"]);
    assert!(a == b, "the shards' meshes differ from the whole run's");
    // A shape depends only on its seed: --seeds s makes what --num 1 --seed s makes.
    let single = dir.join("single");
    sample(&single, &["--seed", "2"]);
    assert_eq!(std::fs::read(single.join("chair_0002_0.obj")).unwrap(), a["chair_0002.obj"]);

    // --json: one record per shape on stdout, the same as the sidecar and the manifest line.
    let stdout = String::from_utf8_lossy(&o.stdout);
    let records: Vec<serde_json::Value> = stdout.lines().map(|l| serde_json::from_str(l).expect(l)).collect();
    assert_eq!(records.len(), 4, "{stdout}");
    let r = &records[2];
    assert_eq!(r["seed"], 2);
    assert_eq!((r["batch_size"].as_u64(), r["index"].as_u64()), (Some(1), Some(0)));
    assert_eq!(r["settings"]["steps"], 2);
    assert_eq!(r["settings"]["sdf_steps"], 2);
    assert_eq!(r["settings"]["precision"], "f32");
    assert_eq!(r["settings"]["ddim"], false);
    assert_eq!(r["las_vk_version"], env!("CARGO_PKG_VERSION"));
    assert!(r["triangles"].as_u64().unwrap() > 0 && r["times_s"]["sdf"].as_f64().is_some(), "{r}");
    assert_eq!(r["category"], "chair");
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models");
    assert_eq!(r["models"][0]["sha256"], sha256_hex(&models.join("occupancy.safetensors")).as_str());
    assert_eq!(r["models"][1]["sha256"], sha256_hex(&models.join("sdf.safetensors")).as_str());
    let sidecar: serde_json::Value =
        serde_json::from_slice(&std::fs::read(whole.join("chair_0002.json")).unwrap()).unwrap();
    assert_eq!(&sidecar, r);

    // The manifests list every shape once: the whole run's, and the two shards' together.
    let files = |lines: &[serde_json::Value]| {
        let mut v: Vec<(u64, String)> = lines
            .iter()
            .map(|l| {
                let f = PathBuf::from(l["file"].as_str().unwrap());
                (l["seed"].as_u64().unwrap(), f.file_name().unwrap().to_string_lossy().into_owned())
            })
            .collect();
        v.sort();
        v
    };
    let want: Vec<(u64, String)> = (0..4).map(|s| (s, format!("chair_{s:04}.obj"))).collect();
    assert_eq!(files(&manifest_lines(&whole)), want);
    assert_eq!(files(&manifest_lines(&sharded)), want);
    assert!(
        sharded.join("manifest.shard-0-of-2.jsonl").is_file() && sharded.join("manifest.shard-1-of-2.jsonl").is_file()
    );
    assert!(manifest_lines(&sharded).iter().all(|l| l["shard"].is_string()));

    // --shard auto/K takes the index from the job array's variable.
    let auto = dir.join("auto");
    let mut c = las_vk();
    c.args(["sample", "--category", "chair", "--seeds", "0..3", "--shard", "auto/5", "--stage", "occupancy"]);
    c.args(["--steps", "1", "--format", "obj", "-o"]).arg(&auto);
    let o = c.env("JOB_COMPLETION_INDEX", "3").env_remove("SLURM_ARRAY_TASK_ID").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(meshes(&auto).keys().collect::<Vec<_>>(), ["chair_0003.obj"]);
    assert_eq!(manifest_lines(&auto).len(), 1);
    assert!(auto.join("manifest.shard-3-of-5.jsonl").is_file());

    // Bad requests: one line each.
    let bad = |extra: &[&str]| {
        let mut c = las_vk();
        c.args(["sample", "--category", "chair", "-o"]).arg(dir.join("bad")).args(extra);
        stderr_is_one_error_line(&c.output().unwrap())
    };
    assert!(bad(&["--seeds", "0..3", "--shard", "2/2"]).contains("below"));
    assert!(bad(&["--seeds", "0..3", "--shard", "0/0"]).contains("--shard"));
    assert!(bad(&["--seeds", "0..99999999999"]).contains("at most"));
    assert!(bad(&["--seeds", "1,1"]).contains("twice"));
    assert!(bad(&["--shard", "0/2"]).contains("--seeds"));
    assert!(bad(&["--seeds", "0..3", "--num", "2"]).contains("--num"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn old_variable_names_warn_and_still_work() {
    let out = las_vk().arg("devices").env("LASVK_DEVICE", "no-such-gpu").output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.lines().next().unwrap().contains("LASVK_DEVICE is deprecated: set LAS_VK_DEVICE"), "{err}");
    assert!(err.contains("no-such-gpu"), "{err}");
}

#[test]
fn devices_json_and_completions() {
    let out = las_vk().args(["devices", "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let chosen = v["chosen"].as_u64().expect("a chosen device");
    let devices = v["devices"].as_array().unwrap();
    assert!(devices.iter().any(|d| d["index"] == chosen && d["chosen"] == true), "{v}");
    assert!(devices.iter().all(|d| d["subgroup_size"].as_u64().is_some() && d["heaps"].is_array()), "{v}");
    for shell in ["bash", "zsh", "fish"] {
        let out = las_vk().args(["completions", shell]).output().unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success() && text.contains("las-vk") && text.contains("preview-camera"), "{shell}: {text}");
    }
}
