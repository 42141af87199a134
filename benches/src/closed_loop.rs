//! The closed loop of `plant simulate` (plant/sim/src/inprocess.rs), one tick at a time, so that a
//! benchmark can time each stage, stop at any tick and clone the controller there.

use controller::real::Real;
use controller::{Clock, ControllerKind, Measurement, NoClock, PaperController, StepOutput};
use plant_sim::vessel::{DisturbanceSource, Plant};
use plant_sim::Scenario;
use std::time::Instant;

/// A monotonic wall clock for [`controller::Controller::step`]'s per-stage timing.
pub struct WallClock(Instant);

impl WallClock {
    pub fn new() -> Self {
        WallClock(Instant::now())
    }
}

impl Default for WallClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for WallClock {
    #[inline]
    fn now_ns(&mut self) -> u64 {
        self.0.elapsed().as_nanos() as u64
    }
}

/// A closed-loop run of a scenario, the controller in f64 (or in f32, [`Run::new_in`], as
/// `plant simulate --precision f32`): the same controller, plant, disturbance draws and
/// order of operations as `plant_sim::simulate`, so tick k here is tick k there. (The plant
/// side is not `Clone`: a run at tick k is had by replaying it, [`Run::at`].)
pub struct Run<T = f64> {
    pub ctl: Box<PaperController<T>>,
    plant: PlantState,
    ts: f64,
    /// The next tick to run.
    pub tick: usize,
    /// Ticks in the scenario.
    pub ticks: usize,
}

struct PlantState {
    plant: Plant,
    dist: DisturbanceSource,
    scenario: Scenario,
    method: ControllerKind,
}

impl Run {
    /// An f64 run at tick 0.
    pub fn new(scenario: &Scenario, method: ControllerKind) -> Result<Self, String> {
        Self::new_in(scenario, method)
    }

    /// An f64 run stopped just before tick `k` (ticks 0..k done).
    pub fn at(scenario: &Scenario, method: ControllerKind, k: usize) -> Result<Self, String> {
        let mut run = Self::new(scenario, method)?;
        while run.tick < k && run.tick < run.ticks {
            run.tick_with(&mut NoClock);
        }
        Ok(run)
    }
}

impl<T: Real> Run<T> {
    /// A run at tick 0 with the controller in `T`.
    pub fn new_in(scenario: &Scenario, method: ControllerKind) -> Result<Self, String> {
        let config = scenario.controller_config::<T>(method)?;
        let ctl = Box::new(
            PaperController::<T>::new(config).map_err(|e| format!("controller configuration: {e:?}"))?,
        );
        let (plant, dist) = Plant::for_scenario(scenario, None).map_err(|e| e.to_string())?;
        Ok(Run {
            ctl,
            plant: PlantState {
                plant,
                dist,
                scenario: scenario.clone(),
                method,
            },
            ts: scenario.ts,
            tick: 0,
            ticks: scenario.ticks(),
        })
    }

    /// The scenario of the run.
    pub fn scenario(&self) -> &Scenario {
        &self.plant.scenario
    }

    /// The surge method of the run.
    pub fn method(&self) -> ControllerKind {
        self.plant.method
    }

    /// True when every tick has run.
    pub fn done(&self) -> bool {
        self.tick >= self.ticks
    }

    /// The time of the next tick, s.
    pub fn time(&self) -> f64 {
        self.tick as f64 * self.ts
    }

    /// The measurement the controller gets at the next tick.
    pub fn measurement(&self) -> Measurement<T> {
        Measurement::of_state(T::of(self.time()), self.plant.plant.state.to_array().map(T::of))
    }

    /// The plant integrates the command of `out` over one Ts (with this tick's disturbance
    /// draw) and the run moves to the next tick.
    pub fn advance(&mut self, out: &StepOutput<T>) {
        let f = self.plant.dist.sample();
        self.plant
            .plant
            .advance(out.command.tau_x.as_f64(), out.command.tau_z.as_f64(), f, self.ts);
        self.tick += 1;
    }

    /// One whole tick: controller step (timed by `clock`) and plant.
    pub fn tick_with<C: Clock>(&mut self, clock: &mut C) -> StepOutput<T> {
        let m = self.measurement();
        let out = self.ctl.step(&m, clock);
        self.advance(&out);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use plant_sim::{Precision, SimOptions};

    /// The step-by-step loop is the loop of `plant simulate`: the same commands, bit for bit.
    #[test]
    fn run_matches_plant_simulate() {
        let mut sc = Scenario::builtin("paper-dist1").unwrap();
        sc.duration = 30.0;
        for method in [ControllerKind::Mbd, ControllerKind::Smpc] {
            let reference = plant_sim::simulate(
                &sc,
                SimOptions {
                    method,
                    precision: Precision::F64,
                    ..SimOptions::default()
                },
            )
            .unwrap();
            let mut run = Run::new(&sc, method).unwrap();
            assert_eq!(run.ticks, reference.rows.len());
            for row in &reference.rows {
                let m = run.measurement();
                assert_eq!((m.t, m.x, m.psi, m.u), (row.t, row.x, row.psi, row.u));
                let out = run.tick_with(&mut NoClock);
                assert_eq!(out.command.tau_x, row.tau_x);
                assert_eq!(out.command.tau_z, row.tau_z);
            }
            assert!(run.done());
            // A run stopped at a tick continues like the full one.
            let mut late = Run::at(&sc, method, 150).unwrap();
            let out = late.tick_with(&mut NoClock);
            assert_eq!(out.command.tau_z, reference.rows[150].tau_z);
        }
    }

    /// The f32 run is `plant simulate --precision f32`'s (the Cortex-M4F's), bit for bit.
    #[test]
    fn an_f32_run_matches_plant_simulate_in_f32() {
        let mut sc = Scenario::builtin("sharp-dist1").unwrap();
        sc.duration = 30.0;
        let reference = plant_sim::simulate(
            &sc,
            SimOptions {
                method: ControllerKind::Mbd,
                precision: Precision::F32,
                ..SimOptions::default()
            },
        )
        .unwrap();
        let mut run = Run::<f32>::new_in(&sc, ControllerKind::Mbd).unwrap();
        for row in &reference.rows {
            let out = run.tick_with(&mut NoClock);
            assert_eq!(out.command.tau_x as f64, row.tau_x);
            assert_eq!(out.command.tau_z as f64, row.tau_z);
        }
        assert!(run.done());
    }
}
