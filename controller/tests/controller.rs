//! The assembled controller: status values instead of panics, the MBD predictor's first
//! element, and re-linearization at a speed change.

use controller::controller::MAX_SPEED_STEPS;
use controller::{
    BetaMode, ControllerConfig, GuidanceConfig, Measurement, MpcTuning, NoClock, PaperController, ParamSet,
    QpSettings, StepStatus, SurgeMethod, SurgeModelForm, VesselParams,
};

fn config(method: SurgeMethod) -> ControllerConfig<f64> {
    let mut waypoints = heapless::Vec::new();
    for w in [[0.0, 0.0], [15.0, 0.0], [75.0, 60.0]] {
        waypoints.push(w).unwrap();
    }
    let mut speed: heapless::Vec<[f64; 2], MAX_SPEED_STEPS> = heapless::Vec::new();
    speed.push([0.0, 0.8]).unwrap();
    speed.push([5.0, 0.6]).unwrap();
    ControllerConfig {
        params: VesselParams::named(ParamSet::Cs2),
        ts: 0.1,
        method,
        waypoints,
        speed,
        guidance: GuidanceConfig {
            delta: 8.0,
            switch_distance: 4.0,
            beta_mode: BetaMode::Adaptive,
            beta_time_constant: 5.0,
            adaptive_gain: 0.005,
        },
        heading: MpcTuning {
            q: 1.0,
            r: 1.0,
            tau_max: 1.0,
            dtau_max: 0.5,
        },
        surge: MpcTuning {
            q: 1.0,
            r: 1.0,
            tau_max: 5.0,
            dtau_max: 5.0,
        },
        surge_model: SurgeModelForm::Jacobian,
        qp: QpSettings::default(),
    }
}

fn meas(t: f64) -> Measurement<f64> {
    Measurement {
        t,
        x: 1.0,
        y: 0.5,
        psi: 0.1,
        u: 0.7,
        v: 0.05,
        r: 0.02,
    }
}

#[test]
fn non_finite_measurements_give_a_status_and_a_finite_rate_limited_command() {
    let mut c = PaperController::new(config(SurgeMethod::Mbd)).unwrap();
    let ok = c.step(&meas(0.0), &mut NoClock);
    assert_eq!(ok.status, StepStatus::Ok);
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut m = meas(0.1);
        m.v = bad;
        let prev = c.last_command();
        let o = c.step(&m, &mut NoClock);
        assert_eq!(o.status, StepStatus::InvalidMeasurement);
        assert!(o.command.tau_x.is_finite() && o.command.tau_z.is_finite());
        assert!(
            (o.command.tau_z - prev.tau_z).abs() <= 0.5 + 1e-12,
            "respects the rate limit"
        );
        assert!(o.command.tau_x.abs() <= prev.tau_x.abs() && o.command.tau_z.abs() <= prev.tau_z.abs());
    }
    // And the controller carries on afterwards.
    assert_eq!(c.step(&meas(0.2), &mut NoClock).status, StepStatus::Ok);
}

#[test]
fn mbd_first_added_resistance_is_the_measured_one() {
    let mut c = PaperController::new(config(SurgeMethod::Mbd)).unwrap();
    let m = meas(0.0);
    let o = c.step(&m, &mut NoClock);
    let a = c.surge_coefficients();
    let want = a.a4 * m.v * m.r + a.a5 * m.r * m.r;
    assert!((o.telemetry.pc - want).abs() < 1e-15, "step (2) of section 3.2");
    assert_eq!(c.added_resistance_plan()[0], o.telemetry.pc);
    // Steps (1), (3): the rest comes from the heading plan and differs from pc_k.
    assert!(c.added_resistance_plan()[1..]
        .iter()
        .any(|p| (p - want).abs() > 1e-6));
    let mut s = PaperController::new(config(SurgeMethod::Smpc)).unwrap();
    assert_eq!(s.step(&m, &mut NoClock).telemetry.pc, 0.0);
}

