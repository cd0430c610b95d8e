//! capi/examples/attach_chair.rs (the Rust API on a host-created device, validation on) runs
//! and reports a good mesh. `cargo test` builds examples before running tests.

use std::path::Path;
use std::process::Command;

#[test]
fn rust_example_attaches_and_generates() {
    let exe = std::env::current_exe().unwrap();
    let profile = exe.parent().and_then(Path::parent).expect("test binary in target/<profile>/deps");
    let example = profile.join("examples").join("attach_chair");
    assert!(
        example.exists(),
        "{} was not built (a plain `cargo test` builds the examples; `--test` alone does not)",
        example.display()
    );
    let run = Command::new(&example).args(["3", "2"]).output().expect("running the Rust example");
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        run.status.success() && stdout.contains("\nok\n"),
        "Rust example failed ({}):\n{stdout}\n{stderr}",
        run.status
    );
    assert!(stdout.contains("chair: "), "{stdout}");
}
