//! `plant compare`: SMPC, MBD and the coupled MPC on one scenario (or every built-in), with
//! the table of their metrics and the figures.

use super::simulate::simulate_to;
use super::{failed_runs, stop_flag};
use crate::figures::{write_figures, Track, FIGURES};
use crate::progress::progress_bar;
use controller::ControllerKind;
use plant_sim::metrics::Summary;
use plant_sim::output::{claim_dir, remove_owned};
use plant_sim::report::{
    comparison_csv, comparison_markdown, headline_table, path_verdict, results_table, ResultRow,
};
use plant_sim::scenario::BUILTIN;
use plant_sim::stop::{signal_name, Stop};
use plant_sim::{PlantError, Precision, Scenario, SimResult};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// A built-in scenario name or a TOML scenario file.
    #[arg(
        long,
        value_name = "NAME|FILE.toml",
        required_unless_present = "all",
        conflicts_with = "all"
    )]
    scenario: Option<String>,
    /// Every built-in scenario, one report (DIR/report.md) [default DIR: out/compare-all].
    #[arg(long)]
    all: bool,
    /// Overrides the scenario's disturbance seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Runs each scenario for this long instead of its own duration, s (a quick look: the
    /// tables are then not the paper's experiment).
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// Output directory [default: out/compare-<scenario>].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

pub fn exec(args: Args) -> Result<(), PlantError> {
    let runs = Runs {
        seed: args.seed,
        duration: args.duration.map(checked_duration).transpose()?,
    };
    let stop = stop_flag()?;
    if args.all {
        let out = args.out.unwrap_or_else(|| PathBuf::from("out/compare-all"));
        return compare_all(&runs, &out, stop.as_atomic());
    }
    let sc = runs.scenario(Scenario::load(args.scenario.as_deref().unwrap_or_default())?);
    let out = args
        .out
        .unwrap_or_else(|| PathBuf::from(format!("out/compare-{}", sc.name)));
    let cmp = compare_to(&sc, runs.seed, &out, stop.as_atomic())?;
    print!("{}", cmp.markdown);
    println!(
        "-> {} (table.md, table.csv, {}, smpc/, mbd/)",
        out.display(),
        FIGURES.map(|f| f.file).join(", ")
    );
    if let Some(sig) = stop.requested() {
        return Err(PlantError::signal(
            sig,
            format!("{}: stopped; what ran is in {}", signal_name(sig), out.display()),
        ));
    }
    failed_runs(cmp.failures)
}

/// What every run of a comparison shares: the seed and the duration, if overridden.
struct Runs {
    seed: Option<u64>,
    duration: Option<f64>,
}

impl Runs {
    /// The scenario with the overridden duration.
    fn scenario(&self, mut sc: Scenario) -> Scenario {
        if let Some(d) = self.duration {
            sc.duration = d;
        }
        sc
    }
}

/// `--duration`: positive, finite, and at most the longest scenario (10^7 ticks at the
/// built-ins' Ts, checked again with the scenario's own Ts when it loads).
fn checked_duration(d: f64) -> Result<f64, PlantError> {
    if d.is_finite() && d > 0.0 && d <= 1e6 {
        Ok(d)
    } else {
        Err(PlantError::usage(format!(
            "--duration must be in (0, 1e6] s, got {d:?}"
        )))
    }
}

/// Every built-in scenario into `out/<name>`, and `out/report.md` with every table. The
/// scenarios run side by side on the cores (rayon), their tables in the built-ins' order.
fn compare_all(runs: &Runs, out: &Path, stop: &dyn Stop) -> Result<(), PlantError> {
    use rayon::prelude::*;
    let _lock = claim_dir(out)?;
    remove_owned(out, &["report.md", "results.md", "headline.md"])?;
    let mut report = String::from("# SMPC, MBD and the coupled MPC on every built-in scenario\n\n");
    report += "Each scenario's directory holds `table.md`, `table.csv`, the figures, and \
               `smpc/`, `mbd/` and `coupled/` with `trajectory.csv` and `summary.json`.\n\n";
    let progress = progress_bar(BUILTIN.len() as u64, "scenarios");
    let done: Vec<Result<Comparison, PlantError>> = BUILTIN
        .par_iter()
        .map(|name| {
            let sc = runs.scenario(Scenario::builtin(name).expect("built-in"));
            let cmp = compare_to(&sc, runs.seed, &out.join(name), stop);
            progress.inc(1);
            cmp
        })
        .collect();
    progress.finish_and_clear();
    let mut failures = Vec::new();
    let mut summaries: Vec<(&str, ControllerKind, Summary)> = Vec::new();
    for (name, cmp) in BUILTIN.iter().zip(done) {
        let cmp = cmp?;
        report += &cmp.markdown;
        report += &figure_links(name);
        report += "\n";
        for line in &cmp.lines {
            println!("{line}");
        }
        failures.extend(cmp.failures);
        summaries.extend(cmp.summaries.into_iter().map(|(m, s)| (*name, m, s)));
    }
    if let Some(sig) = stop.requested() {
        return Err(PlantError::signal(
            sig,
            format!("{}: stopped; what ran is in {}", signal_name(sig), out.display()),
        ));
    }
    let rows: Vec<ResultRow> = summaries
        .iter()
        .map(|(scenario, controller, summary)| ResultRow {
            scenario,
            controller: *controller,
            summary,
        })
        .collect();
    let params = |name: &str| Scenario::builtin(name).map_or("", |s| s.params.name());
    for (file, text) in [
        ("report.md", report),
        ("results.md", results_table(&rows)),
        ("headline.md", headline_table(&rows, params)),
    ] {
        let path = out.join(file);
        std::fs::write(&path, text)
            .map_err(|e| PlantError::run(format!("cannot write {}: {e}", path.display())))?;
    }
    println!(
        "-> {} (every table, with links to the figures; results.md and headline.md: the tables of docs/results.md and the README)",
        out.join("report.md").display()
    );
    failed_runs(failures)
}

