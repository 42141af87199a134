//! The subcommands of `plant`, one module each: its arguments (a clap `Args`), turned once
//! into checked options, and its run (`exec`). What several share is here: the stop flag
//! of SIGINT/SIGTERM, the exit of a run whose files are written, the value parser of the
//! named enums.

// The arguments' doc comments are their `--help` text, where `<scenario>` is a placeholder
// for the user, not an HTML tag.
#![allow(rustdoc::invalid_html_tags)]

pub mod compare;
pub mod fmu;
pub mod hil;
pub mod replay;
pub mod scenarios;
pub mod simulate;
pub mod sweep;
pub mod sweep_merge;
pub mod test;

use clap::{Parser, Subcommand};
use plant_sim::metrics::Summary;
use plant_sim::names::Named;
use plant_sim::PlantError;
use shm_bridge::signals::StopFlag;
use std::path::Path;

/// The command line of `plant`.
#[derive(Parser)]
#[command(
    name = "plant",
    version,
    about = "CyberShip II path following with MPC: standard surge MPC (SMPC) against model-based decoupling (MBD), and a coupled MPC as the baseline"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Subcommand)]
pub enum Command {
    /// List the built-in scenarios, or print one as TOML.
    Scenarios(scenarios::Args),
    /// Run one scenario closed-loop in-process; writes trajectory.csv and summary.json.
    Simulate(simulate::Args),
    /// Run SMPC, MBD and the coupled MPC on the same scenario: a table of their metrics (table.md, table.csv) and PNG figures.
    Compare(compare::Args),
    /// The plant process driving a controller node: a controller-node process over iceoryx2
    /// shared memory, or the node firmware under QEMU (`--link qemu`) or on a board
    /// (`--link serial:PATH`).
    ///
    /// One plant and one controller node own a service: a second of either is refused (exit
    /// 2, naming the pid that owns it). SIGINT/SIGTERM stop the run at the next tick with
    /// every row so far (exit 130 / 143).
    Hil(Box<hil::Args>),
    /// Every controller over a map of generated cases: turn angle x commanded speed x
    /// parameter set x disturbance (docs/formats.md, "Sweep spec file"). Writes DIR/cases.csv
    /// (a row per case and controller, in the spec's order whatever --jobs), DIR/report.md,
    /// the figures and DIR/manifest.json. SIGINT/SIGTERM stop it keeping the finished rows
    /// (DIR/missing.txt names the rest; exit 130 / 143).
    Sweep(sweep::Args),
    /// Merges the directories of `plant sweep --shard K/N` (every K of one N, one spec, one
    /// build) into exactly what the unsharded sweep writes.
    SweepMerge(sweep_merge::Args),
    /// Open-loop plant only: replay an input CSV (t,tau_x,tau_z), zero-order hold, RK4 at 0.01 s.
    Replay(replay::Args),
    /// Hard-loop test suites: every scenario file under the paths with its faults (`[[fault]]`)
    /// and expectations (`[[expect]]`), judged by the plant; DIR/report.md and a JUnit report
    /// (--junit). Exit 0 when every expectation holds, 1 when one fails, 2 for a bad file.
    Test(test::Args),
    /// The vessel as an FMI 3.0 co-simulation FMU (DIR/CyberShip2.fmu): inputs tau_x, tau_z;
    /// outputs x, y, psi, u, v, r; the initial state, the parameter set and the disturbance
    /// as parameters; RK4 at 0.01 s inside each step. Built from this source tree with cargo.
    Fmu(fmu::Args),
}

impl Command {
    /// Runs the subcommand.
    pub fn exec(self) -> Result<(), PlantError> {
        match self {
            Command::Scenarios(a) => scenarios::exec(a),
            Command::Simulate(a) => simulate::exec(a),
            Command::Compare(a) => compare::exec(a),
            Command::Hil(a) => hil::exec(*a),
            Command::Sweep(a) => sweep::exec(a),
            Command::SweepMerge(a) => sweep_merge::exec(a),
            Command::Replay(a) => replay::exec(a),
            Command::Test(a) => test::exec(a),
            Command::Fmu(a) => fmu::exec(a),
        }
    }
}

/// A clap value parser for a [`Named`] enum: `--help` lists the names, a wrong one is an
/// error that lists them.
pub fn named<E: Named>() -> impl clap::builder::TypedValueParser<Value = E> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(E::names()).try_map(|s: String| E::parse(&s))
}

