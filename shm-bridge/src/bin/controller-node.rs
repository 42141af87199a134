//! `controller-node`: hosts the no_std controller and serves commands until the plant
//! ends the run or dies. Exit codes: 0 when the run ends (or its plant is gone), 1 when no
//! plant configuration came or the link failed, 2 for a bad option or a service another
//! node already serves, 130 / 143 on SIGINT / SIGTERM.

use clap::{Parser, ValueEnum};
use controller::{Measurement, PaperController, Real, StepOutput};
use shm_bridge::clock::monotonic_ns;
use shm_bridge::signals::{signal_name, StopFlag};
use shm_bridge::{CommandMsg, IceoryxNode, LinkError, NodeLink, Peer, WaitMode, STATE_END};
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Clone, Copy, ValueEnum)]
enum PrecisionArg {
    F64,
    F32,
}

#[derive(Clone, Copy, ValueEnum)]
enum WaitArg {
    Event,
    Poll,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
enum FaultArg {
    /// abort() like a crash: no cleanup of shared memory.
    Abort,
    /// Stop answering (sleep) without exiting.
    Stall,
    /// Publish every command twice from then on (a repeated message).
    Duplicate,
    /// Publish a copy of the previous command before each new one (out of order).
    Stale,
    /// Command ten times the steering limit from then on (a controller gone wrong).
    BadCommand,
    /// Command the steering limit itself from then on: within |tau_z| but, from rest, a
    /// step beyond the rate limit.
    RateJump,
}

#[derive(Parser)]
#[command(
    name = "controller-node",
    version,
    about = "Hosts the MBD/SMPC controller behind iceoryx2 shared memory: one run's controller, until the run ends"
)]
struct Args {
    /// The run's service name (printed by `plant hil`, or given to it with --service):
    /// printable ASCII, at most 112 bytes.
    #[arg(long)]
    service: String,
    /// Float type of the controller.
    #[arg(long, value_enum, default_value = "f64")]
    precision: PrecisionArg,
    /// How to wait for states.
    #[arg(long, value_enum, default_value = "event")]
    wait: WaitArg,
    /// Give up if no plant configuration arrives within this many seconds (0 to 3600).
    #[arg(long, default_value_t = 30.0)]
    connect_timeout: f64,
    /// After this many seconds without a state, check whether the plant is gone (0 to 3600, not 0).
    #[arg(long, default_value_t = 1.0)]
    idle_check: f64,
    /// Fault injection for tests: after answering this many states, fail as --fault says.
    #[arg(long, hide = true)]
    fault_after: Option<u64>,
    /// The injected fault.
    #[arg(long, value_enum, default_value = "abort", hide = true)]
    fault: FaultArg,
    /// Fault injection for tests: wait this long before answering each state, ms (0 to 60000).
    #[arg(long, default_value_t = 0.0, hide = true)]
    delay_ms: f64,
    /// For tests: the protocol number this node claims in its READY (an older build's).
    #[arg(long, hide = true)]
    claim_protocol: Option<u32>,
}

/// Why the node stopped serving, beyond a normal end.
enum Stop {
    /// A bad option or a busy service: exit 2.
    Usage(String),
    /// No configuration, or the link failed: exit 1.
    Failed(String),
    /// SIGINT / SIGTERM: exit 128 + signal.
    Signal(i32),
}

impl From<LinkError> for Stop {
    fn from(e: LinkError) -> Self {
        match e {
            LinkError::InUse(m) | LinkError::Invalid(m) => Stop::Usage(m),
            LinkError::Failed(m) => Stop::Failed(m),
        }
    }
}

/// Checks a number option against its range; the error names the option.
fn in_range(name: &str, v: f64, lo: f64, hi: f64, lo_open: bool) -> Result<(), Stop> {
    let ok = v.is_finite() && v <= hi && if lo_open { v > lo } else { v >= lo };
    if ok {
        Ok(())
    } else {
        let open = if lo_open { "(" } else { "[" };
        Err(Stop::Usage(format!(
            "{name} must be in {open}{lo}, {hi}], got {v:?}"
        )))
    }
}

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    let args = Args::parse();
    let result = run(&args);
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Stop::Usage(m)) => {
            eprintln!("controller-node: error: {m}");
            ExitCode::from(2)
        }
        Err(Stop::Failed(m)) => {
            eprintln!("controller-node: error: {m}");
            ExitCode::from(1)
        }
        Err(Stop::Signal(s)) => ExitCode::from((128 + s) as u8),
    }
}

fn run(args: &Args) -> Result<(), Stop> {
    in_range("--connect-timeout", args.connect_timeout, 0.0, 3600.0, false)?;
    in_range("--idle-check", args.idle_check, 0.0, 3600.0, true)?;
    in_range("--delay-ms", args.delay_ms, 0.0, 60_000.0, false)?;
    let stop = StopFlag::install().map_err(|e| Stop::Failed(format!("cannot catch signals: {e}")))?;
    let wait = match args.wait {
        WaitArg::Event => WaitMode::Event,
        WaitArg::Poll => WaitMode::Poll,
    };
    let mut link = IceoryxNode::open(&args.service, wait)?;
    match args.precision {
        PrecisionArg::F64 => serve::<f64, _>(&mut link, args, &stop),
        PrecisionArg::F32 => serve::<f32, _>(&mut link, args, &stop),
    }
}

