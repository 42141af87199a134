//! A scenario's `[[fault]]` entries as written, and their check: each entry turned into a
//! [`Fault`] of one kind on one target over a window of ticks, or an error naming the entry's
//! index and field. docs/hard-loop-testing.md gives every kind, target and parameter.

use serde::{Deserialize, Serialize};

/// The longest sensor, actuator or link delay, ticks (10 s at Ts = 0.1 s).
pub const MAX_DELAY_TICKS: u32 = 100;
/// The strongest current, m/s (CyberShip II's top speed is about 1.2 m/s).
pub const MAX_CURRENT: f64 = 5.0;
/// The largest external force or moment on a channel, N or N m (20x the surge limit).
pub const MAX_FORCE: f64 = 50.0;
/// The range of a `plant_change` factor (a plant 100x off its model).
pub const PLANT_FACTOR: (f64, f64) = (0.01, 100.0);

/// One `[[fault]]` entry as written.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// What goes wrong: a sensor's `dropout`, `stuck`, `bias`, `noise`, `delay`, `spike`,
    /// `garbage`; an actuator's `stuck`, `limit`, `rate`, `gain`, `delay`, `reversed`; the
    /// environment's `current`, `force`, `plant_change`; a link's `drop`, `delay`, `corrupt`;
    /// the node's `stall`, `kill`.
    pub kind: String,
    /// Where: `x`, `y`, `psi`, `u`, `v`, `r` (sensors), `tau_x`, `tau_z` (actuators),
    /// `environment`, `state` or `command` (the link), `node`.
    pub target: String,
    /// The one tick at t (a `spike`, a `kill`), s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at: Option<f64>,
    /// The window [from, to), s; `to` defaults to the end of the run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub from: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to: Option<f64>,
    /// The kind's value (stuck, bias, spike, garbage, limit, rate, gain), in the target's unit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
    /// A `noise`'s standard deviation, in the target's unit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma: Option<f64>,
    /// A `delay`'s length, ticks.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ticks: Option<u32>,
    /// A `drop` or `corrupt` of every k-th message of the window (its first one, then every
    /// k-th after).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub every: Option<u32>,
    /// A `drop` or `corrupt` of each message with this probability (seeded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub probability: Option<f64>,
    /// The seed of a `noise` or a random `drop` or `corrupt` (default 0; the entry's index is mixed in,
    /// so two entries with the same seed draw apart).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// A `current`'s speed over ground, m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed: Option<f64>,
    /// A `current`'s direction, the way it flows (NED, degrees from north toward east).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub direction: Option<f64>,
    /// A `current`'s ramp from 0 to full speed from the window's start, s (0: a step).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ramp: Option<f64>,
    /// A `force` [surge N, sway N, yaw N m] in the body frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub force: Option<Vec<f64>>,
    /// A `plant_change`'s factor on the rigid-body mass and inertia (m, Iz).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass: Option<f64>,
    /// A `plant_change`'s factor on every damping coefficient of eq (4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping: Option<f64>,
}

/// A sensor fault's effect on its channel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SensorFault {
    /// The last value before the window held.
    Dropout,
    /// A given value.
    Stuck(f64),
    /// The true value plus a constant.
    Bias(f64),
    /// The true value plus seeded normal noise of this standard deviation.
    Noise(f64),
    /// The true value of k ticks before (the oldest known at the run's start).
    Delay(usize),
    /// The true value plus a constant, for one tick.
    Spike(f64),
    /// A non-finite value (NaN or +-inf): the controller's InvalidMeasurement path.
    Garbage(f64),
}

/// An actuator fault's effect on its command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ActuatorFault {
    /// A given force, whatever is commanded.
    Stuck(f64),
    /// |tau| saturated at a lower value.
    Limit(f64),
    /// |dtau| per tick limited to a lower value.
    Rate(f64),
    /// A loss (or gain) of effectiveness: tau times a factor.
    Gain(f64),
    /// The command of k ticks before.
    Delay(usize),
    /// The command's sign reversed.
    Reversed,
}

