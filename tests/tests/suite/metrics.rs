//! The metrics that say whether a run kept its path: loops, the cross-track overshoot after a
//! turn, RMS values of runs shorter than their window. Synthetic rows with a known answer,
//! and closed-loop runs where the answer is visible in the trajectory.

use plant_sim::metrics::loops;
use plant_sim::Row;
use std::f64::consts::PI;
use tests::{plant_bin, scratch};

/// Rows at 10 Hz from (leg, psi, y_e) samples.
fn rows(samples: &[(usize, f64, f64)]) -> Vec<Row> {
    samples
        .iter()
        .enumerate()
        .map(|(k, &(leg, psi, y_e))| Row {
            t: k as f64 * 0.1,
            leg,
            psi,
            y_e,
            u: 0.8,
            u_d: 0.8,
            ..Row::default()
        })
        .collect()
}

/// A heading that goes from `from` to `to` in `n` equal steps on `leg`.
fn sweep(leg: usize, from: f64, to: f64, n: usize) -> Vec<(usize, f64, f64)> {
    (0..=n)
        .map(|i| (leg, from + (to - from) * i as f64 / n as f64, 0.0))
        .collect()
}

/// North, then east: a 90 deg turn to starboard at (15, 0).
const RIGHT_ANGLE: [[f64; 2]; 3] = [[0.0, 0.0], [15.0, 0.0], [15.0, 100.0]];

#[test]
fn a_normal_turn_is_no_loop_and_each_extra_circle_is_one() {
    // Leg 0 heads north (gamma 0), leg 1 east (gamma pi/2).
    let mut turn = sweep(0, 0.0, 0.0, 20);
    turn.extend(sweep(1, 0.0, PI / 2.0 + 0.2, 40)); // with a 0.2 rad overshoot
    turn.extend(sweep(1, PI / 2.0 + 0.2, PI / 2.0, 20));
    assert_eq!(loops(&RIGHT_ANGLE, &rows(&turn)), 0);
    for circles in 1..=3 {
        let mut r = sweep(0, 0.0, 0.0, 20);
        // Turn to the new leg the long way round `circles` times over.
        let end = PI / 2.0 + 2.0 * PI * circles as f64;
        r.extend(sweep(1, 0.0, end, 200));
        assert_eq!(loops(&RIGHT_ANGLE, &rows(&r)), circles, "{circles} circles");
        // ... and to port: the long way to the new leg (270 deg, a sweep of less than a
        // circle) plus `circles` full circles.
        let mut r = sweep(0, 0.0, 0.0, 20);
        r.extend(sweep(1, 0.0, PI / 2.0 - 2.0 * PI * (circles + 1) as f64, 200));
        assert_eq!(
            loops(&RIGHT_ANGLE, &rows(&r)),
            circles,
            "{circles} circles to port"
        );
    }
    // Most of a circle is not a loop: 270 deg to port to reach the leg is the long way
    // round, not a full turn.
    let mut r = sweep(0, 0.0, 0.0, 20);
    r.extend(sweep(1, 0.0, PI / 2.0 - 2.0 * PI, 100));
    assert_eq!(loops(&RIGHT_ANGLE, &rows(&r)), 0);
}

#[test]
fn a_u_turn_taken_either_way_round_is_no_loop() {
    let path = [[0.0, 0.0], [20.0, 0.0], [0.0, 0.0001]];
    for end in [PI, -PI] {
        let mut r = sweep(0, 0.0, 0.0, 10);
        r.extend(sweep(1, 0.0, end, 60));
        assert_eq!(loops(&path, &rows(&r)), 0, "U-turn to {end}");
    }
}

#[test]
fn a_heading_wound_up_by_earlier_turns_is_no_loop() {
    // psi is continuous in the plant, so after a few turns it is far from (-pi, pi].
    let mut r = sweep(0, 8.0 * PI, 8.0 * PI, 20);
    r.extend(sweep(1, 8.0 * PI, 8.5 * PI, 40));
    assert_eq!(loops(&RIGHT_ANGLE, &rows(&r)), 0);
}

