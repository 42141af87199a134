//! The controller as a library, closed around a plant of the caller's own.
//!
//! ```text
//! cargo run -p controller --example own_plant
//! ```
//!
//! The controller only sees [`Measurement`]s and returns [`Command`]s, so the plant is
//! whatever answers a command with the next measurement: a simulator, a hardware-in-the-loop
//! rig or the vessel itself. Here it is the CyberShip II matrix model of eq (1b), integrated
//! with RK4 at 0.01 s while the command is held over Ts (zero-order hold, as the MPC models
//! of eqs (14) and (21) assume), and pushed by a constant body-frame force the controller
//! knows nothing of: 0.3 N on surge (the constant part of the paper's disturbance 1) and
//! 0.1 N on sway. The controller is the paper's MBD configuration of section 4 (five
//! way-points, 0.8 m/s, then 0.6 m/s from 200 s).

use controller::selftest::paper_config;
use controller::{
    Command, ControllerKind, Measurement, NoClock, PaperController, ParamSet, StepStatus, Vessel,
    VesselParams, VesselState,
};
use nalgebra::Vector3;

/// RK4 substeps per control tick: 10, i.e. 0.01 s at Ts = 0.1 s.
const SUBSTEPS: usize = 10;
/// Simulated time, s: the paper's scenario is 400 s long.
const DURATION: f64 = 400.0;
/// Print a line every this many seconds.
const PRINT_EVERY: f64 = 25.0;

/// The plant: a vessel model, its state and the environment acting on it.
struct Plant {
    vessel: Vessel<f64>,
    state: VesselState<f64>,
    /// Constant external force in the body frame [surge N, sway N, yaw N m], tau_ext of
    /// eq (1b): a push the controller does not model; its disturbance estimates of eqs (19)
    /// and (27) absorb it.
    tau_ext: Vector3<f64>,
}

impl Plant {
    /// Holds the command over `ts` seconds and integrates.
    fn advance(&mut self, cmd: Command<f64>, ts: f64) {
        let h = ts / SUBSTEPS as f64;
        for _ in 0..SUBSTEPS {
            self.state = self
                .vessel
                .rk4_step(&self.state, cmd.tau_x, cmd.tau_z, self.tau_ext, h);
        }
    }

    /// A perfect sensor: the full state at time t.
    fn measure(&self, t: f64) -> Measurement<f64> {
        Measurement::of_state(t, self.state.to_array())
    }
}

fn main() {
    let config = paper_config::<f64>(ControllerKind::Mbd);
    let ts = config.ts;
    let n_waypoints = config.waypoints.len();
    let (heading_limits, surge_limits) = (config.heading, config.surge);
    // 54 KB in f64 (27 KB in f32): boxed, off the stack.
    let mut ctl = Box::new(PaperController::<f64>::new(config).expect("the paper configuration is valid"));

    let vessel = Vessel::new(VesselParams::named(ParamSet::Cs2)).expect("CyberShip II's M is regular");
    let mut plant = Plant {
        vessel,
        state: VesselState {
            u: 0.5,
            ..VesselState::default()
        },
        tau_ext: Vector3::new(0.3, 0.1, 0.0),
    };

    // it_h, it_s: the most working-set changes of one heading / surge QP solve since the
    // previous line (most ticks are an early exit or a warm start with no change: 0).
    println!(
        "{:>6} {:>8} {:>8} {:>6} {:>7} {:>7} {:>7} {:>4} {:>7} {:>5} {:>5}  status",
        "t s", "x m", "y m", "u m/s", "psi deg", "tau_x N", "tau_z N", "leg", "y_e m", "it_h", "it_s"
    );
    let ticks = (DURATION / ts).round() as usize;
    let print_every = (PRINT_EVERY / ts).round() as usize;
    let (mut not_ok, mut max_iter_heading, mut max_iter_surge) = (0usize, 0u16, 0u16);
    let (mut iter_heading, mut iter_surge) = (0u16, 0u16);
    let mut last = None;
    for k in 0..ticks {
        let t = k as f64 * ts;
        let m = plant.measure(t);
        let out = ctl.step(&m, &mut NoClock);
        let (cmd, tm) = (out.command, &out.telemetry);

        // The command meets the limits of eqs (17), (25) on every tick, whatever the status.
        assert!(cmd.tau_x.abs() <= surge_limits.tau_max && cmd.tau_z.abs() <= heading_limits.tau_max);
        not_ok += (out.status != StepStatus::Ok) as usize;
        iter_heading = iter_heading.max(tm.heading_qp.iterations);
        iter_surge = iter_surge.max(tm.surge_qp.iterations);
        max_iter_heading = max_iter_heading.max(iter_heading);
        max_iter_surge = max_iter_surge.max(iter_surge);

        if k % print_every == 0 || k + 1 == ticks {
            println!(
                "{:6.1} {:8.2} {:8.2} {:6.3} {:7.1} {:7.3} {:7.3} {:4} {:7.3} {:5} {:5}  {:?}",
                t,
                m.x,
                m.y,
                m.u,
                m.psi.to_degrees(),
                cmd.tau_x,
                cmd.tau_z,
                tm.guidance.leg,
                tm.guidance.y_e,
                iter_heading,
                iter_surge,
                out.status
            );
            (iter_heading, iter_surge) = (0, 0);
        }
        last = Some(out);
        plant.advance(cmd, ts);
    }
    let last = last.expect("at least one tick");
    println!(
        "way-points reached: {} of {} after the start; final |y_e| = {:.4} m; ticks not Ok: {}; \
         most QP iterations: heading {}, surge {}",
        last.telemetry.waypoints_reached,
        n_waypoints - 1,
        last.telemetry.guidance.y_e.abs(),
        not_ok,
        max_iter_heading,
        max_iter_surge
    );
}
