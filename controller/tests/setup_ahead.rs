//! A QP setup built beside the one in use, a stage at a time, and swapped in
//! (`QpSetup`, `ActiveSetQp::adopt_setup_warm`): the same bits as the setup made at once, and
//! an unfinished or refused one never adopted.

use controller::heading::HeadingMpc;
use controller::qp::{
    ActiveSetQp, QpData, QpSettings, QpSetup, QpStatus, RowStructure, SetupError, SetupStage, Start,
};
use controller::selftest::paper_config;
use controller::{
    ControllerKind, Measurement, MpcTuning, NoClock, PaperController, ParamSet, Vessel, VesselParams,
};

const N: usize = 30;

/// f, lb, ub, lbA, ubA of a QP.
type Data = ([f64; N], [f64; N], [f64; N], [f64; N], [f64; N]);

/// A turn's heading QP (the MPC's Hessian factor at 0.8 m/s, its data) and the factor of
/// another operating point (0.4 m/s).
fn turn() -> ([[f64; N]; N], [[f64; N]; N], Data) {
    let mut c = PaperController::<f64>::new(paper_config(ControllerKind::Mbd)).unwrap();
    c.step(
        &Measurement {
            u: 0.8,
            psi: 2.5,
            ..Measurement::default()
        },
        &mut NoClock,
    );
    let mpc = c.heading().expect("decoupled").mpc();
    let mut r = [[0.0; N]; N];
    mpc.hessian_factor_into(&mut r);
    let (lb, ub, lba, uba) = mpc.bounds();
    let data = (*mpc.linear_term(), lb, ub, lba, uba);
    let vessel = Vessel::new(VesselParams::<f64>::named(ParamSet::Cs2)).unwrap();
    let mut other = HeadingMpc::<f64, 70, N>::new(QpSettings::default());
    assert_eq!(
        other.configure(&vessel, 0.4, 0.1, mpc.tuning().to_owned()),
        QpStatus::Optimal
    );
    let mut r2 = [[0.0; N]; N];
    other.mpc().hessian_factor_into(&mut r2);
    (r, r2, data)
}

/// The solver after a solve of the turn on factor `r` (a large working set to carry).
fn solved_on(r: &[[f64; N]; N], d: &Data) -> ActiveSetQp<f64, N, N> {
    let mut q = ActiveSetQp::new(QpSettings::default());
    assert_eq!(q.setup_factored_cumulative(|out| *out = *r), Ok(()));
    let info = q.solve(
        &QpData {
            f: &d.0,
            lb: &d.1,
            ub: &d.2,
            lba: &d.3,
            uba: &d.4,
        },
        Start::Cold,
    );
    assert_eq!(info.status, QpStatus::Optimal);
    assert!(q.working_set().count() >= 4, "a working set to carry");
    q
}

/// `next` built in stages from factor `r`.
fn built_ahead(r: &[[f64; N]; N]) -> QpSetup<f64, N, N> {
    let mut next = QpSetup::new();
    *next.begin_cumulative() = *r;
    let mut stages = 0;
    while next.advance() == Ok(false) {
        stages += 1;
    }
    assert_eq!(stages + 1, QpSetup::<f64, N, N>::STAGES);
    assert_eq!(next.stage(), SetupStage::Done);
    next
}

#[test]
fn a_setup_built_ahead_and_adopted_gives_the_same_bits_as_the_warm_resetup() {
    let (r, r2, d) = turn();
    let mut at_once = solved_on(&r, &d);
    let mut swapped = at_once.clone();
    assert_eq!(at_once.setup_factored_cumulative_warm(|out| *out = r2), Ok(()));
    let mut next = built_ahead(&r2);
    assert_eq!(swapped.adopt_setup_warm(&mut next), Ok(()));
    assert_eq!(
        at_once.working_set().collect::<Vec<_>>(),
        swapped.working_set().collect::<Vec<_>>(),
        "the same members carried over"
    );
    // The setup left in `next` is the one in use before: a second swap restores it.
    assert_eq!(next.stage(), SetupStage::Done);
    for (f_shift, tau) in [(0.0, 0.0), (3.0, 0.2), (-5.0, -0.4)] {
        let f: [f64; N] = core::array::from_fn(|i| d.0[i] + f_shift);
        let lba = d.3.map(|v| v - tau);
        let uba = d.4.map(|v| v - tau);
        let data = QpData {
            f: &f,
            lb: &d.1,
            ub: &d.2,
            lba: &lba,
            uba: &uba,
        };
        let a = at_once.solve(&data, Start::Warm);
        let b = swapped.solve(&data, Start::Warm);
        assert_eq!((a.status, a.iterations), (b.status, b.iterations));
        assert_eq!(a.status, QpStatus::Optimal);
        let bits = |q: &ActiveSetQp<f64, N, N>| q.solution().map(f64::to_bits);
        assert_eq!(bits(&at_once), bits(&swapped));
    }
}

