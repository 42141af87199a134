//! SIGINT and SIGTERM as a stop request: the handler only records the signal (signal-hook),
//! and the loops read it at a tick boundary and after every interrupted wait, so a run
//! stops between two ticks with everything it computed. A second Ctrl-C while a stop is
//! pending ends the process at once (for a loop that does not come back).

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

pub use signal_hook::consts::{SIGINT, SIGTERM};

/// The stop request of this process.
#[derive(Clone, Debug)]
pub struct StopFlag(Arc<AtomicUsize>);

impl StopFlag {
    /// Catches SIGINT and SIGTERM from now on. A second one of either, once one is pending,
    /// terminates the process.
    pub fn install() -> std::io::Result<StopFlag> {
        let flag = Arc::new(AtomicUsize::new(0));
        let pending = Arc::new(AtomicBool::new(false));
        for sig in [SIGINT, SIGTERM] {
            // Handlers run in the order registered: the shutdown sees `pending` as the
            // previous signal left it, then this signal sets it.
            signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, Arc::clone(&pending))?;
            signal_hook::flag::register(sig, Arc::clone(&pending))?;
            signal_hook::flag::register_usize(sig, Arc::clone(&flag), sig as usize)?;
        }
        Ok(StopFlag(flag))
    }

    /// A flag no signal sets (tests, embedding).
    pub fn never() -> StopFlag {
        StopFlag(Arc::new(AtomicUsize::new(0)))
    }

    /// The flag itself: 0, or the number of the signal that asked for a stop (what the
    /// plant's simulator library reads as its `Stop`).
    pub fn as_atomic(&self) -> &AtomicUsize {
        &self.0
    }

    /// The signal that asked for a stop, if one did.
    pub fn requested(&self) -> Option<i32> {
        match self.0.load(Ordering::Relaxed) {
            0 => None,
            s => Some(s as i32),
        }
    }
}

/// "SIGINT", "SIGTERM" or "signal N".
pub fn signal_name(sig: i32) -> String {
    match sig {
        SIGINT => "SIGINT".into(),
        SIGTERM => "SIGTERM".into(),
        s => format!("signal {s}"),
    }
}
