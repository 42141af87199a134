//! The hard loop under a hostile user: two plants or two nodes on one service, Ctrl-C and
//! SIGTERM in the middle of a run, SIGSTOP/SIGCONT of either process, absurd option values,
//! a tiny Ts, a controller that commands beyond its limits. Each case was reproduced as a
//! defect before the fix (silent corruption, lost rows, exit 1 or 101).

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;
use tests::hil::{
    builtin_toml, hil, node_bin, rows, run, service, short_scenario, signal, simulate, start_node, summary,
    text,
};
use tests::scratch;

fn same_file(a: &Path, b: &Path) -> bool {
    std::fs::read(a).unwrap() == std::fs::read(b).unwrap()
}

#[test]
fn a_second_plant_on_a_busy_service_is_refused_and_the_first_run_is_untouched() {
    let dir = scratch("hard-two-plants");
    let svc = service("two-plants");
    simulate("paper", "mbd", &dir.join("sim"));
    let first = hil(&["--scenario", "paper", "--controller", "mbd", "--mode", "lockstep"])
        .args(["--service", &svc, "--out"])
        .arg(dir.join("first"))
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(500));
    // Was: accepted; the first run followed the second's commands from tick 2350 on.
    let second = hil(&["--scenario", "sharp", "--controller", "mbd", "--mode", "lockstep"])
        .args(["--service", &svc, "--out"])
        .arg(dir.join("second"))
        .output()
        .unwrap();
    assert_eq!(second.status.code(), Some(2), "{}", text(&second));
    let pid = first.id().to_string();
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(
        err.contains(&format!("service {svc} is in use by pid {pid}")),
        "names the owner: {err}"
    );
    let mut node = start_node(&svc, &[]);
    let o = first.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(node.wait().unwrap().success());
    assert!(same_file(
        &dir.join("sim/trajectory.csv"),
        &dir.join("first/trajectory.csv")
    ));
}

#[test]
fn a_second_node_on_a_busy_service_is_refused_and_the_run_is_untouched() {
    let dir = scratch("hard-two-nodes");
    let svc = service("two-nodes");
    simulate("paper", "mbd", &dir.join("sim"));
    let mut first = start_node(&svc, &[]);
    std::thread::sleep(Duration::from_millis(300));
    // Was: both answered; 1,186 tau_z jumps of 2.0 against a 0.5 limit.
    let second = Command::new(node_bin())
        .args(["--service", &svc])
        .output()
        .unwrap();
    assert_eq!(second.status.code(), Some(2), "{}", text(&second));
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(
        err.contains(&format!("in use by pid {}", first.id())),
        "names the node that serves the run: {err}"
    );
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
        dir.join("run").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(first.wait().unwrap().success());
    assert!(same_file(
        &dir.join("sim/trajectory.csv"),
        &dir.join("run/trajectory.csv")
    ));
    let s = summary(&dir.join("run"));
    assert_eq!(s["constraint_violations"], 0);
    assert_eq!(s["ipc"]["duplicate_commands"], 0);
    assert_eq!(s["ipc"]["foreign_commands"], 0);
    assert_eq!(s["ipc"]["node_pids"], serde_json::json!([first.id()]));
}

