//! `plant`: the CyberShip II simulator and the paper's experiment (see `plant --help`).

use clap::{Parser, Subcommand, ValueEnum};
use controller::{ControllerKind, ParamSet, VesselParams, VesselState};
use plant::figures::{write_figures, Track, FIGURES};
use plant::hil::{run_hil, HilMode, HilOptions, LinkSpec, OnFault, LOCKSTEP_DEADLINE};
use plant::metrics::{summarize, Summary};
use plant::names::value_parser as named;
use plant::output::{claim_dir, progress_bar, remove_owned, write_summary};
use plant::replay::{read_inputs, replay, write_states};
use plant::report::{comparison_csv, comparison_markdown, path_verdict};
use plant::scenario::{Scenario, BUILTIN};
use plant::sweep::spec::Spec;
use plant::sweep::{Outcome, Shard};
use plant::{simulate, PlantError, Precision, SimOptions, SimResult};
use shm_bridge::signals::{signal_name, StopFlag};
use shm_bridge::WaitMode;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "plant",
    version,
    about = "CyberShip II path following with MPC: standard surge MPC (SMPC) against model-based decoupling (MBD), and a coupled MPC as the baseline"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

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

#[derive(Subcommand)]
enum Command {
    /// List the built-in scenarios, or print one as TOML.
    Scenarios {
        /// Print this built-in scenario as a TOML scenario file.
        #[arg(long, value_name = "NAME")]
        show: Option<String>,
    },
    /// Run one scenario closed-loop in-process; writes trajectory.csv and summary.json.
    Simulate {
        /// A built-in scenario name or a TOML scenario file.
        #[arg(long, value_name = "NAME|FILE.toml")]
        scenario: String,
        /// The controller: mbd (model-based decoupling), smpc (standard MPC) or coupled (one MPC over both inputs, the baseline).
        #[arg(long, value_parser = named::<ControllerKind>())]
        controller: ControllerKind,
        /// Float type of the controller (the plant stays f64).
        #[arg(long, value_parser = named::<Precision>(), default_value = "f64")]
        precision: Precision,
        /// Overrides the scenario's disturbance seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Output directory [default: out/<scenario>-<controller>].
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Write every QP (heading and surge, or the coupled one, each tick) as JSON lines to FILE.
        #[arg(long, value_name = "FILE")]
        dump_qp: Option<PathBuf>,
        /// Also draw the figures of the run (PNG: path, surge, cross-track, heading, added resistance).
        #[arg(long)]
        plot: bool,
    },
    /// Run SMPC, MBD and the coupled MPC on the same scenario: a table of their metrics (table.md, table.csv) and PNG figures.
    Compare {
        /// A built-in scenario name or a TOML scenario file.
        #[arg(
            long,
            value_name = "NAME|FILE.toml",
            required_unless_present = "all",
            conflicts_with = "all"
        )]
        scenario: Option<String>,
        /// Every built-in scenario, one report (DIR/report.md) [default DIR: out/compare-all].
        #[arg(long)]
        all: bool,
        /// Overrides the scenario's disturbance seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Output directory [default: out/compare-<scenario>].
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
    },
    /// The plant process driving a controller node: a controller-node process over iceoryx2
    /// shared memory, or the node firmware under QEMU (`--link qemu`).
    ///
    /// One plant and one controller node own a service: a second of either is refused (exit
    /// 2, naming the pid that owns it). SIGINT/SIGTERM stop the run at the next tick with
    /// every row so far (exit 130 / 143).
    Hil {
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
        /// Block on iceoryx2 events, or busy-poll for the lowest latency.
        #[arg(long, value_enum, default_value = "event")]
        wait: WaitArg,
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
    },
    /// Every controller over a map of generated cases: turn angle x commanded speed x
    /// parameter set x disturbance (docs/formats.md, "Sweep spec file"). Writes DIR/cases.csv
    /// (a row per case and controller, in the spec's order whatever --jobs), DIR/report.md,
    /// the figures and DIR/manifest.json. SIGINT/SIGTERM stop it keeping the finished rows
    /// (DIR/missing.txt names the rest; exit 130 / 143).
    Sweep {
        /// A built-in spec (quick, default, coupled) or a TOML spec file.
        #[arg(long, value_name = "NAME|FILE.toml")]
        spec: String,
        /// Output directory.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Run only the K-th of N disjoint slices (1 <= K <= N); `plant sweep-merge` joins
        /// the N directories into the unsharded result. Report and figures come from the merge.
        #[arg(long, value_name = "K/N")]
        shard: Option<String>,
        /// Threads running cases (1 to 1024) [default: the cores available].
        #[arg(long, value_parser = clap::value_parser!(u16).range(1..=1024))]
        jobs: Option<u16>,
    },
    /// Merges the directories of `plant sweep --shard K/N` (every K of one N, one spec, one
    /// build) into exactly what the unsharded sweep writes.
    SweepMerge {
        /// Output directory (not one of the shards').
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// The shard directories, in any order.
        #[arg(value_name = "SHARD_DIR", required = true)]
        shards: Vec<PathBuf>,
    },
    /// Open-loop plant only: replay an input CSV (t,tau_x,tau_z), zero-order hold, RK4 at 0.01 s.
    Replay {
        /// Input CSV with header t,tau_x,tau_z.
        #[arg(long, value_name = "FILE.csv")]
        inputs: PathBuf,
        /// Output CSV with header t,x,y,psi,u,v,r.
        #[arg(long, value_name = "FILE.csv")]
        out: PathBuf,
        /// Initial state x,y,psi,u,v,r [default: all zero].
        #[arg(long, value_name = "x,y,psi,u,v,r", allow_hyphen_values = true)]
        x0: Option<String>,
        /// Vessel parameter set: cs2 (Iz = 1.76) or cs2-table-literal (Table 1 as printed, Iz = 17.6).
        #[arg(long, value_parser = named::<ParamSet>(), default_value = "cs2")]
        params: ParamSet,
    },
}

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("plant: error: {e}");
            ExitCode::from(e.code as u8)
        }
    }
}

