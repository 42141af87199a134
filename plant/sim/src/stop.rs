//! A request to stop a run at the next tick boundary. The library only reads it; who sets it
//! (the `plant` tool's SIGINT/SIGTERM handler, a test, an embedding program) is the caller's
//! business, so the simulator needs no signal handling of its own.

use std::sync::atomic::{AtomicUsize, Ordering};

/// Whether a stop was asked for, and by which signal.
pub trait Stop: Sync {
    /// The signal number that asked for a stop (SIGINT is 2, SIGTERM 15), if one did.
    fn requested(&self) -> Option<i32>;
}

/// A stop that never comes.
#[derive(Clone, Copy, Debug, Default)]
pub struct Never;

impl Stop for Never {
    fn requested(&self) -> Option<i32> {
        None
    }
}

/// The signal number stored by a handler (`signal_hook::flag::register_usize` stores it
/// there), 0 for none: what the `plant` tool's stop flag holds.
impl Stop for AtomicUsize {
    fn requested(&self) -> Option<i32> {
        match self.load(Ordering::Relaxed) {
            0 => None,
            s => Some(s as i32),
        }
    }
}

/// "SIGINT", "SIGTERM" or "signal N".
pub fn signal_name(sig: i32) -> String {
    match sig {
        2 => "SIGINT".into(),
        15 => "SIGTERM".into(),
        s => format!("signal {s}"),
    }
}
