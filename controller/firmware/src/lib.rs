//! What the firmware binaries share: the controller node ([`node`]), the UART of QEMU's
//! mps2-an386 ([`uart`]), the per-tick cost meter ([`cost`]) and the `log` facade on
//! semihosting ([`logger`]).
#![no_std]
#![deny(unsafe_code)]
#![deny(missing_docs)]

pub mod cost;
pub mod logger;
pub mod node;
pub mod uart;
