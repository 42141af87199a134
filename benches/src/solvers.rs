//! The three solvers behind one interface, each solving a recorded QP sequence the way it
//! would run in the loop: H set up (factored) once per operating point, untimed; per QP only
//! the linear term and the bounds change, and each solver warm-starts where it can.
//!
//! - ours: `controller::qp::ActiveSetQp`, warm from the previous working set and its factor
//!   (or, with [`ours_cold`], from the empty set every QP);
//! - clarabel: the interior-point solver with its data-update API (`update_q`, `update_b`),
//!   so the KKT pattern and equilibration are kept; interior-point methods do not warm-start;
//! - OSQP (module `osqp_solver`, feature `osqp`): ADMM with `update_lin_cost`/`update_bounds` (no refactorization), warm-started from
//!   the previous primal-dual pair, and solution polishing (which turns the ADMM iterate
//!   into the exact solution of its guessed active set) for accuracy.

use crate::qpdata::QpRecord;
use clarabel::algebra::CscMatrix as ClCsc;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use controller::qp::{ActiveSetQp, QpData, QpSettings, QpStatus, RowStructure, Start};
use std::time::Instant;

/// What one solve returned.
#[derive(Clone, Debug)]
pub struct Outcome {
    pub x: Vec<f64>,
    /// The solver's own iteration count (working-set changes, IPM or ADMM iterations).
    pub iterations: u32,
    /// The solver reported success.
    pub solved: bool,
    /// Wall time of the per-QP work (data update and solve), ns.
    pub ns: u64,
}

/// A solver of a QP sequence.
pub trait SequenceSolver {
    fn name(&self) -> &'static str;
    /// The next QP of the sequence. With `new_matrices` (the first QP, or H or A changed:
    /// the caller finds that out before timing, so that comparing matrices does not evict
    /// the solver's data from the cache) the solver sets up before the clock starts.
    fn solve(&mut self, qp: &QpRecord, new_matrices: bool) -> Outcome;
}

/// The solver for a sequence of QPs with n variables (n = 30: heading, n = 5: surge,
/// n = 35: the coupled MPC).
pub fn ours(n: usize) -> Option<Box<dyn SequenceSolver>> {
    match n {
        30 => Some(Box::new(Ours::<30>::new())),
        5 => Some(Box::new(Ours::<5>::new())),
        35 => Some(Box::new(Ours::<35>::new())),
        _ => None,
    }
}

/// Like [`ours`], but every QP solved from the empty working set (no warm start).
pub fn ours_cold(n: usize) -> Option<Box<dyn SequenceSolver>> {
    match n {
        30 => Some(Box::new(Ours::<30>::cold())),
        5 => Some(Box::new(Ours::<5>::cold())),
        35 => Some(Box::new(Ours::<35>::cold())),
        _ => None,
    }
}

/// This project's solver with default settings (those of the controller).
pub struct Ours<const N: usize> {
    qp: Box<ActiveSetQp<f64, N, N>>,
    ok: bool,
    /// Start from the previous QP's working set (as in the loop); else from the empty set.
    warm: bool,
}

impl<const N: usize> Ours<N> {
    pub fn new() -> Self {
        Ours {
            qp: Box::new(ActiveSetQp::new(QpSettings::mpc())),
            ok: false,
            warm: true,
        }
    }

    /// Every solve from the empty working set.
    pub fn cold() -> Self {
        Ours {
            warm: false,
            ..Self::new()
        }
    }
}

impl<const N: usize> Default for Ours<N> {
    fn default() -> Self {
        Self::new()
    }
}

fn arr<const N: usize>(v: &[f64]) -> [f64; N] {
    let mut out = [0.0; N];
    out.copy_from_slice(&v[..N]);
    out
}

