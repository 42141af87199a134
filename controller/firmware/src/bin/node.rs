//! The firmware as a controller node on QEMU's mps2-an386 (`plant hil --link qemu`): UART0
//! (the CMSDK APB UART), SysTick at 25 MHz, the tick's cost in instructions (QEMU
//! `-icount shift=0`; DWT cycles with feature `dwt` on silicon), log lines over
//! semihosting. What it does: [`firmware::node`].
#![no_std]
#![no_main]
#![deny(unsafe_code)]

use controller::PaperController;
use cortex_m_rt::entry;
use cortex_m_semihosting::hprintln;
use firmware::node::{run, FREE_RELOAD};
use firmware::uart::Uart0;

/// The UART's baud rate (QEMU's socket ignores it; a board's cable does not).
const BAUD: u32 = 115_200;

/// The core clock with feature `dwt` (cycles to ns for `step_ns`, SysTick's rate for the
/// paced mode): a porter sets the board's (here an STM32F407 at 168 MHz).
#[cfg(feature = "dwt")]
const CORE_HZ: u32 = 168_000_000;

/// SysTick's clock: the core clock; 25 MHz on QEMU's mps2-an386.
#[cfg(not(feature = "dwt"))]
const SYSTICK_HZ: u64 = 25_000_000;
#[cfg(feature = "dwt")]
const SYSTICK_HZ: u64 = CORE_HZ as u64;

fn semihosting(args: core::fmt::Arguments<'_>) {
    hprintln!("{}", args);
}

#[entry]
fn main() -> ! {
    firmware::logger::init();
    let Some(mut cp) = cortex_m::Peripherals::take() else {
        halt("no core peripherals")
    };
    #[cfg(not(feature = "dwt"))]
    let meter = firmware::cost::SysTickMeter::start(&mut cp.SYST);
    #[cfg(feature = "dwt")]
    let meter = {
        cp.SYST
            .set_clock_source(cortex_m::peripheral::syst::SystClkSource::Core);
        cp.SYST.set_reload(FREE_RELOAD);
        cp.SYST.clear_current();
        cp.SYST.enable_counter();
        firmware::cost::DwtMeter::start(&mut cp.DCB, &mut cp.DWT, CORE_HZ)
    };
    let _ = FREE_RELOAD;
    let Some(uart) = Uart0::take(BAUD) else {
        halt("UART0 taken")
    };
    let Some(slot) = cortex_m::singleton!(: Option<PaperController<f32>> = None) else {
        halt("controller slot taken")
    };
    #[cfg(not(feature = "dwt"))]
    hprintln!(
        "mbd node: f32 controller on UART0 ({} instructions per SysTick count); waiting for a configuration",
        meter.per_count()
    );
    #[cfg(feature = "dwt")]
    hprintln!("mbd node: f32 controller on UART0 (DWT cycles); waiting for a configuration");
    run(uart, cp.SYST, meter, slot, SYSTICK_HZ, semihosting)
}

fn halt(why: &str) -> ! {
    hprintln!("mbd node: error: {}", why);
    loop {
        cortex_m::asm::wfi();
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    hprintln!("mbd node: panic: {}", info);
    loop {
        cortex_m::asm::wfi();
    }
}
