//! Helpers shared by the integration tests: the path of the `plant` binary (built on first
//! use, in the profile the tests run in), scratch directories, and every built-in scenario's
//! runs computed once per test process ([`builtins`]).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

pub mod builtins;
pub mod pty;

/// The workspace's target directory (…/target), found from the running test binary
/// (…/target/<profile>/deps/<test>).
fn target_profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("current_exe");
    exe.parent()
        .and_then(Path::parent)
        .expect("test binary lives in target/<profile>/deps")
        .to_path_buf()
}

/// The `plant` binary, built once per test process (see [`bin`]).
pub fn plant_bin() -> &'static Path {
    bin("plant", "plant")
}

/// A binary of a workspace package, built once per test process.
///
/// Built as `cargo build --workspace --bins --tests`: the feature set of `cargo test
/// --workspace`, whose dev-dependencies turn on features of shared crates (nalgebra's `std`
/// for the tests' oracles, plotters' SVG for criterion). `cargo build -p plant --bin plant`
/// resolves without them and so compiled the controller, the simulator and the tool a second
/// time: 72 s of a cold run's 203 s of tests, on 2 cores. With the same features, everything
/// but the binaries' `main` is already built by the test run, and the build takes seconds.
pub fn bin(package: &str, name: &'static str) -> &'static Path {
    static BUILT: OnceLock<std::sync::Mutex<Vec<(&'static str, &'static Path)>>> = OnceLock::new();
    let lock = BUILT.get_or_init(Default::default);
    // A build that failed in another test panicked while holding the lock: its message is
    // that test's, and this one builds (and fails) on its own rather than on a PoisonError.
    let mut built = lock.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, p)) = built.iter().find(|(n, _)| *n == name) {
        return p;
    }
    let dir = target_profile_dir();
    let release = dir.file_name().is_some_and(|n| n == "release");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.args(["build", "--quiet", "--workspace", "--bins", "--tests"]);
    if release {
        cmd.arg("--release");
    }
    cmd.current_dir(env!("CARGO_MANIFEST_DIR"));
    let status = cmd.status().expect("run cargo build");
    assert!(
        status.success(),
        "cargo build --workspace --bins --tests (for {package}'s {name}) failed"
    );
    let path: &'static Path = Box::leak(dir.join(name).into_boxed_path());
    assert!(path.exists(), "{} not found after the build", path.display());
    built.push((name, path));
    path
}

/// The node firmware's ELF (built once per test process with `cd controller/firmware &&
/// cargo build --release`), or `None` with a `skipped:` line where the Cortex-M target or
/// qemu-system-arm is missing (under `CI=true` a panic: CI installs both).
pub fn node_firmware(check: &str) -> Option<PathBuf> {
    let missing = all_missing([
        target_missing("thumbv7em-none-eabihf"),
        tool_missing("qemu-system-arm", "apt-get install qemu-system-arm"),
    ]);
    if !can_run(check, missing) {
        return None;
    }
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    let elf = BUILT.get_or_init(|| {
        let fw = Path::new(env!("CARGO_MANIFEST_DIR")).join("../controller/firmware");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let out = Command::new(&cargo)
            .args(["build", "--release", "--quiet"])
            .current_dir(&fw)
            .env_remove("CARGO_TARGET_DIR")
            .output()
            .expect("cargo build the firmware");
        assert!(
            out.status.success(),
            "cd controller/firmware && cargo build --release: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let elf = fw.join("target/thumbv7em-none-eabihf/release/node");
        assert!(elf.is_file(), "{} after the build", elf.display());
        elf
    });
    Some(elf.clone())
}

/// A fresh scratch directory under the target directory, named for the test.
pub fn scratch(name: &str) -> PathBuf {
    let d = target_profile_dir().join("test-scratch").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create scratch dir");
    d
}

/// Whether an optional check can run on this machine. `missing` says what it lacks (a
/// system tool, a rustup target); `None` means it can run. When it cannot:
/// - with `CI=true` (CI installs every tool, so nothing may be skipped there) the calling
///   test fails, naming what is missing;
/// - elsewhere one line `skipped: CHECK: WHY` goes to stderr, written past the test
///   harness's output capture so that `cargo test` shows it, and the caller returns early.
pub fn can_run(check: &str, missing: Option<String>) -> bool {
    let Some(why) = missing else { return true };
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("{check} cannot run under CI=true: {why}");
    }
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "skipped: {check}: {why}");
    false
}

