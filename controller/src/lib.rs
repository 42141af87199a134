//! The MBD path-following controller of Wang, Zhao and Geng (2020), "A Model-Based
//! Decoupling Method for Surge Speed and Heading Control in Vessel Path Following",
//! as a `no_std`, allocation-free control loop.
//!
//! Modules follow the paper's order: [`model`] (section 2.1, eqs (1)-(6)), [`guidance`]
//! (section 2.2, eqs (7)-(12)), [`discretize`] (eq (14)), [`heading`] (section 3.1, eqs
//! (13)-(20)), [`surge`] (section 3.2, eqs (21)-(29)), on top of the shared incremental MPC
//! ([`mpc`]) and the active-set QP solver ([`qp`]), whose last QPs [`export`] reads out; [`coupled`] is this project's baseline,
//! one MPC over both inputs (not in the paper); [`controller`] wires them into one tick.
//! [`selftest`] closes the loop on the paper's scenario wherever the controller runs.
//!
//! How each equation is read, and where the code departs from the print, is in the
//! project's docs/model.md.
//!
//! # Use
//!
//! Build a [`Controller`] from a [`ControllerConfig`] (here the paper's, from
//! [`selftest::paper_config`]), then once every Ts hand it a [`Measurement`] of the state and
//! apply the [`Command`] it returns until the next tick. The plant is the caller's; here a
//! deliberately crude one (kinematics, first-order surge and yaw rate, no sway). The
//! controller is big (43 KB in f32, 86 KB in f64), so on a host it is boxed.
//! `examples/own_plant.rs` runs the whole scenario against the full vessel model.
//!
//! ```rust
//! use controller::selftest::paper_config;
//! use controller::{Measurement, NoClock, PaperController, StepStatus, ControllerKind};
//!
//! let config = paper_config::<f64>(ControllerKind::Mbd);
//! let (ts, heading, surge) = (config.ts, config.heading, config.surge);
//! let mut ctl = Box::new(PaperController::<f64>::new(config).unwrap());
//!
//! // [x, y, psi, u, v, r]: 1 m east of the first leg (which runs north), heading north at
//! // 0.5 m/s; the controller is to steer back to the line and speed up to 0.8 m/s.
//! let mut s = [0.0, 1.0, 0.0, 0.5, 0.0, 0.0];
//! let mut prev = ctl.last_command();
//! for k in 0..50 {
//!     let out = ctl.step(&Measurement::of_state(k as f64 * ts, s), &mut NoClock);
//!     assert_eq!(out.status, StepStatus::Ok);
//!     let c = out.command;
//!     // The limits of eqs (17) and (25): |tau| <= tau_max, |dtau| <= dtau_max per tick.
//!     assert!(c.tau_z.abs() <= heading.tau_max && c.tau_x.abs() <= surge.tau_max);
//!     assert!((c.tau_z - prev.tau_z).abs() <= heading.dtau_max);
//!     assert!((c.tau_x - prev.tau_x).abs() <= surge.dtau_max);
//!     prev = c;
//!
//!     // The plant, one Euler step of Ts: 0.0775 1/kg is a7 of eq (6a), the drag 0.22 1/s
//!     // makes 0.8 m/s cost 2.3 N, and a positive rudder force turns to port (B of eq (5)).
//!     let [x, y, psi, u, _, r] = s;
//!     s = [
//!         x + ts * u * psi.cos(),
//!         y + ts * u * psi.sin(),
//!         psi + ts * r,
//!         u + ts * (0.0775 * c.tau_x - 0.22 * u),
//!         0.0,
//!         r + ts * (-r - 0.4 * c.tau_z),
//!     ];
//! }
//! // 5 s in: still on the first leg (15 m long), turned to port (psi < 0) toward the line,
//! // the cross-track error down from 1 m (to 0.66 m), and at the commanded 0.8 m/s.
//! let out = ctl.step(&Measurement::of_state(50.0 * ts, s), &mut NoClock);
//! let g = out.telemetry.guidance;
//! assert_eq!((g.leg, out.telemetry.waypoints_reached), (0, 0));
//! assert!(s[2] < 0.0 && g.y_e > 0.0 && g.y_e < 0.8);
//! assert!((s[3] - out.telemetry.u_d).abs() < 0.05);
//! ```
#![no_std]
#![deny(unsafe_code)]
#![deny(missing_docs)]
// Index loops over fixed-size matrices read like the equations they implement; the
// iterator forms clippy suggests obscure which index runs over what.
#![allow(clippy::needless_range_loop)]
// `!(x > tol)` is deliberate throughout: it is also true for NaN, which must fail the test.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod controller;
pub mod coupled;
pub mod decoupled;
pub mod discretize;
pub mod export;
pub mod guidance;
pub mod heading;
pub mod model;
pub mod mpc;
pub mod qp;
pub mod real;
pub mod selftest;
pub mod surge;
mod variant;

pub use controller::{
    Clock, Command, ConfigError, Controller, ControllerConfig, ControllerKind, Measurement, NoClock,
    PaperController, StepOutput, StepStatus, Telemetry,
};
pub use guidance::{BetaMode, GuidanceConfig, GuidanceError};
pub use model::{ParamSet, Vessel, VesselParams, VesselState};
pub use mpc::MpcTuning;
pub use qp::{QpSettings, QpStatus};
pub use real::Real;
pub use surge::SurgeModelForm;
