//! `plant sweep`: every controller over a map of generated cases.

use super::stop_flag;
use crate::sweep::{Outcome, Shard};
use plant_sim::stop::signal_name;
use plant_sim::sweep::spec::Spec;
use plant_sim::PlantError;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// A built-in spec (quick, default, coupled) or a TOML spec file.
    #[arg(long, value_name = "NAME|FILE.toml")]
    spec: String,
    /// Output directory.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Run only the K-th of N disjoint slices (1 <= K <= N); `plant sweep-merge` joins
    /// the N directories into the unsharded result. Report and figures come from the merge.
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Threads running cases (1 to 1024) [default: the cores available].
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=1024))]
    jobs: Option<u16>,
}

pub fn exec(args: Args) -> Result<(), PlantError> {
    let spec = Spec::load(&args.spec)?;
    let shard = args.shard.as_deref().map_or(Ok(Shard::ALL), Shard::parse)?;
    let jobs = args.jobs.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        usize::from,
    );
    let stop = stop_flag()?;
    let start = std::time::Instant::now();
    let done = crate::sweep::run(&spec, &args.out, shard, jobs, stop.as_atomic())?;
    swept(
        &spec.name,
        &done,
        &args.out,
        start.elapsed().as_secs_f64(),
        shard,
        jobs,
    )
}

/// What `plant sweep` and `sweep-merge` print, and their exit: 128 + signal if a signal
/// stopped the sweep (its finished rows written).
pub fn swept(
    name: &str,
    done: &Outcome,
    out: &Path,
    secs: f64,
    shard: Shard,
    jobs: usize,
) -> Result<(), PlantError> {
    let slice = if shard == Shard::ALL {
        String::new()
    } else {
        format!(" (slice {}/{})", shard.k, shard.n)
    };
    println!(
        "{name}{slice}: {} of {} runs in {secs:.1} s on {jobs} thread(s), {} did not end ok -> {}",
        done.rows,
        done.expected,
        done.not_ok,
        out.join(crate::sweep::CASES).display()
    );
    for f in &done.written {
        println!("  {}", f.display());
    }
    if let Some(sig) = done.stopped {
        return Err(PlantError::signal(
            sig,
            format!(
                "{}: the sweep stopped; its {} finished runs are in {}, the rest named in {}",
                signal_name(sig),
                done.rows,
                out.join(crate::sweep::CASES).display(),
                out.join(crate::sweep::MISSING).display()
            ),
        ));
    }
    Ok(())
}
