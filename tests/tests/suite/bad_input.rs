//! Bad input at the tool's doors: every bad scenario file and replay file gets exit code 2
//! and a message naming the field (or the row) and the file; nothing panics.

use std::process::Output;
use tests::{plant_bin, scratch};

const GOOD: &str =
    "name = \"t\"\nduration = 5.0\nwaypoints = [[0.0, 0.0], [20.0, 0.0]]\nspeed = [[0.0, 0.8]]\n";

fn simulate(dir: &std::path::Path, file: &str, text: &str) -> Output {
    let f = dir.join(file);
    std::fs::write(&f, text).unwrap();
    std::process::Command::new(plant_bin())
        .args([
            "simulate",
            "--scenario",
            f.to_str().unwrap(),
            "--controller",
            "mbd",
            "--out",
        ])
        .arg(dir.join("out"))
        .output()
        .unwrap()
}

#[test]
fn scenario_files_with_bad_values() {
    let dir = scratch("bad-input-scenarios");
    let many: Vec<String> = (0..33)
        .map(|i| format!("[{}.0, {}.0]", i * 10, (i % 2) * 5))
        .collect();
    let cases: Vec<(&str, String, &str)> = vec![
        ("zero-ts.toml", format!("{GOOD}ts = 0.0\n"), "ts"),
        ("zero-budget.toml", format!("{GOOD}qp_budget = 0\n"), "qp_budget"),
        ("big-budget.toml", format!("{GOOD}qp_budget = 401\n"), "qp_budget"),
        ("neg-budget.toml", format!("{GOOD}qp_budget = -1\n"), "qp_budget"),
        (
            "huge-budget.toml",
            format!("{GOOD}qp_budget = 1e300\n"),
            "qp_budget",
        ),
        ("neg-ts.toml", format!("{GOOD}ts = -0.1\n"), "ts"),
        (
            "neg-duration.toml",
            GOOD.replace("duration = 5.0", "duration = -5.0"),
            "duration",
        ),
        ("nu.toml", format!("{GOOD}[surge]\nnu = 4\n"), "surge.n"),
        (
            "capacity.toml",
            GOOD.replace("[[0.0, 0.0], [20.0, 0.0]]", &format!("[{}]", many.join(", "))),
            "capacity",
        ),
        (
            "missing-speed.toml",
            GOOD.replace("speed = [[0.0, 0.8]]\n", ""),
            "speed",
        ),
        (
            "section-field.toml",
            format!("{GOOD}[heading]\nbogus = 2.0\n"),
            "bogus",
        ),
        (
            "neg-bound.toml",
            format!("{GOOD}[heading]\ntau_max = -1.0\n"),
            "heading.tau_max",
        ),
        (
            "zero-rate.toml",
            format!("{GOOD}[surge]\ndtau_max = 0.0\n"),
            "surge.dtau_max",
        ),
        (
            "speed-order.toml",
            GOOD.replace("speed = [[0.0, 0.8]]", "speed = [[0.0, 0.8], [0.0, 0.6]]"),
            "speed[1]",
        ),
        ("params.toml", format!("{GOOD}params = \"cs3\"\n"), "params"),
        (
            "model.toml",
            format!("{GOOD}[surge]\nmodel = \"cubic\"\n"),
            "surge.model",
        ),
        (
            "noise.toml",
            format!("{GOOD}[disturbance]\nnoise_power = -1.0\n"),
            "disturbance.noise_power",
        ),
        ("nan.toml", format!("{GOOD}[initial]\nu = nan\n"), "initial.u"),
        // A tick count beyond the limit is refused before anything is allocated (was an
        // allocation failure, exit 134).
        (
            "long.toml",
            GOOD.replace("duration = 5.0", "duration = 1e8"),
            "duration",
        ),
        (
            "tiny-ts.toml",
            format!(
                "{}ts = 1e-6\n",
                GOOD.replace("duration = 5.0", "duration = 400.0")
            ),
            "duration",
        ),
        // The name becomes a directory under out/: no path separators (was written outside).
        (
            "escape.toml",
            GOOD.replace("name = \"t\"", "name = \"../../escape\""),
            "`name`",
        ),
        (
            "empty-name.toml",
            GOOD.replace("name = \"t\"", "name = \"\""),
            "`name`",
        ),
        // The message names the speed, not the heading tuning or "the SMPC controller".
        (
            "fast.toml",
            GOOD.replace("[[0.0, 0.8]]", "[[0.0, 1e6]]"),
            "speed[0]",
        ),
        // Beyond the measurement plausibility limits every tick would get the safe command:
        // a run that looks perfect and controls nothing.
        (
            "implausible.toml",
            format!("{GOOD}[initial]\nu = 1e3\n"),
            "initial.u",
        ),
        // At the limit itself the first tick's motion carries it beyond (found by review).
        (
            "psi-at-limit.toml",
            format!("{GOOD}[initial]\npsi = 1e6\n"),
            "initial.psi",
        ),
        (
            "x-at-limit.toml",
            format!("{GOOD}[initial]\nx = 1e7\n"),
            "initial.x",
        ),
        // A leg no longer than the switch distance would be skipped at once.
        (
            "switch.toml",
            format!("{GOOD}[guidance]\nswitch_distance = 20.0\n"),
            "guidance.switch_distance",
        ),
        // A lookahead of 1e-200 m made the adaptive law 0/0 on every tick.
        (
            "tiny-delta.toml",
            format!("{GOOD}[guidance]\ndelta = 1e-200\n"),
            "guidance.delta",
        ),
        // Over-long arrays were dropped without a word (serde's fixed-size arrays).
        (
            "long-waypoint.toml",
            GOOD.replace("[20.0, 0.0]]", "[20.0, 0.0, 1e300]]"),
            "waypoints",
        ),
        (
            "long-speed.toml",
            GOOD.replace("[[0.0, 0.8]]", "[[0.0, 0.8, 3.0]]"),
            "speed",
        ),
        (
            "long-channels.toml",
            format!("{GOOD}[disturbance]\nnoise_channels = [1.0, 1.0, 0.0, 7.0]\n"),
            "disturbance.noise_channels",
        ),
        (
            "far.toml",
            GOOD.replace("[20.0, 0.0]]", "[1e300, 0.0]]"),
            "waypoints[1]",
        ),
        ("not-toml.toml", "this is not toml".into(), "not-toml.toml"),
    ];
    for (file, text, field) in cases {
        let o = simulate(&dir, file, &text);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{file}: exit code; stderr {err}");
        assert!(err.contains(field), "{file}: names `{field}`: {err}");
        assert!(err.contains(file), "{file}: names the file: {err}");
        assert!(!err.contains("panicked"), "{file}: {err}");
    }
}

