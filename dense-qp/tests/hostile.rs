//! Hostile inputs: problems a new user builds from the docs alone, at scales and with data
//! the solver's tolerances were not first written for. The rule they pin: the solver never
//! returns `Optimal` for a point that fails the KKT conditions of the problem it was given.
//! Each answer is checked by this file's own oracle, computed from H itself (not from the
//! solver's factor), with tolerances relative to the data: primal violation against
//! |b| + |a| |x|, stationarity H x + f + A' mu against |H| |x| + |f| + |A'| |mu|, the
//! multipliers' signs and complementarity.

// Index loops over matrix rows read like the formulas; `!(err <= tol)` so that a NaN fails.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

use dense_qp::{ActiveSetQp, QpData, QpInfo, QpSettings, QpStatus, RowStructure, SetupError, Start};

include!("common/oracle.rs");

/// `Optimal` must pass the oracle; any other status is an honest answer here (the cases
/// below that need more than honesty say so).
fn never_wrong<const N: usize, const M: usize>(
    name: &str,
    p: &Problem<N, M>,
    settings: QpSettings<f64>,
) -> QpStatus {
    let (setup, info, qp) = p.solve(settings);
    if setup.is_ok() && info.status == QpStatus::Optimal {
        if let Err(e) = p.kkt(&qp) {
            panic!("{name}: Optimal but {e}; x = {:?}", qp.solution());
        }
    }
    match setup {
        Ok(()) => info.status,
        Err(e) => e.into(),
    }
}

/// A coupled 3-variable problem whose unconstrained optimum (2, 2, 2) violates the row
/// x0 + x1 + x2 <= 1 and the box [-1, 1]: the solution is on the row.
fn row_limited() -> Problem<3, 1> {
    Problem {
        h: [[2.0, 0.5, 0.0], [0.5, 2.0, 0.5], [0.0, 0.5, 2.0]],
        a: [[1.0, 1.0, 1.0]],
        f: [-5.0, -6.0, -5.0],
        lb: [-1.0; 3],
        ub: [1.0; 3],
        lba: [-1.0],
        uba: [1.0],
    }
}

#[test]
fn scaling_h_and_f_together_keeps_the_solution_or_says_the_scale_is_beyond_the_solver() {
    let base = row_limited();
    let (_, info, qp) = base.solve(QpSettings::default());
    assert_eq!(info.status, QpStatus::Optimal);
    base.kkt(&qp).unwrap();
    let x0 = *qp.solution();
    let sum: f64 = x0.iter().sum();
    assert!(
        (sum - 1.0).abs() < 1e-12,
        "the row is active at the solution: {x0:?}"
    );
    for settings in [QpSettings::default(), QpSettings::mpc()] {
        for e in (-300..=300).step_by(1) {
            let s = 10f64.powi(e);
            let p = base.scaled(s);
            let (setup, info, qp) = p.solve(settings);
            let status = match setup {
                Ok(()) => info.status,
                Err(e) => e.into(),
            };
            match status {
                QpStatus::Optimal => {
                    let x = qp.solution();
                    for i in 0..3 {
                        assert!(
                            (x[i] - x0[i]).abs() <= 1e-9 * (1.0 + x0[i].abs()),
                            "scale 1e{e}: x = {x:?} against {x0:?}"
                        );
                    }
                }
                // Beyond the solver's range (H's entries or f, rescaled, not finite): said so.
                QpStatus::InvalidInput => assert!(
                    !(1e-290..=1e290).contains(&s),
                    "scale 1e{e} refused as InvalidInput"
                ),
                other => panic!("scale 1e{e} ({settings:?}): {other:?}"),
            }
        }
    }
}

