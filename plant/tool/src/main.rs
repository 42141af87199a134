//! `plant`: the CyberShip II simulator and the paper's experiment (see `plant --help`).
//! Parses the command line, runs the subcommand, and decides the exit code of its error:
//! 2 for bad input, 1 for a run that failed, 128 + the signal for a run a signal stopped.

use clap::Parser;
use plant::commands::Cli;
use plant::PlantError;
use std::process::ExitCode;

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    let cli = Cli::parse();
    match cli.command.exec() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("plant: error: {e}");
            ExitCode::from(exit_code(&e))
        }
    }
}

/// The exit code of an error.
fn exit_code(e: &PlantError) -> u8 {
    match e {
        PlantError::Input(_) => 2,
        PlantError::Run(_) => 1,
        PlantError::Stopped { signal, .. } => (128 + signal).clamp(0, 255) as u8,
    }
}