/// `None` if `program --version` runs, else why not (for [`can_run`]).
pub fn tool_missing(program: &str, install: &str) -> Option<String> {
    match Command::new(program).arg("--version").output() {
        Ok(o) if o.status.success() => None,
        _ => Some(format!("{program} not found ({install})")),
    }
}

/// `None` if `program` is an executable file in a directory of the PATH, else why not (for
/// [`can_run`]): for tools whose `--version` needs more than the program (Slurm's clients
/// read the cluster's configuration first).
pub fn program_missing(program: &str, install: &str) -> Option<String> {
    use std::os::unix::fs::PermissionsExt;
    let path = std::env::var_os("PATH").unwrap_or_default();
    let found = std::env::split_paths(&path).any(|d| {
        std::fs::metadata(d.join(program)).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
    });
    (!found).then(|| format!("{program} not found ({install})"))
}

/// `None` if the rustup target is installed for the toolchain in use, else why not.
pub fn target_missing(target: &str) -> Option<String> {
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let sysroot = Command::new(rustc)
        .args(["--print", "sysroot"])
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    match sysroot {
        Some(s) if Path::new(&s).join("lib/rustlib").join(target).is_dir() => None,
        _ => Some(format!(
            "the {target} target is not installed (rustup target add {target})"
        )),
    }
}

/// Every reason of `reasons` joined, `None` if there is none.
pub fn all_missing<const N: usize>(reasons: [Option<String>; N]) -> Option<String> {
    let v: Vec<String> = reasons.into_iter().flatten().collect();
    (!v.is_empty()).then(|| v.join("; "))
}

/// Helpers of the two-process tests (`plant hil` and `controller-node`).
pub mod hil {
    use super::{bin, plant_bin};
    use std::path::{Path, PathBuf};
    use std::process::{Child, Command, Output, Stdio};

    /// Sends `sig` (STOP, CONT, INT, TERM, KILL...) to a child with kill(1).
    pub fn signal(child: &Child, sig: &str) {
        let ok = Command::new("kill")
            .args([&format!("-{sig}"), &child.id().to_string()])
            .status()
            .unwrap()
            .success();
        assert!(ok, "kill -{sig}");
    }

    /// `plant hil ARGS` with its output piped, to spawn (the node binary built first, for
    /// `--spawn-controller`).
    pub fn hil(args: &[&str]) -> Command {
        node_bin();
        let mut c = Command::new(plant_bin());
        c.arg("hil")
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        c
    }

    pub fn node_bin() -> &'static Path {
        bin("shm-bridge", "controller-node")
    }

    pub fn service(name: &str) -> String {
        format!("test-{name}-{}", std::process::id())
    }

    pub fn run(args: &[&str]) -> Output {
        node_bin();
        Command::new(plant_bin()).args(args).output().expect("run plant")
    }

    /// The in-process run the shared-memory runs are compared with.
    pub fn simulate(scenario: &str, controller: &str, out: &Path) {
        let o = run(&[
            "simulate",
            "--scenario",
            scenario,
            "--controller",
            controller,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
    }

    pub fn text(o: &Output) -> String {
        format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        )
    }

    pub fn summary(dir: &Path) -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
    }

    pub fn rows(dir: &Path) -> Vec<Vec<f64>> {
        let mut r = csv::Reader::from_path(dir.join("trajectory.csv")).unwrap();
        r.records()
            .map(|x| x.unwrap().iter().map(|v| v.parse().unwrap()).collect())
            .collect()
    }

    pub fn start_node(service: &str, extra: &[&str]) -> Child {
        Command::new(node_bin())
            .args(["--service", service])
            .args(extra)
            .stdout(Stdio::null())
            .spawn()
            .expect("start controller-node")
    }

    /// A built-in scenario as the TOML file `plant scenarios --show` prints.
    pub fn builtin_toml(name: &str) -> String {
        let o = Command::new(plant_bin())
            .args(["scenarios", "--show", name])
            .output()
            .unwrap();
        assert!(o.status.success(), "plant scenarios --show {name}");
        String::from_utf8(o.stdout).unwrap()
    }

    /// A scenario file: the paper path, `duration` seconds.
    pub fn short_scenario(dir: &Path, duration: f64) -> PathBuf {
        let f = dir.join("short.toml");
        let toml = builtin_toml("paper").replace("duration = 400.0", &format!("duration = {duration:.1}"));
        std::fs::write(&f, toml).unwrap();
        f
    }
}

