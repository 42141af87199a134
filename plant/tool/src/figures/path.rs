//! `path.png`: the reference way-point path and the vessel tracks, equal aspect, with a
//! zoom on the turn of the largest cross-track overshoot past the new leg (Fig. 2).

use super::draw::*;
use super::{PlanView, Record, Track};
use plant_sim::Scenario;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::error::Error;

/// Fig. 2: East on the horizontal axis, North on the vertical (NED), one metre the same
/// length on both; the right panel zooms on the turn with the largest cross-track
/// overshoot ([`turn_overshoots`]).
pub(crate) fn path_figure(
    root: &Area<'_>,
    sc: &Scenario,
    tracks: &[Track<'_>],
    rec: &mut Record,
) -> FigureResult {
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
pub(crate) struct Overshoot {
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
/// `cross_track_overshoot_after_turn` of summary.json ([`plant_sim::metrics::cross_track_overshoot`]).
pub(crate) fn turn_overshoots(tracks: &[Track<'_>]) -> Vec<(usize, Vec<Overshoot>)> {
    let mut turns: Vec<(usize, Vec<Overshoot>)> = Vec::new();
    for (run, t) in tracks.iter().enumerate() {
        for k in (1..t.rows.len()).filter(|&k| t.rows[k].leg != t.rows[k - 1].leg) {
            let (leg, switch) = (t.rows[k].leg, t.rows[k].t);
            // The metric of summary.json, so the caption shows the same numbers.
            let (over, peak) = plant_sim::metrics::cross_track_overshoot(t.rows, k);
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
pub(crate) fn zoom_caption(turn: usize, runs: &[Overshoot], tracks: &[Track<'_>]) -> Vec<String> {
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

pub(crate) fn bounding_box(pts: &[(f64, f64)]) -> (f64, f64, f64, f64) {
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
pub(crate) fn plan_view(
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
pub(crate) fn equal_aspect(b: (f64, f64, f64, f64), pw: u32, ph: u32, pad: f64) -> ((f64, f64), (f64, f64)) {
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

#[cfg(test)]
mod unit {
    use super::*;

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
}
