//! The QP solver on the 19 problems of qpbenchmark's Maros-Meszaros "dense positive definite
//! subset" (vendored in tests/data/maros-meszaros/), against DAQP from its Python package
//! where it is installed, in qpbenchmark's terms (`benches::maros_meszaros`): success at the
//! "default" (tolerance 1) and "high accuracy" (1e-9) criteria, the three residuals,
//! working-set changes, setup and solve time.
//!
//!     cargo run --release -p benches --bin maros-meszaros [-- --reps 5 --max-iter 400 --no-daqp]
//!
//! Each problem is solved cold (empty working set) with default settings (`--max-iter`,
//! `--adds-per-step`, `--bland-after`, `--pivot-tol` change those of ours, for experiments): set up and solved `--reps` times on one solver after one
//! untimed round (a fresh solver's first touch of its memory); a time is its minimum over
//! the repetitions. DAQP runs in benches/scripts/maros-meszaros-daqp.py on the same
//! files (its own C timers, default settings, also the minimum of `--reps` solves).
//! DAQP's iteration count is its loop passes: the last finds the iterate optimal, so its
//! working-set changes are about one fewer.
//!
//! Exit codes: 0 done (whatever was solved), 2 bad input (data, arguments, the DAQP
//! script failed).

use benches::maros_meszaros::{self as mm, Accuracy, Problem, Residuals, Solution};
use clap::Parser;
use controller::qp::QpSettings;
use std::path::PathBuf;
use std::process::Command;

#[derive(Parser)]
#[command(
    name = "maros-meszaros",
    about = "The QP solver on qpbenchmark's Maros-Meszaros dense positive definite subset, against DAQP"
)]
struct Args {
    /// The folder of the converted problems (default: tests/data/maros-meszaros).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Solves per problem and solver (a time is the minimum).
    #[arg(long, default_value_t = 5)]
    reps: usize,
    /// Our budget of working-set changes (default: the solver's default, 400).
    #[arg(long)]
    max_iter: Option<u16>,
    /// Our `adds_per_step` (default: the solver's default).
    #[arg(long)]
    adds_per_step: Option<u16>,
    /// Our `bland_after` (default: the solver's default).
    #[arg(long)]
    bland_after: Option<u16>,
    /// Our `pivot_tol` (default: the solver's default).
    #[arg(long)]
    pivot_tol: Option<f64>,
    /// Leave DAQP out.
    #[arg(long)]
    no_daqp: bool,
    /// Only the problems named (repeatable).
    #[arg(long)]
    problem: Vec<String>,
}

fn main() {
    if let Err(e) = run() {
        eprintln!("maros-meszaros: {e}");
        std::process::exit(2);
    }
}

fn run() -> Result<(), String> {
    let args = Args::parse();
    if args.reps == 0 {
        return Err("--reps must be at least 1".into());
    }
    let dir = args.data.clone().unwrap_or_else(mm::data_dir);
    let mut names = mm::names(&dir)?;
    if !args.problem.is_empty() {
        for p in &args.problem {
            if !names.contains(p) {
                return Err(format!("no problem {p:?} in {}", dir.display()));
            }
        }
        names.retain(|n| args.problem.contains(n));
    }
    let problems: Vec<Problem> = names
        .iter()
        .map(|n| mm::read(&dir, n))
        .collect::<Result<_, _>>()?;
    if let Some(p) = problems.iter().find(|p| !mm::instantiated(p.n(), p.m())) {
        return Err(format!(
            "{}: n = {}, m = {} is not a size the solver is instantiated at (those of the \
             vendored set; add it in benches::maros_meszaros)",
            p.name,
            p.n(),
            p.m()
        ));
    }
    let mut settings = QpSettings::<f64>::default();
    if let Some(k) = args.max_iter {
        settings.max_iter = k;
    }
    if let Some(k) = args.adds_per_step {
        settings.adds_per_step = k;
    }
    if let Some(k) = args.bland_after {
        settings.bland_after = k;
    }
    if let Some(v) = args.pivot_tol {
        settings.pivot_tol = v;
    }
    let ours: Vec<Solution> = problems
        .iter()
        .map(|p| mm::solve_ours(p, settings, args.reps + 1))
        .collect();
    let daqp = if args.no_daqp {
        None
    } else {
        daqp(&dir, args.reps, &problems)?
    };
    print_table(&problems, &ours, daqp.as_deref());
    Ok(())
}

