//! The QP solver on the 19 problems of qpbenchmark's Maros-Meszaros dense positive definite
//! subset (tests/data/maros-meszaros/): each solved with default settings, cold, and
//! checked on its own KKT conditions and against clarabel's objective.

use benches::maros_meszaros::{self as mm, Accuracy, Problem, Solution};
use controller::qp::QpSettings;

/// The KKT conditions of `s` on `p`, each to a tolerance relative to the data's size:
/// primal feasibility, stationarity (the dual residual), the multipliers' signs (positive
/// only on an upper side, negative only on a lower) and complementarity (a nonzero
/// multiplier only on a side that is active).
fn check_kkt(p: &Problem, s: &Solution) {
    let name = &p.name;
    let r = mm::residuals(p, s);
    let xmax = s.x.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    let cmax = p.c.iter().flatten().fold(1.0f64, |m, v| m.max(v.abs()));
    let qmax = p.q.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    let pmax = p.p.iter().flatten().fold(1.0f64, |m, v| m.max(v.abs()));
    let primal_tol = 1e-9 * xmax * cmax * p.n() as f64;
    let dual_tol = 1e-8 * (qmax + pmax * xmax) * p.n() as f64;
    assert!(
        r.primal <= primal_tol,
        "{name}: primal residual {} > {primal_tol}",
        r.primal
    );
    assert!(
        r.dual <= dual_tol,
        "{name}: dual residual {} > {dual_tol}",
        r.dual
    );
    let active_tol = 1e-7 * xmax * cmax;
    for i in 0..p.m() {
        let cx: f64 = p.c[i].iter().zip(&s.x).map(|(a, b)| a * b).sum();
        let mu = s.z_rows[i];
        if mu > 0.0 {
            assert!(
                (cx - p.u[i]).abs() <= active_tol,
                "{name}: row {i} mu {mu} > 0 off its upper side"
            );
        } else if mu < 0.0 {
            assert!(
                (cx - p.l[i]).abs() <= active_tol,
                "{name}: row {i} mu {mu} < 0 off its lower side"
            );
        }
    }
    for j in 0..p.n() {
        let mu = s.z_box[j];
        if mu > 0.0 {
            assert!(
                (s.x[j] - p.ub[j]).abs() <= active_tol,
                "{name}: bound {j} mu {mu} > 0 off ub"
            );
        } else if mu < 0.0 {
            assert!(
                (s.x[j] - p.lb[j]).abs() <= active_tol,
                "{name}: bound {j} mu {mu} < 0 off lb"
            );
        }
    }
}

#[test]
fn every_problem_of_the_dense_positive_definite_subset_is_solved_and_agrees_with_clarabel() {
    let dir = mm::data_dir();
    let names = mm::names(&dir).unwrap();
    assert_eq!(names.len(), 19, "the subset has 19 problems");
    let mut failed = Vec::new();
    for name in &names {
        let p = mm::read(&dir, name).unwrap();
        let ours = mm::solve_ours(&p, QpSettings::default(), 1);
        let r = mm::residuals(&p, &ours);
        if !r.success(ours.found, Accuracy::Default) {
            failed.push(format!("{name}: {} {r:?}", ours.status));
            continue;
        }
        check_kkt(&p, &ours);
        let cl = mm::solve_clarabel(&p, 1e-9);
        assert!(cl.found, "{name}: clarabel {}", cl.status);
        let (j, jc) = (p.objective(&ours.x), p.objective(&cl.x));
        let scale = 1.0 + jc.abs();
        assert!(
            (j - jc).abs() <= 1e-6 * scale,
            "{name}: objective {j} vs clarabel's {jc}"
        );
    }
    assert!(
        failed.is_empty(),
        "not solved at qpbenchmark's default criterion: {failed:#?}"
    );
}