fn run(cli: Cli) -> Result<(), PlantError> {
    match cli.command {
        Command::Scenarios { show } => scenarios(show),
        Command::Simulate {
            scenario,
            controller,
            precision,
            seed,
            out,
            dump_qp,
            plot,
        } => {
            let sc = Scenario::load(&scenario)?;
            let out = out.unwrap_or_else(|| PathBuf::from(format!("out/{}-{}", sc.name, controller.name())));
            let stop = stop_flag()?;
            let (summary, result) =
                simulate_to(&sc, controller, precision, seed, &out, dump_qp.as_deref(), &stop)?;
            let figures = if plot {
                let track = Track {
                    label: controller.label(),
                    rows: &result.rows,
                    method: controller,
                    precision,
                };
                let files = write_figures(&sc, &[track], &out)?;
                format!(" (and {} figures)", files.len())
            } else {
                String::new()
            };
            println!(
                "{} {} ({}): {}, speed dip max {:.4} m/s, cross-track RMS {}, final {:.4} m, {} violations -> {}{figures}",
                summary.scenario,
                summary.controller,
                summary.precision,
                path_verdict(&summary),
                summary.speed_dip_max,
                summary
                    .cross_track_rmse
                    .map_or_else(|| "n/a (run < 10 s)".into(), |v| format!("{v:.3} m")),
                summary.cross_track_final,
                summary.constraint_violations,
                out.display()
            );
            ended(&summary, &out)
        }
        Command::Compare {
            scenario,
            all,
            seed,
            out,
        } => {
            if all {
                let out = out.unwrap_or_else(|| PathBuf::from("out/compare-all"));
                let _lock = claim_dir(&out)?;
                remove_owned(&out, &["report.md"])?;
                let mut report =
                    String::from("# SMPC, MBD and the coupled MPC on every built-in scenario\n\n");
                report += "Each scenario's directory holds `table.md`, `table.csv`, the figures, and \
                           `smpc/`, `mbd/` and `coupled/` with `trajectory.csv` and `summary.json`.\n\n";
                let progress = progress_bar(BUILTIN.len() as u64, "scenarios");
                let stop = stop_flag()?;
                let mut failures = Vec::new();
                for name in BUILTIN {
                    progress.set_message(name);
                    let sc = Scenario::builtin(name).expect("built-in");
                    let cmp = compare_to(&sc, seed, &out.join(name), &stop)?;
                    report += &cmp.markdown;
                    report += &figure_links(name);
                    report += "\n";
                    progress.suspend(|| {
                        for line in &cmp.lines {
                            println!("{line}");
                        }
                    });
                    failures.extend(cmp.failures);
                    progress.inc(1);
                    if let Some(sig) = stop.requested() {
                        progress.finish_and_clear();
                        return Err(PlantError::signal(
                            sig,
                            format!(
                                "{} during {name}: stopped; what ran is in {}",
                                signal_name(sig),
                                out.display()
                            ),
                        ));
                    }
                }
                progress.finish_and_clear();
                let path = out.join("report.md");
                std::fs::write(&path, &report)
                    .map_err(|e| PlantError::run(format!("cannot write {}: {e}", path.display())))?;
                println!("-> {} (every table, with links to the figures)", path.display());
                return failed_runs(failures);
            }
            let sc = Scenario::load(scenario.as_deref().unwrap_or_default())?;
            let out = out.unwrap_or_else(|| PathBuf::from(format!("out/compare-{}", sc.name)));
            let stop = stop_flag()?;
            let cmp = compare_to(&sc, seed, &out, &stop)?;
            print!("{}", cmp.markdown);
            println!(
                "-> {} (table.md, table.csv, {}, smpc/, mbd/)",
                out.display(),
                FIGURES.map(|f| f.file).join(", ")
            );
            if let Some(sig) = stop.requested() {
                return Err(PlantError::signal(
                    sig,
                    format!("{}: stopped; what ran is in {}", signal_name(sig), out.display()),
                ));
            }
            failed_runs(cmp.failures)
        }
        Command::Hil {
            scenario,
            controller,
            link,
            firmware,
            inject_bit_flips,
            mcu_clock,
            mode,
            rate_scale,
            spawn_controller,
            service,
            wait,
            precision,
            seed,
            deadline_ms,
            connect_timeout,
            on_fault,
            reconnect_timeout,
            safe_command,
            stall_ticks,
            no_trajectory,
            out,
        } => {
            let link = hil_link(
                link.as_deref(),
                firmware,
                inject_bit_flips,
                spawn_controller,
                &service,
            )?;
            let qemu = link.is_firmware();
            if qemu && precision.is_some_and(|p| p != Precision::F32) {
                return Err(PlantError::usage(
                    "--link qemu / serial: the node firmware's controller is f32 (--precision f32 or none)",
                ));
            }
            let precision = if qemu { Some(Precision::F32) } else { precision };
            if !qemu && precision.is_some() && !spawn_controller {
                return Err(PlantError::usage(
                    "--precision sets the float type of the node --spawn-controller starts; with \
                     --service the node's own `controller-node --precision` decides",
                ));
            }
            let sc = Scenario::load(&scenario)?;
            let precision = precision.unwrap_or(Precision::F64);
            // The spawned node builds its controller in its own float type: check the
            // scenario in it before anything starts.
            sc.check(precision)
                .map_err(|e| PlantError::usage(format!("scenario {}: {e}", sc.name)))?;
            let (tx, tz) = parse_pair(&safe_command, "--safe-command")?;
            if tx.abs() > sc.surge.tau_max || tz.abs() > sc.heading.tau_max {
                return Err(PlantError::usage(format!(
                    "--safe-command {tx:?},{tz:?} is outside the scenario's limits |tau_x| <= {}, |tau_z| <= {}",
                    sc.surge.tau_max, sc.heading.tau_max
                )));
            }
            let secs = |name: &str, v: f64, lo: f64, hi: f64| -> Result<Duration, PlantError> {
                if v.is_finite() && (lo..=hi).contains(&v) {
                    Ok(Duration::from_secs_f64(v))
                } else {
                    Err(PlantError::usage(format!(
                        "{name} must be in [{lo}, {hi}], got {v:?}"
                    )))
                }
            };
            if !(1e-3..=1e4).contains(&rate_scale) {
                return Err(PlantError::usage(format!(
                    "--rate-scale must be in [0.001, 10000], got {rate_scale:?}"
                )));
            }
            if mcu_clock && !(qemu && matches!(mode, ModeArg::Paced)) {
                return Err(PlantError::usage(
                    "--mcu-clock goes with --mode paced and --link qemu or serial:PATH",
                ));
            }
            let period = sc.ts / rate_scale;
            if mcu_clock && !(1e-3..=1.3).contains(&period) {
                return Err(PlantError::usage(format!(
                    "--mcu-clock: the firmware keeps a period of 1 ms to 1.3 s (SysTick), and ts / --rate-scale is {period:.3e} s"
                )));
            }
            if sc.ts / rate_scale < 1e-5 {
                return Err(PlantError::usage(format!(
                    "--rate-scale {rate_scale} makes a period of {:.3e} s: at least 10 us",
                    sc.ts / rate_scale
                )));
            }
            let deadline = match deadline_ms {
                None => LOCKSTEP_DEADLINE,
                Some(ms) => {
                    if !(ms.is_finite() && ms > 0.0 && ms <= 3.6e6) {
                        return Err(PlantError::usage(format!(
                            "--deadline-ms must be in (0, 3600000], got {ms:?}"
                        )));
                    }
                    Duration::from_secs_f64(ms / 1000.0)
                }
            };
            if !(1..=1_000_000).contains(&stall_ticks) {
                return Err(PlantError::usage(format!(
                    "--stall-ticks must be in [1, 1000000], got {stall_ticks}"
                )));
            }
            if let Some(s) = &service {
                shm_bridge::iceoryx::validate_service(s).map_err(|e| PlantError::usage(e.to_string()))?;
            }
            let opts = HilOptions {
                link,
                inject_bit_flips,
                mcu_clock,
                method: controller,
                mode: match mode {
                    ModeArg::Lockstep => HilMode::Lockstep,
                    ModeArg::Paced => HilMode::Paced,
                },
                rate_scale,
                wait: match wait {
                    WaitArg::Event => WaitMode::Event,
                    WaitArg::Poll => WaitMode::Poll,
                },
                spawn: spawn_controller,
                service,
                precision,
                seed,
                deadline,
                connect_timeout: secs("--connect-timeout", connect_timeout, 0.0, 3600.0)?,
                on_fault: match on_fault {
                    OnFaultArg::Stop => OnFault::Stop,
                    OnFaultArg::Wait => OnFault::Wait,
                },
                reconnect_timeout: secs("--reconnect-timeout", reconnect_timeout, 0.0, 3600.0)?,
                safe_command: (tx, tz),
                stall_ticks,
                keep_trajectory: !no_trajectory,
            };
            let out =
                out.unwrap_or_else(|| PathBuf::from(format!("out/{}-{}-hil", sc.name, controller.name())));
            let _lock = claim_dir(&out)?;
            let stop = stop_flag()?;
            let progress = Progress::start(progress_bar(sc.ticks() as u64, "ticks"));
            // run_hil clears the directory's earlier files only once the run owns its
            // service and has its node: a refused or unconnected run removes nothing.
            let res = run_hil(&sc, &opts, &out, &stop, &progress.ticks);
            drop(progress);
            let res = res?;
            let mut summary = summarize(&sc, controller.name(), &res.precision, &res.sim, false);
            summary.ticks = res.ipc.ticks;
            summary.ipc = Some(res.ipc.clone());
            write_summary(&out.join("summary.json"), &summary)?;
            let ipc = &res.ipc;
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
            ended(&summary, &out)
        }
        Command::Sweep {
            spec,
            out,
            shard,
            jobs,
        } => {
            let spec = Spec::load(&spec)?;
            let shard = shard.as_deref().map_or(Ok(Shard::ALL), Shard::parse)?;
            let jobs = jobs.map_or_else(
                || std::thread::available_parallelism().map_or(1, |n| n.get()),
                usize::from,
            );
            let stop = stop_flag()?;
            let start = std::time::Instant::now();
            let done = plant::sweep::run(&spec, &out, shard, jobs, &stop)?;
            swept(
                &spec.name,
                &done,
                &out,
                start.elapsed().as_secs_f64(),
                shard,
                jobs,
            )
        }
        Command::SweepMerge { out, shards } => {
            let start = std::time::Instant::now();
            let done = plant::sweep::merge(&out, &shards)?;
            swept(
                "merged",
                &done,
                &out,
                start.elapsed().as_secs_f64(),
                Shard::ALL,
                1,
            )
        }
        Command::Replay {
            inputs,
            out,
            x0,
            params,
        } => {
            let set = params;
            let x0 = match x0 {
                None => VesselState::default(),
                Some(s) => parse_x0(&s)?,
            };
            let rows = read_inputs(&inputs)?;
            let states = replay(&rows, x0, VesselParams::named(set))?;
            write_states(&out, &states)?;
            println!("replayed {} input rows -> {}", rows.len(), out.display());
            Ok(())
        }
    }
}

