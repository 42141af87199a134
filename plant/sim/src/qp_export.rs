//! The QP export of `plant simulate --dump-qp` (docs/formats.md, "QP export"): every QP of a
//! tick as a JSON line, read out of the controller through [`QpExport`], whatever the MPC.

use controller::export::QpExport;
use controller::qp::QpStatus;
use controller::{PaperController, Real, StepOutput};
use serde::Serialize;
use std::io::Write;

/// The status name used in the QP export.
pub fn status_name(s: QpStatus) -> &'static str {
    match s {
        QpStatus::Optimal => "optimal",
        QpStatus::IterationLimit => "iteration_limit",
        QpStatus::Infeasible => "infeasible",
        QpStatus::NonConvex => "non_convex",
        QpStatus::InvalidInput => "invalid_input",
        QpStatus::NotSetUp => "not_set_up",
        QpStatus::Unbounded => "unbounded",
        QpStatus::Inaccurate => "inaccurate",
    }
}

#[derive(Serialize)]
struct QpRecord<'a> {
    controller: &'a str,
    tick: usize,
    #[serde(rename = "H")]
    h: Vec<Vec<f64>>,
    f: Vec<f64>,
    #[serde(rename = "A")]
    a: Vec<Vec<f64>>,
    #[serde(rename = "lbA")]
    lba: Vec<f64>,
    #[serde(rename = "ubA")]
    uba: Vec<f64>,
    lb: Vec<f64>,
    ub: Vec<f64>,
    x: Vec<f64>,
    iterations: u16,
    status: &'a str,
    solve_ns: u64,
}

fn to_vec<T: Real>(v: &[T]) -> Vec<f64> {
    v.iter().map(|x| x.as_f64()).collect()
}

/// An n x n row-major matrix as n rows.
fn to_rows(v: &[f64], n: usize) -> Vec<Vec<f64>> {
    v.chunks(n.max(1)).map(<[f64]>::to_vec).collect()
}

/// The JSON line of one QP.
fn record<T: Real>(
    w: &mut dyn Write,
    name: &str,
    tick: usize,
    mpc: &dyn QpExport<T>,
    info: controller::qp::QpInfo,
    solve_ns: u64,
) -> std::io::Result<()> {
    let n = mpc.variables();
    let (mut h, mut a) = (vec![T::zero(); n * n], vec![T::zero(); n * n]);
    mpc.hessian(&mut h);
    mpc.constraint_matrix(&mut a);
    let mut b = [
        vec![T::zero(); n],
        vec![T::zero(); n],
        vec![T::zero(); n],
        vec![T::zero(); n],
    ];
    let [lb, ub, lba, uba] = &mut b;
    mpc.bounds(lb, ub, lba, uba);
    let rec = QpRecord {
        controller: name,
        tick,
        h: to_rows(&to_vec(&h), n),
        f: to_vec(mpc.linear_term()),
        a: to_rows(&to_vec(&a), n),
        lba: to_vec(lba),
        uba: to_vec(uba),
        lb: to_vec(lb),
        ub: to_vec(ub),
        x: to_vec(mpc.solution()),
        iterations: info.iterations,
        status: status_name(info.status),
        solve_ns,
    };
    serde_json::to_writer(&mut *w, &rec)?;
    w.write_all(b"\n")
}

/// Writes the QPs of tick k as JSON lines: heading and surge (SMPC, MBD), or the coupled
/// MPC's one.
pub fn dump_qps<T: Real>(
    w: &mut dyn Write,
    ctl: &PaperController<T>,
    tick: usize,
    out: &StepOutput<T>,
) -> std::io::Result<()> {
    let tm = &out.telemetry;
    if let (Some(heading), Some(surge)) = (ctl.heading(), ctl.surge()) {
        record(
            w,
            "heading",
            tick,
            heading.mpc(),
            tm.heading_qp,
            tm.heading_solve_ns,
        )?;
        record(w, "surge", tick, surge.mpc(), tm.surge_qp, tm.surge_solve_ns)?;
    } else if let Some(coupled) = ctl.coupled() {
        record(w, "coupled", tick, coupled, tm.heading_qp, tm.heading_solve_ns)?;
    }
    Ok(())
}
