//! This project's QP solver against clarabel and OSQP on the QP sequences of closed-loop
//! runs (`paper` and `sharp`, MBD, f64; or `--qp FILE` exports of `plant simulate --dump-qp`),
//! heading (n = 30, 30 bounds, 30 two-sided cumulative-sum rows) and surge (n = 5).
//!
//! Each solver solves each sequence in tick order as it would in the loop (see
//! `benches::solvers`): set up once per Hessian, untimed; per QP the timed work is its data
//! update and solve. The sequences run `--reps` times (solvers interleaved); a QP's time is
//! its minimum over the repetitions, which removes most of a shared VM's preemptions; the
//! table gives the median, p99 and max of those per-QP times over all QPs.
//!
//! Accuracy: `max_abs_diff` is the largest |x - x_ours| over the QPs (for ours: against the
//! solution the controller used in the loop, which factors H from its square root instead);
//! `max_violation` the largest violation of a bound or row; `objective_excess_max` the largest
//! (J(x) - J(x_ours)) / max(1, |J(x_ours)|) (negative everywhere would mean a better optimum
//! than ours).

use benches::qpdata::{self, QpRecord};
use benches::solvers::{self, Clarabel, SequenceSolver};
use benches::stats::quantile_sorted;
use clap::Parser;
use controller::ControllerKind;
use plant_sim::Scenario;
use serde_json::{json, Value};

#[derive(Parser)]
#[command(
    name = "solver-compare",
    about = "The QP solver against clarabel and OSQP on recorded QPs"
)]
struct Args {
    /// Write the comparison as JSON.
    #[arg(long)]
    json: Option<String>,
    /// Repetitions of every sequence (a QP's time is its minimum).
    #[arg(long, default_value_t = 5)]
    reps: usize,
    /// QP export files to use instead of recording `paper` and `sharp` (repeatable).
    #[arg(long)]
    qp: Vec<String>,
    /// Controller of the recorded runs: mbd or smpc.
    #[arg(long, default_value = "mbd")]
    controller: String,
    /// Clarabel's gap and feasibility tolerances.
    #[arg(long, default_value_t = 1e-8)]
    clarabel_tol: f64,
    /// OSQP's absolute and relative tolerances.
    #[arg(long, default_value_t = 1e-6)]
    #[cfg_attr(not(feature = "osqp"), allow(dead_code))]
    osqp_eps: f64,
    /// Leave out clarabel and OSQP (a quick look at ours; differences are then against the loop).
    #[arg(long)]
    ours_only: bool,
}

/// The solvers compared; OSQP only in a build with the `osqp` feature (it needs cmake).
#[cfg(feature = "osqp")]
const SOLVERS: &[&str] = &["ours", "clarabel", "osqp"];
#[cfg(not(feature = "osqp"))]
const SOLVERS: &[&str] = &["ours", "clarabel"];

fn make(solver: &str, n: usize, args: &Args) -> Box<dyn SequenceSolver> {
    match solver {
        "ours" => solvers::ours(n).unwrap_or_else(|| panic!("no adapter for n = {n}")),
        #[cfg(feature = "osqp")]
        "osqp" => Box::new(benches::osqp_solver::Osqp::new(
            benches::osqp_solver::osqp_settings(args.osqp_eps),
        )),
        _ => Box::new(Clarabel::new(solvers::clarabel_settings(args.clarabel_tol))),
    }
}

#[derive(Default, Clone)]
struct Stats {
    median_ns: u64,
    p99_ns: u64,
    max_ns: u64,
    max_abs_diff: f64,
    max_violation: f64,
    objective_excess_max: f64,
    iterations_max: u32,
    failed: usize,
    qps: usize,
}

