//! An adversarial search for the controller's worst tick (bin `wcet-search`): seeded random
//! restarts with local moves over the scenario space (turn angles, leg lengths, the speed
//! schedule, the initial state, the disturbance and its seed, and a fault schedule of up to
//! three sensor, actuator and environment faults), maximizing a tick cost that
//! the caller counts (the bin: callgrind's instructions of the candidate ticks; a test: the
//! QP's working-set changes). The same seed and number of evaluations give the same search.

use crate::closed_loop::Run;
use controller::real::Real;
use controller::{ControllerKind, NoClock, Telemetry};
use plant_sim::faults::FaultSpec;
use plant_sim::scenario::{Disturbance, Initial};
use plant_sim::Scenario;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Largest turn between two legs, deg (a U-turn is 180).
pub const MAX_TURN_DEG: f64 = 175.0;
/// Legs of a path.
pub const LEGS: std::ops::RangeInclusive<usize> = 2..=6;

/// A point of the search space: everything a scenario of the search varies.
#[derive(Clone, Debug, PartialEq)]
pub struct Genome {
    /// Heading of the first leg, rad.
    pub heading0: f64,
    /// Signed turn at each way-point after the first leg, deg.
    pub turns_deg: Vec<f64>,
    /// Leg lengths, m (one more than the turns).
    pub legs: Vec<f64>,
    /// First speed set-point, m/s.
    pub u0: f64,
    /// Speed steps: (time as a fraction of the duration, set-point m/s).
    pub steps: Vec<(f64, f64)>,
    /// Initial state: x, y (m), heading off the first leg (rad), u, v (m/s), r (rad/s).
    pub initial: [f64; 6],
    /// Disturbance: noise power, constant surge and sway force, seed; None for none.
    pub disturbance: Option<(f64, [f64; 2], u64)>,
    /// Faults (at most [`MAX_FAULTS`], one per target).
    pub faults: Vec<FaultGene>,
}

/// Most faults of a point.
pub const MAX_FAULTS: usize = 3;

/// The faults a point may carry: (kind, target) of docs/hard-loop-testing.md, with the
/// range of its parameter `a` (and `b` for a current's direction, deg). A fault that keeps
/// the controller from being asked (a link or node fault) is not among them: the search's
/// loop asks it every tick.
pub const FAULT_KINDS: [(&str, &str, f64, f64); 10] = [
    ("noise", "psi", 0.001, 0.05),
    ("bias", "psi", -0.2, 0.2),
    ("delay", "r", 1.0, 10.0),
    ("dropout", "psi", 0.0, 0.0),
    ("noise", "u", 0.001, 0.1),
    ("limit", "tau_z", 0.2, 1.0),
    ("rate", "tau_z", 0.02, 0.5),
    ("gain", "tau_x", 0.3, 1.5),
    ("current", "environment", 0.0, 0.3),
    ("force", "environment", -1.0, 1.0),
];

/// One fault of a point: which of [`FAULT_KINDS`], its parameters, its seed, and its window
/// as fractions of the scenario's duration.
#[derive(Clone, Debug, PartialEq)]
pub struct FaultGene {
    pub which: usize,
    pub a: f64,
    pub b: f64,
    pub seed: u64,
    pub from: f64,
    pub length: f64,
}

impl FaultGene {
    fn random(rng: &mut impl Rng) -> Self {
        let which = rng.random_range(0..FAULT_KINDS.len());
        let (_, _, lo, hi) = FAULT_KINDS[which];
        FaultGene {
            which,
            a: if hi > lo { rng.random_range(lo..=hi) } else { lo },
            b: rng.random_range(0.0..360.0),
            seed: rng.random_range(0..1_000_000),
            from: rng.random_range(0.05..0.9),
            length: rng.random_range(0.01..0.5),
        }
    }

