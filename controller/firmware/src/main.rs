//! The MBD controller closed-loop on a Cortex-M4F: the paper scenario (400 s, 4,000 ticks)
//! against the CyberShip II model compiled in, all in f32. Prints the porter's figures and,
//! last, `digest: <16 hex> ticks=<n> waypoints=<n> violations=<n>` over semihosting; exits
//! with status 0 when every way-point was reached without a constraint violation.
//!
//! `cargo run --release` runs it under QEMU (see .cargo/config.toml); with `--features
//! selftest-coupled` the controller is the coupled MPC instead of MBD, and the tick's stages are
//! printed too (eqs (C3)-(C10) of docs/model.md: linearization and discretization,
//! condensing, the QP's setup and solve).
#![no_std]
#![no_main]

use controller::selftest::{paper_config, run_paper, PAPER_TICKS};
use controller::{Clock, ControllerKind, PaperController};
use core::mem::{size_of, MaybeUninit};
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};

/// The controller the self-test runs: MBD (the digest test pins its run), or the coupled
/// MPC with feature `selftest-coupled`.
#[cfg(not(feature = "selftest-coupled"))]
const KIND: ControllerKind = ControllerKind::Mbd;
#[cfg(feature = "selftest-coupled")]
const KIND: ControllerKind = ControllerKind::Coupled;

/// The controller lives in a static: its ~43 KiB never sit on the stack during a tick.
static mut CONTROLLER: MaybeUninit<PaperController<f32>> = MaybeUninit::uninit();

/// Bytes below the stack pointer painted before the run to find the stack high-water mark.
const PAINT_BYTES: usize = 32 * 1024;
const PAINT: u32 = 0xA5A5_5A5A;

/// A clock on SysTick (24-bit down-counter at the core clock): cumulative counts, valid as
/// long as it is read at least once every 2^24 counts (every tick does).
struct SysTickClock {
    last: u32,
    total: u64,
}

impl Clock for SysTickClock {
    fn now_ns(&mut self) -> u64 {
        let now = cortex_m::peripheral::SYST::get_current();
        let elapsed = self.last.wrapping_sub(now) & 0x00FF_FFFF;
        self.last = now;
        self.total += elapsed as u64;
        self.total
    }
}

fn stack_pointer() -> usize {
    cortex_m::register::msp::read() as usize
}

