//! What the CLI prints besides results: summary lines (`say!`) and progress bars, both
//! silenced by `--quiet`; and the environment variables it reads, under one prefix.

use std::sync::atomic::{AtomicBool, Ordering};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

static QUIET: AtomicBool = AtomicBool::new(false);
/// Summary lines go to stderr (stdout carries JSON: `--json`).
static TO_STDERR: AtomicBool = AtomicBool::new(false);

/// `--quiet`: no progress bars and no summary lines (errors and warnings still print).
pub fn set_quiet(quiet: bool) {
    QUIET.store(quiet, Ordering::Relaxed);
}

pub fn quiet() -> bool {
    QUIET.load(Ordering::Relaxed)
}

/// Sends summary lines to stderr, so that stdout holds only JSON.
pub fn summary_to_stderr() {
    TO_STDERR.store(true, Ordering::Relaxed);
}

/// Prints one summary line (see `say!`).
pub fn say_line(line: std::fmt::Arguments<'_>) {
    if quiet() {
        return;
    }
    if TO_STDERR.load(Ordering::Relaxed) {
        eprintln!("{line}");
    } else {
        println!("{line}");
    }
}

/// A summary line: printed unless `--quiet`; on stderr while stdout carries JSON.
#[macro_export]
macro_rules! say {
    ($($t:tt)*) => { $crate::ui::say_line(format_args!($($t)*)) };
}

/// A progress bar on stderr, hidden with `--quiet`.
pub fn bar(len: u64, style: ProgressStyle) -> ProgressBar {
    let b = ProgressBar::with_draw_target(Some(len), draw_target());
    b.set_style(style);
    b
}

/// A spinner on stderr, hidden with `--quiet`.
pub fn spinner(style: ProgressStyle) -> ProgressBar {
    let b = ProgressBar::with_draw_target(None, draw_target());
    b.set_style(style);
    b
}

fn draw_target() -> ProgressDrawTarget {
    if quiet() {
        ProgressDrawTarget::hidden()
    } else {
        ProgressDrawTarget::stderr()
    }
}

/// The variables the CLI reads, by their `LAS_VK_` names.
pub const ENV_VARS: [&str; 3] = ["LAS_VK_DEVICE", "LAS_VK_VALIDATION", "LAS_VK_NO_TUNE"];

/// Accepts the old `LASVK_*` spelling of each variable in `ENV_VARS` (with a one-line
/// deprecation warning) by copying it to its `LAS_VK_*` name, where that is unset; clap
/// then reads the new name only.
pub fn accept_deprecated_env() {
    for new in ENV_VARS {
        let old = new.replacen("LAS_VK_", "LASVK_", 1);
        if let Some(v) = std::env::var_os(&old) {
            if std::env::var_os(new).is_none() {
                eprintln!("warning: {old} is deprecated: set {new} instead");
                // Called first thing in main, before any thread exists.
                std::env::set_var(new, v);
            } else {
                eprintln!("warning: {old} is deprecated and ignored ({new} is set)");
            }
        }
    }
}
