//! The wall-clock schedule of a paced run.

use crate::hil::stats::Histogram;
use shm_bridge::clock::monotonic_ns;
use std::time::{Duration, Instant};

/// The wall-clock schedule of a paced run, in CLOCK_MONOTONIC ns (the clock the node stamps
/// its commands with): tick k runs from start + k period to start + (k + 1) period, and its
/// command must have been sent by the end.
#[derive(Debug)]
pub struct Pacer {
    period_ns: u64,
    start_ns: Option<u64>,
    pub jitter: Histogram,
    /// Ticks the plant itself started more than half a period late.
    pub overruns: usize,
}

impl Pacer {
    /// A schedule with this period.
    pub fn new(period: Duration) -> Self {
        Pacer {
            period_ns: period.as_nanos().max(1) as u64,
            start_ns: None,
            jitter: Histogram::default(),
            overruns: 0,
        }
    }

    fn scheduled_ns(&self, k: usize) -> u64 {
        self.start_ns.unwrap_or(0) + self.period_ns * k as u64
    }

    /// Waits for the start of tick k (sleeps, then spins the last 200 us), records the
    /// plant's own lateness. The first call starts the schedule.
    pub fn start_tick(&mut self, k: usize) {
        if self.start_ns.is_none() {
            self.start_ns = Some(monotonic_ns());
        }
        let at = self.scheduled_ns(k);
        let now = monotonic_ns();
        if at > now + 200_000 {
            std::thread::sleep(Duration::from_nanos(at - now - 200_000));
        }
        while monotonic_ns() < at {
            std::hint::spin_loop();
        }
        let late = monotonic_ns().saturating_sub(at);
        self.jitter.record(late);
        if late > self.period_ns / 2 {
            self.overruns += 1;
        }
    }

    /// The deadline of tick k, ns.
    pub fn deadline_ns(&self, k: usize) -> u64 {
        self.scheduled_ns(k + 1)
    }
}

/// An `Instant` at the CLOCK_MONOTONIC time `ns` (the same clock on Linux).
pub fn instant_at(ns: u64) -> Instant {
    let now_i = Instant::now();
    let now = monotonic_ns();
    if ns >= now {
        now_i + Duration::from_nanos(ns - now)
    } else {
        now_i.checked_sub(Duration::from_nanos(now - ns)).unwrap_or(now_i)
    }
}
