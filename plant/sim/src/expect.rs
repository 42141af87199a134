//! Expectations and their verdicts: a scenario's `[[expect]]` entries judged after a run by
//! the plant, from its own state and the path it owns ([`crate::path`]) and from the
//! summary's plant-side metrics, never from what the controller under test reports.
//! docs/hard-loop-testing.md gives every signal, metric and form with its units.

use crate::faults::Applied;
use crate::path::PathTracker;
use crate::scenario::Scenario;
use crate::stepping::Row;
use controller::real::wrap_angle;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One `[[expect]]` entry as written: exactly one of `signal` (a bound over a window),
/// `metric` (a summary value), `recover` (after a fault) or `trajectory_digest`.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ExpectSpec {
    /// A name for the reports (default: the expectation written out).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// A signal of the plant's ([`SIGNALS`], or one of them with `_rate`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub signal: Option<String>,
    /// A summary.json value by its key (`waypoints_reached`, `ipc.deadline_misses`, ...).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub metric: Option<String>,
    /// The index of the fault after whose end `signal` (default `cross_track`) must come
    /// within `abs_max` within `within` seconds and stay there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recover: Option<usize>,
    /// The trajectory.csv digest per controller (`mbd = "fnv1a64:..."`), written by
    /// `plant test --bless`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trajectory_digest: Option<BTreeMap<String, String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub abs_max: Option<f64>,
    /// A boolean metric's value (`path_kept`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub is: Option<bool>,
    /// The window [from, to), s (default: the whole run; for `recover`, `to` ends the stay).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub from: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to: Option<f64>,
    /// A recovery's time allowed from the fault's last tick, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub within: Option<f64>,
}

/// The plant's signals an expectation may bound (each also as `NAME_rate`, per second).
pub const SIGNALS: [&str; 10] = [
    "cross_track",
    "heading_error",
    "speed_error",
    "u",
    "v",
    "r",
    "tau_x",
    "tau_z",
    "tau_x_applied",
    "tau_z_applied",
];

/// The summary's metrics an expectation may name (beyond these, `ipc.` and `target_cost.`
/// keys of a run over a link).
pub const METRICS: [&str; 17] = [
    "ticks",
    "waypoints_reached",
    "waypoints_total",
    "loops",
    "path_kept",
    "speed_dip_max",
    "speed_overshoot_max",
    "speed_rmse",
    "cross_track_rmse",
    "cross_track_overshoot_max",
    "cross_track_final",
    "heading_rmse",
    "constraint_violations",
    "qp_fallbacks",
    "budget_exits",
    "refused_measurements",
    "faults_applied",
];

/// One verdict (`verdicts` in summary.json).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Verdict {
    /// The entry's index in the scenario's `expect` list.
    pub index: usize,
    pub name: String,
    pub pass: bool,
    /// The value measured (the extreme over the window, the metric, the time to recover, the
    /// digest), or null if there was nothing to measure.
    pub measured: serde_json::Value,
    /// The first tick (and its time) at which it failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tick: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub t: Option<f64>,
    /// Why it failed, in words.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub why: Option<String>,
}

/// a <= b, false when either is NaN: a NaN sample breaks every bound (a bound that a NaN
/// passed would pass a run that lost its state).
fn le(a: f64, b: f64) -> bool {
    a <= b
}

fn base_signal(name: &str) -> Option<(&str, bool)> {
    let (base, rate) = match name.strip_suffix("_rate") {
        Some(b) => (b, true),
        None => (name, false),
    };
    SIGNALS.contains(&base).then_some((base, rate))
}