#[test]
fn the_residuals_are_those_qpbenchmark_computes() {
    // min 0.5 (x0^2 + x1^2) - x0   s.t.  x0 + x1 = 1 (equality),  x0 - x1 <= 0.5,
    // 0 <= x0 <= 0.6, x1 free. The optimum x = (0.6, 0.4)... checked by hand: at x = (0.6,
    // 0.4) the row x0 - x1 = 0.2 is inactive, the equality's multiplier y and the upper
    // bound's z solve P x + q + y (1, 1) + z (1, 0) = 0: 0.6 - 1 + y + z = 0, 0.4 + y = 0.
    let text = "maros-meszaros T\nn 2\nm 2\nP 2\n0 0 1.0\n1 1 1.0\nq\n-1.0\n0.0\nC 4\n0 0 1.0\n0 1 1.0\n1 0 1.0\n1 1 -1.0\nl\n1.0\n-inf\nu\n1.0\n0.5\nlb\n0.0\n-inf\nub\n0.6\ninf\n";
    let p = mm::parse("T", text).unwrap();
    let s = Solution {
        found: true,
        x: vec![0.6, 0.4],
        z_box: vec![0.8, 0.0],
        z_rows: vec![-0.4, 0.0],
        ..Solution::default()
    };
    let r = mm::residuals(&p, &s);
    assert!(r.primal.abs() < 1e-15 && r.dual < 1e-15, "{r:?}");
    // Gap: x'Px + q'x + b'y + ub'z = 0.52 - 0.6 - 0.4 + 0.48 = 0.
    assert!(r.gap < 1e-15, "{r:?}");
    // Off the optimum: x0 = 0.7 breaks the bound by 0.1 and the equality by 0.1, and the
    // wrong sign of the bound's multiplier (lower, at 0) counts in the gap with lb = 0.
    let off = Solution {
        x: vec![0.7, 0.4],
        z_box: vec![-0.8, 0.0],
        ..s.clone()
    };
    let r = mm::residuals(&p, &off);
    assert!((r.primal - 0.1).abs() < 1e-12, "{r:?}");
    // Stationarity: (0.7 - 1 - 0.4 - 0.8, 0.4 - 0.4) = (-1.5, 0).
    assert!((r.dual - 1.5).abs() < 1e-12, "{r:?}");
    assert!(r.success(true, Accuracy::Default) == (r.dual < 1.0));
    assert!(!r.success(true, Accuracy::Default));
    // No solution: infinite residuals, no success.
    let none = mm::residuals(&p, &Solution::default());
    assert!(none.primal.is_infinite() && !none.success(false, Accuracy::Default));
}

#[test]
fn a_malformed_problem_file_is_refused_with_its_line() {
    let good = "maros-meszaros T\nn 1\nm 0\nP 1\n0 0 1.0\nq\n1.0\nC 0\nl\nu\nlb\n-inf\nub\ninf\n";
    assert!(mm::parse("T", good).is_ok());
    let bad_index = good.replace("0 0 1.0", "0 3 1.0");
    assert!(mm::parse("T", &bad_index).unwrap_err().contains("line 5"));
    let nan = good.replace("q\n1.0", "q\nnan");
    assert!(mm::parse("T", &nan).unwrap_err().contains("line 7"));
    let short = &good[..good.len() - 4];
    assert!(mm::parse("T", short).unwrap_err().contains("end of file"));
    assert!(mm::parse("T", "hello\n").is_err());
}

#[test]
fn the_solver_is_instantiated_at_every_size_of_the_set_and_no_size_is_silently_skipped() {
    let dir = mm::data_dir();
    for name in mm::names(&dir).unwrap() {
        let p = mm::read(&dir, &name).unwrap();
        assert!(mm::instantiated(p.n(), p.m()), "{name}");
    }
    assert!(!mm::instantiated(3, 0));
    // Asked anyway, the answer is no solution (infinite residuals), not a panic.
    let p = mm::parse(
        "X",
        "maros-meszaros X\nn 1\nm 0\nP 1\n0 0 1.0\nq\n1.0\nC 0\nl\nu\nlb\n0\nub\n1\n",
    )
    .unwrap();
    let s = mm::solve_ours(&p, QpSettings::default(), 1);
    assert!(!s.found && s.status.contains("no instantiation"), "{}", s.status);
}
