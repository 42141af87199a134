//! The `plant` tool over the simulator library ([`plant_sim`]): one module per subcommand
//! ([`commands`]: its arguments, turned once into checked options, and its run), the plant
//! process of the two-process loop ([`hil`]), the figures ([`figures`]), the sweep's runner
//! and report ([`sweep`]) and the terminal's progress display ([`progress`]). The binary
//! (`src/main.rs`) parses the command line, dispatches, and decides the exit code.

pub mod commands;
pub mod figures;
pub mod hil;
pub mod progress;
pub mod sweep;

pub use plant_sim::PlantError;
