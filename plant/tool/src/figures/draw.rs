//! The drawing shared by every figure: the embedded font, the colors, lines and their
//! legends, time-series panels with their marks and bounds, the clipping and dashing of
//! polylines, and the small helpers over the tracks.

use super::{Record, Track};
use controller::ControllerKind;
use plant_sim::stepping::Row;
use plant_sim::PlantError;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::error::Error;
use std::sync::OnceLock;

pub(crate) type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
pub(crate) type FigureResult = Result<(), Box<dyn Error>>;

pub(crate) const FONT: &str = "sans-serif";
pub(crate) static FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

pub(crate) const SMPC_COLOR: RGBColor = RGBColor(31, 119, 180);
pub(crate) const MBD_COLOR: RGBColor = RGBColor(230, 85, 13);
pub(crate) const COUPLED_COLOR: RGBColor = RGBColor(44, 160, 44);
pub(crate) const REF_COLOR: RGBColor = RGBColor(0, 0, 0);
pub(crate) const MARK_COLOR: RGBColor = RGBColor(150, 150, 150);
pub(crate) const BOUND_COLOR: RGBColor = RGBColor(200, 0, 0);
pub(crate) const TRUE_COLOR: RGBColor = RGBColor(150, 150, 150);
pub(crate) const LEAD1_COLOR: RGBColor = RGBColor(44, 160, 44);
pub(crate) const LEAD2_COLOR: RGBColor = RGBColor(148, 103, 189);
/// The shading of a fault's window (a light orange under everything else).
pub(crate) const FAULT_COLOR: RGBColor = RGBColor(253, 226, 196);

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

/// A polyline with its legend entry.
#[derive(Clone)]
pub(crate) struct Line {
    pub(crate) label: String,
    pub(crate) color: RGBColor,
    pub(crate) width: u32,
    /// Dash pattern, pixels on and off; solid if None.
    pub(crate) dash: Option<(u32, u32)>,
    pub(crate) pts: Vec<(f64, f64)>,
}

impl Line {
    pub(crate) fn new(label: impl Into<String>, color: RGBColor, width: u32, pts: Vec<(f64, f64)>) -> Self {
        Line {
            label: label.into(),
            color,
            width,
            dash: None,
            pts,
        }
    }
    pub(crate) fn dashed(self) -> Self {
        self.dash(LINE_DASH)
    }
    pub(crate) fn dash(mut self, pattern: (u32, u32)) -> Self {
        self.dash = Some(pattern);
        self
    }
}

/// A legend entry: a line sample and its text.
pub(crate) struct Entry {
    pub(crate) label: String,
    pub(crate) color: RGBColor,
    pub(crate) width: u32,
    pub(crate) dash: Option<(u32, u32)>,
    /// A dot instead of a line sample.
    pub(crate) marker: bool,
}

