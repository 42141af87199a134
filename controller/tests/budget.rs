//! The QP's budget: a solve stopped by it resumes on the next warm solve, the plan made of
//! its iterate meets the limits, and a warm re-setup's rebuild counts against it.

use controller::mpc::{feasible_plan, MpcTuning};
use controller::qp::{ActiveSetQp, QpData, QpSettings, QpStatus, RowStructure, Start};
use controller::selftest::paper_config;
use controller::{ControllerKind, Measurement, NoClock, PaperController};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const N: usize = 30;

/// The heading QP of a sharp turn: the paper's MPC with the heading 2.5 rad off (the QP
/// with the most working-set changes a single tick gives here), as (H, f, lb, ub, lbA, ubA).
#[allow(clippy::type_complexity)]
fn turn_qp() -> ([[f64; N]; N], [f64; N], [f64; N], [f64; N], [f64; N], [f64; N]) {
    let mut c = PaperController::<f64>::new(paper_config(ControllerKind::Mbd)).unwrap();
    c.step(&turn_measurement(), &mut NoClock);
    let mpc = c.heading().expect("SMPC or MBD").mpc();
    let mut h = [[0.0; N]; N];
    mpc.hessian_into(&mut h);
    let (lb, ub, lba, uba) = mpc.bounds();
    (h, *mpc.linear_term(), lb, ub, lba, uba)
}

fn turn_measurement() -> Measurement<f64> {
    Measurement {
        u: 0.8,
        psi: 2.5,
        ..Measurement::default()
    }
}

fn qp(max_iter: u16) -> ActiveSetQp<f64, N, N> {
    let (h, ..) = turn_qp();
    let mut a = [[0.0; N]; N];
    for (i, row) in a.iter_mut().enumerate() {
        row[..=i].fill(1.0);
    }
    let mut q = ActiveSetQp::new(QpSettings {
        max_iter,
        ..QpSettings::default()
    });
    assert_eq!(q.setup(&h, &a, RowStructure::CumulativeSum), Ok(()));
    q
}

#[test]
fn a_solve_stopped_by_its_budget_resumes_to_the_same_optimum() {
    let (_, f, lb, ub, lba, uba) = turn_qp();
    let data = QpData {
        f: &f,
        lb: &lb,
        ub: &ub,
        lba: &lba,
        uba: &uba,
    };
    let mut full = qp(400);
    let whole = full.solve(&data, Start::Cold);
    assert_eq!(whole.status, QpStatus::Optimal);
    assert!(
        whole.iterations >= 8,
        "a QP that needs many changes ({})",
        whole.iterations
    );

    for budget in [1u16, 3, 7] {
        let mut q = qp(budget);
        let (mut solves, mut spent) = (0, 0u32);
        let last = loop {
            let info = q.solve(&data, Start::from(solves > 0));
            solves += 1;
            spent += u32::from(info.iterations);
            assert!(info.iterations <= budget);
            if info.status != QpStatus::IterationLimit || solves > 100 {
                break info;
            }
        };
        assert_eq!(
            last.status,
            QpStatus::Optimal,
            "budget {budget}: resumed to the optimum"
        );
        assert!(solves > 1, "budget {budget} stops the first solve");
        // Resuming keeps the working set: the changes add up to about the whole solve's (a
        // restart from the empty set each time would never finish with budget 1).
        assert!(
            spent <= 2 * u32::from(whole.iterations),
            "budget {budget}: {spent} changes against {} in one solve",
            whole.iterations
        );
        for (x, y) in q.solution().iter().zip(full.solution()) {
            assert!(
                (x - y).abs() <= 1e-9 * (1.0 + y.abs()),
                "budget {budget}: {x} against {y}"
            );
        }
    }
}

#[test]
fn a_warm_resetup_rebuilds_no_more_members_than_the_budget_and_charges_them() {
    let (_, f, lb, ub, lba, uba) = turn_qp();
    let data = QpData {
        f: &f,
        lb: &lb,
        ub: &ub,
        lba: &lba,
        uba: &uba,
    };
    let mut full = qp(400);
    full.solve(&data, Start::Cold);
    let members = full.working_set().count();
    assert!(members >= 4, "a large working set ({members})");

    // The same working set under a budget smaller than it: the re-setup keeps `budget` of
    // them, and the next solve has nothing left to spend.
    let budget = 3u16;
    let mut q = full.clone();
    q.set_settings(QpSettings {
        max_iter: budget,
        ..QpSettings::default()
    });
    let mut r = [[0.0; N]; N];
    let mut c = PaperController::<f64>::new(paper_config(ControllerKind::Mbd)).unwrap();
    c.step(&turn_measurement(), &mut NoClock);
    c.heading()
        .expect("SMPC or MBD")
        .mpc()
        .hessian_factor_into(&mut r);
    assert_eq!(q.setup_factored_cumulative_warm(|out| *out = r), Ok(()));
    assert_eq!(q.working_set().count(), usize::from(budget));
    let info = q.solve(&data, Start::Warm);
    assert_eq!(info.iterations, 0, "the rebuild spent the budget");
    assert_eq!(info.status, QpStatus::IterationLimit);
    // The charge is for one solve only.
    let info = q.solve(&data, Start::Warm);
    assert!(info.iterations > 0 && info.iterations <= budget);
}

#[test]
fn the_plan_made_of_an_iterate_meets_every_limit_and_keeps_a_feasible_one() {
    let t = MpcTuning {
        q: 1.0,
        r: 1.0,
        tau_max: 1.0,
        dtau_max: 0.5,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..2000 {
        let tau_prev: f64 = rng.random_range(-1.0..=1.0);
        let mut x = [0.0; N];
        for v in x.iter_mut() {
            *v = rng.random_range(-3.0..3.0);
        }
        if rng.random_bool(0.1) {
            x[rng.random_range(0..N)] = f64::NAN;
        }
        let p = feasible_plan(&x, tau_prev, &t);
        let mut tau = tau_prev;
        for (i, d) in p.iter().enumerate() {
            assert!(d.abs() <= t.dtau_max, "increment {i}: {d}");
            tau += d;
            assert!(tau.abs() <= t.tau_max + 1e-15, "input {i}: {tau}");
        }
        // A plan that is feasible already is kept (but for the rounding of the sums).
        let again = feasible_plan(&p, tau_prev, &t);
        for (a, b) in again.iter().zip(p.iter()) {
            assert!((a - b).abs() <= 1e-15, "{a} against {b}");
        }
    }
    let nan = feasible_plan(&[f64::NAN; N], 0.2, &t);
    assert_eq!(nan, [0.0; N], "a NaN increment is none");
}