fn main() {
    if let Err(e) = run() {
        eprintln!("solver-compare: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), String> {
    let args = Args::parse();
    if cfg!(not(feature = "osqp")) && !args.ours_only {
        eprintln!(
            "solver-compare: OSQP left out (built without the `osqp` feature, which needs cmake: \
             cargo run --release -p benches --features osqp --bin solver-compare)"
        );
    }
    let method =
        ControllerKind::from_name(&args.controller).ok_or("--controller must be mbd, smpc or coupled")?;
    let mut sequences: Vec<(String, Vec<QpRecord>)> = Vec::new();
    if args.qp.is_empty() {
        for name in ["paper", "sharp"] {
            let sc = Scenario::builtin(name).ok_or("built-in scenario")?;
            eprintln!("solver-compare: recording {name} ({})", method.name());
            sequences.push((name.into(), qpdata::record(&sc, method)?));
        }
    } else {
        for f in &args.qp {
            sequences.push((f.clone(), qpdata::read_file(f)?));
        }
    }

    let mut report = serde_json::Map::new();
    let mut table = Vec::new();
    for controller in ["heading", "surge", "coupled"] {
        let seqs: Vec<Vec<QpRecord>> = sequences
            .iter()
            .map(|(_, qps)| qpdata::of_controller(qps, controller))
            .filter(|s| !s.is_empty())
            .collect();
        let total: usize = seqs.iter().map(|s| s.len()).sum();
        let fresh: Vec<Vec<bool>> = seqs.iter().map(|s| qpdata::new_matrices(s)).collect();
        if total == 0 {
            continue;
        }
        // Per solver: per-QP best time, and the outcome of the first repetition.
        let mut best: Vec<Vec<u64>> = vec![vec![u64::MAX; total]; SOLVERS.len()];
        let mut first: Vec<Vec<solvers::Outcome>> = vec![Vec::with_capacity(total); SOLVERS.len()];
        for rep in 0..args.reps.max(1) {
            for (si, solver) in SOLVERS.iter().enumerate() {
                if args.ours_only && si > 0 {
                    continue;
                }
                let mut idx = 0;
                for (seq, fresh) in seqs.iter().zip(&fresh) {
                    let mut s = make(solver, seq[0].n(), &args);
                    for (qp, new) in seq.iter().zip(fresh) {
                        let o = s.solve(qp, *new);
                        best[si][idx] = best[si][idx].min(o.ns);
                        if rep == 0 {
                            first[si].push(o);
                        }
                        idx += 1;
                    }
                }
            }
            eprintln!(
                "solver-compare: {controller}: repetition {}/{}",
                rep + 1,
                args.reps.max(1)
            );
        }
        let all: Vec<&QpRecord> = seqs.iter().flatten().collect();
        let mut per_solver = serde_json::Map::new();
        for (si, solver) in SOLVERS.iter().enumerate() {
            if args.ours_only && si > 0 {
                continue;
            }
            let mut times = best[si].clone();
            times.sort_unstable();
            let mut st = Stats {
                median_ns: quantile_sorted(&times, 0.5),
                p99_ns: quantile_sorted(&times, 0.99),
                max_ns: *times.last().unwrap_or(&0),
                qps: total,
                ..Stats::default()
            };
            for (i, qp) in all.iter().enumerate() {
                let o = &first[si][i];
                let reference: &[f64] = if si == 0 { &qp.x } else { &first[0][i].x };
                let diff =
                    o.x.iter()
                        .zip(reference)
                        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
                st.max_abs_diff = st
                    .max_abs_diff
                    .max(if diff.is_nan() { f64::INFINITY } else { diff });
                st.max_violation = st.max_violation.max(qp.violation(&o.x));
                let j_ours = qp.objective(&first[0][i].x);
                let excess = (qp.objective(&o.x) - j_ours) / j_ours.abs().max(1.0);
                if si > 0 {
                    st.objective_excess_max = if i == 0 {
                        excess
                    } else {
                        st.objective_excess_max.max(excess)
                    };
                }
                st.iterations_max = st.iterations_max.max(o.iterations);
                st.failed += usize::from(!o.solved);
            }
            per_solver.insert(
                solver.to_string(),
                json!({
                    "median_ns": st.median_ns,
                    "p99_ns": st.p99_ns,
                    "max_ns": st.max_ns,
                    "max_abs_diff": st.max_abs_diff,
                    "iterations_max": st.iterations_max,
                    "max_violation": st.max_violation,
                    "objective_excess_max": st.objective_excess_max,
                    "failed": st.failed,
                    "qps": st.qps,
                }),
            );
            if si == 0 {
                // Time against working-set changes: the cost per iteration.
                let mut by_iter: std::collections::BTreeMap<u32, Vec<u64>> = Default::default();
                for (i, o) in first[0].iter().enumerate() {
                    by_iter.entry(o.iterations).or_default().push(best[0][i]);
                }
                let line: Vec<String> = by_iter
                    .iter_mut()
                    .map(|(it, v)| {
                        v.sort_unstable();
                        format!(
                            "{it}: {} x {:.2}/{:.2} us",
                            v.len(),
                            quantile_sorted(v, 0.5) as f64 / 1e3,
                            *v.last().unwrap_or(&0) as f64 / 1e3
                        )
                    })
                    .collect();
                eprintln!(
                    "solver-compare: {controller} ours by iterations (count x median/max): {}",
                    line.join(", ")
                );
            }
            table.push((controller, *solver, st));
        }
        report.insert(controller.into(), Value::Object(per_solver));
    }

    println!(
        "QP sequences: {} ({}), {} repetitions, time = per-QP minimum",
        sequences
            .iter()
            .map(|s| s.0.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        method.name(),
        args.reps.max(1)
    );
    println!(
        "{:<8} {:<9} {:>6} {:>10} {:>10} {:>10} {:>8} {:>14} {:>10} {:>10} {:>11} {:>6}",
        "QP",
        "solver",
        "QPs",
        "median us",
        "p99 us",
        "max us",
        "iter max",
        "max|x-x_ours|",
        "max viol",
        "dJ max",
        "median/ours",
        "failed"
    );
    for (controller, solver, st) in &table {
        let ours = table
            .iter()
            .find(|t| t.0 == *controller && t.1 == "ours")
            .map_or(1, |t| t.2.median_ns.max(1));
        println!(
            "{:<8} {:<9} {:>6} {:>10.2} {:>10.2} {:>10.2} {:>8} {:>14.2e} {:>10.1e} {:>10.1e} {:>10.1}x {:>6}",
            controller,
            solver,
            st.qps,
            st.median_ns as f64 / 1e3,
            st.p99_ns as f64 / 1e3,
            st.max_ns as f64 / 1e3,
            st.iterations_max,
            st.max_abs_diff,
            st.max_violation,
            st.objective_excess_max,
            st.median_ns as f64 / ours as f64,
            st.failed
        );
    }

    if let Some(path) = &args.json {
        if let Some(d) = std::path::Path::new(path)
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
        {
            std::fs::create_dir_all(d).map_err(|e| format!("{}: {e}", d.display()))?;
        }
        let text = serde_json::to_string_pretty(&Value::Object(report)).map_err(|e| e.to_string())?;
        std::fs::write(path, text + "\n").map_err(|e| format!("{path}: {e}"))?;
        eprintln!("solver-compare: wrote {path}");
    }
    Ok(())
}
