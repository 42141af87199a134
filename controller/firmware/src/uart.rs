//! A polling, no-alloc driver for UART0 of the mps2-an386 board (the CMSDK APB UART of the
//! Cortex-M System Design Kit, ARM DDI0479C), over the `embedded-io` traits.
//!
//! Registers at 0x4000_4000 (as QEMU's hw/char/cmsdk-apb-uart.c models them): DATA 0x00
//! (a write sends a byte, a read takes the received one and clears RX full), STATE 0x04
//! (bit 0 TX buffer full, bit 1 RX buffer full, bits 2/3 TX/RX overrun, write 1 to clear),
//! CTRL 0x08 (bit 0 TX enable, bit 1 RX enable), BAUDDIV 0x10 (at least 16). QEMU takes a
//! byte from the socket only while RX is enabled and the one-byte buffer is empty, so a
//! byte is never lost under QEMU; on silicon one that arrives while the buffer is full sets
//! the RX overrun bit, which [`Uart0::overruns`] counts.
//!
//! For another board this file is what changes (or gives way to the HAL's UART, which
//! implements the same `embedded-io` traits).

use core::convert::Infallible;
use core::sync::atomic::{AtomicBool, Ordering};

/// The base address of UART0.
const BASE: usize = 0x4000_4000;
const DATA: usize = 0x00;
const STATE: usize = 0x04;
const CTRL: usize = 0x08;
const INTCLEAR: usize = 0x0C;
const BAUDDIV: usize = 0x10;
const STATE_TX_FULL: u32 = 1 << 0;
const STATE_RX_FULL: u32 = 1 << 1;
const STATE_RX_OVERRUN: u32 = 1 << 3;
const CTRL_TX_EN: u32 = 1 << 0;
const CTRL_RX_EN: u32 = 1 << 1;
const CTRL_RX_INT_EN: u32 = 1 << 3;
const INT_RX: u32 = 1 << 1;
/// UART0's receive interrupt on the mps2-an386 (QEMU hw/arm/mps2.c: RX 0, TX 1).
const UART0_RX_IRQ: u32 = 0;
/// NVIC set-enable and clear-pending registers of IRQs 0-31.
const NVIC_ISER0: usize = 0xE000_E100;
const NVIC_ICPR0: usize = 0xE000_E280;

/// The APB clock of the mps2-an386 (25 MHz), which BAUDDIV divides.
pub const PCLK_HZ: u32 = 25_000_000;

/// The only unsafe code of the driver: volatile accesses to UART0's registers and to the
/// NVIC's enable and pending bits of its receive interrupt.
#[allow(unsafe_code)]
mod mmio {
    /// Enables (`ISER0`) or clears the pending state (`ICPR0`) of IRQ `irq` < 32.
    pub(super) fn nvic(reg: usize, irq: u32) {
        debug_assert!(reg == super::NVIC_ISER0 || reg == super::NVIC_ICPR0);
        // SAFETY: ISER0 and ICPR0 are write-1-to-act registers of the NVIC, always mapped;
        // the only interrupt touched is UART0's receive interrupt, which is never taken
        // (PRIMASK stays set: it only wakes WFI), so no handler runs and no critical
        // section is broken.
        unsafe { core::ptr::write_volatile(reg as *mut u32, 1 << irq) }
    }

    /// Reads the register at `offset` (one of the constants above) of UART0.
    pub(super) fn read(offset: usize) -> u32 {
        debug_assert!(offset <= super::BAUDDIV && offset.is_multiple_of(4));
        // SAFETY: BASE + offset is one of UART0's word-aligned device registers, always
        // mapped on this board; a volatile read of it has no effect beyond the device's own
        // (DATA: taking the received byte).
        unsafe { core::ptr::read_volatile((super::BASE + offset) as *const u32) }
    }

    /// Writes the register at `offset` of UART0.
    pub(super) fn write(offset: usize, v: u32) {
        debug_assert!(offset <= super::BAUDDIV && offset.is_multiple_of(4));
        // SAFETY: as in `read`; no Rust object lives at a device address.
        unsafe { core::ptr::write_volatile((super::BASE + offset) as *mut u32, v) }
    }
}

/// UART0, taken once ([`Uart0::take`]): the handle is the only code that touches it.
pub struct Uart0 {
    overruns: u32,
}

