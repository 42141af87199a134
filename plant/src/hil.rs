//! `plant hil`: the plant process driving a `controller-node` process over iceoryx2 shared
//! memory, in lockstep (as fast as the two go) or paced (a fixed wall-clock tick).

use crate::error::PlantError;
use crate::scenario::Scenario;
use crate::sim::{Plant, Row, SimResult, Timing};
use controller::SurgeMethod;
use serde::Serialize;
use shm_bridge::{CommandMsg, ConfigMsg, PlantEndpoint, StateMsg, WaitMode, STATE_END, STATE_RUN};
use std::path::PathBuf;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// The tick at which memory is first sampled (after warm-up).
pub const MEMORY_WARMUP_TICKS: usize = 1000;

/// Ticks without any message after which a live controller is declared stalled...
pub const STALL_TICKS: u32 = 3;
/// ...but never after less silence than this (a paced 1 kHz tick is shorter than the
/// scheduling noise of a loaded machine).
pub const STALL_MIN_SILENCE: Duration = Duration::from_millis(20);

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HilMode {
    Lockstep,
    Paced,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OnFault {
    /// Write the files and exit 1.
    Stop,
    /// Keep the safe command and wait for a restarted controller node.
    Wait,
}

/// Options of a hil run.
#[derive(Clone, Debug)]
pub struct HilOptions {
    pub method: SurgeMethod,
    pub mode: HilMode,
    /// Paced: the 10 Hz loop runs at rate-scale times real time.
    pub rate_scale: f64,
    pub wait: WaitMode,
    /// Start `controller-node` as a child (else connect to `service`).
    pub spawn: bool,
    pub service: Option<String>,
    /// Precision of the spawned controller node.
    pub precision: &'static str,
    pub seed: Option<u64>,
    /// Lockstep: how long a command may take before it is a deadline miss.
    pub deadline: Duration,
    pub connect_timeout: Duration,
    pub on_fault: OnFault,
    pub reconnect_timeout: Duration,
    pub safe_command: (f64, f64),
    /// Ticks of silence that make a live controller stalled.
    pub stall_ticks: u32,
    /// Keep every row for trajectory.csv and the metrics (off for soaks: constant memory).
    pub keep_trajectory: bool,
}

/// Percentiles of a set of nanosecond samples.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Percentiles {
    pub p50: u64,
    pub p99: u64,
    pub max: u64,
}

/// Nanosecond samples in fixed memory (a soak of 10^6 ticks must not grow): 16 buckets per
/// octave, so p50 and p99 are exact to 1/16 octave (4.4 %, reported at the bucket's lower
/// edge); the maximum is exact.
pub struct Histogram {
    counts: Vec<u64>,
    n: u64,
    max: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Histogram {
            counts: vec![0; 64 * 16],
            n: 0,
            max: 0,
        }
    }
}

impl Histogram {
    fn bucket(v: u64) -> usize {
        if v < 16 {
            return v as usize;
        }
        let octave = 63 - v.leading_zeros() as usize; // >= 4
        let sub = ((v >> (octave - 4)) & 15) as usize;
        octave * 16 + sub
    }

    fn lower_edge(b: usize) -> u64 {
        if b < 64 {
            return b as u64;
        }
        let (octave, sub) = (b / 16, (b % 16) as u64);
        (16 + sub) << (octave - 4)
    }

    pub fn record(&mut self, v: u64) {
        let b = Self::bucket(v).min(self.counts.len() - 1);
        self.counts[b] += 1;
        self.n += 1;
        self.max = self.max.max(v);
    }

    fn quantile(&self, q: f64) -> u64 {
        let target = ((self.n as f64 - 1.0) * q).round() as u64;
        let mut seen = 0;
        for (b, c) in self.counts.iter().enumerate() {
            seen += c;
            if seen > target {
                return Self::lower_edge(b).min(self.max);
            }
        }
        self.max
    }

    pub fn percentiles(&self) -> Percentiles {
        if self.n == 0 {
            return Percentiles::default();
        }
        Percentiles {
            p50: self.quantile(0.5),
            p99: self.quantile(0.99),
            max: self.max,
        }
    }
}

/// Resident memory of a process in KiB (Linux /proc), if readable.
pub fn rss_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Resident memory of both processes, after warm-up and at the end of the run.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct MemorySample {
    pub plant_rss_kib_start: Option<u64>,
    pub plant_rss_kib_end: Option<u64>,
    pub node_rss_kib_start: Option<u64>,
    pub node_rss_kib_end: Option<u64>,
}