fn simulate(dir: &std::path::Path, toml: &str, controller: &str) -> (serde_json::Value, String) {
    let file = dir.join("scenario.toml");
    std::fs::write(&file, toml).unwrap();
    let out = dir.join(controller);
    let o = std::process::Command::new(plant_bin())
        .args(["simulate", "--scenario"])
        .arg(&file)
        .args(["--controller", controller, "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    (summary, String::from_utf8_lossy(&o.stdout).into_owned())
}

#[test]
fn a_run_that_circles_a_waypoint_is_not_reported_as_keeping_the_path() {
    // A 174 deg turn at WP1: SMPC circles it again and again; MBD makes the turn.
    let dir = scratch("metrics-loops");
    let toml = "name = \"hairpin\"\nduration = 200.0\nwaypoints = [[0.0, 0.0], [50.0, 0.0], [0.0, 5.0]]\nspeed = [[0.0, 0.8]]\n";
    let (smpc, stdout) = simulate(&dir, toml, "smpc");
    assert!(smpc["loops"].as_u64().unwrap() >= 1, "{smpc}");
    assert_eq!(smpc["path_kept"], false);
    assert!(stdout.contains("not kept"), "{stdout}");
    let (mbd, stdout) = simulate(&dir, toml, "mbd");
    assert_eq!(mbd["loops"], 0, "{mbd}");
    assert_eq!(mbd["path_kept"], true);
    assert!(!stdout.contains("not kept"), "{stdout}");
}

#[test]
fn cross_track_overshoot_is_the_excursion_past_the_new_leg_not_the_jump_at_the_switch() {
    // Synthetic: the switch leaves the vessel 3 m to one side of the new leg; it crosses
    // to 0.4 m on the far side and settles.
    let mut samples: Vec<(usize, f64, f64)> = (0..20).map(|_| (0, 0.0, 0.0)).collect();
    let path: Vec<f64> = (0..=100)
        .map(|i| {
            let s = i as f64 / 100.0;
            3.0 * (1.0 - s) - 3.4 * (PI * s).sin().powi(2) * s
        })
        .collect();
    samples.extend(path.iter().map(|&y| (1, 0.0, y)));
    let far = path.iter().copied().fold(0.0f64, |m, y| m.max(-y));
    // The metrics are the plant's, from the true position: put each sample where its y_e is
    // (north along leg 0 short of its switch at x = 11, then east along leg 1 where
    // y_e = 15 - x).
    let mut rows = rows(&samples);
    for (k, r) in rows.iter_mut().enumerate() {
        if r.leg == 0 {
            r.x = 0.5 * k as f64;
        } else {
            r.x = 15.0 - r.y_e;
            r.y = 1.0 + 0.5 * (k - 20) as f64;
        }
    }
    let result = plant_sim::SimResult {
        rows,
        final_state: Default::default(),
        waypoints_reached: 1,
        qp_fallbacks: 0,
        budget_exits: 0,
        qp_not_optimal: 0,
        invalid_measurements: 0,
        timing: Default::default(),
        failure: None,
        stopped: None,
        faults_applied: Vec::new(),
    };
    let mut sc = plant_sim::Scenario::builtin("paper").unwrap();
    sc.waypoints = RIGHT_ANGLE.to_vec();
    let s = plant_sim::metrics::summarize(&sc, "x", "f64", &result, false);
    assert_eq!(s.cross_track_overshoot_after_turn.len(), 1);
    assert!((s.cross_track_overshoot_after_turn[0] - far).abs() < 1e-12);
    assert!(far > 0.3 && far < 3.0, "{far}");

    // Closed loop on `paper`: the overshoot is a fraction of the jump at the switch.
    let dir = scratch("metrics-overshoot");
    let (paper, _) = simulate(
        &dir,
        &plant_sim::Scenario::builtin("paper").unwrap().to_toml(),
        "mbd",
    );
    let traj = std::fs::read_to_string(dir.join("mbd/trajectory.csv")).unwrap();
    let ye: Vec<(usize, f64)> = traj
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[12].parse().unwrap(), f[11].parse().unwrap())
        })
        .collect();
    let jumps: Vec<f64> = (1..ye.len())
        .filter(|&k| ye[k].0 != ye[k - 1].0)
        .map(|k| ye[k].1.abs())
        .collect();
    let over: Vec<f64> = paper["cross_track_overshoot_after_turn"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(over.len(), 3);
    for (o, j) in over.iter().zip(&jumps) {
        assert!(*o > 0.0 && *o < 0.5 * j, "overshoot {o} against the jump {j}");
    }
}

#[test]
fn rms_of_a_run_shorter_than_its_window_is_null() {
    let dir = scratch("metrics-short");
    let (s, stdout) = simulate(
        &dir,
        "name = \"short\"\nduration = 5.0\nwaypoints = [[0.0, 0.0], [20.0, 0.0]]\nspeed = [[0.0, 0.8]]\n",
        "mbd",
    );
    for key in ["speed_rmse", "cross_track_rmse", "heading_rmse"] {
        assert!(s[key].is_null(), "{key} = {}", s[key]);
    }
    assert!(stdout.contains("n/a"), "{stdout}");
}

#[test]
fn the_plant_s_own_path_agrees_with_the_f64_guidance_to_the_bit_on_unfaulted_runs() {
    // The plant judges the path from the true state with its own tracker; on a run without
    // faults an f64 controller's guidance, fed that same state, must give the same legs and
    // cross-track errors bit for bit (so the metrics did not move when they became the
    // plant's), and an f32 one the same legs.
    use controller::ControllerKind;
    use plant_sim::{metrics::plant_view, simulate, Precision, Scenario, SimOptions};
    for name in ["paper", "sharp", "sharp-dist1"] {
        let sc = Scenario::builtin(name).unwrap();
        for (method, precision) in [
            (ControllerKind::Mbd, Precision::F64),
            (ControllerKind::Smpc, Precision::F64),
            (ControllerKind::Mbd, Precision::F32),
        ] {
            let run = simulate(
                &sc,
                SimOptions {
                    method,
                    precision,
                    ..SimOptions::default()
                },
            )
            .unwrap();
            let mine = plant_view(&sc, &run.rows);
            let mut leg_differs = 0;
            for (a, b) in run.rows.iter().zip(&mine) {
                if precision == Precision::F64 {
                    assert_eq!(
                        (a.leg, a.y_e.to_bits()),
                        (b.leg, b.y_e.to_bits()),
                        "{name} {method:?} t = {}",
                        a.t
                    );
                    assert_eq!(a.u_d, b.u_d, "{name} t = {}", a.t);
                } else {
                    leg_differs += usize::from(a.leg != b.leg);
                    assert!(
                        (a.y_e - b.y_e).abs() < 1e-3 || a.leg != b.leg,
                        "{name} f32 t = {}",
                        a.t
                    );
                }
            }
            // f32's switch may fall a tick apart from f64's at a way-point.
            assert!(leg_differs <= 4, "{name} f32: {leg_differs} ticks on another leg");
            assert_eq!(
                run.waypoints_reached,
                mine.last().map_or(0, |_| sc.waypoints.len() - 1),
                "{name}"
            );
        }
    }
}
