//! One clock for both processes: CLOCK_MONOTONIC, which every process on a Linux machine
//! reads alike, so the plant can compare the time a node sent a command with the deadline
//! of the tick it answers.

/// CLOCK_MONOTONIC, ns.
pub fn monotonic_ns() -> u64 {
    let t = rustix::time::clock_gettime(rustix::time::ClockId::Monotonic);
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}