impl<const N: usize> SequenceSolver for Ours<N> {
    fn name(&self) -> &'static str {
        "ours"
    }

    fn solve(&mut self, qp: &QpRecord, new_matrices: bool) -> Outcome {
        assert_eq!(qp.n(), N, "QP size");
        assert_eq!(qp.a.len(), N, "the adapter is built for M = N rows");
        if new_matrices {
            let mut h = [[0.0; N]; N];
            let mut a = [[0.0; N]; N];
            for i in 0..N {
                h[i] = arr(&qp.h[i]);
                a[i] = arr(&qp.a[i]);
            }
            let structure = if qp.is_cumulative_sum() {
                RowStructure::CumulativeSum
            } else {
                RowStructure::Dense
            };
            self.ok = self.qp.setup(&h, &a, structure).is_ok();
        }
        let (f, lb, ub, lba, uba) = (arr(&qp.f), arr(&qp.lb), arr(&qp.ub), arr(&qp.lba), arr(&qp.uba));
        let t0 = Instant::now();
        let info = self.qp.solve(
            &QpData {
                f: std::hint::black_box(&f),
                lb: &lb,
                ub: &ub,
                lba: &lba,
                uba: &uba,
            },
            Start::from(self.warm),
        );
        let ns = t0.elapsed().as_nanos() as u64;
        Outcome {
            x: self.qp.solution().to_vec(),
            iterations: info.iterations as u32,
            solved: self.ok && info.status == QpStatus::Optimal,
            ns,
        }
    }
}

/// The constraints in Clarabel's form A_c x + s = b, s >= 0: rows [I; -I; A; -A],
/// b = [ub; -lb; ubA; -lbA] (an infinite side becomes 1e20).
fn clarabel_rows(qp: &QpRecord) -> (ClCsc<f64>, Vec<f64>) {
    let n = qp.n();
    let m = qp.a.len();
    let (mut colptr, mut rowval, mut nzval) = (vec![0usize], vec![], vec![]);
    for j in 0..n {
        rowval.push(j);
        nzval.push(1.0);
        rowval.push(n + j);
        nzval.push(-1.0);
        for i in 0..m {
            let v = qp.a[i][j];
            if v != 0.0 {
                rowval.push(2 * n + i);
                nzval.push(v);
                rowval.push(2 * n + m + i);
                nzval.push(-v);
            }
        }
        colptr.push(rowval.len());
    }
    (
        ClCsc::new(2 * n + 2 * m, n, colptr, rowval, nzval),
        clarabel_b(qp),
    )
}

fn clarabel_b(qp: &QpRecord) -> Vec<f64> {
    let cap = |v: f64| v.clamp(-1e20, 1e20);
    let mut b = Vec::with_capacity(2 * qp.n() + 2 * qp.a.len());
    b.extend(qp.ub.iter().map(|v| cap(*v)));
    b.extend(qp.lb.iter().map(|v| cap(-*v)));
    b.extend(qp.uba.iter().map(|v| cap(*v)));
    b.extend(qp.lba.iter().map(|v| cap(-*v)));
    b
}

