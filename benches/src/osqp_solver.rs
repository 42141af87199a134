//! OSQP, the ADMM reference of `solver-compare`: behind the `osqp` feature of this crate,
//! because `osqp-sys` builds its bundled C sources with cmake (`cargo run -p benches
//! --features osqp ...`; CI turns it on).

use crate::qpdata::QpRecord;
use crate::solvers::{upper_csc, Outcome, SequenceSolver};
use std::borrow::Cow;
use std::time::Instant;

/// OSQP's settings for these QPs: tolerances `eps` (absolute and relative; the default
/// 1e-3 is far from the other two), polishing on, warm start on, adaptive rho (the
/// default), enough iterations.
pub fn osqp_settings(eps: f64) -> osqp::Settings {
    osqp::Settings::default()
        .verbose(false)
        .eps_abs(eps)
        .eps_rel(eps)
        .polish(true)
        .polish_refine_iter(3)
        .warm_start(true)
        .max_iter(20_000)
}

/// OSQP, set up once per H, with l <= [I; A] x <= u.
pub struct Osqp {
    settings: osqp::Settings,
    prob: Option<osqp::Problem>,
}

impl Osqp {
    pub fn new(settings: osqp::Settings) -> Self {
        Osqp { settings, prob: None }
    }
}

fn osqp_bounds(qp: &QpRecord) -> (Vec<f64>, Vec<f64>) {
    let cap = |v: f64| v.clamp(-osqp_inf(), osqp_inf());
    let l = qp.lb.iter().chain(qp.lba.iter()).map(|v| cap(*v)).collect();
    let u = qp.ub.iter().chain(qp.uba.iter()).map(|v| cap(*v)).collect();
    (l, u)
}

fn osqp_inf() -> f64 {
    1e30
}

impl SequenceSolver for Osqp {
    fn name(&self) -> &'static str {
        "osqp"
    }

    fn solve(&mut self, qp: &QpRecord, new_matrices: bool) -> Outcome {
        let (l, u) = osqp_bounds(qp);
        let t0;
        match &mut self.prob {
            Some(p) if !new_matrices => {
                t0 = Instant::now();
                p.update_lin_cost(&qp.f);
                p.update_bounds(&l, &u);
            }
            _ => {
                let n = qp.n();
                let m = qp.a.len();
                let (colptr, rowval, nzval) = upper_csc(&qp.h);
                let pm = osqp::CscMatrix {
                    nrows: n,
                    ncols: n,
                    indptr: Cow::Owned(colptr),
                    indices: Cow::Owned(rowval),
                    data: Cow::Owned(nzval),
                };
                let (mut colptr, mut rowval, mut nzval) = (vec![0usize], vec![], vec![]);
                for j in 0..n {
                    rowval.push(j);
                    nzval.push(1.0);
                    for i in 0..m {
                        if qp.a[i][j] != 0.0 {
                            rowval.push(n + i);
                            nzval.push(qp.a[i][j]);
                        }
                    }
                    colptr.push(rowval.len());
                }
                let am = osqp::CscMatrix {
                    nrows: n + m,
                    ncols: n,
                    indptr: Cow::Owned(colptr),
                    indices: Cow::Owned(rowval),
                    data: Cow::Owned(nzval),
                };
                let p = osqp::Problem::new(pm, &qp.f, am, &l, &u, &self.settings).expect("osqp setup");
                self.prob = Some(p);
                t0 = Instant::now();
            }
        }
        let p = self.prob.as_mut().expect("set up above");
        let status = p.solve();
        let ns = t0.elapsed().as_nanos() as u64;
        let iterations = status.iter();
        let (x, solved) = match &status {
            osqp::Status::Solved(s) => (s.x().to_vec(), true),
            osqp::Status::SolvedInaccurate(s)
            | osqp::Status::MaxIterationsReached(s)
            | osqp::Status::TimeLimitReached(s) => (s.x().to_vec(), false),
            _ => (vec![f64::NAN; qp.n()], false),
        };
        Outcome {
            x,
            iterations,
            solved,
            ns,
        }
    }
}
