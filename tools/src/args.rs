//! The CLI's enum-like flag values, as clap `ValueEnum`s (clap lists the valid values in
//! `--help`, in completions and in its one-line error).

use clap::ValueEnum;
use lasvk_graph::weights::Precision;
use serde::Serialize;

/// `--precision`: how weights are stored (in a converted file, or on the device).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PrecisionArg {
    #[default]
    F32,
    F16,
}

impl PrecisionArg {
    pub fn precision(self) -> Precision {
        match self {
            PrecisionArg::F32 => Precision::F32,
            PrecisionArg::F16 => Precision::F16,
        }
    }

    pub fn is_half(self) -> bool {
        self == PrecisionArg::F16
    }

    pub fn name(self) -> &'static str {
        self.precision().name()
    }
}

/// `--category`: the five categories of the text-conditioned models.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Category {
    Chair,
    Table,
    Car,
    Airplane,
    Rifle,
}

impl Category {
    pub fn name(self) -> &'static str {
        match self {
            Category::Chair => "chair",
            Category::Table => "table",
            Category::Car => "car",
            Category::Airplane => "airplane",
            Category::Rifle => "rifle",
        }
    }
}

/// `sample --format`: the mesh file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum MeshFormat {
    Glb,
    Obj,
    Ply,
}

impl MeshFormat {
    pub fn extension(self) -> &'static str {
        match self {
            MeshFormat::Glb => "glb",
            MeshFormat::Obj => "obj",
            MeshFormat::Ply => "ply",
        }
    }
}

/// `sample --stage`: how far to go.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    /// Both stages and marching cubes.
    Full,
    /// Stop after the occupancy stage: the occupied voxels as cubes (no SDF model needed).
    Occupancy,
}

/// `eval --generated-split` / `--reference-split`: a split of a procedural dataset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Split {
    Train,
    Heldout,
}

impl Split {
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Heldout => "heldout",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn categories_are_the_models_categories() {
        let names: Vec<&str> = Category::value_variants().iter().map(|c| c.name()).collect();
        assert_eq!(names, lasvk_graph::conditioning::CATEGORIES);
        let dataset: Vec<&str> = crate::dataset::shapes::CATEGORIES.to_vec();
        assert_eq!(names, dataset);
        for c in Category::value_variants() {
            assert_eq!(c.to_possible_value().unwrap().get_name(), c.name());
        }
    }

    #[test]
    fn precision_names_are_the_flag_values() {
        for p in PrecisionArg::value_variants() {
            assert_eq!(p.to_possible_value().unwrap().get_name(), p.name());
        }
    }
}