/// Ctrl-C (SIGINT) and SIGTERM three seconds into a paced run: the run stops at the next tick
/// with every row and the summary (was: an empty out dir), exit 130 / 143, and the spawned
/// node is reaped.
#[test]
fn sigint_and_sigterm_stop_a_paced_run_with_its_rows_and_summary() {
    let dir = scratch("hard-signals");
    for (sig, code) in [("INT", 130), ("TERM", 143)] {
        let out = dir.join(sig);
        let plant = hil(&["--scenario", "paper", "--controller", "mbd", "--mode", "paced"])
            .args(["--rate-scale", "10", "--spawn-controller", "--out"])
            .arg(&out)
            .spawn()
            .unwrap();
        // Signal once the run is under way (at least 100 rows on disk): a fixed sleep from
        // the spawn left 54 ticks on a loaded machine, where the start took 2.5 s.
        let on_disk = |dir: &std::path::Path| {
            std::fs::read(dir.join("trajectory.csv"))
                .map(|b| b.iter().filter(|c| **c == b'\n').count().saturating_sub(1))
                .unwrap_or(0)
        };
        let t0 = std::time::Instant::now();
        while on_disk(&out) < 100 && t0.elapsed() < Duration::from_secs(120) {
            std::thread::sleep(Duration::from_millis(20));
        }
        let seen = on_disk(&out);
        assert!(seen >= 100, "the run started: {seen} rows");
        signal(&plant, sig);
        let o = plant.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(code), "SIG{sig}: {}", text(&o));
        let s = summary(&out);
        assert_eq!(s["stopped"]["signal"], format!("SIG{sig}"), "{s}");
        let tick = s["stopped"]["tick"].as_u64().unwrap() as usize;
        // Stopped where it was, not run to its end (4,000 ticks at 100 Hz: 40 s).
        assert!((seen..3000).contains(&tick), "stopped after {seen} rows: {tick}");
        assert_eq!(rows(&out).len(), tick, "every tick run is on disk");
        assert_eq!(s["ipc"]["ticks"], tick);
        // The node of this run is gone (reaped by the plant).
        let ps = Command::new("pgrep")
            .args([
                "-f",
                &format!(
                    "controller-node --service {}",
                    s["ipc"]["service"].as_str().unwrap()
                ),
            ])
            .output();
        if let Ok(ps) = ps {
            assert!(ps.stdout.is_empty(), "the spawned node was reaped");
        }
    }
}

/// SIGSTOP and SIGCONT (Ctrl-Z, fg) of the plant and of the node during a lockstep run in
/// event mode: interrupted waits are retried (was: `InterruptSignal`, exit 1, no files), and
/// the trajectory is byte-identical to `simulate`.
#[test]
fn sigstop_and_sigcont_leave_a_lockstep_run_byte_identical() {
    let dir = scratch("hard-stop-cont");
    // 15,000 ticks: about 2 s of lockstep on an idle machine, longer than the signals below.
    let sc = short_scenario(&dir, 1500.0);
    let sim = dir.join("sim");
    simulate(sc.to_str().unwrap(), "mbd", &sim);
    for who in ["plant", "node"] {
        let svc = service(&format!("stop-cont-{who}"));
        let out = dir.join(who);
        let node = start_node(&svc, &[]);
        let plant = hil(&["--scenario", sc.to_str().unwrap(), "--controller", "mbd"])
            .args(["--mode", "lockstep", "--service", &svc, "--out"])
            .arg(&out)
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(300));
        let target = if who == "plant" { &plant } else { &node };
        for _ in 0..4 {
            signal(target, "STOP");
            std::thread::sleep(Duration::from_millis(100));
            signal(target, "CONT");
            std::thread::sleep(Duration::from_millis(100));
        }
        let o = plant.wait_with_output().unwrap();
        assert!(o.status.success(), "{who}: {}", text(&o));
        let mut node = node;
        assert!(node.wait().unwrap().success(), "{who}: the node ends cleanly");
        assert_eq!(
            rows(&out).len(),
            15_000,
            "{who}: the run went on while stopped and continued"
        );
        assert!(
            same_file(&sim.join("trajectory.csv"), &out.join("trajectory.csv")),
            "{who}: byte-identical to simulate"
        );
    }
}

