//! Guidance, eqs (7) and (12): cross-track sign, atan2 on every quadrant, leg switching,
//! and the way-point bookkeeping.

use controller::guidance::{BetaMode, Guidance, GuidanceConfig, GuidanceError};
use controller::real::wrap_angle;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

fn cfg(beta: BetaMode) -> GuidanceConfig<f64> {
    GuidanceConfig {
        delta: 8.0,
        switch_distance: 4.0,
        beta_mode: beta,
        beta_time_constant: 5.0,
        adaptive_gain: 0.005,
        preview: false,
    }
}

#[test]
fn cross_track_sign_and_los_heading() {
    // A leg due north; the vessel 2 m east of it (to starboard): y_e = +2, steer to port.
    let mut g = Guidance::new(cfg(BetaMode::Zero), &[[0.0, 0.0], [100.0, 0.0]], 0.1).unwrap();
    let o = g.step(10.0, 2.0, 1.0, 0.0);
    assert!((o.y_e - 2.0).abs() < 1e-12);
    assert!((o.x_e - 10.0).abs() < 1e-12);
    assert!((o.psi_d - (-(2.0f64 / 8.0).atan())).abs() < 1e-12);
}

#[test]
fn path_angle_uses_atan2_on_south_and_west_legs() {
    for (end, gamma) in [
        ([0.0, 50.0], FRAC_PI_2),   // east
        ([-50.0, 0.0], PI),         // south
        ([0.0, -50.0], -FRAC_PI_2), // west
        ([-50.0, -50.0], -3.0 * FRAC_PI_4),
    ] {
        let mut g = Guidance::new(cfg(BetaMode::Zero), &[[0.0, 0.0], end], 0.1).unwrap();
        let o = g.step(0.0, 0.0, 1.0, 0.0);
        assert!(
            wrap_angle(o.gamma_p - gamma).abs() < 1e-12,
            "leg to {end:?}: {}",
            o.gamma_p
        );
        assert!(wrap_angle(o.psi_d - gamma).abs() < 1e-12);
    }
}

#[test]
fn legs_switch_within_the_switch_distance_and_the_last_point_counts() {
    let wps = [[0.0, 0.0], [20.0, 0.0], [20.0, 20.0]];
    let mut g = Guidance::new(cfg(BetaMode::Zero), &wps, 0.1).unwrap();
    assert_eq!(g.step(15.9, 0.0, 1.0, 0.0).leg, 0, "4.1 m left: stay");
    assert_eq!(g.waypoints_reached(), 0);
    let o = g.step(16.1, 0.0, 1.0, 0.0);
    assert_eq!(o.leg, 1, "3.9 m left: switch");
    assert_eq!(g.waypoints_reached(), 1);
    // On the final leg: reaching it counts once, and the leg is held afterwards.
    g.step(20.0, 17.0, 1.0, 0.0);
    assert_eq!(g.waypoints_reached(), 2);
    let o = g.step(20.0, 40.0, 1.0, 0.0);
    assert_eq!(o.leg, 1);
    assert_eq!(g.waypoints_reached(), 2, "counted once");
}

#[test]
fn bad_waypoint_lists_are_refused() {
    let c = cfg(BetaMode::Zero);
    assert_eq!(
        Guidance::new(c, &[[0.0, 0.0]], 0.1).err(),
        Some(GuidanceError::TooFewWaypoints)
    );
    assert_eq!(
        Guidance::new(c, &[[0.0, 0.0], [1.0, 1.0], [1.0, 1.0]], 0.1).err(),
        Some(GuidanceError::ZeroLengthLeg { index: 1 })
    );
    let many: Vec<[f64; 2]> = (0..40).map(|i| [i as f64, 0.0]).collect();
    assert_eq!(
        Guidance::new(c, &many, 0.1).err(),
        Some(GuidanceError::TooManyWaypoints)
    );
    assert_eq!(
        Guidance::new(c, &[[0.0, f64::NAN], [1.0, 0.0]], 0.1).err(),
        Some(GuidanceError::NonFinite)
    );
}

