//! The link seam: what the plant needs from the way to its controller, and what a
//! controller node needs from the way to its plant. The plant's loop, its pacing and its
//! fault detection are written against [`PlantLink`]; iceoryx2 shared memory
//! ([`crate::iceoryx`]) is the first link, a byte link to a microcontroller can be another.
//! A link moves whole messages ([`crate::messages`]); how it frames them is its own affair.

use crate::messages::{CommandMsg, ConfigMsg, StateMsg};
use std::fmt;
use std::time::Instant;

/// A failure of a link, with the operation that failed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkError {
    /// The service (or device) is owned by another process: the message names it.
    InUse(String),
    /// A bad name or setting (the message names it).
    Invalid(String),
    /// The transport failed.
    Failed(String),
}

impl fmt::Display for LinkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LinkError::InUse(m) | LinkError::Invalid(m) | LinkError::Failed(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for LinkError {}

/// What a link knows of the process at its other end.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Peer {
    /// It is there (it may still be stopped or slow).
    Alive,
    /// It is gone (crashed, killed, exited).
    Gone,
    /// The link cannot tell.
    Unknown,
}

/// How a side waits for the other.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WaitMode {
    /// Block until woken (an iceoryx2 event), re-checking for data after every wake-up.
    Event,
    /// Spin: the lowest latency, one core busy.
    Poll,
}

impl WaitMode {
    /// Both modes.
    pub const ALL: [WaitMode; 2] = [WaitMode::Event, WaitMode::Poll];

    /// The command-line name.
    pub const fn name(self) -> &'static str {
        match self {
            WaitMode::Event => "event",
            WaitMode::Poll => "poll",
        }
    }
}

/// The plant's end of a link.
pub trait PlantLink {
    /// Hands the run's configuration to a node that joined since it was first sent (a
    /// restarted node gets it this way).
    fn offer_config(&mut self) -> Result<(), LinkError>;
    /// Sends a state and wakes the node.
    fn send_state(&mut self, s: &StateMsg) -> Result<(), LinkError>;
    /// The next message from the node side, waiting until `deadline` at most; `None` at
    /// the deadline, or as soon as `stop()` is true. Interrupted waits (a signal, SIGSTOP and
    /// SIGCONT) are retried inside, never an error.
    fn recv_command(
        &mut self,
        deadline: Instant,
        stop: &dyn Fn() -> bool,
    ) -> Result<Option<CommandMsg>, LinkError>;
    /// Whether the node is still there.
    fn node(&mut self) -> Peer;
    /// Where the link goes, for messages and summary.json.
    fn name(&self) -> String;
    /// The cost of the controller tick that answered state `seq`, as the target measured
    /// it, if the link carries one (a byte link to a microcontroller does; shared memory
    /// does not).
    fn target_cost(&mut self, seq: u64) -> Option<TargetCost> {
        let _ = seq;
        None
    }
    /// What the link's framing saw go wrong, if it frames (a byte link).
    fn frame_counts(&self) -> Option<FrameCounts> {
        None
    }
    /// A node `kill` fault where the link owns the node (QEMU behind a byte link): the node
    /// killed and started again, and until the new one's handshake, [`Self::node`] says the
    /// killed one is gone. Whether the link could; a link whose node runs on its own (a
    /// board, a process on shared memory) cannot.
    fn restart_node(&mut self) -> Result<bool, LinkError> {
        Ok(false)
    }
}

/// A controller tick's cost measured on the target.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TargetCost {
    /// `"instructions"` or `"cycles"`.
    pub unit: &'static str,
    /// The count.
    pub count: u64,
}

/// The framing's counters of a byte link.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct FrameCounts {
    /// Frames received whole.
    pub received: u64,
    /// Frames received broken (CRC, framing, too long): dropped; the plant asked again.
    pub dropped: u64,
    /// NAKs from the node: a frame of the plant's arrived broken there.
    pub naks: u64,
    /// Frames the plant sent again: after a broken frame or a NAK (one resend for those
    /// that come while the last one is still on the line), or after `timeouts`.
    pub resent: u64,
    /// States that got no answer within the link's resend time (a frame the line lost
    /// whole, or its closing zero): sent again.
    pub timeouts: u64,
    /// Writes the device did not take within its write timeout (a board that does not
    /// read: the frame is lost, not the node; the resend time sends it again).
    pub write_timeouts: u64,
}

/// A controller node's end of a link.
pub trait NodeLink {
    /// The run's configuration, waiting until `deadline` at most (`None` then, or when
    /// `stop()` is true).
    fn recv_config(
        &mut self,
        deadline: Instant,
        stop: &dyn Fn() -> bool,
    ) -> Result<Option<ConfigMsg>, LinkError>;
    /// Sends a command (or the handshake) and wakes the plant.
    fn send_command(&mut self, c: &CommandMsg) -> Result<(), LinkError>;
    /// The newest state, waiting until `deadline` at most (older queued states are skipped:
    /// a node that fell behind answers the present); `None` at the deadline or on `stop()`.
    fn recv_state(
        &mut self,
        deadline: Instant,
        stop: &dyn Fn() -> bool,
    ) -> Result<Option<StateMsg>, LinkError>;
    /// Whether the plant is still there.
    fn plant(&mut self) -> Peer;
    /// The run id of a configuration of another run that came while this node served one
    /// (a new plant on the service: its own plant is gone), if the link can tell.
    fn superseded(&self) -> Option<u64> {
        None
    }
}