    fn target(&self) -> &'static str {
        FAULT_KINDS[self.which].1
    }

    /// The scenario entry of this fault in a run of `duration` s: the window within the run,
    /// the parameters rounded so that the TOML reads back the same.
    fn spec(&self, duration: f64) -> FaultSpec {
        let (kind, target, _, _) = FAULT_KINDS[self.which];
        let from = (self.from * duration * 10.0).round() / 10.0;
        let to = ((self.from + self.length) * duration * 10.0).round() / 10.0;
        let mut f = FaultSpec {
            kind: kind.into(),
            target: target.into(),
            from: Some(from),
            to: Some(to.min(duration - 1.0).max(from + 0.1)),
            ..FaultSpec::default()
        };
        let a = round3(self.a);
        match kind {
            "noise" => {
                f.sigma = Some(a.max(0.001));
                f.seed = Some(self.seed);
            }
            "delay" => f.ticks = Some(a.round() as u32),
            "dropout" => {}
            "current" => {
                f.speed = Some(a);
                f.direction = Some(self.b.round());
                f.ramp = Some(0.0);
            }
            "force" => f.force = Some(vec![a, round3(a * 0.3), 0.0]),
            _ => f.value = Some(a),
        }
        f
    }

    /// A point's faults perturbed: one added (on a free target), one removed, or one's
    /// parameter or window moved.
    fn mutate_all(faults: &mut Vec<FaultGene>, rng: &mut impl Rng) {
        match rng.random_range(0..3) {
            0 if faults.len() < MAX_FAULTS => {
                let g = FaultGene::random(rng);
                if !faults.iter().any(|f| f.target() == g.target()) {
                    faults.push(g);
                }
            }
            1 if !faults.is_empty() => {
                let i = rng.random_range(0..faults.len());
                faults.remove(i);
            }
            _ if !faults.is_empty() => {
                let i = rng.random_range(0..faults.len());
                let g = &mut faults[i];
                let (_, _, lo, hi) = FAULT_KINDS[g.which];
                g.a = (g.a + rng.random_range(-0.25..0.25) * (hi - lo)).clamp(lo, hi);
                g.from = (g.from + rng.random_range(-0.1..0.1)).clamp(0.05, 0.9);
                g.length = (g.length * rng.random_range(0.6..1.6)).clamp(0.01, 0.5);
            }
            _ => {}
        }
    }
}

