//! `plant replay`: the plant alone, open loop, on an input CSV.

use super::named;
use controller::{ParamSet, VesselParams, VesselState};
use plant_sim::replay::{read_inputs, replay, write_states};
use plant_sim::PlantError;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Input CSV with header t,tau_x,tau_z.
    #[arg(long, value_name = "FILE.csv")]
    inputs: PathBuf,
    /// Output CSV with header t,x,y,psi,u,v,r.
    #[arg(long, value_name = "FILE.csv")]
    out: PathBuf,
    /// Initial state x,y,psi,u,v,r [default: all zero].
    #[arg(long, value_name = "x,y,psi,u,v,r", allow_hyphen_values = true)]
    x0: Option<String>,
    /// Vessel parameter set: cs2 (Iz = 1.76) or cs2-table-literal (Table 1 as printed, Iz = 17.6).
    #[arg(long, value_parser = named::<ParamSet>(), default_value = "cs2")]
    params: ParamSet,
}

pub fn exec(args: Args) -> Result<(), PlantError> {
    let x0 = match args.x0 {
        None => VesselState::default(),
        Some(s) => parse_x0(&s)?,
    };
    let rows = read_inputs(&args.inputs)?;
    let states = replay(&rows, x0, VesselParams::named(args.params))?;
    write_states(&args.out, &states)?;
    println!("replayed {} input rows -> {}", rows.len(), args.out.display());
    Ok(())
}

fn parse_x0(s: &str) -> Result<VesselState<f64>, PlantError> {
    let vals: Vec<&str> = s.split(',').map(str::trim).collect();
    if vals.len() != 6 {
        return Err(PlantError::usage(format!(
            "--x0 needs six comma-separated numbers x,y,psi,u,v,r, got {} in '{s}'",
            vals.len()
        )));
    }
    let mut a = [0.0; 6];
    for (i, v) in vals.iter().enumerate() {
        a[i] = v.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| {
            PlantError::usage(format!("--x0: '{v}' (field {}) is not a finite number", i + 1))
        })?;
    }
    Ok(VesselState::from_array(a))
}
