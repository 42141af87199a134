//! The options of a hil run: a type per link ([`SharedMemory`], [`Qemu`], [`Serial`]) and
//! the options every link shares, all checked in one place ([`HilOptions::check`], which
//! [`run_hil`](super::run_hil) calls first), so a library caller gets the same refusals as
//! the command line.

use plant_sim::{PlantError, Precision, Scenario};
use shm_bridge::WaitMode;
use std::path::PathBuf;
use std::time::Duration;

/// Lockstep: how long the plant waits for a command before the silence is a fault, unless
/// `--deadline-ms` says otherwise. Independent of Ts: in lockstep a late command is a fault
/// after this timeout, never a different trajectory.
pub const LOCKSTEP_DEADLINE: Duration = Duration::from_secs(1);

/// The range of `--rate-scale`.
pub const RATE_SCALE_RANGE: (f64, f64) = (1e-3, 1e4);
/// The shortest paced period, s (10 us).
pub const MIN_PERIOD: f64 = 1e-5;
/// The periods the firmware's SysTick can keep (`--mcu-clock`), s.
pub const MCU_PERIOD_RANGE: (f64, f64) = (1e-3, 1.3);
/// The longest `--deadline-ms`, ms (an hour).
pub const MAX_DEADLINE_MS: f64 = 3.6e6;
/// The longest `--connect-timeout` and `--reconnect-timeout`, s (an hour).
pub const MAX_TIMEOUT_S: f64 = 3600.0;
/// The range of `--stall-ticks`.
pub const STALL_TICKS_RANGE: (u32, u32) = (1, 1_000_000);
/// The baud rates `--link serial:PATH,BAUD` takes.
pub const BAUD_RANGE: (u32, u32) = (300, 4_000_000);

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

/// Which controller node a shared-memory run talks to.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum NodeSource {
    /// Start `controller-node` as a child process, in this float type, on a fresh service.
    Spawn(Precision),
    /// Connect to a node started by hand on this service (its own `--precision` decides).
    Service(String),
}

/// iceoryx2 shared memory to a `controller-node` process.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SharedMemory {
    pub node: NodeSource,
    /// Block on iceoryx2 events, or busy-poll.
    pub wait: WaitMode,
}

/// The node firmware (an ELF) under QEMU's mps2-an386, its UART on a unix socket.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Qemu {
    pub firmware: PathBuf,
    /// Paced: the MCU keeps the period itself (SysTick) instead of answering each state.
    pub mcu_clock: bool,
    /// Fault injection for tests: a bit flipped in every n-th frame each way.
    pub bit_flips: Option<u64>,
}

/// The node firmware on a board at the end of a serial device.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Serial {
    pub path: String,
    pub baud: u32,
    /// Paced: the MCU keeps the period itself (SysTick).
    pub mcu_clock: bool,
    /// Fault injection for tests: a bit flipped in every n-th frame each way.
    pub bit_flips: Option<u64>,
}

/// The link to the controller node.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Link {
    SharedMemory(SharedMemory),
    Qemu(Qemu),
    Serial(Serial),
}

impl Link {
    /// The default baud rate of `--link serial:PATH`.
    pub const DEFAULT_BAUD: u32 = 115_200;

    /// Whether the node is the firmware (f32, started or reached by the plant itself).
    pub fn is_firmware(&self) -> bool {
        !matches!(self, Link::SharedMemory(_))
    }

    /// Paced, node firmware: whether the MCU keeps the period.
    pub fn mcu_clock(&self) -> bool {
        match self {
            Link::SharedMemory(_) => false,
            Link::Qemu(q) => q.mcu_clock,
            Link::Serial(s) => s.mcu_clock,
        }
    }

    /// How the plant waits for the node's messages (a byte link blocks on poll(2): events).
    pub fn wait(&self) -> WaitMode {
        match self {
            Link::SharedMemory(s) => s.wait,
            _ => WaitMode::Event,
        }
    }

