//! `las-vk convert`: official checkpoint -> las-vk model file.

use std::path::Path;
use std::time::Instant;

use lasvk_graph::checkpoint::Checkpoint;
use lasvk_graph::convert::convert;

use crate::error::{CliError, Result};

pub fn run(checkpoint: &Path, output: &Path, use_ema: bool, half: bool) -> Result<()> {
    let t0 = Instant::now();
    let ckpt = Checkpoint::open(checkpoint)?;
    let source =
        checkpoint.file_name().map_or_else(|| checkpoint.display().to_string(), |n| n.to_string_lossy().into_owned());
    let model = convert(&ckpt, use_ema, &source).map_err(|e| CliError::context(checkpoint.display().to_string(), e))?;
    model.write(output, half)?;
    let params: usize = model.tensors.values().map(|(s, _)| s.iter().product::<usize>()).sum();
    let config: Vec<String> = model.config.iter().map(|(k, v)| format!("{k}={v}")).collect();
    crate::say!(
        "{}: {} model, {} weights, {} tensors, {:.2} M parameters ({}), {}",
        output.display(),
        model.stage.name(),
        if use_ema { "EMA" } else { "raw" },
        model.tensors.len(),
        params as f64 / 1e6,
        if half { "f16" } else { "f32" },
        config.join(" ")
    );
    crate::say!("converted in {:.1} s", t0.elapsed().as_secs_f64());
    Ok(())
}
