//! `surge.png`: surge speed against the command, the speed error, and the surge force
//! tau_x, with the way-point switch times marked (Fig. 3).

use super::draw::*;
use super::{Record, Track};
use plant_sim::Scenario;

/// Ticks left out of the speed error panel after the start and after each command step.
pub(crate) const SETTLE: f64 = 10.0;

/// Fig. 3: u against u_d; u - u_d on a scale that shows the turns; tau_x.
pub(crate) fn surge_figure(
    root: &Area<'_>,
    sc: &Scenario,
    tracks: &[Track<'_>],
    rec: &mut Record,
) -> FigureResult {
    let area = titled(
        root,
        &format!("{}: surge speed and surge force ({})", sc.name, runs_text(tracks)),
    )?;
    let panels = stack(&area, 3);
    let x = time_range(tracks);
    let marks = switch_times(tracks);
    let n = tracks.len();

    let mut speed = Vec::new();
    for (i, t) in tracks.iter().enumerate() {
        speed.push(Line::new(
            format!("{} u", t.label),
            color_of(t),
            width_of(i, n),
            series(t, |r| r.u),
        ));
    }
    speed.push(Line::new("command u_d", REF_COLOR, 1, series(&tracks[0], |r| r.u_d)).dashed());
    draw_panel(
        &panels[0],
        &Panel {
            y_desc: "surge speed u (m/s)",
            x,
            lines: speed,
            bounds: vec![],
            marks: &marks,
            faults: fault_windows(tracks),
            note: None,
            legend: true,
        },
        rec,
    )?;

    // Speed error, leaving out the start-up and the settling after each step of u_d
    // (tenths of a m/s there, against hundredths in the turns).
    let steps: Vec<f64> = std::iter::once(0.0)
        .chain(
            tracks[0]
                .rows
                .windows(2)
                .filter(|w| w[1].u_d != w[0].u_d)
                .map(|w| w[1].t),
        )
        .collect();
    let settling = |t: f64| steps.iter().any(|&s| t >= s && t < s + SETTLE);
    let mut err = Vec::new();
    for (i, t) in tracks.iter().enumerate() {
        // Gaps where left out: one line per kept stretch, the first carrying the label.
        let mut first = true;
        let mut cur: Vec<(f64, f64)> = Vec::new();
        let mut flush = |cur: &mut Vec<(f64, f64)>, first: &mut bool| {
            if cur.len() > 1 {
                let label = if *first {
                    format!("{} u - u_d", t.label)
                } else {
                    String::new()
                };
                err.push(Line::new(label, color_of(t), width_of(i, n), std::mem::take(cur)));
                *first = false;
            }
            cur.clear();
        };
        for r in t.rows {
            if settling(r.t) {
                flush(&mut cur, &mut first);
            } else {
                cur.push((r.t, r.u - r.u_d));
            }
        }
        flush(&mut cur, &mut first);
    }
    draw_panel(
        &panels[1],
        &Panel {
            y_desc: "speed error u - u_d (m/s)",
            x,
            lines: err,
            bounds: vec![],
            marks: &marks,
            faults: fault_windows(tracks),
            note: Some(format!(
                "not drawn: the first {SETTLE:.0} s and {SETTLE:.0} s after each step of u_d (start-up, |u - u_d| up to tenths of a m/s)"
            )),
            legend: true,
        },
        rec,
    )?;

    let tau = track_lines(tracks, "tau_x", |r| r.tau_x);
    // The bounds are drawn where the force comes near them; otherwise they would squash
    // the data, and a note gives them.
    let b = sc.surge.tau_max;
    let near = tracks
        .iter()
        .flat_map(|t| t.rows.iter())
        .any(|r| r.tau_x.abs() > 0.8 * b);
    draw_panel(
        &panels[2],
        &Panel {
            y_desc: "surge force tau_x (N)",
            x,
            lines: tau,
            bounds: if near {
                vec![(b, format!("bounds ±{b} N")), (-b, String::new())]
            } else {
                vec![]
            },
            marks: &marks,
            faults: fault_windows(tracks),
            note: (!near).then(|| {
                format!(
                    "bounds |tau_x| ≤ {b} N, |Δtau_x| ≤ {} N per tick (not reached; not drawn)",
                    sc.surge.dtau_max
                )
            }),
            legend: true,
        },
        rec,
    )?;
    Ok(())
}