#[test]
fn a_bound_far_from_the_rest_never_spoils_the_others() {
    // x0 pushed up to a far bound; the coupling drives x1 to its bound and x2 to the row's.
    // The solution is (lb0, -1, -0.5). The method forms x from sums of the size of the
    // largest component, so it resolves the others to about eps lb0: up to 1e12 they come
    // out right; beyond, the answer is right or its status says it is not (the KKT check
    // refuses it, or rounding keeps the iteration from settling within the budget); from
    // INFINITE_BOUND on, the convention decides.
    for lb0 in [1e6, 1e12, 1e15, 1e18, 1e20, 1e25, 1e29, 1e30, 1e50, 1e300] {
        let p = Problem::<3, 1> {
            h: [[1.0, 0.5, 0.2], [0.5, 1.0, 0.5], [0.2, 0.5, 1.0]],
            a: [[0.0, 1.0, 1.0]],
            f: [0.0, 0.0, 0.0],
            lb: [lb0, -1.0, -1.0],
            ub: [f64::INFINITY, 1.0, 1.0],
            lba: [-1.5],
            uba: [1.5],
        };
        for settings in [QpSettings::default(), QpSettings::mpc()] {
            let status = never_wrong(&format!("lb0 = {lb0:e}"), &p, settings);
            assert!(
                matches!(
                    status,
                    QpStatus::Optimal
                        | QpStatus::Inaccurate
                        | QpStatus::IterationLimit
                        | QpStatus::Infeasible
                ),
                "lb0 = {lb0:e}: {status:?}"
            );
            if lb0 <= 1e12 {
                assert_eq!(status, QpStatus::Optimal, "lb0 = {lb0:e}");
            }
            // From the infinite-bound magnitude on a lower bound asks for x0 = infinity.
            if lb0 >= dense_qp::INFINITE_BOUND {
                assert_eq!(status, QpStatus::Infeasible, "lb0 = {lb0:e}");
            }
        }
        // On the far side the same magnitude is no bound at all.
        let mut q = p.clone_data();
        q.lb[0] = -lb0;
        q.f[0] = 1.0;
        let status = never_wrong(&format!("lb0 = -{lb0:e}"), &q, QpSettings::default());
        if lb0 >= dense_qp::INFINITE_BOUND {
            assert_eq!(status, QpStatus::Optimal, "lb0 = -{lb0:e}");
        }
    }
}

#[test]
fn an_h_indefinite_by_a_little_is_refused_at_any_scale() {
    for s in [1.0, 1e-7, 1e-100, 1e100] {
        for h in [
            [[1.0, 0.0, 0.0], [0.0, -9e-7, 0.0], [0.0, 0.0, 1.0]],
            [[1.0, 0.0, 0.0], [0.0, -5.0, 0.0], [0.0, 0.0, 1.0]],
            [[1.0, 0.0, 0.0], [0.0, -1e-12, 0.0], [0.0, 0.0, 1.0]],
        ] {
            let p = Problem::<3, 1> {
                h: h.map(|r| r.map(|v| v * s)),
                a: [[1.0, 1.0, 1.0]],
                f: [0.0; 3],
                lb: [-1e4; 3],
                ub: [1e4; 3],
                lba: [-1e5],
                uba: [1e5],
            };
            let (setup, _, _) = p.solve(QpSettings::default());
            assert_eq!(setup, Err(SetupError::NonConvex), "H = {s:e} {h:?}");
        }
    }
}

#[test]
fn a_semidefinite_h_is_solved_at_any_scale() {
    // Singular along x0 - x1; the box makes the problem bounded.
    for s in [1.0, 1e-8, 1e-100, 1e8, 1e100] {
        let p = Problem::<3, 1> {
            h: [[1.0, -1.0, 0.0], [-1.0, 1.0, 0.0], [0.0, 0.0, 2.0]].map(|r| r.map(|v| v * s)),
            a: [[1.0, 1.0, 0.0]],
            f: [-s, -2.0 * s, s],
            lb: [-1.0; 3],
            ub: [1.0; 3],
            lba: [-1.5],
            uba: [1.5],
        };
        let status = never_wrong(&format!("psd scale {s:e}"), &p, QpSettings::default());
        assert_eq!(status, QpStatus::Optimal, "psd scale {s:e}");
    }
}