#[test]
fn speed_change_relinearizes_both_mpcs() {
    let mut c = PaperController::new(config(SurgeMethod::Mbd)).unwrap();
    assert_eq!(c.heading().operating_speed(), 0.8);
    let mut reconf = 0;
    for k in 0..80 {
        let o = c.step(&meas(k as f64 * 0.1), &mut NoClock);
        assert!(
            o.command.tau_x.abs() <= 5.0 && o.command.tau_z.abs() <= 1.0,
            "k {k}: {:?} {:?} {:?}",
            o.command,
            o.status,
            o.telemetry.heading_qp
        );
        reconf += o.telemetry.reconfigured as usize;
    }
    assert_eq!(reconf, 1, "exactly one re-linearization at t = 5 s");
    assert_eq!(c.heading().operating_speed(), 0.6);
    assert_eq!(c.surge().operating_speed(), 0.6);
}

#[test]
fn time_jumps_give_a_status_a_safe_command_and_a_restart() {
    let mut c = PaperController::new(config(SurgeMethod::Mbd)).unwrap();
    for k in 0..20 {
        assert_eq!(c.step(&meas(k as f64 * 0.1), &mut NoClock).status, StepStatus::Ok);
    }
    let before = c.last_command();
    // Backwards, repeated, and far ahead: each a TimeJump with a finite, rate-limited command.
    for t in [1.0, 1.0 + 1e-6, 60.0] {
        let o = c.step(&meas(t), &mut NoClock);
        assert_eq!(o.status, StepStatus::TimeJump, "t = {t}");
        assert!(o.command.tau_x.is_finite() && o.command.tau_z.is_finite());
        assert!(o.command.tau_z.abs() <= before.tau_z.abs() + 1e-12);
        assert!(
            c.heading().mpc().disturbance().iter().all(|d| *d == 0.0),
            "estimates reset"
        );
    }
    // From the new time base on, regular ticks are Ok again; a gap of a few samples is too.
    assert_eq!(c.step(&meas(60.1), &mut NoClock).status, StepStatus::Ok);
    assert_eq!(
        c.step(&meas(60.4), &mut NoClock).status,
        StepStatus::Ok,
        "three missed samples"
    );
}

#[test]
fn a_budget_of_one_change_per_tick_exits_within_the_limits_and_resumes_the_solve() {
    let mut cfg = config(SurgeMethod::Mbd);
    cfg.qp.max_iter = 1;
    let mut c = PaperController::new(cfg).unwrap();
    let (mut exits, mut optimal_after_exit) = (0, 0);
    let mut prev = controller::Command::<f64>::default();
    // A large heading error so the heading QP needs several active-set changes.
    for k in 0..50 {
        let mut m = meas(k as f64 * 0.1);
        m.psi = 2.5;
        let o = c.step(&m, &mut NoClock);
        let tm = &o.telemetry;
        assert!(tm.heading_qp.iterations <= 1, "tick {k}: within the budget");
        assert!(
            !tm.heading_fallback && !tm.surge_fallback,
            "tick {k}: a budget exit is not a failure"
        );
        // The exit's command meets the limits exactly (no slack), like an optimal one.
        assert!(o.command.tau_z.abs() <= 1.0 && (o.command.tau_z - prev.tau_z).abs() <= 0.5);
        assert!(o.command.tau_x.abs() <= 5.0);
        if tm.heading_budget_exit {
            exits += 1;
            assert_eq!(o.status, StepStatus::BudgetExit);
        } else if exits > 0 && tm.heading_qp.status == controller::QpStatus::Optimal {
            optimal_after_exit += 1;
        }
        prev = o.command;
    }
    assert!(
        exits > 1,
        "one change per tick must exit on a hard heading QP ({exits})"
    );
    // The working set is kept over an exit: one change a tick reaches the optimum.
    assert!(optimal_after_exit > 0, "the interrupted solve never completed");
}

