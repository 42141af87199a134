//! The CyberShip II simulator as a library: the vessel and its disturbances ([`vessel`]),
//! scenarios ([`scenario`]), the path as the plant owns it ([`path`]), the one stepping loop of a run behind a [`ControlPort`]
//! ([`stepping`]) and its in-process port ([`inprocess`]), metrics ([`metrics`]) and their
//! tables ([`report`]), open-loop replay ([`replay`]), the QP export ([`qp_export`]), the
//! files of a run ([`output`]) and the sweep's generated cases ([`sweep`]).
//!
//! It links no IPC, no plotting, no thread pool and writes nothing to the terminal: the
//! `plant` tool (package `plant`) builds the command line, the two-process loop, the
//! figures and the sweep's runner on it. Errors are a [`PlantError`] the caller matches on.

pub mod error;
pub mod expect;
pub mod faults;
pub mod fmu_plant;
pub mod inprocess;
pub mod metrics;
pub mod names;
pub mod output;
pub mod path;
pub mod precision;
pub mod qp_export;
pub mod replay;
pub mod report;
pub mod scenario;
pub mod stepping;
pub mod stop;
pub mod sweep;
pub mod vessel;

pub use error::PlantError;
pub use inprocess::{simulate, SimOptions, SimResult, Timing};
pub use precision::Precision;
pub use scenario::Scenario;
pub use stepping::{ControlPort, Exchange, Row, RowSink, TickTelemetry};
pub use stop::{Never, Stop};
