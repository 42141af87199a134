//! QP sequences in the QP export format of docs/formats.md (`plant simulate
//! --dump-qp`): recorded in-process from a closed-loop run, or read from a file.

use controller::ControllerKind;
use plant_sim::{Precision, Scenario, SimOptions};
use serde::Deserialize;
use std::io::BufRead;

/// One QP of the export: minimize 0.5 x'Hx + f'x s.t. lb <= x <= ub, lbA <= A x <= ubA.
#[derive(Clone, Debug, Deserialize)]
pub struct QpRecord {
    /// "heading" or "surge".
    pub controller: String,
    pub tick: usize,
    #[serde(rename = "H")]
    pub h: Vec<Vec<f64>>,
    pub f: Vec<f64>,
    #[serde(rename = "A")]
    pub a: Vec<Vec<f64>>,
    #[serde(rename = "lbA")]
    pub lba: Vec<f64>,
    #[serde(rename = "ubA")]
    pub uba: Vec<f64>,
    pub lb: Vec<f64>,
    pub ub: Vec<f64>,
    /// The solution the controller used in the loop.
    pub x: Vec<f64>,
    pub iterations: u16,
    pub status: String,
    pub solve_ns: u64,
}

impl QpRecord {
    /// Number of variables.
    pub fn n(&self) -> usize {
        self.f.len()
    }

    /// The largest violation of any bound or row by x (0 if feasible).
    pub fn violation(&self, x: &[f64]) -> f64 {
        let mut v = 0.0f64;
        for i in 0..self.n() {
            v = v.max(self.lb[i] - x[i]).max(x[i] - self.ub[i]);
        }
        for (i, row) in self.a.iter().enumerate() {
            let ax: f64 = row.iter().zip(x).map(|(a, b)| a * b).sum();
            v = v.max(self.lba[i] - ax).max(ax - self.uba[i]);
        }
        v
    }

    /// 0.5 x'Hx + f'x.
    pub fn objective(&self, x: &[f64]) -> f64 {
        let mut s = 0.0;
        for i in 0..self.n() {
            let hx: f64 = self.h[i].iter().zip(x).map(|(a, b)| a * b).sum();
            s += x[i] * (0.5 * hx + self.f[i]);
        }
        s
    }

    /// True if A is the cumulative-sum matrix (row i: ones in columns 0..=i).
    pub fn is_cumulative_sum(&self) -> bool {
        self.a.len() <= self.n()
            && self.a.iter().enumerate().all(|(i, row)| {
                row.iter()
                    .enumerate()
                    .all(|(j, v)| *v == if j <= i { 1.0 } else { 0.0 })
            })
    }
}

/// Parses JSON lines of the QP export.
pub fn parse(reader: impl BufRead) -> Result<Vec<QpRecord>, String> {
    let mut out = Vec::new();
    for (i, line) in reader.lines().enumerate() {
        let line = line.map_err(|e| format!("line {}: {e}", i + 1))?;
        if line.trim().is_empty() {
            continue;
        }
        out.push(serde_json::from_str(&line).map_err(|e| format!("line {}: {e}", i + 1))?);
    }
    Ok(out)
}

/// Reads a `--dump-qp` file.
pub fn read_file(path: &str) -> Result<Vec<QpRecord>, String> {
    let f = std::fs::File::open(path).map_err(|e| format!("{path}: {e}"))?;
    parse(std::io::BufReader::new(f)).map_err(|e| format!("{path}: {e}"))
}

/// Runs the scenario closed-loop (f64) with the QP export on and returns every QP, heading
/// and surge interleaved in tick order.
pub fn record(scenario: &Scenario, method: ControllerKind) -> Result<Vec<QpRecord>, String> {
    let mut buf: Vec<u8> = Vec::new();
    plant_sim::simulate(
        scenario,
        SimOptions {
            method,
            precision: Precision::F64,
            dump_qp: Some(&mut buf),
            ..SimOptions::default()
        },
    )
    .map_err(|e| e.to_string())?;
    parse(buf.as_slice())
}

/// For each QP of a sequence: true if it is the first or its H or A differs from the
/// previous one's (a new setup).
pub fn new_matrices(seq: &[QpRecord]) -> Vec<bool> {
    (0..seq.len())
        .map(|i| i == 0 || seq[i].h != seq[i - 1].h || seq[i].a != seq[i - 1].a)
        .collect()
}

/// The QPs of one controller ("heading" or "surge"), in tick order.
pub fn of_controller(qps: &[QpRecord], name: &str) -> Vec<QpRecord> {
    qps.iter().filter(|q| q.controller == name).cloned().collect()
}
