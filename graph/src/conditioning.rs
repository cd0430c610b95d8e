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
pub fn text_feature(category: &str) -> crate::Result<Vec<f32>> {
    if category != UNCONDITIONAL && !CATEGORIES.contains(&category) {
        return Err(crate::Error::UnknownChoice {
            what: "category",
            value: category.to_string(),
            choices: format!("valid: {}", CATEGORIES.join(", ")),
        });
    }
    let bytes = npy(category);
    let (shape, values) = crate::npy::parse(bytes)?.into_floats(category)?;
    if shape != [768] {
        return Err(crate::Error::invalid(format!(
            "conditioning vector `{category}`: shape {shape:?}, expected [768]"
        )));
    }
    Ok(values)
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
        let e = text_feature("sofa").unwrap_err().to_string();
        assert!(e.contains("unknown category `sofa` (valid: chair, table, car, airplane, rifle)"), "{e}");
    }
}
