//! The closed loop of `plant simulate` (plant/sim/src/inprocess.rs), one tick at a time, so that a
//! benchmark can time each stage, stop at any tick and clone the controller there.

use controller::real::Real;
use controller::{Clock, ControllerKind, Measurement, NoClock, PaperController, StepOutput, VesselState};
use plant_sim::faults::Schedule;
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
/// `plant simulate --precision f32`): the same controller, plant, disturbance draws, fault
/// schedule (its sensor, actuator and environment faults) and order of operations as
/// `plant_sim::simulate`, so tick k here is tick k there. (The plant side is not `Clone`: a
/// run at tick k is had by replaying it, [`Run::at`].)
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
    faults: Schedule,
    /// What the controller measures at the next tick (the true state through the sensor
    /// faults), drawn once per tick when the tick before ends.
    measured: VesselState<f64>,
}

impl PlantState {
    /// Tick k's measurement, as `plant_sim::stepping::run_loop` makes it.
    fn measure(&mut self, k: usize) {
        self.measured = self.faults.measurement(k, &self.plant.state).0;
    }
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
        let faults = scenario.fault_schedule().map_err(|e| e.to_string())?;
        if faults.has_link_faults() {
            return Err(format!(
                "scenario {}: a link or node fault (the controller not asked on a tick) is not in this loop; plant simulate runs it",
                scenario.name
            ));
        }
        let measured = plant.state;
        let mut plant = PlantState {
            plant,
            dist,
            scenario: scenario.clone(),
            method,
            faults,
            measured,
        };
        plant.measure(0);
        Ok(Run {
            ctl,
            plant,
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

    /// The measurement the controller gets at the next tick (the same however often asked).
    pub fn measurement(&self) -> Measurement<T> {
        Measurement::of_state(T::of(self.time()), self.plant.measured.to_array().map(T::of))
    }

    /// The plant integrates the command of `out` over one Ts (with this tick's disturbance
    /// draw, through the actuator and environment faults) and the run moves to the next tick.
    pub fn advance(&mut self, out: &StepOutput<T>) {
        let k = self.tick;
        let c = (out.command.tau_x.as_f64(), out.command.tau_z.as_f64());
        let p = &mut self.plant;
        let f = p.dist.sample();
        let (_, applied) = p.faults.command(k, Some(c), c);
        // The factors were checked with the schedule (plant_sim::faults::check).
        p.faults
            .advance_plant(&mut p.plant, k, applied, f, self.ts)
            .expect("a checked plant change");
        self.tick += 1;
        if self.tick < self.ticks {
            self.plant.measure(self.tick);
        }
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

    /// With a fault schedule (sensor noise and a delay, an actuator rate limit and a
    /// reversal, a current and a heavier plant) the loop is still `plant simulate`'s, bit
    /// for bit; a link fault is refused (the controller would not be asked on a tick).
    #[test]
    fn a_faulted_run_matches_plant_simulate() {
        let mut sc = Scenario::builtin("paper-dist1").unwrap();
        sc.duration = 60.0;
        let f = |kind: &str, target: &str| plant_sim::faults::FaultSpec {
            kind: kind.into(),
            target: target.into(),
            ..Default::default()
        };
        sc.fault = vec![
            plant_sim::faults::FaultSpec {
                sigma: Some(0.02),
                seed: Some(4),
                from: Some(5.0),
                to: Some(30.0),
                ..f("noise", "psi")
            },
            plant_sim::faults::FaultSpec {
                ticks: Some(3),
                from: Some(10.0),
                ..f("delay", "r")
            },
            plant_sim::faults::FaultSpec {
                value: Some(0.05),
                from: Some(20.0),
                to: Some(40.0),
                ..f("rate", "tau_z")
            },
            plant_sim::faults::FaultSpec {
                from: Some(41.0),
                to: Some(42.0),
                ..f("reversed", "tau_x")
            },
            plant_sim::faults::FaultSpec {
                speed: Some(0.2),
                direction: Some(90.0),
                ramp: Some(5.0),
                from: Some(15.0),
                ..f("current", "environment")
            },
            plant_sim::faults::FaultSpec {
                mass: Some(1.3),
                from: Some(25.0),
                ..f("plant_change", "environment")
            },
        ];
        let reference = plant_sim::simulate(
            &sc,
            SimOptions {
                method: ControllerKind::Mbd,
                precision: Precision::F64,
                ..SimOptions::default()
            },
        )
        .unwrap();
        let mut run = Run::new(&sc, ControllerKind::Mbd).unwrap();
        for (k, row) in reference.rows.iter().enumerate() {
            let m = run.measurement();
            assert_eq!(
                (m.x, m.y, m.u),
                (row.x, row.y, row.u),
                "tick {k}: the true x, y, u"
            );
            let out = run.tick_with(&mut NoClock);
            assert_eq!(
                (out.command.tau_x, out.command.tau_z),
                (row.tau_x, row.tau_z),
                "tick {k}"
            );
        }
        assert!(run.done());
        let mut link = sc.clone();
        link.fault = vec![plant_sim::faults::FaultSpec {
            every: Some(3),
            from: Some(1.0),
            ..f("drop", "state")
        }];
        assert!(Run::new(&link, ControllerKind::Mbd)
            .err()
            .unwrap()
            .contains("link or node fault"));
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