/// Checks the entries (an error names `expect[i].field`); `faults` is the number of
/// `[[fault]]` entries, `duration` the run's.
pub fn check(specs: &[ExpectSpec], faults: usize, duration: f64) -> Result<(), String> {
    for (i, e) in specs.iter().enumerate() {
        let field = |f: &str| format!("expect[{i}].{f}");
        let forms = [
            e.signal.is_some() && e.recover.is_none(),
            e.metric.is_some(),
            e.recover.is_some(),
            e.trajectory_digest.is_some(),
        ];
        if forms.iter().filter(|f| **f).count() != 1 {
            return Err(format!(
                "{}: an expectation is one of `signal`, `metric`, `recover` (with an optional `signal`) or `trajectory_digest`",
                field("signal")
            ));
        }
        for (n, v) in [
            ("max", e.max),
            ("min", e.min),
            ("abs_max", e.abs_max),
            ("from", e.from),
            ("to", e.to),
            ("within", e.within),
        ] {
            if let Some(v) = v {
                if !v.is_finite() {
                    return Err(format!("{}: must be finite, got {v:?}", field(n)));
                }
            }
        }
        for (n, v) in [("from", e.from), ("to", e.to)] {
            if let Some(v) = v {
                if !(0.0..=duration).contains(&v) {
                    return Err(format!(
                        "{}: {v} s is outside the run [0, {duration}] s",
                        field(n)
                    ));
                }
            }
        }
        if let (Some(a), Some(b)) = (e.from, e.to) {
            if b <= a {
                return Err(format!("{}: {b} s is not after `from` ({a} s)", field("to")));
            }
        }
        if e.abs_max.is_some_and(|b| b < 0.0) {
            return Err(format!(
                "{}: a bound on |value| must be >= 0, got {:?}",
                field("abs_max"),
                e.abs_max.unwrap_or(0.0)
            ));
        }
        if let (Some(lo), Some(hi)) = (e.min, e.max) {
            if lo > hi {
                return Err(format!(
                    "{}: {lo} is above `max` ({hi}): nothing can pass",
                    field("min")
                ));
            }
        }
        if let Some(s) = &e.signal {
            if base_signal(s).is_none() {
                return Err(format!(
                    "{}: unknown signal \"{}\" (one of {}, each also as NAME_rate)",
                    field("signal"),
                    s.escape_default(),
                    SIGNALS.join(", ")
                ));
            }
        }
        let bounds = e.max.is_some() || e.min.is_some() || e.abs_max.is_some();
        if e.signal.is_some() && e.recover.is_none() && (!bounds || e.is.is_some() || e.within.is_some()) {
            return Err(format!(
                "{}: a signal expectation takes `max`, `min` or `abs_max` (and `from`, `to`)",
                field("max")
            ));
        }
        if let Some(m) = &e.metric {
            let known = METRICS.contains(&m.as_str())
                || m.starts_with("ipc.")
                || m.starts_with("target_cost.")
                || m.starts_with("qp_iterations_max.");
            if !known {
                return Err(format!(
                    "{}: unknown metric \"{}\" (one of {}, or an ipc./target_cost. key of a run over a link)",
                    field("metric"),
                    m.escape_default(),
                    METRICS.join(", ")
                ));
            }
            if (bounds == e.is.is_some())
                || e.abs_max.is_some()
                || e.from.is_some()
                || e.to.is_some()
                || e.within.is_some()
            {
                return Err(format!(
                    "{}: a metric expectation takes `min` and/or `max` (a number) or `is` (true/false)",
                    field("min")
                ));
            }
        }
        if let Some(f) = e.recover {
            if f >= faults {
                return Err(format!(
                    "{}: there is no fault[{f}] ({faults} `[[fault]]` entries)",
                    field("recover")
                ));
            }
            match (e.abs_max, e.within) {
                (Some(b), Some(w)) if b >= 0.0 && w >= 0.0 => {}
                _ => {
                    return Err(format!(
                        "{}: a recovery needs `abs_max` (>= 0, the signal's unit) and `within` (>= 0 s)",
                        field("within")
                    ))
                }
            }
            if e.max.is_some() || e.min.is_some() || e.is.is_some() || e.from.is_some() {
                return Err(format!(
                    "{}: a recovery takes `signal`, `abs_max`, `within` and `to` only",
                    field("max")
                ));
            }
        }
        if let Some(d) = &e.trajectory_digest {
            if bounds || e.is.is_some() || e.from.is_some() || e.to.is_some() || e.within.is_some() {
                return Err(format!(
                    "{}: a digest expectation takes nothing else",
                    field("trajectory_digest")
                ));
            }
            for (c, v) in d {
                if !(v.is_empty() || (v.starts_with("fnv1a64:") && v.len() == 24)) {
                    return Err(format!(
                        "{}: `{c}` = \"{}\" is not \"fnv1a64:\" and 16 hex digits (or \"\" for `plant test --bless` to fill)",
                        field("trajectory_digest"),
                        v.escape_default()
                    ));
                }
            }
        }
    }
    Ok(())
}

/// The FNV-1a 64 digest of a file's bytes, as `trajectory_digest` writes it.
pub fn digest(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("fnv1a64:{h:016x}")
}

