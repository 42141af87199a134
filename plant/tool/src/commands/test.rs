//! `plant test`: hard-loop test suites. Every scenario file under the paths, with each of
//! its controllers, run in-process or over a link, its expectations judged by the plant;
//! DIR/report.md and, with `--junit`, a JUnit XML report; exit 0 when every expectation of
//! every case holds, 1 when one fails (or a run ends early), 2 for a bad file or option.
//! docs/hard-loop-testing.md is the user's guide.

use super::hil::default_firmware;
use super::{named, stop_flag};
use crate::figures::{write_figures, Track, FIGURES};
use crate::hil::options::{HilMode, HilOptions, Link, NodeSource, OnFault, Qemu, Serial, SharedMemory};
use crate::hil::{run_hil, HilSummary};
use controller::ControllerKind;
use plant_sim::expect::Verdict;
use plant_sim::metrics::summarize;
use plant_sim::output::{ensure_dir, write_judged_summary};
use plant_sim::stop::Stop;
use plant_sim::{PlantError, Precision, Scenario};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario files, or directories searched for *.toml files (recursively, in name order).
    #[arg(required = true, value_name = "PATH")]
    paths: Vec<PathBuf>,
    /// The controllers to run each file with (repeatable) [default: the file's `controllers`, else every controller].
    #[arg(long, value_parser = named::<ControllerKind>())]
    controller: Vec<ControllerKind>,
    /// inprocess (the controller in this process), iceoryx2 (a controller-node process per case over shared memory), qemu (the node firmware under qemu-system-arm) or serial:PATH[,BAUD] (the node firmware on a board at serial device PATH: one case at a time).
    #[arg(
        long,
        default_value = "inprocess",
        value_name = "inprocess|iceoryx2|qemu|serial:PATH[,BAUD]"
    )]
    link: String,
    /// Float type of the controller (inprocess and iceoryx2; the firmware is f32).
    #[arg(long, value_parser = named::<Precision>(), default_value = "f64")]
    precision: Precision,
    /// Over a link: lockstep (each tick waits for its command: the trajectory is
    /// simulate's) or paced (a wall-clock tick of Ts / --rate-scale: a command that misses
    /// its tick is held over and counted, the trajectory depends on the machine's timing).
    #[arg(long, default_value = "lockstep", value_parser = ["lockstep", "paced"])]
    mode: String,
    /// --mode paced: the 10 Hz loop at this many times real time (as plant hil's).
    #[arg(long, value_name = "X")]
    rate_scale: Option<f64>,
    /// --link qemu: the node firmware's ELF [default: as plant hil's].
    #[arg(long, value_name = "ELF")]
    firmware: Option<PathBuf>,
    /// Cases run side by side [default: the cores].
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// Output directory: DIR/<scenario>/<controller>/ per case, DIR/report.md.
    #[arg(long, value_name = "DIR", default_value = "out/test")]
    out: PathBuf,
    /// Also write a JUnit XML report to FILE (a testsuite per file, a testcase per case and controller).
    #[arg(long, value_name = "FILE")]
    junit: Option<PathBuf>,
    /// Record each case's trajectory digest in its file (`trajectory_digest` of an
    /// `[[expect]]`, added if the file has none): the regression baseline.
    #[arg(long)]
    bless: bool,
}

/// One case: a file's scenario with one controller.
struct Case {
    file: PathBuf,
    scenario: Scenario,
    controller: ControllerKind,
}

/// How a case ended.
struct Outcome {
    file: PathBuf,
    scenario: String,
    controller: ControllerKind,
    verdicts: Vec<Verdict>,
    /// Why the run itself failed or stopped (no verdict can stand for it), if it did.
    error: Option<String>,
    seconds: f64,
    dir: PathBuf,
    digest: Option<String>,
    /// The figures of a failed case were drawn into its directory.
    figures: bool,
}

impl Outcome {
    fn passed(&self) -> bool {
        self.error.is_none() && self.verdicts.iter().all(|v| v.pass)
    }
}