/// Every option of both binaries just beyond its range is refused with exit 2 naming it
/// (was: panics, exit 101, from Duration::from_secs_f64), and at its limits it is accepted.
#[test]
fn options_beyond_their_ranges_are_refused_naming_the_option() {
    let long = "x".repeat(300);
    let plant_cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--deadline-ms", "1e300"], "--deadline-ms"),
        (vec!["--deadline-ms", "0"], "--deadline-ms"),
        (vec!["--deadline-ms", "nan"], "--deadline-ms"),
        (vec!["--connect-timeout", "1e300"], "--connect-timeout"),
        (vec!["--connect-timeout", "1e19"], "--connect-timeout"),
        (vec!["--connect-timeout=-1"], "--connect-timeout"),
        (vec!["--reconnect-timeout", "1e300"], "--reconnect-timeout"),
        (vec!["--reconnect-timeout", "inf"], "--reconnect-timeout"),
        (vec!["--safe-command", "1e6,1e6"], "--safe-command"),
        (vec!["--safe-command", "0,1.01"], "--safe-command"),
        (vec!["--rate-scale", "1e300"], "--rate-scale"),
        (vec!["--rate-scale", "0"], "--rate-scale"),
        (vec!["--stall-ticks", "0"], "--stall-ticks"),
    ];
    for (args, name) in &plant_cases {
        let o = hil(&["--scenario", "paper", "--controller", "mbd", "--mode", "paced"])
            .args(["--service", "no-such-run"])
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(name), "{args:?} names {name}: {err}");
    }
    for (svc, why) in [
        ("ä", "ASCII"),
        (long.as_str(), "too long"),
        ("a b", "ASCII"),
        ("", "empty"),
    ] {
        let o = hil(&["--scenario", "paper", "--controller", "mbd", "--mode", "paced"])
            .args(["--service", svc])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "--service {svc:?}: {err}");
        assert!(err.contains("--service") && err.contains(why), "{err}");
        let o = Command::new(node_bin())
            .args(["--service", svc])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "controller-node --service {svc:?}");
    }
    let node_cases: [(&[&str], &str); 7] = [
        (&["--connect-timeout", "nan"], "--connect-timeout"),
        (&["--connect-timeout=-1"], "--connect-timeout"),
        (&["--connect-timeout", "1e300"], "--connect-timeout"),
        (&["--idle-check", "nan"], "--idle-check"),
        (&["--idle-check=-1"], "--idle-check"),
        (&["--idle-check", "0"], "--idle-check"),
        (&["--delay-ms", "1e300"], "--delay-ms"),
    ];
    for (args, name) in node_cases {
        let o = Command::new(node_bin())
            .args(["--service", "no-such-run"])
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(name), "{args:?} names {name}: {err}");
    }
    // At the limits: accepted (the run then fails to find a node within 0 s: exit 1).
    let svc = service("limits");
    let at_limits = [
        "--deadline-ms",
        "3600000",
        "--connect-timeout",
        "0",
        "--reconnect-timeout",
        "3600",
        "--safe-command",
        "5,-1",
        "--rate-scale",
        "1000",
        "--stall-ticks",
        "1000000",
    ];
    let o = hil(&["--scenario", "paper", "--controller", "mbd", "--mode", "paced"])
        .args(["--service", &svc])
        .args(at_limits)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no controller node connected"));
    let o = Command::new(node_bin())
        .args([
            "--service",
            &svc,
            "--connect-timeout",
            "0",
            "--idle-check",
            "3600",
        ])
        .args(["--delay-ms", "60000"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
}

/// Lockstep with a small valid Ts (1e-4 s): no deadline derived from Ts, so no held command
/// and no different trajectory (was: misses from the default deadline of Ts).
#[test]
fn lockstep_at_a_ts_of_1e_4_is_byte_identical_to_simulate() {
    let dir = scratch("hard-tiny-ts");
    let f = dir.join("tiny.toml");
    let toml = builtin_toml("paper")
        .replace("duration = 400.0", "duration = 2.0")
        .replace("ts = 0.1\n", "ts = 0.0001\n");
    assert!(toml.contains("ts = 0.0001"));
    std::fs::write(&f, toml).unwrap();
    simulate(f.to_str().unwrap(), "mbd", &dir.join("sim"));
    let o = run(&[
        "hil",
        "--scenario",
        f.to_str().unwrap(),
        "--controller",
        "mbd",
        "--mode",
        "lockstep",
        "--spawn-controller",
        "--out",
        dir.join("hil").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(summary(&dir.join("hil"))["ipc"]["deadline_misses"], 0);
    assert!(same_file(
        &dir.join("sim/trajectory.csv"),
        &dir.join("hil/trajectory.csv")
    ));
}

/// A node that commands ten times the steering limit: a `bad_command` fault, the safe
/// command applied instead, never the bad one.
#[test]
fn a_command_beyond_the_limits_is_a_fault_and_never_applied() {
    let dir = scratch("hard-bad-command");
    let svc = service("bad-command");
    let mut node = start_node(&svc, &["--fault-after", "200", "--fault", "bad-command"]);
    let out = dir.join("run");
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
        "--safe-command",
        "1,0",
        "--out",
        out.to_str().unwrap(),
    ]);
    let _ = node.kill();
    let _ = node.wait();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let s = summary(&out);
    let f = &s["ipc"]["faults"][0];
    assert_eq!(f["kind"], "bad_command", "{}", s["ipc"]);
    assert_eq!(f["tick"], 200);
    assert!(f["detail"].as_str().unwrap().contains("tau_z"), "{f}");
    let r = rows(&out);
    assert!(
        r.iter().all(|row| row[8].abs() <= 1.0),
        "no bad command was applied"
    );
    // The safe command (1, 0) from the fault on, approached at the rate limits (tau_z may be
    // in a turn: at most 0.5 per tick), and the run stops there (--on-fault stop).
    assert_eq!(r.len(), 201);
    assert_eq!(r[200][7], 1.0, "the safe tau_x at the fault");
    let dz = (r[200][8] - r[199][8]).abs();
    assert!(dz <= 0.5 + 1e-12, "{dz}");
    assert!(r[200][8].abs() <= (r[199][8].abs() - 0.5).max(0.0) + 1e-12);
    assert_eq!(
        s["constraint_violations"], 0,
        "the plant's own moves keep the limits"
    );
}

/// A node whose first command steps the rudder from rest beyond its rate limit (|tau_z| =
/// 1 at once, dtau_z <= 0.5): a `bad_command` at tick 0, counted and never applied, as any
/// later one would be (it used to be clamped to the limit silently).
#[test]
fn a_first_command_beyond_the_rate_limit_from_rest_is_a_bad_command() {
    let dir = scratch("hard-first-rate");
    let svc = service("first-rate");
    let mut node = start_node(&svc, &["--fault-after", "0", "--fault", "rate-jump"]);
    let sc = short_scenario(&dir, 2.0);
    let out = dir.join("run");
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
        out.to_str().unwrap(),
    ]);
    let _ = node.kill();
    let _ = node.wait();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let s = summary(&out);
    let f = &s["ipc"]["faults"][0];
    assert_eq!(f["kind"], "bad_command", "{}", s["ipc"]);
    assert_eq!(f["tick"], 0);
    assert!(f["detail"].as_str().unwrap().contains("dtau_z"), "{f}");
    assert_eq!(s["ipc"]["bad_commands"], 1);
    let r = rows(&out);
    assert_eq!(r.len(), 1);
    assert_eq!((r[0][7], r[0][8]), (0.0, 0.0), "the safe command, not the step");
}

