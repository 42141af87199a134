//! PNG figures of one run or of an SMPC-against-MBD comparison, drawn with plotters on its
//! bitmap backend with an embedded font (DejaVu Sans, `plant/assets/`), so nothing of the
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

use crate::error::PlantError;
use crate::scenario::Scenario;
use crate::sim::{Precision, Row};
use controller::controller::PAPER_NPU;
use controller::{ControllerKind, Measurement, NoClock, PaperController, Real, Vessel, VesselParams};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::error::Error;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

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

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type DrawResult = Result<(), Box<dyn Error>>;

const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

const SMPC_COLOR: RGBColor = RGBColor(31, 119, 180);
const MBD_COLOR: RGBColor = RGBColor(230, 85, 13);
const COUPLED_COLOR: RGBColor = RGBColor(44, 160, 44);
const REF_COLOR: RGBColor = RGBColor(0, 0, 0);
const MARK_COLOR: RGBColor = RGBColor(150, 150, 150);
const BOUND_COLOR: RGBColor = RGBColor(200, 0, 0);
const TRUE_COLOR: RGBColor = RGBColor(150, 150, 150);
const LEAD1_COLOR: RGBColor = RGBColor(44, 160, 44);
const LEAD2_COLOR: RGBColor = RGBColor(148, 103, 189);

/// Prediction leads drawn in the added-resistance figure, in ticks (1 s and the last
/// step of the surge horizon).
const LEADS: [usize; 2] = [10, PAPER_NPU - 1];

/// Registers the embedded font with plotters (once per process).
pub(crate) fn register_font() -> Result<(), PlantError> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok =
        *DONE.get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok());
    if ok {
        Ok(())
    } else {
        Err(PlantError::run("figures: the embedded font cannot be loaded"))
    }
}

pub(crate) fn font(size: u32) -> TextStyle<'static> {
    (FONT, size).into_font().color(&BLACK)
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
    coord: Cartesian2d<RangedCoordf64, RangedCoordf64>,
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
struct Record {
    lines: Vec<DrawnLine>,
    views: Vec<PlanView>,
}

impl Record {
    fn lines(&mut self, lines: &[Line]) {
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

/// The label of the MBD run and its plans pc_{k+j|k} recovered by re-running it.
type Prediction<'t> = (&'t str, Vec<[f64; PAPER_NPU]>);

/// The MBD run's label and its re-run predictions, if there is an MBD run.
fn mbd_prediction<'t>(sc: &Scenario, tracks: &[Track<'t>]) -> Result<Option<Prediction<'t>>, PlantError> {
    tracks
        .iter()
        .find(|t| t.method == ControllerKind::Mbd)
        .map(|t| -> Result<_, PlantError> { Ok((t.label, predicted_plans(sc, t)?)) })
        .transpose()
}

