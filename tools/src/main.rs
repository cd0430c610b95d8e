//! `las-vk`: LAS-Diffusion 3D shape generation on any Vulkan GPU.
//!
//! The CLI is the only place that reads the environment: it turns flags and variables into an
//! `EngineConfig` and passes it down.

mod args;
mod bounds;
mod convert;
mod dataset;
mod devices;
mod error;
mod eval;
mod forward;
mod forward_sketch;
mod output;
mod preview;
mod profile;
mod render;
mod sample;
mod sketch_cmd;
mod sketch_input;
mod ui;
mod vit;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::error::ErrorKind;
use clap::{CommandFactory, Parser, Subcommand};
use lasvk_engine::{Context, DeviceSelector, EngineConfig};

use crate::error::{CliError, Result};

#[derive(Parser)]
#[command(name = "las-vk", version, about = "LAS-Diffusion 3D shape generation on Vulkan")]
struct Cli {
    /// Vulkan device to use: an index or a case-insensitive name substring (see `las-vk devices`).
    #[arg(long, global = true, env = "LAS_VK_DEVICE", value_name = "INDEX|NAME")]
    device: Option<DeviceSelector>,
    /// Enable the Vulkan validation layer; any message makes the command fail.
    #[arg(long, global = true, env = "LAS_VK_VALIDATION")]
    validation: bool,
    /// Pipeline cache file (default: $XDG_CACHE_HOME/las-vk/pipelines.bin or ~/.cache/...).
    #[arg(long, global = true, value_name = "FILE", conflicts_with = "no_pipeline_cache")]
    pipeline_cache: Option<PathBuf>,
    /// Do not read or write a pipeline cache file.
    #[arg(long, global = true)]
    no_pipeline_cache: bool,
    /// Kernel-choice tuning file (default: tuning.json beside the pipeline cache).
    #[arg(long, global = true, value_name = "FILE")]
    tuning_file: Option<PathBuf>,
    /// Use the built-in kernel choices: the tuning file is neither read nor written.
    #[arg(long, global = true, env = "LAS_VK_NO_TUNE")]
    no_tune: bool,
    /// No progress bars and no summary lines; results (JSON, tables, listings), warnings and
    /// errors still print.
    #[arg(short, long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List every Vulkan device, its capabilities, and which one las-vk would use.
    Devices {
        /// One JSON object on stdout: `{"chosen": INDEX or null, "devices": [...]}`.
        #[arg(long)]
        json: bool,
    },
    /// Measure the device's f32 FMA throughput and memory bandwidth (the roofline).
    BenchPeak,
    /// Run ONE denoiser forward on .npy inputs and write the output as .npy (parity checks).
    Forward(forward::ForwardArgs),
    /// Training data: procedural shapes of the five categories as SDF grids.
    #[command(subcommand)]
    Dataset(dataset::DatasetCommand),
    /// Generate shapes: occupancy diffusion, GPU handoff, SDF diffusion, marching cubes.
    Sample(sample::SampleArgs),
    /// Fill the tuning file for a `sample` request ahead of time: every tuned op of its graphs
    /// is checked against its reference variant and timed, the fastest kept.
    Tune(sample::SampleArgs),
    /// `sample` with GPU timestamps on every dispatch: tables per stage, kernel family and
    /// layer against the device peak; `--trace` writes a Chrome / Perfetto trace.
    Profile(profile::ProfileArgs),
    /// Compare generated shapes with references: COV, MMD, 1-NNA (Chamfer) and category accuracy.
    Eval(eval::EvalArgs),
    /// Render mesh files (.glb, .gltf, .obj, .ply) to a shaded PNG with the engine.
    Render(render::RenderArgs),
    /// Draw a mesh as the official training sketches (224 px, Canny edges, black on white),
    /// from one view, or the 50-sketch training set of a shape (--dataset).
    Sketch(sketch_cmd::SketchArgs),
    /// Score generated meshes against a sketch: silhouette IoU (the sketch's enclosed shape
    /// vs the mesh seen from the sketch's camera) and Sketch-CD (2D Chamfer of the lines).
    EvalSketch(sketch_cmd::EvalSketchArgs),
    /// Convert a ViT checkpoint (timm, OpenCLIP or Hugging Face CLIP layout) into a las-vk ViT
    /// file (timm names, safetensors, optionally f16).
    ConvertVit(vit::ConvertVitArgs),
    /// Encode a sketch (or the white image) with a ViT on the GPU: forward_features as .npy.
    VitFeatures(vit::VitFeaturesArgs),
    /// Convert an official LAS-Diffusion checkpoint (PyTorch Lightning .ckpt) into a las-vk
    /// model file (safetensors with the model config). No Python needed.
    Convert {
        /// The official checkpoint.
        checkpoint: PathBuf,
        /// Output model file (written through a temporary file, then renamed).
        #[arg(short, long, value_name = "MODEL.safetensors")]
        out: PathBuf,
        /// Take the raw training weights instead of the EMA weights.
        #[arg(long)]
        no_ema: bool,
        /// Stored weights: f32, or f16 (half the size; computed in f32).
        #[arg(long, value_enum, default_value_t = args::PrecisionArg::F32)]
        precision: args::PrecisionArg,
    },
    /// Print a shell completion script on stdout (e.g. `las-vk completions bash >
    /// ~/.local/share/bash-completion/completions/las-vk`).
    Completions {
        /// The shell.
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
}

impl Cli {
    fn config(&self) -> Result<EngineConfig> {
        if let Some(p) = &self.pipeline_cache {
            // It is read and replaced: only a regular file (or a new one) will do.
            if std::fs::metadata(p).is_ok_and(|m| !m.is_file()) {
                return Err(format!("--pipeline-cache {}: not a regular file", p.display()).into());
            }
        }
        let pipeline_cache =
            if self.no_pipeline_cache { None } else { self.pipeline_cache.clone().or_else(default_cache_path) };
        let tuning = lasvk_engine::tuning::TuningConfig {
            mode: self.no_tune.then_some(lasvk_engine::tuning::TuneMode::Builtin),
            path: self.tuning_file.clone().or_else(|| default_cache_dir().map(|d| d.join("tuning.json"))),
        };
        Ok(EngineConfig { validation: self.validation, device: self.device.clone(), pipeline_cache, tuning })
    }
}

fn default_cache_path() -> Option<PathBuf> {
    Some(default_cache_dir()?.join("pipelines.bin"))
}

/// $XDG_CACHE_HOME/las-vk, else ~/.cache/las-vk.
fn default_cache_dir() -> Option<PathBuf> {
    let base = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))?;
    Some(base.join("las-vk"))
}