/// What `compare_to` made of one scenario.
struct Comparison {
    markdown: String,
    /// One line per controller: the verdict `simulate` prints.
    lines: Vec<String>,
    /// Runs that ended early (their files are written).
    failures: Vec<String>,
    /// Every controller's summary, in [`ControllerKind::ALL`] order.
    summaries: Vec<(ControllerKind, Summary)>,
}

/// Runs every controller (SMPC, MBD, coupled) into DIR/smpc, DIR/mbd, DIR/coupled and writes
/// DIR/table.md, DIR/table.csv and the figures. A run that ends early is reported, not
/// fatal: what it computed is written.
fn compare_to(
    sc: &Scenario,
    seed: Option<u64>,
    out: &Path,
    stop: &dyn Stop,
) -> Result<Comparison, PlantError> {
    let _lock = claim_dir(out)?;
    remove_owned(out, &["table.md", "table.csv"])?;
    let mut done: Vec<(ControllerKind, Summary, SimResult)> = Vec::new();
    for method in ControllerKind::ALL {
        let (summary, run, _) = simulate_to(
            sc,
            method,
            Precision::F64,
            seed,
            &out.join(method.name()),
            None,
            stop,
        )?;
        done.push((method, summary, run));
        if stop.requested().is_some() {
            // The tables of what ran; no figures of a half-done comparison.
            break;
        }
    }
    let runs: Vec<(&str, &Summary)> = done.iter().map(|(m, s, _)| (m.label(), s)).collect();
    let (md, csv) = (comparison_markdown(&sc.name, &runs), comparison_csv(&runs));
    for (file, text) in [("table.md", &md), ("table.csv", &csv)] {
        let path = out.join(file);
        std::fs::write(&path, text)
            .map_err(|e| PlantError::run(format!("cannot write {}: {e}", path.display())))?;
    }
    if stop.requested().is_none() {
        let tracks: Vec<Track> = done
            .iter()
            .map(|(m, _, run)| Track {
                label: m.label(),
                rows: &run.rows,
                method: *m,
                precision: Precision::F64,
            })
            .collect();
        let files = write_figures(sc, &tracks, out)?;
        log::info!("{}: {} figures in {}", sc.name, files.len(), out.display());
    }
    let lines = runs
        .iter()
        .map(|(label, s)| {
            format!(
                "{:<14} {:<5} {}, speed dip max {:.4} m/s, overshoot max {:.4} m/s, {} violations",
                sc.name,
                label,
                path_verdict(s),
                s.speed_dip_max,
                s.speed_overshoot_max,
                s.constraint_violations
            )
        })
        .collect();
    let failures = runs
        .iter()
        .filter_map(|(label, s)| s.failure.as_ref().map(|f| format!("{} {label}: {f}", sc.name)))
        .collect();
    Ok(Comparison {
        markdown: md,
        lines,
        failures,
        summaries: done.into_iter().map(|(m, s, _)| (m, s)).collect(),
    })
}

/// The report's line of links to one scenario's tables and figures (relative to report.md).
fn figure_links(dir: &str) -> String {
    let mut s = format!("\nTables: [table.md]({dir}/table.md), [table.csv]({dir}/table.csv). Figures:");
    for (i, f) in FIGURES.iter().enumerate() {
        let name = f.file.trim_end_matches(".png").replace('_', " ");
        s += &format!("{} [{name}]({dir}/{})", if i == 0 { "" } else { "," }, f.file);
    }
    s + ".\n"
}
