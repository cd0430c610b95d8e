//! Per-device kernel choices: for an (op, shape, precision) the engine has several correct
//! variants; the tuner checks each against the reference variant on random inputs of that
//! shape, times the ones that pass, and keeps the fastest in a tuning file beside the pipeline
//! cache. The file is keyed by device UUID, driver version and a hash of the kernel build; one
//! that does not parse, belongs to another device, driver or build, or holds an unknown
//! variant is ignored with a one-line warning and rewritten (temporary file, then rename).
//!
//! Modes: `Builtin` uses the built-in choice table only (`--no-tune`, `LAS_VK_NO_TUNE=1`);
//! `Cached` uses choices already in the file and the built-in table otherwise, timing nothing
//! (the default on CPU drivers, where every extra variant costs seconds of LLVM compile at its
//! first use); `Tune` times every new (op, shape, precision) at first use (the default on GPUs,
//! and what `las-vk tune` runs).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use serde_json::{json, Value};

use crate::context::Context;
use crate::device::{DeviceInfo, DeviceKind};
use crate::error::{invalid, Error, Result};
use crate::kernels::KERNEL_BUILD_HASH;
use crate::memory::Tensor;
use crate::record::Recorder;

const FORMAT: &str = "las-vk tuning";
const FORMAT_VERSION: u64 = 1;
/// A tuning file larger than this is not read (a few hundred bytes an entry).
const MAX_FILE_BYTES: u64 = 16 << 20;
/// Timed runs per candidate (the best counts), after one untimed run.
const TIMED_RUNS: usize = 3;

/// How kernel variants are chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TuneMode {
    /// The built-in choice table only; the tuning file is neither read nor written.
    Builtin,
    /// Choices from the tuning file where it has them, else the built-in table; nothing timed.
    Cached,
    /// Choices from the tuning file; new (op, shape, precision) keys are tuned at first use.
    Tune,
}

impl TuneMode {
    /// The default for a device: `Tune` on GPUs, `Cached` on CPU drivers.
    pub fn default_for(info: &DeviceInfo) -> TuneMode {
        match info.kind {
            DeviceKind::Cpu => TuneMode::Cached,
            _ => TuneMode::Tune,
        }
    }
}

/// Where the tuning file lives and how it is used.
#[derive(Clone, Debug, Default)]
pub struct TuningConfig {
    /// None: `TuneMode::default_for` the device.
    pub mode: Option<TuneMode>,
    /// None: choices live only as long as the context.
    pub path: Option<PathBuf>,
}

/// What the tuner decided for one key.
#[derive(Clone, Debug, PartialEq)]
pub struct TuningEntry {
    pub variant: String,
    /// Best time of every candidate that passed its check, in ms.
    pub times_ms: Vec<(String, f64)>,
    /// Candidates that failed their check against the reference, with the reason.
    pub rejected: Vec<(String, String)>,
}

/// Records one variant of an op (writing the op's output).
pub type RecordVariant<'a> = Box<dyn Fn(&mut Recorder) -> Result<()> + 'a>;

/// A variant the tuner may choose.
pub struct Candidate<'a> {
    pub name: String,
    pub record: RecordVariant<'a>,
    /// The check's tolerance for this variant where it differs from the op's (a variant with
    /// f16 operands: cooperative matrices); None: the op's.
    pub tolerance: Option<f64>,
}

struct State {
    entries: BTreeMap<String, TuningEntry>,
    dirty: bool,
    tuned: usize,
    warnings: Vec<String>,
}

/// The tuning table of one context.
pub struct Tuning {
    mode: TuneMode,
    path: Option<PathBuf>,
    identity: Value,
    state: Mutex<State>,
    progress: Mutex<Option<Progress>>,
}

/// Called with the key when tuning of a key starts (e.g. a progress bar's message).
pub type Progress = Box<dyn Fn(&str) + Send + Sync>;

fn identity(info: &DeviceInfo) -> Value {
    let uuid: String = info.device_uuid.iter().map(|b| format!("{b:02x}")).collect();
    json!({ "device_uuid": uuid, "driver_version": info.driver_version, "kernel_build": KERNEL_BUILD_HASH })
}

impl Context {
    /// The kernel-variant tuning table of this device.
    pub fn tuning(&self) -> &Tuning {
        &self.shared.tuning
    }
}

impl Tuning {
    /// Opens the tuning table for `info`: reads and validates the file, keeping a warning (and
    /// an empty table, rewritten on `save`) when it cannot be trusted.
    pub fn open(config: &TuningConfig, info: &DeviceInfo) -> Tuning {
        let mode = config.mode.unwrap_or_else(|| TuneMode::default_for(info));
        let identity = identity(info);
        let mut state = State { entries: BTreeMap::new(), dirty: false, tuned: 0, warnings: Vec::new() };
        if let (Some(path), true) = (&config.path, mode != TuneMode::Builtin) {
            match read_file(path, &identity) {
                Ok(Some(entries)) => state.entries = entries,
                Ok(None) => {}
                Err(why) => {
                    let ignored = IgnoredFile { path: path.clone(), why };
                    state.warnings.push(format!("warning: {ignored}; it will be rewritten"));
                    state.dirty = true;
                }
            }
        }
        Tuning { mode, path: config.path.clone(), identity, state: Mutex::new(state), progress: Mutex::new(None) }
    }

