//! Plant and controller as two processes over iceoryx2 shared memory.
//!
//! [`messages`] holds the `#[repr(C)]`, fixed-size, plain-data messages; [`endpoint`] the
//! plant and controller sides. The binary `controller-node` hosts the no_std
//! `controller::Controller` unchanged (the controller crate never links iceoryx2) and
//! answers each state with a command.

pub mod endpoint;
pub mod messages;

pub use endpoint::{BridgeError, CommandWait, ControllerEndpoint, PlantEndpoint, WaitMode};
pub use messages::{CommandMsg, ConfigMsg, StateMsg, STATE_END, STATE_RUN};
