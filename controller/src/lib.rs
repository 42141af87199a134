//! The MBD path-following controller of Wang, Zhao and Geng (2020), "A Model-Based
//! Decoupling Method for Surge Speed and Heading Control in Vessel Path Following",
//! as a `no_std`, allocation-free control loop.
//!
//! Modules follow the paper's order: [`model`] (section 2.1, eqs (1)-(6)), [`guidance`]
//! (section 2.2, eqs (7)-(12)), [`discretize`] (eq (14)), [`heading`] (section 3.1, eqs
//! (13)-(20)), [`surge`] (section 3.2, eqs (21)-(29)), on top of the shared incremental MPC
//! ([`mpc`]) and the active-set QP solver ([`qp`]); [`controller`] wires them into one tick.
#![no_std]
#![deny(unsafe_code)]
#![deny(missing_docs)]
// Index loops over fixed-size matrices read like the equations they implement; the
// iterator forms clippy suggests obscure which index runs over what.
#![allow(clippy::needless_range_loop)]
// `!(x > tol)` is deliberate throughout: it is also true for NaN, which must fail the test.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod controller;
pub mod discretize;
pub mod guidance;
pub mod heading;
pub mod model;
pub mod mpc;
pub mod qp;
pub mod real;
pub mod selftest;
pub mod surge;

pub use controller::{
    Clock, Command, ConfigError, Controller, ControllerConfig, Measurement, NoClock, PaperController,
    StepOutput, StepStatus, Telemetry,
};
pub use guidance::{BetaMode, GuidanceConfig};
pub use model::{ParamSet, Vessel, VesselParams, VesselState};
pub use mpc::MpcTuning;
pub use qp::{QpSettings, QpStatus};
pub use real::Real;
pub use surge::{SurgeMethod, SurgeModelForm};
