//! The SHA-256 of each bundled model file (the bytes graph's `bundled` module compiles in),
//! for the settings records `sample` writes: `BUNDLED_<NAME>_SHA256` in the environment of
//! the crate.

use sha2::{Digest, Sha256};

const FILES: [(&str, &str); 4] = [
    ("OCCUPANCY", "occupancy.safetensors"),
    ("SDF", "sdf.safetensors"),
    ("SKETCH_OCCUPANCY", "sketch_occupancy.safetensors"),
    ("SKETCH_VIT", "sketch_vit.safetensors"),
];

fn main() {
    let models = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models");
    for (key, file) in FILES {
        let path = models.join(file);
        println!("cargo:rerun-if-changed={}", path.display());
        let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let hex: String = Sha256::digest(&bytes).iter().map(|b| format!("{b:02x}")).collect();
        println!("cargo:rustc-env=BUNDLED_{key}_SHA256={hex}");
    }
}
