//! The one stepping loop of a run, in-process (`plant simulate`) or over a link (`plant
//! hil`): state out, command back, integrate Ts, a row to trajectory.csv. What differs is
//! behind [`ControlPort`]: the in-process port calls the controller; the hil port sends the
//! state over a link and supervises the answer (pacing, deadlines, faults).
//!
//! Rows are streamed to trajectory.csv as the run goes (by a writer thread, through a
//! channel of up to 4096 rows and the csv writer's 8 KiB buffer: a killed plant loses what
//! is in them, normally the last buffer's 40 to 80 rows, as the thread keeps up); a
//! SIGINT/SIGTERM stops the loop at the next tick boundary with every row so far.

use crate::error::PlantError;
use crate::fmu_plant::FmuPlant;
use crate::path::PathTracker;
use crate::scenario::Scenario;
use crate::stop::{signal_name, Stop};
use crate::vessel::{non_finite, DisturbanceSource, Plant};
use controller::VesselState;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// One row of trajectory.csv: the state at the start of a tick and what the controller did.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct Row {
    pub t: f64,
    pub x: f64,
    pub y: f64,
    pub psi: f64,
    pub u: f64,
    pub v: f64,
    pub r: f64,
    pub tau_x: f64,
    pub tau_z: f64,
    pub psi_d: f64,
    pub u_d: f64,
    pub y_e: f64,
    pub leg: usize,
    pub pc: f64,
    pub qp_iter_heading: u16,
    pub qp_iter_surge: u16,
    /// The force the actuators applied over the tick (the command received, after the
    /// actuator faults); written only by a run with a fault schedule.
    #[serde(skip)]
    pub tau_x_applied: f64,
    #[serde(skip)]
    pub tau_z_applied: f64,
    /// The faults active on the tick (bit i: `fault[i]`); written only with a schedule.
    #[serde(skip)]
    pub faults: u64,
}

/// The trajectory.csv header, exactly as docs/formats.md gives it.
pub const TRAJECTORY_HEADER: &str =
    "t,x,y,psi,u,v,r,tau_x,tau_z,psi_d,u_d,y_e,leg,pc,qp_iter_heading,qp_iter_surge";

/// The columns a run with a fault schedule adds after [`TRAJECTORY_HEADER`]'s.
pub const FAULT_COLUMNS: &str = "tau_x_applied,tau_z_applied,faults";

/// A row with the fault columns, as trajectory.csv writes it for a run with a schedule.
#[derive(Serialize)]
struct FaultedRow {
    t: f64,
    x: f64,
    y: f64,
    psi: f64,
    u: f64,
    v: f64,
    r: f64,
    tau_x: f64,
    tau_z: f64,
    psi_d: f64,
    u_d: f64,
    y_e: f64,
    leg: usize,
    pc: f64,
    qp_iter_heading: u16,
    qp_iter_surge: u16,
    tau_x_applied: f64,
    tau_z_applied: f64,
    /// The indices of the active faults, `;`-separated (empty: none).
    faults: String,
}

impl FaultedRow {
    fn of(r: &Row) -> Self {
        let faults = (0..64)
            .filter(|i| r.faults & (1u64 << i) != 0)
            .map(|i| i.to_string())
            .collect::<Vec<_>>()
            .join(";");
        FaultedRow {
            t: r.t,
            x: r.x,
            y: r.y,
            psi: r.psi,
            u: r.u,
            v: r.v,
            r: r.r,
            tau_x: r.tau_x,
            tau_z: r.tau_z,
            psi_d: r.psi_d,
            u_d: r.u_d,
            y_e: r.y_e,
            leg: r.leg,
            pc: r.pc,
            qp_iter_heading: r.qp_iter_heading,
            qp_iter_surge: r.qp_iter_surge,
            tau_x_applied: r.tau_x_applied,
            tau_z_applied: r.tau_z_applied,
            faults,
        }
    }
}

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
        stop: &dyn Stop,
    ) -> Result<Exchange, PlantError>;

    /// A `kill` fault at tick k: the controller killed and a fresh one in its place (its
    /// estimators, warm starts and leg from nothing). A port that cannot do it says so
    /// (an error of the scenario's: exit 2).
    fn restart(&mut self, k: usize, t: f64) -> Result<(), PlantError> {
        let _ = (k, t);
        Err(PlantError::usage(
            "a node `kill` needs a port that can replace the controller (in-process, or iceoryx2 with a node the plant starts)",
        ))
    }

    /// A `duplicate` of tick k's state: sent again once its command came. A link that numbers
    /// its messages drops the repeat (a node answers at most once per tick, or answers the
    /// repeat with the command it computed, which the plant drops as stale): nothing may
    /// change. In-process there is no message to repeat: nothing to do.
    fn repeat_state(&mut self, k: usize) -> Result<(), PlantError> {
        let _ = k;
        Ok(())
    }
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
    /// Way-points after the start the vessel reached, by the plant's own [`PathTracker`]
    /// over the states of the ticks run (not the controller's count).
    pub waypoints_reached: usize,
    pub final_state: VesselState<f64>,
    /// Why the run ended before its duration, if a failure ended it.
    pub failure: Option<String>,
    pub stopped: Option<Stopped>,
    /// The faults of the schedule as applied (empty without one).
    pub faults_applied: Vec<crate::faults::Applied>,
    /// Ticks on which a sensor fault acted (a measurement refused then is the fault's).
    pub sensor_faulted_ticks: Vec<usize>,
}

