//! `plant hil`: the plant process driving a controller node over a link ([`PlantLink`];
//! iceoryx2 shared memory today), in lockstep (as fast as the two go, the trajectory
//! identical to `plant simulate`) or paced (a fixed wall-clock tick).
//!
//! The run is the loop of [`crate::stepping`]; this module is its [`HilPort`]: it sends the
//! state, waits for the answer by the tick's deadline ([`Pacer`]), checks what it will apply
//! and watches the node ([`FaultMonitor`]).

use crate::error::PlantError;
use crate::metrics::violation_slack;
use crate::scenario::Scenario;
use crate::sim::{Precision, SimResult, Timing};
use crate::stepping::{run_loop, ControlPort, Exchange, RowSink, TickTelemetry};
use controller::{ControllerKind, VesselState};
use serde::Serialize;
use shm_bridge::clock::monotonic_ns;
use shm_bridge::signals::StopFlag;
use shm_bridge::{
    BitFlipper, ByteStream, CommandMsg, ConfigMsg, FrameCounts, IceoryxPlant, LinkError, Peer, PlantLink,
    QemuNode, SerialDevice, SerialPlant, StateMsg, TargetCost, WaitMode, COMMAND_READY, COMMAND_REFUSED,
    COMMAND_STEP, STATE_END, STATE_RUN,
};
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// `CommandMsg::status` of `StepStatus::QpFallback`, `StepStatus::BudgetExit` and
/// `StepStatus::InvalidMeasurement`.
const STATUS_BUDGET_EXIT: u32 = shm_bridge::messages::step_status_code(controller::StepStatus::BudgetExit);
const STATUS_QP_FALLBACK: u32 = shm_bridge::messages::step_status_code(controller::StepStatus::QpFallback);
const STATUS_INVALID_MEASUREMENT: u32 =
    shm_bridge::messages::step_status_code(controller::StepStatus::InvalidMeasurement);

/// The tick at which memory is first sampled (after warm-up).
pub const MEMORY_WARMUP_TICKS: usize = 1000;

/// Ticks without any message after which a live controller is declared stalled (paced)...
pub const STALL_TICKS: u32 = 3;
/// ...but never after less silence than this: a paced 1 kHz tick is far shorter than the
/// scheduling noise of a loaded machine (two processes spinning on two busy cores are
/// silent for tens of milliseconds at times; that is missed deadlines, not a stall).
pub const STALL_MIN_SILENCE: Duration = Duration::from_millis(200);
/// Lockstep: how long the plant waits for a command before the silence is a fault, unless
/// `--deadline-ms` says otherwise. Independent of Ts: in lockstep a late command is a fault
/// after this timeout, never a different trajectory.
pub const LOCKSTEP_DEADLINE: Duration = Duration::from_secs(1);
/// Lockstep: the node's liveness is checked this often while waiting.
const LIVENESS_SLICE: Duration = Duration::from_millis(20);
/// Lockstep, while in a fault: how long a tick waits for a (restarted) node's answer
/// before the safe command.
const FAULT_WAIT: Duration = Duration::from_millis(100);

/// How long QEMU may take to open its UART's socket.
const QEMU_START_TIMEOUT: Duration = Duration::from_secs(10);

/// lockstep or paced.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HilMode {
    /// Each tick waits for its command: the trajectory equals `plant simulate`'s.
    Lockstep,
    /// A wall-clock tick of Ts / rate-scale: a command that misses its tick is held over.
    Paced,
}

impl HilMode {
    /// The name in summary.json.
    pub fn name(self) -> &'static str {
        match self {
            HilMode::Lockstep => "lockstep",
            HilMode::Paced => "paced",
        }
    }
}

/// What a controller fault does to the run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OnFault {
    /// Write the files and exit 1.
    Stop,
    /// Keep the safe command and wait for a restarted controller node.
    Wait,
}

/// The link to the controller node.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LinkSpec {
    /// iceoryx2 shared memory to a `controller-node` process.
    Iceoryx,
    /// The node firmware (this ELF) under QEMU's mps2-an386, its UART on a unix socket.
    Qemu { firmware: PathBuf },
    /// The node firmware on a board at the end of a serial device.
    Serial { path: String, baud: u32 },
}

impl LinkSpec {
    /// The default baud rate of `--link serial:PATH`.
    pub const DEFAULT_BAUD: u32 = 115_200;

    /// Parses `--link`: `iceoryx2`, `qemu` or `serial:PATH[,BAUD]` (`firmware`: the ELF
    /// for qemu).
    pub fn parse(spec: &str, firmware: PathBuf) -> Result<Self, String> {
        match spec {
            "iceoryx2" => Ok(LinkSpec::Iceoryx),
            "qemu" => Ok(LinkSpec::Qemu { firmware }),
            _ => {
                let Some(rest) = spec.strip_prefix("serial:") else {
                    return Err(format!(
                        "--link must be iceoryx2, qemu or serial:PATH[,BAUD], got {spec:?}"
                    ));
                };
                let (path, baud) = match rest.rsplit_once(',') {
                    Some((p, b)) => {
                        let baud = b
                            .parse::<u32>()
                            .ok()
                            .filter(|b| (300..=4_000_000).contains(b))
                            .ok_or_else(|| {
                                format!("--link serial:PATH,BAUD: the baud rate must be an integer in [300, 4000000], got {b:?}")
                            })?;
                        (p, baud)
                    }
                    None => (rest, Self::DEFAULT_BAUD),
                };
                if path.is_empty() {
                    return Err("--link serial:PATH[,BAUD]: no device path".into());
                }
                Ok(LinkSpec::Serial {
                    path: path.to_string(),
                    baud,
                })
            }
        }
    }

    /// Whether the node is the firmware (f32, started or reached by the plant itself).
    pub fn is_firmware(&self) -> bool {
        !matches!(self, LinkSpec::Iceoryx)
    }
}

