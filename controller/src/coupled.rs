//! A coupled MPC (not in the paper), the baseline the two decoupled controllers are compared
//! with: one QP over the increments of both inputs, tau_z and tau_x, whose prediction keeps
//! the surge-sway-yaw coupling of eq (1b). The formulation, eqs (C1)-(C11), is in
//! docs/model.md, section "A coupled MPC (not in the paper)".
//!
//! Linearized at the straight-line operating point (u0, 0, 0) the model has no coupling at
//! all (the gradients of a4 v r + a5 r^2 vanish at v = r = 0), so this MPC re-linearizes every
//! tick along the trajectory it predicts: the last plan shifted by one tick, rolled out from
//! the measured state (a linear time-varying MPC in the manner of a real-time iteration). On
//! the first tick there is no plan: the inputs are held, so the trajectory starts along the
//! straight line from the measured state.
//!
//! The horizons, weights and limits are the two MPCs': tau_z has Nu increments and psi is
//! weighted over Np samples (eqs (16)-(17)), tau_x has Nuu increments and u is weighted over
//! Npu samples (eqs (24)-(25)); the disturbance estimate is the offset-free one of
//! eqs (19)/(23), on all four states.

use crate::qp::QpInfo;

// The coupled MPC itself (unless the feature `no-coupled` is on), or, with it, a type that cannot
// be made: the controller then refuses a coupled configuration (ConfigError::Sizes), and its
// state has no coupled variant to make room for (37 KB in f32).
#[cfg(not(feature = "no-coupled"))]
#[path = "coupled/mpc.rs"]
mod imp;
#[cfg(feature = "no-coupled")]
#[path = "coupled/absent.rs"]
mod imp;
pub use imp::CoupledMpc;

/// States of the coupled prediction x = (u, v, r, psi), eq (C1).
pub const NX: usize = 4;
/// Index of u in x.
#[cfg_attr(feature = "no-coupled", allow(dead_code))]
const U: usize = 0;
/// Index of psi in x.
#[cfg_attr(feature = "no-coupled", allow(dead_code))]
const PSI: usize = 3;

/// What one coupled MPC step produced.
#[derive(Clone, Copy, Debug, Default)]
pub struct CoupledStep<T> {
    /// The propeller force to apply, tau_x = tau_x,k-1 + dtau_x,k (eq (C2)).
    pub tau_x: T,
    /// The rudder force to apply, tau_z = tau_z,k-1 + dtau_z,k.
    pub tau_z: T,
    /// What the one QP (eq (C10)) did.
    pub qp: QpInfo,
    /// True if the QP failed (neither optimal nor stopped by its budget), or the model could
    /// not be discretized: the increments came from the previous plan, shifted and clamped.
    pub fallback: bool,
    /// True if the QP used up its budget: the increments came from its last iterate made
    /// feasible, block by block.
    pub budget_exit: bool,
    /// What each stage of the step cost, in the units of the step's [`Clock`](crate::Clock).
    pub stages: CoupledStages,
}

/// The cost of the stages of one coupled MPC step, in [`Clock`](crate::Clock) units (all 0 with
/// [`NoClock`](crate::NoClock)): where a tick's instructions go on a microcontroller.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CoupledStages {
    /// eqs (C3)-(C4'): the Np Jacobians and the model's values along the nominal
    /// trajectory, and their discretization.
    pub linearize_ns: u64,
    /// eqs (C5)-(C9'): the nominal trajectory, the sensitivities and the Givens fold of the
    /// output rows into the Hessian's factor R (with f).
    pub condense_ns: u64,
    /// The QP's setup on R: R^-1, the cumulative-sum rows and the x-space directions
    /// (dense-qp's `setup_factored_cumulative_warm`), and the working set carried over.
    pub setup_ns: u64,
    /// The QP's solve, eq (C10'), warm from the last tick's working set.
    pub solve_ns: u64,
}