/// Where the rows go: trajectory.csv, streamed (or nowhere), and memory for the metrics and
/// figures (or not: a soak keeps nothing per tick).
///
/// The file is written by a thread of its own: a tick only hands its row over (a bounded
/// channel), so no write syscall (which a loaded machine can hold for milliseconds) lands
/// on the paced loop's tick.
pub struct RowSink {
    writer: Option<RowWriter>,
    keep: bool,
    rows: Vec<Row>,
    /// Rows so far, for a progress display that reads it from another thread.
    progress: Option<std::sync::Arc<std::sync::atomic::AtomicU64>>,
}

/// The thread that writes trajectory.csv.
struct RowWriter {
    path: PathBuf,
    tx: std::sync::mpsc::SyncSender<Row>,
    thread: std::thread::JoinHandle<Result<(), String>>,
}

/// Rows the writer thread may lag behind by (about 0.5 MB).
const WRITE_AHEAD: usize = 4096;

impl RowSink {
    /// Rows to `path` (header written now) if given, and kept in memory if `keep`; with the
    /// fault columns ([`FAULT_COLUMNS`]) if `faults` (a run with a fault schedule).
    pub fn new(path: Option<&Path>, keep: bool, faults: bool) -> Result<Self, PlantError> {
        let writer = match path {
            Some(p) => {
                let err =
                    |e: &dyn std::fmt::Display| PlantError::run(format!("cannot write {}: {e}", p.display()));
                let mut w = csv::WriterBuilder::new()
                    .has_headers(false)
                    .from_path(p)
                    .map_err(|e| err(&e))?;
                let header = TRAJECTORY_HEADER.split(',');
                if faults {
                    w.write_record(header.chain(FAULT_COLUMNS.split(',')))
                } else {
                    w.write_record(header)
                }
                .map_err(|e| err(&e))?;
                let (tx, rx) = std::sync::mpsc::sync_channel::<Row>(WRITE_AHEAD);
                let thread = std::thread::Builder::new()
                    .name("trajectory.csv".into())
                    .spawn(move || -> Result<(), String> {
                        for r in rx {
                            if faults {
                                w.serialize(FaultedRow::of(&r))
                            } else {
                                w.serialize(r)
                            }
                            .map_err(|e| e.to_string())?;
                        }
                        w.flush().map_err(|e| e.to_string())
                    })
                    .map_err(|e| err(&e))?;
                Some(RowWriter {
                    path: p.to_path_buf(),
                    tx,
                    thread,
                })
            }
            None => None,
        };
        Ok(RowSink {
            writer,
            keep,
            rows: Vec::new(),
            progress: None,
        })
    }

    /// Counts the rows in `ticks` (a progress bar's thread reads it: no terminal write on
    /// the tick).
    pub fn with_progress(mut self, ticks: &std::sync::Arc<std::sync::atomic::AtomicU64>) -> Self {
        self.progress = Some(ticks.clone());
        self
    }

    /// One row (shortest round-trip float formatting: the same run gives the same bytes).
    pub fn push(&mut self, r: Row) -> Result<(), PlantError> {
        if let Some(w) = &self.writer {
            if w.tx.send(r).is_err() {
                // The writer stopped on an error: its result says which.
                let path = w.path.display().to_string();
                return Err(self
                    .finish_writer()
                    .err()
                    .unwrap_or_else(|| PlantError::run(format!("cannot write {path}"))));
            }
        }
        if self.keep {
            self.rows.push(r);
        }
        if let Some(n) = &self.progress {
            n.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
        Ok(())
    }

    fn finish_writer(&mut self) -> Result<(), PlantError> {
        let Some(w) = self.writer.take() else {
            return Ok(());
        };
        drop(w.tx);
        let done = w
            .thread
            .join()
            .unwrap_or_else(|_| Err("the writer thread panicked".into()));
        done.map_err(|e| PlantError::run(format!("cannot write {}: {e}", w.path.display())))
    }

    /// Writes out every row and closes the file; the kept rows.
    pub fn finish(mut self) -> Result<Vec<Row>, PlantError> {
        self.finish_writer()?;
        Ok(std::mem::take(&mut self.rows))
    }
}

impl Drop for RowSink {
    /// A run that ends by an error still gets every row it handed over written.
    fn drop(&mut self) {
        let _ = self.finish_writer();
    }
}

/// The plant a run steps: the built-in CyberShip II with its seeded disturbance, or the
/// scenario's FMU. One per run, on the loop's stack: the size of the built-in plant inline
/// costs nothing, and its tick no indirection.
#[allow(clippy::large_enum_variant)]
enum LoopPlant {
    Builtin(Plant, DisturbanceSource),
    Fmu(Box<FmuPlant>),
}

impl LoopPlant {
    fn for_scenario(scenario: &Scenario, seed: Option<u64>) -> Result<Self, PlantError> {
        match &scenario.plant {
            Some(section) => Ok(LoopPlant::Fmu(Box::new(FmuPlant::new(scenario, section)?))),
            None => {
                let (plant, dist) = Plant::for_scenario(scenario, seed)?;
                Ok(LoopPlant::Builtin(plant, dist))
            }
        }
    }

