//! `las-vk dataset procedural`: the bundled model's training data. Five categories of
//! randomized primitive assemblies with exact analytic SDFs, written in the official training
//! layout (one folder per category of res^3 float32 SDF .npy grids) with a train / held-out
//! split, deterministic by seed.

pub mod grid;
pub mod sdf;
pub mod shapes;

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::{Args, Subcommand};
use indicatif::ProgressStyle;

use crate::error::{CliError, Result};

#[derive(Subcommand)]
pub enum DatasetCommand {
    /// Write procedural shapes of the five categories as SDF grids.
    Procedural(ProceduralArgs),
}

#[derive(Args)]
pub struct ProceduralArgs {
    /// Output folder: <out>/<category>/<category>_<index>.npy, plus <category>_train.lst,
    /// <category>_heldout.lst and <category>_variants.tsv (each shape's variant).
    #[arg(short, long)]
    out: PathBuf,
    /// Training shapes per category.
    #[arg(long, default_value_t = 200, value_parser = crate::bounds::count(0, crate::bounds::MAX_SHAPES))]
    per_category: usize,
    /// Held-out shapes per category (indices after the training ones).
    #[arg(long, default_value_t = 100, value_parser = crate::bounds::count(0, crate::bounds::MAX_SHAPES))]
    held_out: usize,
    /// Grid resolution (a multiple of 8).
    #[arg(long, default_value_t = 128, value_parser = crate::bounds::count(8, crate::bounds::MAX_RES))]
    res: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Only these categories (comma-separated).
    #[arg(long, value_enum, value_delimiter = ',')]
    categories: Vec<crate::args::Category>,
    /// Also write each shape's surface as OBJ next to its grid (for inspection).
    #[arg(long)]
    meshes: bool,
    /// Four-legged tables with stretchers get 1 to this many levels of them, thicker when
    /// above 1 (1 reproduces the bundled model's data; the sketch model uses 3).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=3))]
    table_bar_levels: u8,
    /// Keep only shapes whose variant name (as in `<category>_variants.tsv`) contains this
    /// text; repeat for several (any may match). Skipped indices keep their numbers, so a
    /// kept shape is the same shape as without the filter (e.g. more barred tables for the
    /// sketch model: `--categories table --variant "3 bar levels"`).
    #[arg(long)]
    variant: Vec<String>,
}

/// How many indices past the requested count a `--variant` filter may scan per shape before
/// it is taken for a filter that matches nothing (the rarest variant is about 1 in 20).
const VARIANT_SCAN_PER_SHAPE: usize = 1000;

pub fn run(cmd: &DatasetCommand) -> Result<()> {
    let DatasetCommand::Procedural(a) = cmd;
    if a.res == 0 || a.res % 8 != 0 {
        return Err(format!("--res {} must be a positive multiple of 8", a.res).into());
    }
    let cats: Vec<usize> = if a.categories.is_empty() {
        (0..shapes::CATEGORIES.len()).collect()
    } else {
        a.categories
            .iter()
            .map(|c| {
                shapes::CATEGORIES.iter().position(|k| *k == c.name()).ok_or_else(|| {
                    format!("unknown category `{}` (valid: {})", c.name(), shapes::CATEGORIES.join(", "))
                })
            })
            .collect::<Result<_, _>>()?
    };
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let total = (a.per_category + a.held_out) * cats.len();
    let bar = crate::ui::bar(
        total as u64,
        ProgressStyle::with_template("{prefix:>9} [{bar:30}] {pos}/{len} {per_sec} {eta}")
            .unwrap()
            .progress_chars("=> "),
    );
    let t0 = Instant::now();
    for &c in &cats {
        let name = shapes::CATEGORIES[c];
        bar.set_prefix(name);
        let dir = a.out.join(name);
        std::fs::create_dir_all(&dir).map_err(|e| CliError::io(&dir, e))?;
        let mut lists = (String::new(), String::new());
        let mut variants = String::from("shape\tvariant\n");
        let wanted = a.per_category + a.held_out;
        let options = shapes::Options { max_bar_levels: a.table_bar_levels.into() };
        let (mut kept, mut seen) = (0, std::collections::BTreeSet::new());
        for i in 0usize.. {
            if kept == wanted {
                break;
            }
            if i >= (wanted + 1) * VARIANT_SCAN_PER_SHAPE {
                bar.finish_and_clear();
                let seen: Vec<&str> = seen.into_iter().collect();
                return Err(format!(
                    "--variant {}: only {kept} of the first {i} {name} shapes match (its variants: {})",
                    a.variant.join(" / "),
                    seen.join("; ")
                )
                .into());
            }
            let (shape, variant) = shapes::build(c, i as u64, a.seed, options);
            seen.insert(variant);
            if !a.variant.is_empty() && !a.variant.iter().any(|v| variant.contains(v.as_str())) {
                continue;
            }
            variants.push_str(&format!("{name}_{i:05}\t{variant}\n"));
            let grid = grid::sdf_grid(&shape, a.res, threads);
            let stem = format!("{name}_{i:05}");
            write_npy(&dir.join(format!("{stem}.npy")), a.res, &grid)?;
            if a.meshes {
                let g = lasvk_graph::mesh::grid::SdfGrid { n: a.res, values: grid };
                lasvk_graph::mesh::export::write_mesh(
                    &lasvk_graph::mesh::marching_cubes::marching_cubes(&g),
                    &dir.join(format!("{stem}.obj")),
                )?;
            }
            let list = if kept < a.per_category { &mut lists.0 } else { &mut lists.1 };
            list.push_str(&stem);
            list.push('\n');
            kept += 1;
            bar.inc(1);
        }
        let path = a.out.join(format!("{name}_train.lst"));
        std::fs::write(&path, &lists.0).map_err(|e| CliError::io(&path, e))?;
        let path = a.out.join(format!("{name}_heldout.lst"));
        std::fs::write(&path, &lists.1).map_err(|e| CliError::io(&path, e))?;
        let path = a.out.join(format!("{name}_variants.tsv"));
        std::fs::write(&path, &variants).map_err(|e| CliError::io(&path, e))?;
    }
    bar.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    crate::say!(
        "{}: {total} shapes at {}^3 in {secs:.1} s ({:.1} shapes/s, {threads} threads)",
        a.out.display(),
        a.res,
        total as f64 / secs
    );
    Ok(())
}

/// A (res, res, res) float32 .npy, through a temporary file.
fn write_npy(path: &Path, res: usize, values: &[f32]) -> Result<()> {
    Ok(lasvk_graph::npy::write_f32(path, &[res, res, res], values)?)
}
