//! The in-process closed loop: the CyberShip II plant (eq (1b), RK4 at 0.01 s, inputs held
//! over Ts) driven by the no_std controller, with the seeded disturbances of section 4.

use crate::error::PlantError;
use crate::scenario::{Disturbance, Scenario};
use crate::stepping::{run_loop, ControlPort, Exchange, RowSink, Stopped, TickTelemetry};
use controller::qp::QpStatus;
use controller::{
    Clock, ControllerKind, Measurement, PaperController, Real, StepOutput, StepStatus, Vessel, VesselParams,
    VesselState,
};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;
use shm_bridge::signals::StopFlag;
use std::io::Write;
use std::path::Path;
use std::time::Instant;

/// The plant's integration step, s.
pub const RK4_STEP: f64 = 0.01;

/// Controller float type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    /// f64: the host's default.
    F64,
    /// f32: what the Cortex-M4F's FPU computes in.
    F32,
}

impl Precision {
    /// Both float types.
    pub const ALL: [Precision; 2] = [Precision::F64, Precision::F32];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F64 => "f64",
            Precision::F32 => "f32",
        }
    }
}

/// One row of trajectory.csv: the state at the start of a tick and what the controller did.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct Row {
    pub t: f64,
    pub x: f64,
    pub y: f64,
    pub psi: f64,
    pub u: f64,
    pub v: f64,
    pub r: f64,
    pub tau_x: f64,
    pub tau_z: f64,
    pub psi_d: f64,
    pub u_d: f64,
    pub y_e: f64,
    pub leg: usize,
    pub pc: f64,
    pub qp_iter_heading: u16,
    pub qp_iter_surge: u16,
}

/// The trajectory.csv header, exactly as docs/formats.md gives it.
pub const TRAJECTORY_HEADER: &str =
    "t,x,y,psi,u,v,r,tau_x,tau_z,psi_d,u_d,y_e,leg,pc,qp_iter_heading,qp_iter_surge";

/// Wall-clock timing of the controller stages (varies run to run; never in trajectory.csv).
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Timing {
    pub heading_solve_ns_max: u64,
    pub surge_solve_ns_max: u64,
    pub predictor_ns_max: u64,
    pub tick_ns_max: u64,
    pub tick_ns_mean: f64,
    pub run_wall_s: f64,
}

/// What a run produced.
#[derive(Clone, Debug)]
pub struct SimResult {
    pub rows: Vec<Row>,
    pub final_state: VesselState<f64>,
    pub waypoints_reached: usize,
    pub qp_fallbacks: usize,
    /// Ticks on which a QP used up its budget (`StepStatus::BudgetExit`).
    pub budget_exits: usize,
    pub qp_not_optimal: usize,
    pub invalid_measurements: usize,
    pub timing: Timing,
    /// Why the run ended early (the rows up to then are kept), if it did.
    pub failure: Option<String>,
    /// The stop request that ended it, if one did.
    pub stopped: Option<Stopped>,
}

/// Options of one run.
pub struct SimOptions<'a> {
    pub method: ControllerKind,
    pub precision: Precision,
    /// Overrides the disturbance seed of the scenario.
    pub seed: Option<u64>,
    /// Where `--dump-qp` writes its JSON lines.
    pub dump_qp: Option<&'a mut dyn Write>,
    /// Stream the rows to this trajectory.csv as the run goes.
    pub trajectory: Option<&'a Path>,
    /// Keep the rows in [`SimResult::rows`] (for metrics and figures).
    pub keep_rows: bool,
    /// SIGINT/SIGTERM: the run stops at the next tick boundary.
    pub stop: StopFlag,
}

impl Default for SimOptions<'_> {
    /// MBD in f64, the scenario's seed, rows kept, nothing written, no signal watched.
    fn default() -> Self {
        SimOptions {
            method: ControllerKind::Mbd,
            precision: Precision::F64,
            seed: None,
            dump_qp: None,
            trajectory: None,
            keep_rows: true,
            stop: StopFlag::never(),
        }
    }
}

