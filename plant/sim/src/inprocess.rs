//! `plant simulate`: the closed loop in one process, the no_std controller called directly
//! as the stepping loop's [`ControlPort`], with the wall-clock timing of its stages and the
//! QP export.

use crate::error::PlantError;
use crate::precision::Precision;
use crate::qp_export::dump_qps;
use crate::scenario::Scenario;
use crate::stepping::{run_loop, ControlPort, Exchange, Row, RowSink, Stopped, TickTelemetry};
use crate::stop::{Never, Stop};
use controller::qp::QpStatus;
use controller::{
    Clock, ControllerKind, Measurement, PaperController, Real, StepOutput, StepStatus, VesselState,
};
use serde::Serialize;
use std::io::Write;
use std::path::Path;
use std::time::Instant;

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
    /// Way-points after the start reached, by the plant's own path (not the controller's).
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
    /// The scenario's faults as applied (empty without a schedule).
    pub faults_applied: Vec<crate::faults::Applied>,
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
    /// A stop request (SIGINT/SIGTERM in the tool): the run stops at the next tick boundary.
    pub stop: &'a dyn Stop,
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
            stop: &Never,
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
    /// What a `kill` fault's fresh controller is built from.
    scenario: Scenario,
    method: ControllerKind,
    /// The ticks whose measurement the controller refused.
    invalid_ticks: Vec<usize>,
    restarts: usize,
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
        _stop: &dyn Stop,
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
            StepStatus::InvalidMeasurement => {
                self.invalid += 1;
                self.invalid_ticks.push(k);
            }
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

    /// A `kill` fault: a fresh controller of the same scenario in place of the running one.
    fn restart(&mut self, _k: usize, _t: f64) -> Result<(), PlantError> {
        self.ctl = self
            .scenario
            .build_controller::<T>(self.method)
            .map_err(|e| PlantError::usage(format!("scenario {}: {e}", self.scenario.name)))?;
        self.restarts += 1;
        Ok(())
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
        scenario: scenario.clone(),
        method: opts.method,
        invalid_ticks: Vec::new(),
        restarts: 0,
        clock: WallClock(Instant::now()),
        timing: Timing::default(),
        tick_ns_sum: 0.0,
        fallbacks: 0,
        budget_exits: 0,
        not_optimal: 0,
        invalid: 0,
        dump_qp: opts.dump_qp,
    };
    let mut sink = RowSink::new(opts.trajectory, opts.keep_rows, !scenario.fault.is_empty())?;
    let run_start = Instant::now();
    let end = run_loop(scenario, opts.seed, &mut port, &mut sink, opts.stop)?;
    let rows = sink.finish()?;
    // A simulation's sensor is perfect (but where a sensor fault acts): a measurement the
    // controller refuses means the state left what it can control, and the run is not the
    // closed loop it claims to be.
    let unfaulted = port
        .invalid_ticks
        .iter()
        .filter(|k| end.sensor_faulted_ticks.binary_search(k).is_err())
        .count();
    let failure = end.failure.clone().or_else(|| {
        (unfaulted > 0).then(|| {
            format!(
                "the controller refused {unfaulted} of {} measurements without a sensor fault (beyond its plausibility limits) and returned its safe command",
                end.ticks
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
        waypoints_reached: end.waypoints_reached,
        qp_fallbacks: port.fallbacks,
        budget_exits: port.budget_exits,
        qp_not_optimal: port.not_optimal,
        invalid_measurements: port.invalid,
        timing,
        failure,
        stopped: end.stopped,
        faults_applied: end.faults_applied,
    })
}
