//! The `plant` command line: scenarios listing, TOML round trip, errors that name the bad
//! input with exit code 2, and the QP export.

use std::process::{Command, Output};
use tests::{plant_bin, scratch};

fn plant(args: &[&str]) -> Output {
    Command::new(plant_bin()).args(args).output().expect("run plant")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn scenarios_lists_every_builtin() {
    let o = plant(&["scenarios"]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    for name in [
        "paper",
        "paper-dist1",
        "paper-dist2",
        "sharp",
        "sharp-dist1",
        "sharp-dist2",
    ] {
        assert!(
            text.lines().any(|l| l.split_whitespace().next() == Some(name)),
            "{name} missing"
        );
    }
}

#[test]
fn shown_scenario_runs_as_a_file_with_the_same_result() {
    let dir = scratch("show-roundtrip");
    let o = plant(&["scenarios", "--show", "sharp-dist1"]);
    assert!(o.status.success());
    let file = dir.join("sharp-dist1.toml");
    std::fs::write(&file, &o.stdout).unwrap();
    let a = dir.join("a");
    let b = dir.join("b");
    let f = file.to_str().unwrap();
    for (sc, out) in [("sharp-dist1", &a), (f, &b)] {
        let o = plant(&[
            "simulate",
            "--scenario",
            sc,
            "--controller",
            "mbd",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    assert!(
        std::fs::read(a.join("trajectory.csv")).unwrap() == std::fs::read(b.join("trajectory.csv")).unwrap(),
        "the TOML of a built-in scenario must run exactly like the built-in"
    );
}

fn bad_file(dir: &std::path::Path, name: &str, text: &str) -> Output {
    let f = dir.join(name);
    std::fs::write(&f, text).unwrap();
    plant(&[
        "simulate",
        "--scenario",
        f.to_str().unwrap(),
        "--controller",
        "mbd",
        "--out",
        dir.join("o").to_str().unwrap(),
    ])
}

const GOOD: &str =
    "name = \"t\"\nduration = 5.0\nwaypoints = [[0.0, 0.0], [20.0, 0.0]]\nspeed = [[0.0, 0.8]]\n";

#[test]
fn bad_scenario_files_exit_2_naming_the_field() {
    let dir = scratch("bad-scenarios");
    assert!(
        bad_file(&dir, "good.toml", GOOD).status.success(),
        "the base file is valid"
    );
    let cases: [(&str, String, &str); 8] = [
        ("unknown.toml", format!("{GOOD}bogus = 1\n"), "bogus"),
        ("missing.toml", GOOD.replace("duration = 5.0\n", ""), "duration"),
        ("ts.toml", format!("{GOOD}ts = -0.1\n"), "ts"),
        (
            "horizon.toml",
            format!("{GOOD}[heading]\nnp = 50\n"),
            "heading.np",
        ),
        (
            "one-wp.toml",
            GOOD.replace("[[0.0, 0.0], [20.0, 0.0]]", "[[0.0, 0.0]]"),
            "waypoints",
        ),
        (
            "repeat.toml",
            GOOD.replace(
                "[[0.0, 0.0], [20.0, 0.0]]",
                "[[0.0, 0.0], [0.0, 0.0], [5.0, 0.0]]",
            ),
            "waypoints[1]",
        ),
        (
            "beta.toml",
            format!("{GOOD}[guidance]\nbeta = \"sideways\"\n"),
            "guidance.beta",
        ),
        (
            "type.toml",
            GOOD.replace("duration = 5.0", "duration = \"long\""),
            "duration",
        ),
    ];
    for (name, text, field) in cases {
        let o = bad_file(&dir, name, &text);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{name}: exit code; stderr: {}",
            stderr(&o)
        );
        let e = stderr(&o);
        assert!(e.contains(field), "{name}: the message names `{field}`: {e}");
        assert!(e.contains(name), "{name}: the message names the file: {e}");
    }
    let o = plant(&[
        "simulate",
        "--scenario",
        "no-such-scenario",
        "--controller",
        "mbd",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no-such-scenario"));
    let o = plant(&["simulate", "--scenario", "paper", "--controller", "pid"]);
    assert_eq!(o.status.code(), Some(2), "clap rejects an unknown controller");
}

#[test]
fn dump_qp_writes_every_qp_with_a_feasible_solution() {
    let dir = scratch("dump-qp");
    let sc = dir.join("short.toml");
    std::fs::write(
        &sc,
        GOOD.replace("duration = 5.0", "duration = 20.0")
            .replace("[20.0, 0.0]]", "[10.0, 0.0], [30.0, 20.0]]"),
    )
    .unwrap();
    let dump = dir.join("qp.jsonl");
    let o = plant(&[
        "simulate",
        "--scenario",
        sc.to_str().unwrap(),
        "--controller",
        "mbd",
        "--out",
        dir.join("o").to_str().unwrap(),
        "--dump-qp",
        dump.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&dump).unwrap();
    let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 2 * 200, "a heading and a surge QP per tick");
    let mut active = 0;
    for q in &lines {
        for key in [
            "controller",
            "tick",
            "H",
            "f",
            "A",
            "lbA",
            "ubA",
            "lb",
            "ub",
            "x",
            "iterations",
            "status",
            "solve_ns",
        ] {
            assert!(q.get(key).is_some(), "QP record lacks {key}");
        }
        let n = if q["controller"] == "heading" { 30 } else { 5 };
        let v = |k: &str| -> Vec<f64> {
            q[k].as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        };
        let (x, lb, ub, lba, uba) = (v("x"), v("lb"), v("ub"), v("lbA"), v("ubA"));
        assert_eq!(x.len(), n);
        assert_eq!(q["H"].as_array().unwrap().len(), n);
        assert_eq!(q["status"], "optimal");
        let a: Vec<Vec<f64>> = q["A"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| {
                r.as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect()
            })
            .collect();
        for i in 0..n {
            assert!(x[i] >= lb[i] - 1e-9 && x[i] <= ub[i] + 1e-9);
            let ax: f64 = a[i].iter().zip(&x).map(|(a, x)| a * x).sum();
            assert!(ax >= lba[i] - 1e-9 && ax <= uba[i] + 1e-9);
            if (ax - uba[i]).abs() < 1e-9 || (ax - lba[i]).abs() < 1e-9 || (x[i].abs() - ub[i]).abs() < 1e-9 {
                active += 1;
            }
        }
    }
    assert!(
        active > 0,
        "the short run should drive some constraint to its bound"
    );
}

/// `--precision` of `plant hil` is the spawned node's: with `--service` the node's own flag
/// decides, so giving it there is refused, not silently ignored.
#[test]
fn hil_refuses_a_precision_it_cannot_apply() {
    let o = plant(&[
        "hil",
        "--scenario",
        "paper",
        "--controller",
        "mbd",
        "--mode",
        "lockstep",
        "--service",
        "x",
        "--precision",
        "f32",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--spawn-controller"), "{}", stderr(&o));
}

/// Closed sets are named in `--help` and a wrong name lists the valid ones.
#[test]
fn closed_sets_are_listed_and_checked_by_name() {
    let help = plant(&["simulate", "--help"]);
    let text = String::from_utf8_lossy(&help.stdout);
    assert!(
        text.contains("--controller") && text.contains("model-based decoupling"),
        "{text}"
    );
    assert!(text.contains("[possible values: smpc, mbd, coupled]"), "{text}");
    let o = plant(&["simulate", "--scenario", "paper", "--controller", "MBD"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("smpc, mbd, coupled"), "{}", stderr(&o));
    let o = plant(&["replay", "--inputs", "x.csv", "--out", "y.csv", "--params", "cs3"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("cs2-table-literal"), "{}", stderr(&o));
}

/// A run into a directory an earlier run used leaves none of that run's files behind (was:
/// the figures of an earlier `--plot` run beside new data).
#[test]
fn a_run_replaces_what_an_earlier_run_left_in_its_directory() {
    let dir = scratch("cli-stale-out");
    let f = dir.join("s.toml");
    std::fs::write(
        &f,
        "name = \"s\"\nduration = 20.0\nwaypoints = [[0.0, 0.0], [15.0, 0.0], [15.0, 20.0]]\nspeed = [[0.0, 0.8]]\n",
    )
    .unwrap();
    let out = dir.join("out");
    let run = |extra: &[&str]| {
        let mut args = vec![
            "simulate",
            "--scenario",
            f.to_str().unwrap(),
            "--controller",
            "mbd",
        ];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--out", out.to_str().unwrap()]);
        let o = plant(&args);
        assert!(o.status.success(), "{}", stderr(&o));
    };
    run(&["--plot"]);
    assert!(out.join("path.png").exists());
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    run(&[]);
    assert!(!out.join("path.png").exists(), "the earlier run's figure is gone");
    assert!(out.join("trajectory.csv").exists());
    assert!(
        out.join("notes.txt").exists(),
        "files the run does not write are left alone"
    );
}

#[test]
fn a_qp_budget_bounds_every_solve_and_its_exits_are_counted_not_failed() {
    let dir = scratch("qp-budget");
    // The sharp turns' onsets need up to 22 working-set changes; 4 are allowed here.
    let text = tests::hil::builtin_toml("sharp")
        .replace("duration = 400.0", "duration = 60.0")
        .replace("qp_budget = 400", "qp_budget = 4");
    assert!(
        text.contains("qp_budget = 4"),
        "the scenario text names the budget"
    );
    let file = dir.join("sharp-budget.toml");
    std::fs::write(&file, text).unwrap();
    let out = dir.join("out");
    let o = plant(&[
        "simulate",
        "--scenario",
        file.to_str().unwrap(),
        "--controller",
        "mbd",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(
        s["budget_exits"].as_u64().unwrap() > 0,
        "the turn onset exits: {s}"
    );
    assert_eq!(s["qp_fallbacks"], 0, "an exit is not a failure");
    assert_eq!(
        s["constraint_violations"], 0,
        "the exit's command meets the limits"
    );
    assert!(s["qp_iterations_max"]["heading"].as_u64().unwrap() <= 4);
    assert!(s["waypoints_reached"].as_u64().unwrap() >= 1);
}
