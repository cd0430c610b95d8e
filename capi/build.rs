//! Writes `las_vk.pc` (pkg-config) next to the library, e.g. `target/release/las_vk.pc`.
//!
//! The prefix written into it is `LAS_VK_PREFIX` at build time (default `/usr/local`); the
//! README's install recipe copies the library, the header and this file under that prefix.

use std::path::{Path, PathBuf};

fn pc_text(prefix: &str, version: &str) -> String {
    format!(
        "prefix={prefix}\n\
         exec_prefix=${{prefix}}\n\
         libdir=${{exec_prefix}}/lib\n\
         includedir=${{prefix}}/include\n\
         \n\
         Name: las_vk\n\
         Description: las-vk: LAS-Diffusion shape generation on any Vulkan device (C API)\n\
         Version: {version}\n\
         Requires.private: vulkan\n\
         Libs: -L${{libdir}} -llas_vk\n\
         Libs.private: -lpthread -ldl -lm\n\
         Cflags: -I${{includedir}}\n"
    )
}

/// The directory the library lands in: OUT_DIR is `<profile dir>/build/<pkg>-<hash>/out`.
fn profile_dir(out_dir: &Path) -> Option<PathBuf> {
    out_dir.ancestors().nth(3).map(Path::to_path_buf)
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=LAS_VK_PREFIX");
    println!("cargo:rerun-if-env-changed=LASVK_PREFIX");
    // The old spelling still works, with a warning.
    let prefix = std::env::var("LAS_VK_PREFIX")
        .or_else(|_| {
            let v = std::env::var("LASVK_PREFIX")?;
            println!("cargo:warning=LASVK_PREFIX is deprecated: set LAS_VK_PREFIX instead");
            Ok::<_, std::env::VarError>(v)
        })
        .unwrap_or_else(|_| "/usr/local".into());
    let version = std::env::var("CARGO_PKG_VERSION").expect("cargo sets CARGO_PKG_VERSION");
    let out_dir = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    let text = pc_text(&prefix, &version);
    let in_out = out_dir.join("las_vk.pc");
    std::fs::write(&in_out, &text).expect("write las_vk.pc into OUT_DIR");
    // Tests read the copy next to the library through this variable.
    let mut published = in_out.clone();
    if let Some(dir) = profile_dir(&out_dir) {
        let next_to_lib = dir.join("las_vk.pc");
        match std::fs::write(&next_to_lib, &text) {
            Ok(()) => published = next_to_lib,
            Err(e) => println!("cargo:warning=could not write {}: {e}", next_to_lib.display()),
        }
    }
    println!("cargo:rustc-env=LASVK_PC_PATH={}", published.display());
    println!("cargo:rustc-env=LASVK_PC_PREFIX={prefix}");
}
