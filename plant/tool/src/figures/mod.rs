//! PNG figures of one run or of an SMPC-against-MBD comparison, drawn with plotters on its
//! bitmap backend with an embedded font (DejaVu Sans, `plant/tool/assets/`), so nothing of the
//! system (fontconfig, freetype) is needed at build or run time.
//!
//! The figures ([`FIGURES`]), each with a title, axes with units and a legend in a strip of
//! its own above the data (so it never hides any):
//! - `path.png`: the reference way-point path and the vessel tracks, equal aspect, with a
//!   zoom on the turn of the largest cross-track overshoot past the new leg, its caption
//!   naming the turn and every run's overshoot there (the paper's Fig. 2);
//! - `surge.png`: surge speed against the command, the speed error, and the surge force
//!   tau_x, with the way-point switch times marked (Fig. 3);
//! - `cross_track.png`: the cross-track error y_e over time (Fig. 4);
//! - `heading.png`: each run's heading against its own LOS reference psi_d (a darker shade
//!   of the run's color, a dash pattern of its own), the heading error, and the steering
//!   input tau_z with its bounds (Figs. 5, 6);
//! - `added_resistance.png`: the added resistance a4 v r + a5 r^2 the plant had (from the
//!   true state) against what MBD predicted for that time 1 s and 2.9 s (the end of the surge
//!   horizon) earlier, over the run and zoomed on the largest turn. The `pc` column of
//!   trajectory.csv is the j = 0 term of the prediction, computed from the measured v, r,
//!   so it equals the true value by construction; the predictions j > 0 come from rolling
//!   the heading plan through the linear heading model, and they are recovered here by
//!   running the controller again on the recorded measurements (the controller is
//!   deterministic, so it makes exactly the decisions of the run; checked against the
//!   recorded commands).
//!
//! One file per figure (`path.rs`, `surge.rs`, `cross_track.rs`, `heading.rs`,
//! `added_resistance.rs`) over the shared drawing of `draw.rs`.

mod added_resistance;
mod cross_track;
mod draw;
mod heading;
mod path;
mod surge;

pub(crate) use draw::{font, register_font};

use added_resistance::{added_resistance_figure, mbd_prediction, Prediction};
use controller::ControllerKind;
use cross_track::cross_track_figure;
use draw::{Area, FigureResult, Line};
use heading::heading_figure;
use path::path_figure;
use plant_sim::stepping::Row;
use plant_sim::{PlantError, Precision, Scenario};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use surge::surge_figure;

/// One figure file: its name, pixel size and what it shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Figure {
    pub file: &'static str,
    pub width: u32,
    pub height: u32,
    pub what: &'static str,
}

/// Every figure `write_figures` draws, in order.
pub const FIGURES: [Figure; 5] = [
    Figure {
        file: "path.png",
        width: 1000,
        height: 600,
        what: "reference way-point path and vessel tracks (Fig. 2)",
    },
    Figure {
        file: "surge.png",
        width: 1000,
        height: 900,
        what: "surge speed against the command, speed error, surge force tau_x (Fig. 3)",
    },
    Figure {
        file: "cross_track.png",
        width: 1000,
        height: 500,
        what: "cross-track error y_e (Fig. 4)",
    },
    Figure {
        file: "heading.png",
        width: 1000,
        height: 900,
        what: "heading against the LOS reference, heading error, steering input tau_z with its bounds (Figs. 5, 6)",
    },
    Figure {
        file: "added_resistance.png",
        width: 1000,
        height: 700,
        what: "added resistance predicted by MBD against the true a4 v r + a5 r^2",
    },
];

/// One run to draw.
#[derive(Clone, Copy)]
pub struct Track<'a> {
    /// "SMPC" or "MBD" (legend text).
    pub label: &'a str,
    pub rows: &'a [Row],
    pub method: ControllerKind,
    /// The controller's float type (for re-running it to recover the MBD prediction).
    pub precision: Precision,
}

