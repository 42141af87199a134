//! One case of a sweep: its generated scenario, its run with one controller, and its row of
//! cases.csv (docs/formats.md, section "cases.csv").

use super::spec::{Case, Spec};
use super::Controller;
use crate::inprocess::{simulate, SimOptions};
use crate::metrics::{summarize, Summary};
use crate::names::Named;
use crate::precision::Precision;
use crate::report::{metric_cells, metric_columns};
use crate::scenario::{Initial, Scenario};
use crate::stop::Stop;

/// The shortest leg of a generated path, m: five lookahead distances (Delta = 8 m), so that
/// the LOS guidance has settled on a leg before its end at any speed.
pub const MIN_LEG: f64 = 40.0;
/// Each leg takes at least this long at the commanded speed, s: more than a turn's window
/// (2 s before the switch, 40 s after, docs/metrics.md), so that each turn is measured
/// settled and no two windows overlap.
pub const LEG_TIME: f64 = 60.0;
/// The run lasts the path's length at the commanded speed times this, plus [`END_MARGIN`]:
/// room for a vessel slower than commanded (above about 1.09 m/s CyberShip II cannot hold
/// the speed with |tau_x| <= 5 N).
pub const DURATION_FACTOR: f64 = 1.25;
/// See [`DURATION_FACTOR`], s.
pub const END_MARGIN: f64 = 30.0;

fn round3(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

impl Case {
    /// The length of each leg of the case's path, m: max([`MIN_LEG`], [`LEG_TIME`] x u_d).
    pub fn leg_length(&self) -> f64 {
        MIN_LEG.max(LEG_TIME * self.speed)
    }

    /// The case's scenario: a path of `turns + 1` legs of [`Case::leg_length`] from the
    /// origin, the first due north, each turn of the case's angle, alternately to port and
    /// to starboard (a zig-zag: the path never crosses itself); the commanded speed constant;
    /// the vessel on the first leg at that speed; the rest as the `paper` scenario (tuning,
    /// guidance, the adaptive beta). Way-points are rounded to the millimetre, so that a
    /// libm that differs in the last bit of a cosine gives the same path.
    pub fn scenario(&self, turns: usize) -> Scenario {
        let base = Scenario::builtin("paper").expect("the paper scenario is built in");
        let leg = self.leg_length();
        let turn = self.angle_deg.to_radians();
        let mut heading: f64 = 0.0;
        let mut p = [0.0f64, 0.0];
        let mut waypoints = vec![p];
        for k in 0..=turns {
            if k > 0 {
                heading += if k % 2 == 1 { turn } else { -turn };
            }
            p = [p[0] + leg * heading.cos(), p[1] + leg * heading.sin()];
            waypoints.push([round3(p[0]), round3(p[1])]);
        }
        let length = leg * (turns + 1) as f64;
        let duration = (DURATION_FACTOR * length / self.speed + END_MARGIN).round();
        Scenario {
            name: format!("sweep-case-{}", self.id),
            description: format!(
                "sweep case {}: {} turns of {} deg at {} m/s, {}, {}",
                self.id,
                turns,
                self.angle_deg,
                self.speed,
                self.params.name(),
                self.disturbance_label()
            ),
            duration,
            params: self.params,
            waypoints,
            speed: vec![[0.0, self.speed]],
            initial: Initial {
                u: self.speed,
                ..Initial::default()
            },
            disturbance: self.seed.and_then(|s| self.disturbance.disturbance(s)),
            ..base
        }
    }

    /// "none" or "dist1 seed 3".
    pub fn disturbance_label(&self) -> String {
        match self.seed {
            Some(s) => format!("{} seed {s}", self.disturbance.name()),
            None => self.disturbance.name().into(),
        }
    }
}

/// How a case's run ended (cases.csv's `status`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// Ran its duration.
    Ok,
    /// Ended early: the plant state became non-finite, or the controller refused a
    /// measurement (its metrics are over the rows up to then).
    Failed,
    /// The scenario was refused before it ran (a controller that cannot be set up there).
    Refused,
    /// The run panicked (a bug: the metrics are empty).
    Panicked,
}

impl Status {
    pub const ALL: [Status; 4] = [Status::Ok, Status::Failed, Status::Refused, Status::Panicked];

    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Failed => "failed",
            Status::Refused => "refused",
            Status::Panicked => "panicked",
        }
    }
}

impl Named for Status {
    const ALL: &'static [Self] = &Status::ALL;
    fn name(self) -> &'static str {
        Status::name(self)
    }
}

/// The columns of cases.csv for a spec of `turns` turns.
pub fn header(turns: usize) -> Vec<String> {
    let mut h: Vec<String> = [
        "case",
        "controller",
        "angle_deg",
        "speed",
        "params",
        "disturbance",
        "seed",
        "leg_length",
        "duration",
        "status",
        "failure",
        "ticks",
    ]
    .map(String::from)
    .to_vec();
    h.extend(metric_columns(turns));
    h.push("refused_measurements".into());
    h
}