/// Options of a hil run (ranges are checked by the command line; see `plant hil --help`).
#[derive(Clone, Debug)]
pub struct HilOptions {
    /// The link to the node.
    pub link: LinkSpec,
    /// Fault injection for tests (byte links): a bit flipped in every n-th frame each way.
    pub inject_bit_flips: Option<u64>,
    /// Paced, node firmware: the MCU keeps the period itself (SysTick) instead of answering
    /// each state when it comes.
    pub mcu_clock: bool,
    pub method: ControllerKind,
    pub mode: HilMode,
    /// Paced: the 10 Hz loop runs at rate-scale times real time.
    pub rate_scale: f64,
    pub wait: WaitMode,
    /// Start `controller-node` as a child (else connect to `service`).
    pub spawn: bool,
    pub service: Option<String>,
    /// Precision of the spawned controller node.
    pub precision: Precision,
    pub seed: Option<u64>,
    /// Lockstep: how long a command may take before the silence is a fault.
    pub deadline: Duration,
    pub connect_timeout: Duration,
    pub on_fault: OnFault,
    pub reconnect_timeout: Duration,
    /// The command applied after a fault [tau_x, tau_z] (within the scenario's limits).
    pub safe_command: (f64, f64),
    /// Paced: ticks of silence that make a live controller stalled.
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
#[derive(Debug)]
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

    /// Adds a sample.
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

    /// p50, p99 and max (zeros without samples).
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
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Fault {
    /// "died" (its process or node is gone), "stalled" (alive, not answering) or
    /// "bad_command" (a command outside the limits, or not finite).
    pub kind: String,
    /// The tick at which the fault was declared (the safe command applies from it on).
    pub tick: usize,
    pub t: f64,
    /// The last tick that got a command.
    pub last_answered_tick: Option<usize>,
    /// Ticks from the first missed deadline to the detection (inclusive; 0 for a bad
    /// command).
    pub detected_after_ticks: u32,
    /// What was wrong with a bad command.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
    /// The tick at which a controller answered again, if one did.
    pub resumed_tick: Option<usize>,
}

/// The fault state machine of a hil run: is the controller answering, slow, stalled, dead,
/// or sending commands the plant must not apply; when is a fault declared and when is it
/// over. Pure bookkeeping: the port tells it what happened at each tick.
#[derive(Debug, Default)]
pub struct FaultMonitor {
    /// Ticks without a command in a row.
    consecutive: u32,
    /// Of those, ticks without any message at all.
    silent: u32,
    /// When the node was last heard from (any message of the run).
    last_heard: Option<Instant>,
    last_answered: Option<usize>,
    /// Since when the current fault holds.
    in_fault: Option<Instant>,
    pub faults: Vec<Fault>,
    pub bad_commands: usize,
}

impl FaultMonitor {
    /// Whether a fault holds (the safe command applies).
    pub fn in_fault(&self) -> bool {
        self.in_fault.is_some()
    }

    /// How long the current fault has held.
    pub fn fault_age(&self) -> Option<Duration> {
        self.in_fault.map(|t| t.elapsed())
    }

    /// The last tick that got a command.
    pub fn last_answered(&self) -> Option<usize> {
        self.last_answered
    }

    /// A message of the run arrived (a late one counts: the node is alive, only slow).
    pub fn heard(&mut self) {
        self.last_heard = Some(Instant::now());
    }

    /// Tick k got a command that will be applied. Returns whether this ends a fault.
    pub fn answered(&mut self, k: usize) -> bool {
        self.heard();
        self.consecutive = 0;
        self.silent = 0;
        self.last_answered = Some(k);
        if self.in_fault.take().is_some() {
            if let Some(f) = self.faults.last_mut() {
                f.resumed_tick = Some(k);
            }
            return true;
        }
        false
    }

    fn declare(&mut self, kind: &str, k: usize, t: f64, detail: Option<String>) {
        log::warn!(
            "plant: controller fault `{kind}` at tick {k} ({} missed deadline(s)); applying the safe command",
            self.consecutive
        );
        self.faults.push(Fault {
            kind: kind.into(),
            tick: k,
            t,
            last_answered_tick: self.last_answered,
            detected_after_ticks: self.consecutive,
            detail,
            resumed_tick: None,
        });
        self.in_fault = Some(Instant::now());
    }

    /// Tick k got no command in time. `late`: a late answer arrived during the tick (slow,
    /// not stalled); `peer`: what the link knows of the node; `timed_out`: lockstep's wait
    /// ran out. Returns the kind of a fault declared now.
    pub fn missed(
        &mut self,
        k: usize,
        t: f64,
        late: bool,
        peer: Peer,
        timed_out: bool,
        stall_ticks: u32,
    ) -> Option<&'static str> {
        self.consecutive += 1;
        if late {
            self.silent = 0;
        } else {
            self.silent += 1;
        }
        if self.in_fault.is_some() {
            return None;
        }
        let silence = self.last_heard.map_or(Duration::MAX, |h| h.elapsed());
        let kind = if peer == Peer::Gone {
            "died"
        } else if timed_out || (self.silent >= stall_ticks && silence >= STALL_MIN_SILENCE) {
            "stalled"
        } else {
            return None;
        };
        self.declare(kind, k, t, None);
        Some(kind)
    }

    /// Tick k got a command the plant must not apply (`why`).
    pub fn bad_command(&mut self, k: usize, t: f64, why: String) {
        self.heard();
        self.bad_commands += 1;
        self.consecutive = 0;
        self.silent = 0;
        if self.in_fault.is_none() {
            self.declare("bad_command", k, t, Some(why));
        }
    }
}

/// The wall-clock schedule of a paced run, in CLOCK_MONOTONIC ns (the clock the node stamps
/// its commands with): tick k runs from start + k period to start + (k + 1) period, and its
/// command must have been sent by the end.
#[derive(Debug)]
pub struct Pacer {
    period_ns: u64,
    start_ns: Option<u64>,
    pub jitter: Histogram,
    /// Ticks the plant itself started more than half a period late.
    pub overruns: usize,
}

impl Pacer {
    /// A schedule with this period.
    pub fn new(period: Duration) -> Self {
        Pacer {
            period_ns: period.as_nanos().max(1) as u64,
            start_ns: None,
            jitter: Histogram::default(),
            overruns: 0,
        }
    }

    fn scheduled_ns(&self, k: usize) -> u64 {
        self.start_ns.unwrap_or(0) + self.period_ns * k as u64
    }