/// DAQP's answers from the script, in the problems' order; `None` if daqp is not installed.
fn daqp(dir: &std::path::Path, reps: usize, problems: &[Problem]) -> Result<Option<Vec<Solution>>, String> {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/maros-meszaros-daqp.py");
    let have = Command::new("python3").args(["-c", "import daqp"]).output();
    if !have.is_ok_and(|o| o.status.success()) {
        eprintln!("maros-meszaros: DAQP left out (python3 with `daqp` not found: pip install daqp)");
        return Ok(None);
    }
    let out = Command::new("python3")
        .arg(&script)
        .arg(dir)
        .args(["--reps", &reps.to_string()])
        .output()
        .map_err(|e| format!("{}: {e}", script.display()))?;
    if !out.status.success() {
        return Err(format!(
            "{} failed: {}",
            script.display(),
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let mut by_name = std::collections::HashMap::new();
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let v: serde_json::Value = serde_json::from_str(line).map_err(|e| format!("DAQP output: {e}"))?;
        let name = v["name"].as_str().unwrap_or_default().to_string();
        by_name.insert(name, v);
    }
    let floats = |v: &serde_json::Value| -> Vec<f64> {
        v.as_array()
            .map(|a| a.iter().filter_map(|x| x.as_f64()).collect())
            .unwrap_or_default()
    };
    let mut sols = Vec::new();
    for p in problems {
        let v = by_name
            .get(&p.name)
            .ok_or_else(|| format!("DAQP output lacks {}", p.name))?;
        let lam = floats(&v["lam"]);
        let n = p.n();
        let (z_box, z_rows) = if lam.len() == n + p.m() {
            (lam[..n].to_vec(), lam[n..].to_vec())
        } else {
            (vec![], vec![])
        };
        sols.push(Solution {
            found: v["found"].as_bool().unwrap_or(false),
            status: format!("exitflag {}", v["exitflag"]),
            x: floats(&v["x"]),
            z_box,
            z_rows,
            iterations: v["iterations"].as_u64().unwrap_or(0) as u32,
            setup_ns: v["setup_ns"].as_u64().unwrap_or(0),
            solve_ns: v["solve_ns"].as_u64().unwrap_or(0),
        });
    }
    Ok(Some(sols))
}

fn yes(b: bool) -> &'static str {
    if b {
        "yes"
    } else {
        "no"
    }
}

fn us(ns: u64) -> String {
    format!("{:.1}", ns as f64 / 1e3)
}

fn print_table(problems: &[Problem], ours: &[Solution], daqp: Option<&[Solution]>) {
    let mut solvers: Vec<(&str, &[Solution])> = vec![("ours", ours)];
    if let Some(d) = daqp {
        solvers.push(("DAQP", d));
    }
    println!(
        "| problem | n | m | solver | status | default | high acc. | iterations | setup us | solve us | primal res. | dual res. | gap |"
    );
    println!("|---|---:|---:|---|---|---|---|---:|---:|---:|---:|---:|---:|");
    let mut res: Vec<Vec<Residuals>> = vec![Vec::new(); solvers.len()];
    for (k, p) in problems.iter().enumerate() {
        for (s, (name, sols)) in solvers.iter().enumerate() {
            let sol = &sols[k];
            let r = mm::residuals(p, sol);
            res[s].push(r);
            println!(
                "| {} | {} | {} | {name} | {} | {} | {} | {} | {} | {} | {:.1e} | {:.1e} | {:.1e} |",
                p.name,
                p.n(),
                p.m(),
                sol.status,
                yes(r.success(sol.found, Accuracy::Default)),
                yes(r.success(sol.found, Accuracy::High)),
                sol.iterations,
                us(sol.setup_ns),
                us(sol.solve_ns),
                r.primal,
                r.dual,
                r.gap,
            );
        }
    }
    println!();
    println!("| solver | solved (default) | solved (high accuracy) | total setup + solve ms |");
    println!("|---|---:|---:|---:|");
    for (s, (name, sols)) in solvers.iter().enumerate() {
        let count = |acc| {
            res[s]
                .iter()
                .zip(sols.iter())
                .filter(|(r, sol)| r.success(sol.found, acc))
                .count()
        };
        let total: u64 = sols.iter().map(|s| s.setup_ns + s.solve_ns).sum();
        println!(
            "| {name} | {} / {} | {} / {} | {:.2} |",
            count(Accuracy::Default),
            problems.len(),
            count(Accuracy::High),
            problems.len(),
            total as f64 / 1e6
        );
    }
    if let Some(d) = daqp {
        println!();
        println!("Ours against DAQP per problem (both solved at \"default\"): iterations ratio (ours / (DAQP's - 1)), time ratio (setup + solve)");
        println!("| problem | iterations ours / DAQP | time ours / DAQP |");
        println!("|---|---:|---:|");
        for (k, p) in problems.iter().enumerate() {
            let (o, q) = (&ours[k], &d[k]);
            if !(res[0][k].success(o.found, Accuracy::Default)
                && res[1][k].success(q.found, Accuracy::Default))
            {
                continue;
            }
            let changes = q.iterations.saturating_sub(1).max(1) as f64;
            let t = (o.setup_ns + o.solve_ns) as f64 / ((q.setup_ns + q.solve_ns).max(1)) as f64;
            println!(
                "| {} | {} / {} = {:.2} | {:.2} |",
                p.name,
                o.iterations,
                q.iterations.saturating_sub(1),
                o.iterations as f64 / changes,
                t
            );
        }
    }
}