#[test]
fn replay_files_with_bad_rows() {
    let dir = scratch("bad-input-replay");
    let cases = [
        ("header.csv", "time,tau_x,tau_z\n0,1,0\n0.1,1,0\n", "header"),
        ("order.csv", "t,tau_x,tau_z\n0,1,0\n0.1,1,0\n0.1,1,0\n", "row 4"),
        ("nan.csv", "t,tau_x,tau_z\n0,1,0\n0.1,NaN,0\n", "row 3"),
        ("short.csv", "t,tau_x,tau_z\n0,1\n0.1,1,0\n", "row 2"),
        ("one-row.csv", "t,tau_x,tau_z\n0,1,0\n", "at least 2"),
        ("empty.csv", "", "header"),
        // Inputs that drive the state non-finite (was exit 0 with every row NaN).
        (
            "huge.csv",
            "t,tau_x,tau_z\n0,1,0\n0.1,1e300,0\n0.2,0,0\n",
            "row 3",
        ),
        // A gap of 1e9 s between rows (was 10^11 RK4 steps, a hang).
        ("gap.csv", "t,tau_x,tau_z\n0,1,0\n1e9,1,0\n", "row 3"),
        (
            "long-line.csv",
            &format!("t,tau_x,tau_z\n0,1,{}\n", "0".repeat(10_000)),
            "row 2",
        ),
    ];
    for (file, text, needle) in cases {
        let f = dir.join(file);
        let text: &str = text;
        std::fs::write(&f, text).unwrap();
        let o = std::process::Command::new(plant_bin())
            .args(["replay", "--inputs", f.to_str().unwrap(), "--out"])
            .arg(dir.join("o.csv"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{file}: {err}");
        assert!(err.contains(needle), "{file}: names `{needle}`: {err}");
    }
    let o = std::process::Command::new(plant_bin())
        .args([
            "replay",
            "--inputs",
            "/no/such/file.csv",
            "--out",
            "/tmp/x.csv",
            "--x0",
            "1,2,3",
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}

/// A section that gives some fields keeps that MPC's own defaults for the rest (the heading
/// and surge defaults differ; found by the tests above: `[surge] dtau_max = ...` alone used to
/// pick up the heading's horizons).
#[test]
fn partial_sections_keep_their_own_defaults() {
    let sc = plant_sim::Scenario::load_str(
        &format!("{GOOD}[surge]\nq = 2.0\n[heading]\nr = 3.0\n"),
        "partial.toml",
    )
    .unwrap();
    assert_eq!(
        (sc.surge.np, sc.surge.nu, sc.surge.tau_max, sc.surge.q),
        (30, 5, 5.0, 2.0)
    );
    assert_eq!(
        (sc.heading.np, sc.heading.nu, sc.heading.tau_max, sc.heading.r),
        (70, 30, 1.0, 3.0)
    );
}

fn replay(inputs: &str, out: &std::path::Path) -> Output {
    std::process::Command::new(plant_bin())
        .args(["replay", "--inputs", inputs, "--out"])
        .arg(out)
        .output()
        .unwrap()
}

/// `/dev/zero` has no line breaks: it is refused after one bounded line, not read into memory
/// without end.
#[test]
fn replay_of_an_endless_file_is_refused_at_its_first_line() {
    let dir = scratch("bad-input-dev-zero");
    let o = replay("/dev/zero", &dir.join("o.csv"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("row 1") && err.contains("longer than"), "{err}");
}

#[test]
fn a_scenario_name_never_writes_outside_the_output_directory() {
    let dir = scratch("bad-input-name-escape");
    let f = dir.join("s.toml");
    std::fs::write(&f, GOOD.replace("name = \"t\"", "name = \"../escaped\"")).unwrap();
    // No --out: the default out/<name>-<controller> is where the name would land.
    let o = std::process::Command::new(plant_bin())
        .args([
            "simulate",
            "--scenario",
            f.to_str().unwrap(),
            "--controller",
            "mbd",
        ])
        .current_dir(&dir)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(!dir.join("escaped-mbd").exists() && !dir.join("out").exists());
}

/// Values are checked in the run's float type: 1e39 is a number in f64 and infinite in f32
/// (here the filtered beta's time constant, which the adaptive default does not use).
#[test]
fn values_beyond_f32_are_refused_for_an_f32_run() {
    let dir = scratch("bad-input-f32");
    let f = dir.join("d.toml");
    std::fs::write(&f, format!("{GOOD}[guidance]\nbeta_time_constant = 1e39\n")).unwrap();
    let run = |precision: &str| {
        std::process::Command::new(plant_bin())
            .args([
                "simulate",
                "--scenario",
                f.to_str().unwrap(),
                "--controller",
                "mbd",
            ])
            .args(["--precision", precision, "--out"])
            .arg(dir.join(precision))
            .output()
            .unwrap()
    };
    let o = run("f32");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("guidance.beta_time_constant") && err.contains("f32"),
        "{err}"
    );
    assert!(run("f64").status.success(), "the same file is a valid f64 run");
}

/// A state that becomes non-finite mid-run ends it with exit 1, and what was computed up
/// to then is written (was: exit 1 and no files).
#[test]
fn a_run_whose_state_blows_up_writes_its_rows_and_says_why() {
    let dir = scratch("bad-input-blow-up");
    let f = dir.join("u49.toml");
    std::fs::write(&f, format!("{GOOD}[initial]\nu = 49.0\n")).unwrap();
    let out = dir.join("out");
    let o = std::process::Command::new(plant_bin())
        .args([
            "simulate",
            "--scenario",
            f.to_str().unwrap(),
            "--controller",
            "mbd",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("non-finite"), "{err}");
    let traj = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    assert!(
        traj.lines().count() >= 2,
        "the header and the rows before the failure"
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(s["failure"].as_str().unwrap().contains("non-finite"), "{s}");
    assert_eq!(s["path_kept"], false);
}