/// A SIGSTOPped node is a stall; a replacement started meanwhile is refused (the stopped one
/// still owns the run: two nodes would both answer once it is continued), and the continued
/// node resumes the run.
#[test]
fn a_replacement_for_a_stopped_node_is_refused_and_the_continued_node_resumes() {
    let dir = scratch("hard-replace-stopped");
    let svc = service("replace-stopped");
    // 40 s at 10x: 4 s of wall time, the node stopped from 1 s to about 2 s.
    let sc = short_scenario(&dir, 40.0);
    let out = dir.join("run");
    let node = start_node(&svc, &[]);
    let plant = hil(&["--scenario", sc.to_str().unwrap(), "--controller", "mbd"])
        .args(["--mode", "paced", "--rate-scale", "10", "--service", &svc])
        .args(["--on-fault", "wait", "--reconnect-timeout", "30", "--out"])
        .arg(&out)
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1000));
    signal(&node, "STOP");
    std::thread::sleep(Duration::from_millis(600));
    let replacement = Command::new(node_bin())
        .args(["--service", &svc])
        .output()
        .unwrap();
    assert_eq!(replacement.status.code(), Some(2), "{}", text(&replacement));
    assert!(String::from_utf8_lossy(&replacement.stderr).contains(&format!("in use by pid {}", node.id())));
    signal(&node, "CONT");
    let o = plant.wait_with_output().unwrap();
    let mut node = node;
    let _ = node.wait();
    assert!(o.status.success(), "{}", text(&o));
    let s = summary(&out);
    let f = &s["ipc"]["faults"][0];
    assert_eq!(f["kind"], "stalled", "{}", s["ipc"]);
    let (fault, resumed) = (f["tick"].as_u64().unwrap(), f["resumed_tick"].as_u64().unwrap());
    assert!(resumed > fault, "{f}");
    assert_eq!(
        s["ipc"]["node_pids"],
        serde_json::json!([node.id()]),
        "one node served the run: {}",
        s["ipc"]
    );
    assert_eq!(s["constraint_violations"], 0);
}

