//! The cost of a controller tick measured on the target.
//!
//! Under QEMU (`-icount shift=0`: one instruction per virtual ns) SysTick, clocked at the
//! board's 25 MHz, counts instructions in units of 40 ([`SysTickMeter`], calibrated at
//! start); the unit is instructions. On silicon (feature `dwt`) the DWT cycle counter
//! counts core cycles ([`DwtMeter`]); the unit is cycles. QEMU does not model the DWT.

use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::SYST;
use wire::CostUnit;

/// Something that measures the cost of a stretch of code.
pub trait CostMeter {
    /// What [`CostMeter::measure`] counts.
    const UNIT: CostUnit;
    /// Runs `f`, returning its result and its cost.
    fn measure<R>(&mut self, f: impl FnOnce() -> R) -> (R, u32);
    /// The cost in ns of the target's clock (under QEMU -icount shift=0 an instruction is
    /// a virtual ns).
    fn to_ns(&self, cost: u32) -> u64;
    /// SysTick's reload value changed (a meter that counts on SysTick must know it).
    fn systick_reload(&mut self, reload: u32) {
        let _ = reload;
    }
}

/// SysTick as a free-running 24-bit down-counter at the core clock.
pub struct SysTickMeter {
    per_count: u32,
    reload: u32,
}

impl SysTickMeter {
    /// Starts SysTick (reload 2^24 - 1, core clock) and calibrates it against a loop of
    /// 200,000 instructions: under QEMU -icount shift=0 40 instructions per count.
    pub fn start(syst: &mut SYST) -> Self {
        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(0x00FF_FFFF);
        syst.clear_current();
        syst.enable_counter();
        SysTickMeter {
            per_count: calibrate(),
            reload: 0x00FF_FFFF,
        }
    }

    /// Instructions per SysTick count.
    pub fn per_count(&self) -> u32 {
        self.per_count
    }
}

impl CostMeter for SysTickMeter {
    const UNIT: CostUnit = CostUnit::Instructions;

    fn measure<R>(&mut self, f: impl FnOnce() -> R) -> (R, u32) {
        let t0 = SYST::get_current();
        let r = f();
        let t1 = SYST::get_current();
        // One wrap at most: a tick is far below the reload (at least 12,500 counts, 500,000
        // instructions, in a paced run; 2^24 otherwise).
        let counts = if t1 <= t0 {
            t0 - t1
        } else {
            t0 + (self.reload + 1) - t1
        };
        (r, counts.saturating_mul(self.per_count))
    }

    fn to_ns(&self, cost: u32) -> u64 {
        cost as u64
    }

    /// The node's paced mode sets the reload to half its period; a measured stretch must
    /// be shorter than reload + 1 counts.
    fn systick_reload(&mut self, reload: u32) {
        self.reload = reload.clamp(1, 0x00FF_FFFF);
    }
}

/// The DWT cycle counter (silicon; QEMU has none).
#[cfg(feature = "dwt")]
pub struct DwtMeter {
    core_hz: u32,
}

#[cfg(feature = "dwt")]
impl DwtMeter {
    /// Enables trace and the cycle counter; `core_hz` is the core clock the board runs.
    pub fn start(
        dcb: &mut cortex_m::peripheral::DCB,
        dwt: &mut cortex_m::peripheral::DWT,
        core_hz: u32,
    ) -> Self {
        dcb.enable_trace();
        dwt.enable_cycle_counter();
        DwtMeter { core_hz }
    }
}

#[cfg(feature = "dwt")]
impl CostMeter for DwtMeter {
    const UNIT: CostUnit = CostUnit::Cycles;

    fn measure<R>(&mut self, f: impl FnOnce() -> R) -> (R, u32) {
        let t0 = cortex_m::peripheral::DWT::cycle_count();
        let r = f();
        (r, cortex_m::peripheral::DWT::cycle_count().wrapping_sub(t0))
    }

    fn to_ns(&self, cost: u32) -> u64 {
        cost as u64 * 1_000_000_000 / self.core_hz.max(1) as u64
    }
}

/// Instructions per SysTick count, from a loop of exactly 2 x 100,000 instructions.
fn calibrate() -> u32 {
    const LOOPS: u32 = 100_000;
    let t0 = SYST::get_current();
    let n = countdown(LOOPS);
    let t1 = SYST::get_current();
    let counts = t0.wrapping_sub(t1) & 0x00FF_FFFF;
    core::hint::black_box(n);
    (2 * LOOPS + counts / 2).checked_div(counts).unwrap_or(0)
}

/// A register-only loop of `2 n` instructions (subs, bne).
#[allow(unsafe_code)]
fn countdown(mut n: u32) -> u32 {
    // SAFETY: touches one register and the flags, no memory, no stack.
    unsafe {
        core::arch::asm!("2:", "subs {0}, {0}, #1", "bne 2b", inout(reg) n, options(nomem, nostack));
    }
    n
}