    /// Waits for the start of tick k (sleeps, then spins the last 200 us), records the
    /// plant's own lateness. The first call starts the schedule.
    pub fn start_tick(&mut self, k: usize) {
        if self.start_ns.is_none() {
            self.start_ns = Some(monotonic_ns());
        }
        let at = self.scheduled_ns(k);
        let now = monotonic_ns();
        if at > now + 200_000 {
            std::thread::sleep(Duration::from_nanos(at - now - 200_000));
        }
        while monotonic_ns() < at {
            std::hint::spin_loop();
        }
        let late = monotonic_ns().saturating_sub(at);
        self.jitter.record(late);
        if late > self.period_ns / 2 {
            self.overruns += 1;
        }
    }

    /// The deadline of tick k, ns.
    pub fn deadline_ns(&self, k: usize) -> u64 {
        self.scheduled_ns(k + 1)
    }
}

/// An `Instant` at the CLOCK_MONOTONIC time `ns` (the same clock on Linux).
fn instant_at(ns: u64) -> Instant {
    let now_i = Instant::now();
    let now = monotonic_ns();
    if ns >= now {
        now_i + Duration::from_nanos(ns - now)
    } else {
        now_i.checked_sub(Duration::from_nanos(now - ns)).unwrap_or(now_i)
    }
}

/// `ipc` of summary.json.
#[derive(Clone, Debug, Serialize)]
pub struct IpcSummary {
    pub mode: String,
    pub wait: String,
    /// The link: "iceoryx2 service NAME".
    pub link: String,
    pub service: String,
    /// The run's id (hex), carried by its configuration, states and commands.
    pub run_id: String,
    pub ticks: usize,
    /// Ticks whose command was not sent by the tick's deadline (paced: the end of the tick,
    /// judged from the node's send time; lockstep: `--deadline-ms`, which is a fault).
    pub deadline_misses: usize,
    /// Paced: ticks the plant itself started more than half a period late.
    pub plant_overruns: usize,
    /// Commands for earlier states (late or out of order), dropped.
    pub stale_commands: usize,
    /// Repeated copies of a command, dropped.
    pub duplicate_commands: usize,
    /// Commands for states not sent yet, dropped.
    pub future_commands: usize,
    /// Messages of another run (another plant's node, a stale sample), dropped.
    pub foreign_commands: usize,
    /// Commands outside the limits or not finite: not applied (a `bad_command` fault).
    pub bad_commands: usize,
    /// The process ids of the nodes whose commands were applied, in the order they served
    /// (one, unless a node was replaced after a fault).
    pub node_pids: Vec<u32>,
    pub round_trip_ns: Percentiles,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tick_jitter_ns: Option<Percentiles>,
    /// Mean wall time of Controller::step inside the node.
    pub controller_step_ns_mean: f64,
    pub ticks_per_second: f64,
    /// Resident memory of both processes after warm-up and at the end.
    pub memory: MemorySample,
    pub faults: Vec<Fault>,
    /// The controller tick's cost measured on the target, when the link reports it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_cost: Option<TargetCostSummary>,
    /// A byte link's framing: frames received, dropped broken, NAKed by the node, resent.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frames: Option<FrameCounts>,
}

/// `ipc.target_cost` of summary.json.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct TargetCostSummary {
    /// `"instructions"` or `"cycles"`.
    pub unit: String,
    /// Over the commands that count for their tick (paced: sent in time), histogram lower
    /// edges as in round_trip_ns.
    pub p50: u64,
    pub p99: u64,
    /// Exact.
    pub max: u64,
    /// The tick of the maximum.
    pub max_tick: usize,
}

/// The target's per-tick costs of a run.
#[derive(Debug, Default)]
struct TargetCosts {
    unit: Option<&'static str>,
    hist: Histogram,
    max: u64,
    max_tick: usize,
}

impl TargetCosts {
    fn record(&mut self, k: usize, c: TargetCost) {
        self.unit = Some(c.unit);
        self.hist.record(c.count);
        if c.count > self.max || self.hist.n == 1 {
            self.max = c.count;
            self.max_tick = k;
        }
    }

    fn summary(&self) -> Option<TargetCostSummary> {
        let unit = self.unit?;
        let p = self.hist.percentiles();
        Some(TargetCostSummary {
            unit: unit.into(),
            p50: p.p50,
            p99: p.p99,
            max: self.max,
            max_tick: self.max_tick,
        })
    }
}

/// What a hil run produced; a run whose `sim.failure` is set exits 1 after its files are
/// written.
pub struct HilResult {
    pub sim: SimResult,
    pub precision: String,
    pub ipc: IpcSummary,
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

