//! Hard-loop tests a user writes: fault schedules (`[[fault]]`), expectations with verdicts
//! (`[[expect]]`) and `plant test` over the shipped suite (suites/), in-process, over
//! iceoryx2 and under QEMU. The semantics of each fault kind are unit-tested beside the
//! schedule (plant-sim's faults module); here, what a user sees of them.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tests::hil::{node_bin, summary, text};
use tests::{plant_bin, scratch};

fn suites() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../suites")
}

fn plant_test(args: &[&str]) -> Output {
    node_bin();
    Command::new(plant_bin()).arg("test").args(args).output().unwrap()
}

/// Every trajectory.csv under `dir`, by its path below `dir`.
fn trajectories(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    for s in std::fs::read_dir(dir).unwrap().flatten() {
        if !s.path().is_dir() {
            continue;
        }
        for c in std::fs::read_dir(s.path()).unwrap().flatten() {
            let t = c.path().join("trajectory.csv");
            if t.is_file() {
                let name = format!(
                    "{}/{}",
                    s.file_name().to_string_lossy(),
                    c.file_name().to_string_lossy()
                );
                out.push((name, std::fs::read(t).unwrap()));
            }
        }
    }
    out.sort();
    out
}

const PATH: &str = "duration = 60.0\nwaypoints = [[0.0, 0.0], [15.0, 0.0], [75.0, 60.0]]\nspeed = [[0.0, 0.8]]\ncontrollers = [\"mbd\"]\n[initial]\nu = 0.5\n";

