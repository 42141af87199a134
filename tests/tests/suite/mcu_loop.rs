//! The controller on the microcontroller, in the loop: `plant hil --link qemu` drives the
//! node firmware (controller/firmware, `--bin node`) under qemu-system-arm's mps2-an386 over
//! its UART. Lockstep runs are byte-identical to `plant simulate --precision f32`; QEMU
//! killed mid-run is `died`; broken frames are dropped, counted and asked again.
//!
//! Needs `rustup target add thumbv7em-none-eabihf` and qemu-system-arm (`.ci/run` installs
//! both); without them each test says on one line that it skipped (a failure under
//! `CI=true`). The firmware is built here with cargo, as tests/tests/suite/firmware.rs does.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};
use tests::hil::{builtin_toml, summary, text};
use tests::{plant_bin, scratch};

/// The node firmware's ELF, built once per test process; `None` (after one `skipped:` line)
/// when the target or QEMU is missing.
fn node_elf(check: &str) -> Option<PathBuf> {
    tests::node_firmware(check)
}

fn scenario(dir: &Path, name: &str, duration: f64) -> PathBuf {
    let f = dir.join(format!("{name}-{duration}.toml"));
    let toml = builtin_toml(name);
    let line = toml
        .lines()
        .find(|l| l.starts_with("duration = "))
        .expect("a duration line");
    let toml = toml.replace(line, &format!("duration = {duration:.1}"));
    std::fs::write(&f, toml).unwrap();
    f
}

fn plant(args: &[&str]) -> Output {
    Command::new(plant_bin()).args(args).output().expect("run plant")
}