fn main() -> ExitCode {
    // Bugs still get one line, not a backtrace.
    std::panic::set_hook(Box::new(|info| {
        eprintln!("error: internal error (please report): {info}");
    }));
    ui::accept_deprecated_env();
    // Argument errors get one line too (help and version print as usual).
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e)
            if matches!(
                e.kind(),
                ErrorKind::DisplayHelp
                    | ErrorKind::DisplayVersion
                    | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            ) =>
        {
            e.exit()
        }
        Err(e) => {
            // The message lines before clap's usage / help hint, joined.
            let text = e.render().to_string();
            let lines: Vec<&str> =
                text.lines().map(str::trim).take_while(|l| !l.is_empty() && !l.starts_with("Usage:")).collect();
            eprintln!("{} (see --help)", lines.join(" "));
            return ExitCode::from(2);
        }
    };
    ui::set_quiet(cli.quiet);
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: &Cli) -> Result<()> {
    if let Command::Completions { shell } = cli.command {
        clap_complete::generate(shell, &mut Cli::command(), "las-vk", &mut std::io::stdout());
        return Ok(());
    }
    let config = cli.config()?;
    match cli.command {
        Command::Completions { .. } => Ok(()),
        Command::Devices { json } => devices::print(&config, json),
        Command::Sample(ref args) => sample::run(&config, args),
        Command::Tune(ref args) => sample::tune(&config, args),
        Command::Dataset(ref cmd) => dataset::run(cmd),
        Command::Forward(ref args) => forward::run(&config, args),
        Command::Render(ref args) => render::run(&config, args),
        Command::Eval(ref args) => eval::run(args),
        Command::Profile(ref args) => profile::run(&config, args),
        Command::Sketch(ref args) => sketch_cmd::run(&config, args),
        Command::EvalSketch(ref args) => sketch_cmd::eval(&config, args),
        Command::ConvertVit(ref args) => vit::convert(args),
        Command::VitFeatures(ref args) => vit::features(&config, args),
        Command::Convert { ref checkpoint, ref out, no_ema, precision } => {
            convert::run(checkpoint, out, !no_ema, precision.is_half())
        }
        Command::BenchPeak => {
            let ctx = Context::new(&config)?;
            let info = ctx.info().clone();
            say!("device: {} ({})", info.name, info.kind.name());
            let peak = lasvk_engine::ops::peak::measure(&ctx)?;
            println!("f32 FMA throughput: {:.1} GFLOP/s", peak.fma_gflops);
            println!("copy bandwidth:     {:.1} GB/s", peak.bandwidth_gbs);
            finish(ctx)
        }
    }
}

/// Shuts the context down; with validation on, reports every message and fails.
fn finish(ctx: Context) -> Result<()> {
    let messages = ctx.take_validation_messages();
    for m in &messages {
        eprintln!("validation: {m}");
    }
    ctx.shutdown()?;
    if messages.is_empty() {
        Ok(())
    } else {
        Err(CliError::Validation(messages.len()))
    }
}
