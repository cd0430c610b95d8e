//! The hostile-input corpus (`tests/hostile/`, written by `make_corpus.py`) through the real
//! `las-vk` binary, each run under a 4 GiB address-space limit and a time limit. A refused
//! input must exit with 1 or 2 and print one line naming the file or flag, with no panic, no
//! signal and no file left behind; the legal-but-odd inputs must give the right result.

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const ADDRESS_SPACE: u64 = 4 << 30;
const TIME_LIMIT: Duration = Duration::from_secs(120);

struct Case {
    id: String,
    expect: String,
    needle: String,
    args: String,
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/hostile")
}

fn cases() -> Vec<Case> {
    let text = std::fs::read_to_string(root().join("cases.tsv")).unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            assert_eq!(f.len(), 4, "bad cases.tsv line: {l}");
            Case { id: f[0].into(), expect: f[1].into(), needle: f[2].into(), args: f[3].into() }
        })
        .collect()
}

/// Every file under `dir` (relative paths, sorted).
fn listing(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else { continue };
        for e in entries.flatten() {
            let p = e.path();
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                stack.push(p.clone());
            }
            out.push(p.strip_prefix(dir).unwrap().display().to_string());
        }
    }
    out.sort();
    out
}

/// Runs las-vk with `args` under the memory and time limits.
fn run(args: &[String]) -> Result<Output, String> {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_las-vk"));
    cmd.args(args).stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped());
    // SAFETY: setrlimit is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            let lim = libc::rlimit { rlim_cur: ADDRESS_SPACE, rlim_max: ADDRESS_SPACE };
            if libc::setrlimit(libc::RLIMIT_AS, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let mut child = cmd.spawn().map_err(|e| e.to_string())?;
    // Drain the pipes on threads so a chatty child cannot block on a full pipe.
    let mut out_pipe = child.stdout.take().unwrap();
    let mut err_pipe = child.stderr.take().unwrap();
    let out_t = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = std::io::Read::read_to_end(&mut out_pipe, &mut v);
        v
    });
    let err_t = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = std::io::Read::read_to_end(&mut err_pipe, &mut v);
        v
    });
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().map_err(|e| e.to_string())? {
            break s;
        }
        if t0.elapsed() > TIME_LIMIT {
            let _ = child.kill();
            let _ = child.wait();
            return Err(format!("still running after {} s (killed)", TIME_LIMIT.as_secs()));
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    Ok(Output { status, stdout: out_t.join().unwrap(), stderr: err_t.join().unwrap() })
}

/// The special files the corpus cannot hold: a FIFO, links to /dev/zero, a folder, a glTF
/// whose buffer is a symlink leading out of its folder.
fn special_files(dir: &Path, corpus: &Path) {
    std::fs::create_dir_all(dir.join("folder")).unwrap();
    let fifo = std::ffi::CString::new(dir.join("fifo").to_str().unwrap()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(fifo.as_ptr(), 0o600) }, 0, "mkfifo");
    for name in ["zero.obj", "zero.png"] {
        std::os::unix::fs::symlink("/dev/zero", dir.join(name)).unwrap();
    }
    std::fs::copy(corpus.join("gltf_link.gltf"), dir.join("link_out.gltf")).unwrap();
    std::os::unix::fs::symlink(corpus.join("tri.bin"), dir.join("escape.bin")).unwrap();
}

fn expand(args: &str, c: &Path, o: &Path, s: &Path) -> Vec<String> {
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models");
    args.split_whitespace()
        .map(|a| {
            a.replace("{c}", c.to_str().unwrap())
                .replace("{o}", o.to_str().unwrap())
                .replace("{s}", s.to_str().unwrap())
                .replace("{m}", models.to_str().unwrap())
        })
        .collect()
}

fn decode_png(path: &Path) -> Result<image::RgbaImage, String> {
    image::open(path).map(|i| i.to_rgba8()).map_err(|e| format!("{}: {e}", path.display()))
}

