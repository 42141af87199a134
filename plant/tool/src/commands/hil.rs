//! `plant hil`: the plant process driving a controller node over a link. Its arguments
//! become [`HilOptions`] here (what only the command line has: the link's spelling, which
//! options go with which link); the ranges and the options against the scenario are checked
//! by [`HilOptions::check`], for every caller alike.

use super::{ended, named, stop_flag};
use crate::hil::options::{self, HilMode, HilOptions, Link, NodeSource, OnFault, Qemu, Serial, SharedMemory};
use crate::hil::{run_hil, HilSummary};
use crate::progress::{progress_bar, Progress};
use clap::ValueEnum;
use controller::ControllerKind;
use plant_sim::metrics::summarize;
use plant_sim::output::{claim_dir, verdicts_failed, write_judged_summary};
use plant_sim::report::path_verdict;
use plant_sim::{PlantError, Precision, Scenario};
use shm_bridge::WaitMode;
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, ValueEnum)]
enum ModeArg {
    Lockstep,
    Paced,
}

#[derive(Clone, Copy, ValueEnum)]
enum WaitArg {
    Event,
    Poll,
}

#[derive(Clone, Copy, ValueEnum)]
enum OnFaultArg {
    Stop,
    Wait,
}

#[derive(clap::Args)]
pub struct Args {
    /// A built-in scenario name or a TOML scenario file.
    #[arg(long, value_name = "NAME|FILE.toml")]
    scenario: String,
    /// The controller: mbd (model-based decoupling), smpc (standard MPC) or coupled (one MPC over both inputs, the baseline).
    #[arg(long, value_parser = named::<ControllerKind>())]
    controller: ControllerKind,
    /// lockstep: each tick waits for its command (the trajectory equals `simulate`'s);
    /// paced: a fixed wall-clock tick of Ts / rate-scale.
    #[arg(long, value_enum)]
    mode: ModeArg,
    /// Paced: run the 10 Hz loop at this multiple of real time (0.001 to 10000, and a
    /// period of at least 10 us).
    #[arg(long, default_value_t = 1.0)]
    rate_scale: f64,
    /// The link to the controller node: iceoryx2 (shared memory to a controller-node
    /// process; the default), qemu (the node firmware, f32, under qemu-system-arm's
    /// mps2-an386, its UART on a unix socket; started and stopped by the plant) or
    /// serial:PATH[,BAUD] (the node firmware on a board at serial device PATH, 8N1,
    /// default 115200 baud).
    #[arg(long, value_name = "iceoryx2|qemu|serial:PATH[,BAUD]")]
    link: Option<String>,
    /// --link qemu: the node firmware's ELF [default:
    /// controller/firmware/target/thumbv7em-none-eabihf/release/node of this source tree;
    /// build it: cd controller/firmware && cargo build --release].
    #[arg(long, value_name = "FILE")]
    firmware: Option<PathBuf>,
    /// Paced, --link qemu or serial: the MCU keeps the period itself (SysTick: it steps
    /// half a period after each state is due, on the newest state it has) instead of
    /// answering each state when it comes. Under QEMU its clock is the emulated one,
    /// which drifts from the wall clock (missed deadlines show it).
    #[arg(long)]
    mcu_clock: bool,
    /// Fault injection for tests (--link qemu or serial): flip a bit in every N-th frame
    /// each way.
    #[arg(long, hide = true, value_name = "N")]
    inject_bit_flips: Option<u64>,
    /// Start controller-node as a child process (always reaped).
    #[arg(
        long,
        conflicts_with = "service",
        required_unless_present_any = ["service", "link"]
    )]
    spawn_controller: bool,
    /// Connect to a controller node started by hand: `controller-node --service NAME`
    /// (printable ASCII, at most 112 bytes).
    #[arg(long, value_name = "NAME")]
    service: Option<String>,
    /// Block on iceoryx2 events, or busy-poll for the lowest latency [default: event].
    #[arg(long, value_enum)]
    wait: Option<WaitArg>,
    /// Float type of the spawned controller node (with --service, the node's own
    /// `--precision` decides).
    #[arg(long, value_parser = named::<Precision>())]
    precision: Option<Precision>,
    /// Overrides the scenario's disturbance seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Lockstep: a command not there after this long is a controller fault, ms (more than
    /// 0, at most 3600000) [default: 1000].
    #[arg(long, value_name = "MS")]
    deadline_ms: Option<f64>,
    /// Seconds to wait for the controller node to connect (0 to 3600).
    #[arg(long, default_value_t = 10.0)]
    connect_timeout: f64,
    /// On a controller fault: stop (write the files, exit 1) or wait for a restarted node.
    #[arg(long, value_enum, default_value = "stop")]
    on_fault: OnFaultArg,
    /// With --on-fault wait: seconds to wait for a restarted controller node (0 to 3600).
    #[arg(long, default_value_t = 30.0)]
    reconnect_timeout: f64,
    /// The command applied after a fault, within the scenario's limits (|tau_x| <=
    /// surge.tau_max, |tau_z| <= heading.tau_max).
    #[arg(
        long,
        value_name = "TAU_X,TAU_Z",
        default_value = "0,0",
        allow_hyphen_values = true
    )]
    safe_command: String,
    /// Paced: ticks without any message from a live controller that make it stalled
    /// (and at least 200 ms; 1 to 1000000).
    #[arg(long, default_value_t = 3)]
    stall_ticks: u32,
    /// Keep no rows (soak runs: constant memory); writes summary.json only.
    #[arg(long)]
    no_trajectory: bool,
    /// Output directory [default: out/<scenario>-<controller>-hil].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    #[command(flatten)]
    plant: super::PlantArgs,
}

