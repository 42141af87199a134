//! `plant replay`: the open-loop plant on a recorded input sequence. Each row's input is
//! held until the next row's t (zero-order hold), the last row for one more interval as
//! long as the one before it; RK4 at 0.01 s; no disturbance.

use crate::error::PlantError;
use crate::vessel::Plant;
use controller::{VesselParams, VesselState};
use nalgebra::Vector3;
use std::path::Path;

/// One input row.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InputRow {
    /// Time the row's input starts, s.
    pub t: f64,
    /// Surge force, N.
    pub tau_x: f64,
    /// Rudder force, N.
    pub tau_z: f64,
    /// The row's line in the file (the header is line 1), for error messages.
    pub line: usize,
}

/// The longest line of an input file, bytes: a row is three numbers (a file without line
/// breaks, `/dev/zero` say, is refused, not read into memory).
pub const MAX_LINE: usize = 4096;
/// The most rows an input file may have (the tick limit of a scenario).
pub const MAX_ROWS: usize = crate::scenario::MAX_TICKS;
/// The longest interval between two rows, s: 10^4 s is 10^6 RK4 steps, seconds of work.
pub const MAX_GAP: f64 = 1.0e4;

/// Reads an input CSV with header `t,tau_x,tau_z`; errors name the row (1-based, the
/// header is row 1) and the column. Lines are read bounded ([`MAX_LINE`], [`MAX_ROWS`]).
pub fn read_inputs(path: &Path) -> Result<Vec<InputRow>, PlantError> {
    use std::io::BufRead;
    let name = path.display();
    let file =
        std::fs::File::open(path).map_err(|e| PlantError::usage(format!("cannot read {name}: {e}")))?;
    let mut reader = std::io::BufReader::new(file);
    let want = ["t", "tau_x", "tau_z"];
    let mut rows: Vec<InputRow> = Vec::new();
    let mut buf = Vec::new();
    for line in 1.. {
        buf.clear();
        let n = std::io::Read::take(&mut reader, MAX_LINE as u64 + 1)
            .read_until(b'\n', &mut buf)
            .map_err(|e| PlantError::usage(format!("{name} row {line}: {e}")))?;
        if n == 0 {
            if line == 1 {
                return Err(PlantError::usage(format!(
                    "{name} is empty: the header `t,tau_x,tau_z` and at least 2 rows are needed"
                )));
            }
            break;
        }
        if buf.len() > MAX_LINE {
            return Err(PlantError::usage(format!(
                "{name} row {line}: longer than {MAX_LINE} bytes (is this an input CSV?)"
            )));
        }
        let text = std::str::from_utf8(&buf)
            .map_err(|_| PlantError::usage(format!("{name} row {line}: not UTF-8 text")))?;
        let text = text.trim_end_matches(['\n', '\r']);
        // A byte-order mark some editors write before the header is not part of it.
        let text = if line == 1 {
            text.trim_start_matches('\u{feff}')
        } else {
            text
        };
        let fields: Vec<&str> = text.split(',').map(str::trim).collect();
        if line == 1 {
            if fields != want {
                return Err(PlantError::usage(format!(
                    "{name}: the header must be exactly `t,tau_x,tau_z`, got `{}`",
                    text.escape_default()
                )));
            }
            continue;
        }
        if text.trim().is_empty() {
            continue;
        }
        if fields.len() != 3 {
            return Err(PlantError::usage(format!(
                "{name} row {line}: needs 3 values t,tau_x,tau_z, got {}",
                fields.len()
            )));
        }
        if rows.len() == MAX_ROWS {
            return Err(PlantError::usage(format!("{name}: more than {MAX_ROWS} rows")));
        }
        let mut vals = [0.0; 3];
        for (j, v) in vals.iter_mut().enumerate() {
            *v = fields[j]
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    PlantError::usage(format!(
                        "{name} row {line}: `{}` = \"{}\" is not a finite number",
                        want[j],
                        fields[j].escape_default()
                    ))
                })?;
        }
        let row = InputRow {
            t: vals[0],
            tau_x: vals[1],
            tau_z: vals[2],
            line,
        };
        if let Some(prev) = rows.last() {
            if row.t <= prev.t {
                return Err(PlantError::usage(format!(
                    "{name} row {line}: t = {} is not after the previous row's t = {}",
                    row.t, prev.t
                )));
            }
            if row.t - prev.t > MAX_GAP {
                return Err(PlantError::usage(format!(
                    "{name} row {line}: t = {} is {:.3e} s after the previous row, more than the limit of {MAX_GAP} s",
                    row.t,
                    row.t - prev.t
                )));
            }
        }
        rows.push(row);
    }
    if rows.len() < 2 {
        return Err(PlantError::usage(format!(
            "{name}: needs at least 2 input rows (the last interval's length comes from the one before)"
        )));
    }
    Ok(rows)
}

/// Replays the inputs from x0: one output state per input row (at the start of its
/// interval) plus the final state. Inputs that drive the state to a non-finite value are
/// refused, naming the row whose interval did it.
pub fn replay(
    inputs: &[InputRow],
    x0: VesselState<f64>,
    params: VesselParams<f64>,
) -> Result<Vec<(f64, VesselState<f64>)>, PlantError> {
    if inputs.len() < 2 {
        return Err(PlantError::usage(
            "a replay needs at least 2 input rows (the last interval's length comes from the one before)",
        ));
    }
    let mut plant = Plant::new(params, x0)?;
    let mut out = Vec::with_capacity(inputs.len() + 1);
    for (i, row) in inputs.iter().enumerate() {
        let dt = match inputs.get(i + 1) {
            Some(next) => next.t - row.t,
            None => row.t - inputs[i - 1].t,
        };
        out.push((row.t, plant.state));
        plant.advance(row.tau_x, row.tau_z, Vector3::zeros(), dt);
        if let Some(why) = crate::vessel::non_finite(&plant.state, row.t + dt) {
            return Err(PlantError::usage(format!(
                "input row {} (t = {}, tau_x = {}, tau_z = {}): {why}",
                row.line, row.t, row.tau_x, row.tau_z
            )));
        }
    }
    let last = inputs[inputs.len() - 1].t + (inputs[inputs.len() - 1].t - inputs[inputs.len() - 2].t);
    out.push((last, plant.state));
    Ok(out)
}

/// Writes the replay output CSV `t,x,y,psi,u,v,r`.
pub fn write_states(path: &Path, states: &[(f64, VesselState<f64>)]) -> Result<(), PlantError> {
    let err = |e: &dyn std::fmt::Display| PlantError::run(format!("cannot write {}: {e}", path.display()));
    // A path that cannot be created is a bad argument (exit 2); a write that fails later
    // (a full disk) is a failed run (exit 1).
    let mut w = csv::Writer::from_path(path)
        .map_err(|e| PlantError::usage(format!("--out: cannot create {}: {e}", path.display())))?;
    w.write_record(["t", "x", "y", "psi", "u", "v", "r"])
        .map_err(|e| err(&e))?;
    for (t, s) in states {
        w.serialize((t, s.x, s.y, s.psi, s.u, s.v, s.r))
            .map_err(|e| err(&e))?;
    }
    w.flush().map_err(|e| err(&e))
}
