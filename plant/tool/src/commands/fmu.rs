//! `plant fmu`: the CyberShip II plant as an FMI 3.0 co-simulation FMU, built from this
//! source tree's `plant/fmu` crate (outside the workspace: fmi-export and its hundred crates
//! are built only here) and packed by its `plant-fmu-pack`.

use plant_sim::PlantError;
use std::path::{Path, PathBuf};
use std::process::Command;

#[derive(clap::Args)]
pub struct Args {
    /// Directory to write CyberShip2.fmu into (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

/// The `plant/fmu` crate of the tree this binary was built from.
fn crate_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("fmu")
}

pub fn exec(args: Args) -> Result<(), PlantError> {
    if !cfg!(all(target_os = "linux", target_arch = "x86_64")) {
        return Err(PlantError::usage(
            "plant fmu packs x86_64-linux binaries only in this version",
        ));
    }
    let dir = crate_dir();
    let manifest = dir.join("Cargo.toml");
    if !manifest.is_file() {
        return Err(PlantError::usage(format!(
            "plant fmu builds the FMU from the source tree this plant was built from: {} is not there",
            manifest.display()
        )));
    }
    std::fs::create_dir_all(&args.out)
        .map_err(|e| PlantError::usage(format!("--out {}: {e}", args.out.display())))?;
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let status = Command::new(&cargo)
        .args(["build", "--release", "--quiet", "--manifest-path"])
        .arg(&manifest)
        .status()
        .map_err(|e| {
            PlantError::run(format!(
                "cannot run {cargo} (plant fmu builds {}): {e}",
                dir.display()
            ))
        })?;
    if !status.success() {
        return Err(PlantError::run(format!(
            "cargo build --release --manifest-path {} failed ({status}; its FMI bindings need libclang: apt-get install libclang-dev)",
            manifest.display()
        )));
    }
    let fmu = args.out.join("CyberShip2.fmu");
    let pack = dir.join("target/release/plant-fmu-pack");
    let status = Command::new(&pack)
        .arg(&fmu)
        .status()
        .map_err(|e| PlantError::run(format!("cannot run {}: {e}", pack.display())))?;
    if !status.success() {
        return Err(PlantError::run(format!("{} failed ({status})", pack.display())));
    }
    Ok(())
}