/// The seeded disturbance of section 4: band-limited white noise of power P (samples
/// N(0, P / Ts), held for one tick) on the weighted channels plus a constant force.
pub struct DisturbanceSource {
    spec: Option<Disturbance>,
    rng: ChaCha8Rng,
    normal: Normal<f64>,
}

impl DisturbanceSource {
    pub fn new(spec: Option<Disturbance>, ts: f64, seed_override: Option<u64>) -> Result<Self, PlantError> {
        let seed = seed_override.or(spec.as_ref().map(|d| d.seed)).unwrap_or(0);
        let sigma = spec.as_ref().map_or(0.0, |d| (d.noise_power / ts).sqrt());
        let normal = Normal::new(0.0, sigma)
            .map_err(|e| PlantError::usage(format!("disturbance.noise_power: {e}")))?;
        Ok(DisturbanceSource {
            spec,
            rng: ChaCha8Rng::seed_from_u64(seed),
            normal,
        })
    }

    /// The generalized force [surge N, sway N, yaw N m] for the next tick.
    pub fn sample(&mut self) -> Vector3<f64> {
        let Some(d) = &self.spec else {
            return Vector3::zeros();
        };
        let mut f = Vector3::new(d.constant[0], d.constant[1], d.constant[2]);
        for i in 0..3 {
            // Draw for every channel, weighted, so a channel's weight never shifts the others' draws.
            let n = self.normal.sample(&mut self.rng);
            f[i] += d.noise_channels[i] * n;
        }
        f
    }
}

/// The plant: holds [tau_x, tau_z] and the external force for one interval of length `ts`
/// and integrates eq (1b) with RK4 at 0.01 s.
pub struct Plant {
    pub vessel: Vessel<f64>,
    pub state: VesselState<f64>,
}

impl Plant {
    pub fn new(params: VesselParams<f64>, state: VesselState<f64>) -> Result<Self, PlantError> {
        let vessel = Vessel::new(params).ok_or_else(|| PlantError::usage("singular mass matrix"))?;
        Ok(Plant { vessel, state })
    }

    /// The plant of a scenario at its initial state, with its seeded disturbance source
    /// (`seed` overrides the scenario's).
    pub fn for_scenario(
        scenario: &Scenario,
        seed: Option<u64>,
    ) -> Result<(Self, DisturbanceSource), PlantError> {
        let plant = Plant::new(
            VesselParams::named(scenario.param_set()),
            scenario.initial_state(),
        )?;
        let dist = DisturbanceSource::new(scenario.disturbance.clone(), scenario.ts, seed)?;
        Ok((plant, dist))
    }

    /// Advances by `dt` with zero-order-hold inputs: ceil(dt / 0.01) equal RK4 steps.
    pub fn advance(&mut self, tau_x: f64, tau_z: f64, tau_ext: Vector3<f64>, dt: f64) {
        let n = ((dt / RK4_STEP) - 1e-9).ceil().max(1.0) as usize;
        let h = dt / n as f64;
        for _ in 0..n {
            self.state = self.vessel.rk4_step(&self.state, tau_x, tau_z, tau_ext, h);
        }
    }
}

struct WallClock(Instant);

impl Clock for WallClock {
    fn now_ns(&mut self) -> u64 {
        self.0.elapsed().as_nanos() as u64
    }
}

/// Runs a scenario closed-loop in-process.
pub fn simulate(scenario: &Scenario, opts: SimOptions<'_>) -> Result<SimResult, PlantError> {
    match opts.precision {
        Precision::F64 => run::<f64>(scenario, opts),
        Precision::F32 => run::<f32>(scenario, opts),
    }
}

/// The controller in this process, called directly: the in-process [`ControlPort`], with
/// the wall-clock timing of its stages and the QP export.
struct InProcess<'a, T: Real> {
    ctl: Box<PaperController<T>>,
    clock: WallClock,
    timing: Timing,
    tick_ns_sum: f64,
    fallbacks: usize,
    budget_exits: usize,
    not_optimal: usize,
    invalid: usize,
    dump_qp: Option<&'a mut dyn Write>,
}