fn draw(
    root: &Area<'_>,
    fig: &Figure,
    sc: &Scenario,
    tracks: &[Track<'_>],
    prediction: Option<&Prediction<'_>>,
    rec: &mut Record,
) -> DrawResult {
    match fig.file {
        "path.png" => path_figure(root, sc, tracks, rec),
        "surge.png" => surge_figure(root, sc, tracks, rec),
        "cross_track.png" => cross_track_figure(root, sc, tracks, rec),
        "heading.png" => heading_figure(root, sc, tracks, rec),
        "added_resistance.png" => added_resistance_figure(root, sc, tracks, prediction, rec),
        other => Err(format!("no figure {other}").into()),
    }
}

/// Re-runs the MBD controller on the measurements of `track` and returns, per tick, the
/// added-resistance plan pc_{k+j|k}, j = 0..NPU-1.
fn predicted_plans(sc: &Scenario, track: &Track<'_>) -> Result<Vec<[f64; PAPER_NPU]>, PlantError> {
    match track.precision {
        Precision::F64 => replay_plans::<f64>(sc, track.rows),
        Precision::F32 => replay_plans::<f32>(sc, track.rows),
    }
}

fn replay_plans<T: Real>(sc: &Scenario, rows: &[Row]) -> Result<Vec<[f64; PAPER_NPU]>, PlantError> {
    let config = sc
        .controller_config::<T>(ControllerKind::Mbd)
        .map_err(PlantError::usage)?;
    let mut ctl = Box::new(
        PaperController::<T>::new(config)
            .map_err(|e| PlantError::usage(format!("controller configuration: {e:?}")))?,
    );
    let mut plans = Vec::with_capacity(rows.len());
    let mut mismatch = 0usize;
    for r in rows {
        let m = Measurement::of_state(T::of(r.t), [r.x, r.y, r.psi, r.u, r.v, r.r].map(T::of));
        let out = ctl.step(&m, &mut NoClock);
        if out.command.tau_x.as_f64() != r.tau_x || out.command.tau_z.as_f64() != r.tau_z {
            mismatch += 1;
        }
        let mut plan = [0.0; PAPER_NPU];
        for (p, v) in plan.iter_mut().zip(ctl.added_resistance_plan()) {
            *p = v.as_f64();
        }
        plans.push(plan);
    }
    if mismatch > 0 {
        log::warn!(
            "figures: the controller re-run differs from the recorded commands on {mismatch} of {} ticks; the drawn predictions are approximate",
            rows.len()
        );
    }
    Ok(plans)
}

// ---------------------------------------------------------------------------------------
// Building blocks: lines, legends, time-series panels.

/// A polyline with its legend entry.
#[derive(Clone)]
struct Line {
    label: String,
    color: RGBColor,
    width: u32,
    /// Dash pattern, pixels on and off; solid if None.
    dash: Option<(u32, u32)>,
    pts: Vec<(f64, f64)>,
}

impl Line {
    fn new(label: impl Into<String>, color: RGBColor, width: u32, pts: Vec<(f64, f64)>) -> Self {
        Line {
            label: label.into(),
            color,
            width,
            dash: None,
            pts,
        }
    }
    fn dashed(self) -> Self {
        self.dash(LINE_DASH)
    }
    fn dash(mut self, pattern: (u32, u32)) -> Self {
        self.dash = Some(pattern);
        self
    }
}

/// A legend entry: a line sample and its text.
struct Entry {
    label: String,
    color: RGBColor,
    width: u32,
    dash: Option<(u32, u32)>,
    /// A dot instead of a line sample.
    marker: bool,
}

fn entries(lines: &[Line]) -> Vec<Entry> {
    lines
        .iter()
        .filter(|l| !l.label.is_empty())
        .map(|l| Entry {
            label: l.label.clone(),
            color: l.color,
            width: l.width,
            dash: l.dash,
            marker: false,
        })
        .collect()
}

fn mark_entry() -> Entry {
    Entry {
        label: "way-point switch".into(),
        color: MARK_COLOR,
        width: 1,
        dash: Some(MARK_DASH),
        marker: false,
    }
}

/// The dash patterns, pixels on and off: of dashed lines, of the way-point switch marks
/// and of the bounds.
const LINE_DASH: (u32, u32) = (7, 5);
const MARK_DASH: (u32, u32) = (6, 4);
const BOUND_DASH: (u32, u32) = (8, 5);

const LEGEND_ROW: u32 = 24;
const LEGEND_SAMPLE: i32 = 34;
const LEGEND_GAP: i32 = 26;
const LEGEND_FONT: u32 = 15;

/// Lays the legend entries out in rows across `width`; returns the rows of (entry, x).
fn legend_rows<'e>(area: &Area<'_>, items: &'e [Entry], left: i32, width: i32) -> Vec<Vec<(&'e Entry, i32)>> {
    let mut rows: Vec<Vec<(&Entry, i32)>> = vec![Vec::new()];
    let mut x = left;
    for e in items {
        let (tw, _) = area
            .estimate_text_size(&e.label, &font(LEGEND_FONT))
            .unwrap_or((8 * e.label.len() as u32, LEGEND_FONT));
        let w = LEGEND_SAMPLE + 6 + tw as i32;
        if x + w > left + width && x > left {
            rows.push(Vec::new());
            x = left;
        }
        rows.last_mut().expect("a row").push((e, x));
        x += w + LEGEND_GAP;
    }
    rows
}

/// Splits a legend strip off the top of `area`, draws the entries into it and returns the
/// area below. `left` is where the entries start (the plot's left edge).
fn with_legend<'a>(area: &Area<'a>, items: &[Entry], left: i32) -> Result<Area<'a>, Box<dyn Error>> {
    if items.is_empty() {
        return Ok(area.clone());
    }
    let (w, _) = area.dim_in_pixel();
    let rows = legend_rows(area, items, left, w as i32 - left - 10);
    let (strip, rest) = area.split_vertically(LEGEND_ROW * rows.len() as u32 + 4);
    for (i, row) in rows.iter().enumerate() {
        let y = 4 + (i as u32 * LEGEND_ROW + LEGEND_ROW / 2) as i32;
        for (e, x) in row {
            if e.marker {
                strip.draw(&Circle::new((*x + LEGEND_SAMPLE / 2, y), 4, e.color.filled()))?;
            } else {
                // The line's own dash pattern, at least 2 pixels wide.
                let seg = [(*x, y), (*x + LEGEND_SAMPLE, y)];
                stroke(&strip, &seg, e.width.max(2), e.dash, e.color)?;
            }
            strip.draw(&Text::new(
                e.label.clone(),
                (*x + LEGEND_SAMPLE + 6, y - LEGEND_FONT as i32 / 2 - 1),
                font(LEGEND_FONT),
            ))?;
        }
    }
    Ok(rest)
}

const CAPTION_FONT: u32 = 14;
const CAPTION_LINE: u32 = 18;

const Y_LABEL_AREA: u32 = 78;
const X_LABEL_AREA: u32 = 46;

/// min/max over the points of these lines (and extra values), padded by 6 %.
fn padded_range(lines: &[Line], extra: &[f64]) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for v in lines
        .iter()
        .flat_map(|l| l.pts.iter().map(|p| p.1))
        .chain(extra.iter().copied())
        .filter(|v| v.is_finite())
    {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let span = hi - lo;
    let pad = if span > 1e-12 {
        0.06 * span
    } else {
        0.5 * lo.abs().max(1e-3)
    };
    (lo - pad, hi + pad)
}

