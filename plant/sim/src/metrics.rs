//! The metrics of summary.json; docs/metrics.md defines each one.
//!
//! Every path metric is the plant's own: computed from the true state of each row and the
//! path the scenario defines ([`plant_view`]), never from what the controller reported (its
//! `leg`, `y_e` and `u_d` columns). Only `heading_rmse` (against the controller's LOS
//! reference psi_d) and `qp_iterations_max` describe the controller's inside, and say so.

use crate::inprocess::{SimResult, Timing};
use crate::path::PathTracker;
use crate::scenario::Scenario;
use crate::stepping::Row;
use controller::real::wrap_angle as wrap;
use serde::Serialize;

/// Start of the RMS windows, s.
pub const RMS_FROM: f64 = 10.0;
/// A turn's window: [t_switch - 2 s, t_switch + 40 s].
pub const TURN_BEFORE: f64 = 2.0;
pub const TURN_AFTER: f64 = 40.0;
/// Samples within this long after a step down of u_d are left out of a turn's overshoot.
pub const STEP_DOWN_EXCLUSION: f64 = 40.0;
/// Slack of the constraint-violation count (docs/metrics.md), for an f64 controller.
pub const VIOLATION_SLACK: f64 = 1e-9;

/// The violation slack at a limit for a controller in `precision`: 1e-9, or 8 ulps of the
/// float type at the limit where that is coarser (an f32 command cannot resolve 1e-9: one
/// ulp of 1.0 is 1.2e-7). The same rule as `controller::selftest`.
pub fn violation_slack(precision: &str, limit: f64) -> f64 {
    let eps = if precision == "f32" {
        f32::EPSILON as f64
    } else {
        f64::EPSILON
    };
    VIOLATION_SLACK.max(8.0 * eps * limit)
}

#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct QpIterationsMax {
    pub heading: u16,
    pub surge: u16,
}

/// summary.json.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub controller: String,
    pub precision: String,
    pub ticks: usize,
    pub waypoints_reached: usize,
    /// The way-points after the start.
    pub waypoints_total: usize,
    /// Full turns of the heading beyond what the path's own turns need (a vessel circling a
    /// way-point); see [`loops`].
    pub loops: u32,
    /// Every way-point reached and no loop.
    pub path_kept: bool,
    /// Times of the leg switches (the turns), s.
    pub turn_times: Vec<f64>,
    pub speed_dip_per_turn: Vec<f64>,
    pub speed_dip_max: f64,
    pub speed_overshoot_per_turn: Vec<f64>,
    pub speed_overshoot_max: f64,
    /// RMS of u - u_d over t >= 10 s, m/s; `None` (null) for a run that ends before 10 s.
    pub speed_rmse: Option<f64>,
    /// RMS of y_e over t >= 10 s, m; `None` for a run that ends before 10 s.
    pub cross_track_rmse: Option<f64>,
    /// Per turn: the largest excursion beyond the new leg on the far side (the side the
    /// vessel was not on at the switch), from the switch to the next one or 40 s, m.
    pub cross_track_overshoot_after_turn: Vec<f64>,
    pub cross_track_overshoot_max: f64,
    /// |y_e| at the last tick on each leg (before its switch; the final leg at the end).
    pub cross_track_end_of_leg: Vec<f64>,
    pub cross_track_final: f64,
    /// RMS of the wrapped heading error psi_d - psi over t >= 10 s, rad; `None` before 10 s.
    pub heading_rmse: Option<f64>,
    pub constraint_violations: usize,
    pub qp_iterations_max: QpIterationsMax,
    /// Ticks on which a QP was not optimal and the fallback command was used.
    pub qp_fallbacks: usize,
    /// Ticks on which a QP used up its budget of working-set changes (the scenario's
    /// `qp_budget`) and the command came from its last iterate made feasible.
    pub budget_exits: usize,
    /// Ticks whose measurement the controller refused (non-finite or beyond its
    /// plausibility limits): it returned the safe command. Any is a failure of the run.
    pub refused_measurements: usize,
    /// Why the run ended before its duration (its rows up to then were kept), if it did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
    /// The SIGINT/SIGTERM that stopped the run at a tick boundary, if one did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stopped: Option<crate::stepping::Stopped>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub timing: Option<Timing>,
    /// The scenario's faults as applied, each with its first and last tick (a run with a
    /// fault schedule only).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub faults_applied: Vec<crate::faults::Applied>,
    /// The FMU the run's plant was (the scenario's `[plant] fmu` or `--plant`), if not the
    /// built-in CyberShip II.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plant_fmu: Option<String>,
}

