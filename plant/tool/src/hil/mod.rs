//! `plant hil`: the plant process driving a controller node over a link, in lockstep (as
//! fast as the two go, the trajectory identical to `plant simulate`) or paced (a fixed
//! wall-clock tick).
//!
//! The run is the loop of [`plant_sim::stepping`]; [`port`] is its [`ControlPort`](plant_sim::ControlPort) over a
//! link ([`shm_bridge::PlantLink`]: iceoryx2 shared memory, QEMU or a serial device), with
//! the fault state machine ([`monitor`]), the pacer ([`pacer`]), the command limits
//! ([`limits`]) and the run's figures ([`stats`]); [`options`] are its options, checked in
//! one place.

pub mod limits;
pub mod monitor;
pub mod node;
pub mod options;
pub mod pacer;
pub mod port;
pub mod stats;

use node::{controller_node_exe, ChildGuard};
use options::{HilMode, HilOptions, Link, NodeSource};
use plant_sim::stepping::{run_loop, RowSink};
use plant_sim::stop::Stop;
use plant_sim::{PlantError, Scenario, SimResult, Timing};
use port::HilPort;
use serde::Serialize;
use shm_bridge::clock::monotonic_ns;
use shm_bridge::{
    BitFlipper, ByteStream, ConfigMsg, IceoryxPlant, LinkError, PlantLink, QemuNode, SerialDevice,
    SerialPlant, StateMsg, STATE_END,
};
use stats::{rss_kib, IpcSummary};
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

/// How long QEMU may take to open its UART's socket.
const QEMU_START_TIMEOUT: Duration = Duration::from_secs(10);

/// What a hil run produced; a run whose `sim.failure` is set exits 1 after its files are
/// written.
pub struct HilResult {
    pub sim: SimResult,
    pub precision: String,
    pub ipc: IpcSummary,
}

/// summary.json of a hil run: the run's metrics and `ipc`, the link's figures.
#[derive(Serialize)]
pub struct HilSummary<'a> {
    #[serde(flatten)]
    pub summary: &'a plant_sim::metrics::Summary,
    pub ipc: &'a IpcSummary,
}

/// A link error as the plant's: a name or option already in use or invalid is bad input
/// (exit 2), anything else a failed run.
pub(crate) fn link_error(e: LinkError) -> PlantError {
    match e {
        LinkError::InUse(m) | LinkError::Invalid(m) => PlantError::usage(m),
        LinkError::Failed(m) => PlantError::run(m),
    }
}

/// A run-specific service name: parallel runs and tests never collide.
pub fn fresh_service_name() -> String {
    format!("run-{}-{:08x}", std::process::id(), rand::random::<u32>())
}

/// Runs a scenario with the controller in another process, streaming the rows to
/// `trajectory` (if given) as the run goes.
pub fn run_hil(
    scenario: &Scenario,
    opts: &HilOptions,
    out: &Path,
    stop: &dyn Stop,
    progress: &std::sync::Arc<std::sync::atomic::AtomicU64>,
) -> Result<HilResult, PlantError> {
    opts.check(scenario)?;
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
        Link::SharedMemory(_) => run_iceoryx(run, &cfg_msg),
        Link::Qemu(q) => {
            // QEMU's start (its UART socket) has a time of its own; --connect-timeout is the
            // node's handshake after it.
            let node = QemuNode::start(&q.firmware, QEMU_START_TIMEOUT, q.mcu_clock).map_err(link_error)?;
            let service = node.socket().display().to_string();
            match q.bit_flips {
                Some(n) => serial(run, BitFlipper::new(node, n), &cfg_msg, service),
                None => serial(run, node, &cfg_msg, service),
            }
        }
        Link::Serial(sp) => {
            let dev = SerialDevice::open(&sp.path, sp.baud).map_err(link_error)?;
            match sp.bit_flips {
                Some(n) => serial(run, BitFlipper::new(dev, n), &cfg_msg, sp.path.clone()),
                None => serial(run, dev, &cfg_msg, sp.path.clone()),
            }
        }
    }
}

/// What a run is, whatever its link.
struct Run<'a> {
    scenario: &'a Scenario,
    opts: &'a HilOptions,
    out: &'a Path,
    stop: &'a dyn Stop,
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
    let period = (run.opts.mode == HilMode::Paced && run.opts.link.mcu_clock())
        .then(|| Duration::from_secs_f64(run.scenario.ts / run.opts.rate_scale));
    let link = SerialPlant::new(stream, cfg_msg, period).map_err(link_error)?;
    drive(run, link, ChildGuard::none(), service)
}

fn run_iceoryx(run: Run<'_>, cfg_msg: &ConfigMsg) -> Result<HilResult, PlantError> {
    let Link::SharedMemory(shm) = &run.opts.link else {
        unreachable!("run_iceoryx is called for the shared-memory link")
    };
    let service = match &shm.node {
        NodeSource::Service(s) => s.clone(),
        NodeSource::Spawn(_) => fresh_service_name(),
    };
    let link = IceoryxPlant::open(&service, shm.wait, cfg_msg).map_err(link_error)?;
    let mut child = ChildGuard::none();
    match &shm.node {
        NodeSource::Spawn(precision) => {
            let exe = controller_node_exe()?;
            let shown = exe.display().to_string();
            let args = [
                "--service".to_string(),
                service.clone(),
                "--precision".into(),
                precision.name().into(),
                "--wait".into(),
                shm.wait.name().into(),
            ];
            let spawn = move || {
                let mut cmd = Command::new(&exe);
                cmd.args(&args);
                // Its own process group: a Ctrl-C at the terminal reaches the plant only, which
                // stops the run at a tick boundary and ends the node's run itself.
                #[cfg(unix)]
                std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
                cmd.spawn()
            };
            let c = spawn().map_err(|e| PlantError::run(format!("cannot start {shown}: {e}")))?;
            child = ChildGuard(Some(c), Some(Box::new(spawn)));
        }
        NodeSource::Service(_) => eprintln!("plant: waiting for `controller-node --service {service}`"),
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
    plant_sim::output::remove_owned(out, &["trajectory.csv", "summary.json"])?;
    let trajectory = out.join("trajectory.csv");
    let mut sink = RowSink::new(
        opts.keep_trajectory.then_some(trajectory.as_path()),
        opts.keep_trajectory,
        !scenario.fault.is_empty(),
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
        // As in simulate: the node measures the plant's exact state (but where a sensor
        // fault acts), so a measurement it refuses means the state left what the controller
        // can handle.
        let unfaulted = port
            .refused_ticks
            .iter()
            .filter(|k| end.sensor_faulted_ticks.binary_search(k).is_err())
            .count();
        if unfaulted > 0 {
            return Some(format!(
                "the controller refused {unfaulted} of {} measurements without a sensor fault (beyond its plausibility limits) and returned its safe command",
                end.ticks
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
        wait: opts.link.wait().name().into(),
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
        node_waypoints_reached: port.waypoints_reached,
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
        waypoints_reached: end.waypoints_reached,
        final_state: end.final_state,
        rows,
        qp_fallbacks: port.fallbacks,
        budget_exits: port.budget_exits,
        qp_not_optimal: port.not_optimal,
        invalid_measurements: port.refused,
        failure,
        stopped: end.stopped,
        faults_applied: end.faults_applied,
        timing: Timing {
            run_wall_s: wall,
            ..Timing::default()
        },
    };
    drop(port);
    Ok(HilResult { sim, precision, ipc })
}
