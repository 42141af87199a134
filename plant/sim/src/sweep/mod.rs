//! The sweep's generated cases: the spec of a map over turn angle x commanded speed x
//! parameter set x disturbance ([`spec`]), each case's scenario, its run and its row of
//! cases.csv ([`cases`]). The `plant` tool runs them on a thread pool, merges shards and
//! draws the report (`plant sweep`).

pub mod cases;
pub mod spec;

/// The controller variants a sweep runs, by their [`Named`](crate::names::Named) names (`plant simulate
/// --controller`). Every per-controller part of the sweep (rows, report, figures) goes over
/// the spec's list of these, so another variant is one more name in a spec.
pub type Controller = controller::ControllerKind;