/// Which messages of a window a `drop` or `corrupt` takes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pick {
    /// Every k-th message of the window (its first one, then every k-th after).
    Every(u32),
    /// Each message with a probability (seeded).
    Random(f64),
}

/// A link fault's effect on the messages of its direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LinkFault {
    /// The messages picked are lost.
    Drop(Pick),
    /// The commands picked arrive with garbage values (NaN), which the plant's check of
    /// every received command refuses: the last good command is held.
    Corrupt(Pick),
    /// The states picked are sent twice (the second after the tick's command came): a link
    /// that numbers its messages drops the repeat, and nothing changes.
    Duplicate(Pick),
    /// The command applied k ticks late (the messages in flight kept in order).
    Delay(usize),
}

/// What a fault does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Effect {
    /// Channel 0..6 of (x, y, psi, u, v, r).
    Sensor(usize, SensorFault),
    /// Channel 0 (tau_x) or 1 (tau_z).
    Actuator(usize, ActuatorFault),
    /// A current of `speed` m/s flowing toward `direction` rad (NED), ramped over `ramp` s.
    Current { speed: f64, direction: f64, ramp: f64 },
    /// A body-frame force [X, Y, N].
    Force([f64; 3]),
    /// The plant's rigid-body mass/inertia and damping scaled (the controller's model is not).
    PlantChange { mass: f64, damping: f64 },
    /// The plant's states to the controller.
    LinkState(LinkFault),
    /// The controller's commands to the plant.
    LinkCommand(LinkFault),
    /// The controller does not answer.
    NodeStall,
    /// The controller is killed and a fresh one takes over.
    NodeKill,
}

/// One checked fault: its effect over ticks `first..=last`.
#[derive(Clone, Debug, PartialEq)]
pub struct Fault {
    /// The entry's index in the scenario's `fault` list.
    pub index: usize,
    pub kind: String,
    pub target: String,
    pub effect: Effect,
    pub first: usize,
    pub last: usize,
    pub seed: u64,
}

impl Fault {
    /// Active on tick k.
    pub fn active(&self, k: usize) -> bool {
        (self.first..=self.last).contains(&k)
    }

    /// What the fault acts on, for the check that two faults do not act on one target at once
    /// (`current`, `force` and `plant_change` each a target of their own).
    fn slot(&self) -> String {
        match self.effect {
            Effect::Current { .. } => "environment current".into(),
            Effect::Force(_) => "environment force".into(),
            Effect::PlantChange { .. } => "environment plant_change".into(),
            _ => self.target.clone(),
        }
    }
}

const SENSORS: [&str; 6] = ["x", "y", "psi", "u", "v", "r"];
const ACTUATORS: [&str; 2] = ["tau_x", "tau_z"];

/// The fields an entry may carry beyond kind, target and its window, per kind (a field
/// another kind takes is an error here, not a silently ignored value).
fn allowed(spec: &FaultSpec) -> Vec<(&'static str, bool)> {
    vec![
        ("value", spec.value.is_some()),
        ("sigma", spec.sigma.is_some()),
        ("ticks", spec.ticks.is_some()),
        ("every", spec.every.is_some()),
        ("probability", spec.probability.is_some()),
        ("seed", spec.seed.is_some()),
        ("speed", spec.speed.is_some()),
        ("direction", spec.direction.is_some()),
        ("ramp", spec.ramp.is_some()),
        ("force", spec.force.is_some()),
        ("mass", spec.mass.is_some()),
        ("damping", spec.damping.is_some()),
    ]
}