/// SIGINT and SIGTERM stop a run at the next tick boundary from now on.
pub fn stop_flag() -> Result<StopFlag, PlantError> {
    StopFlag::install().map_err(|e| PlantError::run(format!("cannot catch signals: {e}")))
}

/// The exit of a run whose files are written: 128 + signal if a signal stopped it, 1 if it
/// ended early, else success.
pub fn ended(summary: &Summary, out: &Path) -> Result<(), PlantError> {
    if let Some(s) = &summary.stopped {
        return Err(PlantError::signal(
            s.signo,
            format!(
                "{} at tick {}: the run stopped there; its {} rows and summary are in {}",
                s.signal,
                s.tick,
                summary.ticks,
                out.display()
            ),
        ));
    }
    match &summary.failure {
        Some(why) => Err(PlantError::run(format!(
            "{why}; the {} rows before it are in {}",
            summary.ticks,
            out.display()
        ))),
        None => Ok(()),
    }
}

/// Exit 1 naming the runs that ended early, if any did (their files are written).
pub fn failed_runs(failures: Vec<String>) -> Result<(), PlantError> {
    if failures.is_empty() {
        Ok(())
    } else {
        Err(PlantError::run(format!(
            "{} run(s) ended early (their files are written): {}",
            failures.len(),
            failures.join("; ")
        )))
    }
}

/// `--plant FILE.fmu` and `--plant-param NAME=VALUE`, shared by `simulate` and `hil`: a
/// plant of the user's in place of the built-in one (docs/fmu.md, "A plant of your own").
#[derive(clap::Args, Clone, Debug, Default)]
pub struct PlantArgs {
    /// Run against this FMI 3.0 or 2.0 co-simulation FMU instead of the built-in CyberShip II
    /// (its variables mapped by the scenario's `[plant]` section, else by the names of
    /// `plant fmu`'s FMU: tau_x, tau_z in; x, y, psi, u, v, r out; x0 .. r0 the initial state).
    #[arg(long, value_name = "FILE.fmu")]
    pub plant: Option<std::path::PathBuf>,
    /// Set the FMU's parameter NAME to VALUE (a number, an integer or true/false) before
    /// its initialization; repeatable; over the scenario's `[plant]` parameters.
    #[arg(long, value_name = "NAME=VALUE")]
    pub plant_param: Vec<String>,
}

impl PlantArgs {
    /// The scenario with the FMU of `--plant` (over its own `[plant] fmu`) and the
    /// parameters of `--plant-param`, and its FMU opened, mapped and initialized once to
    /// check it: a bad FMU is an error here (exit 2), before a run touches anything.
    pub fn apply(&self, sc: &mut plant_sim::Scenario) -> Result<(), PlantError> {
        use plant_sim::fmu_plant::{FmuPlant, PlantSection};
        if let Some(p) = &self.plant {
            let fmu = p.display().to_string();
            sc.plant = Some(match sc.plant.take() {
                Some(section) => PlantSection { fmu, ..section },
                None => PlantSection::new(fmu),
            });
        }
        if !self.plant_param.is_empty() {
            let Some(section) = sc.plant.as_mut() else {
                return Err(PlantError::usage(
                    "--plant-param sets a parameter of an FMU plant: give --plant FILE.fmu (or a scenario with [plant])",
                ));
            };
            for p in &self.plant_param {
                let bad = |why: &str| PlantError::usage(format!("--plant-param {p:?}: {why}"));
                let (name, value) = p.split_once('=').ok_or_else(|| bad("needs NAME=VALUE"))?;
                let name = name.trim();
                if name.is_empty() {
                    return Err(bad("needs NAME=VALUE"));
                }
                #[derive(serde::Deserialize)]
                struct One {
                    v: toml::Value,
                }
                let v = toml::from_str::<One>(&format!("v = {}", value.trim()))
                    .ok()
                    .map(|o| o.v)
                    .filter(|v| {
                        matches!(
                            v,
                            toml::Value::Float(_) | toml::Value::Integer(_) | toml::Value::Boolean(_)
                        )
                    })
                    .ok_or_else(|| bad("VALUE must be a number, an integer or true/false"))?;
                section.parameters.insert(name.to_string(), v);
            }
        }
        if let Some(section) = &sc.plant {
            drop(FmuPlant::new(sc, section)?);
        }
        Ok(())
    }
}