    fn pid(&self) -> Option<u32> {
        self.0.as_ref().map(Child::id)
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

/// The controller-node binary next to this one; the error names the build command of this
/// binary's own profile.
fn controller_node_exe() -> Result<PathBuf, PlantError> {
    let exe = std::env::current_exe().map_err(|e| PlantError::run(format!("current_exe: {e}")))?;
    let p = exe.with_file_name("controller-node");
    if p.exists() {
        return Ok(p);
    }
    let release = exe
        .parent()
        .and_then(Path::file_name)
        .is_some_and(|d| d == "release");
    Err(PlantError::usage(format!(
        "--spawn-controller: {} not found (build it: cargo build{} -p shm-bridge)",
        p.display(),
        if release { " --release" } else { "" }
    )))
}

fn link_error(e: LinkError) -> PlantError {
    match e {
        LinkError::InUse(m) | LinkError::Invalid(m) => PlantError::usage(m),
        LinkError::Failed(m) => PlantError::run(m),
    }
}

/// A run-specific service name: parallel runs and tests never collide.
pub fn fresh_service_name() -> String {
    format!("run-{}-{:08x}", std::process::id(), rand::random::<u32>())
}

/// The limits a command must keep, and their slack in the node's float type.
#[derive(Clone, Copy, Debug)]
struct Limits {
    tau_x: f64,
    tau_z: f64,
    dtau_x: f64,
    dtau_z: f64,
}

impl Limits {
    fn of(sc: &Scenario) -> Self {
        Limits {
            tau_x: sc.surge.tau_max,
            tau_z: sc.heading.tau_max,
            dtau_x: sc.surge.dtau_max,
            dtau_z: sc.heading.dtau_max,
        }
    }

    /// The command to apply after `prev` on the way to `target`: `target` itself when the
    /// rate limits allow it (bit for bit: a controller's own commands pass unchanged), else
    /// one rate limit's step toward it. So the safe command after a fault is approached, and
    /// a resumed controller's command rejoined, without breaking a limit.
    ///
    /// "Allow" is the same test as [`check`](Self::check)'s, with the slack of the node's
    /// float type: an f32 controller's dtau of 0.5000000042 is its own rounding, not a move
    /// to clamp (clamping it would make a lockstep f32 run differ from `simulate`'s).
    fn toward(&self, prev: (f64, f64), target: (f64, f64), precision: &str) -> (f64, f64) {
        let step = |p: f64, t: f64, rate: f64| {
            if (t - p).abs() <= rate + violation_slack(precision, rate) {
                t
            } else {
                p + rate.copysign(t - p)
            }
        };
        (
            step(prev.0, target.0, self.dtau_x),
            step(prev.1, target.1, self.dtau_z),
        )
    }

    /// What is wrong with command (tau_x, tau_z) after `prev` (the node's previous command,
    /// if it was for the previous tick), if anything.
    fn check(&self, c: (f64, f64), prev: Option<(f64, f64)>, precision: &str) -> Option<String> {
        let (tx, tz) = c;
        if !(tx.is_finite() && tz.is_finite()) {
            return Some(format!("non-finite command ({tx}, {tz})"));
        }
        let over = |v: f64, limit: f64| v > limit + violation_slack(precision, limit);
        if over(tx.abs(), self.tau_x) {
            return Some(format!("|tau_x| = {} beyond {}", tx.abs(), self.tau_x));
        }
        if over(tz.abs(), self.tau_z) {
            return Some(format!("|tau_z| = {} beyond {}", tz.abs(), self.tau_z));
        }
        if let Some((px, pz)) = prev {
            if over((tx - px).abs(), self.dtau_x) {
                return Some(format!("|dtau_x| = {} beyond {}", (tx - px).abs(), self.dtau_x));
            }
            if over((tz - pz).abs(), self.dtau_z) {
                return Some(format!("|dtau_z| = {} beyond {}", (tz - pz).abs(), self.dtau_z));
            }
        }
        None
    }
}

/// The hil [`ControlPort`]: the state over the link, the answer by the deadline, the fault
/// state machine, the figures of the link.
pub struct HilPort<'a, L: PlantLink> {
    link: L,
    opts: &'a HilOptions,
    ts: f64,
    run_id: u64,
    limits: Limits,
    child: ChildGuard,
    pacer: Pacer,
    pub monitor: FaultMonitor,
    round_trips: Histogram,
    memory: MemorySample,
    last: Option<CommandMsg>,
    /// The command the plant wants to apply this tick (the controller's, held, or safe)...
    applied: (f64, f64),
    /// ...and the one it applied last tick, which the rate limits count from.
    previous: (f64, f64),
    deadline_misses: usize,
    stale: usize,
    duplicates: usize,
    future: usize,
    foreign: usize,
    step_ns_sum: f64,
    answered: usize,
    precision_bits: u32,
    fallbacks: usize,
    budget_exits: usize,
    not_optimal: usize,
    waypoints_reached: usize,
    /// When the link was last asked about the node, and what it said.
    peer_checked: Option<(Instant, Peer)>,
    node_pids: Vec<u32>,
    /// Commands whose status says the node refused the measurement (or saw a time jump).
    refused: usize,
    target: TargetCosts,
}

impl<'a, L: PlantLink> HilPort<'a, L> {
    /// The port of run `run_id` over `link` (`child`: the spawned node, if any).
    fn new(link: L, opts: &'a HilOptions, scenario: &Scenario, run_id: u64, child: ChildGuard) -> Self {
        HilPort {
            link,
            opts,
            ts: scenario.ts,
            run_id,
            limits: Limits::of(scenario),
            child,
            pacer: Pacer::new(Duration::from_secs_f64(scenario.ts / opts.rate_scale)),
            monitor: FaultMonitor::default(),
            round_trips: Histogram::default(),
            memory: MemorySample::default(),
            last: None,
            applied: (0.0, 0.0),
            previous: (0.0, 0.0),
            deadline_misses: 0,
            stale: 0,
            duplicates: 0,
            future: 0,
            foreign: 0,
            step_ns_sum: 0.0,
            answered: 0,
            precision_bits: 64,
            fallbacks: 0,
            budget_exits: 0,
            not_optimal: 0,
            waypoints_reached: 0,
            peer_checked: None,
            node_pids: Vec::new(),
            refused: 0,
            target: TargetCosts::default(),
        }
    }

    fn precision(&self) -> &'static str {
        if self.precision_bits == 32 {
            "f32"
        } else {
            "f64"
        }
    }

    /// Waits for the node's handshake (its READY for this run), offering the configuration
    /// meanwhile.
    fn connect(&mut self, stop: &StopFlag) -> Result<(), PlantError> {
        let until = Instant::now() + self.opts.connect_timeout;
        loop {
            self.link.offer_config().map_err(link_error)?;
            let slice = (Instant::now() + Duration::from_millis(1)).min(until);
            if let Some(c) = self
                .link
                .recv_command(slice, &|| stop.requested().is_some())
                .map_err(link_error)?
            {
                if c.run_id == self.run_id
                    && c.kind == COMMAND_READY
                    && c.protocol != shm_bridge::messages::PROTOCOL
                {
                    return Err(PlantError::run(format!(
                        "the controller node (pid {}) speaks protocol {} and this plant {}: it is another build; rebuild both (cargo build --release, and for --link qemu cd controller/firmware && cargo build --release)",
                        c.node_pid,
                        c.protocol,
                        shm_bridge::messages::PROTOCOL
                    )));
                }
                if c.run_id == self.run_id && c.kind == COMMAND_READY {
                    self.precision_bits = c.precision_bits;
                    self.monitor.heard();
                    return Ok(());
                }
                if c.run_id == self.run_id && c.kind == COMMAND_REFUSED {
                    return Err(PlantError::run(format!(
                        "the controller node (pid {}, f{}) cannot build a controller from this run's configuration; its stderr says why",
                        c.node_pid, c.precision_bits
                    )));
                }
                self.foreign += usize::from(c.run_id != self.run_id);
            }
            if let Some(sig) = stop.requested() {
                // Nothing ran: nothing of an earlier run in the output directory is touched.
                return Err(PlantError::signal(
                    sig,
                    format!(
                        "{} while waiting for the controller node: no run, nothing written",
                        shm_bridge::signals::signal_name(sig)
                    ),
                ));
            }
            if Instant::now() >= until || self.child.exited() {
                return Err(PlantError::run(format!(
                    "no controller node connected to {} within {:.1} s",
                    self.link.name(),
                    self.opts.connect_timeout.as_secs_f64()
                )));
            }
        }
    }

