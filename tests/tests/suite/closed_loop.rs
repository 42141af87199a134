//! The closed loop beyond the built-ins' own runs (those are in builtins.rs): MBD's
//! added-resistance prediction in the turns, and the heading preview of the next leg.

use controller::ControllerKind;
use plant_sim::metrics::{summarize, Summary};
use plant_sim::{simulate, Precision, Scenario, SimOptions};

fn run(name: &str, method: ControllerKind) -> Summary {
    run_scenario(&Scenario::builtin(name).expect("built-in scenario"), method)
}

fn run_scenario(sc: &Scenario, method: ControllerKind) -> Summary {
    let name = &sc.name;
    let res = simulate(
        sc,
        SimOptions {
            method,
            precision: Precision::F64,
            ..SimOptions::default()
        },
    )
    .expect("simulation runs");
    let label = method.name();
    let s = summarize(sc, label, "f64", &res, false);
    eprintln!(
        "{name} {label}: reached {} dips {:?} overshoots {:?} y_e end-of-leg {:?} violations {} qp max {:?}",
        s.waypoints_reached,
        s.speed_dip_per_turn,
        s.speed_overshoot_per_turn,
        s.cross_track_end_of_leg,
        s.constraint_violations,
        s.qp_iterations_max
    );
    s
}

/// MBD feeds the predicted added resistance forward: it must differ from SMPC and its pc
/// must be negative (a deceleration) in turns and zero on straight, settled legs.
#[test]
fn mbd_predicts_added_resistance_in_turns() {
    let sc = Scenario::builtin("paper").unwrap();
    let res = simulate(
        &sc,
        SimOptions {
            method: ControllerKind::Mbd,
            precision: Precision::F64,
            ..SimOptions::default()
        },
    )
    .unwrap();
    let min_pc = res.rows.iter().map(|r| r.pc).fold(f64::INFINITY, f64::min);
    assert!(min_pc < -0.01, "pc in turns: min {min_pc}");
    let early = res.rows.iter().find(|r| r.t == 5.0).unwrap();
    assert!(
        early.pc.abs() < 1e-9,
        "pc on the straight first leg: {}",
        early.pc
    );
    let smpc = simulate(
        &sc,
        SimOptions {
            method: ControllerKind::Smpc,
            precision: Precision::F64,
            ..SimOptions::default()
        },
    )
    .unwrap();
    assert!(smpc.rows.iter().all(|r| r.pc == 0.0), "SMPC has no pc");
    let differs = res
        .rows
        .iter()
        .zip(&smpc.rows)
        .any(|(a, b)| (a.tau_x - b.tau_x).abs() > 1e-3);
    assert!(differs, "MBD and SMPC give the same surge force");
}

/// The heading preview of the next leg (`guidance.preview`, not the paper's formulation):
/// on the sharp turns every path is kept, with fewer working-set changes at the turn onsets
/// than the held reference needs, and on `sharp-table1` SMPC, which circles its first
/// way-point with the held reference, keeps the path too.
#[test]
fn the_heading_preview_keeps_every_path_with_fewer_changes_at_the_turns() {
    for name in ["sharp", "sharp-table1"] {
        for method in [ControllerKind::Smpc, ControllerKind::Mbd] {
            let held = run(name, method);
            let mut sc = Scenario::builtin(name).expect("built-in");
            sc.guidance.preview = true;
            let previewed = run_scenario(&sc, method);
            // Not the end-of-leg cross-track bound of `assert_follows_path`: a previewed turn
            // starts before the switch point, off the leg by design.
            assert_eq!(previewed.waypoints_reached, sc.waypoints.len() - 1, "{name}");
            assert_eq!(previewed.constraint_violations, 0, "{name}");
            assert_eq!(previewed.qp_fallbacks, 0, "{name}");
            assert_eq!(previewed.loops, 0, "{name}: no loop");
            assert!(
                previewed.qp_iterations_max.heading < held.qp_iterations_max.heading,
                "{name} {method:?}: {:?} against {:?}",
                previewed.qp_iterations_max,
                held.qp_iterations_max
            );
        }
    }
}