#[test]
fn an_infeasible_heading_qp_falls_back_to_a_clamped_command() {
    use controller::heading::HeadingMpc;
    use controller::qp::QpStatus;
    use controller::{Vessel, VesselParams};
    let vessel = Vessel::new(VesselParams::<f64>::named(ParamSet::Cs2)).unwrap();
    let mut h = HeadingMpc::<f64, 70, 30>::new(QpSettings::default());
    let tuning = MpcTuning {
        q: 1.0,
        r: 1.0,
        tau_max: 1.0,
        dtau_max: 0.5,
    };
    assert_eq!(h.configure(&vessel, 0.8, 0.1, tuning), QpStatus::Optimal);
    // A previous tau_z of 1.8 cannot reach |tau_z| <= 1 with |dtau_z| <= 0.5: infeasible.
    let s = h.step(0.0, 0.0, 0.0, 0.3, 1.8);
    assert_eq!(s.qp.status, QpStatus::Infeasible);
    assert!(s.fallback);
    assert_eq!(s.tau, 1.0, "the fallback clamps to the magnitude limit");
    // A feasible previous input afterwards is solved normally again.
    let s = h.step(0.0, 0.0, 0.0, 0.3, 0.9);
    assert_eq!(s.qp.status, QpStatus::Optimal);
    assert!(!s.fallback);
}

#[test]
fn absurd_finite_measurements_are_refused_and_do_not_poison_later_ticks() {
    let mut c = PaperController::new(config(SurgeMethod::Mbd)).unwrap();
    assert_eq!(c.step(&meas(0.0), &mut NoClock).status, StepStatus::Ok);
    let mut m = meas(0.1);
    m.u = 1e300; // finite, absurd: would overflow the adaptive LOS integrator
    assert_eq!(c.step(&m, &mut NoClock).status, StepStatus::InvalidMeasurement);
    for k in 2..30 {
        let o = c.step(&meas(k as f64 * 0.1), &mut NoClock);
        assert_eq!(o.status, StepStatus::Ok, "tick {k} after the absurd one");
        assert!(o.telemetry.guidance.psi_d.is_finite());
    }
}

#[test]
fn a_refused_tick_reports_the_progress_along_the_path_not_leg_zero() {
    let mut c = PaperController::new(config(SurgeMethod::Mbd)).unwrap();
    // Past the switch point of the first leg (15 m north, switch 4 m before): leg 1.
    let mut m = meas(0.0);
    (m.x, m.y) = (12.0, 0.0);
    let o = c.step(&m, &mut NoClock);
    assert_eq!((o.telemetry.guidance.leg, o.telemetry.waypoints_reached), (1, 1));
    let mut bad = m;
    bad.t = 0.1;
    bad.u = f64::NAN;
    let o = c.step(&bad, &mut NoClock);
    assert_eq!(o.status, StepStatus::InvalidMeasurement);
    assert_eq!(o.telemetry.guidance.leg, 1);
    assert_eq!(o.telemetry.waypoints_reached, 1);
    assert_eq!(o.telemetry.u_d, 0.8, "the commanded speed at t = 0.1 s");
    // A time jump too.
    let mut late = m;
    late.t = 100.0;
    let o = c.step(&late, &mut NoClock);
    assert_eq!(o.status, StepStatus::TimeJump);
    assert_eq!((o.telemetry.guidance.leg, o.telemetry.waypoints_reached), (1, 1));
    assert_eq!(o.telemetry.u_d, 0.6);
}

#[test]
fn guidance_parameters_out_of_range_are_refused_naming_the_field() {
    use controller::{ConfigError, GuidanceError};
    type Edit = fn(&mut GuidanceConfig<f64>);
    let cases: [(Edit, &str); 6] = [
        (|g| g.delta = 0.0, "delta"),
        (|g| g.delta = f64::INFINITY, "delta"),
        (|g| g.switch_distance = -1.0, "switch_distance"),
        (|g| g.beta_time_constant = 0.0, "beta_time_constant"),
        (|g| g.adaptive_gain = f64::NAN, "adaptive_gain"),
        (|g| g.adaptive_gain = -0.1, "adaptive_gain"),
    ];
    for (edit, field) in cases {
        let mut cfg = config(SurgeMethod::Smpc);
        edit(&mut cfg.guidance);
        assert_eq!(
            PaperController::new(cfg).err(),
            Some(ConfigError::Guidance(GuidanceError::Parameter(field)))
        );
    }
}

#[test]
fn closed_sets_round_trip_through_their_names() {
    use controller::BetaMode as B;
    for m in SurgeMethod::ALL {
        assert_eq!(SurgeMethod::from_name(m.name()), Some(m));
    }
    for f in SurgeModelForm::ALL {
        assert_eq!(SurgeModelForm::from_name(f.name()), Some(f));
    }
    for b in B::ALL {
        assert_eq!(B::from_name(b.name()), Some(b));
    }
    for p in ParamSet::ALL {
        assert_eq!(ParamSet::from_name(p.name()), Some(p));
    }
    assert_eq!(SurgeMethod::from_name("MBD"), None, "names are exact");
}