    /// What is known of the node: a spawned child that exited is gone at once; the link's
    /// answer (a listing of iceoryx2's nodes, costly next to a 1 ms tick) is asked at most
    /// every [`LIVENESS_SLICE`] and remembered in between.
    fn peer(&mut self) -> Peer {
        if self.child.exited() {
            return Peer::Gone;
        }
        let fresh = self
            .peer_checked
            .is_some_and(|(at, _)| at.elapsed() < LIVENESS_SLICE);
        if !fresh {
            self.peer_checked = Some((Instant::now(), self.link.node()));
        }
        self.peer_checked.map_or(Peer::Unknown, |(_, p)| p)
    }
}

impl<L: PlantLink> ControlPort for HilPort<'_, L> {
    fn exchange(
        &mut self,
        k: usize,
        t: f64,
        s: &VesselState<f64>,
        stop: &StopFlag,
    ) -> Result<Exchange, PlantError> {
        let paced = self.opts.mode == HilMode::Paced;
        if paced {
            self.pacer.start_tick(k);
        }
        if self.monitor.in_fault() {
            // A restarted node needs the configuration: keep offering it.
            self.link.offer_config().map_err(link_error)?;
        }
        let sent_ns = monotonic_ns();
        let sent = Instant::now();
        self.link
            .send_state(&StateMsg {
                run_id: self.run_id,
                seq: k as u64,
                t,
                state: s.to_array(),
                sent_ns,
                status: STATE_RUN,
                _reserved: 0,
            })
            .map_err(link_error)?;
        // Paced: the end of the tick. Lockstep: the fault timeout (shorter while in a fault,
        // where the tick only gives a restarted node the chance to answer).
        let (deadline_ns, deadline) = if paced {
            let d = self.pacer.deadline_ns(k);
            (d, instant_at(d))
        } else {
            let wait = if self.monitor.in_fault() {
                self.opts.deadline.min(FAULT_WAIT)
            } else {
                self.opts.deadline
            };
            (u64::MAX, sent + wait)
        };
        let stopped = || stop.requested().is_some();
        let mut reply: Option<CommandMsg> = None;
        let mut late = false;
        let mut peer = Peer::Unknown;
        loop {
            let until = if paced {
                deadline
            } else {
                deadline.min(Instant::now() + LIVENESS_SLICE)
            };
            match self.link.recv_command(until, &stopped).map_err(link_error)? {
                Some(c) if c.run_id != self.run_id => self.foreign += 1,
                Some(c) if c.kind == COMMAND_REFUSED => {
                    log::warn!(
                        "plant: a controller node (pid {}) cannot serve this run's configuration",
                        c.node_pid
                    );
                }
                Some(c) if c.kind == COMMAND_READY => {
                    self.monitor.heard();
                    self.precision_bits = c.precision_bits;
                    log::warn!(
                        "plant: a controller node (pid {}) joined the run at tick {k}",
                        c.node_pid
                    );
                }
                Some(c) if c.seq == k as u64 => {
                    self.round_trips.record(sent.elapsed().as_nanos() as u64);
                    reply = Some(c);
                    // Copies of it already queued are duplicates (later ones count as stale
                    // at the next tick).
                    let now = Instant::now();
                    while let Some(d) = self.link.recv_command(now, &stopped).map_err(link_error)? {
                        if d.run_id != self.run_id {
                            self.foreign += 1;
                        } else if d.kind != COMMAND_STEP {
                            // A (replacement) node's handshake: it is there.
                            self.monitor.heard();
                        } else if d.seq == k as u64 {
                            self.duplicates += 1;
                        } else {
                            self.stale += usize::from(d.seq < k as u64);
                            self.future += usize::from(d.seq > k as u64);
                        }
                    }
                    break;
                }
                Some(c) if c.seq < k as u64 => {
                    // A late answer (or a late copy of one): the node is alive, only slow.
                    self.stale += 1;
                    late = true;
                    self.monitor.heard();
                }
                Some(_) => self.future += 1,
                None => {
                    if stopped() {
                        return Ok(Exchange::default());
                    }
                    if Instant::now() >= deadline {
                        break;
                    }
                    if !paced {
                        peer = self.peer();
                        if peer == Peer::Gone {
                            break;
                        }
                    }
                }
            }
        }
        // The command counts from the time the node sent it, not from when this process
        // looked: a reply found on a late wake-up was on time if it was sent in time.
        if let Some(c) = reply.filter(|c| paced && c.sent_ns > deadline_ns) {
            log::debug!(
                "plant: command {} sent {} ns after its deadline",
                c.seq,
                c.sent_ns - deadline_ns
            );
            self.stale += 1;
            late = true;
            reply = None;
        }
        let mut end_after = None;
        match reply {
            Some(c) => {
                let prev = self
                    .last
                    .filter(|l| l.seq + 1 == c.seq && !self.monitor.in_fault())
                    .map(|l| (l.tau_x, l.tau_z));
                let precision = if c.precision_bits == 32 { "f32" } else { "f64" };
                match self.limits.check((c.tau_x, c.tau_z), prev, precision) {
                    Some(why) => {
                        self.monitor.bad_command(k, t, why);
                        self.applied = self.opts.safe_command;
                    }
                    None => {
                        if self.monitor.answered(k) {
                            log::warn!("plant: the controller answers again at tick {k}; resuming");
                        }
                        self.applied = (c.tau_x, c.tau_z);
                        if self.node_pids.last() != Some(&c.node_pid) {
                            self.node_pids.push(c.node_pid);
                        }
                    }
                }
                if let Some(tc) = self.link.target_cost(c.seq) {
                    self.target.record(k, tc);
                }
                self.step_ns_sum += c.step_ns as f64;
                self.answered += 1;
                self.precision_bits = c.precision_bits;
                self.fallbacks += usize::from(c.status == STATUS_QP_FALLBACK);
                self.budget_exits += usize::from(c.status == STATUS_BUDGET_EXIT);
                self.refused += usize::from(c.status == STATUS_INVALID_MEASUREMENT);
                self.not_optimal += usize::from(c.status != 0);
                self.waypoints_reached = c.waypoints_reached as usize;
                self.last = Some(c);
            }
            None => {
                self.deadline_misses += 1;
                if peer == Peer::Unknown {
                    peer = self.peer();
                }
                let timed_out = !paced;
                // A paced tick the plant itself began at or past its deadline (catching up
                // after the plant was paused, or a late start on a loaded machine) gave the
                // node no time: the miss is the plant's, not the node's silence. (Counting it
                // as silence declared a node `stalled` after a 1 s SIGSTOP of the plant when
                // the node's late answers did not come in 5 of the catch-up ticks.)
                let plant_late = paced && sent_ns >= deadline_ns;
                if !plant_late || peer == Peer::Gone {
                    self.monitor
                        .missed(k, t, late, peer, timed_out, self.opts.stall_ticks);
                }
                // Otherwise: zero-order hold of the last command.
            }
        }
        if self.monitor.in_fault() {
            self.applied = self.opts.safe_command;
            match self.opts.on_fault {
                OnFault::Stop => {
                    let f = self.monitor.faults.last();
                    end_after = Some(format!(
                        "controller fault `{}` at tick {k} (t = {t:.1} s)",
                        f.map_or("?", |f| f.kind.as_str())
                    ));
                }
                OnFault::Wait => {
                    if self
                        .monitor
                        .fault_age()
                        .is_some_and(|a| a > self.opts.reconnect_timeout)
                    {
                        end_after = Some(format!(
                            "no controller node answered within {:.1} s after the fault at tick {}",
                            self.opts.reconnect_timeout.as_secs_f64(),
                            self.monitor.faults.last().map_or(k, |f| f.tick)
                        ));
                    }
                }
            }
        }
        if k == MEMORY_WARMUP_TICKS {
            // After the tick's command is in hand: two /proc reads must not cost a deadline.
            self.memory.plant_rss_kib_start = rss_kib(std::process::id());
            self.memory.node_rss_kib_start = self.child.pid().and_then(rss_kib);
        }
        let command = self.limits.toward(self.previous, self.applied, self.precision());
        self.previous = command;
        let tele = self.last.unwrap_or_default();
        let this_tick = self.monitor.last_answered() == Some(k);
        Ok(Exchange {
            command: Some(command),
            telemetry: TickTelemetry {
                psi_d: tele.psi_d,
                u_d: tele.u_d,
                y_e: tele.y_e,
                leg: tele.leg as usize,
                pc: tele.pc,
                qp_iter_heading: if this_tick { tele.qp_iter_heading } else { 0 },
                qp_iter_surge: if this_tick { tele.qp_iter_surge } else { 0 },
            },
            end_after,
        })
    }
}