    /// The float type of the node, where the plant knows it before the handshake.
    pub fn precision(&self) -> Option<Precision> {
        match self {
            Link::SharedMemory(SharedMemory {
                node: NodeSource::Spawn(p),
                ..
            }) => Some(*p),
            Link::SharedMemory(_) => None,
            Link::Qemu(_) | Link::Serial(_) => Some(Precision::F32),
        }
    }

    /// Parses `serial:PATH[,BAUD]` (the rest of `--link serial:...`).
    pub fn parse_serial(rest: &str) -> Result<(String, u32), PlantError> {
        let (path, baud) = match rest.rsplit_once(',') {
            Some((p, b)) => {
                let baud = b
                    .parse::<u32>()
                    .ok()
                    .filter(|b| (BAUD_RANGE.0..=BAUD_RANGE.1).contains(b))
                    .ok_or_else(|| {
                        PlantError::usage(format!(
                            "--link serial:PATH,BAUD: the baud rate must be an integer in [{}, {}], got {b:?}",
                            BAUD_RANGE.0, BAUD_RANGE.1
                        ))
                    })?;
                (p, baud)
            }
            None => (rest, Self::DEFAULT_BAUD),
        };
        if path.is_empty() {
            return Err(PlantError::usage("--link serial:PATH[,BAUD]: no device path"));
        }
        Ok((path.to_string(), baud))
    }
}

/// Options of a hil run (`plant hil --help` gives each one's meaning).
#[derive(Clone, Debug)]
pub struct HilOptions {
    /// The link to the node and what only that link has.
    pub link: Link,
    pub method: controller::ControllerKind,
    pub mode: HilMode,
    /// Paced: the 10 Hz loop runs at rate-scale times real time.
    pub rate_scale: f64,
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

impl HilOptions {
    /// Options with the command line's defaults for `link`.
    pub fn new(link: Link, method: controller::ControllerKind, mode: HilMode) -> Self {
        HilOptions {
            link,
            method,
            mode,
            rate_scale: 1.0,
            seed: None,
            deadline: LOCKSTEP_DEADLINE,
            connect_timeout: Duration::from_secs(10),
            on_fault: OnFault::Stop,
            reconnect_timeout: Duration::from_secs(30),
            safe_command: (0.0, 0.0),
            stall_ticks: crate::hil::monitor::STALL_TICKS,
            keep_trajectory: true,
        }
    }

