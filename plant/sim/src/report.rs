//! The SMPC-against-MBD comparison of `plant compare`: `table.md` (for reading) and
//! `table.csv` (for tools: one value per cell, a column per turn), and the one-line verdict
//! of a run that `simulate` prints.

use crate::metrics::Summary;

/// A per-turn metric: its column stem and how to read it off a summary.
type PerTurn = (&'static str, fn(&Summary) -> &[f64]);

/// The per-turn metrics, in table order.
const PER_TURN: [PerTurn; 3] = [
    ("speed_dip", |s| &s.speed_dip_per_turn),
    ("speed_overshoot", |s| &s.speed_overshoot_per_turn),
    ("cross_track_overshoot", |s| &s.cross_track_overshoot_after_turn),
];

/// A cell of the CSV: a number, or empty when the value does not exist (a turn the run did
/// not reach, an RMS of a run shorter than its window).
fn cell(v: Option<f64>) -> String {
    v.map_or_else(String::new, |x| format!("{x}"))
}

fn opt4(v: Option<f64>) -> String {
    v.map_or_else(|| "n/a".into(), |x| format!("{x:.4}"))
}

fn list4(v: &[f64]) -> String {
    if v.is_empty() {
        return "-".into();
    }
    v.iter()
        .map(|x| format!("{x:.4}"))
        .collect::<Vec<_>>()
        .join(" / ")
}

/// The way-points reached, with the loops and whether the path was kept, in words.
pub fn path_verdict(s: &Summary) -> String {
    let mut v = format!("{} of {} way-points", s.waypoints_reached, s.waypoints_total);
    if s.loops > 0 {
        v += &format!(
            ", {} loop{} (the path was not kept)",
            s.loops,
            if s.loops == 1 { "" } else { "s" }
        );
    } else if !s.path_kept {
        v += " (the path was not kept)";
    }
    v
}

/// The comparison of the summaries `runs` (label, summary) of one scenario as Markdown.
pub fn comparison_markdown(scenario: &str, runs: &[(&str, &Summary)]) -> String {
    type Getter = fn(&Summary) -> String;
    let rows: [(&str, Getter); 17] = [
        ("way-points reached", |s| {
            format!("{} of {}", s.waypoints_reached, s.waypoints_total)
        }),
        ("loops (full turns beyond the path's)", |s| s.loops.to_string()),
        ("path kept", |s| if s.path_kept { "yes" } else { "no" }.into()),
        ("speed dip per turn (m/s)", |s| list4(&s.speed_dip_per_turn)),
        ("speed dip max (m/s)", |s| format!("{:.4}", s.speed_dip_max)),
        ("speed overshoot per turn (m/s)", |s| {
            list4(&s.speed_overshoot_per_turn)
        }),
        ("speed overshoot max (m/s)", |s| {
            format!("{:.4}", s.speed_overshoot_max)
        }),
        ("speed RMS (m/s)", |s| opt4(s.speed_rmse)),
        ("cross-track RMS (m)", |s| opt4(s.cross_track_rmse)),
        ("cross-track overshoot per turn (m)", |s| {
            list4(&s.cross_track_overshoot_after_turn)
        }),
        ("cross-track final (m)", |s| format!("{:.4}", s.cross_track_final)),
        ("heading RMS (rad)", |s| opt4(s.heading_rmse)),
        ("constraint violations", |s| s.constraint_violations.to_string()),
        ("QP iterations max (heading/surge)", |s| {
            format!("{}/{}", s.qp_iterations_max.heading, s.qp_iterations_max.surge)
        }),
        ("QP fallbacks", |s| s.qp_fallbacks.to_string()),
        ("QP budget exits", |s| s.budget_exits.to_string()),
        ("ended early", |s| {
            s.failure.clone().unwrap_or_else(|| "no".into())
        }),
    ];
    let labels: Vec<&str> = runs.iter().map(|r| r.0).collect();
    let mut md = format!(
        "### {scenario}: {}\n\n| metric | {} |\n|---|{}\n",
        labels.join(" against "),
        labels.join(" | "),
        "---|".repeat(runs.len())
    );
    for (name, get) in rows {
        let cells: Vec<String> = runs.iter().map(|r| get(r.1)).collect();
        md += &format!("| {name} | {} |\n", cells.join(" | "));
    }
    md
}

/// The comparison as CSV: one row per run, one number per cell; per-turn metrics get a
/// column per turn (`speed_dip_turn1`, ...), as many as the run with the most turns has,
/// empty where a run has fewer.
pub fn comparison_csv(runs: &[(&str, &Summary)]) -> String {
    let turns = runs.iter().map(|r| r.1.turn_times.len()).max().unwrap_or(0);
    let mut header = vec!["controller".to_string()];
    header.extend(metric_columns(turns));
    let mut csv = header.join(",") + "\n";
    for (label, s) in runs {
        let mut row = vec![label.to_string()];
        row.extend(metric_cells(s, turns));
        csv += &(row.join(",") + "\n");
    }
    csv
}

/// The metric columns of a run in the CSV tables (`plant compare`'s table.csv, `plant
/// sweep`'s cases.csv), per-turn metrics with `turns` columns each and their maximum.
pub fn metric_columns(turns: usize) -> Vec<String> {
    let mut header: Vec<String> = ["waypoints_reached", "waypoints_total", "loops", "path_kept"]
        .map(String::from)
        .to_vec();
    for (stem, _) in PER_TURN {
        header.extend((1..=turns).map(|i| format!("{stem}_turn{i}")));
        header.push(format!("{stem}_max"));
    }
    header.extend(
        [
            "speed_rmse",
            "cross_track_rmse",
            "cross_track_final",
            "heading_rmse",
            "constraint_violations",
            "qp_iterations_max_heading",
            "qp_iterations_max_surge",
            "qp_fallbacks",
            "budget_exits",
        ]
        .map(String::from),
    );
    header
}

/// The cells of [`metric_columns`] for one run: a number per cell, empty where a value
/// does not exist (a turn the run did not reach, an RMS of a run shorter than its window).
pub fn metric_cells(s: &Summary, turns: usize) -> Vec<String> {
    let mut row = vec![
        s.waypoints_reached.to_string(),
        s.waypoints_total.to_string(),
        s.loops.to_string(),
        u8::from(s.path_kept).to_string(),
    ];
    for (_, get) in PER_TURN {
        let v = get(s);
        row.extend((0..turns).map(|i| cell(v.get(i).copied())));
        row.push(cell(Some(v.iter().copied().fold(0.0, f64::max))));
    }
    row.extend([
        cell(s.speed_rmse),
        cell(s.cross_track_rmse),
        cell(Some(s.cross_track_final)),
        cell(s.heading_rmse),
        s.constraint_violations.to_string(),
        s.qp_iterations_max.heading.to_string(),
        s.qp_iterations_max.surge.to_string(),
        s.qp_fallbacks.to_string(),
        s.budget_exits.to_string(),
    ]);
    row
}

/// One run of the results tables: its scenario, its controller and its summary.
pub struct ResultRow<'a> {
    pub scenario: &'a str,
    pub controller: controller::ControllerKind,
    pub summary: &'a Summary,
}

