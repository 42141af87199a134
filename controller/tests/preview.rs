//! The heading MPC's preview of the next leg (`guidance.preview`, not in the paper): the
//! reference steps at the predicted switch; beyond the horizon it is the held reference of
//! eq (16), bit for bit.

use controller::heading::HeadingMpc;
use controller::selftest::paper_config;
use controller::{
    ControllerKind, Measurement, NoClock, PaperController, ParamSet, QpSettings, Vessel, VesselParams,
};

fn mpc() -> HeadingMpc<f64, 70, 30> {
    let vessel = Vessel::new(VesselParams::<f64>::named(ParamSet::Cs2)).unwrap();
    let tuning = paper_config::<f64>(ControllerKind::Mbd).heading;
    let mut h = HeadingMpc::new(QpSettings::default());
    assert_eq!(
        h.configure(&vessel, 0.8, 0.1, tuning),
        controller::QpStatus::Optimal
    );
    h
}

#[test]
fn a_switch_beyond_the_horizon_is_the_held_reference_bit_for_bit() {
    for ticks in [71, 72, 10_000, usize::MAX] {
        let (mut held, mut previewed) = (mpc(), mpc());
        for k in 0..5 {
            let psi = 0.01 * k as f64;
            let a = held.step(0.01, 0.002, psi, 0.3, 0.1);
            let b = previewed.step_with_preview(0.01, 0.002, psi, 0.3, (ticks, 1.6), 0.1);
            assert_eq!(a.tau.to_bits(), b.tau.to_bits(), "ticks {ticks}");
        }
        assert_eq!(held.mpc().plan(), previewed.mpc().plan());
    }
}

#[test]
fn a_switch_now_is_the_next_legs_reference_and_one_ahead_turns_earlier() {
    // Switching at the first predicted heading: the whole horizon on the next leg's
    // heading, as if psi_d were already that (to rounding: the step is added, not assigned).
    let (mut now, mut next_leg) = (mpc(), mpc());
    let a = now.step_with_preview(0.0, 0.0, 0.0, 0.0, (1, 0.8), 0.0);
    let b = next_leg.step(0.0, 0.0, 0.0, 0.8, 0.0);
    assert!((a.tau - b.tau).abs() < 1e-9, "{} {}", a.tau, b.tau);
    // The step is added to the wrapped reference: from psi_d = 3.0 by +0.28 rad.
    let (mut wrap, mut short) = (mpc(), mpc());
    let w = wrap.step_with_preview(0.0, 0.0, 3.0, 3.0, (1, 0.28), 0.0);
    let s = short.step(0.0, 0.0, 3.0, 3.28, 0.0);
    assert!((w.tau - s.tau).abs() < 1e-9, "{} {}", w.tau, s.tau);
    // A turn to port 2 s ahead (20 ticks, within the 7 s horizon): the MPC starts turning
    // now, toward it (a negative yaw moment command: tau_z > 0 turns to port, B's yaw arm is
    // negative), but less than for a turn at once.
    let (mut ahead, mut straight) = (mpc(), mpc());
    let early = ahead.step_with_preview(0.0, 0.0, 0.0, 0.0, (20, -0.8), 0.0);
    let held = straight.step(0.0, 0.0, 0.0, 0.0, 0.0);
    let mut at_once = mpc();
    let full = at_once.step(0.0, 0.0, 0.0, -0.8, 0.0);
    assert_eq!(held.tau, 0.0, "on the line, nothing to do");
    assert!(
        early.tau != 0.0 && early.tau.signum() == full.tau.signum(),
        "{} {}",
        early.tau,
        full.tau
    );
    assert!(early.tau.abs() <= full.tau.abs(), "{} {}", early.tau, full.tau);
}

#[test]
fn the_controller_previews_only_when_asked_and_turns_before_the_switch() {
    let mut cfg = paper_config::<f64>(ControllerKind::Mbd);
    let (mut off, mut on) = (PaperController::new(cfg.clone()).unwrap(), {
        cfg.guidance.preview = true;
        PaperController::new(cfg).unwrap()
    });
    // On the first leg, the switch far beyond the horizon: the same commands, bit for bit.
    let m = |t: f64, x: f64| Measurement {
        t,
        x,
        u: 0.8,
        ..Measurement::default()
    };
    let a = off.step(&m(0.0, 1.0), &mut NoClock);
    let b = on.step(&m(0.0, 1.0), &mut NoClock);
    assert_eq!(a.command.tau_z.to_bits(), b.command.tau_z.to_bits());
    // A second before the switch point of the first way-point: only the preview turns.
    let wp = off.guidance().waypoints()[1];
    let leg = off.guidance().waypoints()[0];
    let len = ((wp[0] - leg[0]).powi(2) + (wp[1] - leg[1]).powi(2)).sqrt();
    let gamma = (wp[1] - leg[1]).atan2(wp[0] - leg[0]);
    let along = len - off.config().guidance.switch_distance - 0.8;
    let at = |t: f64| Measurement {
        t,
        x: leg[0] + along * gamma.cos(),
        y: leg[1] + along * gamma.sin(),
        psi: gamma,
        u: 0.8,
        ..Measurement::default()
    };
    let a = off.step(&at(0.1), &mut NoClock);
    let b = on.step(&at(0.1), &mut NoClock);
    assert_eq!(a.telemetry.guidance.leg, 0);
    assert!(
        a.command.tau_z.abs() < 1e-6,
        "held: on the line, {}",
        a.command.tau_z
    );
    assert!(
        b.command.tau_z.abs() > 1e-3,
        "previewed: turning ahead, {}",
        b.command.tau_z
    );
}
