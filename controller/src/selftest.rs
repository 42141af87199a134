//! A closed-loop self-test that runs anywhere the controller runs: the paper scenario of
//! section 4 (three 45 deg turns, no disturbance) against the CyberShip II model of
//! [`crate::model`] integrated in the controller's own float type, summarized in a compact
//! [`Digest`]. The Cortex-M4F firmware prints it; the host computes the same one, and the
//! two must agree (the controller uses the `libm` crate on every target, so f32 results are
//! bit-identical across the host and the MCU).
//!
//! The scenario data here mirror `plant`'s built-in `paper` scenario (a test holds the two
//! equal); the plant's RK4 runs in f64 while this one runs in T.

use crate::controller::ControllerKind;
use crate::controller::{Clock, ControllerConfig, Measurement, PaperController, StepOutput};
use crate::guidance::{BetaMode, GuidanceConfig};
use crate::model::{ParamSet, Vessel, VesselParams, VesselState};
use crate::mpc::MpcTuning;
use crate::qp::QpSettings;
use crate::real::Real;
use crate::surge::SurgeModelForm;
use nalgebra::Vector3;

/// The paper scenario's way-points (NED, m); see docs/model.md, section Scenarios.
pub const PAPER_WAYPOINTS: [[f64; 2]; 5] = [
    [0.0, 0.0],
    [15.0, 0.0],
    [75.0, 60.0],
    [75.0, 145.0],
    [45.0, 175.0],
];
/// Commanded speed steps [t, u_d] (s, m/s): 0.8 m/s, then 0.6 m/s from 200 s.
pub const PAPER_SPEED: [[f64; 2]; 2] = [[0.0, 0.8], [200.0, 0.6]];
/// 400 s at Ts = 0.1 s.
pub const PAPER_TICKS: usize = 4000;
/// RK4 substeps per controller tick (0.01 s).
pub const RK4_SUBSTEPS: usize = 10;

/// The controller configuration of the paper scenario (the tools' defaults).
pub fn paper_config<T: Real>(method: ControllerKind) -> ControllerConfig<T> {
    let c = T::of;
    let mut waypoints = heapless::Vec::new();
    for w in PAPER_WAYPOINTS {
        let _ = waypoints.push([c(w[0]), c(w[1])]);
    }
    let mut speed = heapless::Vec::new();
    for s in PAPER_SPEED {
        let _ = speed.push([c(s[0]), c(s[1])]);
    }
    ControllerConfig {
        params: VesselParams::<f64>::named(ParamSet::Cs2).cast(),
        ts: c(0.1),
        method,
        waypoints,
        speed,
        guidance: GuidanceConfig {
            delta: c(8.0),
            switch_distance: c(4.0),
            beta_mode: BetaMode::Adaptive,
            beta_time_constant: c(5.0),
            adaptive_gain: c(0.005),
            preview: false,
        },
        heading: MpcTuning {
            q: c(1.0),
            r: c(1.0),
            tau_max: c(1.0),
            dtau_max: c(0.5),
        },
        surge: MpcTuning {
            q: c(1.0),
            r: c(1.0),
            tau_max: c(5.0),
            dtau_max: c(5.0),
        },
        surge_model: SurgeModelForm::Jacobian,
        qp: QpSettings::mpc(),
    }
}

/// The summary of a self-test run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Digest {
    /// FNV-1a over the bit patterns of every (tau_x, tau_z) command, widened to f64.
    pub checksum: u64,
    /// Ticks run.
    pub ticks: u32,
    /// Way-points after the start reached at the last tick (4 of the 5 when the whole path
    /// was sailed).
    pub waypoints_reached: u32,
    /// Ticks beyond a limit by more than 8 ulps of T at the limit (1e-9 for f64 in the
    /// tools; f32 cannot resolve that).
    pub violations: u32,
    /// max(u_d - u) over t >= 10 s (all turns together; the tools' per-turn windows need
    /// the whole history, which an MCU does not keep).
    pub speed_dip_max: f64,
    /// |y_e| at the last tick, m.
    pub cross_track_final: f64,
    /// The most working-set changes of one heading QP solve.
    pub qp_iterations_max_heading: u16,
    /// The most working-set changes of one surge QP solve.
    pub qp_iterations_max_surge: u16,
    /// Ticks on which either QP fell back to the shifted previous plan.
    pub fallbacks: u32,
}

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;

fn fnv1a(mut h: u64, v: u64) -> u64 {
    for b in v.to_le_bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(FNV_PRIME);
    }
    h
}

/// Runs `ticks` ticks of the paper scenario from u = 0.5 m/s with `ctl` (configured with
/// [`paper_config`]). `each_tick` sees every step's output and its clock reading in ns
/// (or counter units); it is where the firmware measures.
pub fn run_paper<T: Real, C: Clock>(
    ctl: &mut PaperController<T>,
    ticks: usize,
    clock: &mut C,
    mut each_tick: impl FnMut(usize, &StepOutput<T>, u64),
) -> Digest {
    let mut vessel_state = VesselState {
        u: T::of(0.5),
        ..VesselState::default()
    };
    let params = ctl.config().params;
    let limits = (ctl.config().heading, ctl.config().surge);
    let ts = ctl.config().ts;
    let vessel = match Vessel::new(params) {
        Some(v) => v,
        None => return Digest::default(),
    };
    let h = ts / T::of(RK4_SUBSTEPS as f64);
    let slack = |limit: T| T::of(8.0) * T::EPS * limit;
    let mut d = Digest {
        checksum: FNV_OFFSET,
        ..Digest::default()
    };
    let mut prev = (T::zero(), T::zero());
    let mut last_ye = T::zero();
    for k in 0..ticks {
        let m = Measurement::of_state(T::of(k as f64 * 0.1), vessel_state.to_array());
        let t0 = clock.now_ns();
        let out = ctl.step(&m, clock);
        let cost = clock.now_ns().wrapping_sub(t0);
        each_tick(k, &out, cost);
        let (tx, tz) = (out.command.tau_x, out.command.tau_z);
        d.checksum = fnv1a(d.checksum, tx.as_f64().to_bits());
        d.checksum = fnv1a(d.checksum, tz.as_f64().to_bits());
        let (hl, sl) = limits;
        let viol = tz.abs() > hl.tau_max + slack(hl.tau_max)
            || (tz - prev.1).abs() > hl.dtau_max + slack(hl.dtau_max)
            || tx.abs() > sl.tau_max + slack(sl.tau_max)
            || (tx - prev.0).abs() > sl.dtau_max + slack(sl.dtau_max);
        d.violations += viol as u32;
        d.fallbacks += (out.telemetry.heading_fallback || out.telemetry.surge_fallback) as u32;
        d.qp_iterations_max_heading = d
            .qp_iterations_max_heading
            .max(out.telemetry.heading_qp.iterations);
        d.qp_iterations_max_surge = d.qp_iterations_max_surge.max(out.telemetry.surge_qp.iterations);
        let dip = out.telemetry.u_d - vessel_state.u;
        if m.t >= T::of(10.0) {
            d.speed_dip_max = d.speed_dip_max.max(dip.as_f64());
        }
        last_ye = out.telemetry.guidance.y_e;
        d.waypoints_reached = out.telemetry.waypoints_reached as u32;
        prev = (tx, tz);
        for _ in 0..RK4_SUBSTEPS {
            vessel_state = vessel.rk4_step(&vessel_state, tx, tz, Vector3::zeros(), h);
        }
        d.ticks += 1;
    }
    d.cross_track_final = last_ye.abs().as_f64();
    d
}
