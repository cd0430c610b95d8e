//! The official category conditioning vectors (CLIP ViT-L/14 text features, MIT-licensed data
//! of the LAS-Diffusion release; see `graph/data/conditioning/README.md`), shipped inside the
//! binary.

/// Category names, in the order the CLI lists them.
pub const CATEGORIES: [&str; 5] = ["chair", "table", "car", "airplane", "rifle"];

/// The text feature fed to the unconditioned branch ("an object").
pub const UNCONDITIONAL: &str = "an object";

fn npy(name: &str) -> &'static [u8] {
    match name {
        "chair" => include_bytes!("../data/conditioning/chair.npy"),
        "table" => include_bytes!("../data/conditioning/table.npy"),
        "car" => include_bytes!("../data/conditioning/car.npy"),
        "airplane" => include_bytes!("../data/conditioning/airplane.npy"),
        "rifle" => include_bytes!("../data/conditioning/rifle.npy"),
        _ => include_bytes!("../data/conditioning/an_object.npy"),
    }
}

/// The 768-value text feature of `category` (or of "an object"), or an error listing the
/// valid names.
pub fn text_feature(category: &str) -> Result<Vec<f32>, String> {
    if category != UNCONDITIONAL && !CATEGORIES.contains(&category) {
        return Err(format!("unknown category `{category}` (valid: {})", CATEGORIES.join(", ")));
    }
    let bytes = npy(category);
    // NumPy v1 header: magic (6), version (2), header length (2), header text.
    let header_len = usize::from(u16::from_le_bytes([bytes[8], bytes[9]]));
    let header = std::str::from_utf8(&bytes[10..10 + header_len]).map_err(|e| e.to_string())?;
    if !header.contains("'<f2'") || !header.contains("(768,)") {
        return Err(format!("conditioning vector `{category}`: unexpected header {header}"));
    }
    let data = &bytes[10 + header_len..];
    Ok(data.chunks_exact(2).map(|c| crate::checkpoint::f16_to_f32(u16::from_le_bytes([c[0], c[1]]))).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_category_has_a_feature_of_clip_norm() {
        for c in CATEGORIES.iter().copied().chain([UNCONDITIONAL]) {
            let v = text_feature(c).unwrap();
            assert_eq!(v.len(), 768);
            let norm = v.iter().map(|x| f64::from(*x).powi(2)).sum::<f64>().sqrt();
            assert!((15.0..21.0).contains(&norm), "{c}: norm {norm}");
        }
        let e = text_feature("sofa").unwrap_err();
        assert!(e.contains("unknown category `sofa` (valid: chair, table, car, airplane, rifle)"), "{e}");
    }
}