/// Runs a scenario with the controller in another process, streaming the rows to
/// `trajectory` (if given) as the run goes.
pub fn run_hil(
    scenario: &Scenario,
    opts: &HilOptions,
    out: &Path,
    stop: &StopFlag,
    progress: &std::sync::Arc<std::sync::atomic::AtomicU64>,
) -> Result<HilResult, PlantError> {
    let config = scenario
        .controller_config::<f64>(opts.method)
        .map_err(PlantError::usage)?;
    let run_id: u64 = rand::random();
    let cfg_msg = ConfigMsg::encode(run_id, scenario.param_set(), &config);
    let run = Run {
        scenario,
        opts,
        out,
        stop,
        progress,
        run_id,
    };
    match &opts.link {
        LinkSpec::Iceoryx => run_iceoryx(run, &cfg_msg),
        LinkSpec::Qemu { firmware } => {
            // QEMU's start (its UART socket) has a time of its own; --connect-timeout is the
            // node's handshake after it.
            let node = QemuNode::start(firmware, QEMU_START_TIMEOUT, opts.mcu_clock).map_err(link_error)?;
            let service = node.socket().display().to_string();
            match opts.inject_bit_flips {
                Some(n) => serial(run, BitFlipper::new(node, n), &cfg_msg, service),
                None => serial(run, node, &cfg_msg, service),
            }
        }
        LinkSpec::Serial { path, baud } => {
            let dev = SerialDevice::open(path, *baud).map_err(link_error)?;
            match opts.inject_bit_flips {
                Some(n) => serial(run, BitFlipper::new(dev, n), &cfg_msg, path.clone()),
                None => serial(run, dev, &cfg_msg, path.clone()),
            }
        }
    }
}

/// What a run is, whatever its link.
struct Run<'a> {
    scenario: &'a Scenario,
    opts: &'a HilOptions,
    out: &'a Path,
    stop: &'a StopFlag,
    progress: &'a std::sync::Arc<std::sync::atomic::AtomicU64>,
    run_id: u64,
}

fn serial<S: ByteStream>(
    run: Run<'_>,
    stream: S,
    cfg_msg: &ConfigMsg,
    service: String,
) -> Result<HilResult, PlantError> {
    // --mcu-clock: the firmware keeps the period itself (SysTick), the plant its own;
    // otherwise the firmware answers each state at once.
    let period = (run.opts.mode == HilMode::Paced && run.opts.mcu_clock)
        .then(|| Duration::from_secs_f64(run.scenario.ts / run.opts.rate_scale));
    let link = SerialPlant::new(stream, cfg_msg, period).map_err(link_error)?;
    drive(run, link, ChildGuard(None), service)
}

fn run_iceoryx(run: Run<'_>, cfg_msg: &ConfigMsg) -> Result<HilResult, PlantError> {
    let opts = run.opts;
    let service = opts.service.clone().unwrap_or_else(fresh_service_name);
    let link = IceoryxPlant::open(&service, opts.wait, cfg_msg).map_err(link_error)?;
    let mut child = ChildGuard(None);
    if opts.spawn {
        let exe = controller_node_exe()?;
        let mut cmd = Command::new(&exe);
        cmd.args([
            "--service",
            &service,
            "--precision",
            opts.precision.name(),
            "--wait",
            opts.wait.name(),
        ]);
        // Its own process group: a Ctrl-C at the terminal reaches the plant only, which
        // stops the run at a tick boundary and ends the node's run itself.
        #[cfg(unix)]
        std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
        let c = cmd
            .spawn()
            .map_err(|e| PlantError::run(format!("cannot start {}: {e}", exe.display())))?;
        child.0 = Some(c);
    } else {
        eprintln!("plant: waiting for `controller-node --service {service}`");
    }
    drive(run, link, child, service)
}

