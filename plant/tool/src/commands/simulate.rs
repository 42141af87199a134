//! `plant simulate`: one scenario closed-loop in this process.

use super::{ended, named, stop_flag};
use crate::figures::{write_figures, Track, FIGURES};
use controller::ControllerKind;
use plant_sim::expect::Verdict;
use plant_sim::metrics::{summarize, Summary};
use plant_sim::output::{claim_dir, remove_owned, verdicts_failed, write_judged_summary, LOCK_FILE};
use plant_sim::report::path_verdict;
use plant_sim::stop::Stop;
use plant_sim::{simulate, PlantError, Precision, Scenario, SimOptions, SimResult};
use std::io::BufWriter;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// A built-in scenario name or a TOML scenario file.
    #[arg(long, value_name = "NAME|FILE.toml")]
    scenario: String,
    /// The controller: mbd (model-based decoupling), smpc (standard MPC) or coupled (one MPC over both inputs, the baseline).
    #[arg(long, value_parser = named::<ControllerKind>())]
    controller: ControllerKind,
    /// Float type of the controller (the plant stays f64).
    #[arg(long, value_parser = named::<Precision>(), default_value = "f64")]
    precision: Precision,
    /// Overrides the scenario's disturbance seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Output directory [default: out/<scenario>-<controller>].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Write every QP (heading and surge, or the coupled one, each tick) as JSON lines to FILE.
    #[arg(long, value_name = "FILE")]
    dump_qp: Option<PathBuf>,
    /// Also draw the figures of the run (PNG: path, surge, cross-track, heading, added resistance).
    #[arg(long)]
    plot: bool,
    #[command(flatten)]
    plant: super::PlantArgs,
}

pub fn exec(args: Args) -> Result<(), PlantError> {
    let mut sc = Scenario::load(&args.scenario)?;
    args.plant.apply(&mut sc)?;
    let controller = args.controller;
    let out = args
        .out
        .unwrap_or_else(|| PathBuf::from(format!("out/{}-{}", sc.name, controller.name())));
    let stop = stop_flag()?;
    let (summary, result, verdicts) = simulate_to(
        &sc,
        controller,
        args.precision,
        args.seed,
        &out,
        args.dump_qp.as_deref(),
        stop.as_atomic(),
    )?;
    let figures = if args.plot {
        let track = Track {
            label: controller.label(),
            rows: &result.rows,
            method: controller,
            precision: args.precision,
        };
        let files = write_figures(&sc, &[track], &out)?;
        format!(" (and {} figures)", files.len())
    } else {
        String::new()
    };
    println!(
        "{} {} ({}): {}, speed dip max {:.4} m/s, cross-track RMS {}, final {:.4} m, {} violations -> {}{figures}",
        summary.scenario,
        summary.controller,
        summary.precision,
        path_verdict(&summary),
        summary.speed_dip_max,
        summary
            .cross_track_rmse
            .map_or_else(|| "n/a (run < 10 s)".into(), |v| format!("{v:.3} m")),
        summary.cross_track_final,
        summary.constraint_violations,
        out.display()
    );
    print_verdicts(&verdicts);
    ended(&summary, &out)?;
    verdicts_failed(&verdicts, &out)
}

/// A line per expectation: pass or FAIL, what was measured, and where it failed.
pub fn print_verdicts(verdicts: &[Verdict]) {
    for v in verdicts {
        println!(
            "  {} expect[{}] {}: measured {}{}",
            if v.pass { "pass" } else { "FAIL" },
            v.index,
            v.name,
            v.measured,
            v.why.as_ref().map_or(String::new(), |w| format!(" ({w})"))
        );
    }
}

/// One run into `out`: trajectory.csv streamed, summary.json, the QP export if asked for.
pub fn simulate_to(
    sc: &Scenario,
    controller: ControllerKind,
    precision: Precision,
    seed: Option<u64>,
    out: &Path,
    dump_qp: Option<&Path>,
    stop: &dyn Stop,
) -> Result<(Summary, SimResult, Vec<Verdict>), PlantError> {
    let _lock = claim_dir(out)?;
    // A scenario the run's float type cannot hold is refused before anything is touched.
    sc.check(precision)
        .map_err(|e| PlantError::usage(format!("scenario {}: {e}", sc.name)))?;
    // What an earlier run left here is not this run's: its figures beside new data would
    // pass for this run's. Removed only once the run's arguments are known to be good.
    let mut owned = vec!["trajectory.csv", "summary.json", LOCK_FILE];
    owned.extend(FIGURES.iter().map(|f| f.file));
    // The export must not be one of the run's own files (it would interleave with the rows,
    // be overwritten by the summary or a figure, or clobber the lock).
    if let Some(p) = dump_qp {
        let own = |f: &&str| {
            let mine = out.join(f);
            p == mine
                || (p.file_name() == mine.file_name()
                    && p.parent().and_then(|d| d.canonicalize().ok()) == out.canonicalize().ok())
        };
        if owned.iter().any(own) {
            return Err(PlantError::usage(format!(
                "--dump-qp {} is one of the run's own files in {}",
                p.display(),
                out.display()
            )));
        }
    }
    let mut dump = match dump_qp {
        Some(p) => Some(BufWriter::new(std::fs::File::create(p).map_err(|e| {
            PlantError::usage(format!("--dump-qp: cannot create {}: {e}", p.display()))
        })?)),
        None => None,
    };
    owned.retain(|f| *f != LOCK_FILE);
    remove_owned(out, &owned)?;
    let trajectory = out.join("trajectory.csv");
    let result = simulate(
        sc,
        SimOptions {
            method: controller,
            precision,
            seed,
            dump_qp: dump.as_mut().map(|w| w as &mut dyn std::io::Write),
            trajectory: Some(&trajectory),
            keep_rows: true,
            stop,
        },
    )?;
    if let Some(mut w) = dump {
        std::io::Write::flush(&mut w).map_err(|e| PlantError::run(format!("--dump-qp: {e}")))?;
    }
    let summary = summarize(sc, controller.name(), precision.name(), &result, true);
    let verdicts = write_judged_summary(
        &out.join("summary.json"),
        &summary,
        sc,
        &result.rows,
        &result.faults_applied,
        controller.name(),
        Some(&trajectory),
    )?;
    Ok((summary, result, verdicts))
}
