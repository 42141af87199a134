//! Plant and controller as two processes, over iceoryx2 shared memory.
//!
//! [`messages`] holds the `#[repr(C)]`, fixed-size, plain-data messages and [`link`] the seam
//! the two sides are written against ([`PlantLink`], [`NodeLink`]); [`iceoryx`] is the
//! shared-memory link. The binary `controller-node` hosts the no_std `controller::Controller`
//! unchanged (the controller crate never links iceoryx2) and answers each state with a
//! command.

pub mod clock;
pub mod iceoryx;
pub mod link;
pub mod messages;
pub mod serial;
pub mod signals;

pub use iceoryx::{IceoryxNode, IceoryxPlant, Observer};
pub use link::{FrameCounts, LinkError, NodeLink, Peer, PlantLink, TargetCost, WaitMode};
pub use messages::{
    CommandMsg, ConfigMsg, StateMsg, COMMAND_READY, COMMAND_REFUSED, COMMAND_STEP, STATE_END, STATE_RUN,
};
pub use serial::{BitFlipper, ByteStream, QemuNode, SerialDevice, SerialPlant};