/// One time-series panel: legend strip, axes with units, switch marks, the lines.
struct Panel<'l> {
    y_desc: &'l str,
    x: (f64, f64),
    lines: Vec<Line>,
    /// Dashed horizontal lines (bounds), drawn across the panel; part of the y range.
    bounds: Vec<(f64, String)>,
    /// Times of the way-point switches.
    marks: &'l [f64],
    /// A line of text under the legend (e.g. what is left out).
    note: Option<String>,
    /// Draw the legend strip (off for a zoom whose lines the panel above names).
    legend: bool,
}

fn draw_panel(area: &Area<'_>, p: &Panel<'_>, rec: &mut Record) -> DrawResult {
    rec.lines(&p.lines);
    let mut items = entries(&p.lines);
    let mut bound_labels: Vec<&str> = Vec::new();
    for (_, label) in &p.bounds {
        if !label.is_empty() && !bound_labels.contains(&label.as_str()) {
            bound_labels.push(label);
            items.push(Entry {
                label: label.clone(),
                color: BOUND_COLOR,
                width: 1,
                dash: Some(BOUND_DASH),
                marker: false,
            });
        }
    }
    let marks: Vec<f64> = p
        .marks
        .iter()
        .copied()
        .filter(|t| *t >= p.x.0 && *t <= p.x.1)
        .collect();
    if !marks.is_empty() {
        items.push(mark_entry());
    }
    if !p.legend {
        items.clear();
    }
    let rest = with_legend(area, &items, Y_LABEL_AREA as i32 + 10)?;
    let rest = match &p.note {
        Some(note) => {
            let (strip, rest) = rest.split_vertically(20);
            strip.draw(&Text::new(
                note.clone(),
                (Y_LABEL_AREA as i32 + 10, 1),
                font(13).color(&RGBColor(90, 90, 90)),
            ))?;
            rest
        }
        None => rest,
    };
    let bound_values: Vec<f64> = p.bounds.iter().map(|b| b.0).collect();
    let y = padded_range(&p.lines, &bound_values);
    let mut chart = ChartBuilder::on(&rest)
        .margin_left(10)
        .margin_right(24)
        .margin_top(6)
        .margin_bottom(4)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA)
        .build_cartesian_2d(p.x.0..p.x.1, y.0..y.1)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(p.y_desc)
        .label_style(font(14))
        .axis_desc_style(font(16))
        .x_label_formatter(&fmt_tick)
        .y_label_formatter(&fmt_tick)
        .max_light_lines(4)
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()?;
    for t in &marks {
        draw_line(
            &mut chart,
            &Line::new("", MARK_COLOR, 1, vec![(*t, y.0), (*t, y.1)]).dash(MARK_DASH),
        )?;
    }
    for (b, _) in &p.bounds {
        draw_line(
            &mut chart,
            &Line::new("", BOUND_COLOR, 1, vec![(p.x.0, *b), (p.x.1, *b)]).dash(BOUND_DASH),
        )?;
    }
    for l in &p.lines {
        draw_line(&mut chart, l)?;
    }
    Ok(())
}

type Chart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// Draws a line of any width as 1-pixel segments stamped with a round brush: plotters'
/// own thick lines are polygons whose joins fly off across the figure where a line turns
/// back on itself (a step drawn at a few points per pixel).
fn draw_line(chart: &mut Chart<'_, '_>, l: &Line) -> DrawResult {
    let plot = chart.plotting_area();
    let base = plot.get_base_pixel();
    let area = plot.strip_coord_spec();
    let mut px: Vec<(i32, i32)> = Vec::with_capacity(l.pts.len());
    for p in &l.pts {
        let c = chart.backend_coord(p);
        let c = (c.0 - base.0, c.1 - base.1);
        if px.last() != Some(&c) {
            px.push(c);
        }
    }
    stroke(&area, &px, l.width, l.dash, l.color)
}

/// Draws the pixel polyline `px` `width` pixels wide with a round brush, solid or dashed.
fn stroke(
    area: &Area<'_>,
    px: &[(i32, i32)],
    width: u32,
    dash: Option<(u32, u32)>,
    color: RGBColor,
) -> DrawResult {
    let segments = pixel_segments(px, dash);
    let style = color.stroke_width(1);
    for (dx, dy) in brush(width) {
        for &(a, b) in &segments {
            area.draw(&PathElement::new(
                vec![(a.0 + dx, a.1 + dy), (b.0 + dx, b.1 + dy)],
                style,
            ))?;
        }
    }
    Ok(())
}

/// The 1-pixel segments that draw the pixel polyline `px`, solid or with the dash pattern
/// `dash` (pixels on, off; continued across the vertices), each from left to right.
///
/// The order matters: the bitmap backend draws a 1-pixel horizontal segment as the pixels
/// from its first end to one past its second, so one drawn from right to left loses its
/// ends, and one a pixel long (a track sailed west at a few points per pixel) vanishes.
fn pixel_segments(px: &[(i32, i32)], dash: Option<(u32, u32)>) -> Vec<((i32, i32), (i32, i32))> {
    let rightward = |a: (i32, i32), b: (i32, i32)| if a.0 <= b.0 { (a, b) } else { (b, a) };
    let Some((on, off)) = dash else {
        if let [p] = px {
            return vec![(*p, *p)];
        }
        return px.windows(2).map(|w| rightward(w[0], w[1])).collect();
    };
    let (on, period) = (on.max(1) as f64, (on.max(1) + off) as f64);
    let mut out = Vec::new();
    // Arc length at the start of the current segment.
    let mut s = 0.0;
    for w in px.windows(2) {
        let (a, b) = ((w[0].0 as f64, w[0].1 as f64), (w[1].0 as f64, w[1].1 as f64));
        let len = (b.0 - a.0).hypot(b.1 - a.1);
        let at = |d: f64| {
            let f = (d - s) / len;
            (
                (a.0 + f * (b.0 - a.0)).round() as i32,
                (a.1 + f * (b.1 - a.1)).round() as i32,
            )
        };
        // The dashes [k period, k period + on) that meet [s, s + len].
        let mut start = (s / period).floor() * period;
        while start < s + len {
            let (lo, hi) = (start.max(s), (start + on).min(s + len));
            if hi > lo {
                out.push(rightward(at(lo), at(hi)));
            }
            start += period;
        }
        s += len;
    }
    out
}