#[test]
fn an_unfinished_or_refused_setup_is_not_adopted_and_the_solver_keeps_its_own() {
    let (r, r2, d) = turn();
    let q0 = solved_on(&r, &d);
    let solution = *q0.solution();

    // Unfinished: its factor written, no stage run; then one stage of two.
    let mut next = QpSetup::new();
    *next.begin_cumulative() = r2;
    let mut q = q0.clone();
    assert_eq!(q.adopt_setup_warm(&mut next), Err(SetupError::Unfinished));
    assert_eq!(next.advance(), Ok(false));
    assert_eq!(next.stage(), SetupStage::Inverted);
    assert_eq!(q.adopt_setup_warm(&mut next), Err(SetupError::Unfinished));

    // Refused: a zero on the factor's diagonal (not positive definite), a NaN.
    for (i, v) in [(7, 0.0), (3, f64::NAN)] {
        let mut bad = r2;
        bad[i][i] = v;
        let mut next = QpSetup::new();
        *next.begin_cumulative() = bad;
        let status = next.advance().unwrap_err();
        assert!(
            matches!(status, QpStatus::NonConvex | QpStatus::InvalidInput),
            "{status:?}"
        );
        assert_eq!(next.stage(), SetupStage::Failed(status));
        assert_eq!(next.advance(), Err(status), "a refused build stays refused");
        assert_eq!(QpStatus::from(q.adopt_setup_warm(&mut next)), status);
    }

    // Through all that the solver kept its setup and working set: the same warm solve.
    let info = q.solve(
        &QpData {
            f: &d.0,
            lb: &d.1,
            ub: &d.2,
            lba: &d.3,
            uba: &d.4,
        },
        Start::Warm,
    );
    assert_eq!(info.status, QpStatus::Optimal);
    assert_eq!(info.iterations, 0, "the working set was kept");
    assert_eq!(q.solution().map(f64::to_bits), solution.map(f64::to_bits));
}

#[test]
fn a_dense_setup_is_not_adopted_as_a_cumulative_one() {
    let (r, _, d) = turn();
    let mut q = solved_on(&r, &d);
    // A setup made by `setup` with dense rows, moved out by a swap: its structure is not
    // the cumulative one a swap assumes.
    let mut dense = ActiveSetQp::<f64, N, N>::new(QpSettings::default());
    let h: [[f64; N]; N] = core::array::from_fn(|i| core::array::from_fn(|j| if i == j { 2.0 } else { 0.0 }));
    assert_eq!(dense.setup(&h, &[[1.0; N]; N], RowStructure::Dense), Ok(()));
    let mut next = built_ahead(&r);
    assert_eq!(dense.adopt_setup_warm(&mut next), Ok(()));
    // `next` now holds the dense setup.
    assert_eq!(q.adopt_setup_warm(&mut next), Err(SetupError::Unfinished));
}

#[test]
fn a_refused_operating_point_leaves_the_heading_mpc_on_its_old_model() {
    let vessel = Vessel::new(VesselParams::<f64>::named(ParamSet::Cs2)).unwrap();
    let tuning = MpcTuning {
        q: 1.0,
        r: 1.0,
        tau_max: 1.0,
        dtau_max: 0.5,
    };
    let mut h = HeadingMpc::<f64, 70, N>::new(QpSettings::default());
    assert_eq!(h.configure(&vessel, 0.8, 0.1, tuning), QpStatus::Optimal);
    let before = h.step(0.05, 0.02, 0.1, 0.9, 0.3);
    let mut h2 = h.clone();
    // A tuning whose Hessian has no factor (q NaN): refused, and nothing changes.
    let bad = MpcTuning {
        q: f64::NAN,
        ..tuning
    };
    assert_ne!(h2.configure(&vessel, 0.5, 0.1, bad), QpStatus::Optimal);
    assert_eq!(h2.operating_speed(), 0.8);
    let mut h1 = h.clone();
    let a = h1.step(0.05, 0.02, 0.1, 0.9, 0.3);
    let b = h2.step(0.05, 0.02, 0.1, 0.9, 0.3);
    assert_eq!(a.tau.to_bits(), b.tau.to_bits());
    assert!(before.tau.is_finite());
}

/// An adopted preparation is spent: a second `adopt` without a `prepare` does not swap the
/// previous operating point's setup back in (a reviewer's sequence: configure A, configure
/// B, adopt again: it returned Optimal and stepped with B's model on A's Hessian).
#[test]
fn a_second_adopt_without_a_prepare_changes_nothing() {
    use controller::mpc::IncrementalMpc;
    let vessel = Vessel::new(VesselParams::<f64>::named(ParamSet::Cs2)).unwrap();
    let tuning = paper_config::<f64>(ControllerKind::Mbd).heading;
    let mut a = HeadingMpc::<f64, 70, N>::new(QpSettings::mpc());
    assert_eq!(a.configure(&vessel, 0.8, 0.1, tuning), QpStatus::Optimal);
    assert_eq!(a.configure(&vessel, 0.4, 0.1, tuning), QpStatus::Optimal);
    let mut twice: IncrementalMpc<f64, 3, 70, N> = a.mpc().clone();
    assert_eq!(twice.adopt(), QpStatus::NotSetUp);
    let mut once = a.mpc().clone();
    let x = [0.05, 0.02, 0.1];
    let s1 = once.step(&x, 0.3, 0.9, &[]);
    let s2 = twice.step(&x, 0.3, 0.9, &[]);
    assert_eq!(s1.tau.to_bits(), s2.tau.to_bits());
}
