//! include/las_vk.h is what cbindgen generates from this crate (regenerate with LAS_VK_BLESS=1).

use std::path::Path;

#[test]
fn header_is_up_to_date() {
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(crate_dir.join("cbindgen.toml")).expect("capi/cbindgen.toml");
    let mut generated = Vec::new();
    cbindgen::Builder::new()
        .with_crate(crate_dir)
        .with_config(config)
        .generate()
        .expect("cbindgen runs on capi/src")
        .write(&mut generated);
    let path = crate_dir.join("../include/las_vk.h");
    if std::env::var_os("LAS_VK_BLESS").is_some() || std::env::var_os("LASVK_BLESS").is_some() {
        std::fs::write(&path, &generated).unwrap();
        return;
    }
    let committed = std::fs::read(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "include/las_vk.h is out of date with capi/src: run `LAS_VK_BLESS=1 cargo test -p lasvk-capi --release --test header`"
    );
}