/// A fault of the controller seen by the plant.
#[derive(Clone, Debug, Serialize)]
pub struct Fault {
    /// "died" (its process or iceoryx2 node is gone) or "stalled" (alive, not answering).
    pub kind: String,
    /// The tick at which the fault was declared (the safe command applies from it on).
    pub tick: usize,
    pub t: f64,
    /// The last tick that got a command.
    pub last_answered_tick: Option<usize>,
    /// Ticks from the first missed deadline to the detection (inclusive).
    pub detected_after_ticks: u32,
    /// The tick at which a restarted controller answered again, if one did.
    pub resumed_tick: Option<usize>,
}

/// `ipc` of summary.json.
#[derive(Clone, Debug, Serialize)]
pub struct IpcSummary {
    pub mode: String,
    pub wait: String,
    pub service: String,
    pub ticks: usize,
    pub deadline_misses: usize,
    /// Paced: ticks the plant itself started more than half a period late.
    pub plant_overruns: usize,
    /// Commands for earlier states (late or out of order), dropped.
    pub stale_commands: usize,
    /// Repeated copies of a command, dropped.
    pub duplicate_commands: usize,
    /// Commands for states not sent yet, dropped.
    pub future_commands: usize,
    pub round_trip_ns: Percentiles,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tick_jitter_ns: Option<Percentiles>,
    /// Mean wall time of Controller::step inside the node.
    pub controller_step_ns_mean: f64,
    pub ticks_per_second: f64,
    /// Resident memory of both processes after warm-up and at the end.
    pub memory: MemorySample,
    pub faults: Vec<Fault>,
}

/// What a hil run produced; `failed` runs exit 1 after their files are written.
pub struct HilResult {
    pub sim: SimResult,
    pub precision: String,
    pub ipc: IpcSummary,
    pub failed: Option<String>,
}

/// The spawned controller node; always reaped.
struct ChildGuard(Option<Child>);

