//! The fault state machine of a hil run: whether the controller node answers, is slow,
//! stalled or gone, or sends commands the plant must not apply.

use serde::Serialize;
use shm_bridge::Peer;
use std::time::{Duration, Instant};

/// Ticks without any message after which a live controller is declared stalled (paced)...
pub const STALL_TICKS: u32 = 3;
/// ...but never after less silence than this: a paced 1 kHz tick is far shorter than the
/// scheduling noise of a loaded machine (two processes spinning on two busy cores are
/// silent for tens of milliseconds at times; that is missed deadlines, not a stall).
pub const STALL_MIN_SILENCE: Duration = Duration::from_millis(200);

/// A fault of the controller seen by the plant.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Fault {
    /// "died" (its process or node is gone), "stalled" (alive, not answering) or
    /// "bad_command" (a command outside the limits, or not finite).
    pub kind: String,
    /// The tick at which the fault was declared (the safe command applies from it on).
    pub tick: usize,
    pub t: f64,
    /// The last tick that got a command.
    pub last_answered_tick: Option<usize>,
    /// Ticks from the first missed deadline to the detection (inclusive; 0 for a bad
    /// command).
    pub detected_after_ticks: u32,
    /// What was wrong with a bad command.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
    /// The tick at which a controller answered again, if one did.
    pub resumed_tick: Option<usize>,
}

/// The fault state machine of a hil run: is the controller answering, slow, stalled, dead,
/// or sending commands the plant must not apply; when is a fault declared and when is it
/// over. Pure bookkeeping: the port tells it what happened at each tick.
#[derive(Debug, Default)]
pub struct FaultMonitor {
    /// Ticks without a command in a row.
    consecutive: u32,
    /// Of those, ticks without any message at all.
    silent: u32,
    /// When the node was last heard from (any message of the run).
    last_heard: Option<Instant>,
    last_answered: Option<usize>,
    /// Since when the current fault holds.
    in_fault: Option<Instant>,
    pub faults: Vec<Fault>,
    pub bad_commands: usize,
}

impl FaultMonitor {
    /// Whether a fault holds (the safe command applies).
    pub fn in_fault(&self) -> bool {
        self.in_fault.is_some()
    }

    /// How long the current fault has held.
    pub fn fault_age(&self) -> Option<Duration> {
        self.in_fault.map(|t| t.elapsed())
    }

    /// The last tick that got a command.
    pub fn last_answered(&self) -> Option<usize> {
        self.last_answered
    }

    /// A message of the run arrived (a late one counts: the node is alive, only slow).
    pub fn heard(&mut self) {
        self.last_heard = Some(Instant::now());
    }

    /// Tick k got a command that will be applied. Returns whether this ends a fault.
    pub fn answered(&mut self, k: usize) -> bool {
        self.heard();
        self.consecutive = 0;
        self.silent = 0;
        self.last_answered = Some(k);
        if self.in_fault.take().is_some() {
            if let Some(f) = self.faults.last_mut() {
                f.resumed_tick = Some(k);
            }
            return true;
        }
        false
    }

    fn declare(&mut self, kind: &str, k: usize, t: f64, detail: Option<String>) {
        log::warn!(
            "plant: controller fault `{kind}` at tick {k} ({} missed deadline(s)); applying the safe command",
            self.consecutive
        );
        self.faults.push(Fault {
            kind: kind.into(),
            tick: k,
            t,
            last_answered_tick: self.last_answered,
            detected_after_ticks: self.consecutive,
            detail,
            resumed_tick: None,
        });
        self.in_fault = Some(Instant::now());
    }

    /// Tick k got no command in time. `late`: a late answer arrived during the tick (slow,
    /// not stalled); `peer`: what the link knows of the node; `timed_out`: lockstep's wait
    /// ran out. Returns the kind of a fault declared now.
    pub fn missed(
        &mut self,
        k: usize,
        t: f64,
        late: bool,
        peer: Peer,
        timed_out: bool,
        stall_ticks: u32,
    ) -> Option<&'static str> {
        self.consecutive += 1;
        if late {
            self.silent = 0;
        } else {
            self.silent += 1;
        }
        if self.in_fault.is_some() {
            return None;
        }
        let silence = self.last_heard.map_or(Duration::MAX, |h| h.elapsed());
        let kind = if peer == Peer::Gone {
            "died"
        } else if timed_out || (self.silent >= stall_ticks && silence >= STALL_MIN_SILENCE) {
            "stalled"
        } else {
            return None;
        };
        self.declare(kind, k, t, None);
        Some(kind)
    }

    /// Tick k got a command the plant must not apply (`why`).
    pub fn bad_command(&mut self, k: usize, t: f64, why: String) {
        self.heard();
        self.bad_commands += 1;
        self.consecutive = 0;
        self.silent = 0;
        if self.in_fault.is_none() {
            self.declare("bad_command", k, t, Some(why));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fault_monitor_tells_slow_from_stalled_from_dead() {
        let mut m = FaultMonitor::default();
        m.heard();
        assert!(!m.answered(0));
        // Slow: late answers keep coming.
        for k in 1..10 {
            assert_eq!(m.missed(k, 0.0, true, Peer::Alive, false, 3), None);
        }
        // Silent but for less than the minimum silence: not yet a stall.
        assert_eq!(m.missed(10, 0.0, false, Peer::Alive, false, 3), None);
        assert_eq!(m.missed(11, 0.0, false, Peer::Alive, false, 3), None);
        assert_eq!(m.missed(12, 0.0, false, Peer::Alive, false, 3), None);
        std::thread::sleep(STALL_MIN_SILENCE);
        assert_eq!(m.missed(13, 1.3, false, Peer::Alive, false, 3), Some("stalled"));
        assert!(m.in_fault());
        assert_eq!(
            m.missed(14, 1.4, false, Peer::Gone, false, 3),
            None,
            "one fault at a time"
        );
        assert!(m.answered(20), "an answer ends the fault");
        assert_eq!(m.faults[0].resumed_tick, Some(20));
        assert_eq!(m.faults[0].detected_after_ticks, 13);
        // Dead: at once, whatever the silence.
        assert_eq!(m.missed(21, 2.1, false, Peer::Gone, false, 3), Some("died"));
        m.answered(22);
        m.bad_command(23, 2.3, "|tau_z| = 10 beyond 1".into());
        assert_eq!(m.faults[2].kind, "bad_command");
        assert_eq!(m.bad_commands, 1);
    }
}