/// Checks the entries against a run of `ticks` ticks of `ts` seconds; the faults, or an error
/// naming the entry (`fault[i].field`).
pub fn check(specs: &[FaultSpec], ts: f64, ticks: usize) -> Result<Vec<Fault>, String> {
    let mut out: Vec<Fault> = Vec::with_capacity(specs.len());
    for (i, spec) in specs.iter().enumerate() {
        let fault = check_one(i, spec, ts, ticks)?;
        if let Some(other) = out
            .iter()
            .find(|o| o.slot() == fault.slot() && o.first <= fault.last && fault.first <= o.last)
        {
            return Err(format!(
                "fault[{i}]: `{}` on `{}` overlaps fault[{}] (`{}`) on the same target, ticks {}..={} and {}..={}: one fault per target at a time",
                fault.kind, fault.target, other.index, other.kind, fault.first, fault.last, other.first, other.last
            ));
        }
        out.push(fault);
    }
    Ok(out)
}

fn check_one(i: usize, spec: &FaultSpec, ts: f64, ticks: usize) -> Result<Fault, String> {
    let field = |f: &str| format!("fault[{i}].{f}");
    let kind = spec.kind.as_str();
    let target = spec.target.as_str();
    let sensor = SENSORS.iter().position(|s| *s == target);
    let actuator = ACTUATORS.iter().position(|s| *s == target);
    let known_targets = "x, y, psi, u, v, r, tau_x, tau_z, environment, state, command, node";
    if sensor.is_none()
        && actuator.is_none()
        && !matches!(target, "environment" | "state" | "command" | "node")
    {
        return Err(format!(
            "{}: unknown target \"{}\" (one of {known_targets})",
            field("target"),
            target.escape_default()
        ));
    }
    let kinds: &[&str] = if sensor.is_some() {
        &["dropout", "stuck", "bias", "noise", "delay", "spike", "garbage"]
    } else if actuator.is_some() {
        &["stuck", "limit", "rate", "gain", "delay", "reversed"]
    } else {
        match target {
            "environment" => &["current", "force", "plant_change"],
            "state" => &["drop", "duplicate"],
            "command" => &["drop", "delay", "corrupt"],
            _ => &["stall", "kill"],
        }
    };
    if !kinds.contains(&kind) {
        let hint = match (target, kind) {
            ("command", "duplicate") | ("state", "delay" | "corrupt") => {
                " (not in this version: docs/hard-loop-testing.md says which link faults are)"
            }
            _ => "",
        };
        return Err(format!(
            "{}: \"{}\" is not a fault of target `{target}` (one of {}){hint}",
            field("kind"),
            kind.escape_default(),
            kinds.join(", ")
        ));
    }
    // The parameters each kind takes: required ones, then every other one refused.
    let takes: &[&str] = match (sensor.is_some(), actuator.is_some(), kind) {
        (true, _, "stuck" | "bias" | "spike") => &["value"],
        (true, _, "garbage") => &["value"],
        (true, _, "noise") => &["sigma", "seed"],
        (_, _, "delay") => &["ticks"],
        (_, true, "stuck" | "limit" | "rate" | "gain") => &["value"],
        (_, _, "current") => &["speed", "direction", "ramp"],
        (_, _, "force") => &["force"],
        (_, _, "plant_change") => &["mass", "damping"],
        (_, _, "drop" | "corrupt" | "duplicate") => &["every", "probability", "seed"],
        _ => &[],
    };
    for (name, given) in allowed(spec) {
        if given && !takes.contains(&name) {
            return Err(format!(
                "{}: a `{kind}` fault takes no `{name}`{}",
                field(name),
                if takes.is_empty() {
                    String::new()
                } else {
                    format!(" (it takes {})", takes.join(", "))
                }
            ));
        }
    }
    let finite = |name: &str, v: Option<f64>| -> Result<f64, String> {
        match v {
            Some(v) if v.is_finite() => Ok(v),
            Some(v) => Err(format!("{}: must be finite, got {v:?}", field(name))),
            None => Err(format!("{}: a `{kind}` fault needs it", field(name))),
        }
    };
    let in_range = |name: &str, v: Option<f64>, lo: f64, hi: f64, open_lo: bool| -> Result<f64, String> {
        let x = finite(name, v)?;
        if (open_lo && x <= lo) || x < lo || x > hi {
            let l = if open_lo { "(" } else { "[" };
            return Err(format!("{}: must be in {l}{lo}, {hi}], got {x}", field(name)));
        }
        Ok(x)
    };
    let delay = || -> Result<usize, String> {
        match spec.ticks {
            Some(k) if (1..=MAX_DELAY_TICKS).contains(&k) => Ok(k as usize),
            Some(k) => Err(format!(
                "{}: must be 1 to {MAX_DELAY_TICKS} ticks, got {k}",
                field("ticks")
            )),
            None => Err(format!("{}: a `delay` fault needs it", field("ticks"))),
        }
    };
    let effect = if let Some(ch) = sensor {
        Effect::Sensor(
            ch,
            match kind {
                "dropout" => SensorFault::Dropout,
                "stuck" => SensorFault::Stuck(finite("value", spec.value)?),
                "bias" => SensorFault::Bias(finite("value", spec.value)?),
                "spike" => SensorFault::Spike(finite("value", spec.value)?),
                "noise" => SensorFault::Noise(in_range("sigma", spec.sigma, 0.0, 1e6, true)?),
                "delay" => SensorFault::Delay(delay()?),
                _ => {
                    let v = spec.value.unwrap_or(f64::NAN);
                    if v.is_finite() {
                        return Err(format!(
                            "{}: a `garbage` value is NaN or +-inf (default nan), got {v}",
                            field("value")
                        ));
                    }
                    SensorFault::Garbage(v)
                }
            },
        )
    } else if let Some(ch) = actuator {
        Effect::Actuator(
            ch,
            match kind {
                "stuck" => ActuatorFault::Stuck(finite("value", spec.value)?),
                "limit" => ActuatorFault::Limit(in_range("value", spec.value, 0.0, 1e6, false)?),
                "rate" => ActuatorFault::Rate(in_range("value", spec.value, 0.0, 1e6, true)?),
                "gain" => ActuatorFault::Gain(in_range("value", spec.value, -100.0, 100.0, false)?),
                "delay" => ActuatorFault::Delay(delay()?),
                _ => ActuatorFault::Reversed,
            },
        )
    } else {
        match kind {
            "current" => Effect::Current {
                speed: in_range("speed", spec.speed, 0.0, MAX_CURRENT, false)?,
                direction: in_range("direction", spec.direction, -360.0, 360.0, false)?.to_radians(),
                ramp: match spec.ramp {
                    None => 0.0,
                    r => in_range("ramp", r, 0.0, 1e5, false)?,
                },
            },
            "force" => {
                let f = spec.force.as_deref().unwrap_or(&[]);
                if f.len() != 3 {
                    return Err(format!(
                        "{}: a `force` fault needs [surge N, sway N, yaw N m], got {} numbers",
                        field("force"),
                        f.len()
                    ));
                }
                if let Some(v) = f.iter().find(|v| !(v.is_finite() && v.abs() <= MAX_FORCE)) {
                    return Err(format!(
                        "{}: each entry must be finite and within +-{MAX_FORCE}, got {v:?}",
                        field("force")
                    ));
                }
                Effect::Force([f[0], f[1], f[2]])
            }
            "plant_change" => {
                let (lo, hi) = PLANT_FACTOR;
                let factor = |name: &str, v: Option<f64>| match v {
                    None => Ok(1.0),
                    v => in_range(name, v, lo, hi, false),
                };
                if spec.mass.is_none() && spec.damping.is_none() {
                    return Err(format!(
                        "{}: a `plant_change` needs `mass` or `damping` (factors)",
                        field("mass")
                    ));
                }
                Effect::PlantChange {
                    mass: factor("mass", spec.mass)?,
                    damping: factor("damping", spec.damping)?,
                }
            }
            "drop" | "corrupt" | "duplicate" => {
                let pick = match (spec.every, spec.probability) {
                    (Some(k), None) if k >= 1 => Pick::Every(k),
                    (Some(k), None) => {
                        return Err(format!("{}: must be at least 1, got {k}", field("every")))
                    }
                    (None, Some(_)) => {
                        Pick::Random(in_range("probability", spec.probability, 0.0, 1.0, true)?)
                    }
                    (None, None) => {
                        return Err(format!(
                            "{}: a `{kind}` needs `every` (k) or `probability`",
                            field("every")
                        ))
                    }
                    (Some(_), Some(_)) => {
                        return Err(format!(
                            "{}: a `{kind}` takes `every` or `probability`, not both",
                            field("probability")
                        ))
                    }
                };
                if spec.seed.is_some() && spec.probability.is_none() {
                    return Err(format!(
                        "{}: only a random `{kind}` (probability) draws",
                        field("seed")
                    ));
                }
                let link = match kind {
                    "drop" => LinkFault::Drop(pick),
                    "corrupt" => LinkFault::Corrupt(pick),
                    _ => LinkFault::Duplicate(pick),
                };
                if target == "state" {
                    Effect::LinkState(link)
                } else {
                    Effect::LinkCommand(link)
                }
            }
            "delay" => Effect::LinkCommand(LinkFault::Delay(delay()?)),
            "stall" => Effect::NodeStall,
            _ => Effect::NodeKill,
        }
    };
    let (first, last) = window(i, spec, kind, ts, ticks)?;
    Ok(Fault {
        index: i,
        kind: kind.into(),
        target: target.into(),
        effect,
        first,
        last,
        seed: spec.seed.unwrap_or(0),
    })
}

