//! `controller-node`: hosts the no_std controller and serves commands until the plant
//! ends the run or dies.

use clap::{Parser, ValueEnum};
use controller::{Measurement, PaperController, Real, StepOutput};
use shm_bridge::{CommandMsg, ControllerEndpoint, WaitMode, STATE_END};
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
}

#[derive(Parser)]
#[command(
    name = "controller-node",
    version,
    about = "Hosts the MBD/SMPC controller behind iceoryx2 shared memory"
)]
struct Args {
    /// The run's service name (printed by `plant hil`, or given to it with --service).
    #[arg(long)]
    service: String,
    /// Float type of the controller.
    #[arg(long, value_enum, default_value = "f64")]
    precision: PrecisionArg,
    /// How to wait for states.
    #[arg(long, value_enum, default_value = "event")]
    wait: WaitArg,
    /// Give up if no plant configuration arrives within this many seconds.
    #[arg(long, default_value_t = 30.0)]
    connect_timeout: f64,
    /// After this many seconds without a state, check whether the plant is gone.
    #[arg(long, default_value_t = 1.0)]
    idle_check: f64,
    /// Fault injection for tests: after answering this many states, fail as --fault says.
    #[arg(long)]
    fault_after: Option<u64>,
    #[arg(long, value_enum, default_value = "abort")]
    fault: FaultArg,
    /// Fault injection for tests: wait this long before answering each state (a slow controller).
    #[arg(long, default_value_t = 0.0)]
    delay_ms: f64,
}

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    let args = Args::parse();
    let result = match args.precision {
        PrecisionArg::F64 => serve::<f64>(&args),
        PrecisionArg::F32 => serve::<f32>(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("controller-node: error: {e}");
            ExitCode::from(1)
        }
    }
}

fn serve<T: Real>(args: &Args) -> Result<(), String> {
    let (ep, cfg) = ControllerEndpoint::connect(&args.service, Duration::from_secs_f64(args.connect_timeout))
        .map_err(|e| e.to_string())?
        .ok_or_else(|| {
            format!(
                "no plant configuration on service '{}' within {} s",
                args.service, args.connect_timeout
            )
        })?;
    let wait = match args.wait {
        WaitArg::Event => WaitMode::Event,
        WaitArg::Poll => WaitMode::Poll,
    };
    let config = cfg
        .decode::<T>()
        .map_err(|f| format!("bad configuration field `{f}`"))?;
    let mut ctl =
        Box::new(PaperController::<T>::new(config).map_err(|e| format!("controller configuration: {e:?}"))?);
    log::info!(
        "controller-node: serving run {} on '{}'",
        cfg.run_id,
        args.service
    );
    let mut answered: u64 = 0;
    let mut last_seq: Option<u64> = None;
    let mut previous: Option<CommandMsg> = None;
    let mut dropped: u64 = 0;
    let idle = Duration::from_secs_f64(args.idle_check);
    loop {
        let Some(s) = ep.wait_state(idle, wait).map_err(|e| e.to_string())? else {
            if ep.plant_gone() {
                log::info!("controller-node: the plant is gone; exiting ({dropped} states dropped)");
                return Ok(());
            }
            continue;
        };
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
        if s.status == STATE_END {
            log::info!("controller-node: the plant ended the run");
            return Ok(());
        }
        let m = Measurement::of_state(T::of(s.t), s.state.map(T::of));
        let t0 = Instant::now();
        let out: StepOutput<T> = ctl.step(&m, &mut controller::NoClock);
        let step_ns = t0.elapsed().as_nanos() as u64;
        if args.delay_ms > 0.0 {
            std::thread::sleep(Duration::from_secs_f64(args.delay_ms / 1000.0));
        }
        let cmd = CommandMsg::from_step(s.seq, s.t, &out, step_ns);
        let injecting = args.fault_after.is_some_and(|n| answered >= n);
        if injecting && args.fault == FaultArg::Stale {
            if let Some(p) = previous {
                ep.publish_command(&p).map_err(|e| e.to_string())?;
            }
        }
        ep.publish_command(&cmd).map_err(|e| e.to_string())?;
        if injecting && args.fault == FaultArg::Duplicate {
            ep.publish_command(&cmd).map_err(|e| e.to_string())?;
        }
        previous = Some(cmd);
        last_seq = Some(s.seq);
        answered += 1;
        if args.fault_after == Some(answered) {
            match args.fault {
                FaultArg::Abort => std::process::abort(),
                FaultArg::Stall => loop {
                    std::thread::sleep(Duration::from_secs(3600));
                },
                FaultArg::Duplicate | FaultArg::Stale => {}
            }
        }
    }
}
