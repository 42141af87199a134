//! Benchmarks of the MBD / SMPC controller: the QP solver against clarabel and OSQP on QP
//! sequences recorded from closed-loop runs (`solver-compare`), the worst-case timing sweep
//! over the built-in and randomized scenarios (`wcet`), criterion benches (`cargo bench`) and
//! instruction counts on callgrind (`cargo bench --bench instructions`), plus the raw
//! iceoryx2 round trip (`ipc-baseline`), and per-QP times of our solver on a QP export
//! (`qp-times`) for `scripts/daqp-compare.py`, which runs DAQP's Python package against it on
//! the same QPs (`python3 benches/scripts/daqp-compare.py`; README, "The heading QP against
//! DAQP").
//!
//! `maros-meszaros` runs the solver and DAQP on qpbenchmark's Maros-Meszaros dense positive
//! definite subset ([`maros_meszaros`]: the vendored problems, qpbenchmark's residuals and
//! success criteria, clarabel as the reference of the test `tests/maros_meszaros.rs`).
//!
//! The library holds what those share: a closed loop that can be stopped at any tick
//! ([`closed_loop::Run`], the loop of `plant simulate` step by step), the QP records of the
//! QP export ([`qpdata`]), the randomized scenarios ([`random`]), the solver adapters
//! ([`solvers`]; OSQP's behind the `osqp` feature, which needs cmake) and percentiles
//! ([`stats`]).

// Index loops over matrices read like the formulas (H[i][j], A x); see the controller crate.
#![allow(clippy::needless_range_loop)]

pub mod closed_loop;
pub mod maros_meszaros;
#[cfg(feature = "osqp")]
pub mod osqp_solver;
pub mod qpdata;
pub mod random;
pub mod search;
pub mod solvers;
pub mod stack;
pub mod stats;