impl<T: Real> ControlPort for InProcess<'_, T> {
    fn exchange(
        &mut self,
        k: usize,
        t: f64,
        s: &VesselState<f64>,
        _stop: &StopFlag,
    ) -> Result<Exchange, PlantError> {
        let m = Measurement::of_state(T::of(t), s.to_array().map(T::of));
        let t0 = self.clock.now_ns();
        let out: StepOutput<T> = self.ctl.step(&m, &mut self.clock);
        let tick_ns = self.clock.now_ns().saturating_sub(t0);
        let tm = &out.telemetry;
        let timing = &mut self.timing;
        timing.tick_ns_max = timing.tick_ns_max.max(tick_ns);
        timing.heading_solve_ns_max = timing.heading_solve_ns_max.max(tm.heading_solve_ns);
        timing.surge_solve_ns_max = timing.surge_solve_ns_max.max(tm.surge_solve_ns);
        timing.predictor_ns_max = timing.predictor_ns_max.max(tm.predictor_ns);
        self.tick_ns_sum += tick_ns as f64;
        match out.status {
            StepStatus::QpFallback => self.fallbacks += 1,
            StepStatus::BudgetExit => self.budget_exits += 1,
            StepStatus::InvalidMeasurement => self.invalid += 1,
            _ => {}
        }
        if tm.heading_qp.status != QpStatus::Optimal || tm.surge_qp.status != QpStatus::Optimal {
            self.not_optimal += 1;
        }
        if let Some(w) = self.dump_qp.as_deref_mut() {
            dump_qps(w, &self.ctl, k, &out).map_err(|e| PlantError::run(format!("--dump-qp: {e}")))?;
        }
        Ok(Exchange {
            command: Some((out.command.tau_x.as_f64(), out.command.tau_z.as_f64())),
            telemetry: TickTelemetry {
                psi_d: tm.guidance.psi_d.as_f64(),
                u_d: tm.u_d.as_f64(),
                y_e: tm.guidance.y_e.as_f64(),
                leg: tm.guidance.leg,
                pc: tm.pc.as_f64(),
                qp_iter_heading: tm.heading_qp.iterations,
                qp_iter_surge: tm.surge_qp.iterations,
            },
            end_after: None,
        })
    }
}

fn run<T: Real>(scenario: &Scenario, opts: SimOptions<'_>) -> Result<SimResult, PlantError> {
    // Built (and so checked) in the run's own float type: a value that f32 cannot hold is
    // refused here, naming the field, rather than falling back on every tick.
    let ctl = scenario
        .build_controller::<T>(opts.method)
        .map_err(|e| PlantError::usage(format!("scenario {}: {e}", scenario.name)))?;
    let mut port = InProcess {
        ctl,
        clock: WallClock(Instant::now()),
        timing: Timing::default(),
        tick_ns_sum: 0.0,
        fallbacks: 0,
        budget_exits: 0,
        not_optimal: 0,
        invalid: 0,
        dump_qp: opts.dump_qp,
    };
    let mut sink = RowSink::new(opts.trajectory, opts.keep_rows)?;
    let run_start = Instant::now();
    let end = run_loop(scenario, opts.seed, &mut port, &mut sink, &opts.stop)?;
    let rows = sink.finish()?;
    // A simulation's sensor is perfect: a measurement the controller refuses means the state
    // left what it can control, and the run is not the closed loop it claims to be.
    let failure = end.failure.or_else(|| {
        (port.invalid > 0).then(|| {
            format!(
                "the controller refused {} of {} measurements (beyond its plausibility limits) and returned its safe command",
                port.invalid, end.ticks
            )
        })
    });
    let mut timing = port.timing;
    timing.run_wall_s = run_start.elapsed().as_secs_f64();
    timing.tick_ns_mean = if end.ticks > 0 {
        port.tick_ns_sum / end.ticks as f64
    } else {
        0.0
    };
    Ok(SimResult {
        rows,
        final_state: end.final_state,
        waypoints_reached: port.ctl.guidance().waypoints_reached(),
        qp_fallbacks: port.fallbacks,
        budget_exits: port.budget_exits,
        qp_not_optimal: port.not_optimal,
        invalid_measurements: port.invalid,
        timing,
        failure,
        stopped: end.stopped,
    })
}