/// The rows as the plant sees them: each row's `leg` and `y_e` from the plant's own
/// [`PathTracker`] on the row's true position, and `u_d` from the scenario's speed schedule
/// (the last step at or before t, the first before any); the other columns as they are.
pub fn plant_view(scenario: &Scenario, rows: &[Row]) -> Vec<Row> {
    let mut path = PathTracker::new(&scenario.waypoints, scenario.guidance.switch_distance);
    rows.iter()
        .map(|r| {
            let p = path.step(r.x, r.y);
            Row {
                leg: p.leg,
                y_e: p.y_e,
                u_d: scenario.commanded_speed(r.t),
                ..*r
            }
        })
        .collect()
}

/// The root mean square, `None` without samples (a run shorter than the window is not 0).
fn rms<I: Iterator<Item = f64>>(it: I) -> Option<f64> {
    let (mut s, mut n) = (0.0, 0usize);
    for v in it {
        s += v * v;
        n += 1;
    }
    (n > 0).then(|| (s / n as f64).sqrt())
}

/// The path angle gamma_p of leg `leg` (from way-point `leg` to `leg + 1`), rad.
fn leg_angle(waypoints: &[[f64; 2]], leg: usize) -> f64 {
    let last = waypoints.len().saturating_sub(2);
    let k = leg.min(last);
    match (waypoints.get(k), waypoints.get(k + 1)) {
        (Some(a), Some(b)) => (b[1] - a[1]).atan2(b[0] - a[0]),
        _ => 0.0,
    }
}

/// Full turns of the heading beyond what the path's own turns need. The run is cut into
/// segments at the leg switches; in each, e = psi - gamma_p of the segment's leg, unwrapped
/// along the segment (psi is continuous) and offset by a whole number of turns so that it
/// starts in (-pi, pi]. Following the leg, e stays within about the turn's angle of its
/// start (at most pi: even a U-turn taken either way round spans pi); a vessel that circles
/// sweeps e through 2 pi per circle. A segment's loops are floor((max e - min e) / 2 pi).
pub fn loops(waypoints: &[[f64; 2]], rows: &[Row]) -> u32 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let mut total = 0u32;
    let mut k = 0;
    while k < rows.len() {
        let leg = rows[k].leg;
        let gamma = leg_angle(waypoints, leg);
        let offset = rows[k].psi - gamma - wrap(rows[k].psi - gamma);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        while k < rows.len() && rows[k].leg == leg {
            let e = rows[k].psi - gamma - offset;
            lo = lo.min(e);
            hi = hi.max(e);
            k += 1;
        }
        if hi >= lo {
            total += ((hi - lo) / two_pi).floor() as u32;
        }
    }
    total
}

/// The cross-track overshoot of the turn at row `k` (the first row on the new leg): the
/// largest excursion to the far side of the new leg, from the switch to the next switch or
/// [`TURN_AFTER`] s, m, and the time it was reached (the switch's time for none). The near
/// side is the side of y_e at the switch (legs switch before the way-point, so the vessel
/// starts off the new leg and the jump there is not an error); a switch exactly on the new
/// leg counts excursions to either side. The path figure's zoom names the same values.
pub fn cross_track_overshoot(rows: &[Row], k: usize) -> (f64, f64) {
    let (leg, t0, e0) = (rows[k].leg, rows[k].t, rows[k].y_e);
    rows[k..]
        .iter()
        .take_while(|r| r.leg == leg && r.t <= t0 + TURN_AFTER)
        .map(|r| {
            let past = if e0 == 0.0 {
                r.y_e.abs()
            } else {
                -e0.signum() * r.y_e
            };
            (past, r.t)
        })
        .fold((0.0, t0), |best, x| if x.0 > best.0 { x } else { best })
}