fn round3(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

impl Genome {
    /// A uniformly drawn point.
    pub fn random(rng: &mut impl Rng) -> Self {
        let legs = rng.random_range(LEGS);
        let steps = rng.random_range(0..=2usize);
        let mut fr = 0.0;
        Genome {
            heading0: rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            turns_deg: (1..legs)
                .map(|_| {
                    let t = rng.random_range(0.0..=MAX_TURN_DEG);
                    if rng.random_bool(0.5) {
                        t
                    } else {
                        -t
                    }
                })
                .collect(),
            legs: (0..legs).map(|_| rng.random_range(10.0..80.0)).collect(),
            u0: rng.random_range(0.3..1.1),
            steps: (0..steps)
                .map(|_| {
                    fr += rng.random_range(0.1..0.45);
                    (fr, rng.random_range(0.3..1.1))
                })
                .filter(|(f, _)| *f < 0.95)
                .collect(),
            initial: [
                rng.random_range(-5.0..5.0),
                rng.random_range(-5.0..5.0),
                rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
                rng.random_range(0.0..1.1),
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.3..0.3),
            ],
            disturbance: rng.random_bool(2.0 / 3.0).then(|| {
                (
                    rng.random_range(0.0..0.006),
                    [rng.random_range(-0.5..0.5), rng.random_range(-0.2..0.2)],
                    rng.random_range(0..1_000_000),
                )
            }),
            faults: {
                let mut v: Vec<FaultGene> = Vec::new();
                for _ in 0..rng.random_range(0..=MAX_FAULTS) {
                    let g = FaultGene::random(rng);
                    if !v.iter().any(|f| f.target() == g.target()) {
                        v.push(g);
                    }
                }
                v
            },
        }
    }

    /// A local move: one to three genes perturbed (a turn, a leg, a speed, the initial
    /// state, the disturbance or its seed, the faults), each kept in its range.
    pub fn mutate(&self, rng: &mut impl Rng) -> Self {
        let mut g = self.clone();
        for _ in 0..rng.random_range(1..=3) {
            match rng.random_range(0..9) {
                0 if !g.turns_deg.is_empty() => {
                    let i = rng.random_range(0..g.turns_deg.len());
                    let t = g.turns_deg[i] + rng.random_range(-25.0..25.0);
                    g.turns_deg[i] = t.clamp(-MAX_TURN_DEG, MAX_TURN_DEG);
                }
                1 => {
                    let i = rng.random_range(0..g.legs.len());
                    g.legs[i] = (g.legs[i] * rng.random_range(0.7..1.4)).clamp(10.0, 80.0);
                }
                2 => g.u0 = (g.u0 + rng.random_range(-0.2..0.2)).clamp(0.3, 1.1),
                3 => {
                    if let Some(s) = g.steps.first_mut() {
                        s.0 = (s.0 + rng.random_range(-0.1..0.1)).clamp(0.05, 0.9);
                        s.1 = (s.1 + rng.random_range(-0.2..0.2)).clamp(0.3, 1.1);
                    } else {
                        g.steps
                            .push((rng.random_range(0.1..0.9), rng.random_range(0.3..1.1)));
                    }
                }
                4 => {
                    let i = rng.random_range(0..6);
                    let (lo, hi, w) = [
                        (-5.0, 5.0, 2.0),
                        (-5.0, 5.0, 2.0),
                        (-std::f64::consts::PI, std::f64::consts::PI, 0.6),
                        (0.0, 1.1, 0.3),
                        (-0.2, 0.2, 0.08),
                        (-0.3, 0.3, 0.1),
                    ][i];
                    g.initial[i] = (g.initial[i] + rng.random_range(-w..w)).clamp(lo, hi);
                }
                5 => {
                    g.disturbance = match g.disturbance {
                        Some((p, c, s)) => Some((
                            (p + rng.random_range(-0.002..0.002)).clamp(0.0, 0.006),
                            [
                                (c[0] + rng.random_range(-0.15..0.15)).clamp(-0.5, 0.5),
                                (c[1] + rng.random_range(-0.06..0.06)).clamp(-0.2, 0.2),
                            ],
                            s,
                        )),
                        None => Some((0.002, [0.0, 0.0], rng.random_range(0..1_000_000))),
                    }
                }
                6 => {
                    if let Some(d) = g.disturbance.as_mut() {
                        d.2 = rng.random_range(0..1_000_000);
                    }
                }
                7 => FaultGene::mutate_all(&mut g.faults, rng),
                _ => g.heading0 = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            }
        }
        g
    }

    /// The scenario of this point: the `paper` scenario (tunings, vessel, Ts) with the path,
    /// speeds, initial state and disturbance replaced; `qp_budget` as given. Its TOML
    /// (`Scenario::to_toml`) reproduces the run: `plant simulate --scenario FILE.toml`.
    pub fn scenario(&self, name: &str, qp_budget: u16) -> Scenario {
        let base = Scenario::builtin("paper").expect("the paper scenario is built in");
        let mut heading = self.heading0;
        let mut p = [0.0f64, 0.0];
        let mut waypoints = vec![p];
        let mut length = 0.0;
        for (i, l) in self.legs.iter().enumerate() {
            if i > 0 {
                heading += self.turns_deg[i - 1].to_radians();
            }
            length += l;
            p = [p[0] + l * heading.cos(), p[1] + l * heading.sin()];
            waypoints.push([round3(p[0]), round3(p[1])]);
        }
        let u0 = round3(self.u0);
        let duration = (length / u0 + 60.0).clamp(100.0, 500.0).round();
        let mut speed = vec![[0.0, u0]];
        for (f, u) in &self.steps {
            let t = (f * duration).round();
            if t > speed.last().unwrap()[0] && t < duration {
                speed.push([t, round3(*u)]);
            }
        }
        let [x, y, dpsi, u, v, r] = self.initial;
        let initial = Initial {
            x: round3(x),
            y: round3(y),
            psi: round3(controller::real::wrap_angle(self.heading0 + dpsi)),
            u: round3(u),
            v: round3(v),
            r: round3(r),
        };
        let disturbance = self.disturbance.map(|(p, c, seed)| Disturbance {
            noise_power: round3(p * 1000.0) / 1000.0,
            noise_channels: [1.0, 1.0, 0.0],
            constant: [round3(c[0]), round3(c[1]), 0.0],
            seed,
        });
        let max_turn = self.turns_deg.iter().fold(0.0f64, |m, t| m.max(t.abs()));
        Scenario {
            name: name.to_string(),
            description: format!(
                "wcet-search: {} legs, {length:.0} m, turns up to {max_turn:.0} deg",
                self.legs.len()
            ),
            duration,
            qp_budget,
            waypoints,
            speed,
            initial,
            disturbance,
            fault: self.faults.iter().map(|f| f.spec(duration)).collect(),
            ..base
        }
    }
}