/// What `plant sweep` and `sweep-merge` print, and their exit: 128 + signal if a signal
/// stopped the sweep (its finished rows written).
fn swept(
    name: &str,
    done: &Outcome,
    out: &Path,
    secs: f64,
    shard: Shard,
    jobs: usize,
) -> Result<(), PlantError> {
    let slice = if shard == Shard::ALL {
        String::new()
    } else {
        format!(" (slice {}/{})", shard.k, shard.n)
    };
    println!(
        "{name}{slice}: {} of {} runs in {secs:.1} s on {jobs} thread(s), {} did not end ok -> {}",
        done.rows,
        done.expected,
        done.not_ok,
        out.join(plant::sweep::CASES).display()
    );
    for f in &done.written {
        println!("  {}", f.display());
    }
    if let Some(sig) = done.stopped {
        return Err(PlantError::signal(
            sig,
            format!(
                "{}: the sweep stopped; its {} finished runs are in {}, the rest named in {}",
                signal_name(sig),
                done.rows,
                out.join(plant::sweep::CASES).display(),
                out.join(plant::sweep::MISSING).display()
            ),
        ));
    }
    Ok(())
}

fn scenarios(show: Option<String>) -> Result<(), PlantError> {
    match show {
        Some(name) => {
            let sc = Scenario::builtin(&name).ok_or_else(|| {
                PlantError::usage(format!(
                    "unknown built-in scenario '{name}' (one of {})",
                    BUILTIN.join(", ")
                ))
            })?;
            print!("{}", sc.to_toml());
        }
        None => {
            for name in BUILTIN {
                let sc = Scenario::builtin(name).expect("built-in");
                println!("{name:<12} {}", sc.description);
            }
        }
    }
    Ok(())
}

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