/// The pixel offsets of a round brush of this width.
fn brush(width: u32) -> Vec<(i32, i32)> {
    let w = width.max(1) as i32;
    let lo = -(w - 1) / 2;
    let hi = w / 2;
    let c = (lo + hi) as f64 / 2.0;
    let r2 = (w as f64 / 2.0).powi(2) + 0.25;
    let mut v = Vec::new();
    for dx in lo..=hi {
        for dy in lo..=hi {
            if (dx as f64 - c).powi(2) + (dy as f64 - c).powi(2) <= r2 {
                v.push((dx, dy));
            }
        }
    }
    v
}

/// Tick labels without trailing zeros (and no "-0").
fn fmt_tick(v: &f64) -> String {
    let s = format!("{v:.4}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        &s
    };
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

/// Clips a polyline to the box [x0, x1] x [y0, y1] (Liang-Barsky per segment); returns the
/// pieces inside.
fn clip_polyline(pts: &[(f64, f64)], x: (f64, f64), y: (f64, f64)) -> Vec<Vec<(f64, f64)>> {
    let mut pieces: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        let mut inside = true;
        for (p, q) in [
            (-dx, a.0 - x.0),
            (dx, x.1 - a.0),
            (-dy, a.1 - y.0),
            (dy, y.1 - a.1),
        ] {
            if p == 0.0 {
                if q < 0.0 {
                    inside = false;
                }
            } else {
                let r = q / p;
                if p < 0.0 {
                    t0 = t0.max(r);
                } else {
                    t1 = t1.min(r);
                }
            }
        }
        if !inside || t0 > t1 {
            if cur.len() > 1 {
                pieces.push(std::mem::take(&mut cur));
            }
            cur.clear();
            continue;
        }
        let pa = (a.0 + t0 * dx, a.1 + t0 * dy);
        let pb = (a.0 + t1 * dx, a.1 + t1 * dy);
        if t0 > 0.0 || cur.is_empty() {
            if cur.len() > 1 {
                pieces.push(std::mem::take(&mut cur));
            }
            cur = vec![pa];
        }
        cur.push(pb);
        if t1 < 1.0 {
            pieces.push(std::mem::take(&mut cur));
        }
    }
    if cur.len() > 1 {
        pieces.push(cur);
    }
    pieces
}

/// The title strip of a figure; returns the area below it.
fn titled<'a>(root: &Area<'a>, title: &str) -> Result<Area<'a>, Box<dyn Error>> {
    root.fill(&WHITE)?;
    Ok(root.titled(title, font(21))?)
}

fn color_of(t: &Track<'_>) -> RGBColor {
    match t.method {
        ControllerKind::Smpc => SMPC_COLOR,
        ControllerKind::Mbd => MBD_COLOR,
        ControllerKind::Coupled => COUPLED_COLOR,
    }
}

/// A run's own reference (its LOS psi_d): a darker shade of the run's color, so that it
/// shows on the run's heading line and goes with it.
fn reference_color_of(t: &Track<'_>) -> RGBColor {
    let c = color_of(t);
    let f = |v: u8| (v as f64 * 0.6).round() as u8;
    RGBColor(f(c.0), f(c.1), f(c.2))
}

/// The dash pattern of a run's own reference: long dashes for SMPC, short ones for MBD,
/// dash-dot-like long-short for the coupled MPC, so that they tell apart where they run
/// together.
fn reference_dash_of(t: &Track<'_>) -> (u32, u32) {
    match t.method {
        ControllerKind::Smpc => (10, 4),
        ControllerKind::Mbd => (3, 3),
        ControllerKind::Coupled => (6, 2),
    }
}

/// Earlier runs are drawn wider so a later one on top leaves them visible.
fn width_of(i: usize, n: usize) -> u32 {
    if n > 1 && i + 1 < n {
        3
    } else {
        2
    }
}

fn series(t: &Track<'_>, f: impl Fn(&Row) -> f64) -> Vec<(f64, f64)> {
    t.rows.iter().map(|r| (r.t, f(r))).collect()
}