/// Serves one run over `link`: waits for its configuration, answers every state of it with
/// a command, and returns when the plant ends the run or is gone.
fn serve<T: Real, L: NodeLink>(link: &mut L, args: &Args, stop: &StopFlag) -> Result<(), Stop> {
    let stopped = || stop.requested().is_some();
    eprintln!(
        "controller-node: waiting for a plant on service {} (up to {} s)",
        args.service, args.connect_timeout
    );
    let deadline = Instant::now() + Duration::from_secs_f64(args.connect_timeout);
    let Some(cfg) = link.recv_config(deadline, &stopped)? else {
        if let Some(s) = stop.requested() {
            eprintln!("controller-node: {}: exiting before any run", signal_name(s));
            return Err(Stop::Signal(s));
        }
        return Err(Stop::Failed(format!(
            "no plant configuration on service {} within {} s",
            args.service, args.connect_timeout
        )));
    };
    let bits = (core::mem::size_of::<T>() * 8) as u32;
    let built = cfg
        .decode::<T>()
        .map_err(|f| format!("bad configuration field `{f}`"))
        .and_then(|c| {
            PaperController::<T>::new(c)
                .map_err(|e| format!("the run's configuration builds no controller in f{bits}: {e:?}"))
        });
    let mut ctl = match built {
        Ok(c) => Box::new(c),
        Err(why) => {
            // Tell the plant, which would otherwise wait for a node until its timeout.
            let _ = link.send_command(&CommandMsg::refused(cfg.run_id, bits));
            return Err(Stop::Failed(why));
        }
    };
    let mut ready = CommandMsg::ready(cfg.run_id, bits);
    ready.protocol = args.claim_protocol.unwrap_or(ready.protocol);
    link.send_command(&ready)?;
    eprintln!(
        "controller-node: serving run {:016x} of plant pid {} ({}, f{bits})",
        cfg.run_id,
        cfg.plant_pid,
        if cfg.method == 1 { "MBD" } else { "SMPC" }
    );
    let mut answered: u64 = 0;
    let mut last_seq: Option<u64> = None;
    let mut previous: Option<CommandMsg> = None;
    let (mut dropped, mut foreign) = (0u64, 0u64);
    let idle = Duration::from_secs_f64(args.idle_check);
    let summary = |answered, dropped, foreign| {
        format!("{answered} states answered, {dropped} repeated or out of order dropped, {foreign} of other runs dropped")
    };
    loop {
        let got = link.recv_state(Instant::now() + idle, &stopped)?;
        if let Some(s) = stop.requested() {
            eprintln!(
                "controller-node: {}: exiting ({})",
                signal_name(s),
                summary(answered, dropped, foreign)
            );
            return Err(Stop::Signal(s));
        }
        let Some(s) = got else {
            if link.plant() == Peer::Gone {
                let why = match link.superseded() {
                    Some(id) => format!(
                        "the plant is gone and run {id:016x} of another plant is on the service (left to a node of its own)"
                    ),
                    None => "the plant is gone".into(),
                };
                eprintln!(
                    "controller-node: {why}; exiting ({})",
                    summary(answered, dropped, foreign)
                );
                return Ok(());
            }
            continue;
        };
        if s.run_id != cfg.run_id {
            // A state of another run (a stale sample of an earlier plant): not ours.
            foreign += 1;
            continue;
        }
        // The end comes first: after a stop mid-tick its seq is that of the last state,
        // which this node has answered already.
        if s.status == STATE_END {
            eprintln!(
                "controller-node: the plant ended the run; exiting ({})",
                summary(answered, dropped, foreign)
            );
            return Ok(());
        }
        if last_seq.is_some_and(|l| s.seq <= l) {
            // A repeated or out-of-order state: answered already (or older than one that was).
            log::warn!(
                "controller-node: dropping state {} (last answered {:?})",
                s.seq,
                last_seq
            );
            dropped += 1;
            continue;
        }
        let m = Measurement::of_state(T::of(s.t), s.state.map(T::of));
        let t0 = Instant::now();
        let out: StepOutput<T> = ctl.step(&m, &mut controller::NoClock);
        let step_ns = t0.elapsed().as_nanos() as u64;
        if args.delay_ms > 0.0 {
            std::thread::sleep(Duration::from_secs_f64(args.delay_ms / 1000.0));
        }
        let mut cmd = CommandMsg::from_step(cfg.run_id, s.seq, s.t, &out, step_ns);
        let injecting = args.fault_after.is_some_and(|n| answered >= n);
        if injecting && args.fault == FaultArg::BadCommand {
            cmd.tau_z = 10.0 * cfg.heading[2];
        }
        if injecting && args.fault == FaultArg::RateJump {
            // Within |tau_z| <= tau_max, but from rest a step of tau_max > dtau_max.
            cmd.tau_z = cfg.heading[2];
        }
        if injecting && args.fault == FaultArg::Stale {
            if let Some(p) = previous {
                link.send_command(&CommandMsg {
                    sent_ns: monotonic_ns(),
                    ..p
                })?;
            }
        }
        cmd.sent_ns = monotonic_ns();
        link.send_command(&cmd)?;
        if injecting && args.fault == FaultArg::Duplicate {
            link.send_command(&cmd)?;
        }
        previous = Some(cmd);
        last_seq = Some(s.seq);
        answered += 1;
        if args.fault_after == Some(answered) {
            match args.fault {
                FaultArg::Abort => std::process::abort(),
                FaultArg::Stall => loop {
                    std::thread::sleep(Duration::from_millis(100));
                    if let Some(s) = stop.requested() {
                        return Err(Stop::Signal(s));
                    }
                },
                FaultArg::Duplicate | FaultArg::Stale | FaultArg::BadCommand | FaultArg::RateJump => {}
            }
        }
    }
}
