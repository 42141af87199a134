//! Per-QP times of this project's solver on a QP export (`plant simulate --dump-qp FILE`),
//! for a comparison with another solver run elsewhere on the same file
//! (`benches/scripts/daqp-compare.py` runs DAQP from its Python package against it).
//!
//! Each controller's sequence (heading, surge) is solved in tick order as in the loop (see
//! `benches::solvers`): set up once per Hessian, untimed (a setup clears the working set);
//! per QP the timed work is the solve for the new linear term and bounds, warm-started from
//! the previous QP's working set, its factor and multipliers. The sequence runs `--reps`
//! times from a fresh solver, after one untimed pass (the process's first touch of its
//! memory is not the solver's work); a QP's time is its minimum over the repetitions. With `--cold`
//! each repetition also solves the sequence from the empty working set every QP.
//!
//! The JSON written (`--json`): `{file, reps, cold, heading: [...], surge: [...]}`, one entry
//! per QP in sequence order: `index` (in its controller's sequence), `tick`, `new_setup`,
//! `ours_ns`, `iterations` (working-set changes), `solved`, `x` (the first repetition's
//! solution), and with `--cold` also `cold_ns`, `cold_iterations`.

use benches::qpdata::{self, QpRecord};
use benches::solvers::{self, Outcome};
use clap::Parser;
use serde_json::{json, Value};

#[derive(Parser)]
#[command(
    name = "qp-times",
    about = "Per-QP times of our solver on a QP export, warm-started along the sequence"
)]
struct Args {
    /// The QP export (JSON lines of `plant simulate --dump-qp`).
    #[arg(long)]
    qp: String,
    /// Write the per-QP times here (JSON).
    #[arg(long)]
    json: String,
    /// Repetitions of the sequence (a QP's time is its minimum).
    #[arg(long, default_value_t = 20)]
    reps: usize,
    /// Also time every QP from the empty working set.
    #[arg(long)]
    cold: bool,
    /// Leave out the surge QPs (only the heading sequence).
    #[arg(long)]
    heading_only: bool,
}

fn main() {
    if let Err(e) = run() {
        eprintln!("qp-times: {e}");
        std::process::exit(2);
    }
}

/// One pass over the sequence with a fresh solver.
fn pass(seq: &[QpRecord], fresh: &[bool], cold: bool) -> Result<Vec<Outcome>, String> {
    let n = seq[0].n();
    let mut s = if cold {
        solvers::ours_cold(n)
    } else {
        solvers::ours(n)
    }
    .ok_or_else(|| format!("no adapter for n = {n} (30: heading, 5: surge)"))?;
    Ok(seq.iter().zip(fresh).map(|(qp, new)| s.solve(qp, *new)).collect())
}

fn run() -> Result<(), String> {
    let args = Args::parse();
    let qps = qpdata::read_file(&args.qp)?;
    let reps = args.reps.max(1);
    let mut report = serde_json::Map::new();
    report.insert("file".into(), json!(args.qp));
    report.insert("reps".into(), json!(reps));
    report.insert("cold".into(), json!(args.cold));
    let controllers: &[&str] = if args.heading_only {
        &["heading"]
    } else {
        &["heading", "surge"]
    };
    for controller in controllers {
        let seq = qpdata::of_controller(&qps, controller);
        if seq.is_empty() {
            continue;
        }
        for qp in &seq {
            let (n, m) = (qp.n(), qp.a.len());
            if qp.h.len() != n
                || qp.h.iter().any(|r| r.len() != n)
                || m != n
                || qp.a.iter().any(|r| r.len() != n)
                || [qp.lb.len(), qp.ub.len(), qp.lba.len(), qp.uba.len()] != [n; 4]
            {
                return Err(format!(
                    "{}: {controller} QP at tick {}: shapes do not match n = {n} variables and m = n rows",
                    args.qp, qp.tick
                ));
            }
        }
        let fresh = qpdata::new_matrices(&seq);
        let mut warm_best = vec![u64::MAX; seq.len()];
        let mut cold_best = vec![u64::MAX; seq.len()];
        let mut warm_first = Vec::new();
        let mut cold_first = Vec::new();
        // One untimed pass first: the process's first touch of its pages and of the code
        // (page faults, cold caches and predictors) is not the solver's work.
        pass(&seq, &fresh, false)?;
        if args.cold {
            pass(&seq, &fresh, true)?;
        }
        for rep in 0..reps {
            let w = pass(&seq, &fresh, false)?;
            for (b, o) in warm_best.iter_mut().zip(&w) {
                *b = (*b).min(o.ns);
            }
            if rep == 0 {
                warm_first = w;
            }
            if args.cold {
                let c = pass(&seq, &fresh, true)?;
                for (b, o) in cold_best.iter_mut().zip(&c) {
                    *b = (*b).min(o.ns);
                }
                if rep == 0 {
                    cold_first = c;
                }
            }
        }
        let rows: Vec<Value> = seq
            .iter()
            .enumerate()
            .map(|(i, qp)| {
                let o = &warm_first[i];
                let mut row = json!({
                    "index": i,
                    "tick": qp.tick,
                    "new_setup": fresh[i],
                    "ours_ns": warm_best[i],
                    "iterations": o.iterations,
                    "solved": o.solved,
                    "x": o.x,
                });
                if args.cold {
                    row["cold_ns"] = json!(cold_best[i]);
                    row["cold_iterations"] = json!(cold_first[i].iterations);
                }
                row
            })
            .collect();
        eprintln!(
            "qp-times: {}: {controller}: {} QPs, {reps} repetitions",
            args.qp,
            seq.len()
        );
        report.insert(controller.to_string(), Value::Array(rows));
    }
    if let Some(d) = std::path::Path::new(&args.json)
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
    {
        std::fs::create_dir_all(d).map_err(|e| format!("{}: {e}", d.display()))?;
    }
    let text = serde_json::to_string(&Value::Object(report)).map_err(|e| e.to_string())?;
    std::fs::write(&args.json, text + "\n").map_err(|e| format!("{}: {e}", args.json))
}