pub(crate) fn entries(lines: &[Line]) -> Vec<Entry> {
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

pub(crate) fn mark_entry() -> Entry {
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
pub(crate) const LINE_DASH: (u32, u32) = (7, 5);
pub(crate) const MARK_DASH: (u32, u32) = (6, 4);
pub(crate) const BOUND_DASH: (u32, u32) = (8, 5);

pub(crate) const LEGEND_ROW: u32 = 24;
pub(crate) const LEGEND_SAMPLE: i32 = 34;
pub(crate) const LEGEND_GAP: i32 = 26;
pub(crate) const LEGEND_FONT: u32 = 15;

/// Lays the legend entries out in rows across `width`; returns the rows of (entry, x).
pub(crate) fn legend_rows<'e>(
    area: &Area<'_>,
    items: &'e [Entry],
    left: i32,
    width: i32,
) -> Vec<Vec<(&'e Entry, i32)>> {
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
pub(crate) fn with_legend<'a>(
    area: &Area<'a>,
    items: &[Entry],
    left: i32,
) -> Result<Area<'a>, Box<dyn Error>> {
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

pub(crate) const CAPTION_FONT: u32 = 14;
pub(crate) const CAPTION_LINE: u32 = 18;

pub(crate) const Y_LABEL_AREA: u32 = 78;
pub(crate) const X_LABEL_AREA: u32 = 46;

/// min/max over the points of these lines (and extra values), padded by 6 %.
pub(crate) fn padded_range(lines: &[Line], extra: &[f64]) -> (f64, f64) {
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
pub(crate) struct Panel<'l> {
    pub(crate) y_desc: &'l str,
    pub(crate) x: (f64, f64),
    pub(crate) lines: Vec<Line>,
    /// Dashed horizontal lines (bounds), drawn across the panel; part of the y range.
    pub(crate) bounds: Vec<(f64, String)>,
    /// Times of the way-point switches.
    pub(crate) marks: &'l [f64],
    /// The windows [from, to] s in which a scheduled fault was active, shaded.
    pub(crate) faults: Vec<(f64, f64)>,
    /// A line of text under the legend (e.g. what is left out).
    pub(crate) note: Option<String>,
    /// Draw the legend strip (off for a zoom whose lines the panel above names).
    pub(crate) legend: bool,
}

pub(crate) fn draw_panel(area: &Area<'_>, p: &Panel<'_>, rec: &mut Record) -> FigureResult {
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
    if !p.faults.is_empty() {
        items.push(Entry {
            label: "fault active".into(),
            color: FAULT_COLOR,
            width: 8,
            dash: None,
            marker: false,
        });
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
    for (a, b) in &p.faults {
        chart.draw_series(std::iter::once(Rectangle::new(
            [(a.max(p.x.0), y.0), (b.min(p.x.1), y.1)],
            FAULT_COLOR.filled(),
        )))?;
    }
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

pub(crate) type Chart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// Draws a line of any width as 1-pixel segments stamped with a round brush: plotters'
/// own thick lines are polygons whose joins fly off across the figure where a line turns
/// back on itself (a step drawn at a few points per pixel).
pub(crate) fn draw_line(chart: &mut Chart<'_, '_>, l: &Line) -> FigureResult {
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
pub(crate) fn stroke(
    area: &Area<'_>,
    px: &[(i32, i32)],
    width: u32,
    dash: Option<(u32, u32)>,
    color: RGBColor,
) -> FigureResult {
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
pub(crate) fn pixel_segments(px: &[(i32, i32)], dash: Option<(u32, u32)>) -> Vec<((i32, i32), (i32, i32))> {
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
pub(crate) fn brush(width: u32) -> Vec<(i32, i32)> {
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
pub(crate) fn fmt_tick(v: &f64) -> String {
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
pub(crate) fn clip_polyline(pts: &[(f64, f64)], x: (f64, f64), y: (f64, f64)) -> Vec<Vec<(f64, f64)>> {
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
pub(crate) fn titled<'a>(root: &Area<'a>, title: &str) -> Result<Area<'a>, Box<dyn Error>> {
    root.fill(&WHITE)?;
    Ok(root.titled(title, font(21))?)
}

pub(crate) fn color_of(t: &Track<'_>) -> RGBColor {
    match t.method {
        ControllerKind::Smpc => SMPC_COLOR,
        ControllerKind::Mbd => MBD_COLOR,
        ControllerKind::Coupled => COUPLED_COLOR,
    }
}

/// A run's own reference (its LOS psi_d): a darker shade of the run's color, so that it
/// shows on the run's heading line and goes with it.
pub(crate) fn reference_color_of(t: &Track<'_>) -> RGBColor {
    let c = color_of(t);
    let f = |v: u8| (v as f64 * 0.6).round() as u8;
    RGBColor(f(c.0), f(c.1), f(c.2))
}

/// The dash pattern of a run's own reference: long dashes for SMPC, short ones for MBD,
/// dash-dot-like long-short for the coupled MPC, so that they tell apart where they run
/// together.
pub(crate) fn reference_dash_of(t: &Track<'_>) -> (u32, u32) {
    match t.method {
        ControllerKind::Smpc => (10, 4),
        ControllerKind::Mbd => (3, 3),
        ControllerKind::Coupled => (6, 2),
    }
}

/// Earlier runs are drawn wider so a later one on top leaves them visible.
pub(crate) fn width_of(i: usize, n: usize) -> u32 {
    if n > 1 && i + 1 < n {
        3
    } else {
        2
    }
}

pub(crate) fn series(t: &Track<'_>, f: impl Fn(&Row) -> f64) -> Vec<(f64, f64)> {
    t.rows.iter().map(|r| (r.t, f(r))).collect()
}

/// One line per run of the quantity `f` over time, labelled "<run> <name>", in the run's
/// color and width.
pub(crate) fn track_lines(tracks: &[Track<'_>], name: &str, f: impl Fn(&Row) -> f64) -> Vec<Line> {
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

pub(crate) fn time_range(tracks: &[Track<'_>]) -> (f64, f64) {
    let end = tracks
        .iter()
        .filter_map(|t| t.rows.last().map(|r| r.t))
        .fold(0.0, f64::max);
    (0.0, end.max(1e-3))
}

/// The way-point switch times of every run, merged (within 1 s) and sorted.
pub(crate) fn switch_times(tracks: &[Track<'_>]) -> Vec<f64> {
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

/// The windows in which any scheduled fault was active in any run (trajectory.csv's
/// `faults` column), each [its first tick's t, its last tick's t + Ts].
pub(crate) fn fault_windows(tracks: &[Track<'_>]) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    for t in tracks {
        let ts = t.rows.get(1).map_or(0.1, |r| r.t) - t.rows.first().map_or(0.0, |r| r.t);
        let mut open: Option<f64> = None;
        for r in t.rows {
            match (r.faults != 0, open) {
                (true, None) => open = Some(r.t),
                (false, Some(a)) => {
                    out.push((a, r.t));
                    open = None;
                }
                _ => {}
            }
        }
        if let (Some(a), Some(last)) = (open, t.rows.last()) {
            out.push((a, last.t + ts));
        }
    }
    out
}

pub(crate) fn runs_text(tracks: &[Track<'_>]) -> String {
    tracks.iter().map(|t| t.label).collect::<Vec<_>>().join(" vs ")
}

/// Splits `area` into `n` equal panels stacked vertically.
pub(crate) fn stack<'a>(area: &Area<'a>, n: usize) -> Vec<Area<'a>> {
    area.split_evenly((n, 1))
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
