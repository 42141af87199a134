//! `plant sweep-merge`: the shards of one sweep into the unsharded result.

use super::sweep::swept;
use crate::sweep::Shard;
use plant_sim::PlantError;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Output directory (not one of the shards').
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// The shard directories, in any order.
    #[arg(value_name = "SHARD_DIR", required = true)]
    shards: Vec<PathBuf>,
}

pub fn exec(args: Args) -> Result<(), PlantError> {
    let start = std::time::Instant::now();
    let done = crate::sweep::merge(&args.out, &args.shards)?;
    swept(
        "merged",
        &done,
        &args.out,
        start.elapsed().as_secs_f64(),
        Shard::ALL,
        1,
    )
}
