//! The figures of a hil run: nanosecond histograms in fixed memory, resident memory, the
//! target's per-tick cost, and `ipc` of summary.json that holds them.

use crate::hil::monitor::Fault;
use serde::Serialize;
use shm_bridge::{FrameCounts, TargetCost};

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
    /// The way-points the node reports it has reached (its own telemetry, as the node's:
    /// the summary's `waypoints_reached` is the plant's own count).
    pub node_waypoints_reached: usize,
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
pub struct TargetCosts {
    unit: Option<&'static str>,
    hist: Histogram,
    max: u64,
    max_tick: usize,
}

impl TargetCosts {
    pub fn record(&mut self, k: usize, c: TargetCost) {
        self.unit = Some(c.unit);
        self.hist.record(c.count);
        if c.count > self.max || self.hist.n == 1 {
            self.max = c.count;
            self.max_tick = k;
        }
    }

    pub fn summary(&self) -> Option<TargetCostSummary> {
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