/// Computes the summary of a run.
pub fn summarize(
    scenario: &Scenario,
    controller: &str,
    precision: &str,
    result: &SimResult,
    with_timing: bool,
) -> Summary {
    let plant_rows = plant_view(scenario, &result.rows);
    let rows = &plant_rows;
    // Turns: the ticks where the plant's leg index changes.
    let switches: Vec<usize> = (1..rows.len())
        .filter(|&k| rows[k].leg != rows[k - 1].leg)
        .collect();
    let turn_times: Vec<f64> = switches.iter().map(|&k| rows[k].t).collect();
    // Step-downs of the commanded speed.
    let step_downs: Vec<f64> = (1..rows.len())
        .filter(|&k| rows[k].u_d < rows[k - 1].u_d)
        .map(|k| rows[k].t)
        .collect();
    let excluded = |t: f64| {
        step_downs
            .iter()
            .any(|&ts| t >= ts && t < ts + STEP_DOWN_EXCLUSION)
    };
    let window = |ts: f64| {
        rows.iter()
            .filter(move |r| r.t >= ts - TURN_BEFORE && r.t <= ts + TURN_AFTER)
    };
    let mut dips = Vec::new();
    let mut overshoots = Vec::new();
    let track_overshoots: Vec<f64> = switches
        .iter()
        .map(|&k| cross_track_overshoot(rows, k).0)
        .collect();
    for &ts in &turn_times {
        // A step down of u_d makes u > u_d for a while: that is left out of the overshoot
        // only (docs/metrics.md); the speed is above the command then, so it cannot fake a dip.
        let dip = window(ts).map(|r| r.u_d - r.u).fold(0.0, f64::max);
        let over = window(ts)
            .filter(|r| !excluded(r.t))
            .map(|r| r.u - r.u_d)
            .fold(0.0, f64::max);
        dips.push(dip);
        overshoots.push(over);
    }
    let mut end_of_leg: Vec<f64> = switches.iter().map(|&k| rows[k - 1].y_e.abs()).collect();
    if let Some(last) = rows.last() {
        end_of_leg.push(last.y_e.abs());
    }
    let late = || rows.iter().filter(|r| r.t >= RMS_FROM);
    let (h, s) = (&scenario.heading, &scenario.surge);
    let lim = |l: f64| (l, violation_slack(precision, l));
    let violations = (0..rows.len())
        .filter(|&k| {
            violates(
                rows,
                k,
                lim(h.tau_max),
                lim(h.dtau_max),
                lim(s.tau_max),
                lim(s.dtau_max),
            )
        })
        .count();
    let qp_max = QpIterationsMax {
        heading: rows.iter().map(|r| r.qp_iter_heading).max().unwrap_or(0),
        surge: rows.iter().map(|r| r.qp_iter_surge).max().unwrap_or(0),
    };
    let waypoints_total = scenario.waypoints.len().saturating_sub(1);
    let loops = loops(&scenario.waypoints, rows);
    Summary {
        scenario: scenario.name.clone(),
        controller: controller.into(),
        precision: precision.into(),
        ticks: rows.len(),
        waypoints_reached: result.waypoints_reached,
        waypoints_total,
        loops,
        path_kept: loops == 0 && result.waypoints_reached >= waypoints_total,
        turn_times,
        speed_dip_max: dips.iter().copied().fold(0.0, f64::max),
        speed_dip_per_turn: dips,
        speed_overshoot_max: overshoots.iter().copied().fold(0.0, f64::max),
        speed_overshoot_per_turn: overshoots,
        speed_rmse: rms(late().map(|r| r.u - r.u_d)),
        cross_track_rmse: rms(late().map(|r| r.y_e)),
        cross_track_overshoot_max: track_overshoots.iter().copied().fold(0.0, f64::max),
        cross_track_overshoot_after_turn: track_overshoots,
        cross_track_end_of_leg: end_of_leg,
        cross_track_final: rows.last().map_or(0.0, |r| r.y_e.abs()),
        heading_rmse: rms(late().map(|r| wrap(r.psi_d - r.psi))),
        constraint_violations: violations,
        qp_iterations_max: qp_max,
        qp_fallbacks: result.qp_fallbacks,
        budget_exits: result.budget_exits,
        refused_measurements: result.invalid_measurements,
        failure: result.failure.clone(),
        stopped: result.stopped.clone(),
        timing: with_timing.then_some(result.timing),
        faults_applied: result.faults_applied.clone(),
        plant_fmu: scenario.plant.as_ref().map(|p| p.fmu.clone()),
    }
}

/// A constraint violation at tick k: |tau_z| > tau_z max, |dtau_z| > dtau_z max, |tau_x| >
/// tau_x max or |dtau_x| > dtau_x max, beyond the slack (limit, slack) of each. The first
/// tick's increment is from 0.
fn violates(
    rows: &[Row],
    k: usize,
    tz: (f64, f64),
    dtz: (f64, f64),
    tx: (f64, f64),
    dtx: (f64, f64),
) -> bool {
    let r = &rows[k];
    let (px, pz) = if k == 0 {
        (0.0, 0.0)
    } else {
        (rows[k - 1].tau_x, rows[k - 1].tau_z)
    };
    let over = |v: f64, (limit, slack): (f64, f64)| v > limit + slack;
    over(r.tau_z.abs(), tz)
        || over((r.tau_z - pz).abs(), dtz)
        || over(r.tau_x.abs(), tx)
        || over((r.tau_x - px).abs(), dtx)
}
