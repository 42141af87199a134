//! The node: the controller served over a byte link (the frames of the `wire` crate), the
//! same on every target; `bin/node.rs` (QEMU's mps2-an386) and `bin/node-stm32f4.rs` (a
//! board) give it their UART, SysTick and cost meter.
//!
//! It waits for a run's configuration, builds the f32 `Controller` from it exactly as the
//! host's `controller-node --precision f32` does (`wire::Config::decode`, then
//! `PaperController::new`), answers READY, then serves the run:
//! - lockstep (`period_ns` 0): each state is answered when it comes, with the command and the
//!   tick's cost measured here (instructions under QEMU `-icount shift=0`, via SysTick;
//!   cycles with the `dwt` feature on silicon);
//! - paced (`period_ns` > 0): the MCU keeps the period itself, as a deployed controller
//!   would. SysTick wraps every half period from the first state of the run on; at every
//!   second wrap (half a period after each state is due, every period) the controller steps
//!   on the newest state received and the command goes out. A state that has not come by
//!   then is not waited for: that tick has no command (the plant counts the miss). A state
//!   that comes more than a quarter period off the grid (the two clocks drifted apart)
//!   restarts the grid at it.
//!
//! Broken frames (CRC, framing) are answered with a NAK, on which the plant repeats its
//! last frame; a repeated state (the plant's retry after a broken command) is answered with
//! the same command again, not stepped twice. The NAK is never the last frame: a NAK that
//! took the command's place made the node answer the plant's retry with the NAK, which the
//! plant answered with the retry, for ever. Every frame goes out after a 0x00 of its own
//! (an empty frame, ignored), so one whose closing zero the line ate ends at the next
//! frame's start. At the end of a run it waits for the next configuration. Between events
//! the core sleeps in WFI if the UART can wake it.

use crate::cost::CostMeter;
use controller::{Measurement, NoClock, PaperController, Real, StepOutput};
use core::fmt::Arguments;
use cortex_m::peripheral::{SCB, SYST};
use embedded_io::Write;
use wire::{Command, Config, Decoder, Message, State, MAX_FRAME, STATE_END};

/// SysTick's free-running reload (lockstep, and the cost meter's calibration).
pub const FREE_RELOAD: u32 = 0x00FF_FFFF;

/// What the node needs of its UART beyond `embedded_io::Write`.
pub trait NodeUart: Write {
    /// A received byte, if one is there.
    fn try_read_byte(&mut self) -> Option<u8>;
    /// Makes the next byte's arrival wake WFI and says whether a byte is there already
    /// (call it last before WFI). A UART that cannot wake the core returns `true`: the node
    /// then polls.
    fn arm_wakeup(&mut self) -> bool;
}