/// What a tick cost, as counted, and what it did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TickCost {
    pub tick: usize,
    /// The count being maximized (instructions for the bin).
    pub cost: u64,
    /// Working-set changes of the tick's QPs (heading + surge; the coupled MPC's one QP).
    pub changes: u16,
    pub reconfigured: bool,
    pub prepared_ahead: bool,
}

/// The changes of a tick's QPs (the coupled MPC reports its one QP in both fields).
pub fn changes<T>(method: ControllerKind, t: &Telemetry<T>) -> u16 {
    match method {
        ControllerKind::Coupled => t.heading_qp.iterations,
        _ => t.heading_qp.iterations + t.surge_qp.iterations,
    }
}

/// Every tick of a native run (the controller in `T`, the loop of `plant simulate`), with a
/// deterministic estimate of its cost used only to choose which ticks to count: a change
/// is the variable part of a tick, a re-linearization and a preparing tick add a fixed part.
pub fn profile<T: Real>(scenario: &Scenario, method: ControllerKind) -> Result<Vec<TickCost>, String> {
    let mut run = Run::<T>::new_in(scenario, method)?;
    let mut out = Vec::with_capacity(run.ticks);
    while !run.done() {
        let tick = run.tick;
        let t = run.tick_with(&mut NoClock).telemetry;
        let n = changes(method, &t);
        out.push(TickCost {
            tick,
            cost: 6 * n as u64 + 4 * t.reconfigured as u64 + 10 * t.prepared_ahead as u64,
            changes: n,
            reconfigured: t.reconfigured,
            prepared_ahead: t.prepared_ahead,
        });
    }
    Ok(out)
}

/// The `k` ticks of a profile with the largest estimate (ties: the earlier), and the first
/// tick of its second half without a change, a re-linearization or a preparation (the
/// base of a tick, for the bound), in tick order.
pub fn candidates(profile: &[TickCost], k: usize) -> Vec<TickCost> {
    let mut v = profile.to_vec();
    v.sort_by(|a, b| b.cost.cmp(&a.cost).then(a.tick.cmp(&b.tick)));
    v.truncate(k);
    let half = profile.len() / 2;
    if let Some(q) = profile[half..].iter().find(|t| t.cost == 0) {
        if !v.iter().any(|t| t.tick == q.tick) {
            v.push(*q);
        }
    }
    v.sort_by_key(|c| c.tick);
    v
}

/// The best point found and how the search went.
#[derive(Clone, Debug)]
pub struct Found {
    pub genome: Genome,
    pub scenario: Scenario,
    /// Its worst tick.
    pub worst: TickCost,
    /// Evaluations made (the runs that failed to configure count too).
    pub evaluations: usize,
    /// The best so far after each evaluation.
    pub trace: Vec<u64>,
}

/// The search's settings.
#[derive(Clone, Copy, Debug)]
pub struct Settings {
    pub seed: u64,
    /// Stop after this many evaluations.
    pub evaluations: usize,
    /// Local moves from a start before the next random restart.
    pub moves_per_restart: usize,
    /// The scenarios' `qp_budget`.
    pub qp_budget: u16,
}