fn simulate_f32(sc: &Path, controller: &str, out: &Path) {
    let o = plant(&[
        "simulate",
        "--scenario",
        sc.to_str().unwrap(),
        "--controller",
        controller,
        "--precision",
        "f32",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
}

fn hil_qemu(sc: &Path, controller: &str, out: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(plant_bin());
    c.args(["hil", "--link", "qemu", "--mode", "lockstep", "--scenario"])
        .arg(sc)
        .args(["--controller", controller, "--out"])
        .arg(out)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

fn alive(pid: u32) -> bool {
    // A zombie is dead too: the plant reaps QEMU, so only a running process counts.
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .is_ok_and(|s| !s.rsplit(')').next().unwrap_or("").trim_start().starts_with('Z'))
}

/// The QEMU child of a running plant, waiting for it to be there.
fn qemu_child(plant: u32) -> u32 {
    let until = Instant::now() + Duration::from_secs(20);
    loop {
        let kids =
            std::fs::read_to_string(format!("/proc/{plant}/task/{plant}/children")).unwrap_or_default();
        if let Some(p) = kids.split_whitespace().next() {
            return p.parse().unwrap();
        }
        assert!(Instant::now() < until, "no QEMU child of the plant");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits until trajectory.csv in `dir` has at least `rows` rows.
fn wait_rows(dir: &Path, rows: usize) {
    let until = Instant::now() + Duration::from_secs(60);
    while std::fs::read_to_string(dir.join("trajectory.csv")).map_or(0, |t| t.lines().count()) <= rows {
        assert!(Instant::now() < until, "the run did not get to {rows} rows");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn kill(pid: u32, sig: &str) {
    let ok = Command::new("kill")
        .args([&format!("-{sig}"), &pid.to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -{sig} {pid}");
}

/// The worst-tick budget of the built-in scenarios on the MCU (the worst-tick issue).
const TICK_BUDGET_INSTRUCTIONS: u64 = 300_000;

#[test]
fn qemu_lockstep_is_byte_identical_to_an_f32_simulate_with_the_targets_tick_cost() {
    let Some(elf) = node_elf("QEMU lockstep against simulate --precision f32") else {
        return;
    };
    let dir = scratch("mcu-lockstep");
    // Past the speed step at 200 s (its re-linearization, prepared from 198.4 s, is the
    // worst tick of paper).
    for (name, duration) in [("paper", 205.0), ("sharp", 60.0)] {
        let sc = scenario(&dir, name, duration);
        for controller in ["mbd", "smpc"] {
            let sim = dir.join(format!("{name}-{controller}-sim"));
            let hil = dir.join(format!("{name}-{controller}-qemu"));
            simulate_f32(&sc, controller, &sim);
            let o = hil_qemu(&sc, controller, &hil, &["--firmware", elf.to_str().unwrap()])
                .output()
                .unwrap();
            assert!(o.status.success(), "{name} {controller}: {}", text(&o));
            assert_eq!(
                std::fs::read(sim.join("trajectory.csv")).unwrap(),
                std::fs::read(hil.join("trajectory.csv")).unwrap(),
                "{name} {controller}: the QEMU run's trajectory.csv differs from simulate --precision f32"
            );
            let s = summary(&hil);
            assert_eq!(s["precision"], "f32");
            let ipc = &s["ipc"];
            assert_eq!(ipc["deadline_misses"], 0);
            assert!(ipc["link"].as_str().unwrap().starts_with("qemu mps2-an386"));
            let tc = &ipc["target_cost"];
            assert_eq!(tc["unit"], "instructions", "{ipc}");
            let (p50, p99, max) = (
                tc["p50"].as_u64().unwrap(),
                tc["p99"].as_u64().unwrap(),
                tc["max"].as_u64().unwrap(),
            );
            assert!(0 < p50 && p50 <= p99 && p99 <= max, "{tc}");
            assert!(
                max <= TICK_BUDGET_INSTRUCTIONS,
                "{name} {controller}: worst tick {max} instructions beyond the budget"
            );
            assert!(tc["max_tick"].as_u64().unwrap() < (duration * 10.0) as u64);
            let frames = &ipc["frames"];
            assert_eq!(frames["dropped"], 0);
            assert_eq!(frames["naks"], 0);
        }
    }
}

/// The coupled MPC (the baseline) built by the node firmware from the run's configuration
/// fits the emulated MCU and runs: lockstep through QEMU byte-identical to `simulate
/// --precision f32`, through the first turn of `sharp`; its ticks are far over the decoupled
/// controllers' budget but each fits a sample time at 168 MHz (16.8 M instructions).
#[test]
fn qemu_lockstep_runs_the_coupled_mpc_byte_identical_to_an_f32_simulate() {
    let Some(elf) = node_elf("QEMU lockstep of the coupled MPC") else {
        return;
    };
    let dir = scratch("mcu-coupled");
    let sc = scenario(&dir, "sharp", 25.0);
    let (sim, hil) = (dir.join("sim"), dir.join("qemu"));
    simulate_f32(&sc, "coupled", &sim);
    let o = hil_qemu(&sc, "coupled", &hil, &["--firmware", elf.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        std::fs::read(sim.join("trajectory.csv")).unwrap(),
        std::fs::read(hil.join("trajectory.csv")).unwrap(),
        "the QEMU run's trajectory.csv differs from simulate --precision f32"
    );
    let tc = &summary(&hil)["ipc"]["target_cost"];
    let max = tc["max"].as_u64().unwrap();
    assert!(tc["p50"].as_u64().unwrap() > TICK_BUDGET_INSTRUCTIONS, "{tc}");
    assert!(
        max < 16_800_000,
        "worst coupled tick {max} instructions: more than Ts at 168 MHz"
    );
}

#[test]
fn qemu_killed_mid_run_is_died_within_3_ticks_with_the_files_written() {
    let Some(elf) = node_elf("QEMU killed mid-run") else {
        return;
    };
    let dir = scratch("mcu-kill");
    let out = dir.join("run");
    let sc = scenario(&dir, "paper", 400.0);
    let child = hil_qemu(&sc, "mbd", &out, &["--firmware", elf.to_str().unwrap()])
        .spawn()
        .unwrap();
    let qemu = qemu_child(child.id());
    wait_rows(&out, 200);
    kill(qemu, "KILL");
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("died"), "{}", text(&o));
    let s = summary(&out);
    let faults = s["ipc"]["faults"].as_array().unwrap();
    assert_eq!(faults.len(), 1, "{faults:?}");
    assert_eq!(faults[0]["kind"], "died");
    let after = faults[0]["detected_after_ticks"].as_u64().unwrap();
    assert!((1..=3).contains(&after), "detected after {after} ticks");
    let ticks = s["ipc"]["ticks"].as_u64().unwrap() as usize;
    let rows = std::fs::read_to_string(out.join("trajectory.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    assert_eq!(rows, ticks, "every tick run has its row");
    assert!(!alive(qemu));
}

#[test]
fn a_stopped_qemu_is_stalled_after_the_deadline_and_killed() {
    let Some(elf) = node_elf("QEMU stopped mid-run") else {
        return;
    };
    let dir = scratch("mcu-sigstop");
    let out = dir.join("run");
    let sc = scenario(&dir, "paper", 400.0);
    let child = hil_qemu(
        &sc,
        "mbd",
        &out,
        &["--firmware", elf.to_str().unwrap(), "--deadline-ms", "300"],
    )
    .spawn()
    .unwrap();
    let qemu = qemu_child(child.id());
    wait_rows(&out, 100);
    kill(qemu, "STOP");
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let s = summary(&out);
    let faults = s["ipc"]["faults"].as_array().unwrap();
    assert_eq!(faults[0]["kind"], "stalled", "{faults:?}");
    assert_eq!(faults[0]["detected_after_ticks"], 1);
    assert!(!alive(qemu), "a stopped QEMU is killed at the end of the run");
}

#[test]
fn a_stopped_or_failed_qemu_run_leaves_no_qemu_behind() {
    let Some(elf) = node_elf("no QEMU left after Ctrl-C or an error") else {
        return;
    };
    let dir = scratch("mcu-orphans");
    // Ctrl-C (SIGINT to the plant; QEMU is in its own process group, as at a terminal).
    let out = dir.join("sigint");
    let sc = scenario(&dir, "paper", 400.0);
    let child = hil_qemu(&sc, "mbd", &out, &["--firmware", elf.to_str().unwrap()])
        .spawn()
        .unwrap();
    let qemu = qemu_child(child.id());
    wait_rows(&out, 100);
    kill(child.id(), "INT");
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", text(&o));
    assert!(out.join("summary.json").is_file());
    assert!(!alive(qemu), "QEMU outlived a stopped run");
    // The plant killed without a word (SIGKILL): the kernel kills QEMU with it.
    let out = dir.join("sigkill");
    let child = hil_qemu(&sc, "mbd", &out, &["--firmware", elf.to_str().unwrap()])
        .spawn()
        .unwrap();
    let qemu = qemu_child(child.id());
    wait_rows(&out, 100);
    kill(child.id(), "KILL");
    let _ = child.wait_with_output().unwrap();
    let until = Instant::now() + Duration::from_secs(5);
    while alive(qemu) {
        assert!(Instant::now() < until, "QEMU outlived a plant killed with -9");
        std::thread::sleep(Duration::from_millis(20));
    }
    // An ELF that is no node (the self-test: it runs and exits, never answering).
    let selftest = elf.with_file_name("firmware");
    let o = hil_qemu(
        &sc,
        "mbd",
        &dir.join("selftest"),
        &["--firmware", selftest.to_str().unwrap()],
    )
    .output()
    .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("before the node's handshake"), "{}", text(&o));
    // A missing ELF: exit 2 naming the build command, nothing started, nothing written.
    let out = dir.join("timeout");
    let child = hil_qemu(&sc, "mbd", &out, &["--firmware", "/dev/null/not-here"])
        .output()
        .unwrap();
    assert_eq!(child.status.code(), Some(2), "{}", text(&child));
    assert!(text(&child).contains("cd controller/firmware && cargo build --release"));
    assert!(!out.join("summary.json").exists());
}

#[test]
fn bad_link_options_are_usage_errors() {
    let dir = scratch("mcu-usage");
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let base = [
        "hil",
        "--scenario",
        "paper",
        "--controller",
        "mbd",
        "--mode",
        "lockstep",
        "--out",
        o,
    ];
    let cases: [(&[&str], &str); 8] = [
        (
            &["--link", "serial:/dev/no-such-tty"],
            "--link serial:/dev/no-such-tty",
        ),
        (&["--link", "serial:/dev/ttyS0,fast"], "baud rate"),
        (&["--link", "serial:"], "no device path"),
        (
            &["--link", "uart"],
            "--link must be iceoryx2, qemu or serial:PATH[,BAUD]",
        ),
        (
            &["--link", "qemu", "--firmware", "/no/such.elf"],
            "cargo build --release",
        ),
        (&["--link", "qemu", "--precision", "f64"], "f32"),
        (&["--link", "qemu", "--spawn-controller"], "no --spawn-controller"),
        (&["--link", "iceoryx2"], "needs --spawn-controller or --service"),
    ];
    for (extra, says) in cases {
        let r = plant(&[&base[..], extra].concat());
        assert_eq!(r.status.code(), Some(2), "{extra:?}: {}", text(&r));
        assert!(text(&r).contains(says), "{extra:?}: {}", text(&r));
    }
    assert!(!out.join("summary.json").exists());
}

#[test]
fn broken_frames_are_dropped_counted_and_asked_again_and_the_run_goes_on() {
    let Some(elf) = node_elf("QEMU with broken frames") else {
        return;
    };
    let dir = scratch("mcu-bit-flips");
    let sc = scenario(&dir, "paper", 30.0);
    let sim = dir.join("sim");
    let hil = dir.join("qemu");
    simulate_f32(&sc, "mbd", &sim);
    let o = hil_qemu(
        &sc,
        "mbd",
        &hil,
        &["--firmware", elf.to_str().unwrap(), "--inject-bit-flips", "20"],
    )
    .output()
    .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let s = summary(&hil);
    let frames = &s["ipc"]["frames"];
    // 300 states and their commands, a flipped bit in every 20th frame each way.
    let dropped = frames["dropped"].as_u64().unwrap();
    let naks = frames["naks"].as_u64().unwrap();
    assert!(dropped >= 10, "commands broken on the way to the plant: {frames}");
    assert!(naks >= 10, "states broken on the way to the node: {frames}");
    assert_eq!(frames["resent"].as_u64().unwrap(), dropped + naks, "{frames}");
    assert_eq!(s["ipc"]["faults"].as_array().unwrap().len(), 0);
    assert_eq!(
        std::fs::read(sim.join("trajectory.csv")).unwrap(),
        std::fs::read(hil.join("trajectory.csv")).unwrap(),
        "a retried frame changes nothing of the run"
    );
}

/// QEMU started by hand, its UART on a pseudo-terminal: what a board on a USB-serial cable
/// looks like to the plant (`--link serial:PATH,BAUD`, the serialport crate). It serves one
/// run after another; it is killed when dropped.
struct PtyQemu {
    child: std::process::Child,
    /// The pty of its UART.
    pts: String,
    /// Its semihosting output (the node's log lines).
    log: PathBuf,
    /// The pty held open from the start: QEMU's pty backend takes a pty nobody holds for
    /// hung up, stops reading it and looks again only a second later.
    _keep: Option<std::fs::File>,
}

impl PtyQemu {
    fn start(elf: &Path, dir: &Path) -> PtyQemu {
        let log = dir.join("qemu.out");
        let child = Command::new("qemu-system-arm")
            .args([
                "-machine",
                "mps2-an386",
                "-cpu",
                "cortex-m4",
                "-display",
                "none",
                "-monitor",
                "none",
            ])
            .args([
                "-semihosting-config",
                "enable=on,target=native",
                "-icount",
                "shift=0,sleep=off",
            ])
            .arg("-kernel")
            .arg(elf)
            .args(["-serial", "pty"])
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&log).unwrap())
            .stderr(std::fs::File::create(dir.join("qemu.err")).unwrap())
            .spawn()
            .unwrap();
        let mut qemu = PtyQemu {
            child,
            pts: String::new(),
            log,
            _keep: None,
        };
        // "char device redirected to /dev/pts/N (label serial0)"
        let until = Instant::now() + Duration::from_secs(20);
        qemu.pts = loop {
            let t = std::fs::read_to_string(&qemu.log).unwrap_or_default()
                + &std::fs::read_to_string(dir.join("qemu.err")).unwrap_or_default();
            if let Some(p) = t.split_whitespace().find(|w| w.starts_with("/dev/pts/")) {
                break p.to_string();
            }
            assert!(Instant::now() < until, "QEMU names no pty: {t}");
            std::thread::sleep(Duration::from_millis(20));
        };
        qemu._keep = Some(tests::pty::open_raw(&qemu.pts));
        qemu
    }

    /// The node's log line at the end of run `run_id` (hex): the broken frames it received
    /// in that run, waiting for the line to be there.
    fn broken_frames_of_run(&self, run_id: &str) -> u64 {
        let until = Instant::now() + Duration::from_secs(20);
        let key = format!("run {run_id} ended (");
        loop {
            let t = std::fs::read_to_string(&self.log).unwrap_or_default();
            if let Some(rest) = t.split(&key).nth(1) {
                return rest
                    .split_whitespace()
                    .next()
                    .and_then(|n| n.parse().ok())
                    .unwrap_or_else(|| panic!("a count after {key:?}: {rest}"));
            }
            assert!(
                Instant::now() < until,
                "the node logged no end of run {run_id}: {t}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for PtyQemu {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn hil_serial(path: &str, sc: &Path, out: &Path, extra: &[&str]) -> Output {
    Command::new(plant_bin())
        .env("RUST_LOG", "shm_bridge=debug")
        .args([
            "hil",
            "--link",
            &format!("serial:{path},921600"),
            "--mode",
            "lockstep",
        ])
        .args(extra)
        .arg("--scenario")
        .arg(sc)
        .args(["--controller", "mbd", "--out"])
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn the_serial_link_to_a_board_is_byte_identical_too() {
    let Some(elf) = node_elf("--link serial against QEMU's UART on a pty") else {
        return;
    };
    let dir = scratch("mcu-serial");
    let qemu = PtyQemu::start(&elf, &dir);
    let pts = qemu.pts.clone();
    let sc = scenario(&dir, "paper", 30.0);
    let sim = dir.join("sim");
    let hil = dir.join("serial");
    simulate_f32(&sc, "mbd", &sim);
    let o = hil_serial(&pts, &sc, &hil, &[]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        std::fs::read(sim.join("trajectory.csv")).unwrap(),
        std::fs::read(hil.join("trajectory.csv")).unwrap()
    );
    let s = summary(&hil);
    assert_eq!(s["ipc"]["link"], format!("serial {pts} at 921600 baud"));
    assert_eq!(s["ipc"]["target_cost"]["unit"], "instructions");
}

/// A 40 s path of one turn for the suite cases below (MBD; the rest of a scenario file).
const SHORT_PATH: &str = "duration = 40.0\nwaypoints = [[0.0, 0.0], [15.0, 0.0], [40.0, 25.0]]\nspeed = [[0.0, 0.8]]\ncontrollers = [\"mbd\"]\n[initial]\nu = 0.5\n";
/// The node killed 10 s in.
const KILL_AT_10_S: &str = "[[fault]]\nkind = \"kill\"\ntarget = \"node\"\nat = 10.0\n";

/// `plant test --link serial:PATH`: a suite on a board (QEMU's UART on a pty here), its cases
/// one at a time, byte-identical to the same suite in-process in f32; a kill case skipped,
/// saying so (a board is not the plant's to kill); a path that is no serial device, exit 2 before any case.
#[test]
fn plant_test_runs_a_suite_on_a_board_over_its_serial_line() {
    let Some(elf) = node_elf("plant test --link serial against QEMU's UART on a pty") else {
        return;
    };
    let dir = scratch("mcu-serial-suite");
    let qemu = PtyQemu::start(&elf, &dir);
    let suite = dir.join("suite");
    std::fs::create_dir_all(&suite).unwrap();
    let path = SHORT_PATH;
    std::fs::write(
        suite.join("bias.toml"),
        format!("name = \"bias\"\n{path}[[fault]]\nkind = \"bias\"\ntarget = \"psi\"\nvalue = 0.05\nfrom = 10.0\n[[fault]]\nkind = \"duplicate\"\ntarget = \"state\"\nevery = 4\nfrom = 5.0\nto = 20.0\n[[expect]]\nmetric = \"waypoints_reached\"\nmin = 1\n"),
    )
    .unwrap();
    std::fs::write(
        suite.join("kill.toml"),
        format!("name = \"kill\"\n{path}{KILL_AT_10_S}"),
    )
    .unwrap();
    let test = |link: &str, out: &str| {
        Command::new(plant_bin())
            .arg("test")
            .arg(&suite)
            .args(["--precision", "f32", "--link", link, "--out"])
            .arg(dir.join(out))
            .output()
            .unwrap()
    };
    let inprocess = test("inprocess", "inprocess");
    assert!(inprocess.status.success(), "{}", text(&inprocess));
    let board = test(&format!("serial:{}", qemu.pts), "board");
    assert!(board.status.success(), "{}", text(&board));
    let out = String::from_utf8_lossy(&board.stdout);
    assert!(out.contains("skip") && out.contains("kills the node"), "{out}");
    assert_eq!(
        std::fs::read(dir.join("inprocess/bias/mbd/trajectory.csv")).unwrap(),
        std::fs::read(dir.join("board/bias/mbd/trajectory.csv")).unwrap(),
        "the board's run is the in-process one"
    );
    let s = summary(&dir.join("board/bias/mbd"));
    assert_eq!(s["ipc"]["link"], format!("serial {} at 115200 baud", qemu.pts));
    // Every repeated state answered by the board and dropped by the plant (15 s, every 4th).
    assert_eq!(s["ipc"]["stale_commands"], 38, "{}", s["ipc"]);
    let o = test("serial:/dev/null", "null");
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(!dir.join("null/report.md").exists());
}

/// A node `kill` under QEMU: the plant kills QEMU (SIGKILL: nothing of the board's RAM kept)
/// and starts a fresh one on the same firmware, finds the node dead on the kill's tick (the
/// safe command) and the new one answers the next, as over iceoryx2: the same fault, the same
/// node processes (two), the same trajectory byte for byte (was: the case skipped).
#[test]
fn a_node_killed_under_qemu_is_a_fresh_qemu_and_the_run_is_the_iceoryx2_one() {
    let Some(elf) = node_elf("a node kill under QEMU") else {
        return;
    };
    let dir = scratch("mcu-qemu-kill");
    let suite = dir.join("suite");
    std::fs::create_dir_all(&suite).unwrap();
    std::fs::write(
        suite.join("kill.toml"),
        format!("name = \"kill\"\n{SHORT_PATH}{KILL_AT_10_S}[[expect]]\nmetric = \"waypoints_reached\"\nmin = 1\n"),
    )
    .unwrap();
    let test = |link: &str| {
        let o = Command::new(plant_bin())
            .arg("test")
            .arg(&suite)
            .args(["--precision", "f32", "--link", link, "--firmware"])
            .arg(&elf)
            .arg("--out")
            .arg(dir.join(link))
            .output()
            .unwrap();
        assert!(o.status.success(), "--link {link}: {}", text(&o));
        dir.join(link).join("kill/mbd")
    };
    let (shm, qemu) = (test("iceoryx2"), test("qemu"));
    for run in [&shm, &qemu] {
        let s = summary(run);
        let f = &s["ipc"]["faults"];
        assert_eq!(f.as_array().map(Vec::len), Some(1), "{}", s["ipc"]);
        assert_eq!(
            (
                f[0]["kind"].as_str(),
                f[0]["tick"].as_u64(),
                f[0]["resumed_tick"].as_u64()
            ),
            (Some("died"), Some(100), Some(101)),
            "{}",
            s["ipc"]
        );
        let pids = s["ipc"]["node_pids"].as_array().unwrap();
        assert!(
            pids.len() == 2 && pids[0] != pids[1],
            "two node processes: {}",
            s["ipc"]
        );
    }
    assert!(summary(&qemu)["ipc"]["link"]
        .as_str()
        .unwrap()
        .starts_with("qemu"));
    assert_eq!(
        std::fs::read(shm.join("trajectory.csv")).unwrap(),
        std::fs::read(qemu.join("trajectory.csv")).unwrap(),
        "the kill under QEMU is the kill over iceoryx2"
    );
}

/// A noisy line both ways (was: a flip on the node's command and then one on the plant's
/// retry made the node answer every retry with the NAK it kept as its last frame, and a
/// frame whose closing zero was flipped left both ends waiting in silence: `stalled`, exit
/// 1, in 4 of 16 runs at 1 %). A seeded proxy between the plant and QEMU's UART flips one
/// bit (any bit, closing zeros too) in 1 % or 2 % of the frames of each way, retries
/// included: every run is byte-identical to `simulate --precision f32`, without a fault;
/// the node counts (and NAKs) every broken frame the proxy made for it, and the plant
/// drops every one made for it and sends again for each.
#[test]
fn a_noisy_line_both_ways_costs_round_trips_and_every_run_is_byte_identical() {
    let Some(elf) = node_elf("--link serial through a bit-flipping proxy") else {
        return;
    };
    let dir = scratch("mcu-noisy");
    let qemu = PtyQemu::start(&elf, &dir);
    let sc = scenario(&dir, "paper", 20.0);
    let sim = dir.join("sim");
    simulate_f32(&sc, "mbd", &sim);
    let expected = std::fs::read(sim.join("trajectory.csv")).unwrap();
    let mut flipped = [0u64; 2];
    for (seed, p) in [
        (1u64, 0.01),
        (2, 0.01),
        (3, 0.01),
        (4, 0.02),
        (5, 0.02),
        (6, 0.02),
    ] {
        let proxy = tests::pty::Proxy::start(&qemu.pts, seed, p, p);
        let out = dir.join(format!("seed-{seed}"));
        // The lockstep deadline is a verdict on time: QEMU's pty backend goes deaf for up
        // to a second at a time on a loaded machine (its reconnect poll; the plant's
        // resends carry the run through it), which is no fault of the protocol tested here.
        let o = hil_serial(&proxy.path, &sc, &out, &["--deadline-ms", "30000"]);
        assert!(
            o.status.success(),
            "seed {seed}, {p}: {} {:?}",
            text(&o),
            proxy.ways()
        );
        let s = summary(&out);
        let run_id = s["ipc"]["run_id"].as_str().unwrap().to_string();
        let at_node = qemu.broken_frames_of_run(&run_id);
        // The node's NAKs went out before its log line; the proxy may not have read them yet.
        let until = Instant::now() + Duration::from_secs(10);
        while proxy.ways()[1].naks_sent < at_node && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(20));
        }
        let [to_node, to_plant] = proxy.stop();
        let why = format!("seed {seed}, {p}: {to_node:?} {to_plant:?} {}", s["ipc"]);
        assert_eq!(s["ipc"]["faults"].as_array().unwrap().len(), 0, "{why}");
        assert_eq!(
            std::fs::read(out.join("trajectory.csv")).unwrap(),
            expected,
            "{why}"
        );
        assert_eq!(
            at_node, to_node.broken,
            "every broken frame reached the node: {why}"
        );
        assert_eq!(to_plant.naks_sent, to_node.broken, "the node NAKed each: {why}");
        let frames = &s["ipc"]["frames"];
        let n = |k: &str| frames[k].as_u64().unwrap();
        // What came after the plant's last read (a late copy of the last command, a NAK
        // of a resend the last command overtook) it did not see.
        assert!(n("dropped") <= to_plant.broken, "{why}");
        assert!(n("naks") <= to_plant.naks_received, "{why}");
        assert!(
            n("dropped") + n("naks") + 2 >= to_plant.broken + to_plant.naks_received,
            "the plant saw all but the last: {why}"
        );
        assert!(
            n("resent") <= n("dropped") + n("naks") + n("timeouts"),
            "a resend for a reason: {why}"
        );
        assert!(
            n("resent") >= n("timeouts") + u64::from(n("dropped") + n("naks") > 0),
            "{why}"
        );
        flipped[0] += to_node.flipped;
        flipped[1] += to_plant.flipped;
        eprintln!("{why}");
    }
    assert!(
        flipped[0] >= 10 && flipped[1] >= 10,
        "the line was noisy: {flipped:?}"
    );
}

#[test]
fn paced_runs_with_the_plants_clock_or_the_mcus() {
    let Some(elf) = node_elf("QEMU paced") else {
        return;
    };
    let dir = scratch("mcu-paced");
    let sc = scenario(&dir, "paper", 8.0);
    for (extra, name) in [(&[][..], "plant-clock"), (&["--mcu-clock"][..], "mcu-clock")] {
        let out = dir.join(name);
        let mut c = Command::new(plant_bin());
        c.args([
            "hil",
            "--link",
            "qemu",
            "--mode",
            "paced",
            "--rate-scale",
            "2",
            "--scenario",
        ])
        .arg(&sc)
        .args([
            "--controller",
            "mbd",
            "--firmware",
            elf.to_str().unwrap(),
            "--out",
        ])
        .arg(&out)
        .args(extra);
        let o = c.output().unwrap();
        assert!(o.status.success(), "{name}: {}", text(&o));
        let s = summary(&out);
        let ipc = &s["ipc"];
        assert_eq!(ipc["mode"], "paced");
        assert_eq!(ipc["ticks"], 80);
        assert_eq!(ipc["faults"].as_array().unwrap().len(), 0, "{name}: {ipc}");
        // Deadline misses are what paced runs measure (a loaded machine; under --mcu-clock
        // the emulated clock's drift, which the node's resynchronization keeps within a
        // quarter period: 13 of 80 missed before it, 0 after).
        let misses = ipc["deadline_misses"].as_u64().unwrap();
        assert!(misses < 16, "{name}: {misses} of 80 ticks missed");
        assert_eq!(ipc["target_cost"]["unit"], "instructions", "{name}");
    }
}
