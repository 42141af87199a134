//! `plant replay`: the open-loop plant on a recorded input sequence. Each row's input is
//! held until the next row's t (zero-order hold), the last row for one more interval as
//! long as the one before it; RK4 at 0.01 s; no disturbance.

use crate::error::PlantError;
use crate::sim::Plant;
use controller::{VesselParams, VesselState};
use nalgebra::Vector3;
use std::path::Path;

/// One input row.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InputRow {
    pub t: f64,
    pub tau_x: f64,
    pub tau_z: f64,
}

/// Reads an input CSV with header `t,tau_x,tau_z`; errors name the row (1-based, the
/// header is row 1) and the column.
pub fn read_inputs(path: &Path) -> Result<Vec<InputRow>, PlantError> {
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| PlantError::usage(format!("cannot read {}: {e}", path.display())))?;
    let headers = rdr
        .headers()
        .map_err(|e| PlantError::usage(format!("{}: {e}", path.display())))?
        .clone();
    let want = ["t", "tau_x", "tau_z"];
    if headers.iter().collect::<Vec<_>>() != want {
        return Err(PlantError::usage(format!(
            "{}: the header must be exactly `t,tau_x,tau_z`, got `{}`",
            path.display(),
            headers.iter().collect::<Vec<_>>().join(",")
        )));
    }
    let mut rows: Vec<InputRow> = Vec::new();
    for (i, rec) in rdr.records().enumerate() {
        let line = i + 2;
        let rec = rec.map_err(|e| PlantError::usage(format!("{} row {line}: {e}", path.display())))?;
        let mut vals = [0.0; 3];
        for (j, v) in vals.iter_mut().enumerate() {
            let field = rec.get(j).unwrap_or("");
            *v = field
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    PlantError::usage(format!(
                        "{} row {line}: `{}` = \"{field}\" is not a finite number",
                        path.display(),
                        want[j]
                    ))
                })?;
        }
        let row = InputRow {
            t: vals[0],
            tau_x: vals[1],
            tau_z: vals[2],
        };
        if let Some(prev) = rows.last() {
            if row.t <= prev.t {
                return Err(PlantError::usage(format!(
                    "{} row {line}: t = {} is not after the previous row's t = {}",
                    path.display(),
                    row.t,
                    prev.t
                )));
            }
        }
        rows.push(row);
    }
    if rows.len() < 2 {
        return Err(PlantError::usage(format!(
            "{}: needs at least 2 input rows (the last interval's length comes from the one before)",
            path.display()
        )));
    }
    Ok(rows)
}

/// Replays the inputs from x0: one output state per input row (at the start of its
/// interval) plus the final state.
pub fn replay(
    inputs: &[InputRow],
    x0: VesselState<f64>,
    params: VesselParams<f64>,
) -> Result<Vec<(f64, VesselState<f64>)>, PlantError> {
    let mut plant = Plant::new(params, x0)?;
    let mut out = Vec::with_capacity(inputs.len() + 1);
    for (i, row) in inputs.iter().enumerate() {
        let dt = match inputs.get(i + 1) {
            Some(next) => next.t - row.t,
            None => row.t - inputs[i - 1].t,
        };
        out.push((row.t, plant.state));
        plant.advance(row.tau_x, row.tau_z, Vector3::zeros(), dt);
    }
    let last = inputs[inputs.len() - 1].t + (inputs[inputs.len() - 1].t - inputs[inputs.len() - 2].t);
    out.push((last, plant.state));
    Ok(out)
}

/// Writes the replay output CSV `t,x,y,psi,u,v,r`.
pub fn write_states(path: &Path, states: &[(f64, VesselState<f64>)]) -> Result<(), PlantError> {
    let err = |e: &dyn std::fmt::Display| PlantError::run(format!("cannot write {}: {e}", path.display()));
    let mut w = csv::Writer::from_path(path).map_err(|e| err(&e))?;
    w.write_record(["t", "x", "y", "psi", "u", "v", "r"])
        .map_err(|e| err(&e))?;
    for (t, s) in states {
        w.serialize((t, s.x, s.y, s.psi, s.u, s.v, s.r))
            .map_err(|e| err(&e))?;
    }
    w.flush().map_err(|e| err(&e))
}
