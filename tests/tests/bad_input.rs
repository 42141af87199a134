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
    ];
    for (file, text, needle) in cases {
        let f = dir.join(file);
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
    let sc = plant::Scenario::load_str(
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