/// The *.toml files of the paths: a file as given, a directory searched recursively.
fn collect(paths: &[PathBuf]) -> Result<Vec<PathBuf>, PlantError> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), PlantError> {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| PlantError::usage(format!("cannot read {}: {e}", dir.display())))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .collect();
        entries.sort();
        for p in entries {
            if p.is_dir() {
                walk(&p, out)?;
            } else if p.extension().is_some_and(|x| x == "toml") {
                out.push(p);
            }
        }
        Ok(())
    }
    let mut files = Vec::new();
    for p in paths {
        if p.is_dir() {
            let before = files.len();
            walk(p, &mut files)?;
            if files.len() == before {
                return Err(PlantError::usage(format!(
                    "{}: no *.toml scenario file in it",
                    p.display()
                )));
            }
        } else if p.is_file() {
            files.push(p.clone());
        } else {
            return Err(PlantError::usage(format!(
                "{}: no such file or directory",
                p.display()
            )));
        }
    }
    Ok(files)
}

pub fn exec(args: Args) -> Result<(), PlantError> {
    let serial = match args.link.strip_prefix("serial:") {
        Some(rest) => Some(Link::parse_serial(rest)?),
        None if matches!(args.link.as_str(), "inprocess" | "iceoryx2" | "qemu") => None,
        None => {
            return Err(PlantError::usage(format!(
                "--link must be inprocess, iceoryx2, qemu or serial:PATH[,BAUD], got {:?}",
                args.link
            )))
        }
    };
    // The node firmware's controller is f32, on QEMU and on a board.
    let on_firmware = args.link == "qemu" || serial.is_some();
    if serial.is_some() {
        if args.firmware.is_some() {
            return Err(PlantError::usage(
                "--firmware goes with --link qemu: a board runs what was flashed on it",
            ));
        }
        if args.jobs.is_some_and(|n| n != 1) {
            return Err(PlantError::usage(
                "--link serial:PATH is one board: its cases run one at a time (--jobs 1)",
            ));
        }
    }
    if let Some((path, baud)) = &serial {
        // A path that is no serial device is the command line's error, said once, before
        // any case (each case opens the device again).
        drop(shm_bridge::serial::SerialDevice::open(path, *baud).map_err(crate::hil::link_error)?);
    }
    let files = collect(&args.paths)?;
    // Every file read and checked before anything runs: a bad one is exit 2 with nothing run.
    let mut cases: Vec<Case> = Vec::new();
    let mut names: Vec<(String, PathBuf)> = Vec::new();
    for f in &files {
        let path = f.to_string_lossy();
        let sc = Scenario::load(&path)?;
        if let Some((_, other)) = names.iter().find(|(n, _)| *n == sc.name) {
            return Err(PlantError::usage(format!(
                "{} and {} both name their scenario \"{}\" (each case's output directory)",
                other.display(),
                f.display(),
                sc.name
            )));
        }
        names.push((sc.name.clone(), f.clone()));
        sc.check(if on_firmware {
            Precision::F32
        } else {
            args.precision
        })
        .map_err(|e| PlantError::usage(format!("scenario file {path}: {e}")))?;
        let controllers = if !args.controller.is_empty() {
            args.controller.clone()
        } else {
            let named = sc
                .controller_kinds()
                .map_err(|e| PlantError::usage(format!("scenario file {path}: {e}")))?;
            if named.is_empty() {
                ControllerKind::ALL.to_vec()
            } else {
                named
            }
        };
        for controller in controllers {
            cases.push(Case {
                file: f.clone(),
                scenario: sc.clone(),
                controller,
            });
        }
    }
    let mode = if args.mode == "paced" {
        HilMode::Paced
    } else {
        HilMode::Lockstep
    };
    if mode == HilMode::Paced && args.link == "inprocess" {
        return Err(PlantError::usage(
            "--mode paced needs a link (--link iceoryx2 or qemu): in-process there is no clock to keep",
        ));
    }
    if mode == HilMode::Lockstep && args.rate_scale.is_some() {
        return Err(PlantError::usage("--rate-scale goes with --mode paced"));
    }
    if mode == HilMode::Paced && args.bless {
        return Err(PlantError::usage(
            "--bless records a trajectory digest, and a paced run's trajectory depends on the machine's timing: bless in lockstep",
        ));
    }
    let pace = Pace {
        mode,
        rate_scale: args.rate_scale.unwrap_or(1.0),
    };
    let link = match args.link.as_str() {
        "inprocess" => None,
        "iceoryx2" => Some(Link::SharedMemory(SharedMemory {
            node: NodeSource::Spawn(args.precision),
            wait: shm_bridge::WaitMode::Event,
        })),
        _ if serial.is_some() => serial.clone().map(|(path, baud)| {
            Link::Serial(Serial {
                path,
                baud,
                mcu_clock: false,
                bit_flips: None,
            })
        }),
        _ => Some(Link::Qemu(Qemu {
            firmware: args.firmware.clone().unwrap_or_else(default_firmware),
            mcu_clock: false,
            bit_flips: None,
        })),
    };
    // A case the link cannot run (a `kill` of a board on a serial line) is skipped, saying
    // why; any other refusal of the link's options is the file's error.
    let mut skipped = Vec::new();
    if let Some(l) = &link {
        let mut runnable = Vec::new();
        for c in cases {
            let kill = c.scenario.fault.iter().position(|f| f.kind == "kill");
            if let (Some(i), Link::Serial(_)) = (kill, l) {
                skipped.push((
                    c,
                    format!("fault[{i}] kills the node: a board on a serial line is not the plant's to kill (in-process, over iceoryx2 and under QEMU)"),
                ));
                continue;
            }
            case_options(l, &c, pace).check(&c.scenario)?;
            runnable.push(c);
        }
        cases = runnable;
    }
    for (c, why) in &skipped {
        println!(
            "skip {} {} {}: {why}",
            c.file.display(),
            c.controller.name(),
            args.link
        );
    }
    if let Some(n) = args.jobs {
        if n == 0 || n > 1024 {
            return Err(PlantError::usage(format!("--jobs must be 1 to 1024, got {n}")));
        }
    }
    ensure_dir(&args.out)?;
    let stop = stop_flag()?;
    let jobs = match serial {
        Some(_) => 1,
        None => args
            .jobs
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| PlantError::run(format!("cannot start {jobs} threads: {e}")))?;
    let start = Instant::now();
    let bar = crate::progress::progress_bar(cases.len() as u64, "cases");
    let outcomes = Mutex::new(Vec::new());
    // The link as the lines, the report and JUnit name it (with its pace when paced).
    let link_label = match pace.mode {
        HilMode::Paced => format!("{} paced x{}", args.link, pace.rate_scale),
        HilMode::Lockstep => args.link.clone(),
    };
    let link_name = link_label.as_str();
    pool.install(|| {
        cases.par_iter().for_each(|c| {
            if stop.as_atomic().requested().is_some() {
                return;
            }
            let o = run_case(
                c,
                link.as_ref(),
                pace,
                args.precision,
                &args.out,
                stop.as_atomic(),
            );
            bar.inc(1);
            // The line above the bar (and on stdout whether or not the bar is drawn).
            bar.suspend(|| {
                println!(
                    "{} {} {} {} ({}){} {:.1} s",
                    if o.passed() { "pass" } else { "FAIL" },
                    o.file.display(),
                    o.controller.name(),
                    link_name,
                    verdict_count(&o),
                    o.error.as_ref().map_or(String::new(), |e| format!(": {e}")),
                    o.seconds
                )
            });
            if let Ok(mut v) = outcomes.lock() {
                v.push(o);
            }
        })
    });
    bar.finish_and_clear();
    let mut outcomes = outcomes.into_inner().unwrap_or_default();
    // The cases in their files' and controllers' order, whatever finished first.
    let order = |o: &Outcome| {
        cases
            .iter()
            .position(|c| c.file == o.file && c.controller == o.controller)
            .unwrap_or(usize::MAX)
    };
    outcomes.sort_by_key(order);
    let wall = start.elapsed().as_secs_f64();
    let report = args.out.join("report.md");
    std::fs::write(
        &report,
        report_md(&outcomes, &skipped, cases.len(), link_name, wall),
    )
    .map_err(|e| PlantError::run(format!("cannot write {}: {e}", report.display())))?;
    if let Some(j) = &args.junit {
        write_junit(j, &outcomes, &skipped, link_name)?;
    }
    if args.bless {
        bless(&outcomes)?;
    }
    let failed = outcomes.iter().filter(|o| !o.passed()).count();
    println!(
        "{} of {} case(s) passed, {failed} failed, {} not run, {} skipped, {wall:.1} s -> {}",
        outcomes.len() - failed,
        cases.len(),
        cases.len() - outcomes.len(),
        skipped.len(),
        report.display()
    );
    if let Some(sig) = stop.as_atomic().requested() {
        return Err(PlantError::signal(
            sig,
            format!(
                "stopped: the {} finished case(s) are in {}",
                outcomes.len(),
                report.display()
            ),
        ));
    }
    if failed > 0 {
        return Err(PlantError::run(format!(
            "{failed} case(s) failed: {}",
            report.display()
        )));
    }
    Ok(())
}

