//! The figures of a sweep (PNG, plotters' bitmap backend, the embedded font of
//! crate::figures), drawn from cases.csv's rows:
//! - `relative-PARAMS.png`, per parameter set: for each controller other than SMPC, its
//!   speed dip and its speed overshoot relative to SMPC's (median over the seeds, %) over
//!   turn angle x commanded speed, a column per disturbance;
//! - `path-lost.png`: per parameter set and controller, the share of the runs of each
//!   angle x speed cell that lost the path (or did not end ok).

use super::cases::Record;
use super::report::{Metric, NoValue, Study};
use super::spec::Spec;
use super::REFERENCE;
use crate::figures::{font, register_font};
use controller::ParamSet;
use plant_sim::PlantError;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::error::Error;
use std::path::{Path, PathBuf};

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type FigureResult = Result<(), Box<dyn Error>>;

/// The path-lost map's file.
pub const PATH_LOST: &str = "path-lost.png";

/// The relative figure of parameter set `params`.
pub fn relative_file(params: &str) -> String {
    format!("relative-{params}.png")
}

/// Every file name a sweep may draw (for removing an earlier sweep's).
pub fn all_files() -> Vec<String> {
    let mut v: Vec<String> = ParamSet::ALL.iter().map(|p| relative_file(p.name())).collect();
    v.push(PATH_LOST.into());
    v
}

const PANEL_W: u32 = 560;
const PANEL_H: u32 = 380;
const TITLE_H: u32 = 40;
const KEY_H: u32 = 44;
/// The relative values at which a cell's colour is full, %.
const REL_CLAMP: f64 = 100.0;
const SMALLER: RGBColor = RGBColor(33, 102, 172);
const LARGER: RGBColor = RGBColor(178, 24, 43);
const LOST: RGBColor = RGBColor(120, 120, 120);
const NA: RGBColor = RGBColor(225, 225, 225);
const LOST_FULL: RGBColor = RGBColor(165, 15, 21);
/// Only the reference lost the path: the other controller kept it.
const REFERENCE_LOST: RGBColor = RGBColor(35, 139, 69);

fn mix(to: RGBColor, t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let c = |a: u8| (255.0 + (f64::from(a) - 255.0) * t).round() as u8;
    RGBColor(c(to.0), c(to.1), c(to.2))
}

/// The colour of a relative value: blue smaller than the reference's, red larger, full at
/// +-[`REL_CLAMP`].
fn relative_color(v: f64) -> RGBColor {
    mix(if v < 0.0 { SMALLER } else { LARGER }, v.abs() / REL_CLAMP)
}

/// Draws the sweep's figures into `dir`; returns the files written.
pub fn write(spec: &Spec, records: &[Record], dir: &Path) -> Result<Vec<PathBuf>, PlantError> {
    register_font()?;
    let st = Study::new(spec, records);
    let mut files = Vec::new();
    let fail = |p: &Path, e: Box<dyn Error>| PlantError::run(format!("cannot draw {}: {e}", p.display()));
    let others = st.others();
    if !others.is_empty() {
        for params in spec.params.iter().map(|p| p.name()) {
            let path = dir.join(relative_file(params));
            let rows = (others.len() * Metric::ALL.len()) as u32;
            let cols = spec.disturbances.len() as u32;
            let size = (PANEL_W * cols, PANEL_H * rows + TITLE_H + KEY_H);
            {
                let root = BitMapBackend::new(&path, size).into_drawing_area();
                relative_figure(&root, &st, params, &others).map_err(|e| fail(&path, e))?;
                root.present().map_err(|e| fail(&path, Box::new(e)))?;
            }
            files.push(path);
        }
    }
    let path = dir.join(PATH_LOST);
    {
        let cols = st.controllers.len() as u32;
        let rows = spec.params.len() as u32;
        let root =
            BitMapBackend::new(&path, (PANEL_W * cols, PANEL_H * rows + TITLE_H + KEY_H)).into_drawing_area();
        lost_figure(&root, &st).map_err(|e| fail(&path, e))?;
        root.present().map_err(|e| fail(&path, Box::new(e)))?;
    }
    files.push(path);
    Ok(files)
}

/// The title strip, a key line under it, and the rest for the panels.
fn frame<'a>(root: &Area<'a>, title: &str, key: &str) -> Result<Area<'a>, Box<dyn Error>> {
    root.fill(&WHITE)?;
    let (top, body) = root.split_vertically(TITLE_H + KEY_H);
    top.draw(&Text::new(title.to_string(), (12, 8), font(21)))?;
    for (i, line) in key.lines().enumerate() {
        top.draw(&Text::new(
            line.to_string(),
            (12, TITLE_H as i32 - 4 + 20 * i as i32),
            font(14).color(&RGBColor(70, 70, 70)),
        ))?;
    }
    Ok(body)
}

