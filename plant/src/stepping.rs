//! The one stepping loop of a run, in-process (`plant simulate`) or over a link (`plant
//! hil`): state out, command back, integrate Ts, a row to trajectory.csv. What differs is
//! behind [`ControlPort`]: the in-process port calls the controller; the hil port sends the
//! state over a link and supervises the answer (pacing, deadlines, faults).
//!
//! Rows are streamed to trajectory.csv as the run goes (buffered by the csv writer), so a
//! killed plant loses at most the last buffer; a SIGINT/SIGTERM stops the loop at the next
//! tick boundary with every row so far.

use crate::error::PlantError;
use crate::scenario::Scenario;
use crate::sim::{non_finite, Plant, Row, TRAJECTORY_HEADER};
use controller::VesselState;
use serde::Serialize;
use shm_bridge::signals::{signal_name, StopFlag};
use std::fs::File;
use std::path::{Path, PathBuf};

/// What the controller made of one tick, as trajectory.csv logs it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TickTelemetry {
    pub psi_d: f64,
    pub u_d: f64,
    pub y_e: f64,
    pub leg: usize,
    pub pc: f64,
    pub qp_iter_heading: u16,
    pub qp_iter_surge: u16,
}

/// One tick's exchange with the controller.
#[derive(Clone, Debug, Default)]
pub struct Exchange {
    /// The command applied over the tick [tau_x, tau_z]; `None`: a stop request came while
    /// waiting for it, and the tick is not run.
    pub command: Option<(f64, f64)>,
    pub telemetry: TickTelemetry,
    /// The run ends after this tick's row (a controller fault with `--on-fault stop`): why.
    pub end_after: Option<String>,
}

/// The controller as the loop sees it.
pub trait ControlPort {
    /// The command for state `state` at tick k (time t).
    fn exchange(
        &mut self,
        k: usize,
        t: f64,
        state: &VesselState<f64>,
        stop: &StopFlag,
    ) -> Result<Exchange, PlantError>;
}

/// A stop request that ended the run: `"stopped": {"signal": "SIGINT", "tick": k}` in
/// summary.json (k: the first tick not run).
#[derive(Clone, Debug, Serialize, PartialEq, Eq)]
pub struct Stopped {
    pub signal: String,
    pub tick: usize,
    #[serde(skip)]
    pub signo: i32,
}

/// How the loop ended.
#[derive(Clone, Debug, Default)]
pub struct LoopEnd {
    /// Ticks run (rows written).
    pub ticks: usize,
    pub final_state: VesselState<f64>,
    /// Why the run ended before its duration, if a failure ended it.
    pub failure: Option<String>,
    pub stopped: Option<Stopped>,
}

/// Where the rows go: trajectory.csv, streamed (or nowhere), and memory for the metrics and
/// figures (or not: a soak keeps nothing per tick).
pub struct RowSink {
    file: Option<(PathBuf, csv::Writer<File>)>,
    keep: bool,
    rows: Vec<Row>,
    progress: Option<indicatif::ProgressBar>,
}

impl RowSink {
    /// Rows to `path` (header written now) if given, and kept in memory if `keep`.
    pub fn new(path: Option<&Path>, keep: bool) -> Result<Self, PlantError> {
        let file = match path {
            Some(p) => {
                let mut w = csv::WriterBuilder::new()
                    .has_headers(false)
                    .from_path(p)
                    .map_err(|e| PlantError::run(format!("cannot write {}: {e}", p.display())))?;
                w.write_record(TRAJECTORY_HEADER.split(','))
                    .map_err(|e| PlantError::run(format!("cannot write {}: {e}", p.display())))?;
                Some((p.to_path_buf(), w))
            }
            None => None,
        };
        Ok(RowSink {
            file,
            keep,
            rows: Vec::new(),
            progress: None,
        })
    }

    /// Advances `bar` by one per row (a progress bar on a terminal).
    pub fn with_progress(mut self, bar: &indicatif::ProgressBar) -> Self {
        self.progress = Some(bar.clone());
        self
    }

    /// One row (shortest round-trip float formatting: the same run gives the same bytes).
    pub fn push(&mut self, r: Row) -> Result<(), PlantError> {
        if let Some((p, w)) = &mut self.file {
            w.serialize(r)
                .map_err(|e| PlantError::run(format!("cannot write {}: {e}", p.display())))?;
        }
        if self.keep {
            self.rows.push(r);
        }
        if let Some(b) = &self.progress {
            b.inc(1);
        }
        Ok(())
    }

    /// Flushes the file; the kept rows.
    pub fn finish(mut self) -> Result<Vec<Row>, PlantError> {
        if let Some((p, w)) = &mut self.file {
            w.flush()
                .map_err(|e| PlantError::run(format!("cannot write {}: {e}", p.display())))?;
        }
        Ok(self.rows)
    }
}

/// Runs `scenario` against `port`: for each tick, the state out and the command back, a
/// row, then the plant integrates Ts with the command held (RK4 at 0.01 s) and the seeded
/// disturbance. Ends at the duration, on a failure (the row of the failing tick written), or
/// at the first tick boundary after a stop request.
pub fn run_loop(
    scenario: &Scenario,
    seed: Option<u64>,
    port: &mut dyn ControlPort,
    sink: &mut RowSink,
    stop: &StopFlag,
) -> Result<LoopEnd, PlantError> {
    let (mut plant, mut dist) = Plant::for_scenario(scenario, seed)?;
    let mut end = LoopEnd::default();
    let stopped = |signo: i32, tick: usize| Stopped {
        signal: signal_name(signo),
        tick,
        signo,
    };
    for k in 0..scenario.ticks() {
        if let Some(sig) = stop.requested() {
            end.stopped = Some(stopped(sig, k));
            break;
        }
        let t = k as f64 * scenario.ts;
        let s = plant.state;
        let ex = port.exchange(k, t, &s, stop)?;
        let Some((tau_x, tau_z)) = ex.command else {
            end.stopped = Some(stopped(stop.requested().unwrap_or(0), k));
            break;
        };
        let tm = ex.telemetry;
        sink.push(Row {
            t,
            x: s.x,
            y: s.y,
            psi: s.psi,
            u: s.u,
            v: s.v,
            r: s.r,
            tau_x,
            tau_z,
            psi_d: tm.psi_d,
            u_d: tm.u_d,
            y_e: tm.y_e,
            leg: tm.leg,
            pc: tm.pc,
            qp_iter_heading: tm.qp_iter_heading,
            qp_iter_surge: tm.qp_iter_surge,
        })?;
        end.ticks = k + 1;
        if let Some(why) = ex.end_after {
            end.failure = Some(why);
            break;
        }
        let f = dist.sample();
        plant.advance(tau_x, tau_z, f, scenario.ts);
        if let Some(why) = non_finite(&plant.state, t + scenario.ts) {
            end.failure = Some(why);
            break;
        }
    }
    end.final_state = plant.state;
    Ok(end)
}