/// Whether a row of cases.csv (as [`run_case`] writes it) ran as it should (`status` ok).
pub fn row_ok(row: &[String]) -> bool {
    let status = header(0).iter().position(|c| c == "status");
    status
        .and_then(|i| row.get(i))
        .is_some_and(|s| s == Status::Ok.name())
}

/// The cells of a case's conditions: `angle_deg` to `leg_length`.
pub fn conditions(case: &Case) -> Vec<String> {
    vec![
        format!("{}", case.angle_deg),
        format!("{}", case.speed),
        case.params.name().to_string(),
        case.disturbance.name().to_string(),
        case.seed.map_or_else(String::new, |s| s.to_string()),
        format!("{}", case.leg_length()),
    ]
}

/// Whether a row of cases.csv holds `case`'s conditions (its cells after the case number
/// and the controller): how a merge and a resumed sweep tell a row is the case's.
pub fn row_has_conditions<'a>(row: impl Iterator<Item = &'a str>, case: &Case) -> bool {
    let conditions = conditions(case);
    row.skip(2)
        .take(conditions.len())
        .eq(conditions.iter().map(String::as_str))
}

/// The cells of a case's row before `status`.
fn case_cells(case: &Case, controller: Controller, sc: &Scenario) -> Vec<String> {
    let mut v = vec![case.id.to_string(), controller.name().to_string()];
    v.extend(conditions(case));
    v.push(format!("{}", sc.duration));
    v
}

/// Runs one case with one controller: its row of cases.csv, or `None` if a stop request
/// ended it before its duration (an unfinished case is no row). A refused scenario, a
/// failed run and a panic are rows with their failure.
pub fn run_case(spec: &Spec, case: &Case, controller: Controller, stop: &dyn Stop) -> Option<Vec<String>> {
    run_scenario(&case.scenario(spec.turns), spec.turns, case, controller, stop)
}

/// [`run_case`] on the case's scenario `sc`.
fn run_scenario(
    sc: &Scenario,
    turns: usize,
    case: &Case,
    controller: Controller,
    stop: &dyn Stop,
) -> Option<Vec<String>> {
    let mut row = case_cells(case, controller, sc);
    let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        simulate(
            sc,
            SimOptions {
                method: controller,
                precision: Precision::F64,
                seed: None,
                dump_qp: None,
                trajectory: None,
                keep_rows: true,
                stop,
            },
        )
    }));
    let (status, failure, summary): (Status, String, Option<Summary>) = match ran {
        Err(panic) => {
            let why = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic without a message".into());
            (Status::Panicked, why, None)
        }
        Ok(Err(e)) => (Status::Refused, e.message().to_string(), None),
        Ok(Ok(res)) => {
            if res.stopped.is_some() {
                return None;
            }
            let s = summarize(sc, controller.name(), Precision::F64.name(), &res, false);
            match &s.failure {
                Some(f) => (Status::Failed, f.clone(), Some(s)),
                None => (Status::Ok, String::new(), Some(s)),
            }
        }
    };
    row.push(status.name().into());
    row.push(failure);
    match summary {
        Some(s) => {
            row.push(s.ticks.to_string());
            row.extend(metric_cells(&s, turns));
            row.push(s.refused_measurements.to_string());
        }
        None => {
            let columns = header(turns).len();
            row.resize(columns, String::new());
        }
    }
    Some(row)
}

/// A row of cases.csv read back: what the report and the figures use.
#[derive(Clone, Debug, PartialEq)]
pub struct Record {
    pub case: usize,
    pub controller: String,
    pub angle_deg: f64,
    pub speed: f64,
    pub params: String,
    pub disturbance: String,
    pub seed: Option<u64>,
    pub status: String,
    pub failure: String,
    pub loops: Option<u32>,
    pub path_kept: bool,
    pub waypoints_reached: Option<usize>,
    pub waypoints_total: Option<usize>,
    pub speed_dip_max: Option<f64>,
    pub speed_overshoot_max: Option<f64>,
    pub cross_track_overshoot_max: Option<f64>,
    pub speed_rmse: Option<f64>,
    pub cross_track_rmse: Option<f64>,
    pub qp_iterations_max_heading: Option<u32>,
    pub qp_iterations_max_surge: Option<u32>,
}