fn parse_x0(s: &str) -> Result<VesselState<f64>, PlantError> {
    let vals: Vec<&str> = s.split(',').map(str::trim).collect();
    if vals.len() != 6 {
        return Err(PlantError::usage(format!(
            "--x0 needs six comma-separated numbers x,y,psi,u,v,r, got {} in '{s}'",
            vals.len()
        )));
    }
    let mut a = [0.0; 6];
    for (i, v) in vals.iter().enumerate() {
        a[i] = v.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| {
            PlantError::usage(format!("--x0: '{v}' (field {}) is not a finite number", i + 1))
        })?;
    }
    Ok(VesselState::from_array(a))
}

fn simulate_to(
    sc: &Scenario,
    controller: ControllerKind,
    precision: Precision,
    seed: Option<u64>,
    out: &Path,
    dump_qp: Option<&Path>,
    stop: &StopFlag,
) -> Result<(Summary, SimResult), PlantError> {
    let _lock = claim_dir(out)?;
    // A scenario the run's float type cannot hold is refused before anything is touched.
    sc.check(precision)
        .map_err(|e| PlantError::usage(format!("scenario {}: {e}", sc.name)))?;
    // What an earlier run left here is not this run's: its figures beside new data would
    // pass for this run's. Removed only once the run's arguments are known to be good.
    let mut owned = vec!["trajectory.csv", "summary.json", plant::output::LOCK_FILE];
    owned.extend(FIGURES.iter().map(|f| f.file));
    // The export must not be one of the run's own files (it would interleave with the rows,
    // be overwritten by the summary or a figure, or clobber the lock).
    if let Some(p) = dump_qp {
        let own = |f: &&str| {
            let mine = out.join(f);
            p == mine
                || (p.file_name() == mine.file_name()
                    && p.parent().and_then(|d| d.canonicalize().ok()) == out.canonicalize().ok())
        };
        if owned.iter().any(own) {
            return Err(PlantError::usage(format!(
                "--dump-qp {} is one of the run's own files in {}",
                p.display(),
                out.display()
            )));
        }
    }
    let mut dump = match dump_qp {
        Some(p) => Some(BufWriter::new(std::fs::File::create(p).map_err(|e| {
            PlantError::usage(format!("--dump-qp: cannot create {}: {e}", p.display()))
        })?)),
        None => None,
    };
    owned.retain(|f| *f != plant::output::LOCK_FILE);
    remove_owned(out, &owned)?;
    let trajectory = out.join("trajectory.csv");
    let result = simulate(
        sc,
        SimOptions {
            method: controller,
            precision,
            seed,
            dump_qp: dump.as_mut().map(|w| w as &mut dyn std::io::Write),
            trajectory: Some(&trajectory),
            keep_rows: true,
            stop: stop.clone(),
        },
    )?;
    if let Some(mut w) = dump {
        std::io::Write::flush(&mut w).map_err(|e| PlantError::run(format!("--dump-qp: {e}")))?;
    }
    let summary = summarize(sc, controller.name(), precision.name(), &result, true);
    write_summary(&out.join("summary.json"), &summary)?;
    Ok((summary, result))
}