/// One line per run of the quantity `f` over time, labelled "<run> <name>", in the run's
/// color and width.
fn track_lines(tracks: &[Track<'_>], name: &str, f: impl Fn(&Row) -> f64) -> Vec<Line> {
    let n = tracks.len();
    tracks
        .iter()
        .enumerate()
        .map(|(i, t)| {
            Line::new(
                format!("{} {name}", t.label),
                color_of(t),
                width_of(i, n),
                series(t, &f),
            )
        })
        .collect()
}

fn time_range(tracks: &[Track<'_>]) -> (f64, f64) {
    let end = tracks
        .iter()
        .filter_map(|t| t.rows.last().map(|r| r.t))
        .fold(0.0, f64::max);
    (0.0, end.max(1e-3))
}

/// The way-point switch times of every run, merged (within 1 s) and sorted.
fn switch_times(tracks: &[Track<'_>]) -> Vec<f64> {
    let mut all: Vec<f64> = tracks
        .iter()
        .flat_map(|t| t.rows.windows(2).filter(|w| w[1].leg != w[0].leg).map(|w| w[1].t))
        .collect();
    all.sort_by(f64::total_cmp);
    let mut merged: Vec<f64> = Vec::new();
    for t in all {
        if merged.last().is_none_or(|m| t - m > 1.0) {
            merged.push(t);
        }
    }
    merged
}

fn runs_text(tracks: &[Track<'_>]) -> String {
    tracks.iter().map(|t| t.label).collect::<Vec<_>>().join(" vs ")
}

fn wrap(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    (a + std::f64::consts::PI).rem_euclid(two_pi) - std::f64::consts::PI
}

/// Splits `area` into `n` equal panels stacked vertically.
fn stack<'a>(area: &Area<'a>, n: usize) -> Vec<Area<'a>> {
    area.split_evenly((n, 1))
}

// ---------------------------------------------------------------------------------------
// The figures.

/// Fig. 2: East on the horizontal axis, North on the vertical (NED), one metre the same
/// length on both; the right panel zooms on the turn with the largest cross-track
/// overshoot ([`turn_overshoots`]).
fn path_figure(root: &Area<'_>, sc: &Scenario, tracks: &[Track<'_>], rec: &mut Record) -> DrawResult {
    let area = titled(
        root,
        &format!(
            "{}: path, reference way-points and vessel tracks ({})",
            sc.name,
            runs_text(tracks)
        ),
    )?;
    let n = tracks.len();
    let wp: Vec<(f64, f64)> = sc.waypoints.iter().map(|w| (w[1], w[0])).collect();
    let reference = Line::new("reference path (way-points)", REF_COLOR, 1, wp.clone()).dashed();
    let mut lines = Vec::new();
    for (i, t) in tracks.iter().enumerate() {
        lines.push(Line::new(
            format!("{} track", t.label),
            color_of(t),
            width_of(i, n),
            t.rows.iter().map(|r| (r.y, r.x)).collect(),
        ));
    }
    let mut items = entries(std::slice::from_ref(&reference));
    items.extend(entries(&lines));
    // The reference on top of the tracks: where a track runs on it, it would be hidden.
    lines.push(reference);
    items.push(Entry {
        label: "way-point WPi".into(),
        color: REF_COLOR,
        width: 1,
        dash: None,
        marker: true,
    });
    let rest = with_legend(&area, &items, 70)?;
    let (w, _) = rest.dim_in_pixel();
    let (left, right) = rest.split_horizontally(w * 64 / 100);

    let all: Vec<(f64, f64)> = lines.iter().flat_map(|l| l.pts.iter().copied()).collect();
    let bbox = bounding_box(&all);
    rec.lines(&lines);
    rec.views.push(plan_view(
        &left,
        &lines,
        &wp,
        bbox,
        &["full path".to_string()],
        false,
    )?);

    // Zoom: the turn with the largest overshoot of the new leg, whichever run made it.
    let turns = turn_overshoots(tracks);
    let zoom = turns.iter().max_by(|a, b| {
        let top = |t: &&(usize, Vec<Overshoot>)| t.1.iter().map(|o| o.over).fold(0.0, f64::max);
        top(a).total_cmp(&top(b))
    });
    match zoom {
        Some((turn, runs)) => {
            let mut near: Vec<(f64, f64)> = runs
                .iter()
                .flat_map(|o| {
                    let rows = tracks[o.run].rows;
                    rows.iter()
                        .filter(|r| r.t >= o.switch - 4.0 && r.t <= o.peak.max(o.switch + 10.0) + 8.0)
                        .map(|r| (r.y, r.x))
                })
                .collect();
            if let Some(w) = wp.get(*turn) {
                near.push(*w);
            }
            let caption = zoom_caption(*turn, runs, tracks);
            rec.views.push(plan_view(
                &right,
                &lines,
                &wp,
                bounding_box(&near),
                &caption,
                true,
            )?);
        }
        None => {
            rec.views.push(plan_view(
                &right,
                &lines,
                &wp,
                bbox,
                &["no way-point switch in the run".to_string()],
                true,
            )?);
        }
    }
    Ok(())
}

/// How far one run crossed past the new leg after a switch.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Overshoot {
    /// Index of the run in the tracks.
    run: usize,
    /// Time of the switch and of the largest overshoot, s.
    switch: f64,
    peak: f64,
    /// The largest cross-track distance past the new leg, m (0 if it never crossed).
    over: f64,
}