/// The upper triangle of H, column by column (nonzeros only).
pub(crate) fn upper_csc(h: &[Vec<f64>]) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
    let n = h.len();
    let (mut colptr, mut rowval, mut nzval) = (vec![0usize], vec![], vec![]);
    for j in 0..n {
        for i in 0..=j {
            let v = 0.5 * (h[i][j] + h[j][i]);
            if v != 0.0 {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    (colptr, rowval, nzval)
}

/// Clarabel's settings for these QPs: gap and feasibility tolerances `tol` (its default is
/// 1e-8), no presolve (it would forbid the data updates; these QPs have no infinite bound
/// to drop).
pub fn clarabel_settings(tol: f64) -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .max_iter(200)
        .tol_gap_abs(tol)
        .tol_gap_rel(tol)
        .tol_feas(tol)
        .build()
        .expect("clarabel settings")
}

/// Clarabel, set up once per H, updated per QP.
pub struct Clarabel {
    settings: DefaultSettings<f64>,
    solver: Option<DefaultSolver<f64>>,
}

impl Clarabel {
    pub fn new(settings: DefaultSettings<f64>) -> Self {
        Clarabel {
            settings,
            solver: None,
        }
    }
}

impl SequenceSolver for Clarabel {
    fn name(&self) -> &'static str {
        "clarabel"
    }

    fn solve(&mut self, qp: &QpRecord, new_matrices: bool) -> Outcome {
        let b = clarabel_b(qp);
        let t0;
        match &mut self.solver {
            Some(s) if !new_matrices => {
                t0 = Instant::now();
                s.update_q(&qp.f).expect("clarabel update_q");
                s.update_b(&b).expect("clarabel update_b");
            }
            _ => {
                let (colptr, rowval, nzval) = upper_csc(&qp.h);
                let n = qp.n();
                let p = ClCsc::new(n, n, colptr, rowval, nzval);
                let (a, b) = clarabel_rows(qp);
                let cones = [SupportedConeT::NonnegativeConeT(b.len())];
                let s = DefaultSolver::new(&p, &qp.f, &a, &b, &cones, self.settings.clone())
                    .expect("clarabel setup");
                self.solver = Some(s);
                t0 = Instant::now();
            }
        }
        let s = self.solver.as_mut().expect("set up above");
        s.solve();
        let ns = t0.elapsed().as_nanos() as u64;
        Outcome {
            x: s.solution.x.clone(),
            iterations: s.solution.iterations,
            solved: s.solution.status == SolverStatus::Solved,
            ns,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::qpdata;
    use controller::ControllerKind;
    use plant_sim::Scenario;

    /// The solvers agree on the QPs of a short closed-loop run (a turn included; MBD's two
    /// and the coupled MPC's one), and ours reproduces the solutions the controller used. OSQP takes part with the `osqp` feature.
    #[test]
    fn solvers_agree_on_recorded_qps() {
        let osqp_missing = (!cfg!(feature = "osqp"))
            .then(|| "built without the `osqp` feature (needs cmake; --features benches/osqp)".into());
        // Clarabel and ours still run: only OSQP's part is skipped.
        ::tests::can_run("OSQP in solvers_agree_on_recorded_qps", osqp_missing);
        let mut sc = Scenario::builtin("sharp").unwrap();
        sc.duration = 30.0;
        let mut qps = qpdata::record(&sc, ControllerKind::Mbd).unwrap();
        qps.extend(qpdata::record(&sc, ControllerKind::Coupled).unwrap());
        for name in ["heading", "surge", "coupled"] {
            let seq = qpdata::of_controller(&qps, name);
            assert_eq!(seq.len(), 300);
            let mut solvers: Vec<Box<dyn SequenceSolver>> = vec![
                ours(seq[0].n()).unwrap(),
                Box::new(Clarabel::new(clarabel_settings(1e-8))),
            ];
            #[cfg(feature = "osqp")]
            solvers.push(Box::new(crate::osqp_solver::Osqp::new(
                crate::osqp_solver::osqp_settings(1e-6),
            )));
            // Every 10th QP keeps the debug-build run short (warm starts then span 10 ticks).
            let mut prev: Option<&QpRecord> = None;
            for qp in seq.iter().step_by(10) {
                let new = prev.is_none_or(|p| p.h != qp.h || p.a != qp.a);
                prev = Some(qp);
                let xs: Vec<Outcome> = solvers.iter_mut().map(|s| s.solve(qp, new)).collect();
                assert!(xs.iter().all(|o| o.solved), "{name} tick {}", qp.tick);
                let scale = 1.0 + xs[0].x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                for (o, x) in xs[0].x.iter().zip(&qp.x) {
                    assert!(
                        (o - x).abs() <= 1e-9 * scale,
                        "{name} tick {}: ours vs loop",
                        qp.tick
                    );
                }
                // The heading QP is ill-conditioned (cond H ~ 1e7): an interior-point or ADMM
                // solution to 1e-8 / 1e-6 can be far from ours in x along weak directions but
                // not in the objective. Ours is the optimum: nobody beats it beyond rounding.
                let j = qp.objective(&xs[0].x);
                let tol = 1.0 + j.abs();
                for other in &xs[1..] {
                    let jo = qp.objective(&other.x);
                    assert!(qp.violation(&other.x) <= 1e-5, "{name} tick {}", qp.tick);
                    assert!(jo - j <= 1e-5 * tol, "{name} tick {}: {jo} vs {j}", qp.tick);
                    assert!(
                        jo - j >= -1e-9 * tol - 1e-5 * qp.violation(&other.x),
                        "{name} tick {}",
                        qp.tick
                    );
                }
            }
        }
    }
}