/// kill -9 of the plant three seconds after its first rows reached the disk, in a paced run:
/// the rows are streamed, so the file holds all but the last buffer's worth (8 KiB, about 40
/// rows), the last line possibly cut.
#[test]
fn a_killed_plant_leaves_its_streamed_rows() {
    let dir = scratch("hard-kill-plant");
    let out = dir.join("run");
    let mut plant = hil(&["--scenario", "paper", "--controller", "mbd", "--mode", "paced"])
        .args(["--rate-scale", "10", "--spawn-controller", "--out"])
        .arg(&out)
        .spawn()
        .unwrap();
    // The 3 s count from the run's first rows on disk, not from the spawn: the node's start
    // and the connection take a second or more on a loaded machine (217 rows were seen when
    // the 3 s counted from the spawn).
    let rows = || {
        std::fs::read_to_string(out.join("trajectory.csv"))
            .map(|t| {
                t.lines()
                    .filter(|l| l.split(',').count() == 16)
                    .count()
                    .saturating_sub(1)
            })
            .unwrap_or(0)
    };
    let waited = std::time::Instant::now();
    while rows() == 0 {
        assert!(
            waited.elapsed() < Duration::from_secs(60),
            "no row on disk within 60 s"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let first = rows();
    std::thread::sleep(Duration::from_secs(3));
    plant.kill().unwrap();
    let _ = plant.wait();
    let complete = rows() - first;
    assert!(
        (230..=310).contains(&complete),
        "about 300 ticks in 3 s at 100 Hz after the first {first} rows were on disk: {complete} more rows"
    );
    assert!(
        !out.join("summary.json").exists(),
        "no summary claims a finished run"
    );
}

/// Lockstep with an f32 node is byte-identical to `simulate --precision f32` (found by
/// review: the plant clamped an f32 command whose dtau was 0.5 + 4e-9, its own rounding).
#[test]
fn lockstep_with_an_f32_node_is_byte_identical_to_an_f32_simulate() {
    let dir = scratch("hard-f32-lockstep");
    for (scenario, ctl) in [("sharp", "mbd"), ("sharp-dist2", "smpc")] {
        let sim = dir.join(format!("{scenario}-{ctl}-sim"));
        let hil = dir.join(format!("{scenario}-{ctl}-hil"));
        let o = run(&[
            "simulate",
            "--scenario",
            scenario,
            "--controller",
            ctl,
            "--precision",
            "f32",
            "--out",
            sim.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
        let o = run(&[
            "hil",
            "--scenario",
            scenario,
            "--controller",
            ctl,
            "--mode",
            "lockstep",
            "--spawn-controller",
            "--precision",
            "f32",
            "--out",
            hil.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
        assert_eq!(summary(&hil)["precision"], "f32");
        assert!(
            same_file(&sim.join("trajectory.csv"), &hil.join("trajectory.csv")),
            "{scenario} {ctl}: f32 hil differs from f32 simulate"
        );
    }
}

/// Two runs into one output directory: the second is refused (was: one run's trajectory
/// beside the other's summary, both exit 0), and the first finishes with its own files.
#[test]
fn a_second_run_into_a_busy_output_directory_is_refused() {
    let dir = scratch("hard-busy-out");
    let out = dir.join("same");
    // A paced run takes its wall-clock time (60 s at 20x: 3 s): it is surely still running
    // below, 1.5 s in. It waits out a fault (a loaded machine can deschedule its node past a deadline;
    // what is tested here is the directory, not the pacing).
    let sc = short_scenario(&dir, 60.0);
    let first = hil(&[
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
        "--on-fault",
        "wait",
        "--reconnect-timeout",
        "30",
    ])
    .args(["--spawn-controller", "--out"])
    .arg(&out)
    .spawn()
    .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    for second in [
        run(&[
            "simulate",
            "--scenario",
            "sharp",
            "--controller",
            "smpc",
            "--out",
            out.to_str().unwrap(),
        ]),
        run(&[
            "hil",
            "--scenario",
            "sharp",
            "--controller",
            "smpc",
            "--mode",
            "lockstep",
            "--spawn-controller",
            "--out",
            out.to_str().unwrap(),
        ]),
    ] {
        assert_eq!(second.status.code(), Some(2), "{}", text(&second));
        let msg = text(&second);
        assert!(
            msg.contains("in use by another run") && msg.contains(&first.id().to_string()),
            "{msg}"
        );
    }
    let o = first.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let s = summary(&out);
    assert_eq!(
        (s["scenario"].as_str(), s["controller"].as_str()),
        (Some("paper"), Some("mbd"))
    );
    assert_eq!(rows(&out).len(), 600, "the first run's rows, all of them");
}

/// Eight passive observers on the run's services, there before the node arrives: the node
/// still gets its place, the run is byte-identical to `simulate`, and every observer sees
/// the states and commands (was: 8 observers on `state` made the node fail to subscribe).
#[test]
fn eight_observers_leave_the_run_untouched() {
    use shm_bridge::Observer;
    let dir = scratch("hard-observers");
    let svc = service("observers");
    let sim = dir.join("sim");
    simulate("paper", "mbd", &sim);
    let out = dir.join("run");
    let plant = hil(&["--scenario", "paper", "--controller", "mbd", "--mode", "lockstep"])
        .args(["--service", &svc, "--out"])
        .arg(&out)
        .spawn()
        .unwrap();
    let until = std::time::Instant::now() + Duration::from_secs(10);
    let mut observers = Vec::new();
    while observers.len() < shm_bridge::iceoryx::MAX_OBSERVERS {
        match Observer::open(&svc).unwrap() {
            Some(o) => observers.push(o),
            None => std::thread::sleep(Duration::from_millis(20)),
        }
        assert!(std::time::Instant::now() < until, "the plant made its services");
    }
    let mut node = start_node(&svc, &[]);
    // Read what the observers see while the run goes (a departed publisher's samples go
    // with it).
    let mut seen = vec![(None::<shm_bridge::StateMsg>, 0usize); observers.len()];
    let mut plant = plant;
    loop {
        for (obs, (last, commands)) in observers.iter().zip(seen.iter_mut()) {
            while let Some(s) = obs.next_state().unwrap() {
                *last = Some(s);
            }
            while obs.next_command().unwrap().is_some() {
                *commands += 1;
            }
        }
        if plant.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let o = plant.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(node.wait().unwrap().success());
    assert!(same_file(
        &sim.join("trajectory.csv"),
        &out.join("trajectory.csv")
    ));
    for (last, commands) in seen {
        let s = last.expect("an observer sees the states");
        assert!(s.seq >= 3990, "an observer follows the run to its end: {}", s.seq);
        assert!(commands > 0, "an observer sees the commands");
    }
}

/// After a SIGINT in the middle of a lockstep tick the plant's end message carries the seq of
/// the state the node has just answered; the node must still take it as the end, at once
/// (was: dropped as a repeat about one time in three, the node lingering for --idle-check).
#[test]
fn a_node_leaves_at_once_when_a_stopped_plant_ends_the_run() {
    let dir = scratch("hard-end-after-stop");
    let sc = short_scenario(&dir, 100_000.0);
    for i in 0..3 {
        let svc = service(&format!("end-after-stop-{i}"));
        let mut node = start_node(&svc, &["--idle-check", "30"]);
        let plant = hil(&["--scenario", sc.to_str().unwrap(), "--controller", "mbd"])
            .args([
                "--mode",
                "lockstep",
                "--no-trajectory",
                "--service",
                &svc,
                "--out",
            ])
            .arg(dir.join(format!("run-{i}")))
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(1000));
        signal(&plant, "INT");
        let o = plant.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(130), "{}", text(&o));
        let t0 = std::time::Instant::now();
        let status = loop {
            if let Some(s) = node.try_wait().unwrap() {
                break s;
            }
            assert!(t0.elapsed() < Duration::from_secs(5), "the node is still there");
            std::thread::sleep(Duration::from_millis(10));
        };
        assert!(status.success());
    }
}

/// A node that cannot build the run's controller (an f32 node, a value beyond f32) says so:
/// the plant stops at once naming the reason's place (was: it waited its whole connect
/// timeout and said that no node had connected).
#[test]
fn a_node_that_cannot_build_the_controller_is_reported_at_once() {
    let dir = scratch("hard-refused-config");
    let svc = service("refused-config");
    let f = dir.join("f32-unfit.toml");
    let toml = builtin_toml("paper").replace("beta_time_constant = 5.0", "beta_time_constant = 1e39");
    assert!(toml.contains("1e39"));
    std::fs::write(&f, toml).unwrap();
    let node = Command::new(node_bin())
        .args(["--service", &svc, "--precision", "f32"])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    let o = run(&[
        "hil",
        "--scenario",
        f.to_str().unwrap(),
        "--controller",
        "mbd",
        "--mode",
        "lockstep",
        "--service",
        &svc,
        "--connect-timeout",
        "30",
        "--out",
        dir.join("run").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("cannot build a controller"), "{}", text(&o));
    assert!(
        t0.elapsed() < Duration::from_secs(10),
        "at once, not after the timeout"
    );
    let n = node.wait_with_output().unwrap();
    assert_eq!(n.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&n.stderr).contains("beta_time_constant")
            || String::from_utf8_lossy(&n.stderr).contains("f32")
    );
}

/// A node of another build (its READY names another protocol: an old controller-node beside a
/// new plant did not count budget exits and ran the budget's scenario unbudgeted) is refused
/// at its handshake, before any tick, naming both protocols and the rebuild.
#[test]
fn a_node_of_another_protocol_is_refused_at_its_handshake() {
    let dir = scratch("hard-protocol");
    let svc = service("protocol");
    let old = shm_bridge::messages::PROTOCOL - 1;
    let mut node = start_node(&svc, &["--claim-protocol", &old.to_string()]);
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
        dir.join("run").to_str().unwrap(),
    ]);
    let _ = node.kill();
    let _ = node.wait();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let msg = text(&o);
    assert!(
        msg.contains(&format!("speaks protocol {old} and this plant {}", old + 1)) && msg.contains("rebuild"),
        "{msg}"
    );
    assert!(
        !dir.join("run").join("trajectory.csv").exists(),
        "no run, no rows"
    );
}

/// A run that never starts leaves an earlier run's files alone: Ctrl-C while `hil` waits for
/// its node (was: an empty trajectory over the old one), a `simulate` refused for a bad
/// `--dump-qp` (was: the old files deleted first).
#[test]
fn a_run_that_never_starts_leaves_the_earlier_files_alone() {
    let dir = scratch("hard-never-started");
    let out = dir.join("out");
    let o = run(&[
        "simulate",
        "--scenario",
        "paper",
        "--controller",
        "mbd",
        "--plot",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let before = std::fs::read(out.join("trajectory.csv")).unwrap();
    let svc = service("never-started");
    let plant = hil(&["--scenario", "paper", "--controller", "mbd", "--mode", "lockstep"])
        .args(["--service", &svc, "--out"])
        .arg(&out)
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(800));
    signal(&plant, "INT");
    let o = plant.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", text(&o));
    for bad in ["summary.json", "path.png", "/no/such/dir/qp.jsonl"] {
        let target = if bad.starts_with('/') {
            bad.to_string()
        } else {
            out.join(bad).display().to_string()
        };
        let o = run(&[
            "simulate",
            "--scenario",
            "paper",
            "--controller",
            "smpc",
            "--dump-qp",
            &target,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{bad}: {}", text(&o));
    }
    assert_eq!(std::fs::read(out.join("trajectory.csv")).unwrap(), before);
    assert!(out.join("path.png").exists() && out.join("summary.json").exists());
    assert_eq!(summary(&out)["controller"], "mbd");
}

/// A lockstep `hil` run whose controller refuses its measurements fails like `simulate`'s
/// (was: simulate exit 1, hil exit 0 on the same bytes).
#[test]
fn hil_fails_where_simulate_fails_on_refused_measurements() {
    let dir = scratch("hard-refused-measurements");
    let f = dir.join("spin.toml");
    let toml = builtin_toml("paper").replace("duration = 400.0", "duration = 40.0");
    std::fs::write(
        &f,
        format!("{toml}\n[disturbance]\nnoise_power = 0.0\nconstant = [0.0, 0.0, 3000.0]\n"),
    )
    .unwrap();
    let sim = run(&[
        "simulate",
        "--scenario",
        f.to_str().unwrap(),
        "--controller",
        "mbd",
        "--out",
        dir.join("sim").to_str().unwrap(),
    ]);
    assert_eq!(sim.status.code(), Some(1), "{}", text(&sim));
    let o = run(&[
        "hil",
        "--scenario",
        f.to_str().unwrap(),
        "--controller",
        "mbd",
        "--mode",
        "lockstep",
        "--spawn-controller",
        "--out",
        dir.join("hil").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("refused"), "{}", text(&o));
    assert!(same_file(
        &dir.join("sim/trajectory.csv"),
        &dir.join("hil/trajectory.csv")
    ));
    assert!(
        summary(&dir.join("hil"))["refused_measurements"]
            .as_u64()
            .unwrap()
            > 0
    );
}