    pub fn mode(&self) -> TuneMode {
        self.mode
    }

    /// Installs (or removes) the function told of each key as its tuning starts.
    pub fn set_progress(&self, progress: Option<Progress>) {
        *self.progress.lock().unwrap_or_else(|p| p.into_inner()) = progress;
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The warnings of opening the file (taken once).
    pub fn take_warnings(&self) -> Vec<String> {
        std::mem::take(&mut self.lock().warnings)
    }

    /// Keys tuned (timed) by this context so far.
    pub fn tuned_count(&self) -> usize {
        self.lock().tuned
    }

    /// Every choice known now.
    pub fn entries(&self) -> BTreeMap<String, TuningEntry> {
        self.lock().entries.clone()
    }

    /// Writes the table if it changed (temporary file in the same folder, then rename).
    pub fn save(&self) -> Result<()> {
        let Some(path) = &self.path else { return Ok(()) };
        let mut state = self.lock();
        if !state.dirty || self.mode == TuneMode::Builtin {
            return Ok(());
        }
        let entries: serde_json::Map<String, Value> = state
            .entries
            .iter()
            .map(|(k, e)| {
                let times: serde_json::Map<String, Value> =
                    e.times_ms.iter().map(|(n, t)| (n.clone(), json!(t))).collect();
                let rejected: serde_json::Map<String, Value> =
                    e.rejected.iter().map(|(n, why)| (n.clone(), json!(why))).collect();
                (k.clone(), json!({ "variant": e.variant, "times_ms": times, "rejected": rejected }))
            })
            .collect();
        let doc = json!({ "format": FORMAT, "format_version": FORMAT_VERSION, "identity": self.identity, "entries": entries });
        let text = serde_json::to_string_pretty(&doc).map_err(|e| Error::Invalid(format!("tuning file: {e}")))?;
        write_atomically(path, text.as_bytes())?;
        state.dirty = false;
        Ok(())
    }

    /// The file's choice for `key`, if it names one of `variants` (in mode `Builtin`: none).
    pub fn cached(&self, key: &str, variants: &[&str]) -> Option<String> {
        if self.mode == TuneMode::Builtin {
            return None;
        }
        self.lock().entries.get(key).map(|e| e.variant.clone()).filter(|v| variants.contains(&v.as_str()))
    }

    /// Tunes `key`: the fastest of `candidates` whose output matches `candidates[0]`'s (the
    /// reference) within `tol`, or the candidate's own tolerance (max |difference| / max
    /// |reference|); every candidate writes
    /// `out`. The choice is kept and the file saved.
    pub fn tune(
        &self,
        ctx: &Context,
        key: &str,
        candidates: &[Candidate<'_>],
        out: &Tensor,
        tol: f64,
    ) -> Result<String> {
        if candidates.is_empty() {
            return Err(invalid!("tuning {key}: no candidates"));
        }
        if let Some(progress) = self.progress.lock().unwrap_or_else(|p| p.into_inner()).as_ref() {
            progress(key);
        }
        let entry = tune(ctx, key, candidates, out, tol)?;
        let variant = entry.variant.clone();
        {
            let mut state = self.lock();
            state.entries.insert(key.to_string(), entry);
            state.dirty = true;
            state.tuned += 1;
        }
        // A cache file that cannot be written costs the next run a re-tune, not this one.
        if let Err(e) = self.save() {
            self.lock().warnings.push(format!("warning: {e}"));
        }
        Ok(variant)
    }
}

/// Runs the reference, then times every candidate that matches it.
fn tune(ctx: &Context, key: &str, candidates: &[Candidate<'_>], out: &Tensor, tol: f64) -> Result<TuningEntry> {
    let run = |c: &Candidate<'_>| -> Result<(Vec<f32>, f64)> {
        ctx.poison(out)?;
        let mut rec = ctx.recorder(&format!("tune {key}: {}", c.name));
        (c.record)(&mut rec)?;
        let graph = rec.finish()?;
        graph.run()?;
        let values = ctx.read(out)?;
        let mut best = f64::INFINITY;
        for _ in 0..TIMED_RUNS {
            let t0 = std::time::Instant::now();
            graph.run()?;
            let wall = t0.elapsed().as_secs_f64() * 1e3;
            let gpu: f64 = graph.timings()?.iter().map(|t| t.ns).sum::<f64>() / 1e6;
            best = best.min(if gpu > 0.0 { gpu } else { wall });
        }
        Ok((values, best))
    };
    let (reference, ref_ms) = run(&candidates[0])?;
    let scale = reference.iter().fold(0.0f64, |m, v| m.max(f64::from(v.abs()))).max(1e-30);
    if reference.iter().any(|v| !v.is_finite()) {
        return Err(invalid!("tuning {key}: the reference variant `{}` wrote non-finite values", candidates[0].name));
    }
    let mut entry = TuningEntry {
        variant: candidates[0].name.clone(),
        times_ms: vec![(candidates[0].name.clone(), ref_ms)],
        rejected: Vec::new(),
    };
    let mut best = ref_ms;
    for c in &candidates[1..] {
        let (values, ms) = match run(c) {
            Ok(r) => r,
            Err(e) => {
                entry.rejected.push((c.name.clone(), format!("failed: {e}")));
                continue;
            }
        };
        let err = values
            .iter()
            .zip(&reference)
            .map(|(a, b)| if a.is_finite() { f64::from((a - b).abs()) } else { f64::INFINITY })
            .fold(0.0f64, f64::max)
            / scale;
        if err > c.tolerance.unwrap_or(tol) {
            entry.rejected.push((c.name.clone(), format!("relative error {err:.2e} against `{}`", candidates[0].name)));
            continue;
        }
        entry.times_ms.push((c.name.clone(), ms));
        if ms < best {
            best = ms;
            entry.variant = c.name.clone();
        }
    }
    // In name order, as the file keeps them.
    entry.times_ms.sort_by(|a, b| a.0.cmp(&b.0));
    entry.rejected.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(entry)
}

/// Why a tuning file cannot be trusted (and is ignored, then rewritten).
#[derive(Debug)]
enum Untrusted {
    /// The file exists but cannot be read.
    Io(std::io::Error),
    NotRegularFile,
    TooLarge {
        bytes: u64,
    },
    NotJson(serde_json::Error),
    /// `format` or `format_version` is not this build's.
    WrongFormat,
    /// The `identity` (device UUID, driver version, kernel build) is another's.
    OtherIdentity,
    NoEntries,
    /// The entry `key` has no `variant`.
    NoVariant {
        key: String,
    },
}

impl std::fmt::Display for Untrusted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Untrusted::Io(e) => e.fmt(f),
            Untrusted::NotRegularFile => f.write_str("not a regular file"),
            Untrusted::TooLarge { bytes } => {
                write!(f, "{bytes} bytes, more than the {MAX_FILE_BYTES} a tuning file may have")
            }
            Untrusted::NotJson(e) => write!(f, "not JSON: {e}"),
            Untrusted::WrongFormat => write!(f, "not a version {FORMAT_VERSION} {FORMAT} file"),
            Untrusted::OtherIdentity => f.write_str("made for another device, driver or kernel build"),
            Untrusted::NoEntries => f.write_str("no entries"),
            Untrusted::NoVariant { key } => write!(f, "entry `{key}` has no variant"),
        }
    }
}

