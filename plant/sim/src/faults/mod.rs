//! Fault schedules: the scenario's `[[fault]]` entries applied by the plant at tick
//! boundaries, never by the controller under test. The stepping loop ([`crate::stepping`])
//! asks the schedule, each tick, what the controller measures (sensor faults), whether the
//! state reaches it and its answer comes back (link and node faults), what force the
//! actuators then put on the hull (actuator faults) and in what water (the environment's
//! current, force and plant change). All of it sits above the [`ControlPort`], so a fault has
//! the same effect in-process, over shared memory and on the byte link, and a faulted run is
//! as deterministic as any other: the random faults draw from their own seeded generators.
//!
//! [`ControlPort`]: crate::stepping::ControlPort

pub mod spec;

pub use spec::{check, ActuatorFault, Effect, Fault, FaultSpec, LinkFault, Pick, SensorFault};

use controller::VesselState;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;
use std::collections::VecDeque;

/// A fault as it was applied in a run (`faults_applied` in summary.json): the ticks it was
/// active on (none if the run ended before it).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Applied {
    pub index: usize,
    pub kind: String,
    pub target: String,
    pub first_tick: usize,
    pub last_tick: usize,
    pub first_t: f64,
    pub last_t: f64,
    /// A link fault's messages: those it dropped, corrupted (each refused by the plant's
    /// check and the last good command held) or sent twice; absent for the other faults.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub messages: Option<usize>,
}

/// The environment over one tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Environment {
    /// A body-frame force [X, Y, N] on top of the scenario's disturbance.
    pub force: [f64; 3],
    /// The current's velocity over ground, NED [north, east] m/s, if one flows.
    pub current: Option<[f64; 2]>,
    /// Factors on the plant's (mass and inertia, damping), if the plant is changed.
    pub plant: Option<(f64, f64)>,
}

/// What the link and the node do with one tick's exchange.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Delivery {
    /// The state reaches the controller (false: a dropped state or a stalled node; the
    /// controller is not asked, and the plant holds the last command it received).
    pub state: bool,
    /// The controller is killed before this tick and a fresh one takes over.
    pub restart: bool,
    /// The state is sent a second time once the tick's command came (a duplicate).
    pub repeat: bool,
}

/// The running state of a fault schedule.
pub struct Schedule {
    faults: Vec<Fault>,
    rngs: Vec<ChaCha8Rng>,
    normals: Vec<Option<Normal<f64>>>,
    /// A dropout's held value, per fault.
    held: Vec<f64>,
    ts: f64,
    /// The true states of the last [`spec::MAX_DELAY_TICKS`] + 1 ticks, newest last.
    truth: VecDeque<[f64; 6]>,
    /// What the controller was given last tick.
    last_measured: Option<[f64; 6]>,
    /// The commands received over the last ticks, newest last (an actuator delay's source).
    received: VecDeque<(f64, f64)>,
    /// The last command received (the zero-order hold of a dropped one).
    last_received: (f64, f64),
    /// Commands in flight on a delaying link.
    in_flight: VecDeque<(f64, f64)>,
    /// The force last applied per actuator (an actuator rate fault's reference).
    last_applied: (f64, f64),
    /// The limits |tau_x|, |tau_z| of a command the plant accepts (its check of every
    /// command received).
    limits: (f64, f64),
    seen: Vec<Option<(usize, usize)>>,
    /// Per fault, the messages a link fault took (dropped, corrupted or repeated).
    taken: Vec<usize>,
}