/// The ticks `first..=last` of an entry: `at` (one tick, the nearest), or `from`/`to` (the
/// ticks whose start t_k = k Ts lies in [from, to)), inside the run.
fn window(i: usize, spec: &FaultSpec, kind: &str, ts: f64, ticks: usize) -> Result<(usize, usize), String> {
    let field = |f: &str| format!("fault[{i}].{f}");
    let one_tick = matches!(kind, "spike" | "kill");
    let end = ticks as f64 * ts;
    let time = |name: &str, v: f64| -> Result<f64, String> {
        if v.is_finite() && (0.0..=end).contains(&v) {
            Ok(v)
        } else {
            Err(format!(
                "{}: {v:?} s is outside the run [0, {end}] s",
                field(name)
            ))
        }
    };
    // The first tick at or after t (a hair of slack for the decimal t = k Ts).
    let tick_at = |t: f64| ((t / ts) - 1e-9).ceil().max(0.0) as usize;
    match (spec.at, spec.from, spec.to) {
        (Some(at), None, None) => {
            if !one_tick {
                return Err(format!(
                    "{}: a `{kind}` fault lasts a window: give `from` (and `to`), not `at`",
                    field("at")
                ));
            }
            let k = (time("at", at)? / ts).round() as usize;
            if k >= ticks {
                return Err(format!("{}: {at} s is past the run's last tick", field("at")));
            }
            Ok((k, k))
        }
        (None, Some(from), to) if !one_tick => {
            let from = time("from", from)?;
            let to = match to {
                Some(to) => time("to", to)?,
                None => end,
            };
            if to <= from {
                return Err(format!("{}: {to} s is not after `from` ({from} s)", field("to")));
            }
            let (first, stop) = (tick_at(from), tick_at(to).min(ticks));
            if first >= stop {
                return Err(format!(
                    "{}: the window [{from}, {to}) s holds no tick (Ts = {ts} s)",
                    field("from")
                ));
            }
            Ok((first, stop - 1))
        }
        _ if one_tick => Err(format!(
            "{}: a `{kind}` happens at one tick: give `at` alone",
            field("at")
        )),
        _ => Err(format!(
            "{}: a `{kind}` fault needs `from` (and optionally `to`), and no `at`",
            field("from")
        )),
    }
}