#[test]
fn an_unbounded_problem_is_said_to_be_unbounded_with_a_direction() {
    // x1 free and not in H; f pulls it to -infinity.
    let p = Problem::<3, 1> {
        h: [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
        a: [[1.0, 0.0, 1.0]],
        f: [0.0, 1.0, 0.0],
        lb: [-1.0, f64::NEG_INFINITY, -1.0],
        ub: [1.0, f64::INFINITY, 1.0],
        lba: [-1.0],
        uba: [1.0],
    };
    let (setup, info, qp) = p.solve(QpSettings::default());
    assert_eq!(setup, Ok(()));
    assert_eq!(
        info.status,
        QpStatus::Unbounded,
        "{info:?}, x = {:?}",
        qp.solution()
    );
    assert!(info.iterations < 100, "found quickly: {info:?}");
    let d = qp.unbounded_direction().expect("a direction");
    // H d = 0, f'd < 0, d within the recession cone (x0, x2 boxed: 0).
    assert!(d[1] < 0.0 && d[0].abs() < 1e-9 && d[2].abs() < 1e-9, "{d:?}");
    // With a bound on x1 the same problem is solved.
    let mut q = p.clone_data();
    q.lb[1] = -3.0;
    assert_eq!(
        never_wrong("bounded x1", &q, QpSettings::default()),
        QpStatus::Optimal
    );
    assert!((q.solve(QpSettings::default()).2.solution()[1] + 3.0).abs() < 1e-12);
}

#[test]
fn a_non_symmetric_h_is_refused() {
    let p = Problem::<2, 1> {
        h: [[2.0, 1.0], [0.0, 2.0]],
        a: [[1.0, 1.0]],
        f: [-1.0, -1.0],
        lb: [-1.0; 2],
        ub: [1.0; 2],
        lba: [-1.0],
        uba: [1.0],
    };
    assert_eq!(p.solve(QpSettings::default()).0, Err(SetupError::InvalidInput));
    // Rounding-level asymmetry (H formed as a product) is accepted.
    let mut q = p.clone_data();
    q.h = [[2.0, 1.0], [1.0 + 1e-15, 2.0]];
    assert_eq!(
        never_wrong("rounding asymmetry", &q, QpSettings::default()),
        QpStatus::Optimal
    );
}

#[test]
fn a_budget_of_zero_checks_the_warm_start() {
    let p = row_limited();
    let mut qp = ActiveSetQp::<f64, 3, 1>::new(QpSettings::default());
    qp.setup(&p.h, &p.a, RowStructure::Dense).unwrap();
    let first = qp.solve(&p.data(), Start::Cold);
    assert_eq!(first.status, QpStatus::Optimal);
    assert!(first.iterations > 0);
    let x = *qp.solution();
    qp.set_settings(QpSettings {
        max_iter: 0,
        ..QpSettings::default()
    });
    let again = qp.solve(&p.data(), Start::Warm);
    assert_eq!(again.status, QpStatus::Optimal, "{again:?}");
    assert_eq!(again.iterations, 0);
    assert_eq!(*qp.solution(), x);
    assert_eq!(qp.optimal_solution(), Some(&x));
    // A warm start that is not optimal for new data: the budget says so, and x is left
    // where the check found it.
    let f2 = [5.0, 6.0, 5.0];
    let moved = qp.solve(
        &QpData {
            f: &f2,
            lb: &p.lb,
            ub: &p.ub,
            lba: &p.lba,
            uba: &p.uba,
        },
        Start::Warm,
    );
    assert_eq!(moved.status, QpStatus::IterationLimit, "{moved:?}");
    // The point is the last iterate, and it says it is not the solution.
    assert_eq!(qp.optimal_solution(), None);
    assert_eq!(qp.last_status(), QpStatus::IterationLimit);
    // Cold with budget 0: only an unconstrained optimum that is feasible can be Optimal.
    let cold = qp.solve(&p.data(), Start::Cold);
    assert_eq!(cold.status, QpStatus::IterationLimit);
    // A new setup: nothing solved since, nothing to give.
    qp.setup(&p.h, &p.a, RowStructure::Dense).unwrap();
    assert_eq!(
        (qp.optimal_solution(), qp.last_status()),
        (None, QpStatus::NotSetUp)
    );
}

#[test]
fn the_readme_states_the_solver_s_numbers() {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let f64_tol = QpSettings::<f64>::default().certify_tol;
    let f32_tol = QpSettings::<f32>::default().certify_tol;
    assert_eq!(
        QpSettings::<f64>::mpc().certify_tol,
        f64_tol,
        "one certificate for both settings"
    );
    for stated in [
        format!("`INFINITE_BOUND`, {:e}", dense_qp::INFINITE_BOUND),
        format!("10 sqrt(eps): {:.1e} in f64, {:.1e} in f32", f64_tol, f32_tol),
        "largest entry is below 1/4 or above 2^40".to_string(),
        "diagonal entry outside 1/2..2^20".to_string(),
        "H + 64 N eps |H| I factors".to_string(),
    ] {
        assert!(
            readme.contains(&stated),
            "dense-qp/README.md does not state: {stated}"
        );
    }
}

#[test]
fn a_scale_zone_edge_is_where_the_readme_says() {
    // Just inside the zone (1/4 .. 2^40) the solver works on the data as given, just
    // outside it rescales: both give the solution (the rescaled one to rounding).
    let base = row_limited();
    let (_, _, qp) = base.solve(QpSettings::default());
    let x0 = *qp.solution();
    let big = base.h.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    for target in [0.25, 0.2499, 2f64.powi(40), 2f64.powi(40) * 1.001] {
        let p = base.scaled(target / big);
        let (_, info, qp) = p.solve(QpSettings::default());
        assert_eq!(info.status, QpStatus::Optimal, "|H| = {target:e}");
        for i in 0..3 {
            assert!((qp.solution()[i] - x0[i]).abs() < 1e-12, "|H| = {target:e}");
        }
        let (mb, ma) = qp.multipliers();
        assert!(
            p.kkt(&qp).is_ok(),
            "multipliers scaled back at |H| = {target:e}: {mb:?} {ma:?}"
        );
    }
}