/// What `compare_to` made of one scenario.
struct Comparison {
    markdown: String,
    /// One line per controller: the verdict `simulate` prints.
    lines: Vec<String>,
    /// Runs that ended early (their files are written).
    failures: Vec<String>,
}

/// Runs every controller (SMPC, MBD, coupled) into DIR/smpc, DIR/mbd, DIR/coupled and writes DIR/table.md, DIR/table.csv and
/// the figures. A run that ends early is reported, not fatal: what it computed is written.
fn compare_to(
    sc: &Scenario,
    seed: Option<u64>,
    out: &Path,
    stop: &StopFlag,
) -> Result<Comparison, PlantError> {
    let _lock = claim_dir(out)?;
    remove_owned(out, &["table.md", "table.csv"])?;
    let mut done: Vec<(ControllerKind, Summary, SimResult)> = Vec::new();
    for method in ControllerKind::ALL {
        let (summary, run) = simulate_to(
            sc,
            method,
            Precision::F64,
            seed,
            &out.join(method.name()),
            None,
            stop,
        )?;
        done.push((method, summary, run));
        if stop.requested().is_some() {
            // The tables of what ran; no figures of a half-done comparison.
            break;
        }
    }
    let runs: Vec<(&str, &Summary)> = done.iter().map(|(m, s, _)| (m.label(), s)).collect();
    let (md, csv) = (comparison_markdown(&sc.name, &runs), comparison_csv(&runs));
    for (file, text) in [("table.md", &md), ("table.csv", &csv)] {
        let path = out.join(file);
        std::fs::write(&path, text)
            .map_err(|e| PlantError::run(format!("cannot write {}: {e}", path.display())))?;
    }
    if stop.requested().is_none() {
        let tracks: Vec<Track> = done
            .iter()
            .map(|(m, _, run)| Track {
                label: m.label(),
                rows: &run.rows,
                method: *m,
                precision: Precision::F64,
            })
            .collect();
        let files = write_figures(sc, &tracks, out)?;
        log::info!("{}: {} figures in {}", sc.name, files.len(), out.display());
    }
    let lines = runs
        .iter()
        .map(|(label, s)| {
            format!(
                "{:<14} {:<5} {}, speed dip max {:.4} m/s, overshoot max {:.4} m/s, {} violations",
                sc.name,
                label,
                path_verdict(s),
                s.speed_dip_max,
                s.speed_overshoot_max,
                s.constraint_violations
            )
        })
        .collect();
    let failures = runs
        .iter()
        .filter_map(|(label, s)| s.failure.as_ref().map(|f| format!("{} {label}: {f}", sc.name)))
        .collect();
    Ok(Comparison {
        markdown: md,
        lines,
        failures,
    })
}