fn verdict_count(o: &Outcome) -> String {
    let pass = o.verdicts.iter().filter(|v| v.pass).count();
    format!("{pass}/{} expectations", o.verdicts.len())
}

/// How the cases over a link keep time.
#[derive(Clone, Copy)]
struct Pace {
    mode: HilMode,
    rate_scale: f64,
}

/// The options a case runs with over `link`: the mode, and where the case kills the node,
/// `--on-fault wait` (the plant kills the node it started, starts it again and waits for it).
fn case_options(link: &Link, c: &Case, pace: Pace) -> HilOptions {
    let mut opts = HilOptions::new(link.clone(), c.controller, pace.mode);
    opts.rate_scale = pace.rate_scale;
    if c.scenario.fault.iter().any(|f| f.kind == "kill") {
        opts.on_fault = OnFault::Wait;
    }
    opts
}

/// Runs one case into DIR/<scenario>/<controller>.
fn run_case(
    c: &Case,
    link: Option<&Link>,
    pace: Pace,
    precision: Precision,
    out: &Path,
    stop: &dyn Stop,
) -> Outcome {
    let dir = out.join(&c.scenario.name).join(c.controller.name());
    let t0 = Instant::now();
    let mut o = Outcome {
        file: c.file.clone(),
        scenario: c.scenario.name.clone(),
        controller: c.controller,
        verdicts: Vec::new(),
        error: None,
        seconds: 0.0,
        dir: dir.clone(),
        digest: None,
        figures: false,
    };
    let res = std::fs::create_dir_all(&dir)
        .map_err(|e| PlantError::run(format!("cannot create {}: {e}", dir.display())))
        .and_then(|_| match link {
            None => {
                super::simulate::simulate_to(&c.scenario, c.controller, precision, None, &dir, None, stop)
                    .map(|(summary, run, verdicts)| {
                        (
                            summary.failure.or(summary.stopped.map(|s| s.signal)),
                            verdicts,
                            run.rows,
                            precision,
                        )
                    })
            }
            Some(l) => {
                let opts = case_options(l, c, pace);
                let ticks = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
                run_hil(&c.scenario, &opts, &dir, stop, &ticks).and_then(|res| {
                    let mut summary =
                        summarize(&c.scenario, c.controller.name(), &res.precision, &res.sim, false);
                    summary.ticks = res.ipc.ticks;
                    let trajectory = dir.join("trajectory.csv");
                    let verdicts = write_judged_summary(
                        &dir.join("summary.json"),
                        &HilSummary {
                            summary: &summary,
                            ipc: &res.ipc,
                        },
                        &c.scenario,
                        &res.sim.rows,
                        &res.sim.faults_applied,
                        c.controller.name(),
                        Some(&trajectory),
                    )?;
                    let p = if res.precision == "f32" {
                        Precision::F32
                    } else {
                        Precision::F64
                    };
                    Ok((
                        summary.failure.or(summary.stopped.map(|s| s.signal)),
                        verdicts,
                        res.sim.rows,
                        p,
                    ))
                })
            }
        });
    match res {
        Ok((failure, verdicts, rows, p)) => {
            o.error = failure.map(|f| format!("the run ended early: {f}"));
            o.verdicts = verdicts;
            // A failed case gets its figures, the fault windows shaded, for the report to link
            // (the leg and cross-track error drawn are the plant's, not the controller's).
            if !o.passed() && !rows.is_empty() {
                let rows = plant_sim::metrics::plant_view(&c.scenario, &rows);
                let track = Track {
                    label: c.controller.label(),
                    rows: &rows,
                    method: c.controller,
                    precision: p,
                };
                o.figures = write_figures(&c.scenario, &[track], &dir).is_ok();
            }
        }
        Err(e) => o.error = Some(e.message().to_string()),
    }
    o.digest = std::fs::read(dir.join("trajectory.csv"))
        .ok()
        .map(|b| plant_sim::expect::digest(&b));
    o.seconds = t0.elapsed().as_secs_f64();
    o
}