/// Bold when `flag`: a path not kept stands out in the tables.
fn bold(v: String, flag: bool) -> String {
    if flag {
        format!("**{v}**")
    } else {
        v
    }
}

/// The full results table of docs/results.md: a row per scenario and controller, the
/// per-turn values of each turn (`plant compare --all` writes it as `results.md`).
pub fn results_table(rows: &[ResultRow<'_>]) -> String {
    let mut md = String::from(
        "| scenario | controller | way-points | loops | speed dip per turn (m/s) | speed overshoot per turn (m/s) | speed RMS | y_e RMS (m) | y_e overshoot per turn (m) | y_e final (m) | violations | QP iter max (heading/surge) |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let s = r.summary;
        let iters = if r.controller == controller::ControllerKind::Coupled {
            format!("{} (one QP)", s.qp_iterations_max.heading)
        } else {
            format!("{} / {}", s.qp_iterations_max.heading, s.qp_iterations_max.surge)
        };
        md += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.4} | {} | {} |\n",
            r.scenario,
            r.controller.label(),
            bold(
                format!("{} of {}", s.waypoints_reached, s.waypoints_total),
                s.waypoints_reached < s.waypoints_total
            ),
            bold(s.loops.to_string(), s.loops > 0),
            list4(&s.speed_dip_per_turn),
            list4(&s.speed_overshoot_per_turn),
            opt4(s.speed_rmse),
            s.cross_track_rmse
                .map_or_else(|| "n/a".into(), |v| format!("{v:.3}")),
            s.cross_track_overshoot_after_turn
                .iter()
                .map(|x| format!("{x:.3}"))
                .collect::<Vec<_>>()
                .join(" / "),
            s.cross_track_final,
            s.constraint_violations,
            iters
        );
    }
    md
}

/// The headline table of the README: a row per scenario, SMPC / MBD / coupled in each cell
/// (way-points, the largest speed dip, speed overshoot and cross-track overshoot over the
/// turns). `rows` holds each scenario's runs in [`ControllerKind::ALL`] order.
///
/// [`ControllerKind::ALL`]: controller::ControllerKind::ALL
pub fn headline_table(rows: &[ResultRow<'_>], params: impl Fn(&str) -> &'static str) -> String {
    let mut md = String::from(
        "| scenario | Iz | way-points | speed dip max (m/s) | speed overshoot max (m/s) | cross-track overshoot max (m) |\n\
         |---|---|---|---|---|---|\n",
    );
    let n = controller::ControllerKind::ALL.len();
    for runs in rows.chunks(n) {
        let cells = |f: &dyn Fn(&Summary) -> String| {
            runs.iter().map(|r| f(r.summary)).collect::<Vec<_>>().join(" / ")
        };
        md += &format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            runs[0].scenario,
            params(runs[0].scenario),
            cells(&|s| bold(s.waypoints_reached.to_string(), !s.path_kept)),
            cells(&|s| format!("{:.4}", s.speed_dip_max)),
            cells(&|s| format!("{:.4}", s.speed_overshoot_max)),
            cells(&|s| format!("{:.2}", s.cross_track_overshoot_max)),
        );
    }
    md
}