/// The run over `link` (`child`: the spawned node process, if any), from the handshake to
/// the end message.
fn drive<L: PlantLink>(
    run: Run<'_>,
    link: L,
    child: ChildGuard,
    service: String,
) -> Result<HilResult, PlantError> {
    let Run {
        scenario,
        opts,
        out,
        stop,
        progress,
        run_id,
    } = run;
    let mut port = HilPort::new(link, opts, scenario, run_id, child);
    port.connect(stop)?;
    // The run owns its service and has its node: now the files of an earlier run in `out`
    // go (not before: a refused second plant must not touch the first one's files).
    crate::output::remove_owned(out, &["trajectory.csv", "summary.json"])?;
    let trajectory = out.join("trajectory.csv");
    let mut sink = RowSink::new(
        opts.keep_trajectory.then_some(trajectory.as_path()),
        opts.keep_trajectory,
    )?
    .with_progress(progress);
    let start = Instant::now();
    let end = run_loop(scenario, opts.seed, &mut port, &mut sink, stop)?;
    let rows = sink.finish()?;
    let wall = start.elapsed().as_secs_f64();
    // A run that reached its end while a fault still held did not run its controller to the
    // end: it is not a success (the files say what happened).
    let failure = end.failure.clone().or_else(|| {
        if end.stopped.is_some() {
            return None;
        }
        if let Some(f) = port.monitor.faults.last().filter(|_| port.monitor.in_fault()) {
            return Some(format!(
                "the run ended in a controller fault (`{}` since tick {})",
                f.kind, f.tick
            ));
        }
        // As in simulate: the node measures the plant's exact state, so a measurement it
        // refuses means the state left what the controller can handle.
        if port.refused > 0 {
            return Some(format!(
                "the controller refused {} of {} measurements (beyond its plausibility limits) and returned its safe command",
                port.refused, end.ticks
            ));
        }
        // A node too slow for every tick never controlled the vessel: the run held its
        // initial command throughout, which is not the closed loop it would claim to be.
        (end.ticks > 0 && port.node_pids.is_empty()).then(|| {
            format!(
                "no command of the node arrived in time in any of the {} ticks",
                end.ticks
            )
        })
    });
    // End of run: the node exits on this (a dead plant is noticed by the node itself).
    let _ = port.link.send_state(&StateMsg {
        run_id,
        seq: end.ticks as u64,
        t: end.ticks as f64 * port.ts,
        state: end.final_state.to_array(),
        sent_ns: monotonic_ns(),
        status: STATE_END,
        _reserved: 0,
    });
    port.memory.plant_rss_kib_end = rss_kib(std::process::id());
    port.memory.node_rss_kib_end = port.child.pid().and_then(rss_kib);
    let paced = opts.mode == HilMode::Paced;
    let ipc = IpcSummary {
        mode: opts.mode.name().into(),
        wait: opts.wait.name().into(),
        link: port.link.name(),
        service,
        run_id: format!("{run_id:016x}"),
        ticks: end.ticks,
        deadline_misses: port.deadline_misses,
        plant_overruns: port.pacer.overruns,
        stale_commands: port.stale,
        duplicate_commands: port.duplicates,
        future_commands: port.future,
        foreign_commands: port.foreign,
        bad_commands: port.monitor.bad_commands,
        node_pids: std::mem::take(&mut port.node_pids),
        round_trip_ns: port.round_trips.percentiles(),
        tick_jitter_ns: paced.then(|| port.pacer.jitter.percentiles()),
        controller_step_ns_mean: if port.answered > 0 {
            port.step_ns_sum / port.answered as f64
        } else {
            0.0
        },
        ticks_per_second: end.ticks as f64 / wall.max(1e-9),
        memory: port.memory,
        faults: std::mem::take(&mut port.monitor.faults),
        target_cost: port.target.summary(),
        frames: port.link.frame_counts(),
    };
    let precision = port.precision().to_string();
    let sim = SimResult {
        waypoints_reached: port.waypoints_reached,
        final_state: end.final_state,
        rows,
        qp_fallbacks: port.fallbacks,
        budget_exits: port.budget_exits,
        qp_not_optimal: port.not_optimal,
        invalid_measurements: port.refused,
        failure,
        stopped: end.stopped,
        timing: Timing {
            run_wall_s: wall,
            ..Timing::default()
        },
    };
    drop(port);
    Ok(HilResult { sim, precision, ipc })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stepping::RowSink;
    use shm_bridge::COMMAND_STEP;

    /// A link whose node answers every state at once, but which hands each answer to the
    /// plant only after the tick's deadline (a late wake-up). The answers to even ticks were
    /// sent right after their state (on time); those to odd ticks after the deadline.
    struct LateLookLink {
        period_ns: u64,
        pending: Option<(StateMsg, u64)>,
        run_id: u64,
        ready: bool,
    }

    impl PlantLink for LateLookLink {
        fn offer_config(&mut self) -> Result<(), LinkError> {
            Ok(())
        }
        fn send_state(&mut self, s: &StateMsg) -> Result<(), LinkError> {
            self.pending = Some((*s, monotonic_ns()));
            Ok(())
        }
        fn recv_command(
            &mut self,
            deadline: Instant,
            _: &dyn Fn() -> bool,
        ) -> Result<Option<CommandMsg>, LinkError> {
            if !self.ready {
                self.ready = true;
                return Ok(Some(CommandMsg::ready(self.run_id, 64)));
            }
            let Some((s, sent)) = self.pending.take() else {
                return Ok(None);
            };
            // Look late: past the tick's deadline (at most one period after the state).
            let look = (deadline + Duration::from_micros(300)).max(Instant::now());
            while Instant::now() < look {
                std::hint::spin_loop();
            }
            let on_time = s.seq % 2 == 0;
            Ok(Some(CommandMsg {
                run_id: self.run_id,
                seq: s.seq,
                t: s.t,
                kind: COMMAND_STEP,
                precision_bits: 64,
                sent_ns: if on_time {
                    sent + self.period_ns / 10
                } else {
                    monotonic_ns()
                },
                ..CommandMsg::default()
            }))
        }
        fn node(&mut self) -> Peer {
            Peer::Alive
        }
        fn name(&self) -> String {
            "late-look test link".into()
        }
    }

    fn options(rate_scale: f64) -> HilOptions {
        HilOptions {
            link: LinkSpec::Iceoryx,
            inject_bit_flips: None,
            mcu_clock: false,
            method: ControllerKind::Mbd,
            mode: HilMode::Paced,
            rate_scale,
            wait: WaitMode::Poll,
            spawn: false,
            service: None,
            precision: Precision::F64,
            seed: None,
            deadline: LOCKSTEP_DEADLINE,
            connect_timeout: Duration::from_secs(1),
            on_fault: OnFault::Stop,
            reconnect_timeout: Duration::from_secs(1),
            safe_command: (0.0, 0.0),
            stall_ticks: 1_000_000,
            keep_trajectory: true,
        }
    }

    /// A miss is judged from when the node sent the command against the tick's deadline,
    /// not from when the plant looked: every answer here is seen after its deadline, and
    /// only the ones sent after it are misses.
    #[test]
    fn a_miss_is_the_command_sent_after_the_deadline_not_the_one_seen_late() {
        let mut sc = Scenario::builtin("paper").unwrap();
        sc.duration = 4.0; // 40 ticks
                           // A 50 ms period: an on-time answer is stamped 5 ms after its state, so it counts on
                           // time unless the plant itself starts a tick 45 ms late. At 5 ms (2 ms of slack) a
                           // loaded machine's late starts made 1 to 14 of the even ticks misses.
        let opts = options(2.0);
        let run_id = 7;
        let link = LateLookLink {
            period_ns: 50_000_000,
            pending: None,
            run_id,
            ready: false,
        };
        let mut port = HilPort::new(link, &opts, &sc, run_id, ChildGuard(None));
        let stop = StopFlag::never();
        port.connect(&stop).unwrap();
        let mut sink = RowSink::new(None, true).unwrap();
        let end = run_loop(&sc, None, &mut port, &mut sink, &stop).unwrap();
        assert_eq!(end.ticks, 40);
        assert_eq!(port.deadline_misses, 20, "the 20 odd ticks, sent late");
        assert_eq!(port.stale, 20, "their late commands are dropped");
        assert_eq!(port.answered, 20, "the even ticks' commands were on time");
    }

    #[test]
    fn the_fault_monitor_tells_slow_from_stalled_from_dead() {
        let mut m = FaultMonitor::default();
        m.heard();
        assert!(!m.answered(0));
        // Slow: late answers keep coming.
        for k in 1..10 {
            assert_eq!(m.missed(k, 0.0, true, Peer::Alive, false, 3), None);
        }
        // Silent but for less than the minimum silence: not yet a stall.
        assert_eq!(m.missed(10, 0.0, false, Peer::Alive, false, 3), None);
        assert_eq!(m.missed(11, 0.0, false, Peer::Alive, false, 3), None);
        assert_eq!(m.missed(12, 0.0, false, Peer::Alive, false, 3), None);
        std::thread::sleep(STALL_MIN_SILENCE);
        assert_eq!(m.missed(13, 1.3, false, Peer::Alive, false, 3), Some("stalled"));
        assert!(m.in_fault());
        assert_eq!(
            m.missed(14, 1.4, false, Peer::Gone, false, 3),
            None,
            "one fault at a time"
        );
        assert!(m.answered(20), "an answer ends the fault");
        assert_eq!(m.faults[0].resumed_tick, Some(20));
        assert_eq!(m.faults[0].detected_after_ticks, 13);
        // Dead: at once, whatever the silence.
        assert_eq!(m.missed(21, 2.1, false, Peer::Gone, false, 3), Some("died"));
        m.answered(22);
        m.bad_command(23, 2.3, "|tau_z| = 10 beyond 1".into());
        assert_eq!(m.faults[2].kind, "bad_command");
        assert_eq!(m.bad_commands, 1);
    }

    #[test]
    fn a_command_beyond_the_limits_or_their_rates_is_bad() {
        let sc = Scenario::builtin("paper").unwrap();
        let l = Limits::of(&sc);
        assert_eq!(l.check((5.0, 1.0), None, "f64"), None, "at the limits");
        assert!(l.check((5.0 + 1e-6, 0.0), None, "f64").is_some());
        assert!(l.check((0.0, -1.1), None, "f64").is_some());
        assert!(l.check((f64::NAN, 0.0), None, "f64").is_some());
        assert_eq!(l.check((0.0, 0.5), Some((0.0, 0.0)), "f64"), None);
        assert!(l
            .check((0.0, 0.6), Some((0.0, 0.0)), "f64")
            .unwrap()
            .contains("dtau_z"));
        // f32 rounding at a limit is not a fault.
        assert_eq!(l.check((0.0, 1.0 + 1e-7), None, "f32"), None);
    }

    #[test]
    fn the_safe_command_is_approached_at_the_rate_limits_and_a_good_command_passes_bit_for_bit() {
        let l = Limits::of(&Scenario::builtin("paper").unwrap());
        // From a hard turn (tau_z 0.9) to the safe command 0: two steps of dtau_z = 0.5.
        assert_eq!(l.toward((2.3, 0.9), (0.0, 0.0), "f64"), (0.0, 0.4));
        assert_eq!(l.toward((0.0, 0.4), (0.0, 0.0), "f64"), (0.0, 0.0));
        // Within the rates: the target exactly, not prev + (target - prev).
        let (p, t) = ((0.1f64, 0.3f64), (0.1 + 1.0 / 3.0, 0.3 - 0.1 / 7.0));
        assert_eq!(l.toward(p, t, "f64"), t);
        // An f32 controller's rounding at the rate limit passes as it is (found by review:
        // it was clamped, and lockstep f32 runs on `sharp` differed from `simulate`).
        let t32 = (0.0, 0.5000000042);
        assert_eq!(l.toward((0.0, 0.0), t32, "f32"), t32);
        assert_eq!(l.toward((0.0, 0.0), t32, "f64"), (0.0, 0.5));
    }
}
