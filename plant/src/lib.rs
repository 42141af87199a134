//! The std side of the project: the CyberShip II plant, disturbances, scenarios, metrics
//! and files, behind the `plant` command-line tool.

pub mod error;
pub mod figures;
pub mod hil;
pub mod metrics;
pub mod names;
pub mod output;
pub mod replay;
pub mod report;
pub mod scenario;
pub mod sim;
pub mod stepping;
pub mod sweep;

pub use error::PlantError;
pub use scenario::Scenario;
pub use sim::{simulate, Precision, SimOptions, SimResult};
