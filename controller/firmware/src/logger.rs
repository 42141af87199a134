//! The `log` facade on the firmware: the controller's own warnings (a refused measurement, a
//! time jump, a QP fallback, a re-linearization that failed) as semihosting lines, which QEMU
//! prints (and `plant hil --link qemu` shows with QEMU's last output when a run fails). A
//! board without a debugger attached must not install it: a semihosting call without one
//! faults (`node-stm32f4` does not).

use cortex_m_semihosting::hprintln;
use log::{Level, LevelFilter, Log, Metadata, Record};

/// Warnings and errors, one semihosting line each.
struct Semihosting;

impl Log for Semihosting {
    fn enabled(&self, metadata: &Metadata<'_>) -> bool {
        metadata.level() <= Level::Warn
    }

    fn log(&self, record: &Record<'_>) {
        if self.enabled(record.metadata()) {
            hprintln!("{}: {}", record.level(), record.args());
        }
    }

    fn flush(&self) {}
}

static LOGGER: Semihosting = Semihosting;

/// Installs the semihosting logger (once; a second call changes nothing).
pub fn init() {
    if log::set_logger(&LOGGER).is_ok() {
        log::set_max_level(LevelFilter::Warn);
    }
}
