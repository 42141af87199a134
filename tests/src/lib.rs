//! Helpers shared by the integration tests: the path of the `plant` binary (built on first
//! use, in the profile the tests run in) and scratch directories.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The workspace's target directory (…/target), found from the running test binary
/// (…/target/<profile>/deps/<test>).
fn target_profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("current_exe");
    exe.parent()
        .and_then(Path::parent)
        .expect("test binary lives in target/<profile>/deps")
        .to_path_buf()
}

/// The `plant` binary, built once per test process with `cargo build -p plant`.
pub fn plant_bin() -> &'static Path {
    bin("plant", "plant")
}

/// A binary of a workspace package, built once per test process.
pub fn bin(package: &str, name: &'static str) -> &'static Path {
    static BUILT: OnceLock<std::sync::Mutex<Vec<(&'static str, &'static Path)>>> = OnceLock::new();
    let lock = BUILT.get_or_init(Default::default);
    let mut built = lock.lock().unwrap();
    if let Some((_, p)) = built.iter().find(|(n, _)| *n == name) {
        return p;
    }
    let dir = target_profile_dir();
    let release = dir.file_name().is_some_and(|n| n == "release");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.args(["build", "--quiet", "-p", package, "--bin", name]);
    if release {
        cmd.arg("--release");
    }
    cmd.current_dir(env!("CARGO_MANIFEST_DIR"));
    let status = cmd.status().expect("run cargo build");
    assert!(status.success(), "cargo build -p {package} --bin {name} failed");
    let path: &'static Path = Box::leak(dir.join(name).into_boxed_path());
    assert!(path.exists(), "{} not found after the build", path.display());
    built.push((name, path));
    path
}

/// A fresh scratch directory under the target directory, named for the test.
pub fn scratch(name: &str) -> PathBuf {
    let d = target_profile_dir().join("test-scratch").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create scratch dir");
    d
}