static TAKEN: AtomicBool = AtomicBool::new(false);

impl Uart0 {
    /// UART0 at `baud` (8N1), transmitter and receiver enabled; `None` if taken already.
    pub fn take(baud: u32) -> Option<Self> {
        if TAKEN.swap(true, Ordering::AcqRel) {
            return None;
        }
        let div = (PCLK_HZ / baud.max(1)).max(16);
        mmio::write(CTRL, 0);
        mmio::write(BAUDDIV, div);
        mmio::write(STATE, STATE_RX_OVERRUN | (1 << 2));
        mmio::write(CTRL, CTRL_TX_EN | CTRL_RX_EN | CTRL_RX_INT_EN);
        // The receive interrupt wakes the core from WFI while it waits for a byte (see
        // `wait_rx`); interrupts stay masked, so it is never taken.
        cortex_m::interrupt::disable();
        mmio::nvic(NVIC_ICPR0, UART0_RX_IRQ);
        mmio::nvic(NVIC_ISER0, UART0_RX_IRQ);
        Some(Uart0 { overruns: 0 })
    }

    /// Makes the next byte's arrival wake WFI (clears the receive interrupt's pending state)
    /// and says whether a byte is there already; call it last before WFI.
    pub fn arm_wakeup(&mut self) -> bool {
        mmio::write(INTCLEAR, INT_RX);
        mmio::nvic(NVIC_ICPR0, UART0_RX_IRQ);
        mmio::read(STATE) & STATE_RX_FULL != 0
    }

    /// Sleeps (WFI) until a byte is there. Under QEMU this hands the host thread that
    /// delivers the socket's bytes the time a polling loop would take from it (a state
    /// frame then arrives several times faster); on silicon it saves power.
    fn wait_rx(&mut self) {
        // A byte that comes after the look pends the interrupt, and WFI returns.
        while !self.arm_wakeup() {
            cortex_m::asm::wfi();
        }
    }

    /// A received byte, if one is there.
    pub fn try_read_byte(&mut self) -> Option<u8> {
        let state = mmio::read(STATE);
        if state & STATE_RX_OVERRUN != 0 {
            self.overruns = self.overruns.wrapping_add(1);
            mmio::write(STATE, STATE_RX_OVERRUN);
        }
        (state & STATE_RX_FULL != 0).then(|| mmio::read(DATA) as u8)
    }

    /// Sends one byte, waiting for room.
    pub fn write_byte(&mut self, b: u8) {
        while mmio::read(STATE) & STATE_TX_FULL != 0 {
            core::hint::spin_loop();
        }
        mmio::write(DATA, b as u32);
    }

    /// Bytes lost because the receive buffer was full (silicon only).
    pub fn overruns(&self) -> u32 {
        self.overruns
    }
}

impl crate::node::NodeUart for Uart0 {
    fn try_read_byte(&mut self) -> Option<u8> {
        Uart0::try_read_byte(self)
    }

    fn arm_wakeup(&mut self) -> bool {
        Uart0::arm_wakeup(self)
    }
}

impl embedded_io::ErrorType for Uart0 {
    type Error = Infallible;
}

impl embedded_io::Read for Uart0 {
    /// Waits for at least one byte, then takes what is there, up to `buf.len()`.
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, Infallible> {
        if buf.is_empty() {
            return Ok(0);
        }
        let mut n = 0;
        while n == 0 {
            self.wait_rx();
            while let Some(b) = self.try_read_byte() {
                buf[n] = b;
                n += 1;
                if n == buf.len() {
                    break;
                }
            }
        }
        Ok(n)
    }
}

impl embedded_io::ReadReady for Uart0 {
    fn read_ready(&mut self) -> Result<bool, Infallible> {
        Ok(mmio::read(STATE) & STATE_RX_FULL != 0)
    }
}

impl embedded_io::Write for Uart0 {
    fn write(&mut self, buf: &[u8]) -> Result<usize, Infallible> {
        for &b in buf {
            self.write_byte(b);
        }
        Ok(buf.len())
    }

    /// Waits until the last byte has left the transmit buffer.
    fn flush(&mut self) -> Result<(), Infallible> {
        while mmio::read(STATE) & STATE_TX_FULL != 0 {
            core::hint::spin_loop();
        }
        Ok(())
    }
}