/// DIR/report.md: the failures first, then a line per case.
fn report_md(
    outcomes: &[Outcome],
    skipped: &[(Case, String)],
    total: usize,
    link: &str,
    wall: f64,
) -> String {
    let failed: Vec<&Outcome> = outcomes.iter().filter(|o| !o.passed()).collect();
    let mut s = format!(
        "# plant test\n\n{} of {total} case(s) passed, {} failed, {} not run, {} skipped; link {link}; {wall:.1} s.\n\n",
        outcomes.len() - failed.len(),
        failed.len(),
        total - outcomes.len(),
        skipped.len()
    );
    if !failed.is_empty() {
        s += "## Failures\n\n";
        for o in &failed {
            s += &format!(
                "- **{} {}** ({}), [summary]({}/summary.json){}\n",
                o.scenario,
                o.controller.name(),
                o.file.display(),
                rel(&o.dir),
                if o.figures {
                    FIGURES
                        .iter()
                        .map(|f| {
                            format!(
                                ", [{}]({}/{})",
                                f.file.trim_end_matches(".png"),
                                rel(&o.dir),
                                f.file
                            )
                        })
                        .collect::<String>()
                } else {
                    String::new()
                }
            );
            if let Some(e) = &o.error {
                s += &format!("  - the run: {e}\n");
            }
            for v in o.verdicts.iter().filter(|v| !v.pass) {
                s += &format!(
                    "  - expect[{}] {}: measured {}{}{}\n",
                    v.index,
                    v.name,
                    v.measured,
                    v.t.map_or(String::new(), |t| format!(
                        ", first at t = {t:.1} s (tick {})",
                        v.tick.unwrap_or(0)
                    )),
                    v.why.as_ref().map_or(String::new(), |w| format!(" - {w}"))
                );
            }
        }
        s += "\n";
    }
    s += "## Cases\n\n| result | scenario | controller | link | expectations | file | time |\n|---|---|---|---|---|---|---|\n";
    let mut rows: Vec<&Outcome> = failed.clone();
    rows.extend(outcomes.iter().filter(|o| o.passed()));
    for o in rows {
        s += &format!(
            "| {} | [{}]({}/summary.json) | {} | {link} | {} | {} | {:.1} s |\n",
            if o.passed() { "pass" } else { "**FAIL**" },
            o.scenario,
            rel(&o.dir),
            o.controller.name(),
            verdict_count(o),
            o.file.display(),
            o.seconds
        );
    }
    for (c, why) in skipped {
        s += &format!(
            "| skipped | {} | {} | {link} | {why} | {} | |\n",
            c.scenario.name,
            c.controller.name(),
            c.file.display()
        );
    }
    s
}