/// Where the node firmware's ELF is by default: the firmware's own target directory in
/// this source tree (`cd controller/firmware && cargo build --release` puts it there).
pub fn default_firmware() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../controller/firmware/target/thumbv7em-none-eabihf/release/node")
}

impl Args {
    /// The link of `--link` and the options that go with it; every option given with a link
    /// it does not go with is a usage error naming it.
    fn link(&self) -> Result<Link, PlantError> {
        let bad = |m: &str| Err(PlantError::usage(m));
        let spec = self.link.as_deref().unwrap_or("iceoryx2");
        let firmware_link = spec == "qemu" || spec.starts_with("serial:");
        if firmware_link {
            if self.spawn_controller || self.service.is_some() {
                return bad(
                    "--link qemu and serial:PATH reach the node firmware: no --spawn-controller or --service",
                );
            }
            // Before anything that looks for the firmware: this is wrong whether or not it
            // is built (a clean clone has no firmware, and the message must still name f32).
            if self.precision.is_some_and(|p| p != Precision::F32) {
                return bad(
                    "--link qemu / serial: the node firmware's controller is f32 (--precision f32 or none)",
                );
            }
            if self.wait.is_some() {
                return bad("--wait goes with --link iceoryx2: a byte link blocks on poll(2)");
            }
        } else if self.firmware.is_some() || self.inject_bit_flips.is_some() || self.mcu_clock {
            return bad(
                "--firmware, --mcu-clock and --inject-bit-flips go with --link qemu (or serial:PATH)",
            );
        }
        match spec {
            "iceoryx2" => {
                let node = match (&self.service, self.spawn_controller) {
                    (Some(s), _) => {
                        if self.precision.is_some() {
                            return bad(
                                "--precision sets the float type of the node --spawn-controller starts; with \
                                 --service the node's own `controller-node --precision` decides",
                            );
                        }
                        NodeSource::Service(s.clone())
                    }
                    (None, true) => NodeSource::Spawn(self.precision.unwrap_or(Precision::F64)),
                    (None, false) => {
                        return bad("--link iceoryx2 needs --spawn-controller or --service NAME")
                    }
                };
                let wait = match self.wait {
                    Some(WaitArg::Poll) => WaitMode::Poll,
                    Some(WaitArg::Event) | None => WaitMode::Event,
                };
                Ok(Link::SharedMemory(SharedMemory { node, wait }))
            }
            "qemu" => Ok(Link::Qemu(Qemu {
                firmware: self.firmware.clone().unwrap_or_else(default_firmware),
                mcu_clock: self.mcu_clock,
                bit_flips: self.inject_bit_flips,
            })),
            _ => {
                let Some(rest) = spec.strip_prefix("serial:") else {
                    return Err(PlantError::usage(format!(
                        "--link must be iceoryx2, qemu or serial:PATH[,BAUD], got {spec:?}"
                    )));
                };
                if self.firmware.is_some() {
                    return bad("--firmware goes with --link qemu: a board runs what was flashed on it");
                }
                let (path, baud) = Link::parse_serial(rest)?;
                Ok(Link::Serial(Serial {
                    path,
                    baud,
                    mcu_clock: self.mcu_clock,
                    bit_flips: self.inject_bit_flips,
                }))
            }
        }
    }