/// Draws every figure of [`FIGURES`] for these runs into `dir`; returns the files written.
pub fn write_figures(sc: &Scenario, tracks: &[Track<'_>], dir: &Path) -> Result<Vec<PathBuf>, PlantError> {
    check_runs(tracks)?;
    let prediction = mbd_prediction(sc, tracks)?;
    let mut written = Vec::new();
    for fig in &FIGURES {
        let path = dir.join(fig.file);
        let drawn = {
            let root = BitMapBackend::new(&path, (fig.width, fig.height)).into_drawing_area();
            let mut rec = Record::default();
            draw(&root, fig, sc, tracks, prediction.as_ref(), &mut rec)
                .and_then(|()| root.present().map_err(Into::into))
        };
        drawn.map_err(|e| PlantError::run(format!("cannot draw {}: {e}", path.display())))?;
        written.push(path);
    }
    Ok(written)
}

/// One figure drawn in memory instead of into a file, with what was drawn where.
pub struct Drawn {
    pub width: u32,
    pub height: u32,
    /// The pixels, RGB, row by row from the top left.
    pub rgb: Vec<u8>,
    /// The lines of every panel, in drawing order.
    pub lines: Vec<DrawnLine>,
    /// The plan views of `path.png` (the full path, then the zoom); empty for the others.
    pub views: Vec<PlanView>,
}

impl Drawn {
    /// The color of the pixel at (x, y) from the top left, if inside the figure.
    pub fn pixel(&self, x: i32, y: i32) -> Option<(u8, u8, u8)> {
        if x < 0 || y < 0 || x >= self.width as i32 || y >= self.height as i32 {
            return None;
        }
        let i = 3 * (y as usize * self.width as usize + x as usize);
        Some((self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]))
    }
}

/// A line as a panel drew it: legend text (empty when it has no entry), color, width in
/// pixels and dash pattern (pixels on, off).
#[derive(Clone, Debug, PartialEq)]
pub struct DrawnLine {
    pub label: String,
    pub color: (u8, u8, u8),
    pub width: u32,
    pub dash: Option<(u32, u32)>,
    /// The points (data coordinates: (t, value), or (East, North) in the plan views).
    pub pts: Vec<(f64, f64)>,
}

/// One plan view of the path figure: its caption and where it puts a point.
#[derive(Clone)]
pub struct PlanView {
    /// The caption, one string per text line.
    pub caption: Vec<String>,
    /// The East (horizontal) and North (vertical) ranges shown, m.
    pub east: (f64, f64),
    pub north: (f64, f64),
    pub(crate) coord: Cartesian2d<RangedCoordf64, RangedCoordf64>,
}

impl PlanView {
    /// The pixel (from the figure's top left) where the point (East, North) is drawn;
    /// None when it is outside the view.
    pub fn pixel(&self, east: f64, north: f64) -> Option<(i32, i32)> {
        let inside =
            (self.east.0..=self.east.1).contains(&east) && (self.north.0..=self.north.1).contains(&north);
        inside.then(|| self.coord.translate(&(east, north)))
    }
}

/// Draws one figure of [`FIGURES`] for these runs in memory.
pub fn draw_figure(fig: &Figure, sc: &Scenario, tracks: &[Track<'_>]) -> Result<Drawn, PlantError> {
    check_runs(tracks)?;
    let prediction = if fig.file == "added_resistance.png" {
        mbd_prediction(sc, tracks)?
    } else {
        None
    };
    let mut rgb = vec![0u8; 3 * fig.width as usize * fig.height as usize];
    let mut rec = Record::default();
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (fig.width, fig.height)).into_drawing_area();
        draw(&root, fig, sc, tracks, prediction.as_ref(), &mut rec)
            .and_then(|()| root.present().map_err(Into::into))
            .map_err(|e| PlantError::run(format!("cannot draw {}: {e}", fig.file)))?;
    }
    Ok(Drawn {
        width: fig.width,
        height: fig.height,
        rgb,
        lines: rec.lines,
        views: rec.views,
    })
}

/// What the figure functions drew (for [`draw_figure`]).
#[derive(Default)]
pub(crate) struct Record {
    pub(crate) lines: Vec<DrawnLine>,
    pub(crate) views: Vec<PlanView>,
}

impl Record {
    pub(crate) fn lines(&mut self, lines: &[Line]) {
        self.lines.extend(lines.iter().map(|l| DrawnLine {
            label: l.label.clone(),
            color: (l.color.0, l.color.1, l.color.2),
            width: l.width,
            dash: l.dash,
            pts: l.pts.clone(),
        }));
    }
}

fn check_runs(tracks: &[Track<'_>]) -> Result<(), PlantError> {
    register_font()?;
    if tracks.is_empty() || tracks.iter().any(|t| t.rows.is_empty()) {
        return Err(PlantError::run("figures: a run without any tick"));
    }
    Ok(())
}

fn draw(
    root: &Area<'_>,
    fig: &Figure,
    sc: &Scenario,
    tracks: &[Track<'_>],
    prediction: Option<&Prediction<'_>>,
    rec: &mut Record,
) -> FigureResult {
    match fig.file {
        "path.png" => path_figure(root, sc, tracks, rec),
        "surge.png" => surge_figure(root, sc, tracks, rec),
        "cross_track.png" => cross_track_figure(root, sc, tracks, rec),
        "heading.png" => heading_figure(root, sc, tracks, rec),
        "added_resistance.png" => added_resistance_figure(root, sc, tracks, prediction, rec),
        other => Err(format!("no figure {other}").into()),
    }
}
