//! The plant and the controller as two real processes over real iceoryx2 shared memory:
//! lockstep identity with the in-process run, a killed controller (detected, safe command,
//! resumed by a restarted node), a stalled one, a killed run followed by a clean start, and
//! a paced run. Every test uses its own service name.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tests::hil::{node_bin, rows, run, service, short_scenario, simulate, start_node, summary, text};
use tests::{plant_bin, scratch};

#[test]
fn lockstep_is_byte_identical_to_simulate() {
    let dir = scratch("hil-lockstep");
    for scenario in ["paper", "sharp-dist1"] {
        for ctl in ["smpc", "mbd"] {
            let sim = dir.join(format!("{scenario}-{ctl}-sim"));
            let hil = dir.join(format!("{scenario}-{ctl}-hil"));
            simulate(scenario, ctl, &sim);
            let o = run(&[
                "hil",
                "--scenario",
                scenario,
                "--controller",
                ctl,
                "--mode",
                "lockstep",
                "--spawn-controller",
                "--out",
                hil.to_str().unwrap(),
            ]);
            assert!(o.status.success(), "{scenario} {ctl}: {}", text(&o));
            let a = std::fs::read(sim.join("trajectory.csv")).unwrap();
            let b = std::fs::read(hil.join("trajectory.csv")).unwrap();
            assert!(
                a == b,
                "{scenario} {ctl}: hil trajectory.csv differs from simulate"
            );
            let s = summary(&hil);
            assert_eq!(s["ipc"]["mode"], "lockstep");
            assert_eq!(s["ipc"]["deadline_misses"], 0);
            assert_eq!(s["ipc"]["ticks"], 4000);
            assert!(s["ipc"]["round_trip_ns"]["p50"].as_u64().unwrap() > 0);
            assert_eq!(s["ipc"]["faults"].as_array().unwrap().len(), 0);
        }
    }
}

/// The controller node aborts (no cleanup, like kill -9) after answering 300 states: the
/// plant detects it within 3 ticks, applies the safe command, writes what it has and
/// exits 1; the trajectory up to the fault equals the in-process run's.
#[test]
fn a_dead_controller_is_detected_and_the_trajectory_kept() {
    let dir = scratch("hil-dead");
    let svc = service("dead");
    let sim = dir.join("sim");
    simulate("paper", "mbd", &sim);
    let mut node = start_node(&svc, &["--fault-after", "300", "--fault", "abort"]);
    let hil = dir.join("hil");
    let o = run(&[
        "hil",
        "--scenario",
        "paper",
        "--controller",
        "mbd",
        "--mode",
        "lockstep",
        "--service",
        &svc,
        "--out",
        hil.to_str().unwrap(),
        "--safe-command",
        "0.5,0",
    ]);
    let _ = node.wait();
    assert_eq!(
        o.status.code(),
        Some(1),
        "a fault stops the run with exit 1: {}",
        text(&o)
    );
    let s = summary(&hil);
    let f = &s["ipc"]["faults"][0];
    assert_eq!(f["kind"], "died", "{}", s["ipc"]);
    assert_eq!(f["last_answered_tick"], 299);
    let detected = f["detected_after_ticks"].as_u64().unwrap();
    assert!((1..=3).contains(&detected), "detected after {detected} ticks");
    let fault_tick = f["tick"].as_u64().unwrap() as usize;
    assert!((300..=302).contains(&fault_tick));
    // On disk: every row up to the fault, identical to the in-process run's rows.
    let a = std::fs::read_to_string(sim.join("trajectory.csv")).unwrap();
    let b = std::fs::read_to_string(hil.join("trajectory.csv")).unwrap();
    let (a, b): (Vec<&str>, Vec<&str>) = (a.lines().collect(), b.lines().collect());
    assert_eq!(b.len(), fault_tick + 2, "header plus rows 0..=fault tick");
    assert_eq!(a[..301], b[..301], "rows before the fault are intact");
    let r = rows(&hil);
    assert_eq!(
        (r[fault_tick][7], r[fault_tick][8]),
        (0.5, 0.0),
        "the safe command at the fault tick"
    );
}