impl ChildGuard {
    fn exited(&mut self) -> bool {
        match self.0.as_mut() {
            Some(c) => matches!(c.try_wait(), Ok(Some(_))),
            None => false,
        }
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let until = Instant::now() + Duration::from_secs(2);
            while Instant::now() < until {
                if let Ok(Some(_)) = c.try_wait() {
                    return;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn controller_node_exe() -> Result<PathBuf, PlantError> {
    let exe = std::env::current_exe().map_err(|e| PlantError::run(format!("current_exe: {e}")))?;
    let p = exe.with_file_name("controller-node");
    if p.exists() {
        Ok(p)
    } else {
        Err(PlantError::usage(format!(
            "--spawn-controller: {} not found (build it: cargo build -p shm-bridge)",
            p.display()
        )))
    }
}

fn bridge(e: shm_bridge::BridgeError) -> PlantError {
    PlantError::run(format!("iceoryx2: {e}"))
}

/// A run-specific service name: parallel runs and tests never collide.
pub fn fresh_service_name() -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    format!("run-{}-{nanos:09}", std::process::id())
}

/// Runs a scenario with the controller in another process.
pub fn run_hil(scenario: &Scenario, opts: &HilOptions) -> Result<HilResult, PlantError> {
    let service = opts.service.clone().unwrap_or_else(fresh_service_name);
    let config = scenario
        .controller_config::<f64>(opts.method)
        .map_err(PlantError::usage)?;
    let ep = PlantEndpoint::new(&service).map_err(bridge)?;
    let run_id = std::process::id() as u64;
    let cfg_msg = ConfigMsg::encode(run_id, scenario.param_set(), &config);
    ep.publish_config(&cfg_msg).map_err(bridge)?;

    let mut child = ChildGuard(None);
    if opts.spawn {
        let exe = controller_node_exe()?;
        let wait = if opts.wait == WaitMode::Poll {
            "poll"
        } else {
            "event"
        };
        let c = Command::new(&exe)
            .args([
                "--service",
                &service,
                "--precision",
                opts.precision,
                "--wait",
                wait,
            ])
            .spawn()
            .map_err(|e| PlantError::run(format!("cannot start {}: {e}", exe.display())))?;
        child.0 = Some(c);
    } else {
        eprintln!("plant: waiting for `controller-node --service {service}`");
    }
    // Connect: wait until a controller subscribes to states and publishes commands.
    let until = Instant::now() + opts.connect_timeout;
    while !ep.controller_connected() {
        ep.offer_config().map_err(bridge)?;
        if Instant::now() > until || child.exited() {
            return Err(PlantError::run(format!(
                "no controller node connected to '{service}' within {:.1} s",
                opts.connect_timeout.as_secs_f64()
            )));
        }
        std::thread::sleep(Duration::from_millis(1));
    }

    let (mut plant, mut dist) = Plant::for_scenario(scenario, opts.seed)?;
    let ticks = scenario.ticks();
    let period = Duration::from_secs_f64(scenario.ts / opts.rate_scale.max(1e-9));
    let mut rows: Vec<Row> = Vec::with_capacity(ticks);
    let mut round_trips = Histogram::default();
    let mut jitters = Histogram::default();
    let mut memory = MemorySample::default();
    let node_pid = child.0.as_ref().map(|c| c.id());
    let mut done = 0usize;
    let mut faults: Vec<Fault> = Vec::new();
    let (mut misses, mut consecutive, mut silent, mut overruns) = (0usize, 0u32, 0u32, 0usize);
    let mut last_heard = Instant::now();
    let (mut stale_commands, mut duplicate_commands, mut future_commands) = (0usize, 0usize, 0usize);
    let (mut step_ns_sum, mut answered) = (0.0f64, 0usize);
    let mut last: Option<CommandMsg> = None;
    let mut applied = (0.0, 0.0);
    let mut in_fault: Option<Instant> = None;
    let mut last_answered: Option<usize> = None;
    let mut precision_bits = 0u32;
    let (mut fallbacks, mut not_optimal) = (0usize, 0usize);
    let mut failed = None;
    let start = Instant::now();
    for k in 0..ticks {
        let t = k as f64 * scenario.ts;
        if opts.mode == HilMode::Paced {
            let scheduled = start + period * k as u32;
            let now = Instant::now();
            if scheduled > now + Duration::from_micros(200) {
                std::thread::sleep(scheduled - now - Duration::from_micros(200));
            }
            while Instant::now() < scheduled {
                std::hint::spin_loop();
            }
            jitters.record(Instant::now().saturating_duration_since(scheduled).as_nanos() as u64);
        }
        let s = plant.state;
        if in_fault.is_some() {
            // A restarted node needs the configuration: keep offering it.
            ep.offer_config().map_err(bridge)?;
        }
        let msg = StateMsg {
            seq: k as u64,
            t,
            state: s.to_array(),
            status: STATE_RUN,
            _reserved: 0,
        };
        let sent = Instant::now();
        ep.publish_state(&msg).map_err(bridge)?;
        let deadline = match opts.mode {
            HilMode::Lockstep => sent + opts.deadline,
            // The end of the tick; a plant that itself started the tick late still gives
            // the controller half a period (the overrun is the plant's, and counted).
            HilMode::Paced => {
                let end = start + period * (k as u32 + 1);
                if end < sent + period / 2 {
                    overruns += 1;
                    sent + period / 2
                } else {
                    end
                }
            }
        };
        let w = ep.wait_command(k as u64, deadline, opts.wait).map_err(bridge)?;
        let stale = w.stale;
        stale_commands += w.stale;
        duplicate_commands += w.duplicates;
        future_commands += w.future;
        if w.stale > 0 || w.reply.is_some() {
            last_heard = Instant::now();
        }
        match w.reply {
            Some(c) => {
                round_trips.record(sent.elapsed().as_nanos() as u64);
                consecutive = 0;
                silent = 0;
                if in_fault.take().is_some() {
                    if let Some(f) = faults.last_mut() {
                        f.resumed_tick = Some(k);
                    }
                    log::warn!("plant: a controller node answers again at tick {k}; resuming");
                }
                applied = (c.tau_x, c.tau_z);
                step_ns_sum += c.step_ns as f64;
                answered += 1;
                precision_bits = c.precision_bits;
                fallbacks += (c.status == 1) as usize;
                last_answered = Some(k);
                last = Some(c);
            }
            None => {
                misses += 1;
                consecutive += 1;
                if stale > 0 {
                    // A late answer: slow, not stalled.
                    silent = 0;
                } else {
                    silent += 1;
                }
                if in_fault.is_none() {
                    // Dead or stalled? A dead node's process is gone, or iceoryx2's dead-node
                    // cleanup finds it; a stalled one is alive and silent.
                    let died = child.exited() || {
                        ep.cleanup_dead_nodes();
                        ep.controller_alive() != Some(true)
                    };
                    let stalled = silent >= opts.stall_ticks && last_heard.elapsed() >= STALL_MIN_SILENCE;
                    if died || stalled {
                        let kind = if died { "died" } else { "stalled" };
                        log::warn!(
                            "plant: controller {kind} (detected at tick {k}, {consecutive} missed deadline(s)); applying the safe command"
                        );
                        faults.push(Fault {
                            kind: kind.into(),
                            tick: k,
                            t,
                            last_answered_tick: last_answered,
                            detected_after_ticks: consecutive,
                            resumed_tick: None,
                        });
                        in_fault = Some(Instant::now());
                    }
                }
                if in_fault.is_some() {
                    applied = opts.safe_command;
                }
                // Otherwise: zero-order hold of the last command.
            }
        }
        let tele = last.unwrap_or_default();
        done += 1;
        if k == ticks.min(MEMORY_WARMUP_TICKS) {
            memory.plant_rss_kib_start = rss_kib(std::process::id());
            memory.node_rss_kib_start = node_pid.and_then(rss_kib);
        }
        let row = Row {
            t,
            x: s.x,
            y: s.y,
            psi: s.psi,
            u: s.u,
            v: s.v,
            r: s.r,
            tau_x: applied.0,
            tau_z: applied.1,
            psi_d: tele.psi_d,
            u_d: tele.u_d,
            y_e: tele.y_e,
            leg: tele.leg as usize,
            pc: tele.pc,
            qp_iter_heading: if last_answered == Some(k) {
                tele.qp_iter_heading
            } else {
                0
            },
            qp_iter_surge: if last_answered == Some(k) {
                tele.qp_iter_surge
            } else {
                0
            },
        };
        if opts.keep_trajectory {
            rows.push(row);
        }
        if let Some(since) = in_fault {
            if opts.on_fault == OnFault::Stop {
                failed = Some(format!("controller fault at tick {k} (t = {t:.1} s)"));
                break;
            }
            if since.elapsed() > opts.reconnect_timeout {
                failed = Some(format!(
                    "no controller node reconnected within {:.1} s after the fault at tick {}",
                    opts.reconnect_timeout.as_secs_f64(),
                    faults.last().map_or(k, |f| f.tick)
                ));
                break;
            }
        }
        let f = dist.sample();
        plant.advance(applied.0, applied.1, f, scenario.ts);
        if let Some(why) = crate::sim::non_finite(&plant.state, t + scenario.ts) {
            failed = Some(why);
            break;
        }
        if last_answered == Some(k) && tele.status != 0 {
            not_optimal += 1;
        }
    }
    let wall = start.elapsed().as_secs_f64();
    // End of run: the node exits on this (a dead plant is noticed by the node itself).
    let _ = ep.publish_state(&StateMsg {
        seq: done as u64,
        t: done as f64 * scenario.ts,
        state: plant.state.to_array(),
        status: STATE_END,
        _reserved: 0,
    });
    memory.plant_rss_kib_end = rss_kib(std::process::id());
    memory.node_rss_kib_end = node_pid.and_then(rss_kib);
    drop(child);
    let ipc = IpcSummary {
        mode: match opts.mode {
            HilMode::Lockstep => "lockstep".into(),
            HilMode::Paced => "paced".into(),
        },
        wait: if opts.wait == WaitMode::Poll {
            "poll".into()
        } else {
            "event".into()
        },
        service,
        ticks: done,
        deadline_misses: misses,
        plant_overruns: overruns,
        stale_commands,
        duplicate_commands,
        future_commands,
        round_trip_ns: round_trips.percentiles(),
        tick_jitter_ns: (opts.mode == HilMode::Paced).then(|| jitters.percentiles()),
        controller_step_ns_mean: if answered > 0 {
            step_ns_sum / answered as f64
        } else {
            0.0
        },
        ticks_per_second: done as f64 / wall.max(1e-9),
        memory,
        faults,
    };
    let sim = SimResult {
        waypoints_reached: last.map_or(0, |c| c.waypoints_reached as usize),
        final_state: plant.state,
        rows,
        qp_fallbacks: fallbacks,
        qp_not_optimal: not_optimal,
        invalid_measurements: 0,
        failure: failed.clone(),
        timing: Timing {
            run_wall_s: wall,
            ..Timing::default()
        },
    };
    let precision = match precision_bits {
        32 => "f32",
        _ => "f64",
    };
    Ok(HilResult {
        sim,
        precision: precision.into(),
        ipc,
        failed,
    })
}