/// Every turn some run made, in order, with each run's overshoot there. Turn k is the
/// switch onto leg k (from WPk to WPk+1), at WPk. Right after a switch the vessel is off
/// the new leg by the geometry alone (the switch is `switch_distance` before the
/// way-point), so the overshoot is how far it crosses to the other side of the new leg:
/// `cross_track_overshoot_after_turn` of summary.json ([`crate::metrics::cross_track_overshoot`]).
fn turn_overshoots(tracks: &[Track<'_>]) -> Vec<(usize, Vec<Overshoot>)> {
    let mut turns: Vec<(usize, Vec<Overshoot>)> = Vec::new();
    for (run, t) in tracks.iter().enumerate() {
        for k in (1..t.rows.len()).filter(|&k| t.rows[k].leg != t.rows[k - 1].leg) {
            let (leg, switch) = (t.rows[k].leg, t.rows[k].t);
            // The metric of summary.json, so the caption shows the same numbers.
            let (over, peak) = crate::metrics::cross_track_overshoot(t.rows, k);
            let o = Overshoot {
                run,
                switch,
                peak,
                over,
            };
            match turns.iter_mut().find(|(l, _)| *l == leg) {
                Some((_, runs)) => runs.push(o),
                None => turns.push((leg, vec![o])),
            }
        }
    }
    turns.sort_by_key(|(leg, _)| *leg);
    turns
}

/// The zoom's caption: which turn, why this one, and every run's overshoot there.
fn zoom_caption(turn: usize, runs: &[Overshoot], tracks: &[Track<'_>]) -> Vec<String> {
    let (first, last) = runs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), o| {
        (a.min(o.switch), b.max(o.switch))
    });
    let switch = if (last - first).round() == 0.0 {
        format!("t = {first:.0} s")
    } else {
        format!("t = {first:.0}-{last:.0} s")
    };
    let mut lines = vec![
        format!("zoom on turn {turn} at WP{turn} (switch at {switch}),"),
        "the turn of the largest cross-track overshoot".to_string(),
        "past the new leg:".to_string(),
    ];
    for (i, t) in tracks.iter().enumerate() {
        lines.push(match runs.iter().find(|o| o.run == i) {
            Some(o) => format!("{} {:.2} m at t = {:.0} s", t.label, o.over, o.peak),
            None => format!("{}: does not reach WP{turn}", t.label),
        });
    }
    lines
}

fn bounding_box(pts: &[(f64, f64)]) -> (f64, f64, f64, f64) {
    let mut b = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in pts.iter().filter(|p| p.0.is_finite() && p.1.is_finite()) {
        b = (b.0.min(x), b.1.max(x), b.2.min(y), b.3.max(y));
    }
    if !b.0.is_finite() {
        return (-1.0, 1.0, -1.0, 1.0);
    }
    b
}

/// A plan view of the lines in the box (East, North), padded, with equal scales.
fn plan_view(
    area: &Area<'_>,
    lines: &[Line],
    wp: &[(f64, f64)],
    bbox: (f64, f64, f64, f64),
    caption: &[String],
    zoom: bool,
) -> Result<PlanView, Box<dyn Error>> {
    // The caption, a line of text each, centred above the chart.
    let (w, _) = area.dim_in_pixel();
    let (strip, area) = area.split_vertically(CAPTION_LINE * caption.len() as u32 + 6);
    for (i, text) in caption.iter().enumerate() {
        strip.draw(&Text::new(
            text.clone(),
            ((w / 2) as i32, 4 + (i as u32 * CAPTION_LINE) as i32),
            font(CAPTION_FONT).pos(Pos::new(HPos::Center, VPos::Top)),
        ))?;
    }
    let build = |x: (f64, f64), y: (f64, f64)| {
        ChartBuilder::on(&area)
            .margin_left(8)
            .margin_right(20)
            .margin_top(4)
            .margin_bottom(6)
            .x_label_area_size(X_LABEL_AREA)
            .y_label_area_size(62)
            .build_cartesian_2d(x.0..x.1, y.0..y.1)
    };
    // The plotting area's pixel size, from a first build that draws nothing.
    let (pw, ph) = build((0.0, 1.0), (0.0, 1.0))?.plotting_area().dim_in_pixel();
    let (x, y) = equal_aspect(bbox, pw.max(1), ph.max(1), if zoom { 0.15 } else { 0.05 });
    let mut chart = build(x, y)?;
    chart
        .configure_mesh()
        .x_desc("East y (m)")
        .y_desc("North x (m)")
        .x_labels(if zoom { 6 } else { 10 })
        .label_style(font(14))
        .axis_desc_style(font(16))
        .x_label_formatter(&fmt_tick)
        .y_label_formatter(&fmt_tick)
        .max_light_lines(4)
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()?;
    // plotters moves points outside the ranges onto the border; clip the lines instead.
    for l in lines {
        for piece in clip_polyline(&l.pts, x, y) {
            draw_line(
                &mut chart,
                &Line {
                    pts: piece,
                    ..l.clone()
                },
            )?;
        }
    }
    let in_view = |p: &(f64, f64)| p.0 >= x.0 && p.0 <= x.1 && p.1 >= y.0 && p.1 <= y.1;
    chart.draw_series(
        wp.iter()
            .filter(|p| in_view(p))
            .map(|p| Circle::new(*p, 4, REF_COLOR.filled())),
    )?;
    chart.draw_series(
        wp.iter()
            .enumerate()
            .filter(|(_, p)| in_view(p))
            .map(|(i, p)| EmptyElement::at(*p) + Text::new(format!("WP{i}"), (6, 4), font(14))),
    )?;
    Ok(PlanView {
        caption: caption.to_vec(),
        east: x,
        north: y,
        coord: chart.as_coord_spec().clone(),
    })
}

