//! `added_resistance.png`: the added resistance a4 v r + a5 r^2 the plant had against what
//! MBD predicted for that time 1 s and 2.9 s earlier, recovered by running the controller
//! again on the recorded measurements.

use super::draw::*;
use super::{Record, Track};
use controller::controller::PAPER_NPU;
use controller::{ControllerKind, Measurement, NoClock, PaperController, Real};
use controller::{Vessel, VesselParams};
use plant_sim::stepping::Row;
use plant_sim::{PlantError, Precision, Scenario};

/// Prediction leads drawn in the added-resistance figure, in ticks (1 s and the last
/// step of the surge horizon).
pub(crate) const LEADS: [usize; 2] = [10, PAPER_NPU - 1];

/// The label of the MBD run and its plans pc_{k+j|k} recovered by re-running it.
pub(crate) type Prediction<'t> = (&'t str, Vec<[f64; PAPER_NPU]>);

/// The MBD run's label and its re-run predictions, if there is an MBD run.
pub(crate) fn mbd_prediction<'t>(
    sc: &Scenario,
    tracks: &[Track<'t>],
) -> Result<Option<Prediction<'t>>, PlantError> {
    tracks
        .iter()
        .find(|t| t.method == ControllerKind::Mbd)
        .map(|t| -> Result<_, PlantError> { Ok((t.label, predicted_plans(sc, t)?)) })
        .transpose()
}

/// Re-runs the MBD controller on the measurements of `track` and returns, per tick, the
/// added-resistance plan pc_{k+j|k}, j = 0..NPU-1.
pub(crate) fn predicted_plans(sc: &Scenario, track: &Track<'_>) -> Result<Vec<[f64; PAPER_NPU]>, PlantError> {
    match track.precision {
        Precision::F64 => replay_plans::<f64>(sc, track.rows),
        Precision::F32 => replay_plans::<f32>(sc, track.rows),
    }
}

pub(crate) fn replay_plans<T: Real>(
    sc: &Scenario,
    rows: &[Row],
) -> Result<Vec<[f64; PAPER_NPU]>, PlantError> {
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

/// The added resistance: true (from the state) against MBD's predictions made earlier.
pub(crate) fn added_resistance_figure(
    root: &Area<'_>,
    sc: &Scenario,
    tracks: &[Track<'_>],
    prediction: Option<&Prediction<'_>>,
    rec: &mut Record,
) -> FigureResult {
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
            faults: fault_windows(tracks),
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
            faults: fault_windows(tracks),
            note: Some(format!(
                "zoom on the way-point switch at t = {ts:.1} s (the lines of the panel above)"
            )),
            legend: false,
        },
        rec,
    )?;
    Ok(())
}