    /// Every check of the options against each other and the scenario, with a message
    /// naming the option (`PlantError::Input`): the one place they are checked.
    pub fn check(&self, sc: &Scenario) -> Result<(), PlantError> {
        let bad = |m: String| Err(PlantError::usage(m));
        if let Some((i, _)) = sc.fault.iter().enumerate().find(|(_, f)| f.kind == "kill") {
            // Over a link the plant kills the node it started (the node process, or QEMU) and
            // starts it again; it must wait for the new one rather than stop at the death it
            // is about to see. A board on a serial line is not the plant's to kill.
            let spawned = match &self.link {
                Link::SharedMemory(s) => matches!(s.node, NodeSource::Spawn(_)),
                Link::Qemu(_) => true,
                Link::Serial(_) => false,
            };
            if !spawned || self.on_fault != OnFault::Wait {
                return bad(format!(
                    "scenario {}: fault[{i}] kills the node: over a link that needs --on-fault wait and a node the plant starts itself, --link iceoryx2 with --spawn-controller or --link qemu (the plant kills the node it started and starts it again; a board on a serial line it cannot); in-process, plant simulate",
                    sc.name
                ));
            }
        }
        match &self.link {
            Link::SharedMemory(s) => {
                if let NodeSource::Service(name) = &s.node {
                    shm_bridge::iceoryx::validate_service(name)
                        .map_err(|e| PlantError::usage(e.to_string()))?;
                }
            }
            Link::Qemu(q) => {
                if !q.firmware.is_file() {
                    return bad(format!(
                        "--link qemu: the node firmware {} is not there (build it: cd controller/firmware && cargo build --release)",
                        q.firmware.display()
                    ));
                }
            }
            Link::Serial(s) => {
                if !(BAUD_RANGE.0..=BAUD_RANGE.1).contains(&s.baud) {
                    return bad(format!(
                        "--link serial:PATH,BAUD: the baud rate must be in [{}, {}], got {}",
                        BAUD_RANGE.0, BAUD_RANGE.1, s.baud
                    ));
                }
            }
        }
        let bit_flips = match &self.link {
            Link::Qemu(q) => q.bit_flips,
            Link::Serial(s) => s.bit_flips,
            Link::SharedMemory(_) => None,
        };
        if bit_flips.is_some_and(|n| n < 2) {
            return bad("--inject-bit-flips must be at least 2".into());
        }
        // The node builds its controller in its own float type: the scenario must hold in it.
        let precision = self.link.precision().unwrap_or(Precision::F64);
        sc.check(precision)
            .map_err(|e| PlantError::usage(format!("scenario {}: {e}", sc.name)))?;
        let (tx, tz) = self.safe_command;
        if !(tx.is_finite() && tz.is_finite()) || tx.abs() > sc.surge.tau_max || tz.abs() > sc.heading.tau_max
        {
            return bad(format!(
                "--safe-command {tx:?},{tz:?} is outside the scenario's limits |tau_x| <= {}, |tau_z| <= {}",
                sc.surge.tau_max, sc.heading.tau_max
            ));
        }
        let (lo, hi) = RATE_SCALE_RANGE;
        if !(lo..=hi).contains(&self.rate_scale) {
            return bad(format!(
                "--rate-scale must be in [{lo}, {hi}], got {:?}",
                self.rate_scale
            ));
        }
        let period = sc.ts / self.rate_scale;
        if self.link.mcu_clock() {
            if self.mode != HilMode::Paced {
                return bad("--mcu-clock goes with --mode paced and --link qemu or serial:PATH".into());
            }
            let (lo, hi) = MCU_PERIOD_RANGE;
            if !(lo..=hi).contains(&period) {
                return bad(format!(
                    "--mcu-clock: the firmware keeps a period of 1 ms to 1.3 s (SysTick), and ts / --rate-scale is {period:.3e} s"
                ));
            }
        }
        if period < MIN_PERIOD {
            return bad(format!(
                "--rate-scale {} makes a period of {period:.3e} s: at least 10 us",
                self.rate_scale
            ));
        }
        let ms = self.deadline.as_secs_f64() * 1e3;
        if !(ms > 0.0 && ms <= MAX_DEADLINE_MS) {
            return bad(format!(
                "--deadline-ms must be in (0, {MAX_DEADLINE_MS}], got {ms:?}"
            ));
        }
        for (name, d) in [
            ("--connect-timeout", self.connect_timeout),
            ("--reconnect-timeout", self.reconnect_timeout),
        ] {
            if d.as_secs_f64() > MAX_TIMEOUT_S {
                return bad(format!(
                    "{name} must be in [0, {MAX_TIMEOUT_S}], got {:?}",
                    d.as_secs_f64()
                ));
            }
        }
        let (lo, hi) = STALL_TICKS_RANGE;
        if !(lo..=hi).contains(&self.stall_ticks) {
            return bad(format!(
                "--stall-ticks must be in [{lo}, {hi}], got {}",
                self.stall_ticks
            ));
        }
        Ok(())
    }
}

/// Seconds from the command line as a `Duration`, if finite and within [0, `max`]: the
/// message names the option.
pub fn seconds(name: &str, v: f64, max: f64) -> Result<Duration, PlantError> {
    if v.is_finite() && (0.0..=max).contains(&v) {
        Ok(Duration::from_secs_f64(v))
    } else {
        Err(PlantError::usage(format!(
            "{name} must be in [0, {max}], got {v:?}"
        )))
    }
}

/// `--deadline-ms` as a `Duration`, if finite and within (0, [`MAX_DEADLINE_MS`]].
pub fn deadline(ms: f64) -> Result<Duration, PlantError> {
    if ms.is_finite() && ms > 0.0 && ms <= MAX_DEADLINE_MS {
        Ok(Duration::from_secs_f64(ms / 1000.0))
    } else {
        Err(PlantError::usage(format!(
            "--deadline-ms must be in (0, {MAX_DEADLINE_MS}], got {ms:?}"
        )))
    }
}