/// A tuning file ignored, with the reason: the warning `Tuning::open` keeps.
#[derive(Debug)]
struct IgnoredFile {
    path: PathBuf,
    why: Untrusted,
}

impl std::fmt::Display for IgnoredFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "tuning file {} ignored ({})", self.path.display(), self.why)
    }
}

/// Ok(None): no file yet. Err: a file that cannot be trusted, with the reason.
fn read_file(path: &Path, identity: &Value) -> std::result::Result<Option<BTreeMap<String, TuningEntry>>, Untrusted> {
    let meta = match std::fs::metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(Untrusted::Io(e)),
    };
    if !meta.is_file() {
        return Err(Untrusted::NotRegularFile);
    }
    if meta.len() > MAX_FILE_BYTES {
        return Err(Untrusted::TooLarge { bytes: meta.len() });
    }
    let text = std::fs::read_to_string(path).map_err(Untrusted::Io)?;
    let doc: Value = serde_json::from_str(&text).map_err(Untrusted::NotJson)?;
    if doc.get("format").and_then(Value::as_str) != Some(FORMAT)
        || doc.get("format_version").and_then(Value::as_u64) != Some(FORMAT_VERSION)
    {
        return Err(Untrusted::WrongFormat);
    }
    if doc.get("identity") != Some(identity) {
        return Err(Untrusted::OtherIdentity);
    }
    let Some(entries) = doc.get("entries").and_then(Value::as_object) else {
        return Err(Untrusted::NoEntries);
    };
    let mut out = BTreeMap::new();
    for (key, e) in entries {
        let variant =
            e.get("variant").and_then(Value::as_str).ok_or_else(|| Untrusted::NoVariant { key: key.clone() })?;
        let pairs = |field: &str| -> Vec<(String, Value)> {
            e.get(field)
                .and_then(Value::as_object)
                .map_or(Vec::new(), |m| m.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
        };
        let times_ms = pairs("times_ms").into_iter().filter_map(|(k, v)| v.as_f64().map(|t| (k, t))).collect();
        let rejected = pairs("rejected").into_iter().map(|(k, v)| (k, v.as_str().unwrap_or("").to_string())).collect();
        out.insert(key.clone(), TuningEntry { variant: variant.to_string(), times_ms, rejected });
    }
    Ok(Some(out))
}

/// Writes `bytes` to a temporary file beside `path` (unique to this process), then renames it
/// over `path`; the temporary file is removed when anything fails.
fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    let io = |e: std::io::Error| Error::Invalid(format!("tuning file {}: {e}", path.display()));
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    let name = path.file_name().map_or_else(|| "tuning".into(), |n| n.to_string_lossy().into_owned());
    let tmp = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
    let result = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(io)
}