/// The seed of fault `index` with seed `seed`: the index mixed in so that entries with the
/// same seed draw apart (SplitMix64's increment).
fn mixed_seed(seed: u64, index: usize) -> u64 {
    seed ^ (index as u64).wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

impl Schedule {
    /// The schedule of checked faults (see [`check`]) for a run of sample time `ts` whose
    /// commands must keep |tau_x| <= `limits.0` and |tau_z| <= `limits.1`.
    pub fn new(faults: Vec<Fault>, ts: f64, limits: (f64, f64)) -> Self {
        let n = faults.len();
        let rngs = faults
            .iter()
            .map(|f| ChaCha8Rng::seed_from_u64(mixed_seed(f.seed, f.index)))
            .collect();
        let normals = faults
            .iter()
            .map(|f| match f.effect {
                Effect::Sensor(_, SensorFault::Noise(s)) => Normal::new(0.0, s).ok(),
                _ => None,
            })
            .collect();
        Schedule {
            faults,
            rngs,
            normals,
            held: vec![0.0; n],
            ts,
            truth: VecDeque::with_capacity(spec::MAX_DELAY_TICKS as usize + 1),
            last_measured: None,
            received: VecDeque::with_capacity(spec::MAX_DELAY_TICKS as usize + 1),
            last_received: (0.0, 0.0),
            in_flight: VecDeque::new(),
            last_applied: (0.0, 0.0),
            limits,
            seen: vec![None; n],
            taken: vec![0; n],
        }
    }

    /// No faults at all (a run without a schedule is the run it was before schedules).
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    /// Whether any fault of the schedule acts on the link or the node (which the byte
    /// identity of a run over every link does not cover: a link fault is the link's).
    pub fn has_link_faults(&self) -> bool {
        self.faults.iter().any(|f| {
            matches!(
                f.effect,
                Effect::LinkState(_) | Effect::LinkCommand(_) | Effect::NodeStall | Effect::NodeKill
            )
        })
    }

    /// Whether a node fault (stall, kill) is scheduled.
    pub fn has_node_faults(&self) -> bool {
        self.faults
            .iter()
            .any(|f| matches!(f.effect, Effect::NodeStall | Effect::NodeKill))
    }

    fn active(&self, k: usize) -> impl Iterator<Item = (usize, &Fault)> {
        self.faults.iter().enumerate().filter(move |(_, f)| f.active(k))
    }

    /// The faults active on tick k as a set (bit i: `fault[i]`; trajectory.csv's `faults`
    /// column), each counted as applied.
    pub fn mark(&mut self, k: usize) -> u64 {
        let mut out = 0;
        for i in 0..self.faults.len() {
            if self.faults[i].active(k) {
                let seen = &mut self.seen[i];
                *seen = Some(seen.map_or((k, k), |(a, _)| (a, k)));
                out |= 1u64 << self.faults[i].index;
            }
        }
        out
    }

    /// The last command the plant received (held on a tick without an answer).
    pub fn last_received(&self) -> (f64, f64) {
        self.last_received
    }

    /// Whether a sensor fault acts on tick k (a measurement the controller refuses then is
    /// the fault's doing, not a run gone wrong).
    pub fn sensor_faulted(&self, k: usize) -> bool {
        self.active(k)
            .any(|(_, f)| matches!(f.effect, Effect::Sensor(..)))
    }

    /// The environment over tick k.
    pub fn environment(&self, k: usize) -> Environment {
        let mut env = Environment::default();
        for (_, f) in self.active(k) {
            match f.effect {
                Effect::Force(v) => env.force = v,
                Effect::Current {
                    speed,
                    direction,
                    ramp,
                } => {
                    let since = (k - f.first) as f64 * self.ts;
                    let s = if ramp > 0.0 {
                        speed * (since / ramp).min(1.0)
                    } else {
                        speed
                    };
                    env.current = Some([s * direction.cos(), s * direction.sin()]);
                }
                Effect::PlantChange { mass, damping } => env.plant = Some((mass, damping)),
                _ => {}
            }
        }
        env
    }

    /// The state the controller measures on tick k, from the true state `s`.
    pub fn measure(&mut self, k: usize, s: &VesselState<f64>) -> VesselState<f64> {
        let truth = s.to_array();
        if self.truth.len() > spec::MAX_DELAY_TICKS as usize {
            self.truth.pop_front();
        }
        self.truth.push_back(truth);
        let mut m = truth;
        for i in 0..self.faults.len() {
            let f = &self.faults[i];
            let Effect::Sensor(ch, kind) = f.effect else {
                continue;
            };
            if !f.active(k) {
                continue;
            }
            m[ch] = match kind {
                SensorFault::Dropout => {
                    if k == f.first {
                        self.held[i] = self.last_measured.map_or(truth[ch], |l| l[ch]);
                    }
                    self.held[i]
                }
                SensorFault::Stuck(v) | SensorFault::Garbage(v) => v,
                SensorFault::Bias(b) | SensorFault::Spike(b) => truth[ch] + b,
                SensorFault::Noise(_) => {
                    let n = self.normals[i].map_or(0.0, |d| d.sample(&mut self.rngs[i]));
                    truth[ch] + n
                }
                SensorFault::Delay(d) => {
                    let back = d.min(self.truth.len() - 1);
                    self.truth[self.truth.len() - 1 - back][ch]
                }
            };
        }
        self.last_measured = Some(m);
        VesselState::from_array(m)
    }

    /// Whether tick k's state reaches the controller, and whether a fresh controller takes
    /// over first.
    pub fn delivery(&mut self, k: usize) -> Delivery {
        let mut d = Delivery {
            state: true,
            restart: false,
            repeat: false,
        };
        for i in 0..self.faults.len() {
            let f = &self.faults[i];
            if !f.active(k) {
                continue;
            }
            match f.effect {
                Effect::LinkState(l @ LinkFault::Drop(_)) => {
                    let lost = self.picks(i, k, l);
                    d.state &= !lost;
                }
                Effect::LinkState(l @ LinkFault::Duplicate(_)) => d.repeat = self.picks(i, k, l),
                Effect::NodeStall => d.state = false,
                Effect::NodeKill => d.restart = true,
                _ => {}
            }
        }
        d
    }

    /// Whether a drop or corrupt fault `i` takes the message of tick k (counted).
    fn picks(&mut self, i: usize, k: usize, l: LinkFault) -> bool {
        let taken = match l {
            LinkFault::Drop(p) | LinkFault::Corrupt(p) | LinkFault::Duplicate(p) => match p {
                Pick::Every(n) => (k - self.faults[i].first).is_multiple_of(n as usize),
                Pick::Random(p) => self.rngs[i].random::<f64>() < p,
            },
            LinkFault::Delay(_) => false,
        };
        self.taken[i] += usize::from(taken);
        taken
    }

    /// The plant's check of a received command: finite and within the limits (a corrupted
    /// message on a link without a checksum is caught here). The limits get a relative 1e-6
    /// of slack: an f32 controller's command at a limit is the limit rounded to f32, up to
    /// 6e-8 above it.
    fn acceptable(&self, c: (f64, f64)) -> bool {
        let within = |v: f64, limit: f64| v.is_finite() && v.abs() <= limit * (1.0 + 1e-6);
        within(c.0, self.limits.0) && within(c.1, self.limits.1)
    }

    /// The command the plant receives on tick k: the controller's `sent` (`None`: it was
    /// not asked) through the link's faults; a dropped or missing command is the last one
    /// received, held.
    pub fn receive(&mut self, k: usize, sent: Option<(f64, f64)>) -> (f64, f64) {
        let mut got = sent;
        let mut delaying = None;
        for i in 0..self.faults.len() {
            let f = &self.faults[i];
            let Effect::LinkCommand(l) = f.effect else {
                continue;
            };
            if !f.active(k) {
                continue;
            }
            match l {
                LinkFault::Delay(d) => delaying = Some(d),
                LinkFault::Drop(_) => {
                    if got.is_some() && self.picks(i, k, l) {
                        got = None;
                    }
                }
                LinkFault::Corrupt(_) => {
                    if got.is_some() && self.picks(i, k, l) {
                        got = Some((f64::NAN, f64::NAN));
                    }
                }
                // A target of states only (spec::check).
                LinkFault::Duplicate(_) => {}
            }
        }
        // What arrived and fails the check is refused like a lost message.
        got = got.filter(|&c| self.acceptable(c));
        match delaying {
            Some(d) => {
                if let Some(c) = got {
                    self.in_flight.push_back(c);
                }
                got = if self.in_flight.len() > d {
                    self.in_flight.pop_front()
                } else {
                    None
                };
            }
            // The window is over: what was still in flight is lost with it.
            None => self.in_flight.clear(),
        }
        let c = got.unwrap_or(self.last_received);
        self.last_received = c;
        if self.received.len() > spec::MAX_DELAY_TICKS as usize {
            self.received.pop_front();
        }
        self.received.push_back(c);
        c
    }

    /// The force the actuators put on the hull on tick k for the received command `c`.
    pub fn actuate(&mut self, k: usize, c: (f64, f64)) -> (f64, f64) {
        let mut out = [c.0, c.1];
        let last = [self.last_applied.0, self.last_applied.1];
        for (_, f) in self.active(k) {
            let Effect::Actuator(ch, kind) = f.effect else {
                continue;
            };
            out[ch] = match kind {
                ActuatorFault::Stuck(v) => v,
                ActuatorFault::Limit(v) => out[ch].clamp(-v, v),
                ActuatorFault::Rate(v) => last[ch] + (out[ch] - last[ch]).clamp(-v, v),
                ActuatorFault::Gain(g) => g * out[ch],
                ActuatorFault::Delay(d) => {
                    // The command received d ticks before (the actuators at rest before the
                    // run's first command).
                    let n = self.received.len();
                    if n > d {
                        let old = self.received[n - 1 - d];
                        [old.0, old.1][ch]
                    } else {
                        0.0
                    }
                }
                ActuatorFault::Reversed => -out[ch],
            };
        }
        self.last_applied = (out[0], out[1]);
        self.last_applied
    }

    /// The faults as they were applied, in the order of the scenario's entries (a fault the
    /// run did not reach is left out).
    pub fn applied(&self) -> Vec<Applied> {
        self.faults
            .iter()
            .zip(self.seen.iter().zip(&self.taken))
            .filter_map(|(f, (s, &n))| {
                s.map(|(a, b)| Applied {
                    index: f.index,
                    kind: f.kind.clone(),
                    target: f.target.clone(),
                    first_tick: a,
                    last_tick: b,
                    first_t: a as f64 * self.ts,
                    last_t: b as f64 * self.ts,
                    messages: matches!(
                        f.effect,
                        Effect::LinkState(LinkFault::Drop(_) | LinkFault::Duplicate(_))
                            | Effect::LinkCommand(LinkFault::Drop(_) | LinkFault::Corrupt(_))
                    )
                    .then_some(n),
                })
            })
            .collect()
    }

    /// Tick k's measurement of the true state `s` (the sensor faults; `s` itself without a
    /// schedule) and the tick's mark of active faults. One call per tick: it draws.
    pub fn measurement(&mut self, k: usize, s: &VesselState<f64>) -> (VesselState<f64>, u64) {
        if self.is_empty() {
            return (*s, 0);
        }
        let marks = self.mark(k);
        (self.measure(k, s), marks)
    }

    /// The command the plant receives on tick k (`sent`: the controller's, if it was asked)
    /// and the force the actuators then apply: [`Self::receive`], [`Self::actuate`].
    pub fn command(
        &mut self,
        k: usize,
        sent: Option<(f64, f64)>,
        fallback: (f64, f64),
    ) -> ((f64, f64), (f64, f64)) {
        if self.is_empty() {
            let c = sent.unwrap_or(fallback);
            return (c, c);
        }
        let received = self.receive(k, sent);
        (received, self.actuate(k, received))
    }

    /// The plant moves over tick k under the forces `applied` and the scenario's disturbance
    /// `f`, in the tick's environment (a fault's force, current and plant change).
    pub fn advance_plant(
        &self,
        plant: &mut crate::vessel::Plant,
        k: usize,
        applied: (f64, f64),
        mut f: Vector3<f64>,
        ts: f64,
    ) -> Result<(), crate::PlantError> {
        let env = self.environment(k);
        if !self.is_empty() {
            f += force_vector(&env);
            plant.set_change(env.plant)?;
        }
        plant.advance_in(applied.0, applied.1, f, env.current, ts);
        Ok(())
    }

    /// The faults as checked.
    pub fn faults(&self) -> &[Fault] {
        &self.faults
    }
}

/// The force of an [`Environment`] as the plant takes it.
pub fn force_vector(env: &Environment) -> Vector3<f64> {
    Vector3::new(env.force[0], env.force[1], env.force[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn schedule(toml: &str, ticks: usize) -> Schedule {
        #[derive(serde::Deserialize)]
        struct F {
            fault: Vec<FaultSpec>,
        }
        let f: F = toml::from_str(toml).unwrap();
        Schedule::new(check(&f.fault, 0.1, ticks).unwrap(), 0.1, (5.0, 1.0))
    }

    fn state(v: f64) -> VesselState<f64> {
        VesselState::from_array([v; 6])
    }

    #[test]
    fn each_sensor_fault_changes_only_its_channel_and_only_in_its_window() {
        let cases: [(&str, [f64; 4]); 6] = [
            // (entry, the psi measured on ticks 1..=4 of true values 1, 2, 3, 4)
            ("kind = \"dropout\"", [1.0, 1.0, 1.0, 4.0]),
            ("kind = \"stuck\"\nvalue = 9.0", [1.0, 9.0, 9.0, 4.0]),
            ("kind = \"bias\"\nvalue = 0.5", [1.0, 2.5, 3.5, 4.0]),
            ("kind = \"delay\"\nticks = 2", [1.0, 0.0, 1.0, 4.0]),
            ("kind = \"garbage\"", [1.0, f64::NAN, f64::NAN, 4.0]),
            (
                "kind = \"garbage\"\nvalue = -inf",
                [1.0, f64::NEG_INFINITY, f64::NEG_INFINITY, 4.0],
            ),
        ];
        for (entry, want) in cases {
            let mut s = schedule(
                &format!("[[fault]]\n{entry}\ntarget = \"psi\"\nfrom = 0.2\nto = 0.4\n"),
                10,
            );
            let mut got = [0.0; 4];
            s.measure(0, &state(0.0));
            for k in 1..=4 {
                let m = s.measure(k, &state(k as f64)).to_array();
                got[k - 1] = m[2];
                for (ch, v) in m.iter().enumerate() {
                    if ch != 2 {
                        assert_eq!(*v, k as f64, "{entry}: channel {ch} moved");
                    }
                }
            }
            for (g, w) in got.iter().zip(want) {
                assert!(
                    g == &w || (g.is_nan() && w.is_nan()),
                    "{entry}: {got:?} != {want:?}"
                );
            }
        }
    }

    #[test]
    fn a_spike_is_one_tick_and_noise_is_seeded() {
        let mut s = schedule(
            "[[fault]]\nkind = \"spike\"\ntarget = \"x\"\nvalue = 5.0\nat = 0.3\n",
            10,
        );
        let xs: Vec<f64> = (0..5).map(|k| s.measure(k, &state(1.0)).x).collect();
        assert_eq!(xs, [1.0, 1.0, 1.0, 6.0, 1.0]);
        let noise = |seed: u64| {
            let mut s = schedule(
                &format!(
                    "[[fault]]\nkind = \"noise\"\ntarget = \"u\"\nsigma = 0.1\nseed = {seed}\nfrom = 0.0\n"
                ),
                10,
            );
            (0..10).map(|k| s.measure(k, &state(1.0)).u).collect::<Vec<_>>()
        };
        assert_eq!(noise(1), noise(1));
        assert_ne!(noise(1), noise(2));
        assert!(noise(1).iter().all(|u| (u - 1.0).abs() < 0.6 && *u != 1.0));
    }

    #[test]
    fn each_actuator_fault_acts_on_its_own_command() {
        let cases: [(&str, [f64; 3]); 6] = [
            // (entry, the tau_z applied on ticks 1..=3 of commands 0.4, -0.8, 0.9)
            ("kind = \"stuck\"\nvalue = 0.3", [0.3, 0.3, 0.3]),
            ("kind = \"limit\"\nvalue = 0.5", [0.4, -0.5, 0.5]),
            ("kind = \"rate\"\nvalue = 0.25", [0.25, 0.0, 0.25]),
            ("kind = \"gain\"\nvalue = 0.5", [0.2, -0.4, 0.45]),
            ("kind = \"delay\"\nticks = 1", [0.0, 0.4, -0.8]),
            ("kind = \"reversed\"", [-0.4, 0.8, -0.9]),
        ];
        for (entry, want) in cases {
            let mut s = schedule(
                &format!("[[fault]]\n{entry}\ntarget = \"tau_z\"\nfrom = 0.1\n"),
                10,
            );
            let first = s.receive(0, Some((1.0, 0.0)));
            assert_eq!(s.actuate(0, first), (1.0, 0.0));
            for (k, c) in [0.4, -0.8, 0.9].into_iter().enumerate() {
                let got = s.receive(k + 1, Some((1.0, c)));
                let (x, z) = s.actuate(k + 1, got);
                assert_eq!(x, 1.0, "{entry}: tau_x moved");
                assert!(
                    (z - want[k]).abs() < 1e-12,
                    "{entry}: tick {} applied {z}, want {}",
                    k + 1,
                    want[k]
                );
            }
        }
    }

    #[test]
    fn a_dropped_or_delayed_command_holds_the_last_one_received() {
        let mut s = schedule(
            "[[fault]]\nkind = \"drop\"\ntarget = \"command\"\nevery = 2\nfrom = 0.1\nto = 0.5\n",
            10,
        );
        let got: Vec<f64> = (0..6).map(|k| s.receive(k, Some((k as f64, 0.0))).0).collect();
        // Ticks 1 and 3 dropped (the window's first, then every 2nd).
        assert_eq!(got, [0.0, 0.0, 2.0, 2.0, 4.0, 5.0]);
        let mut s = schedule(
            "[[fault]]\nkind = \"delay\"\ntarget = \"command\"\nticks = 2\nfrom = 0.1\nto = 0.5\n",
            10,
        );
        // (Half k: every command within |tau_x| <= 5, which the plant's check holds them to.)
        let got: Vec<f64> = (0..7)
            .map(|k| s.receive(k, Some((0.5 * k as f64, 0.0))).0)
            .collect();
        assert_eq!(got, [0.0, 0.0, 0.0, 0.5, 1.0, 2.5, 3.0]);
    }

    /// A corrupted command (garbage values) fails the plant's check and the last good one is
    /// held, like a dropped one; the check refuses any command beyond the limits, faulted or
    /// not, and `faults_applied` counts the corrupted messages.
    #[test]
    fn a_corrupted_command_is_refused_by_the_check_and_the_last_good_one_held() {
        let mut s = schedule(
            "[[fault]]\nkind = \"corrupt\"\ntarget = \"command\"\nevery = 2\nfrom = 0.1\nto = 0.5\n",
            10,
        );
        let sent = [0.0, 1.0, 2.0, 3.0, 4.0, 9.0, 5.0];
        let got: Vec<f64> = (0..sent.len())
            .map(|k| {
                s.mark(k);
                s.receive(k, Some((sent[k], 0.0))).0
            })
            .collect();
        // Ticks 1 and 3 corrupted; tick 5 beyond |tau_x| <= 5; tick 6 at the limit.
        assert_eq!(got, [0.0, 0.0, 2.0, 2.0, 4.0, 4.0, 5.0]);
        let applied = s.applied();
        assert_eq!(applied.len(), 1);
        assert_eq!(applied[0].messages, Some(2));
        assert_eq!((applied[0].first_tick, applied[0].last_tick), (1, 4));
    }

    #[test]
    fn a_bad_entry_is_refused_naming_its_index_and_field() {
        let bad = [
            ("kind = \"melt\"\ntarget = \"psi\"\nfrom = 1.0", "fault[0].kind"),
            (
                "kind = \"stuck\"\ntarget = \"rudder\"\nfrom = 1.0",
                "fault[0].target",
            ),
            (
                "kind = \"stuck\"\ntarget = \"psi\"\nvalue = nan\nfrom = 1.0",
                "fault[0].value",
            ),
            ("kind = \"stuck\"\ntarget = \"psi\"\nfrom = 1.0", "fault[0].value"),
            (
                "kind = \"stuck\"\ntarget = \"psi\"\nvalue = 1.0\nfrom = 50.0",
                "fault[0].from",
            ),
            (
                "kind = \"stuck\"\ntarget = \"psi\"\nvalue = 1.0\nfrom = -1.0",
                "fault[0].from",
            ),
            (
                "kind = \"stuck\"\ntarget = \"psi\"\nvalue = 1.0\nsigma = 1.0\nfrom = 1.0",
                "fault[0].sigma",
            ),
            ("kind = \"dropout\"\ntarget = \"psi\"\nat = 1.0", "fault[0].at"),
            (
                "kind = \"delay\"\ntarget = \"r\"\nticks = 0\nfrom = 1.0",
                "fault[0].ticks",
            ),
            (
                "kind = \"drop\"\ntarget = \"command\"\nprobability = 1e300\nfrom = 1.0",
                "fault[0].probability",
            ),
            (
                "kind = \"current\"\ntarget = \"environment\"\nspeed = 1e300\ndirection = 0.0\nfrom = 1.0",
                "fault[0].speed",
            ),
            (
                "kind = \"plant_change\"\ntarget = \"environment\"\nmass = 0.0\nfrom = 1.0",
                "fault[0].mass",
            ),
            (
                "kind = \"corrupt\"\ntarget = \"command\"\nfrom = 1.0",
                "fault[0].every",
            ),
            (
                "kind = \"corrupt\"\ntarget = \"state\"\nevery = 2\nfrom = 1.0",
                "fault[0].kind",
            ),
            (
                "kind = \"duplicate\"\ntarget = \"command\"\nevery = 2\nfrom = 1.0",
                "fault[0].kind",
            ),
            (
                "kind = \"duplicate\"\ntarget = \"state\"\nfrom = 1.0",
                "fault[0].every",
            ),
        ];
        for (entry, field) in bad {
            #[derive(serde::Deserialize)]
            struct F {
                fault: Vec<FaultSpec>,
            }
            let f: F = toml::from_str(&format!("[[fault]]\n{entry}\n")).unwrap();
            let e = check(&f.fault, 0.1, 100).unwrap_err();
            assert!(e.starts_with(field), "{entry}: {e}");
        }
        // Two faults on one target at once: the second names the first.
        let two = "[[fault]]\nkind = \"dropout\"\ntarget = \"psi\"\nfrom = 1.0\nto = 3.0\n[[fault]]\nkind = \"bias\"\ntarget = \"psi\"\nvalue = 1.0\nfrom = 2.0\n";
        #[derive(serde::Deserialize)]
        struct F {
            fault: Vec<FaultSpec>,
        }
        let f: F = toml::from_str(two).unwrap();
        let e = check(&f.fault, 0.1, 100).unwrap_err();
        assert!(e.starts_with("fault[1]") && e.contains("fault[0]"), "{e}");
    }
}