#[test]
fn the_shipped_suite_passes_in_process_and_its_junit_reads_back() {
    let out = scratch("suite-inprocess");
    let junit = out.join("junit.xml");
    let o = plant_test(&[
        suites().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--junit",
        junit.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains(" 0 failed"), "{report}");
    assert!(!report.contains("FAIL"), "{report}");
    // Every fault kind of docs/hard-loop-testing.md is in the suite at least once.
    let mut all = String::new();
    for (_, b) in trajectories(&out) {
        assert!(String::from_utf8_lossy(&b).starts_with(
            "t,x,y,psi,u,v,r,tau_x,tau_z,psi_d,u_d,y_e,leg,pc,qp_iter_heading,qp_iter_surge,tau_x_applied,tau_z_applied,faults\n"
        ));
    }
    for f in walk(&suites()) {
        all += &std::fs::read_to_string(f).unwrap();
    }
    for kind in [
        "dropout",
        "stuck",
        "bias",
        "noise",
        "delay",
        "spike",
        "garbage",
        "limit",
        "rate",
        "gain",
        "reversed",
        "current",
        "force",
        "plant_change",
        "drop",
        "corrupt",
        "duplicate",
        "stall",
        "kill",
    ] {
        assert!(
            all.contains(&format!("kind = \"{kind}\"")),
            "no `{kind}` case in suites/"
        );
    }
    // The corrupted commands (every 4th of 280-380 s: 250) were counted and none reached the
    // actuators: every command the plant applied is finite.
    for ctl in ["mbd", "smpc"] {
        let dir = out.join("commands-dropped").join(ctl);
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
        let corrupt = s["faults_applied"]
            .as_array()
            .unwrap()
            .iter()
            .find(|f| f["kind"] == "corrupt")
            .unwrap_or_else(|| panic!("{ctl}: no corrupt fault applied: {s}"));
        assert_eq!(corrupt["messages"], 250, "{ctl}: {corrupt}");
        // Every 3rd state of 210-250 s sent twice: ticks 2100, 2103, ..., 2499.
        let dup = s["faults_applied"]
            .as_array()
            .unwrap()
            .iter()
            .find(|f| f["kind"] == "duplicate")
            .unwrap();
        assert_eq!(dup["messages"], 134, "{ctl}: {dup}");
        assert_eq!(
            (corrupt["first_tick"].as_u64(), corrupt["last_tick"].as_u64()),
            (Some(2800), Some(3799))
        );
        let mut r = csv::Reader::from_path(dir.join("trajectory.csv")).unwrap();
        let col = r.headers().unwrap().iter().position(|h| h == "tau_x").unwrap();
        for (k, row) in r.records().enumerate() {
            let v: f64 = row.unwrap()[col].parse().unwrap();
            assert!(
                v.is_finite() && v.abs() <= 5.0,
                "{ctl}: tick {k} applied tau_x {v}"
            );
        }
    }
    // The JUnit report read by a parser no one here wrote.
    let missing = tests::tool_missing("python3", "apt-get install python3").or_else(|| {
        let ok = Command::new("python3")
            .args(["-c", "import junitparser"])
            .status()
            .is_ok_and(|s| s.success());
        (!ok).then(|| "python3's junitparser is not installed (pip install junitparser)".to_string())
    });
    if tests::can_run("the JUnit report read back by junitparser", missing) {
        let py = "import sys, junitparser\nx = junitparser.JUnitXml.fromfile(sys.argv[1])\nn = sum(1 for s in x for c in s)\nf = sum(1 for s in x for c in s if c.result and not c.is_passed)\nprint(n, f, len(list(x)))";
        let o = Command::new("python3")
            .args(["-c", py, junit.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", text(&o));
        let counts = String::from_utf8_lossy(&o.stdout);
        let files = walk(&suites()).len();
        let cases = report.matches("| pass |").count();
        assert_eq!(
            counts.trim(),
            format!("{cases} 0 {files}"),
            "testcases, failures, testsuites"
        );
    }
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else if p.extension().is_some_and(|x| x == "toml") {
            out.push(p);
        }
    }
    out
}

#[test]
fn the_shipped_suite_is_byte_identical_in_process_over_iceoryx2_and_under_qemu() {
    let base = scratch("suite-three-ways");
    let run_into = |name: &str, link: &str, what: &Path, extra: &[&str]| {
        let out = base.join(name);
        let mut args = vec![
            what.to_str().unwrap().to_string(),
            "--out".into(),
            out.to_str().unwrap().into(),
            "--link".into(),
            link.into(),
        ];
        args.extend(extra.iter().map(|s| s.to_string()));
        let a: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
        let o = plant_test(&a);
        assert!(o.status.success(), "--link {link}: {}", text(&o));
        trajectories(&out)
    };
    let run = |link: &str, what: &Path, extra: &[&str]| run_into(link, link, what, extra);
    let inprocess = run("inprocess", &suites(), &["--precision", "f32"]);
    let shm = run("iceoryx2", &suites(), &["--precision", "f32"]);
    assert!(shm.len() >= 10, "{} cases", shm.len());
    assert_eq!(shm.len(), inprocess.len());
    for ((a, x), (b, y)) in inprocess.iter().zip(&shm) {
        assert_eq!(a, b);
        if a.starts_with("kill-and-stall/") {
            // Over iceoryx2 the plant kills the node process and starts it again: it finds the
            // node dead on the kill's tick (the safe command, one tick) and the new node
            // answers the next; in-process the fresh controller answers the kill's tick. The
            // rows before the kill are the same, and the run is the same every time.
            let kill_row = 1 + 1000; // the header, then the ticks before t = 100 s
            let head = |t: &[u8]| {
                t.split(|&c| c == b'\n')
                    .take(kill_row)
                    .map(<[u8]>::to_vec)
                    .collect::<Vec<_>>()
            };
            assert_eq!(head(x), head(y), "{a}: the rows before the kill differ");
            assert!(x != y, "{a}: a real kill over iceoryx2 left no trace");
            let s = summary(&base.join("iceoryx2").join(a));
            let f = &s["ipc"]["faults"][0];
            assert_eq!(
                (f["kind"].as_str(), f["tick"].as_u64(), f["resumed_tick"].as_u64()),
                (Some("died"), Some(1000), Some(1001)),
                "{a}: {f}"
            );
            assert_eq!(
                s["ipc"]["node_pids"].as_array().map(Vec::len),
                Some(2),
                "{a}: two node processes"
            );
            continue;
        }
        assert!(x == y, "{a}: in-process and iceoryx2 trajectories differ");
    }
    // The kill case again over iceoryx2: the same bytes (the new node's start-up, however
    // long, costs one tick).
    let again = run_into(
        "iceoryx2-again",
        "iceoryx2",
        &suites().join("node"),
        &["--precision", "f32"],
    );
    for (n, bytes) in &again {
        let first = shm.iter().find(|(m, _)| m == n).unwrap();
        assert!(&first.1 == bytes, "{n}: two kill runs over iceoryx2 differ");
    }
    // Under QEMU one case here (a 400 s case takes the emulated MCU about 30 s); .ci/run
    // runs the whole suite three ways (.ci/suite-three-ways).
    if let Some(elf) = tests::node_firmware("a suite case under QEMU") {
        let case = suites().join("sensors/heading-dropout-in-turn.toml");
        let qemu = run(
            "qemu",
            &case,
            &["--firmware", elf.to_str().unwrap(), "--controller", "mbd"],
        );
        assert_eq!(qemu.len(), 1);
        let (name, bytes) = &qemu[0];
        let same = inprocess.iter().find(|(n, _)| n == name).unwrap();
        assert!(
            &same.1 == bytes,
            "{name}: in-process and QEMU trajectories differ"
        );
    }
}

#[test]
fn a_failed_expectation_exits_1_naming_its_value_and_tick_in_the_report_and_junit() {
    let dir = scratch("expect-fails");
    let f = dir.join("tight.toml");
    std::fs::write(
        &f,
        format!("name = \"tight\"\n{PATH}[[fault]]\nkind = \"stuck\"\ntarget = \"tau_z\"\nvalue = 0.3\nfrom = 30.0\nto = 33.0\n[[expect]]\nsignal = \"cross_track\"\nabs_max = 0.5\nfrom = 30.0\n[[expect]]\nmetric = \"waypoints_reached\"\nmin = 1\n"),
    )
    .unwrap();
    let junit = dir.join("j.xml");
    let o = plant_test(&[
        f.to_str().unwrap(),
        "--out",
        dir.join("out").to_str().unwrap(),
        "--junit",
        junit.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let s = summary(&dir.join("out/tight/mbd"));
    let v = &s["verdicts"];
    assert_eq!(v[0]["pass"], false);
    assert_eq!(v[1]["pass"], true);
    let tick = v[0]["tick"].as_u64().unwrap();
    assert!((300..400).contains(&tick), "first failed at tick {tick}");
    assert!(v[0]["measured"].as_f64().unwrap() > 0.5);
    assert_eq!(s["faults_applied"][0]["first_tick"], 300);
    assert_eq!(s["faults_applied"][0]["last_tick"], 329);
    let report = std::fs::read_to_string(dir.join("out/report.md")).unwrap();
    assert!(report.find("## Failures").unwrap() < report.find("## Cases").unwrap());
    assert!(report.contains(&format!("tick {tick}")), "{report}");
    // The failed case's figures, drawn with the fault window shaded, linked from the report.
    assert!(report.contains("(tight/mbd/cross_track.png)"), "{report}");
    assert!(dir.join("out/tight/mbd/cross_track.png").is_file());
    let xml = std::fs::read_to_string(junit).unwrap();
    assert!(
        xml.contains("failures=\"1\"") && xml.contains(&format!("at tick {tick}")),
        "{xml}"
    );
    // The same file through simulate: the verdicts in its summary, exit 1.
    let sim = dir.join("sim");
    let o = tests::hil::run(&[
        "simulate",
        "--scenario",
        f.to_str().unwrap(),
        "--controller",
        "mbd",
        "--out",
        sim.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("FAIL expect[0]"), "{}", text(&o));
}

#[test]
fn a_bad_file_is_exit_2_naming_the_entry_and_nothing_runs() {
    let dir = scratch("suite-bad");
    std::fs::write(dir.join("a-good.toml"), format!("name = \"good\"\n{PATH}")).unwrap();
    for (body, want) in [
        (
            "[[fault]]\nkind = \"stuck\"\ntarget = \"tau_z\"\nvalue = 1e300\nfrom = 500.0\n",
            "fault[0].from",
        ),
        (
            "[[fault]]\nkind = \"wobble\"\ntarget = \"tau_z\"\nfrom = 5.0\n",
            "fault[0].kind",
        ),
        ("[[expect]]\nsignal = \"speed\"\nmax = 1.0\n", "expect[0].signal"),
        ("[[expect]]\nmetric = \"waypoints_reached\"\n", "expect[0].min"),
        (
            "[[expect]]\nrecover = 3\nabs_max = 1.0\nwithin = 5.0\n",
            "expect[0].recover",
        ),
        (
            "[[expect]]\nmetric = \"path_kept\"\nis = true\nfrom = 1.0\n",
            "expect[0].min",
        ),
    ] {
        std::fs::write(dir.join("b-bad.toml"), format!("name = \"bad\"\n{PATH}{body}")).unwrap();
        let out = dir.join("out");
        let o = plant_test(&[dir.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{body}: {}", text(&o));
        assert!(
            text(&o).contains("b-bad.toml") && text(&o).contains(want),
            "{body}: {}",
            text(&o)
        );
        assert!(!out.exists(), "{body}: something ran");
    }
    let o = plant_test(&[dir.join("nowhere").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = plant_test(&[empty.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
}

#[test]
fn bless_records_the_digests_keeps_the_file_and_a_changed_trajectory_then_fails() {
    let dir = scratch("suite-bless");
    let f = dir.join("case.toml");
    let body = format!("# my comment\nname = \"case\"\n{PATH}[[fault]]\nkind = \"bias\"\ntarget = \"psi\"\nvalue = 0.05\nfrom = 10.0\n")
        .replace("controllers = [\"mbd\"]", "controllers = [\"mbd\", \"smpc\"]");
    std::fs::write(&f, &body).unwrap();
    let out = dir.join("out");
    let run = |extra: &[&str]| {
        let mut a = vec![f.to_str().unwrap(), "--out", out.to_str().unwrap()];
        a.extend_from_slice(extra);
        plant_test(&a)
    };
    let o = run(&["--bless"]);
    assert!(o.status.success(), "{}", text(&o));
    let blessed = std::fs::read_to_string(&f).unwrap();
    assert!(blessed.starts_with("# my comment\n"), "{blessed}");
    assert!(
        blessed.contains("trajectory_digest = { mbd = \"fnv1a64:") && blessed.contains("smpc = \"fnv1a64:"),
        "{blessed}"
    );
    let o = run(&[]);
    assert!(o.status.success(), "{}", text(&o));
    // A changed fault moves the trajectory: the digest fails.
    std::fs::write(&f, blessed.replace("value = 0.05", "value = 0.06")).unwrap();
    let o = run(&[]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let s = summary(&out.join("case/mbd"));
    assert_eq!(s["verdicts"][0]["pass"], false);
}

#[test]
fn a_vessel_adrift_in_a_current_comes_to_move_with_it_and_no_current_is_the_plant_as_before() {
    use controller::{ParamSet, VesselParams, VesselState};
    use plant_sim::vessel::Plant;
    let params = VesselParams::named(ParamSet::Cs2);
    let rest = VesselState::from_array([0.0; 6]);
    let mut a = Plant::new(params, rest).unwrap();
    let mut b = Plant::new(params, rest).unwrap();
    let f = nalgebra::Vector3::zeros();
    for _ in 0..100 {
        a.advance(0.3, 0.1, f, 0.1);
        b.advance_in(0.3, 0.1, f, None, 0.1);
    }
    assert_eq!(a.state, b.state);
    // At rest, no thrust, in 0.2 m/s flowing east: the water takes it along (yawing it on
    // the way: the hull's Munk moment) until it moves with the water, where no force is left.
    let mut p = Plant::new(params, rest).unwrap();
    for _ in 0..3000 {
        p.advance_in(0.0, 0.0, f, Some([0.0, 0.2]), 0.1);
    }
    let s = p.state;
    let (sp, cp) = s.psi.sin_cos();
    let over_ground = (s.u * cp - s.v * sp, s.u * sp + s.v * cp);
    assert!(
        over_ground.0.abs() < 2e-3 && (over_ground.1 - 0.2).abs() < 2e-3,
        "{s:?}"
    );
    assert!(s.r.abs() < 1e-4 && (s.y - 55.0).abs() < 5.0, "{s:?}");
}

#[test]
fn sigint_stops_a_suite_and_keeps_the_report_of_the_finished_cases() {
    use std::io::{BufRead, BufReader};
    let dir = scratch("suite-sigint");
    let long = PATH.replace("duration = 60.0", "duration = 3000.0");
    for i in 0..8 {
        std::fs::write(
            dir.join(format!("c{i}.toml")),
            format!("name = \"c{i}\"\n{long}[[expect]]\nmetric = \"ticks\"\nmin = 1\n"),
        )
        .unwrap();
    }
    let out = dir.join("out");
    let mut child = Command::new(plant_bin())
        .args([
            "test",
            dir.to_str().unwrap(),
            "--jobs",
            "1",
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let first = lines.next().unwrap().unwrap();
    assert!(first.starts_with("pass "), "{first}");
    tests::hil::signal(&child, "INT");
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "{rest:?}");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    let finished = report.matches("| pass |").count() + report.matches("| **FAIL** |").count();
    assert!((1..8).contains(&finished), "{report}");
    assert!(report.contains(&format!("{} not run", 8 - finished)), "{report}");
}

/// `plant hil` runs a node `kill` only where the plant can kill and restart the node itself
/// (`--spawn-controller`, or QEMU) and waits for the new one (`--on-fault wait`): else exit 2 naming the
/// fault and the options, before anything runs; with them the node is found dead by the
/// plant on the kill's tick and the new one answers the next.
#[test]
fn a_node_kill_needs_a_node_the_plant_starts_and_on_fault_wait() {
    let dir = scratch("hil-kill-options");
    let f = dir.join("kill.toml");
    std::fs::write(
        &f,
        format!("name = \"kill\"\n{PATH}[[fault]]\nkind = \"kill\"\ntarget = \"node\"\nat = 20.0\n"),
    )
    .unwrap();
    let hil = |extra: &[&str], out: &str| {
        tests::hil::hil(&[
            "--scenario",
            f.to_str().unwrap(),
            "--controller",
            "mbd",
            "--mode",
            "lockstep",
        ])
        .args(extra)
        .arg("--out")
        .arg(dir.join(out))
        .output()
        .unwrap()
    };
    for (extra, out) in [
        (vec!["--service", "hil-kill-options-by-hand"], "by-hand"),
        (vec!["--spawn-controller"], "stop"),
        // QEMU the plant starts itself, but it must wait for the new one.
        (vec!["--link", "qemu"], "qemu-stop"),
        // A board on a serial line is not the plant's to kill, waiting or not.
        (vec!["--link", "serial:/dev/null", "--on-fault", "wait"], "board"),
    ] {
        let o = hil(&extra, out);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {err}");
        assert!(
            err.contains("fault[0]") && err.contains("--on-fault wait"),
            "{extra:?}: {err}"
        );
        assert!(!dir.join(out).join("trajectory.csv").exists());
    }
    let o = hil(&["--spawn-controller", "--on-fault", "wait"], "wait");
    assert!(o.status.success(), "{}", text(&o));
    let s = summary(&dir.join("wait"));
    let f = &s["ipc"]["faults"][0];
    assert_eq!(
        (f["kind"].as_str(), f["tick"].as_u64(), f["resumed_tick"].as_u64()),
        (Some("died"), Some(200), Some(201)),
        "{f}"
    );
    assert_eq!(s["ipc"]["node_pids"].as_array().map(Vec::len), Some(2), "{s}");
    assert_eq!(s["ticks"], 600);
}

/// `plant test --mode paced` over iceoryx2: a tenth of the commands lost on a wall-clock tick,
/// no controller fault (a loss is held over, not a stall), the losses and the misses counted;
/// how many ticks a loaded machine misses is its own (a measurement, not checked here).
/// The options that do not go together are exit 2.
#[test]
fn a_paced_suite_counts_its_lost_commands_and_declares_no_fault() {
    let dir = scratch("suite-paced");
    let f = dir.join("paced.toml");
    std::fs::write(
        &f,
        format!("name = \"paced\"\n{PATH}[[fault]]\nkind = \"drop\"\ntarget = \"command\"\nevery = 10\nfrom = 0.0\n[[expect]]\nmetric = \"waypoints_reached\"\nmin = 1\n"),
    )
    .unwrap();
    let out = dir.join("out");
    let file = f.to_str().unwrap();
    let o = plant_test(&[
        file,
        "--link",
        "iceoryx2",
        "--mode",
        "paced",
        "--rate-scale",
        "20",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("iceoryx2 paced x20"),
        "{}",
        text(&o)
    );
    let s = summary(&out.join("paced/mbd"));
    assert_eq!(s["ipc"]["mode"], "paced");
    assert_eq!(
        s["ipc"]["faults"].as_array().map(Vec::len),
        Some(0),
        "{}",
        s["ipc"]
    );
    let misses = s["ipc"]["deadline_misses"].as_u64().unwrap();
    // Every 10th of 600 ticks picked; a picked tick whose command missed its deadline had
    // nothing to lose.
    let lost = s["faults_applied"][0]["messages"].as_u64().unwrap();
    assert!(lost <= 60 && lost + misses >= 60, "lost {lost}, missed {misses}");
    eprintln!("paced x20: {lost} commands lost, {misses} deadlines missed");
    for (args, why) in [
        (vec!["--mode", "paced"], "--mode paced needs a link"),
        (
            vec!["--link", "iceoryx2", "--rate-scale", "10"],
            "--rate-scale goes with --mode paced",
        ),
        (
            vec!["--link", "iceoryx2", "--mode", "paced", "--bless"],
            "bless in lockstep",
        ),
    ] {
        let mut a = vec![file, "--out", out.to_str().unwrap()];
        a.extend(args.iter().copied());
        let o = plant_test(&a);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        assert!(
            String::from_utf8_lossy(&o.stderr).contains(why),
            "{args:?}: {}",
            text(&o)
        );
    }
}
