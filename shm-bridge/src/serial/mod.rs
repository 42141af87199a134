//! The plant's end of a byte link: the frames of the `wire` crate over a byte stream to a
//! node on a microcontroller, emulated (QEMU's mps2-an386, its UART on a unix socket) or
//! real (a serial device).
//!
//! - [`stream`]: the byte stream ([`ByteStream`]) and a serial device ([`SerialDevice`]);
//! - [`plant`]: the serial plant link over any stream ([`SerialPlant`]), its framing and
//!   retries;
//! - [`qemu`]: the QEMU supervisor ([`QemuNode`]);
//! - [`inject`]: the fault injector of the tests ([`BitFlipper`]).
//!
//! Retries: a frame that arrives broken is dropped and counted, and the plant sends its last
//! frame again (the node answers a repeated state with the command it computed already); a
//! NAK from the node (a frame of the plant's arrived broken there) makes the plant send its
//! last frame again too. So a flipped bit costs a round trip, not a tick.

pub mod inject;
pub mod plant;
pub mod qemu;
pub mod stream;

pub use inject::BitFlipper;
pub use plant::SerialPlant;
pub use qemu::{QemuNode, QEMU};
pub use stream::{ByteStream, SerialDevice};