/// Pads the box and widens one side so that one metre is as many pixels on both axes.
fn equal_aspect(b: (f64, f64, f64, f64), pw: u32, ph: u32, pad: f64) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = b;
    let span = (x1 - x0).max(y1 - y0).max(1.0);
    x0 -= pad * span;
    x1 += pad * span;
    y0 -= pad * span;
    y1 += pad * span;
    let s = ((x1 - x0) / pw as f64).max((y1 - y0) / ph as f64);
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let (hx, hy) = (0.5 * s * pw as f64, 0.5 * s * ph as f64);
    ((cx - hx, cx + hx), (cy - hy, cy + hy))
}

/// Ticks left out of the speed error panel after the start and after each command step.
const SETTLE: f64 = 10.0;

/// Fig. 3: u against u_d; u - u_d on a scale that shows the turns; tau_x.
fn surge_figure(root: &Area<'_>, sc: &Scenario, tracks: &[Track<'_>], rec: &mut Record) -> DrawResult {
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

/// Fig. 4: y_e over time.
fn cross_track_figure(root: &Area<'_>, sc: &Scenario, tracks: &[Track<'_>], rec: &mut Record) -> DrawResult {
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
            note: Some(format!(
                "y_e is measured from the current leg: at a switch ({} m before the way-point) it jumps to the offset from the new leg",
                sc.guidance.switch_distance
            )),
            legend: true,
        },
        rec,
    )
}

/// Figs. 5, 6: psi against psi_d (degrees, unwrapped), the heading error, tau_z and its bounds.
fn heading_figure(root: &Area<'_>, sc: &Scenario, tracks: &[Track<'_>], rec: &mut Record) -> DrawResult {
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
            note: None,
            legend: true,
        },
        rec,
    )?;
    Ok(())
}

/// The added resistance: true (from the state) against MBD's predictions made earlier.
fn added_resistance_figure(
    root: &Area<'_>,
    sc: &Scenario,
    tracks: &[Track<'_>],
    prediction: Option<&Prediction<'_>>,
    rec: &mut Record,
) -> DrawResult {
    let area = titled(
        root,
        &if prediction.is_some() {
            format!(
                "{}: added resistance a4 v r + a5 r^2, true against predicted by MBD",
                sc.name
            )
        } else {
            format!(
                "{}: added resistance a4 v r + a5 r^2 the plant had ({})",
                sc.name,
                runs_text(tracks)
            )
        },
    )?;
    let coeffs = Vessel::new(VesselParams::<f64>::named(sc.param_set()))
        .ok_or("singular mass matrix")?
        .surge_coefficients();
    // The run whose states are drawn: the MBD run if there is one.
    let (label, track) = match prediction {
        Some((label, _)) => (
            *label,
            tracks.iter().find(|t| t.label == *label).unwrap_or(&tracks[0]),
        ),
        None => (tracks[0].label, &tracks[0]),
    };
    let rows = track.rows;
    let truth: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| (r.t, coeffs.added_resistance(r.v, r.r)))
        .collect();
    let mut lines = vec![Line::new(
        format!("true, {label} run (a4 = {:.4}, a5 = {:.4})", coeffs.a4, coeffs.a5),
        TRUE_COLOR,
        4,
        truth.clone(),
    )];
    let note;
    if let Some((_, plans)) = prediction {
        lines.push(
            Line::new(
                "pc used at the tick (trajectory.csv pc)",
                REF_COLOR,
                1,
                series(track, |r| r.pc),
            )
            .dashed(),
        );
        for (lead, color) in LEADS.iter().zip([LEAD1_COLOR, LEAD2_COLOR]) {
            let pts: Vec<(f64, f64)> = (*lead..rows.len())
                .map(|k| (rows[k].t, plans[k - lead][*lead]))
                .collect();
            lines.push(Line::new(
                format!("predicted {:.1} s ahead", *lead as f64 * sc.ts),
                color,
                2,
                pts,
            ));
        }
        note = Some(
            "a prediction is drawn at the time it is for; pc used is the plan's first value, from the measured v, r (so it equals the true value)"
                .to_string(),
        );
    } else {
        note = Some(format!(
            "{label} has no added-resistance predictor (pc = 0); only the true value is drawn"
        ));
    }
    let panels = stack(&area, 2);
    let marks = switch_times(tracks);
    draw_panel(
        &panels[0],
        &Panel {
            y_desc: "added resistance (m/s^2)",
            x: time_range(tracks),
            lines: lines.clone(),
            bounds: vec![],
            marks: &marks,
            note,
            legend: true,
        },
        rec,
    )?;
    // Zoom on the turn with the largest |true| value.
    let peak = truth
        .iter()
        .copied()
        .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
        .map_or(0.0, |p| p.0);
    let ts = marks.iter().copied().rfind(|&m| m <= peak + 1.0).unwrap_or(peak);
    let x = ((ts - 3.0).max(0.0), (ts + 22.0).min(time_range(tracks).1));
    let zoomed: Vec<Line> = lines
        .into_iter()
        .map(|mut l| {
            l.pts.retain(|p| p.0 >= x.0 && p.0 <= x.1);
            l
        })
        .collect();
    draw_panel(
        &panels[1],
        &Panel {
            y_desc: "added resistance (m/s^2)",
            x,
            lines: zoomed,
            bounds: vec![],
            marks: &marks,
            note: Some(format!(
                "zoom on the way-point switch at t = {ts:.1} s (the lines of the panel above)"
            )),
            legend: false,
        },
        rec,
    )?;
    Ok(())
}

