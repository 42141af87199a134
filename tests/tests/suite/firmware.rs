//! The firmware on the emulated Cortex-M4F (qemu-system-arm -machine mps2-an386): its
//! digest of the paper run must equal the host's f32 run of the same self-test. The
//! command checksum is compared exactly: the controller uses the `libm` crate on every
//! target and the M4F's FPU is IEEE single precision, so the f32 commands are bit-identical.
//! Needs `rustup target add thumbv7em-none-eabihf` and qemu-system-arm (`.ci/run` installs both);
//! without them it says on one line that it skipped (a failure under `CI=true`).

use controller::selftest::{paper_config, run_paper, PAPER_TICKS};
use controller::{ControllerKind, NoClock, PaperController};
use std::path::Path;
use std::process::Command;

/// Runs the self-test firmware under QEMU with `features` (none: the default build) and
/// checks its digest against the host's f32 run of the same self-test; returns its output.
fn run_and_compare(features: &[&str]) -> Option<String> {
    let fw = Path::new(env!("CARGO_MANIFEST_DIR")).join("../controller/firmware");
    let missing = tests::all_missing([
        tests::target_missing("thumbv7em-none-eabihf"),
        tests::tool_missing("qemu-system-arm", "apt-get install qemu-system-arm"),
    ]);
    if !tests::can_run("firmware under QEMU", missing) {
        return None;
    }
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(&cargo);
    cmd.args(["run", "--release", "--quiet"]);
    if !features.is_empty() {
        cmd.args(["--features", &features.join(",")]);
    }
    // A build with features in a target directory of its own: the two tests run at once,
    // and neither may replace the other's binary between its build and its run.
    match features.first() {
        Some(f) => cmd.env("CARGO_TARGET_DIR", fw.join("target").join(f)),
        None => cmd.env_remove("CARGO_TARGET_DIR"),
    };
    let out = cmd.current_dir(&fw).output().expect("cargo run the firmware");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    eprintln!("{text}{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        out.status.success(),
        "the firmware exits 0 (every way-point, no violation)"
    );
    let last = text.lines().last().expect("semihosting output");
    assert!(
        last.starts_with("digest: "),
        "the last line is the digest: {last}"
    );
    // digest: <16 hex> ticks=<n> waypoints=<n> violations=<n>
    let f: Vec<&str> = last.split_whitespace().collect();
    assert_eq!(f.len(), 5, "{last}");
    assert_eq!(f[1].len(), 16);
    let checksum = u64::from_str_radix(f[1], 16).unwrap();
    let field = |s: &str, key: &str| s.strip_prefix(key).unwrap().parse::<u32>().unwrap();

    let mut ctl = Box::new(PaperController::<f32>::new(paper_config(ControllerKind::Mbd)).unwrap());
    let host = run_paper(&mut ctl, PAPER_TICKS, &mut NoClock, |_, _, _| {});
    assert_eq!(field(f[2], "ticks="), host.ticks);
    assert_eq!(field(f[3], "waypoints="), host.waypoints_reached);
    assert_eq!(field(f[4], "violations="), host.violations);
    assert_eq!(
        checksum, host.checksum,
        "MCU and host f32 commands differ (MCU {checksum:016x}, host {:016x})",
        host.checksum
    );
    // The porter's figures are printed.
    for key in ["ram: Controller", "stack: ", "instructions per tick", "metrics: "] {
        assert!(text.contains(key), "the firmware prints `{key}`");
    }
    Some(text)
}

/// The controller's size as the firmware prints it (`ram: Controller <n> B ...`).
fn controller_bytes(text: &str) -> usize {
    let line = text
        .lines()
        .find(|l| l.starts_with("ram: Controller "))
        .expect("the RAM line");
    line["ram: Controller ".len()..]
        .split_whitespace()
        .next()
        .and_then(|n| n.parse().ok())
        .expect("bytes")
}

#[test]
fn firmware_digest_under_qemu_matches_the_host_f32_run() {
    let Some(text) = run_and_compare(&[]) else {
        return;
    };
    assert!(text.contains("speed step prepared ahead"), "the default build");
}

/// The build for a 32 KiB part (firmware feature `small-ram`: the controller without the
/// coupled MPC and the heading MPC's second QP setup) runs the same MBD trajectory, bit for
/// bit (the digest equals the host's default build), in less than 32 KiB of controller
/// state.
#[test]
fn the_small_ram_firmware_runs_the_same_mbd_in_32_kib() {
    let Some(text) = run_and_compare(&["small-ram"]) else {
        return;
    };
    assert!(
        text.contains("no coupled MPC, speed step built on its tick"),
        "{text}"
    );
    let bytes = controller_bytes(&text);
    assert!(bytes < 32 * 1024, "the controller takes {bytes} B");
}