/// Exit 1 naming the runs that ended early, if any did (their files are written).
fn failed_runs(failures: Vec<String>) -> Result<(), PlantError> {
    if failures.is_empty() {
        Ok(())
    } else {
        Err(PlantError::run(format!(
            "{} run(s) ended early (their files are written): {}",
            failures.len(),
            failures.join("; ")
        )))
    }
}

/// The report's line of links to one scenario's tables and figures (relative to report.md).
fn figure_links(dir: &str) -> String {
    let mut s = format!("\nTables: [table.md]({dir}/table.md), [table.csv]({dir}/table.csv). Figures:");
    for (i, f) in FIGURES.iter().enumerate() {
        let name = f.file.trim_end_matches(".png").replace('_', " ");
        s += &format!("{} [{name}]({dir}/{})", if i == 0 { "" } else { "," }, f.file);
    }
    s + ".\n"
}

/// A progress bar drawn by a thread of its own from a tick counter, so that no terminal
/// write lands on a paced tick.
struct Progress {
    ticks: std::sync::Arc<std::sync::atomic::AtomicU64>,
    done: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Progress {
    fn start(bar: indicatif::ProgressBar) -> Self {
        use std::sync::atomic::Ordering;
        let ticks = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
        let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let thread = (!bar.is_hidden()).then(|| {
            let (ticks, done) = (ticks.clone(), done.clone());
            std::thread::spawn(move || {
                while !done.load(Ordering::Relaxed) {
                    bar.set_position(ticks.load(Ordering::Relaxed));
                    std::thread::sleep(Duration::from_millis(200));
                }
                bar.finish_and_clear();
            })
        });
        Progress { ticks, done, thread }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.done.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// SIGINT and SIGTERM stop a run at the next tick boundary from now on.
fn stop_flag() -> Result<StopFlag, PlantError> {
    StopFlag::install().map_err(|e| PlantError::run(format!("cannot catch signals: {e}")))
}

/// The exit of a run whose files are written: 128 + signal if a signal stopped it, 1 if it
/// ended early, else success.
fn ended(summary: &Summary, out: &Path) -> Result<(), PlantError> {
    if let Some(s) = &summary.stopped {
        return Err(PlantError::signal(
            s.signo,
            format!(
                "{} at tick {}: the run stopped there; its {} rows and summary are in {}",
                s.signal,
                s.tick,
                summary.ticks,
                out.display()
            ),
        ));
    }
    match &summary.failure {
        Some(why) => Err(PlantError::run(format!(
            "{why}; the {} rows before it are in {}",
            summary.ticks,
            out.display()
        ))),
        None => Ok(()),
    }
}

/// Where the node firmware's ELF is by default: the firmware's own target directory in
/// this source tree (`cd controller/firmware && cargo build --release` puts it there).
fn default_firmware() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../controller/firmware/target/thumbv7em-none-eabihf/release/node")
}

/// The link of `plant hil` from its options; every bad combination is a usage error.
fn hil_link(
    link: Option<&str>,
    firmware: Option<PathBuf>,
    inject_bit_flips: Option<u64>,
    spawn_controller: bool,
    service: &Option<String>,
) -> Result<LinkSpec, PlantError> {
    let qemu_elf = firmware.is_some();
    let spec = LinkSpec::parse(
        link.unwrap_or("iceoryx2"),
        firmware.unwrap_or_else(default_firmware),
    )
    .map_err(PlantError::usage)?;
    match &spec {
        LinkSpec::Iceoryx => {
            if qemu_elf || inject_bit_flips.is_some() {
                return Err(PlantError::usage(
                    "--firmware and --inject-bit-flips go with --link qemu (or serial:PATH)",
                ));
            }
            if !spawn_controller && service.is_none() {
                return Err(PlantError::usage(
                    "--link iceoryx2 needs --spawn-controller or --service NAME",
                ));
            }
        }
        LinkSpec::Qemu { firmware } => {
            if !firmware.is_file() {
                return Err(PlantError::usage(format!(
                    "--link qemu: the node firmware {} is not there (build it: cd controller/firmware && cargo build --release)",
                    firmware.display()
                )));
            }
        }
        LinkSpec::Serial { .. } => {
            if qemu_elf {
                return Err(PlantError::usage(
                    "--firmware goes with --link qemu: a board runs what was flashed on it",
                ));
            }
        }
    }
    if spec.is_firmware() {
        if spawn_controller || service.is_some() {
            return Err(PlantError::usage(
                "--link qemu and serial:PATH reach the node firmware: no --spawn-controller or --service",
            ));
        }
        if inject_bit_flips.is_some_and(|n| n < 2) {
            return Err(PlantError::usage("--inject-bit-flips must be at least 2"));
        }
    }
    Ok(spec)
}