/// Checks one refused input's outcome.
fn check_error(case: &Case, out: &Output) -> Result<(), String> {
    let err = String::from_utf8_lossy(&out.stderr);
    match out.status.code() {
        Some(1 | 2) => {}
        Some(c) => return Err(format!("exit code {c}; stderr: {err}")),
        None => return Err(format!("killed by a signal ({:?}); stderr: {err}", out.status)),
    }
    if err.trim_end().lines().count() != 1 || !err.starts_with("error: ") {
        return Err(format!("expected one `error:` line, got: {err}"));
    }
    if err.contains("panicked") || err.contains("internal error") {
        return Err(format!("a panic: {err}"));
    }
    if !err.contains(&case.needle) {
        return Err(format!("the error does not name `{}`: {err}", case.needle));
    }
    Ok(())
}

/// Checks a legal input's result; `args` are the case's expanded arguments.
fn check_ok(check: &str, out: &Output, args: &[String], o: &Path, c: &Path) -> Result<(), String> {
    if !out.status.success() {
        return Err(format!("failed: {}", String::from_utf8_lossy(&out.stderr)));
    }
    match check {
        "png" => decode_png(&o.join("out.png")).map(drop),
        "json" => {
            let text = std::fs::read_to_string(o.join("s.json")).map_err(|e| e.to_string())?;
            serde_json::from_str::<serde_json::Value>(&text)
                .map(drop)
                .map_err(|e| format!("invalid JSON ({e}): {text}"))
        }
        same if same.starts_with("same-render:") => {
            // The same render of the reference file must give the same pixels.
            let reference = c.join(&same["same-render:".len()..]);
            let mut ref_args = args.to_vec();
            ref_args[1] = reference.to_str().unwrap().into();
            let at = ref_args.iter().position(|a| a == "-o").unwrap() + 1;
            ref_args[at] = o.join("reference.png").to_str().unwrap().into();
            let r = run(&ref_args)?;
            if !r.status.success() {
                return Err(format!("reference render failed: {}", String::from_utf8_lossy(&r.stderr)));
            }
            let (a, b) = (decode_png(&o.join("out.png"))?, decode_png(&o.join("reference.png"))?);
            if a != b {
                return Err(format!("the image differs from the reference {}'s", reference.display()));
            }
            Ok(())
        }
        other => Err(format!("unknown check `{other}`")),
    }
}

#[test]
fn every_hostile_input_is_refused_cleanly() {
    let corpus = root().join("corpus");
    let work = std::env::temp_dir().join(format!("lasvk-hostile-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&work);
    let special = work.join("special");
    special_files(&special, &corpus);
    let (corpus_before, special_before) = (listing(&corpus), listing(&special));
    let cases = cases();
    assert!(cases.len() >= 150, "only {} cases", cases.len());
    let mut failures = Vec::new();
    let t0 = Instant::now();
    for case in &cases {
        let o = work.join("out").join(&case.id);
        std::fs::create_dir_all(&o).unwrap();
        let args = expand(&case.args, &corpus, &o, &special);
        let result = run(&args).and_then(|out| {
            let (kind, check) = case.expect.split_once(':').unwrap_or((&case.expect, ""));
            match kind {
                "error" => check_error(case, &out)?,
                "ok" => check_ok(check, &out, &args, &o, &corpus)?,
                "either" if out.status.success() => check_ok(check, &out, &args, &o, &corpus)?,
                "either" => check_error(case, &out)?,
                other => return Err(format!("unknown expectation `{other}`")),
            }
            // Nothing half-written anywhere; a refused input writes nothing at all.
            let left = listing(&o);
            if kind != "ok" && !out.status.success() && !left.is_empty() {
                return Err(format!("files left behind: {left:?}"));
            }
            if let Some(p) = left.iter().find(|p| p.contains(".partial")) {
                return Err(format!("temporary file left behind: {p}"));
            }
            if listing(&corpus) != corpus_before || listing(&special) != special_before {
                return Err("files appeared next to the inputs".into());
            }
            Ok(())
        });
        if let Err(e) = result {
            failures.push(format!("{}: las-vk {}\n    {e}", case.id, args.join(" ")));
        }
    }
    eprintln!("{} hostile cases in {:.1} s", cases.len(), t0.elapsed().as_secs_f64());
    let _ = std::fs::remove_dir_all(&work);
    assert!(failures.is_empty(), "{} of {} cases failed:\n{}", failures.len(), cases.len(), failures.join("\n"));
}