#[test]
fn beta_modes() {
    let wps = [[0.0, 0.0], [100.0, 0.0]];
    let (u, v): (f64, f64) = (0.8, 0.1);
    let measured = v.atan2(u);
    let mut g = Guidance::new(cfg(BetaMode::Measured), &wps, 0.1).unwrap();
    assert!((g.step(0.0, 0.0, u, v).beta - measured).abs() < 1e-15);
    let mut g = Guidance::new(cfg(BetaMode::Filtered), &wps, 0.1).unwrap();
    let first = g.step(0.0, 0.0, u, v).beta;
    assert!(
        first > 0.0 && first < 0.05 * measured,
        "a 5 s filter moves 2 % per tick: {first}"
    );
    for _ in 0..1000 {
        g.step(0.0, 0.0, u, v);
    }
    assert!(
        (g.step(0.0, 0.0, u, v).beta - measured).abs() < 1e-6,
        "converges to the measured beta"
    );
    // Adaptive: a standing cross-track error integrates into beta_hat, sign of y_e.
    let mut g = Guidance::new(cfg(BetaMode::Adaptive), &wps, 0.1).unwrap();
    let b1 = g.step(0.0, 1.0, u, 0.0).beta;
    let b2 = g.step(0.0, 1.0, u, 0.0).beta;
    assert!(b1 > 0.0 && b2 > b1);
}

#[test]
fn wrap_angle_range() {
    for a in [-10.0, -PI, -3.0, 0.0, 3.0, PI, 10.0, 7.0 * PI] {
        let w = wrap_angle(a);
        assert!(w > -PI && w <= PI, "{a} -> {w}");
        assert!(
            ((a - w) / (2.0 * PI)).fract().abs() < 1e-12
                || ((a - w) / (2.0 * PI)).fract().abs() > 1.0 - 1e-12
        );
    }
}

/// The preview of the next leg (`guidance.preview`): the time to the switch at the
/// vessel's speed and the LOS heading of eq (12) on the next leg at the switch point, from
/// the geometry alone.
#[test]
fn the_preview_predicts_the_switch_time_and_the_next_legs_heading() {
    // North 100 m, then east 100 m, then north again; R = 4, Delta = 8, no beta.
    let wps = [[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [200.0, 100.0]];
    let mut g = Guidance::new(cfg(BetaMode::Zero), &wps, 0.1).unwrap();
    let out = g.step(50.0, 2.0, 1.0, 0.0);
    assert_eq!(out.leg, 0);
    let (time, step) = g.preview(&out, 2.0).unwrap();
    // (L - R - x_e) / U = (100 - 4 - 50) / 2.
    assert!((time - 23.0).abs() < 1e-12, "{time}");
    // The switch point (96, 0) is 4 m west of the east leg: y_e = +4, psi_d' = pi/2 - atan(4/8);
    // this tick's psi_d = -atan(2/8).
    let expected = (FRAC_PI_2 - 0.5f64.atan()) - (-(0.25f64).atan());
    assert!((step - expected).abs() < 1e-12, "{step}");
    assert!((out.psi_d + 0.25f64.atan()).abs() < 1e-12);
    // Just before the switch point: half a metre at 1 m/s.
    let out = g.step(95.5, 0.0, 1.0, 0.0);
    assert_eq!(out.leg, 0);
    assert!((g.preview(&out, 1.0).unwrap().0 - 0.5).abs() < 1e-12);
    // No preview at (almost) no speed, nor on the final leg.
    assert_eq!(g.preview(&out, 0.0), None);
    assert_eq!(g.preview(&out, f64::NAN), None);
    let out = g.step(150.0, 100.0, 1.0, 0.0);
    assert_eq!(out.leg, 2);
    assert_eq!(g.preview(&out, 1.0), None);
}

/// A U-turn's previewed step keeps its direction whatever the sign of a small psi_d (it is
/// taken within half a turn of the path's own turn, +pi): wrapping the step alone flipped it
/// between +pi and -pi from one tick to the next.
#[test]
fn a_u_turns_preview_keeps_its_direction() {
    let wps = [[0.0, 0.0], [60.0, 0.0], [0.0, 0.0], [60.0, 0.0]];
    let mut steps = Vec::new();
    for y in [-0.01, -0.0001, 0.0, 0.0001, 0.01] {
        let mut g = Guidance::new(cfg(BetaMode::Zero), &wps, 0.1).unwrap();
        let out = g.step(40.0, y, 1.0, 0.0);
        assert_eq!(out.leg, 0);
        let (_, step) = g.preview(&out, 1.0).unwrap();
        steps.push(step);
    }
    for s in &steps {
        assert!(*s > 0.0 && *s < 2.0 * PI, "one direction: {steps:?}");
        assert!((*s - PI).abs() < 0.6, "about half a turn: {steps:?}");
    }
}