/// A case directory relative to the report (DIR/<scenario>/<controller>).
fn rel(dir: &Path) -> String {
    let parts: Vec<_> = dir.components().rev().take(2).collect();
    format!(
        "{}/{}",
        parts[1].as_os_str().to_string_lossy(),
        parts[0].as_os_str().to_string_lossy()
    )
}

/// The JUnit XML report: a testsuite per file, a testcase per case and controller.
fn write_junit(
    path: &Path,
    outcomes: &[Outcome],
    skipped: &[(Case, String)],
    link: &str,
) -> Result<(), PlantError> {
    use quick_junit::{NonSuccessKind, Report, TestCase, TestCaseStatus, TestSuite};
    let mut report = Report::new("plant test");
    let mut files: Vec<&PathBuf> = outcomes
        .iter()
        .map(|o| &o.file)
        .chain(skipped.iter().map(|(c, _)| &c.file))
        .collect();
    files.sort();
    files.dedup();
    for f in files {
        let mut suite = TestSuite::new(f.display().to_string());
        for (c, why) in skipped.iter().filter(|(c, _)| &c.file == f) {
            let mut st = TestCaseStatus::skipped();
            st.set_message(why.clone());
            let mut case = TestCase::new(format!("{} {} {link}", c.scenario.name, c.controller.name()), st);
            case.set_classname(c.scenario.name.clone());
            suite.add_test_case(case);
        }
        for o in outcomes.iter().filter(|o| &o.file == f) {
            let status = if o.passed() {
                TestCaseStatus::success()
            } else {
                let mut st = TestCaseStatus::non_success(NonSuccessKind::Failure);
                let first = o.verdicts.iter().find(|v| !v.pass);
                let message = match (&o.error, first) {
                    (Some(e), _) => e.clone(),
                    (None, Some(v)) => format!(
                        "expect[{}] {}: measured {}{}",
                        v.index,
                        v.name,
                        v.measured,
                        v.tick.map_or(String::new(), |k| format!(" at tick {k}"))
                    ),
                    (None, None) => "failed".into(),
                };
                st.set_message(message);
                let mut text = String::new();
                for v in o.verdicts.iter().filter(|v| !v.pass) {
                    text += &format!(
                        "expect[{}] {}: measured {}{}{}\n",
                        v.index,
                        v.name,
                        v.measured,
                        v.tick.map_or(String::new(), |k| format!(", tick {k}")),
                        v.why.as_ref().map_or(String::new(), |w| format!(" ({w})"))
                    );
                }
                st.set_description(text);
                st
            };
            let mut case = TestCase::new(format!("{} {} {link}", o.scenario, o.controller.name()), status);
            case.set_classname(o.scenario.clone());
            case.set_time(std::time::Duration::from_secs_f64(o.seconds));
            suite.add_test_case(case);
        }
        report.add_test_suite(suite);
    }
    let xml = report
        .to_string()
        .map_err(|e| PlantError::run(format!("cannot encode the JUnit report: {e}")))?;
    std::fs::write(path, xml)
        .map_err(|e| PlantError::usage(format!("--junit: cannot write {}: {e}", path.display())))
}

