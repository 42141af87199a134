//! The active-set QP solver both MPCs (and the coupled MPC) run on: the `dense-qp` crate of
//! this workspace, re-exported. It is a crate of its own so that an MPC author can use the
//! solver without the vessel controller (its README section "On its own" and
//! `cargo run -p dense-qp --example dense_qp`).

pub use dense_qp::*;