/// `None` if libclang (which bindgen loads to build `plant/fmu`: `plant fmu`) is on this
/// machine, else why not (for [`can_run`]). `LIBCLANG_PATH`, when set, is the only place
/// looked in (as bindgen's clang-sys reads it first; the bare-machine check sets it to an
/// empty directory, as a machine with only rustup has none).
pub fn libclang_missing() -> Option<String> {
    let has = |dir: &Path| {
        std::fs::read_dir(dir).is_ok_and(|d| {
            d.flatten()
                .any(|e| e.file_name().to_str().is_some_and(is_libclang))
        })
    };
    let found = match std::env::var_os("LIBCLANG_PATH") {
        Some(p) => has(Path::new(&p)),
        None => {
            let llvm = std::fs::read_dir("/usr/lib")
                .into_iter()
                .flatten()
                .flatten()
                .any(|e| {
                    e.file_name().to_str().is_some_and(|n| n.starts_with("llvm-"))
                        && has(&e.path().join("lib"))
                });
            llvm || ["/usr/lib/x86_64-linux-gnu", "/usr/lib64", "/usr/local/lib"]
                .iter()
                .any(|d| has(Path::new(d)))
        }
    };
    (!found).then(|| {
        "libclang not found (bindgen needs it to build plant/fmu: apt-get install libclang-dev)".into()
    })
}

/// Whether a file name is the libclang bindgen loads (`libclang.so`, `libclang.so.14`,
/// `libclang-14.so.1`), not LLVM's C++ library beside it (`libclang-cpp.so.14`, which a
/// machine may have alone: with it taken for libclang, the FMU tests ran and failed to
/// build instead of saying they skipped).
pub fn is_libclang(name: &str) -> bool {
    name.starts_with("libclang") && name.contains(".so") && !name.starts_with("libclang-cpp")
}

/// The FMU of `plant fmu` (`target/<profile>/test-scratch/fmu-built/CyberShip2.fmu`), built
/// once per test process; `None` (after one `skipped:` line) where libclang is missing.
pub fn cybership2_fmu(check: &str) -> Option<&'static Path> {
    if !can_run(check, libclang_missing()) {
        return None;
    }
    static FMU: OnceLock<PathBuf> = OnceLock::new();
    Some(FMU.get_or_init(|| {
        let out = scratch("fmu-built");
        let o = Command::new(plant_bin())
            .args(["fmu", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "plant fmu: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        out.join("CyberShip2.fmu")
    }))
}

#[cfg(test)]
mod libclang_names {
    #[test]
    fn libclang_is_told_from_llvm_s_cpp_library() {
        for name in [
            "libclang.so",
            "libclang.so.14",
            "libclang-14.so.1",
            "libclang.so.14.0.6",
        ] {
            assert!(super::is_libclang(name), "{name}");
        }
        for name in [
            "libclang-cpp.so.14",
            "libclang-cpp.so",
            "libLLVM-14.so",
            "libclang.a",
        ] {
            assert!(!super::is_libclang(name), "{name}");
        }
    }
}