/// The plant's signals over a run, one value per row.
pub struct Signals {
    t: Vec<f64>,
    series: BTreeMap<&'static str, Vec<f64>>,
}

impl Signals {
    /// From the rows (true states, the commands received and applied) and the path the
    /// scenario defines.
    pub fn of(scenario: &Scenario, rows: &[Row]) -> Self {
        let mut path = PathTracker::new(&scenario.waypoints, scenario.guidance.switch_distance);
        let mut series: BTreeMap<&'static str, Vec<f64>> = SIGNALS
            .iter()
            .map(|s| (*s, Vec::with_capacity(rows.len())))
            .collect();
        for r in rows {
            let p = path.step(r.x, r.y);
            let values = [
                p.y_e,
                wrap_angle(r.psi - p.gamma_p),
                r.u - scenario.commanded_speed(r.t),
                r.u,
                r.v,
                r.r,
                r.tau_x,
                r.tau_z,
                r.tau_x_applied,
                r.tau_z_applied,
            ];
            for (name, v) in SIGNALS.iter().zip(values) {
                if let Some(s) = series.get_mut(name) {
                    s.push(v);
                }
            }
        }
        Signals {
            t: rows.iter().map(|r| r.t).collect(),
            series,
        }
    }

    /// Signal `name` (with `_rate`: the backward difference per second, 0 on the first row).
    fn get(&self, name: &str, ts: f64) -> Vec<f64> {
        let Some((base, rate)) = base_signal(name) else {
            return Vec::new();
        };
        let s = self.series.get(base).cloned().unwrap_or_default();
        if !rate {
            return s;
        }
        (0..s.len())
            .map(|k| if k == 0 { 0.0 } else { (s[k] - s[k - 1]) / ts })
            .collect()
    }
}

/// What a run left for the judge: its scenario, rows and summary, the faults applied, and
/// the trajectory's digest and controller (for `trajectory_digest`).
pub struct Evidence<'a> {
    pub scenario: &'a Scenario,
    pub rows: &'a [Row],
    pub summary: &'a serde_json::Value,
    pub faults: &'a [Applied],
    pub controller: &'a str,
    pub digest: Option<&'a str>,
}

/// Every expectation of the scenario judged against a run.
pub fn judge(ev: &Evidence<'_>) -> Vec<Verdict> {
    let signals = Signals::of(ev.scenario, ev.rows);
    ev.scenario
        .expect
        .iter()
        .enumerate()
        .map(|(i, e)| judge_one(i, e, ev, &signals))
        .collect()
}

fn describe(e: &ExpectSpec) -> String {
    if let Some(n) = &e.name {
        return n.clone();
    }
    let mut parts = Vec::new();
    if let Some(f) = e.recover {
        parts.push(format!(
            "recover after fault[{f}]: {}",
            e.signal.as_deref().unwrap_or("cross_track")
        ));
    } else if let Some(s) = &e.signal {
        parts.push(s.clone());
    }
    if let Some(m) = &e.metric {
        parts.push(m.clone());
    }
    if e.trajectory_digest.is_some() {
        parts.push("trajectory_digest".into());
    }
    for (n, v) in [
        ("min", e.min),
        ("max", e.max),
        ("abs_max", e.abs_max),
        ("within", e.within),
        ("from", e.from),
        ("to", e.to),
    ] {
        if let Some(v) = v {
            parts.push(format!("{n} {v}"));
        }
    }
    if let Some(b) = e.is {
        parts.push(format!("is {b}"));
    }
    parts.join(" ")
}