#[cfg(test)]
mod unit {
    use super::*;

    #[test]
    fn clipping_keeps_the_inside_and_cuts_at_the_border() {
        let (x, y) = ((0.0, 10.0), (0.0, 10.0));
        // Inside: unchanged.
        let p = vec![(1.0, 1.0), (5.0, 5.0), (9.0, 1.0)];
        assert_eq!(clip_polyline(&p, x, y), vec![p.clone()]);
        // Out and back in: two pieces, cut exactly on the border (no point moved onto it
        // from elsewhere, which is what plotters does with points out of range).
        let p = vec![(5.0, 5.0), (15.0, 5.0), (15.0, 8.0), (5.0, 8.0)];
        assert_eq!(
            clip_polyline(&p, x, y),
            vec![vec![(5.0, 5.0), (10.0, 5.0)], vec![(10.0, 8.0), (5.0, 8.0)]]
        );
        // Crossing the box without a vertex in it.
        let p = vec![(-5.0, 5.0), (15.0, 5.0)];
        assert_eq!(clip_polyline(&p, x, y), vec![vec![(0.0, 5.0), (10.0, 5.0)]]);
        // Entirely outside.
        assert!(clip_polyline(&[(20.0, 20.0), (30.0, 25.0)], x, y).is_empty());
    }

    #[test]
    fn segments_handed_to_the_backend_run_left_to_right_in_every_direction() {
        // A polyline one pixel a step in each of the eight directions, then the same
        // directions ten pixels a step.
        let dirs = [
            (1, 0),
            (1, 1),
            (0, 1),
            (-1, 1),
            (-1, 0),
            (-1, -1),
            (0, -1),
            (1, -1),
        ];
        for step in [1, 10] {
            let mut px = vec![(0, 0)];
            for (dx, dy) in dirs {
                for _ in 0..24 {
                    let p = *px.last().unwrap();
                    px.push((p.0 + step * dx, p.1 + step * dy));
                }
            }
            let length: f64 = px
                .windows(2)
                .map(|w| ((w[1].0 - w[0].0) as f64).hypot((w[1].1 - w[0].1) as f64))
                .sum();
            // Solid: one segment per step, in either orientation the step's pixels.
            let solid = pixel_segments(&px, None);
            assert_eq!(solid.len(), px.len() - 1);
            for (w, (a, b)) in px.windows(2).zip(&solid) {
                assert!(a.0 <= b.0, "{a:?} -> {b:?}");
                assert!((*a, *b) == (w[0], w[1]) || (*a, *b) == (w[1], w[0]));
            }
            // Dashed: left to right too, 7 of every 12 pixels drawn, in every direction.
            let dashed = pixel_segments(&px, Some((7, 5)));
            assert!(dashed.iter().all(|(a, b)| a.0 <= b.0), "{dashed:?}");
            let on: f64 = dashed
                .iter()
                .map(|(a, b)| ((b.0 - a.0) as f64).hypot((b.1 - a.1) as f64))
                .sum();
            let want = length * 7.0 / 12.0;
            assert!(
                (on - want).abs() < 0.1 * want,
                "step {step}: {on} of {length} drawn"
            );
        }
        assert_eq!(pixel_segments(&[(3, 4)], None), vec![((3, 4), (3, 4))]);
        assert!(pixel_segments(&[], None).is_empty());
    }

    #[test]
    fn equal_aspect_gives_one_scale_and_contains_the_box() {
        for (b, pw, ph) in [
            ((0.0, 213.0, 0.0, 75.0), 520u32, 430u32),
            ((0.0, 10.0, 0.0, 100.0), 300, 450),
            ((5.0, 5.0, 2.0, 2.0), 100, 100),
        ] {
            let ((x0, x1), (y0, y1)) = equal_aspect(b, pw, ph, 0.05);
            let (sx, sy) = ((x1 - x0) / pw as f64, (y1 - y0) / ph as f64);
            assert!((sx - sy).abs() <= 1e-12 * sx.max(sy), "{sx} {sy}");
            assert!(x0 <= b.0 && x1 >= b.1 && y0 <= b.2 && y1 >= b.3);
        }
    }

    #[test]
    fn ticks_and_brushes() {
        assert_eq!(fmt_tick(&50.0), "50");
        assert_eq!(fmt_tick(&-0.000001), "0");
        assert_eq!(fmt_tick(&0.015), "0.015");
        assert_eq!(fmt_tick(&-2.5), "-2.5");
        assert_eq!(brush(1), vec![(0, 0)]);
        assert_eq!(brush(2).len(), 4);
        assert!(brush(3).contains(&(0, 0)) && brush(3).len() >= 5);
    }
}