/// Why the plant state at time t is unusable, if it is: a non-finite value ends the run
/// (its rows so far are kept and written).
pub fn non_finite(s: &VesselState<f64>, t: f64) -> Option<String> {
    const NAMES: [&str; 6] = ["x", "y", "psi", "u", "v", "r"];
    let a = s.to_array();
    let i = a.iter().position(|v| !v.is_finite())?;
    Some(format!(
        "the plant state became non-finite at t = {t:.2} s ({} = {})",
        NAMES[i], a[i]
    ))
}

/// The status name used in the QP export.
pub fn status_name(s: QpStatus) -> &'static str {
    match s {
        QpStatus::Optimal => "optimal",
        QpStatus::IterationLimit => "iteration_limit",
        QpStatus::Infeasible => "infeasible",
        QpStatus::NonConvex => "non_convex",
        QpStatus::InvalidInput => "invalid_input",
        QpStatus::NotSetUp => "not_set_up",
    }
}

#[derive(Serialize)]
struct QpRecord<'a> {
    controller: &'a str,
    tick: usize,
    #[serde(rename = "H")]
    h: Vec<Vec<f64>>,
    f: Vec<f64>,
    #[serde(rename = "A")]
    a: Vec<Vec<f64>>,
    #[serde(rename = "lbA")]
    lba: Vec<f64>,
    #[serde(rename = "ubA")]
    uba: Vec<f64>,
    lb: Vec<f64>,
    ub: Vec<f64>,
    x: Vec<f64>,
    iterations: u16,
    status: &'a str,
    solve_ns: u64,
}

fn to_vec<T: Real>(v: &[T]) -> Vec<f64> {
    v.iter().map(|x| x.as_f64()).collect()
}

fn to_mat<T: Real, const N: usize>(m: &[[T; N]]) -> Vec<Vec<f64>> {
    m.iter().map(|r| to_vec(r)).collect()
}

/// Writes the QPs of tick k as JSON lines: heading and surge (SMPC, MBD), or the coupled
/// MPC's one.
fn dump_qps<T: Real>(
    w: &mut dyn Write,
    ctl: &PaperController<T>,
    tick: usize,
    out: &StepOutput<T>,
) -> std::io::Result<()> {
    macro_rules! record {
        ($name:expr, $mpc:expr, $info:expr, $ns:expr, $n:expr) => {{
            let mpc = $mpc;
            let mut h = [[T::zero(); $n]; $n];
            mpc.hessian_into(&mut h);
            let mut a = [[T::zero(); $n]; $n];
            mpc.constraint_matrix_into(&mut a);
            let (lb, ub, lba, uba) = mpc.bounds();
            let rec = QpRecord {
                controller: $name,
                tick,
                h: to_mat(&h),
                f: to_vec(mpc.linear_term()),
                a: to_mat(&a),
                lba: to_vec(&lba),
                uba: to_vec(&uba),
                lb: to_vec(&lb),
                ub: to_vec(&ub),
                x: to_vec(mpc.plan()),
                iterations: $info.iterations,
                status: status_name($info.status),
                solve_ns: $ns,
            };
            serde_json::to_writer(&mut *w, &rec)?;
            w.write_all(b"\n")?;
        }};
    }
    let tm = &out.telemetry;
    match (ctl.heading(), ctl.surge(), ctl.coupled()) {
        (Some(heading), Some(surge), _) => {
            record!(
                "heading",
                heading.mpc(),
                tm.heading_qp,
                tm.heading_solve_ns,
                controller::controller::PAPER_NU
            );
            record!(
                "surge",
                surge.mpc(),
                tm.surge_qp,
                tm.surge_solve_ns,
                controller::controller::PAPER_NUU
            );
        }
        (_, _, Some(coupled)) => record!(
            "coupled",
            coupled,
            tm.heading_qp,
            tm.heading_solve_ns,
            controller::controller::PAPER_NC
        ),
        _ => {}
    }
    Ok(())
}
