//! `plant scenarios [--show NAME]`: the built-in scenarios, or one as a scenario file.

use plant_sim::scenario::{Scenario, BUILTIN};
use plant_sim::PlantError;

#[derive(clap::Args)]
pub struct Args {
    /// Print this built-in scenario as a TOML scenario file.
    #[arg(long, value_name = "NAME")]
    show: Option<String>,
}

pub fn exec(args: Args) -> Result<(), PlantError> {
    match args.show {
        Some(name) => {
            let sc = Scenario::builtin(&name).ok_or_else(|| {
                PlantError::usage(format!(
                    "unknown built-in scenario '{name}' (one of {})",
                    BUILTIN.join(", ")
                ))
            })?;
            print!("{}", sc.to_toml());
        }
        None => {
            for name in BUILTIN {
                let sc = Scenario::builtin(name).expect("built-in");
                println!("{name:<12} {}", sc.description);
            }
        }
    }
    Ok(())
}
