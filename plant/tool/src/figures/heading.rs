//! `heading.png`: each run's heading against its own LOS reference, the heading error,
//! and the steering input tau_z with its bounds (Figs. 5, 6).

use super::draw::*;
use super::{Record, Track};
use controller::real::wrap_angle as wrap;
use plant_sim::Scenario;

/// Figs. 5, 6: psi against psi_d (degrees, unwrapped), the heading error, tau_z and its bounds.
pub(crate) fn heading_figure(
    root: &Area<'_>,
    sc: &Scenario,
    tracks: &[Track<'_>],
    rec: &mut Record,
) -> FigureResult {
    let area = titled(
        root,
        &format!("{}: heading and steering input ({})", sc.name, runs_text(tracks)),
    )?;
    let panels = stack(&area, 3);
    let x = time_range(tracks);
    let marks = switch_times(tracks);
    let n = tracks.len();
    let deg = 180.0 / std::f64::consts::PI;

    let mut heading = Vec::new();
    let mut refs = Vec::new();
    for (i, t) in tracks.iter().enumerate() {
        // psi continuous (unwrapped); psi_d drawn on the branch nearest psi.
        let mut psi = Vec::with_capacity(t.rows.len());
        let mut prev: Option<(f64, f64)> = None;
        for r in t.rows {
            let p = match prev {
                Some((raw, un)) => un + wrap(r.psi - raw),
                None => r.psi,
            };
            prev = Some((r.psi, p));
            psi.push(p);
        }
        let psi_d: Vec<(f64, f64)> = t
            .rows
            .iter()
            .zip(&psi)
            .map(|(r, p)| (r.t, (p + wrap(r.psi_d - r.psi)) * deg))
            .collect();
        let c = color_of(t);
        refs.push(
            Line::new(
                format!("{} psi_d (LOS)", t.label),
                reference_color_of(t),
                2,
                psi_d,
            )
            .dash(reference_dash_of(t)),
        );
        heading.push(Line::new(
            format!("{} psi", t.label),
            c,
            width_of(i, n),
            t.rows.iter().zip(&psi).map(|(r, p)| (r.t, p * deg)).collect(),
        ));
    }
    // The references on top of the headings.
    heading.extend(refs);
    draw_panel(
        &panels[0],
        &Panel {
            y_desc: "heading (deg)",
            x,
            lines: heading,
            bounds: vec![],
            marks: &marks,
            faults: fault_windows(tracks),
            note: None,
            legend: true,
        },
        rec,
    )?;

    let err = track_lines(tracks, "psi_d - psi", |r| wrap(r.psi_d - r.psi) * deg);
    draw_panel(
        &panels[1],
        &Panel {
            y_desc: "heading error (deg)",
            x,
            lines: err,
            bounds: vec![],
            marks: &marks,
            faults: fault_windows(tracks),
            note: None,
            legend: true,
        },
        rec,
    )?;

    let tau = track_lines(tracks, "tau_z", |r| r.tau_z);
    let b = sc.heading.tau_max;
    draw_panel(
        &panels[2],
        &Panel {
            y_desc: "steering tau_z (N m)",
            x,
            lines: tau,
            bounds: vec![(b, format!("bounds ±{b} N m")), (-b, String::new())],
            marks: &marks,
            faults: fault_windows(tracks),
            note: None,
            legend: true,
        },
        rec,
    )?;
    Ok(())
}