#[entry]
fn main() -> ! {
    firmware::logger::init();
    let mut cp = match cortex_m::Peripherals::take() {
        Some(p) => p,
        None => fail("no core peripherals"),
    };
    cp.SYST.set_clock_source(SystClkSource::Core);
    cp.SYST.set_reload(0x00FF_FFFF);
    cp.SYST.clear_current();
    cp.SYST.enable_counter();

    hprintln!(
        "{} firmware: Cortex-M4F, f32, paper scenario, {} ticks",
        KIND.name(),
        PAPER_TICKS
    );
    let per_count = calibrate();
    let ctl = match PaperController::<f32>::new(paper_config(KIND)) {
        Ok(c) => c,
        Err(_) => fail("controller configuration refused"),
    };
    // SAFETY: single-threaded, written once before any reference is taken.
    #[allow(static_mut_refs)]
    let ctl: &mut PaperController<f32> = unsafe { CONTROLLER.write(ctl) };

    hprintln!(
        "ram: Controller {} B (heading MPC {} B, surge MPC {} B, guidance {} B, coupled MPC {} B; {}, {})",
        size_of::<PaperController<f32>>(),
        size_of::<controller::heading::HeadingMpc<f32, 70, 30>>(),
        size_of::<controller::surge::SurgeMpc<f32, 30, 5>>(),
        size_of::<controller::guidance::Guidance<f32>>(),
        size_of::<controller::coupled::CoupledMpc<f32, 70, 30, 30, 5, 35>>(),
        if !cfg!(feature = "small-ram") {
            "coupled MPC built in"
        } else {
            "no coupled MPC"
        },
        if !cfg!(feature = "small-ram") {
            "speed step prepared ahead"
        } else {
            "speed step built on its tick"
        }
    );

    // Paint the stack below the current frame.
    let sp = stack_pointer();
    let bottom = sp - PAINT_BYTES;
    let top = sp - 64;
    for a in (bottom..top).step_by(4) {
        // SAFETY: unused stack memory below the live frame (RAM is 4 MiB, the statics sit at its start).
        unsafe { core::ptr::write_volatile(a as *mut u32, PAINT) };
    }

    let mut clock = SysTickClock {
        last: cortex_m::peripheral::SYST::get_current(),
        total: 0,
    };
    let mut costs = [0u32; PAPER_TICKS];
    let (mut worst, mut worst_tick) = (0u32, 0usize);
    let (mut worst_plain, mut worst_plain_tick) = (0u32, 0usize);
    let (mut worst_relin, mut worst_relin_tick) = (0u32, 0usize);
    // The coupled MPC's stages (SysTick counts): their sums and those of the worst tick.
    let mut stage_sum = [0u64; 4];
    let mut stage_worst = [0u64; 4];
    let digest = run_paper(ctl, PAPER_TICKS, &mut clock, |k, out, cost| {
        let c = cost as u32;
        let st = &out.telemetry.coupled;
        let stages = [st.linearize_ns, st.condense_ns, st.setup_ns, st.solve_ns];
        for (s, v) in stage_sum.iter_mut().zip(stages.iter()) {
            *s += *v;
        }
        if let Some(slot) = costs.get_mut(k) {
            *slot = c;
        }
        if c > worst {
            worst = c;
            worst_tick = k;
            stage_worst = stages;
        }
        // Ticks without a re-linearization, and the re-linearization ticks (the speed step
        // switches both MPCs to the new operating point prepared ahead).
        if !out.telemetry.reconfigured && c > worst_plain {
            worst_plain = c;
            worst_plain_tick = k;
        }
        if out.telemetry.reconfigured && c > worst_relin {
            worst_relin = c;
            worst_relin_tick = k;
        }
    });

    // The stack high-water mark: the lowest painted word that changed.
    let mut low = top;
    for a in (bottom..top).step_by(4) {
        // SAFETY: reading back the painted region.
        if unsafe { core::ptr::read_volatile(a as *const u32) } != PAINT {
            low = a;
            break;
        }
    }
    costs.sort_unstable();
    let median = costs[PAPER_TICKS / 2];
    let p99 = costs[PAPER_TICKS * 99 / 100];
    hprintln!(
        "stack: {} B below main's frame during the run (step + harness)",
        sp - low
    );
    let instr = |c: u32| c as u64 * per_count as u64;
    hprintln!(
        "instructions per tick (QEMU -icount, {} per count): median {} p99 {} max {} (tick {}); max without re-linearization {} (tick {}); re-linearization {} (tick {})",
        per_count,
        instr(median),
        instr(p99),
        instr(worst),
        worst_tick,
        instr(worst_plain),
        worst_plain_tick,
        instr(worst_relin),
        worst_relin_tick
    );
    if KIND == ControllerKind::Coupled {
        let mean = |s: u64| s * per_count as u64 / PAPER_TICKS as u64;
        let at = |s: u64| s * per_count as u64;
        hprintln!(
            "coupled stages, mean instructions per tick: linearize+discretize {} condense {} qp setup {} qp solve {}; at the worst tick: {} {} {} {}",
            mean(stage_sum[0]),
            mean(stage_sum[1]),
            mean(stage_sum[2]),
            mean(stage_sum[3]),
            at(stage_worst[0]),
            at(stage_worst[1]),
            at(stage_worst[2]),
            at(stage_worst[3])
        );
    }
    hprintln!(
        "metrics: speed_dip_max={} cross_track_final={} qp_iter_max={}/{} fallbacks={}",
        digest.speed_dip_max,
        digest.cross_track_final,
        digest.qp_iterations_max_heading,
        digest.qp_iterations_max_surge,
        digest.fallbacks
    );
    hprintln!(
        "digest: {:016x} ticks={} waypoints={} violations={}",
        digest.checksum,
        digest.ticks,
        digest.waypoints_reached,
        digest.violations
    );
    if digest.waypoints_reached == 4 && digest.violations == 0 {
        debug::exit(debug::EXIT_SUCCESS);
    } else {
        debug::exit(debug::EXIT_FAILURE);
    }
    loop {
        cortex_m::asm::wfi();
    }
}

/// Instructions per SysTick count, from a loop of exactly 2 x 100,000 instructions. Under
/// QEMU's -icount shift=0 (one instruction per virtual ns, SysTick at the 25 MHz system
/// clock) this is 40; on real silicon the counts are core cycles and this ratio is not an
/// instruction rate.
fn calibrate() -> u32 {
    const LOOPS: u32 = 100_000;
    let t0 = cortex_m::peripheral::SYST::get_current();
    let mut n = LOOPS;
    // SAFETY: a register-only countdown loop.
    unsafe {
        core::arch::asm!("2:", "subs {0}, {0}, #1", "bne 2b", inout(reg) n, options(nomem, nostack));
    }
    let t1 = cortex_m::peripheral::SYST::get_current();
    let counts = t0.wrapping_sub(t1) & 0x00FF_FFFF;
    let per = (2 * LOOPS + counts / 2).checked_div(counts).unwrap_or(0);
    hprintln!(
        "calibration: {} instructions = {} systick counts (n = {})",
        2 * LOOPS,
        counts,
        n
    );
    per
}

fn fail(why: &str) -> ! {
    hprintln!("error: {}", why);
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    hprintln!("panic: {}", info);
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}