#[test]
fn a_lookahead_whose_square_underflows_is_refused() {
    use controller::{ConfigError, GuidanceError};
    let mut cfg = config(SurgeMethod::Mbd);
    cfg.guidance.delta = 1e-200;
    assert_eq!(
        PaperController::new(cfg).err(),
        Some(ConfigError::Guidance(GuidanceError::Parameter("delta")))
    );
}

/// The heading model, factor and QP setup of a scheduled speed change are built ahead, a
/// slice per tick over the ticks before it, and the change then only adopts them: the ticks
/// that prepare are the ones just before the step, and the step's own tick re-linearizes.
#[test]
fn a_scheduled_speed_change_is_prepared_over_the_ticks_before_it() {
    use controller::controller::{FACTOR_ROWS_PER_TICK, PAPER_NP, PREPARE_AHEAD_TICKS};
    let mut c = PaperController::new(config(SurgeMethod::Mbd)).unwrap();
    let (mut preparing, mut reconf_at) = (Vec::new(), None);
    for k in 0..80 {
        let o = c.step(&meas(k as f64 * 0.1), &mut NoClock);
        if o.telemetry.prepared_ahead {
            preparing.push(k);
        }
        if o.telemetry.reconfigured {
            reconf_at = Some(k);
        }
    }
    // The step at t = 5 s is tick 50.
    assert_eq!(reconf_at, Some(50));
    // The model, the factor's slices, the setup's stages.
    let slices = 1 + PAPER_NP.div_ceil(FACTOR_ROWS_PER_TICK) + controller::qp::QpSetup::<f64, 30, 30>::STAGES;
    assert_eq!(preparing.len(), slices, "{preparing:?}");
    assert!(
        preparing
            .iter()
            .all(|&k| (50 - PREPARE_AHEAD_TICKS..50).contains(&k)),
        "{preparing:?}"
    );
}

/// A model prepared ahead in slices and one configured at once are the same bits: the same
/// factor, the same QP solution.
#[test]
fn preparing_ahead_gives_the_same_bits_as_configuring_at_once() {
    use controller::heading::HeadingMpc;
    use controller::{MpcTuning, QpSettings, Vessel};
    let vessel = Vessel::new(VesselParams::<f64>::named(ParamSet::Cs2)).unwrap();
    let tuning = MpcTuning {
        q: 1.0,
        r: 1.0,
        tau_max: 1.0,
        dtau_max: 0.5,
    };
    let fresh = || {
        let mut h = HeadingMpc::<f64, 70, 30>::new(QpSettings::default());
        assert_eq!(
            h.configure(&vessel, 0.8, 0.1, tuning),
            controller::QpStatus::Optimal
        );
        h
    };
    let (mut at_once, mut ahead) = (fresh(), fresh());
    assert_eq!(
        at_once.configure(&vessel, 0.6, 0.1, tuning),
        controller::QpStatus::Optimal
    );
    ahead.prepare(&vessel, 0.6, 0.1, tuning);
    while !ahead.advance(7) {
        // Meanwhile the old model keeps running.
        assert_eq!(ahead.operating_speed(), 0.8);
    }
    assert_eq!(
        ahead.configure(&vessel, 0.6, 0.1, tuning),
        controller::QpStatus::Optimal
    );
    let (mut r1, mut r2) = ([[0.0; 30]; 30], [[0.0; 30]; 30]);
    at_once.mpc().hessian_factor_into(&mut r1);
    ahead.mpc().hessian_factor_into(&mut r2);
    assert_eq!(r1, r2);
    let a = at_once.step(0.05, 0.02, 0.1, 0.9, 0.3);
    let b = ahead.step(0.05, 0.02, 0.1, 0.9, 0.3);
    assert_eq!(a.tau.to_bits(), b.tau.to_bits());
    assert_eq!(at_once.mpc().plan(), ahead.mpc().plan());
    assert!(a.qp.iterations > 0, "a constrained solve: {:?}", a.qp);
}