/// A node that stops answering but stays alive is a stall, told apart from a death: in
/// lockstep, once `--deadline-ms` passes without its command (the plant never holds an old
/// command there, which would change the trajectory).
#[test]
fn a_stalled_controller_is_detected_as_stalled() {
    let dir = scratch("hil-stall");
    let svc = service("stall");
    let mut node = start_node(&svc, &["--fault-after", "50", "--fault", "stall"]);
    let hil = dir.join("hil");
    let o = run(&[
        "hil",
        "--scenario",
        "paper",
        "--controller",
        "smpc",
        "--mode",
        "lockstep",
        "--service",
        &svc,
        "--deadline-ms",
        "20",
        "--out",
        hil.to_str().unwrap(),
    ]);
    let _ = node.kill();
    let _ = node.wait();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let f = &summary(&hil)["ipc"]["faults"][0];
    assert_eq!(f["kind"], "stalled");
    assert_eq!(f["tick"], 50, "the first tick without its command");
    assert_eq!(f["detected_after_ticks"], 1);
    assert_eq!(f["last_answered_tick"], 49);
}

/// kill -9 of the controller mid-run (paced): detected as dead within 3 ticks, the safe
/// command from then on, and a controller node started again resumes the run.
#[test]
fn a_killed_controller_is_replaced_by_a_restarted_one() {
    let dir = scratch("hil-restart");
    let svc = service("restart");
    // 80 s at 20x: 4 s of wall time, the kill at about tick 150.
    let sc = short_scenario(&dir, 80.0);
    let out = dir.join("hil");
    node_bin();
    let mut node = start_node(&svc, &[]);
    let plant = Command::new(plant_bin())
        .args([
            "hil",
            "--scenario",
            sc.to_str().unwrap(),
            "--controller",
            "mbd",
            "--mode",
            "paced",
        ])
        .args([
            "--rate-scale",
            "20",
            "--service",
            &svc,
            "--on-fault",
            "wait",
            "--reconnect-timeout",
            "20",
        ])
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Killed once the run is under way (its streamed rows say so), not after a fixed time: on
    // a loaded machine the node and the plant may take longer than that to meet.
    wait_for_rows(&out, 150);
    node.kill().unwrap(); // SIGKILL
    node.wait().unwrap();
    std::thread::sleep(Duration::from_millis(800));
    let mut node2 = start_node(&svc, &[]);
    let o = plant.wait_with_output().unwrap();
    let _ = node2.wait();
    assert!(o.status.success(), "the resumed run finishes: {}", text(&o));
    let s = summary(&out);
    let f = &s["ipc"]["faults"][0];
    assert_eq!(f["kind"], "died", "{}", s["ipc"]);
    assert!(f["detected_after_ticks"].as_u64().unwrap() <= 3);
    let fault_tick = f["tick"].as_u64().unwrap() as usize;
    let resumed = f["resumed_tick"]
        .as_u64()
        .expect("a restarted node resumed the run") as usize;
    assert!(
        resumed > fault_tick + 5,
        "fault at {fault_tick}, resumed at {resumed}"
    );
    let r = rows(&out);
    assert_eq!(r.len(), 800, "the whole run is on disk");
    // While no controller answers, the safe command (0, 0), approached at the rate limits
    // (|dtau_x| <= 5 N, |dtau_z| <= 0.5 N per tick: a node killed in a turn leaves tau_z
    // up to 1 N, two ticks from 0).
    let mut prev = r[fault_tick.saturating_sub(1)][8];
    for (k, row) in r.iter().enumerate().take(resumed).skip(fault_tick) {
        let tau_z = row[8];
        assert_eq!(row[7], 0.0, "tick {k}: tau_x safe while no controller answers");
        assert!(
            tau_z.abs() <= (prev.abs() - 0.5).max(0.0) + 1e-12,
            "tick {k}: tau_z {tau_z} after {prev} moves toward 0 at the rate limit"
        );
        prev = tau_z;
    }
    assert!(resumed >= fault_tick + 2, "two ticks reach the safe command");
    assert_eq!(
        (r[resumed - 1][7], r[resumed - 1][8]),
        (0.0, 0.0),
        "the safe command itself by the time the controller is back"
    );
    assert!(
        r[resumed + 5..].iter().all(|row| row[7] != 0.0),
        "the restarted controller drives tau_x again"
    );
    assert!(s["waypoints_reached"].as_u64().unwrap() >= 1);
}