    fn state(&self) -> VesselState<f64> {
        match self {
            LoopPlant::Builtin(p, _) => p.state,
            LoopPlant::Fmu(f) => f.state,
        }
    }
}

/// Runs `scenario` against `port`: for each tick, the state out and the command back, a
/// row, then the plant integrates Ts with the command held (RK4 at 0.01 s) and the seeded
/// disturbance (or the scenario's FMU makes one step of Ts). Ends at the duration, on a failure (the row of the failing tick written), or
/// at the first tick boundary after a stop request.
pub fn run_loop(
    scenario: &Scenario,
    seed: Option<u64>,
    port: &mut dyn ControlPort,
    sink: &mut RowSink,
    stop: &dyn Stop,
) -> Result<LoopEnd, PlantError> {
    let mut plant = LoopPlant::for_scenario(scenario, seed)?;
    let mut faults = scenario.fault_schedule()?;
    let mut path = PathTracker::new(&scenario.waypoints, scenario.guidance.switch_distance);
    let mut end = LoopEnd::default();
    let stopped = |signo: i32, tick: usize| Stopped {
        signal: signal_name(signo),
        tick,
        signo,
    };
    // The controller's last report, kept for a tick on which it was not asked.
    let mut telemetry = TickTelemetry::default();
    for k in 0..scenario.ticks() {
        if let Some(sig) = stop.requested() {
            end.stopped = Some(stopped(sig, k));
            break;
        }
        let t = k as f64 * scenario.ts;
        let s = plant.state();
        // The fault schedule (none: every step below is the identity): what the controller
        // measures, whether it is asked (or a fresh one first), what reaches the plant.
        let (measured, marks) = faults.measurement(k, &s);
        if faults.sensor_faulted(k) {
            end.sensor_faulted_ticks.push(k);
        }
        let delivery = faults.delivery(k);
        if delivery.restart {
            port.restart(k, t)?;
        }
        // A port that fails (a link that broke) ends the run like any failure: the rows so
        // far and the summary are written, exit 1.
        let ex = if delivery.state {
            match port.exchange(k, t, &measured, stop) {
                Ok(ex) => ex,
                Err(PlantError::Run(why)) => {
                    end.failure = Some(why);
                    break;
                }
                Err(e) => return Err(e),
            }
        } else {
            Exchange {
                command: Some(faults.last_received()),
                telemetry,
                end_after: None,
            }
        };
        if delivery.repeat && delivery.state {
            port.repeat_state(k)?;
        }
        let Some(sent) = ex.command else {
            match stop.requested() {
                Some(sig) => end.stopped = Some(stopped(sig, k)),
                None => end.failure = Some(format!("no command for tick {k}")),
            }
            break;
        };
        let ((tau_x, tau_z), (ax, az)) = faults.command(k, delivery.state.then_some(sent), sent);
        telemetry = ex.telemetry;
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
            tau_x_applied: ax,
            tau_z_applied: az,
            faults: marks,
        })?;
        end.ticks = k + 1;
        end.waypoints_reached = path.step(s.x, s.y).reached;
        if let Some(why) = ex.end_after {
            end.failure = Some(why);
            break;
        }
        match &mut plant {
            LoopPlant::Builtin(p, dist) => {
                faults.advance_plant(p, k, (ax, az), dist.sample(), scenario.ts)?
            }
            // A step the FMU fails ends the run as a failure, its rows and summary written.
            LoopPlant::Fmu(f) => match f.advance(ax, az, scenario.ts) {
                Ok(()) => {}
                Err(PlantError::Run(why)) => {
                    end.failure = Some(why);
                    break;
                }
                Err(e) => return Err(e),
            },
        }
        if let Some(why) = non_finite(&plant.state(), t + scenario.ts) {
            end.failure = Some(why);
            break;
        }
    }
    end.faults_applied = faults.applied();
    end.final_state = plant.state();
    Ok(end)
}
