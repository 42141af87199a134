//! The firmware as a controller node: the plant (`plant hil --link qemu`, or a host on a
//! serial cable) drives it over UART0 with the frames of the `wire` crate.
//!
//! It waits for a run's configuration, builds the f32 `Controller` from it exactly as the
//! host's `controller-node --precision f32` does (`wire::Config::decode`, then
//! `PaperController::new`), answers READY, then answers each state with the command and the
//! tick's cost measured here (instructions under QEMU `-icount shift=0`, via SysTick; cycles
//! with the `dwt` feature on silicon). Lockstep: it answers what it is sent, when it is
//! sent; the plant keeps the time.
//!
//! Broken frames (CRC, framing) are answered with a NAK, on which the plant repeats its
//! last frame; a repeated state (the plant's retry after a broken command) is answered with
//! the same command again, not stepped twice. At the end of a run it waits for the next
//! configuration.
#![no_std]
#![no_main]
#![deny(unsafe_code)]

use controller::{Measurement, NoClock, PaperController, Real, StepOutput};
use cortex_m_rt::entry;
use cortex_m_semihosting::hprintln;
use embedded_io::{Read, Write};
use firmware::cost::CostMeter;
#[cfg(not(feature = "dwt"))]
use firmware::cost::SysTickMeter;
use firmware::uart::Uart0;
use wire::{Command, Decoder, Message, State, MAX_FRAME, STATE_END};

/// The UART's baud rate (QEMU's socket ignores it; a board's cable does not).
const BAUD: u32 = 115_200;

/// The core clock with feature `dwt` (cycles to ns for `step_ns`): a porter sets the
/// board's (here an STM32F407 at 168 MHz).
#[cfg(feature = "dwt")]
const CORE_HZ: u32 = 168_000_000;

/// The answer last sent, to send again when the plant asks (a NAK, a repeated state).
struct LastFrame {
    buf: [u8; 128],
    len: usize,
}

impl LastFrame {
    fn send(&mut self, uart: &mut Uart0, m: &Message) {
        self.len = match wire::encode(m, &mut self.buf) {
            Ok(f) => f.len(),
            Err(_) => 0, // cannot happen: a command frame is below 100 bytes (tested in wire)
        };
        self.resend(uart);
    }

    fn resend(&self, uart: &mut Uart0) {
        let _ = uart.write_all(&self.buf[..self.len]);
        let _ = uart.flush();
    }
}

/// The run being served (its controller is in the static slot).
struct Run {
    id: u64,
    last_seq: Option<u64>,
}

#[entry]
fn main() -> ! {
    let Some(mut cp) = cortex_m::Peripherals::take() else {
        halt("no core peripherals")
    };
    #[cfg(not(feature = "dwt"))]
    let mut meter = SysTickMeter::start(&mut cp.SYST);
    #[cfg(feature = "dwt")]
    let mut meter = firmware::cost::DwtMeter::start(&mut cp.DCB, &mut cp.DWT, CORE_HZ);
    let Some(mut uart) = Uart0::take(BAUD) else {
        halt("UART0 taken")
    };
    // The controller (~31 KB) lives in a static, never on the stack during a tick.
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
    let mut decoder = Decoder::<MAX_FRAME>::new();
    let mut last = LastFrame {
        buf: [0; 128],
        len: 0,
    };
    let mut run: Option<Run> = None;
    let mut bad_frames: u32 = 0;
    let mut byte = [0u8; 1];
    loop {
        let Ok(1) = uart.read(&mut byte) else {
            continue;
        };
        let Some(frame) = decoder.feed(byte[0]) else {
            continue;
        };
        let msg = match frame {
            Ok(m) => m,
            Err(_) => {
                bad_frames = bad_frames.wrapping_add(1);
                last.send(&mut uart, &Message::Nak);
                continue;
            }
        };
        match msg {
            Message::Nak => last.resend(&mut uart),
            Message::Command(_) => {}
            Message::Config(cfg) => {
                if run.as_ref().is_some_and(|r| r.id == cfg.run_id) {
                    // The plant offered it again: the handshake again.
                    last.send(&mut uart, &Message::Command(Command::ready(cfg.run_id, 32)));
                    continue;
                }
                // A new run (the previous one's controller goes).
                run = None;
                *slot = None;
                let built = cfg
                    .decode::<f32>()
                    .ok()
                    .and_then(|c| PaperController::<f32>::new(c).ok());
                let answer = match built {
                    Some(c) => {
                        *slot = Some(c);
                        run = Some(Run {
                            id: cfg.run_id,
                            last_seq: None,
                        });
                        hprintln!(
                            "mbd node: serving run {:016x} ({})",
                            cfg.run_id,
                            if cfg.method == 1 { "MBD" } else { "SMPC" }
                        );
                        Command::ready(cfg.run_id, 32)
                    }
                    None => {
                        hprintln!(
                            "mbd node: run {:016x}: its configuration builds no f32 controller",
                            cfg.run_id
                        );
                        Command::refused(cfg.run_id, 32)
                    }
                };
                last.send(&mut uart, &Message::Command(answer));
            }
            Message::State(s) => {
                let (Some(r), Some(ctl)) = (run.as_mut().filter(|r| r.id == s.run_id), slot.as_mut()) else {
                    continue; // another run's, or no run yet
                };
                if s.status == STATE_END {
                    hprintln!(
                        "mbd node: run {:016x} ended ({} broken frames received)",
                        s.run_id,
                        bad_frames
                    );
                    run = None;
                    continue;
                }
                match r.last_seq {
                    Some(l) if s.seq == l => last.resend(&mut uart), // the plant's retry
                    Some(l) if s.seq < l => {}                       // older than answered
                    _ => {
                        let cmd = step(ctl, r.id, &s, &mut meter);
                        r.last_seq = Some(s.seq);
                        last.send(&mut uart, &Message::Command(cmd));
                    }
                }
            }
        }
    }
}

/// One tick: the controller on the state, the command with the tick's cost.
fn step<M: CostMeter>(ctl: &mut PaperController<f32>, run_id: u64, s: &State, meter: &mut M) -> Command {
    // As the host node: the measurement in the controller's float type.
    let m = Measurement::of_state(f32::of(s.t), s.state.map(f32::of));
    let (out, cost): (StepOutput<f32>, u32) = meter.measure(|| ctl.step(&m, &mut NoClock));
    Command {
        step_ns: meter.to_ns(cost),
        cost,
        cost_unit: M::UNIT,
        ..Command::from_step(run_id, s.seq, s.t, &out)
    }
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
