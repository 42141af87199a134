//! The controller node on a real board: an STM32F407 (the STM32F4-Discovery: 8 MHz crystal,
//! run at 168 MHz), USART2 on PA2 (TX) and PA3 (RX) at 115,200 baud 8N1, the tick's cost in
//! DWT core cycles. What it does: [`firmware::node`]. Built with `cargo build --release
//! --features stm32f4 --bin node-stm32f4` (memory.x then is the STM32F407's: build.rs);
//! flashed with `probe-rs run --chip STM32F407VGTx`. A USB-serial adapter on PA2/PA3 (or the
//! probe's virtual COM port) is the plant's `--link serial:/dev/ttyACM0,115200`.
//!
//! No semihosting here (it faults without a debugger attached): the node logs nothing, and
//! polls the UART (a porter who wants WFI listens for RXNE and unmasks USART2 in the NVIC).
#![no_std]
#![no_main]
#![deny(unsafe_code)]

use controller::PaperController;
use cortex_m_rt::entry;
use firmware::cost::DwtMeter;
use firmware::node::{run, NodeUart, FREE_RELOAD};
use stm32f4xx_hal::pac;
use stm32f4xx_hal::prelude::*;
use stm32f4xx_hal::rcc::Config;
use stm32f4xx_hal::serial::Serial;

/// The core clock: SysTick's and the DWT counter's rate.
const CORE_HZ: u32 = 168_000_000;
/// The line's baud rate.
const BAUD: u32 = 115_200;

/// USART2 as the node's UART.
struct Usart2(Serial<pac::USART2>);

impl embedded_io::ErrorType for Usart2 {
    type Error = stm32f4xx_hal::serial::Error;
}

impl embedded_io::Write for Usart2 {
    fn write(&mut self, buf: &[u8]) -> Result<usize, Self::Error> {
        embedded_io::Write::write(&mut self.0, buf)
    }

    fn flush(&mut self) -> Result<(), Self::Error> {
        embedded_io::Write::flush(&mut self.0)
    }
}

impl NodeUart for Usart2 {
    fn try_read_byte(&mut self) -> Option<u8> {
        // An overrun or a framing error loses the frame: its CRC check drops it, the NAK
        // asks again.
        self.0.read().ok()
    }

    fn arm_wakeup(&mut self) -> bool {
        true // no wake-up wired: poll
    }
}

fn nothing(_: core::fmt::Arguments<'_>) {}

#[entry]
fn main() -> ! {
    let (Some(dp), Some(mut cp)) = (pac::Peripherals::take(), cortex_m::Peripherals::take()) else {
        halt()
    };
    let mut rcc = dp.RCC.freeze(Config::hse(8.MHz()).sysclk(CORE_HZ.Hz()));
    let gpioa = dp.GPIOA.split(&mut rcc);
    let Ok(serial) = dp.USART2.serial((gpioa.pa2, gpioa.pa3), BAUD.bps(), &mut rcc) else {
        halt()
    };
    cp.SYST
        .set_clock_source(cortex_m::peripheral::syst::SystClkSource::Core);
    cp.SYST.set_reload(FREE_RELOAD);
    cp.SYST.clear_current();
    cp.SYST.enable_counter();
    let meter = DwtMeter::start(&mut cp.DCB, &mut cp.DWT, CORE_HZ);
    let Some(slot) = cortex_m::singleton!(: Option<PaperController<f32>> = None) else {
        halt()
    };
    run(Usart2(serial), cp.SYST, meter, slot, CORE_HZ as u64, nothing)
}

fn halt() -> ! {
    loop {
        cortex_m::asm::wfi();
    }
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    halt()
}