/// Where the node's few log lines go (semihosting under QEMU, nowhere on a board without a
/// debugger).
pub type Log = fn(Arguments<'_>);

macro_rules! log {
    ($node:expr, $($arg:tt)*) => {
        ($node.log)(format_args!($($arg)*))
    };
}

/// The answer last sent (a READY, a REFUSED or a command, never a NAK), to send again when
/// the plant asks (a NAK, a repeated state); its first byte the 0x00 that goes before every
/// frame.
struct LastFrame {
    buf: [u8; 128],
    len: usize,
}

impl LastFrame {
    fn send<U: NodeUart>(&mut self, uart: &mut U, m: &Message) {
        self.len = match wire::encode(m, &mut self.buf[1..]) {
            Ok(f) => 1 + f.len(),
            Err(_) => 0, // cannot happen: a command frame is below 100 bytes (tested in wire)
        };
        self.resend(uart);
    }

    fn resend<U: NodeUart>(&self, uart: &mut U) {
        let _ = uart.write_all(&self.buf[..self.len]);
        let _ = uart.flush();
    }
}

/// A NAK (after its own leading 0x00), leaving the last frame as it is.
fn send_nak<U: NodeUart>(uart: &mut U) {
    let mut buf = [0u8; 8];
    if let Ok(f) = wire::encode(&Message::Nak, &mut buf[1..]) {
        let len = 1 + f.len();
        let _ = uart.write_all(&buf[..len]);
        let _ = uart.flush();
    }
}

/// The run being served (its controller is in the static slot).
struct Run {
    id: u64,
    last_seq: Option<u64>,
    /// Paced: SysTick counts in half a period.
    half_period: Option<u32>,
    /// Paced: SysTick runs (from the first state on), and its wraps so far.
    pacing: bool,
    wraps: u64,
    /// Paced: the newest state not answered yet.
    pending: Option<State>,
    /// Paced: times the grid was restarted at a state (the clocks drifted apart).
    resyncs: u32,
}

/// Restarts the paced grid now: the next wrap, half a period away, is a step.
fn restart(syst: &mut SYST, r: &mut Run) {
    syst.clear_current();
    let _ = syst.has_wrapped(); // clears COUNTFLAG
    SCB::clear_pendst();
    r.wraps = 0;
}

/// The node: its UART, its controller, its run.
struct Node<U: NodeUart, M: CostMeter> {
    uart: U,
    syst: SYST,
    meter: M,
    slot: &'static mut Option<PaperController<f32>>,
    last: LastFrame,
    run: Option<Run>,
    bad_frames: u32,
    systick_hz: u64,
    log: Log,
}

impl<U: NodeUart, M: CostMeter> Node<U, M> {
    fn paced(&self) -> bool {
        self.run.as_ref().is_some_and(|r| r.pacing)
    }

    fn send(&mut self, m: &Message) {
        self.last.send(&mut self.uart, m);
    }

    fn on_frame(&mut self, msg: Message) {
        match msg {
            Message::Nak => self.last.resend(&mut self.uart),
            Message::Command(_) => {}
            Message::Config(cfg) => self.on_config(&cfg),
            Message::State(s) => self.on_state(s),
        }
    }

    fn on_config(&mut self, cfg: &Config) {
        if self.run.as_ref().is_some_and(|r| r.id == cfg.run_id) {
            // The plant offered it again: the handshake again.
            self.send(&Message::Command(Command::ready(cfg.run_id, 32)));
            return;
        }
        // A new run (the previous one's controller goes).
        self.end_run();
        *self.slot = None;
        let half_period = match cfg.period_ns {
            0 => Ok(None),
            ns => {
                let counts = ns as u128 * self.systick_hz as u128 / 2_000_000_000;
                // A tick's stretch must fit one reload (12,500 counts: at least 1 ms).
                if (12_500..=FREE_RELOAD as u128 + 1).contains(&counts) {
                    Ok(Some(counts as u32))
                } else {
                    Err(ns)
                }
            }
        };
        let built = cfg
            .decode::<f32>()
            .ok()
            .and_then(|c| PaperController::<f32>::new(c).ok());
        let answer = match (built, half_period) {
            (Some(c), Ok(half_period)) => {
                *self.slot = Some(c);
                self.run = Some(Run {
                    id: cfg.run_id,
                    last_seq: None,
                    half_period,
                    pacing: false,
                    wraps: 0,
                    pending: None,
                    resyncs: 0,
                });
                log!(
                    self,
                    "mbd node: serving run {:016x} ({}, {})",
                    cfg.run_id,
                    if cfg.method == 1 { "MBD" } else { "SMPC" },
                    if half_period.is_some() {
                        "paced by SysTick"
                    } else {
                        "lockstep"
                    }
                );
                Command::ready(cfg.run_id, 32)
            }
            (_, Err(ns)) => {
                log!(
                    self,
                    "mbd node: run {:016x}: a period of {} ns is beyond SysTick (1 ms to 2 x 2^24 counts)",
                    cfg.run_id,
                    ns
                );
                Command::refused(cfg.run_id, 32)
            }
            (None, _) => {
                log!(
                    self,
                    "mbd node: run {:016x}: its configuration builds no f32 controller",
                    cfg.run_id
                );
                Command::refused(cfg.run_id, 32)
            }
        };
        self.send(&Message::Command(answer));
    }

    fn on_state(&mut self, s: State) {
        let Some(r) = self.run.as_mut().filter(|r| r.id == s.run_id) else {
            return; // another run's, or no run yet
        };
        if s.status == STATE_END {
            log!(self,
                "mbd node: run {:016x} ended ({} broken frames received, {} resynchronizations of the period)",
                s.run_id,
                self.bad_frames,
                r.resyncs
            );
            self.end_run();
            // The next run's count starts here (its configuration may come broken too).
            self.bad_frames = 0;
            return;
        }
        match r.last_seq {
            Some(l) if s.seq == l => self.last.resend(&mut self.uart), // the plant's retry
            Some(l) if s.seq < l => {}                                 // older than answered
            _ => match r.half_period {
                None => self.answer(s),
                // A repeat of the state waiting for its step (the plant's retry after a
                // broken frame or its silence): it is there already, and where it comes
                // says nothing of the grid.
                Some(_) if r.pending.is_some_and(|p| p.seq == s.seq) => {}
                Some(half) => {
                    if r.pending.is_none_or(|p| p.seq < s.seq) {
                        r.pending = Some(s);
                    }
                    if !r.pacing {
                        // The period starts with the first state: SysTick every half
                        // period, a step at every second wrap.
                        r.pacing = true;
                        self.syst.set_reload(half - 1);
                        self.meter.systick_reload(half - 1);
                        self.syst.enable_interrupt();
                        restart(&mut self.syst, r);
                    } else {
                        // Where the state came on the MCU's grid: ideally at a wrap
                        // between two steps (its step half a period later). More than a
                        // quarter period off either way (the two clocks drift), the grid
                        // restarts at this state: a resynchronization, counted.
                        let since_wrap = (half - 1).saturating_sub(SYST::get_current());
                        let off = if r.wraps % 2 == 0 {
                            since_wrap // after the mid-point wrap: late
                        } else {
                            half - since_wrap // before it: early
                        };
                        if off > half / 2 {
                            restart(&mut self.syst, r);
                            r.resyncs += 1;
                        }
                    }
                }
            },
        }
    }

    /// A SysTick wrap in a paced run: every second one is a tick of the controller.
    fn on_wrap(&mut self) {
        let Some(r) = self.run.as_mut() else { return };
        r.wraps += 1;
        if r.wraps % 2 == 1 {
            if let Some(s) = r.pending.take() {
                self.answer(s);
            }
        }
    }

    /// Steps the controller on `s` and sends the command: the tick. Not inlined, so that
    /// the tick is a function of its own in the image, the root of its stack bound
    /// (`stack-bound --root firmware::node::Node<U,M>::answer`, docs/microcontroller.md).
    #[inline(never)]
    fn answer(&mut self, s: State) {
        let (Some(r), Some(ctl)) = (self.run.as_mut(), self.slot.as_mut()) else {
            return;
        };
        let cmd = step(ctl, r.id, &s, &mut self.meter);
        r.last_seq = Some(s.seq);
        self.send(&Message::Command(cmd));
    }

    fn end_run(&mut self) {
        if self.run.take().is_some_and(|r| r.pacing) {
            self.syst.disable_interrupt();
            self.syst.set_reload(FREE_RELOAD);
            self.syst.clear_current();
            self.meter.systick_reload(FREE_RELOAD);
            SCB::clear_pendst();
        }
    }
}

/// Serves runs over `uart` for ever. `syst`: SysTick at the core clock, `systick_hz` its
/// rate (the paced mode's period); `meter`: the tick's cost; `slot`: where the controller
/// lives (a static: ~43 KB never on the stack during a tick).
pub fn run<U: NodeUart, M: CostMeter>(
    uart: U,
    mut syst: SYST,
    meter: M,
    slot: &'static mut Option<PaperController<f32>>,
    systick_hz: u64,
    log: Log,
) -> ! {
    syst.set_clock_source(cortex_m::peripheral::syst::SystClkSource::Core);
    let mut node = Node {
        uart,
        syst,
        meter,
        slot,
        last: LastFrame {
            buf: [0; 128],
            len: 0,
        },
        run: None,
        bad_frames: 0,
        systick_hz,
        log,
    };
    let mut decoder = Decoder::<MAX_FRAME>::new();
    loop {
        // A wrap first: a state that completes now is placed on the grid as it stands.
        if node.paced() && node.syst.has_wrapped() {
            node.on_wrap();
            continue;
        }
        if let Some(b) = node.uart.try_read_byte() {
            match decoder.feed(b) {
                None => {}
                Some(Ok(m)) => node.on_frame(m),
                Some(Err(_)) => {
                    node.bad_frames = node.bad_frames.wrapping_add(1);
                    send_nak(&mut node.uart);
                }
            }
            continue;
        }
        // Sleep until a byte or a wrap: each pends its (masked) interrupt, which wakes WFI;
        // what came after these looks pends it still.
        if node.paced() {
            SCB::clear_pendst();
        }
        if node.uart.arm_wakeup() {
            continue;
        }
        if node.paced() && node.syst.has_wrapped() {
            node.on_wrap();
            continue;
        }
        cortex_m::asm::wfi();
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