/// Random restarts with local moves (a move is kept when its worst tick is at least the
/// current one's), maximizing `eval(scenario)`, the worst tick of a scenario as the caller
/// counts it (None: the scenario could not be run, it counts as nothing). `stop` is asked
/// before every evaluation (a time limit); without it the search is a function of its
/// settings.
pub fn search(
    name: &str,
    s: Settings,
    mut eval: impl FnMut(&Scenario) -> Option<TickCost>,
    mut stop: impl FnMut() -> bool,
) -> Option<Found> {
    let mut rng = ChaCha8Rng::seed_from_u64(s.seed);
    let mut best: Option<(Genome, Scenario, TickCost)> = None;
    let mut current: Option<(Genome, u64)> = None;
    let mut since_restart = 0;
    let mut trace = Vec::new();
    let mut n = 0;
    while n < s.evaluations && !stop() {
        let g = match &current {
            Some((g, _)) if since_restart < s.moves_per_restart => {
                since_restart += 1;
                g.mutate(&mut rng)
            }
            _ => {
                since_restart = 0;
                current = None;
                Genome::random(&mut rng)
            }
        };
        let sc = g.scenario(name, s.qp_budget);
        n += 1;
        let c = if sc.validate().is_ok() { eval(&sc) } else { None };
        if let Some(c) = c {
            if current.as_ref().is_none_or(|(_, v)| c.cost >= *v) {
                current = Some((g.clone(), c.cost));
            }
            if best.as_ref().is_none_or(|(_, _, b)| c.cost > b.cost) {
                best = Some((g, sc, c));
            }
        }
        trace.push(best.as_ref().map_or(0, |b| b.2.cost));
    }
    best.map(|(genome, scenario, worst)| Found {
        genome,
        scenario,
        worst,
        evaluations: n,
        trace,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The test's count: the native run's most changes in a tick (no valgrind).
    fn most_changes(sc: &Scenario) -> Option<TickCost> {
        let p = profile::<f64>(sc, ControllerKind::Mbd).ok()?;
        p.into_iter()
            .map(|mut t| {
                t.cost = t.changes as u64;
                t
            })
            .max_by(|a, b| a.cost.cmp(&b.cost).then(b.tick.cmp(&a.tick)))
    }

    #[test]
    fn every_point_of_the_space_is_a_valid_scenario_whose_toml_reads_back_the_same() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut g = Genome::random(&mut rng);
        let mut faulted = 0;
        for i in 0..60 {
            g = if i % 3 == 0 {
                Genome::random(&mut rng)
            } else {
                g.mutate(&mut rng)
            };
            let s = g.scenario("t", 400);
            s.validate().unwrap();
            // Its faults are a schedule the plant takes (windows within the run, one fault
            // per target, parameters in range).
            s.fault_schedule().unwrap();
            faulted += usize::from(!s.fault.is_empty());
            let dir = std::env::temp_dir().join(format!("benches-search-{}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let f = dir.join("t.toml");
            std::fs::write(&f, s.to_toml()).unwrap();
            assert_eq!(Scenario::load(f.to_str().unwrap()).unwrap(), s);
        }
        assert!(faulted >= 20, "{faulted} of 60 points with faults");
    }

    #[test]
    fn the_same_seed_finds_the_same_worst_case_and_the_best_never_falls() {
        let s = Settings {
            seed: 5,
            evaluations: 6,
            moves_per_restart: 2,
            qp_budget: 400,
        };
        let a = search("t", s, most_changes, || false).unwrap();
        let b = search("t", s, most_changes, || false).unwrap();
        assert_eq!(a.genome, b.genome);
        assert_eq!(a.worst, b.worst);
        assert_eq!(a.evaluations, 6);
        assert!(a.trace.windows(2).all(|w| w[0] <= w[1]), "{:?}", a.trace);
        // The scenario written reproduces the worst tick.
        assert_eq!(most_changes(&a.scenario), Some(a.worst));
    }
}
