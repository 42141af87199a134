//! `cross_track.png`: the cross-track error y_e over time (Fig. 4).

use super::draw::*;
use super::{Record, Track};
use plant_sim::Scenario;

/// Fig. 4: y_e over time.
pub(crate) fn cross_track_figure(
    root: &Area<'_>,
    sc: &Scenario,
    tracks: &[Track<'_>],
    rec: &mut Record,
) -> FigureResult {
    let area = titled(
        root,
        &format!("{}: cross-track error ({})", sc.name, runs_text(tracks)),
    )?;
    let lines = track_lines(tracks, "y_e", |r| r.y_e);
    draw_panel(
        &area,
        &Panel {
            y_desc: "cross-track error y_e (m)",
            x: time_range(tracks),
            lines,
            bounds: vec![],
            marks: &switch_times(tracks),
            faults: fault_windows(tracks),
            note: Some(format!(
                "y_e is measured from the current leg: at a switch ({} m before the way-point) it jumps to the offset from the new leg",
                sc.guidance.switch_distance
            )),
            legend: true,
        },
        rec,
    )
}