fn relative_figure(root: &Area<'_>, st: &Study<'_>, params: &str, others: &[&str]) -> FigureResult {
    let body = frame(
        root,
        &format!("Sweep {}, {params}: speed dip and overshoot relative to {}", st.spec.name, REFERENCE.to_uppercase()),
        &format!(
            "Median over the seeds of 100 (x - x_{REFERENCE}) / x_{REFERENCE}, %, where both kept the path: blue smaller, red larger (full at +-{REL_CLAMP:.0} %).\nDark grey \"lost\": every run of the cell lost the path; green \"{REFERENCE} lost\": only {REFERENCE} did (dark red: only the other); light grey \"n/a\": {REFERENCE}'s value below 0.1 mm/s."
        ),
    )?;
    let panels = body.split_evenly((others.len() * Metric::ALL.len(), st.spec.disturbances.len()));
    let mut i = 0;
    for other in others {
        for metric in Metric::ALL {
            for d in &st.spec.disturbances {
                let name = d.name();
                let map = st.relative_map(other, params, metric, |r| r.disturbance == name);
                let title = format!("{} {} vs {REFERENCE}, disturbance {name}", other, metric.label());
                heat_panel(&panels[i], &title, st, &|a, s| {
                    let c = map[a][s];
                    let color = match c.no_value() {
                        None => relative_color(c.median.unwrap_or(0.0)),
                        Some(NoValue::Empty) => return None,
                        Some(NoValue::ReferenceLost) => REFERENCE_LOST,
                        Some(NoValue::OtherLost) => LOST_FULL,
                        Some(NoValue::Lost) => LOST,
                        Some(NoValue::Floor) => NA,
                    };
                    Some((color, c.text(other, "")))
                })?;
                i += 1;
            }
        }
    }
    Ok(())
}

fn lost_figure(root: &Area<'_>, st: &Study<'_>) -> FigureResult {
    let body = frame(
        root,
        &format!("Sweep {}: runs that lost the path", st.spec.name),
        "Per cell: runs that lost the path (a loop, or a way-point not reached) or did not end ok,\nof the cell's runs over disturbances and seeds; white none, dark red all.",
    )?;
    let panels = body.split_evenly((st.spec.params.len(), st.controllers.len()));
    let mut i = 0;
    for params in st.spec.params.iter().map(|p| p.name()) {
        for c in &st.controllers {
            let map = st.lost_map(c, params);
            heat_panel(&panels[i], &format!("{c}, {params}"), st, &|a, s| {
                let (lost, n) = map[a][s];
                (n > 0).then(|| (mix(LOST_FULL, lost as f64 / n as f64), format!("{lost}/{n}")))
            })?;
            i += 1;
        }
    }
    Ok(())
}

fn axis_label(values: &[f64], v: f64) -> String {
    let i = v.round();
    if (v - i).abs() > 1e-6 || i < 0.0 || i as usize >= values.len() {
        return String::new();
    }
    let s = format!("{:.2}", values[i as usize]);
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// One heatmap over angle x speed: `cell` gives each cell's colour and text (`None`: no
/// case there).
fn heat_panel(
    area: &Area<'_>,
    title: &str,
    st: &Study<'_>,
    cell: &dyn Fn(usize, usize) -> Option<(RGBColor, String)>,
) -> FigureResult {
    let (angles, speeds) = (&st.axes.angles, &st.axes.speeds);
    let (na, ns) = (angles.len(), speeds.len());
    let mut chart = ChartBuilder::on(area)
        .caption(title, font(16))
        .margin(10)
        .x_label_area_size(44)
        .y_label_area_size(60)
        .build_cartesian_2d(-0.5f64..(na as f64 - 0.5), -0.5f64..(ns as f64 - 0.5))?;
    let xl = |v: &f64| axis_label(angles, *v);
    let yl = |v: &f64| axis_label(speeds, *v);
    let binned = if st.axes.binned() { " (bin centre)" } else { "" };
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(na.max(2) * 2 + 1)
        .y_labels(ns.max(2) * 2 + 1)
        .x_label_formatter(&xl)
        .y_label_formatter(&yl)
        .x_desc(format!("turn angle (deg){binned}"))
        .y_desc(format!("commanded speed (m/s){binned}"))
        .label_style(font(13))
        .axis_desc_style(font(14))
        .draw()?;
    let text_size = if na > 8 { 11 } else { 13 };
    for a in 0..na {
        for s in 0..ns {
            let Some((color, text)) = cell(a, s) else { continue };
            let (x, y) = (a as f64, s as f64);
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                color.filled(),
            )))?;
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                WHITE.stroke_width(1),
            )))?;
            let dark = u32::from(color.0) + u32::from(color.1) + u32::from(color.2) < 400;
            let style = font(text_size)
                .color(if dark { &WHITE } else { &BLACK })
                .pos(Pos::new(HPos::Center, VPos::Center));
            chart.draw_series(std::iter::once(Text::new(text, (x, y), style)))?;
        }
    }
    Ok(())
}