impl Record {
    /// The row `r` under header `h`; an error names the column and the row.
    pub fn read(h: &csv::StringRecord, r: &csv::StringRecord, line: usize) -> Result<Self, String> {
        let get = |name: &str| -> Result<&str, String> {
            h.iter()
                .position(|c| c == name)
                .and_then(|i| r.get(i))
                .ok_or_else(|| format!("row {line}: no column `{name}`"))
        };
        fn num<T: std::str::FromStr>(s: &str, name: &str, line: usize) -> Result<Option<T>, String> {
            if s.is_empty() {
                return Ok(None);
            }
            s.parse()
                .map(Some)
                .map_err(|_| format!("row {line}: `{name}` = \"{s}\" is not a number"))
        }
        let need = |name: &str| -> Result<f64, String> {
            num::<f64>(get(name)?, name, line)?.ok_or_else(|| format!("row {line}: `{name}` is empty"))
        };
        Ok(Record {
            case: num(get("case")?, "case", line)?.ok_or_else(|| format!("row {line}: `case` is empty"))?,
            controller: get("controller")?.into(),
            angle_deg: need("angle_deg")?,
            speed: need("speed")?,
            params: get("params")?.into(),
            disturbance: get("disturbance")?.into(),
            seed: num(get("seed")?, "seed", line)?,
            status: get("status")?.into(),
            failure: get("failure")?.into(),
            loops: num(get("loops")?, "loops", line)?,
            path_kept: get("path_kept")? == "1",
            waypoints_reached: num(get("waypoints_reached")?, "waypoints_reached", line)?,
            waypoints_total: num(get("waypoints_total")?, "waypoints_total", line)?,
            speed_dip_max: num(get("speed_dip_max")?, "speed_dip_max", line)?,
            speed_overshoot_max: num(get("speed_overshoot_max")?, "speed_overshoot_max", line)?,
            cross_track_overshoot_max: num(
                get("cross_track_overshoot_max")?,
                "cross_track_overshoot_max",
                line,
            )?,
            speed_rmse: num(get("speed_rmse")?, "speed_rmse", line)?,
            cross_track_rmse: num(get("cross_track_rmse")?, "cross_track_rmse", line)?,
            qp_iterations_max_heading: num(
                get("qp_iterations_max_heading")?,
                "qp_iterations_max_heading",
                line,
            )?,
            qp_iterations_max_surge: num(get("qp_iterations_max_surge")?, "qp_iterations_max_surge", line)?,
        })
    }

    /// The run ended as it should and kept the path.
    pub fn kept(&self) -> bool {
        self.status == Status::Ok.name() && self.path_kept
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::spec::DisturbanceKind;
    use controller::ParamSet;

    fn case() -> Case {
        Case {
            id: 7,
            angle_deg: 60.0,
            speed: 0.8,
            params: ParamSet::Cs2,
            disturbance: DisturbanceKind::None,
            seed: None,
        }
    }

    fn cell<'a>(row: &'a [String], name: &str) -> &'a str {
        let i = header(3).iter().position(|c| c == name).unwrap();
        &row[i]
    }

    #[test]
    fn a_refused_scenario_is_a_row_with_its_failure_and_empty_metrics() {
        let c = case();
        // 4e9 ticks: refused by the scenario's checks before anything runs.
        let sc = Scenario {
            ts: 1e-7,
            ..c.scenario(3)
        };
        let row = run_scenario(&sc, 3, &c, Controller::Mbd, &crate::stop::Never).unwrap();
        assert_eq!(row.len(), header(3).len());
        assert!(!row_ok(&row));
        assert_eq!(cell(&row, "status"), "refused");
        assert!(
            cell(&row, "failure").contains("ticks"),
            "{}",
            cell(&row, "failure")
        );
        assert_eq!(cell(&row, "case"), "7");
        assert_eq!(cell(&row, "loops"), "");
    }

    #[test]
    fn a_run_that_blows_up_is_a_failed_row_with_the_metrics_up_to_then() {
        let c = case();
        // 50 m/s: the cubic surge damping (X_uuu u^2 / (m - X_u') ~ 570 1/s) is far beyond
        // what RK4 at 0.01 s integrates; the state goes non-finite within a tick or two.
        let mut sc = c.scenario(3);
        sc.initial.u = 50.0;
        let row = run_scenario(&sc, 3, &c, Controller::Smpc, &crate::stop::Never).unwrap();
        assert_eq!(row.len(), header(3).len());
        assert_eq!(cell(&row, "status"), "failed", "{}", cell(&row, "failure"));
        assert!(!cell(&row, "failure").is_empty());
        assert!(!cell(&row, "ticks").is_empty() && cell(&row, "path_kept") == "0");
    }

    #[test]
    fn a_generated_path_has_legs_of_its_length_and_room_for_each_turn() {
        let c = Case { speed: 1.2, ..case() };
        let sc = c.scenario(3);
        assert_eq!(sc.waypoints.len(), 5);
        for w in sc.waypoints.windows(2) {
            let l = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
            assert!((l - 72.0).abs() < 0.01, "{l}");
        }
        assert_eq!(c.leg_length(), 72.0);
        assert_eq!(Case { speed: 0.3, ..case() }.leg_length(), MIN_LEG);
        // A leg at the commanded speed outlasts a turn's window (2 s + 40 s).
        assert!(c.leg_length() / c.speed > crate::metrics::TURN_BEFORE + crate::metrics::TURN_AFTER);
        assert_eq!(sc.initial.u, 1.2);
        assert_eq!(sc.speed, vec![[0.0, 1.2]]);
        sc.validate().unwrap();
    }
}