fn judge_one(i: usize, e: &ExpectSpec, ev: &Evidence<'_>, signals: &Signals) -> Verdict {
    let mut v = Verdict {
        index: i,
        name: describe(e),
        pass: false,
        measured: serde_json::Value::Null,
        tick: None,
        t: None,
        why: None,
    };
    let ts = ev.scenario.ts;
    let at = |v: &mut Verdict, k: usize| {
        v.tick = Some(k);
        v.t = signals.t.get(k).copied();
    };
    if let Some(f) = e.recover {
        let name = e.signal.as_deref().unwrap_or("cross_track");
        let s = signals.get(name, ts);
        let bound = e.abs_max.unwrap_or(0.0);
        let Some(applied) = ev.faults.iter().find(|a| a.index == f) else {
            v.why = Some(format!("fault[{f}] was never applied (the run ended before it)"));
            return v;
        };
        let end = applied.last_tick + 1;
        let deadline = end + (e.within.unwrap_or(0.0) / ts).round() as usize;
        let stop = e.to.map_or(s.len(), |to| signals.t.partition_point(|t| *t < to));
        // Recovered at the first tick from which the signal stays within the bound to the
        // end of the stay (`to`, else the run's end).
        let stop = stop.min(s.len());
        let last_out = (end..stop).rev().find(|&k| !le(s[k].abs(), bound));
        let back = last_out.map_or(end, |k| k + 1);
        if back >= stop {
            v.why = Some(format!(
                "|{name}| was not within {bound} to the end of the window after the fault"
            ));
            if let Some(k) = last_out {
                at(&mut v, k);
            }
            return v;
        }
        v.measured = serde_json::json!((back - end) as f64 * ts);
        if back > deadline {
            v.why = Some(format!(
                "|{name}| stayed within {bound} only from {:.1} s after the fault, later than {}",
                (back - end) as f64 * ts,
                e.within.unwrap_or(0.0)
            ));
            if let Some(k) = last_out {
                at(&mut v, k);
            }
            return v;
        }
        v.pass = true;
        return v;
    }
    if let Some(name) = &e.signal {
        let s = signals.get(name, ts);
        let lo = e.from.map_or(0, |f| signals.t.partition_point(|t| *t < f));
        let hi = e.to.map_or(s.len(), |to| signals.t.partition_point(|t| *t < to));
        if lo >= hi {
            v.why = Some("no sample in the window (the run ended before it)".into());
            return v;
        }
        let w = &s[lo..hi];
        let fails = |x: f64| {
            e.max.is_some_and(|m| !le(x, m))
                || e.min.is_some_and(|m| !le(m, x))
                || e.abs_max.is_some_and(|m| !le(x.abs(), m))
        };
        // The measured value: the extreme the bound is about.
        let extreme = if e.abs_max.is_some() {
            w.iter().fold(0.0f64, |a, x| a.max(x.abs()))
        } else if e.max.is_some() {
            w.iter().fold(f64::NEG_INFINITY, |a, x| a.max(*x))
        } else {
            w.iter().fold(f64::INFINITY, |a, x| a.min(*x))
        };
        v.measured = serde_json::json!(extreme);
        match w.iter().position(|x| fails(*x)) {
            Some(k) => {
                v.why = Some(format!("{name} = {} at t = {:.1} s", w[k], signals.t[lo + k]));
                at(&mut v, lo + k);
            }
            None => v.pass = true,
        }
        return v;
    }
    if let Some(m) = &e.metric {
        let mut value = ev.summary;
        for key in m.split('.') {
            value = value.get(key).unwrap_or(&serde_json::Value::Null);
        }
        v.measured = value.clone();
        if m == "faults_applied" {
            v.measured = serde_json::json!(ev.faults.len());
        }
        let ok = match (&v.measured, e.is) {
            (serde_json::Value::Bool(b), Some(want)) => *b == want,
            (serde_json::Value::Number(n), None) => {
                let x = n.as_f64().unwrap_or(f64::NAN);
                e.min.is_none_or(|lo| x >= lo) && e.max.is_none_or(|hi| x <= hi)
            }
            (serde_json::Value::Null, _) => {
                v.why = Some(format!("`{m}` is not in this run's summary"));
                false
            }
            (other, _) => {
                v.why = Some(format!("`{m}` is {other}, not comparable with the bound"));
                false
            }
        };
        if !ok && v.why.is_none() {
            v.why = Some(format!("{m} = {}", v.measured));
        }
        v.pass = ok;
        return v;
    }
    if let Some(want) = &e.trajectory_digest {
        v.measured = ev
            .digest
            .map_or(serde_json::Value::Null, |d| serde_json::json!(d));
        match (want.get(ev.controller), ev.digest) {
            (Some(w), Some(d)) if w == d => v.pass = true,
            (Some(w), Some(d)) if w.is_empty() => {
                v.why = Some(format!(
                    "no digest recorded for {} (got {d}): `plant test --bless` records it",
                    ev.controller
                ))
            }
            (Some(w), Some(d)) => v.why = Some(format!("trajectory.csv is {d}, recorded {w}")),
            (None, _) => {
                v.why = Some(format!(
                    "no digest recorded for {} (`plant test --bless` records it)",
                    ev.controller
                ))
            }
            (_, None) => v.why = Some("no trajectory.csv written to digest".into()),
        }
    }
    v
}