    /// The options of the run.
    fn options(&self) -> Result<HilOptions, PlantError> {
        let mode = match self.mode {
            ModeArg::Lockstep => HilMode::Lockstep,
            ModeArg::Paced => HilMode::Paced,
        };
        let mut o = HilOptions::new(self.link()?, self.controller, mode);
        o.rate_scale = self.rate_scale;
        o.seed = self.seed;
        if let Some(ms) = self.deadline_ms {
            o.deadline = options::deadline(ms)?;
        }
        o.connect_timeout =
            options::seconds("--connect-timeout", self.connect_timeout, options::MAX_TIMEOUT_S)?;
        o.on_fault = match self.on_fault {
            OnFaultArg::Stop => OnFault::Stop,
            OnFaultArg::Wait => OnFault::Wait,
        };
        o.reconnect_timeout = options::seconds(
            "--reconnect-timeout",
            self.reconnect_timeout,
            options::MAX_TIMEOUT_S,
        )?;
        o.safe_command = parse_pair(&self.safe_command, "--safe-command")?;
        o.stall_ticks = self.stall_ticks;
        o.keep_trajectory = !self.no_trajectory;
        Ok(o)
    }
}

pub fn exec(args: Args) -> Result<(), PlantError> {
    let opts = args.options()?;
    let mut sc = Scenario::load(&args.scenario)?;
    args.plant.apply(&mut sc)?;
    opts.check(&sc)?;
    let out = args
        .out
        .unwrap_or_else(|| PathBuf::from(format!("out/{}-{}-hil", sc.name, opts.method.name())));
    let _lock = claim_dir(&out)?;
    let stop = stop_flag()?;
    let progress = Progress::start(progress_bar(sc.ticks() as u64, "ticks"));
    // run_hil clears the directory's earlier files only once the run owns its service and
    // has its node: a refused or unconnected run removes nothing.
    let res = run_hil(&sc, &opts, &out, stop.as_atomic(), &progress.ticks);
    drop(progress);
    let res = res?;
    let mut summary = summarize(&sc, opts.method.name(), &res.precision, &res.sim, false);
    summary.ticks = res.ipc.ticks;
    let ipc = &res.ipc;
    let trajectory = out.join("trajectory.csv");
    let verdicts = write_judged_summary(
        &out.join("summary.json"),
        &HilSummary {
            summary: &summary,
            ipc,
        },
        &sc,
        &res.sim.rows,
        &res.sim.faults_applied,
        opts.method.name(),
        opts.keep_trajectory.then_some(trajectory.as_path()),
    )?;
    println!(
        "{} {} hil {}: {} ticks ({:.0}/s), round trip {}, {} deadline misses, {} fault(s), {} -> {}",
        summary.scenario,
        summary.controller,
        ipc.mode,
        ipc.ticks,
        ipc.ticks_per_second,
        if ipc.round_trip_ns.max == 0 {
            "n/a (no command in time)".to_string()
        } else {
            format!(
                "p50 {:.1} us p99 {:.1} us",
                ipc.round_trip_ns.p50 as f64 / 1e3,
                ipc.round_trip_ns.p99 as f64 / 1e3
            )
        },
        ipc.deadline_misses,
        ipc.faults.len(),
        path_verdict(&summary),
        out.display()
    );
    super::simulate::print_verdicts(&verdicts);
    ended(&summary, &out)?;
    verdicts_failed(&verdicts, &out)
}

/// Two comma-separated finite numbers.
fn parse_pair(s: &str, name: &str) -> Result<(f64, f64), PlantError> {
    let v: Vec<f64> = s
        .split(',')
        .filter_map(|p| p.trim().parse::<f64>().ok())
        .filter(|x| x.is_finite())
        .collect();
    if v.len() != 2 || s.split(',').count() != 2 {
        return Err(PlantError::usage(format!(
            "{name} needs two comma-separated numbers, got '{s}'"
        )));
    }
    Ok((v[0], v[1]))
}