/// Waits until the run in `out` has streamed at least `n` rows to trajectory.csv (the
/// writer's buffer makes them appear in steps of a few dozen), at most 60 s.
fn wait_for_rows(out: &std::path::Path, n: usize) {
    let t0 = Instant::now();
    loop {
        let lines = std::fs::read(out.join("trajectory.csv"))
            .map(|b| b.iter().filter(|&&c| c == b'\n').count())
            .unwrap_or(0);
        if lines > n {
            return;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the run streamed {lines} lines in 60 s"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A run whose processes are killed leaves stale shared memory; the next run on the same
/// service name starts and finishes anyway, and a controller node whose plant died exits 0.
#[test]
fn a_killed_run_does_not_stop_the_next_one() {
    let dir = scratch("hil-stale");
    let svc = service("stale");
    let sc = short_scenario(&dir, 60.0);
    node_bin();
    let mut node = start_node(&svc, &["--idle-check", "0.2"]);
    let mut plant = Command::new(plant_bin())
        .args([
            "hil",
            "--scenario",
            sc.to_str().unwrap(),
            "--controller",
            "mbd",
            "--mode",
            "paced",
        ])
        .args(["--rate-scale", "10", "--service", &svc, "--out"])
        .arg(dir.join("first"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1000));
    plant.kill().unwrap(); // SIGKILL: the plant's shared memory stays behind
    plant.wait().unwrap();
    // The node notices the dead plant and exits cleanly.
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = node.try_wait().unwrap() {
            break s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "controller-node did not exit after the plant died"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(
        status.success(),
        "controller-node exits 0 when the plant dies: {status:?}"
    );
    // Same service name again: starts and finishes.
    let mut node = start_node(&svc, &[]);
    let second = dir.join("second");
    let o = run(&[
        "hil",
        "--scenario",
        sc.to_str().unwrap(),
        "--controller",
        "mbd",
        "--mode",
        "lockstep",
        "--service",
        &svc,
        "--out",
        second.to_str().unwrap(),
    ]);
    let _ = node.wait();
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(rows(&second).len(), 600);
}

#[test]
fn a_paced_run_reports_its_deadline_misses_and_jitter() {
    let dir = scratch("hil-paced");
    let out = dir.join("paced");
    let o = run(&[
        "hil",
        "--scenario",
        "paper",
        "--controller",
        "mbd",
        "--mode",
        "paced",
        "--rate-scale",
        "100",
        "--spawn-controller",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let s = summary(&out);
    let ipc = &s["ipc"];
    eprintln!("paced x100: {ipc}");
    assert_eq!(ipc["mode"], "paced");
    assert_eq!(ipc["ticks"], 4000);
    assert!(ipc["deadline_misses"].is_u64());
    assert!(ipc["tick_jitter_ns"]["p99"].is_u64());
    // The pacer never runs ahead of its 1 kHz; how far behind a loaded machine leaves it is
    // a measurement (benches), but a run that fell behind must say so in its misses.
    let tps = ipc["ticks_per_second"].as_f64().unwrap();
    assert!(tps < 1010.0, "paced at 1 kHz, never faster: {tps}");
    assert!(
        tps > 900.0 || ipc["deadline_misses"].as_u64().unwrap() > 0,
        "a run at {tps} ticks/s of 1000 counts its deadline misses: {ipc}"
    );
}

/// SIGSTOP freezes the node: alive but silent, so `stalled`, after 3 ticks and at least
/// 200 ms of silence (about 20 ticks of this 10 ms period).
#[test]
fn a_sigstopped_controller_is_stalled() {
    let dir = scratch("hil-sigstop");
    let svc = service("sigstop");
    let sc = short_scenario(&dir, 60.0);
    let out = dir.join("hil");
    let mut node = Command::new(node_bin())
        .args(["--service", &svc])
        .env("RUST_LOG", "info")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let plant = Command::new(plant_bin())
        .args([
            "hil",
            "--scenario",
            sc.to_str().unwrap(),
            "--controller",
            "smpc",
            "--mode",
            "paced",
        ])
        .args(["--rate-scale", "10", "--service", &svc, "--out"])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Stop the node only once it serves the run (its log says so).
    let mut log = std::io::BufReader::new(node.stderr.take().unwrap());
    let mut line = String::new();
    loop {
        line.clear();
        let n = std::io::BufRead::read_line(&mut log, &mut line).unwrap();
        assert!(n > 0, "controller-node ended before serving");
        if line.contains("serving run") {
            break;
        }
    }
    std::thread::spawn(move || std::io::copy(&mut log, &mut std::io::sink()));
    std::thread::sleep(Duration::from_millis(800));
    let pid = node.id().to_string();
    assert!(Command::new("kill")
        .args(["-STOP", &pid])
        .status()
        .unwrap()
        .success());
    let o = plant.wait_with_output().unwrap();
    let _ = Command::new("kill").args(["-CONT", &pid]).status();
    let _ = node.kill();
    let _ = node.wait();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let f = &summary(&out)["ipc"]["faults"][0];
    assert_eq!(f["kind"], "stalled", "{f}");
    // Stalled once 3 ticks and 200 ms passed without a message: 20 ticks of 10 ms on time;
    // a loaded machine runs the plant's ticks late (fewer of them in 200 ms) or catches up
    // (more), but never 3 ticks alone, and never long after.
    let after = f["detected_after_ticks"].as_u64().unwrap();
    assert!((5..=40).contains(&after), "{f}");
}

/// A node that answers every state 15 ms late on a 10 ms tick: deadline misses counted and
/// the last command held, the late answers counted as stale, and no fault (slow, not dead);
/// but a run in which no command was ever in time did not control the vessel: exit 1.
#[test]
fn a_slow_controller_is_counted_not_faulted() {
    let dir = scratch("hil-slow");
    let svc = service("slow");
    let sc = short_scenario(&dir, 20.0);
    let out = dir.join("hil");
    let mut node = start_node(&svc, &["--delay-ms", "15"]);
    let o = run(&[
        "hil",
        "--scenario",
        sc.to_str().unwrap(),
        "--controller",
        "mbd",
        "--mode",
        "paced",
        "--rate-scale",
        "10",
        "--service",
        &svc,
        "--out",
        out.to_str().unwrap(),
    ]);
    let _ = node.wait();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        text(&o).contains("no command of the node arrived in time"),
        "{}",
        text(&o)
    );
    let s = summary(&out);
    let ipc = &s["ipc"];
    assert_eq!(ipc["faults"].as_array().unwrap().len(), 0, "{ipc}");
    assert_eq!(ipc["deadline_misses"], 200, "{ipc}");
    assert!(ipc["stale_commands"].as_u64().unwrap() > 50, "{ipc}");
    assert!(s["failure"].is_string());
}

/// Repeated and out-of-order commands (the node's fault injection) are dropped by their
/// sequence numbers and counted: the lockstep trajectory stays byte-identical.
#[test]
fn repeated_and_out_of_order_commands_are_dropped_and_counted() {
    let dir = scratch("hil-seq");
    let sim = dir.join("sim");
    simulate("paper", "mbd", &sim);
    for (fault, key) in [("duplicate", "duplicate_commands"), ("stale", "stale_commands")] {
        let svc = service(fault);
        let mut node = start_node(&svc, &["--fault-after", "100", "--fault", fault]);
        let out = dir.join(fault);
        let o = run(&[
            "hil",
            "--scenario",
            "paper",
            "--controller",
            "mbd",
            "--mode",
            "lockstep",
            "--service",
            &svc,
            "--out",
            out.to_str().unwrap(),
        ]);
        let _ = node.wait();
        assert!(o.status.success(), "{fault}: {}", text(&o));
        let ipc = &summary(&out)["ipc"];
        // 3,900 answers after the 100th carry the fault; a copy that arrives after the plant
        // moved on is counted as stale rather than duplicate.
        let dropped = ipc[key].as_u64().unwrap()
            + ipc["stale_commands"].as_u64().unwrap() * (fault == "duplicate") as u64;
        assert!(
            dropped >= 3890 && ipc[key].as_u64().unwrap() > 0,
            "{fault}: {ipc}"
        );
        assert_eq!(ipc["faults"].as_array().unwrap().len(), 0);
        assert!(
            std::fs::read(out.join("trajectory.csv")).unwrap()
                == std::fs::read(sim.join("trajectory.csv")).unwrap(),
            "{fault}: the trajectory must not change"
        );
    }
}

/// A shortened soak (the full one is 10^6 ticks, docs/hil.md; `SOAK_TICKS=1000000` runs it
/// here): lockstep, no deadline misses, resident memory of both processes flat between
/// warm-up (tick 1000) and the end. 35,000 ticks: a leak of 8 bytes a tick (a row kept)
/// would grow the plant by 266 KiB, beyond the 256 KiB allowed.
#[test]
fn soak_lockstep_memory_stays_flat() {
    let dir = scratch("hil-soak");
    let ticks: u64 = std::env::var("SOAK_TICKS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(35_000);
    let sc = short_scenario(&dir, ticks as f64 / 10.0);
    let out = dir.join("soak");
    let o = run(&[
        "hil",
        "--scenario",
        sc.to_str().unwrap(),
        "--controller",
        "mbd",
        "--mode",
        "lockstep",
        "--spawn-controller",
        "--no-trajectory",
        "--deadline-ms",
        "1000",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let ipc = &summary(&out)["ipc"];
    eprintln!("soak: {ipc}");
    assert_eq!(ipc["ticks"].as_u64().unwrap(), ticks);
    assert_eq!(ipc["deadline_misses"], 0, "{ipc}");
    assert!(!out.join("trajectory.csv").exists());
    let m = &ipc["memory"];
    let kib = |k: &str| m[k].as_u64().unwrap_or_else(|| panic!("{k} not sampled: {m}"));
    assert!(
        kib("node_rss_kib_end") <= kib("node_rss_kib_start") + 64,
        "node memory grew: {m}"
    );
    assert!(
        kib("plant_rss_kib_end") <= kib("plant_rss_kib_start") + 256,
        "plant memory grew: {m}"
    );
}

/// kill -9 of the plant, then a new plant at once on the same service (issue 21, item 3):
/// the orphaned node, whose idle check is far off, sees the new run's configuration and
/// leaves, so a node started for the new run serves it. Was: the orphan stayed, every new
/// node was refused ("in use by pid <the orphan>") and the new plant gave up after its
/// connect timeout.
#[test]
fn a_new_plant_after_a_killed_one_is_served_by_a_new_node_and_the_orphan_leaves() {
    use std::io::{BufRead, BufReader};
    let dir = scratch("hil-replant");
    let svc = service("replant");
    let sc = short_scenario(&dir, 60.0);
    let mut orphan = Command::new(node_bin())
        .args(["--service", &svc, "--idle-check", "120"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = Command::new(plant_bin())
        .args(["hil", "--scenario", sc.to_str().unwrap(), "--controller", "mbd"])
        .args(["--mode", "paced", "--rate-scale", "2", "--service", &svc, "--out"])
        .arg(dir.join("first"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // The orphan-to-be serves the first run before its plant is killed.
    let mut log = BufReader::new(orphan.stderr.take().unwrap());
    let mut line = String::new();
    while !line.contains("serving run") {
        line.clear();
        assert!(
            log.read_line(&mut line).unwrap() > 0,
            "the node ended before serving"
        );
    }
    std::thread::sleep(Duration::from_millis(300));
    first.kill().unwrap(); // SIGKILL: no end of run for the node
    first.wait().unwrap();
    let second = dir.join("second");
    let plant = Command::new(plant_bin())
        .args(["hil", "--scenario", sc.to_str().unwrap(), "--controller", "mbd"])
        .args([
            "--mode",
            "lockstep",
            "--service",
            &svc,
            "--connect-timeout",
            "10",
            "--out",
        ])
        .arg(&second)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let node = Command::new(node_bin())
        .args(["--service", &svc])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let node_pid = node.id();
    let o = plant.wait_with_output().unwrap();
    let n = node.wait_with_output().unwrap();
    let t0 = Instant::now();
    let orphan_status = loop {
        if let Some(s) = orphan.try_wait().unwrap() {
            break Some(s);
        }
        if t0.elapsed() > Duration::from_secs(10) {
            let _ = orphan.kill();
            let _ = orphan.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(
        n.status.success(),
        "the new node serves the new run: {}",
        String::from_utf8_lossy(&n.stderr)
    );
    assert!(
        o.status.success(),
        "the new run starts and finishes: {}",
        text(&o)
    );
    assert_eq!(rows(&second).len(), 600);
    assert_eq!(
        summary(&second)["ipc"]["node_pids"],
        serde_json::json!([node_pid])
    );
    let orphan_status = orphan_status.expect("the orphaned node left");
    assert!(
        orphan_status.success(),
        "the orphan leaves cleanly: {orphan_status:?}"
    );
}

/// A node that dies and is replaced at once (issue 21, item 4) is `died`, not `stalled`:
/// the plant watches the node that joined the run, not any node of the run's name. The
/// node aborts (like kill -9) right after a command, so the replacement is up well before
/// the next tick's miss (was: the replacement's node, of the same name, was taken for the
/// dead one, and the silence made a `stalled`).
#[test]
fn a_node_killed_and_replaced_at_once_is_recorded_as_died() {
    let dir = scratch("hil-replace-at-once");
    let svc = service("replace-at-once");
    // 100 ms ticks: the abort comes right after tick 19's command, its first miss is tick
    // 20's, about 200 ms later.
    let sc = short_scenario(&dir, 5.0);
    let out = dir.join("hil");
    node_bin();
    let mut node = start_node(&svc, &["--fault-after", "20", "--fault", "abort"]);
    let plant = Command::new(plant_bin())
        .args(["hil", "--scenario", sc.to_str().unwrap(), "--controller", "mbd"])
        .args(["--mode", "paced", "--rate-scale", "1", "--service", &svc])
        .args(["--on-fault", "wait", "--reconnect-timeout", "20", "--out"])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let first_pid = node.id();
    node.wait().unwrap();
    let mut node2 = start_node(&svc, &[]);
    let o = plant.wait_with_output().unwrap();
    let status2 = node2.wait().unwrap();
    assert!(o.status.success(), "the resumed run finishes: {}", text(&o));
    assert!(status2.success(), "the replacement served the run: {status2:?}");
    let s = summary(&out);
    let f = &s["ipc"]["faults"][0];
    assert_eq!(f["kind"], "died", "{}", s["ipc"]);
    assert_eq!(f["last_answered_tick"], 19, "{f}");
    assert!(f["resumed_tick"].is_u64(), "the replacement resumed the run: {f}");
    assert_eq!(
        s["ipc"]["node_pids"],
        serde_json::json!([first_pid, node2.id()]),
        "{}",
        s["ipc"]
    );
}
