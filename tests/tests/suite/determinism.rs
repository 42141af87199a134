//! The same scenario and seed give byte-identical trajectory.csv twice.

use tests::{plant_bin, scratch};

#[test]
fn same_scenario_and_seed_give_identical_bytes() {
    let dir = scratch("determinism");
    let mut outputs = Vec::new();
    for run in ["a", "b"] {
        let out = dir.join(run);
        let st = std::process::Command::new(plant_bin())
            .args([
                "simulate",
                "--scenario",
                "paper-dist1",
                "--controller",
                "mbd",
                "--seed",
                "7",
                "--out",
            ])
            .arg(&out)
            .status()
            .unwrap();
        assert!(st.success());
        outputs.push(std::fs::read(out.join("trajectory.csv")).unwrap());
    }
    assert!(outputs[0].len() > 100_000, "a full 400 s trajectory");
    assert!(
        outputs[0] == outputs[1],
        "trajectory.csv differs between two identical runs"
    );

    // A different seed changes the noise, so the bytes must differ.
    let out = dir.join("c");
    let st = std::process::Command::new(plant_bin())
        .args([
            "simulate",
            "--scenario",
            "paper-dist1",
            "--controller",
            "mbd",
            "--seed",
            "8",
            "--out",
        ])
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    assert!(
        std::fs::read(out.join("trajectory.csv")).unwrap() != outputs[0],
        "the seed has no effect"
    );
}

#[test]
fn trajectory_header_is_exactly_the_design() {
    let out = scratch("header");
    let st = std::process::Command::new(plant_bin())
        .args(["simulate", "--scenario", "paper", "--controller", "smpc", "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    let text = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let header = text.lines().next().unwrap();
    assert_eq!(
        header,
        "t,x,y,psi,u,v,r,tau_x,tau_z,psi_d,u_d,y_e,leg,pc,qp_iter_heading,qp_iter_surge"
    );
    assert_eq!(text.lines().count(), 4001, "header plus 4000 ticks");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "scenario",
        "controller",
        "precision",
        "ticks",
        "waypoints_reached",
        "waypoints_total",
        "loops",
        "path_kept",
        "speed_dip_per_turn",
        "speed_dip_max",
        "speed_overshoot_per_turn",
        "speed_overshoot_max",
        "speed_rmse",
        "cross_track_rmse",
        "cross_track_overshoot_after_turn",
        "cross_track_overshoot_max",
        "cross_track_final",
        "heading_rmse",
        "constraint_violations",
        "refused_measurements",
        "qp_iterations_max",
    ] {
        assert!(summary.get(key).is_some(), "summary.json lacks {key}");
    }
    assert_eq!(summary["ticks"], 4000);
    assert!(summary["qp_iterations_max"]["heading"].is_u64());
}
