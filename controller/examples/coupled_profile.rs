//! One tick of the coupled MPC (the paper self-test, `controller::selftest`) under a
//! profiler: runs the self-test with the coupled MPC up to tick K, then tick K once more in
//! `coupled_profile_tick` (not inlined), which callgrind's `--toggle-collect` counts alone:
//!
//! ```text
//! cargo build --release -p controller --example coupled_profile
//! valgrind --tool=callgrind --collect-atstart=no --toggle-collect=coupled_profile_tick \
//!   --callgrind-out-file=cg.out target/release/examples/coupled_profile 1202 f32
//! callgrind_annotate --auto=no --inclusive=yes cg.out | head -40
//! ```
//!
//! Arguments: the tick K (default 1202, the second turn of `paper`) and the float type
//! (`f32`, the microcontroller's, or `f64`; default f32). It prints the tick's QP
//! working-set changes and the command.

use controller::selftest::{paper_config, RK4_SUBSTEPS};
use controller::{
    ControllerKind, Measurement, NoClock, PaperController, Real, StepOutput, Vessel, VesselState,
};
use nalgebra::Vector3;

/// The counted tick in f32 (callgrind: `--toggle-collect=coupled_profile_tick*`).
#[no_mangle]
#[inline(never)]
pub fn coupled_profile_tick_f32(ctl: &mut PaperController<f32>, m: &Measurement<f32>) -> StepOutput<f32> {
    ctl.step(m, &mut NoClock)
}

/// The counted tick in f64.
#[no_mangle]
#[inline(never)]
pub fn coupled_profile_tick_f64(ctl: &mut PaperController<f64>, m: &Measurement<f64>) -> StepOutput<f64> {
    ctl.step(m, &mut NoClock)
}

fn run<T: Real>(tick: usize, counted: fn(&mut PaperController<T>, &Measurement<T>) -> StepOutput<T>) {
    let mut ctl = Box::new(PaperController::<T>::new(paper_config(ControllerKind::Coupled)).expect("config"));
    let Some(vessel) = Vessel::new(ctl.config().params) else {
        return;
    };
    // The self-test's loop (`selftest::run_paper`): from u = 0.5 m/s, RK4 at Ts / 10.
    let mut state = VesselState {
        u: T::of(0.5),
        ..VesselState::default()
    };
    let h = ctl.config().ts / T::of(RK4_SUBSTEPS as f64);
    for k in 0..=tick {
        let m = Measurement::of_state(T::of(k as f64 * 0.1), state.to_array());
        let out = if k == tick {
            let out = counted(std::hint::black_box(&mut ctl), std::hint::black_box(&m));
            println!(
                "tick {tick}: {:?}, QP changes {}, tau_x {:.6}, tau_z {:.6}",
                out.status,
                out.telemetry.heading_qp.iterations,
                out.command.tau_x.as_f64(),
                out.command.tau_z.as_f64()
            );
            out
        } else {
            ctl.step(&m, &mut NoClock)
        };
        for _ in 0..RK4_SUBSTEPS {
            state = vessel.rk4_step(&state, out.command.tau_x, out.command.tau_z, Vector3::zeros(), h);
        }
    }
}

fn main() {
    let mut args = std::env::args().skip(1);
    let tick = args.next().and_then(|s| s.parse().ok()).unwrap_or(1202);
    match args.next().as_deref() {
        Some("f64") => run::<f64>(tick, coupled_profile_tick_f64),
        _ => run::<f32>(tick, coupled_profile_tick_f32),
    }
}
