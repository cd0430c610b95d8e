//! The build writes `las_vk.pc` next to the library (capi/build.rs) with the fields the README's
//! install recipe relies on; `pkg-config` (when installed) resolves it.

use std::path::Path;
use std::process::Command;

fn pc_path() -> &'static Path {
    Path::new(env!("LASVK_PC_PATH"))
}

fn field<'a>(text: &'a str, name: &str) -> &'a str {
    let key = format!("{name}:");
    text.lines()
        .find_map(|l| l.strip_prefix(&key))
        .map(str::trim)
        .unwrap_or_else(|| panic!("las_vk.pc has no `{name}:` line:\n{text}"))
}

#[test]
fn pc_file_is_generated_next_to_the_library_with_the_right_fields() {
    let path = pc_path();
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    // Next to liblas_vk.so: target/<profile>/las_vk.pc.
    let profile = path.parent().expect("a directory");
    assert!(
        profile.join("build").is_dir() && profile.join("deps").is_dir(),
        "{} is not a profile dir",
        profile.display()
    );
    assert_eq!(field(&text, "Name"), "las_vk");
    assert_eq!(field(&text, "Version"), env!("CARGO_PKG_VERSION"));
    assert_eq!(field(&text, "Libs"), "-L${libdir} -llas_vk");
    assert_eq!(field(&text, "Cflags"), "-I${includedir}");
    assert_eq!(field(&text, "Requires.private"), "vulkan");
    assert!(text.contains(&format!("prefix={}\n", env!("LASVK_PC_PREFIX"))), "{text}");
    assert!(text.contains("libdir=${exec_prefix}/lib\n") && text.contains("includedir=${prefix}/include\n"));
}

#[test]
fn pkg_config_resolves_the_file() {
    let dir = pc_path().parent().expect("a directory");
    let run = |args: &[&str]| Command::new("pkg-config").args(args).env("PKG_CONFIG_PATH", dir).output();
    let out = match run(&["--modversion", "las_vk"]) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("skipped: pkg-config not runnable ({e})");
            return;
        }
    };
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), env!("CARGO_PKG_VERSION"));
    if !run(&["--exists", "vulkan"]).is_ok_and(|o| o.status.success()) {
        eprintln!("skipped --cflags --libs: no vulkan.pc (libvulkan-dev)");
        return;
    }
    let out =
        run(&["--define-variable=prefix=/opt/lasvk", "--cflags", "--libs", "las_vk"]).expect("pkg-config ran once");
    let flags = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(flags.contains("-I/opt/lasvk/include"), "{flags}");
    assert!(flags.contains("-L/opt/lasvk/lib") && flags.contains("-llas_vk"), "{flags}");
}
