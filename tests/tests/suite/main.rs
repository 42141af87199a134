//! The workspace-level tests, one binary: a module per concern (each file was a test binary of
//! its own; one binary links once instead of 24 times, and its tests share one pool of test
//! threads, so a file with one long test no longer holds a core idle). `cargo test -p tests
//! --test suite MODULE::` runs one module's tests, e.g. `builtins::`.

mod bad_input;
mod builtins;
mod cli;
mod closed_loop;
mod coupled_qps;
mod determinism;
mod discretize;
mod docs;
mod fault_schedules;
mod figures;
mod firmware;
mod fmu;
mod fmu_plant;
mod hard_loop;
mod hil;
mod mcu_loop;
mod metrics;
mod paced_pause;
mod precision;
mod properties;
mod replay;
mod serial_link;
mod slurm;
mod sweep;