/// `--bless`: each case's digest into its file's `trajectory_digest` (the first such
/// `[[expect]]`, added where the file has none), the rest of the file as it was.
fn bless(outcomes: &[Outcome]) -> Result<(), PlantError> {
    let mut files: Vec<&PathBuf> = outcomes.iter().map(|o| &o.file).collect();
    files.dedup();
    for f in files {
        let text = std::fs::read_to_string(f)
            .map_err(|e| PlantError::run(format!("--bless: cannot read {}: {e}", f.display())))?;
        let mut doc: toml_edit::DocumentMut = text
            .parse()
            .map_err(|e| PlantError::usage(format!("--bless: {}: {e}", f.display())))?;
        let expects = doc
            .entry("expect")
            .or_insert(toml_edit::Item::ArrayOfTables(toml_edit::ArrayOfTables::new()));
        let Some(list) = expects.as_array_of_tables_mut() else {
            return Err(PlantError::usage(format!(
                "--bless: {}: `expect` is not a list of [[expect]] tables",
                f.display()
            )));
        };
        let found = list.iter().position(|t| t.contains_key("trajectory_digest"));
        let at = match found {
            Some(i) => i,
            None => {
                list.push(toml_edit::Table::new());
                list.len() - 1
            }
        };
        let Some(entry) = list.get_mut(at) else { continue };
        let digests = entry
            .entry("trajectory_digest")
            .or_insert(toml_edit::value(toml_edit::InlineTable::new()));
        let Some(table) = digests.as_inline_table_mut() else {
            return Err(PlantError::usage(format!(
                "--bless: {}: `trajectory_digest` is not an inline table",
                f.display()
            )));
        };
        for o in outcomes.iter().filter(|o| &o.file == f) {
            if let Some(d) = &o.digest {
                table.insert(o.controller.name(), d.as_str().into());
            }
        }
        std::fs::write(f, doc.to_string())
            .map_err(|e| PlantError::run(format!("--bless: cannot write {}: {e}", f.display())))?;
    }
    Ok(())
}
