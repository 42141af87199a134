//! The worst-case timing sweep: every built-in scenario with both controllers plus N
//! randomized scenarios (random way-point paths with turns up to 150 deg, random initial
//! states, speed steps and disturbance seeds), every tick timed per stage (heading MPC solve,
//! MBD predictor, surge MPC solve, whole `Controller::step`). Prints a table and, with
//! `--json FILE`, writes the report (and, beside it, the TOML of every random scenario named
//! in it, so a worst tick can be replayed: `wcet --replay FILE.toml --controller mbd --tick K`
//! or `plant simulate --scenario FILE.toml ...`).
//!
//! Wall-clock maxima on a shared VM include preemptions; so each maximum, each iteration
//! maximum, the 24 slowest ticks as measured and the 8 ticks with the most iterations (with
//! and without a re-linearization) are replayed (the run is re-simulated to that tick and the
//! tick timed on clones of the controller, `--reps` times): `replay_min_ns` and
//! `replay_median_ns` are the tick's own cost, the maximum as measured is what a loop saw.
//! The worst tick is the candidate with the largest replayed median.

use benches::closed_loop::{Run, WallClock};
use benches::random;
use benches::stats::{summary, Summary};
use clap::Parser;
use controller::{Clock, ControllerKind, QpStatus, Telemetry};
use plant_sim::scenario::BUILTIN;
use plant_sim::Scenario;
use serde_json::{json, Value};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::time::Instant;

#[derive(Parser)]
#[command(name = "wcet", about = "Worst-case timing sweep of the controller")]
struct Args {
    /// Write the report as JSON (random scenarios it names go beside it as NAME.toml).
    #[arg(long)]
    json: Option<String>,
    /// Number of randomized scenarios (each run with both controllers).
    #[arg(long, default_value_t = 200)]
    random: usize,
    /// Seed of the randomized scenarios.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Timed replays of each worst tick.
    #[arg(long, default_value_t = 31)]
    reps: usize,
    /// Replay one tick instead of sweeping: a built-in name or a scenario TOML file.
    #[arg(long)]
    replay: Option<String>,
    /// With --replay: mbd or smpc.
    #[arg(long, default_value = "mbd")]
    controller: String,
    /// With --replay: the tick.
    #[arg(long, default_value_t = 0)]
    tick: usize,
    /// The QP budget (working-set changes per solve, the scenarios' `qp_budget`, 1 to 400)
    /// of every run. Below 400 each run is also made without a budget, untimed, and the
    /// report says how often the budget exit triggered and what it did to the path.
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=400))]
    qp_budget: Option<u16>,
    /// Every run with the heading MPC's preview of the next leg (the scenarios'
    /// `guidance.preview`; not the paper's formulation, which holds the reference).
    #[arg(long)]
    heading_preview: bool,
}

/// One timed tick.
#[derive(Clone, Copy, Default)]
struct Sample {
    heading: u64,
    predictor: u64,
    surge: u64,
    tick: u64,
    h_iter: u16,
    s_iter: u16,
    reconfigured: bool,
    /// Both QPs optimal.
    optimal: bool,
    /// A QP used up its budget.
    budget_exit: bool,
    /// Cross-track error of the tick, m.
    y_e: f64,
}

struct Case {
    scenario: Scenario,
    method: ControllerKind,
    random: bool,
}

#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Stage {
    Heading,
    Predictor,
    Surge,
    Tick,
    TickSteady,
}

const STAGES: [Stage; 5] = [
    Stage::Heading,
    Stage::Predictor,
    Stage::Surge,
    Stage::Tick,
    Stage::TickSteady,
];

impl Stage {
    fn key(self) -> &'static str {
        match self {
            Stage::Heading => "heading_solve",
            Stage::Predictor => "predictor",
            Stage::Surge => "surge_solve",
            Stage::Tick => "tick",
            Stage::TickSteady => "tick_steady",
        }
    }
    fn what(self) -> &'static str {
        match self {
            Stage::Heading => "heading MPC (QP n=30)",
            Stage::Predictor => "MBD predictor",
            Stage::Surge => "surge MPC (QP n=5)",
            Stage::Tick => "whole tick",
            Stage::TickSteady => "tick, no re-linearization",
        }
    }
    /// The sample's value for this stage, if the stage applies to it.
    fn value(self, s: &Sample, method: ControllerKind) -> Option<u64> {
        match self {
            Stage::Heading => Some(s.heading),
            Stage::Predictor => (method == ControllerKind::Mbd).then_some(s.predictor),
            Stage::Surge => Some(s.surge),
            Stage::Tick => Some(s.tick),
            Stage::TickSteady => (!s.reconfigured).then_some(s.tick),
        }
    }
    fn iterations(self, s: &Sample) -> Option<u16> {
        match self {
            Stage::Heading => Some(s.h_iter),
            Stage::Predictor => None,
            Stage::Surge => Some(s.s_iter),
            Stage::Tick | Stage::TickSteady => Some(s.h_iter + s.s_iter),
        }
    }
}

impl Sample {
    /// The stage times and iterations of a tick's telemetry, with the whole step's time.
    fn of(tm: &Telemetry<f64>, tick: u64) -> Self {
        Sample {
            heading: tm.heading_solve_ns,
            predictor: tm.predictor_ns,
            surge: tm.surge_solve_ns,
            tick,
            h_iter: tm.heading_qp.iterations,
            s_iter: tm.surge_qp.iterations,
            reconfigured: tm.reconfigured,
            optimal: tm.heading_qp.status == QpStatus::Optimal && tm.surge_qp.status == QpStatus::Optimal,
            budget_exit: tm.heading_budget_exit || tm.surge_budget_exit,
            y_e: tm.guidance.y_e,
        }
    }
}

/// Times one tick: the whole step and its stages.
fn timed_step(run: &mut Run, clock: &mut WallClock) -> Sample {
    let m = run.measurement();
    let t0 = clock.now_ns();
    let out = run.ctl.step(&m, clock);
    let tick = clock.now_ns().saturating_sub(t0);
    run.advance(&out);
    Sample::of(&out.telemetry, tick)
}

/// The tick `k` of a case timed `reps` times on clones of the controller at that tick:
/// per stage, (min, median) in ns, and the sample (iterations etc.).
struct Replay {
    min: Sample,
    median: Sample,
}

fn replay(scenario: &Scenario, method: ControllerKind, k: usize, reps: usize) -> Result<Replay, String> {
    let run = Run::at(scenario, method, k)?;
    let m = run.measurement();
    let mut clock = WallClock::new();
    let mut samples = Vec::with_capacity(reps);
    for _ in 0..reps.max(1) {
        let mut ctl = run.ctl.clone();
        let t0 = clock.now_ns();
        let out = ctl.step(&m, &mut clock);
        let tick = clock.now_ns().saturating_sub(t0);
        samples.push(Sample::of(&out.telemetry, tick));
    }
    let pick = |f: fn(&Sample) -> u64| -> (u64, u64) {
        let mut v: Vec<u64> = samples.iter().map(f).collect();
        let s = summary(&mut v);
        (v[0], s.p50)
    };
    let (h0, h1) = pick(|s| s.heading);
    let (p0, p1) = pick(|s| s.predictor);
    let (s0, s1) = pick(|s| s.surge);
    let (t0, t1) = pick(|s| s.tick);
    let base = samples[0];
    Ok(Replay {
        min: Sample {
            heading: h0,
            predictor: p0,
            surge: s0,
            tick: t0,
            ..base
        },
        median: Sample {
            heading: h1,
            predictor: p1,
            surge: s1,
            tick: t1,
            ..base
        },
    })
}

fn stage_value(stage: Stage, s: &Sample) -> u64 {
    match stage {
        Stage::Heading => s.heading,
        Stage::Predictor => s.predictor,
        Stage::Surge => s.surge,
        Stage::Tick | Stage::TickSteady => s.tick,
    }
}

fn machine() -> Value {
    let cpus = std::thread::available_parallelism().map_or(0, |n| n.get());
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_default();
    json!({"cpus": cpus, "cpu_model": model})
}

fn load(name_or_file: &str) -> Result<Scenario, String> {
    Scenario::load(name_or_file).map_err(|e| e.to_string())
}

fn run_replay(args: &Args) -> Result<(), String> {
    let path = args.replay.as_deref().unwrap_or_default();
    let scenario = load(path)?;
    let method =
        ControllerKind::from_name(&args.controller).ok_or("--controller must be mbd, smpc or coupled")?;
    if args.tick >= scenario.ticks() {
        return Err(format!(
            "--tick {} is past the run's {} ticks",
            args.tick,
            scenario.ticks()
        ));
    }
    let r = replay(&scenario, method, args.tick, args.reps)?;
    println!(
        "{} {} tick {} (t = {:.1} s): heading QP {} iterations, surge QP {}, re-linearized: {}",
        scenario.name,
        method.name(),
        args.tick,
        args.tick as f64 * scenario.ts,
        r.min.h_iter,
        r.min.s_iter,
        r.min.reconfigured
    );
    println!("{:<28} {:>10} {:>10}", "stage", "min us", "median us");
    for stage in [Stage::Heading, Stage::Predictor, Stage::Surge, Stage::Tick] {
        println!(
            "{:<28} {:>10.2} {:>10.2}",
            stage.what(),
            stage_value(stage, &r.min) as f64 / 1e3,
            stage_value(stage, &r.median) as f64 / 1e3
        );
    }
    Ok(())
}

fn main() {
    let args = Args::parse();
    let result = if args.replay.is_some() {
        run_replay(&args)
    } else {
        sweep(&args)
    };
    if let Err(e) = result {
        eprintln!("wcet: {e}");
        std::process::exit(1);
    }
}

/// What a run's path looked like: cross-track RMS over t >= 10 s (as `cross_track_rmse` in
/// summary.json), the largest |y_e|, way-points reached.
#[derive(Clone, Copy, Debug, PartialEq)]
struct PathQuality {
    rms: f64,
    max: f64,
    waypoints: usize,
}

impl PathQuality {
    fn of(y_e: impl Iterator<Item = f64>, ts: f64, waypoints: usize) -> Self {
        let (mut sum, mut n, mut max) = (0.0, 0usize, 0.0f64);
        for (k, y) in y_e.enumerate() {
            max = max.max(y.abs());
            if k as f64 * ts >= 10.0 {
                sum += y * y;
                n += 1;
            }
        }
        PathQuality {
            rms: if n > 0 { (sum / n as f64).sqrt() } else { 0.0 },
            max,
            waypoints,
        }
    }
}

/// The same case without a budget (the default, 400), untimed.
fn unbudgeted(case: &Case) -> Result<PathQuality, String> {
    let mut scenario = case.scenario.clone();
    scenario.qp_budget = plant_sim::scenario::MAX_QP_BUDGET;
    let mut run = Run::new(&scenario, case.method)?;
    let mut y_e = Vec::with_capacity(run.ticks);
    while !run.done() {
        y_e.push(run.tick_with(&mut controller::NoClock).telemetry.guidance.y_e);
    }
    let wp = run.ctl.guidance().waypoints_reached();
    Ok(PathQuality::of(y_e.into_iter(), scenario.ts, wp))
}

/// How often the budget exit triggered and, for a budget below the default, what it did to
/// each run's path against the same run without one: printed, and the report's `qp_budget`.
fn budget_effect(
    cases: &[Case],
    samples: &[Vec<Sample>],
    quality: &[PathQuality],
    budget: u16,
) -> Result<Value, String> {
    let exits: Vec<usize> = samples
        .iter()
        .map(|v| v.iter().filter(|s| s.budget_exit).count())
        .collect();
    let ticks: usize = exits.iter().sum();
    let runs = exits.iter().filter(|&&n| n > 0).count();
    let most = exits.iter().copied().max().unwrap_or(0);
    println!("qp budget {budget}: budget exits on {ticks} ticks of {runs} runs (at most {most} in one run)");
    if budget >= plant_sim::scenario::MAX_QP_BUDGET {
        return Ok(json!({"budget": budget, "exit_ticks": ticks, "runs_with_exits": runs}));
    }
    // Against the same runs without a budget: the largest changes of the path metrics.
    let (mut rms_up, mut rms_up_at) = (f64::NEG_INFINITY, 0usize);
    let (mut max_up, mut max_up_at) = (f64::NEG_INFINITY, 0usize);
    let mut rms_rel_sum = 0.0;
    let mut waypoints_lost = 0usize;
    let mut changed = Vec::new();
    for (ci, case) in cases.iter().enumerate() {
        let base = unbudgeted(case)?;
        let q = quality[ci];
        if q.rms - base.rms > rms_up {
            rms_up = q.rms - base.rms;
            rms_up_at = ci;
        }
        if q.max - base.max > max_up {
            max_up = q.max - base.max;
            max_up_at = ci;
        }
        if base.rms > 0.0 {
            rms_rel_sum += q.rms / base.rms - 1.0;
        }
        if q.waypoints != base.waypoints {
            waypoints_lost += usize::from(q.waypoints < base.waypoints);
            changed.push(json!({
                "run": format!("{} {}", case.scenario.name, case.method.name()),
                "waypoints": q.waypoints,
                "waypoints_without_budget": base.waypoints,
                "budget_exits": exits[ci],
                "first_exit_tick": samples[ci].iter().position(|s| s.budget_exit),
            }));
        }
    }
    for c in &changed {
        println!("  way-points reached changed: {c}");
    }
    let name = |ci: usize| format!("{} {}", cases[ci].scenario.name, cases[ci].method.name());
    let rms_rel_mean = rms_rel_sum / cases.len().max(1) as f64;
    println!(
        "  against no budget: cross-track RMS change mean {:+.3} %, largest increase {:+.4} m ({}); largest |y_e| increase {:+.4} m ({}); runs that reached fewer way-points: {waypoints_lost}",
        100.0 * rms_rel_mean,
        rms_up,
        name(rms_up_at),
        max_up,
        name(max_up_at)
    );
    Ok(json!({
        "budget": budget,
        "exit_ticks": ticks,
        "runs_with_exits": runs,
        "exits_max_per_run": most,
        "against_no_budget": {
            "cross_track_rmse_change_mean_rel": rms_rel_mean,
            "cross_track_rmse_increase_max_m": rms_up,
            "cross_track_rmse_increase_max_at": name(rms_up_at),
            "cross_track_max_increase_max_m": max_up,
            "cross_track_max_increase_max_at": name(max_up_at),
            "runs_with_fewer_waypoints": waypoints_lost,
            "runs_with_other_waypoints": changed,
        },
    }))
}

fn sweep(args: &Args) -> Result<(), String> {
    let budget = args.qp_budget.unwrap_or(plant_sim::scenario::MAX_QP_BUDGET);
    let mut cases = Vec::new();
    for name in BUILTIN {
        let mut scenario = Scenario::builtin(name).ok_or("built-in scenario")?;
        scenario.qp_budget = budget;
        scenario.guidance.preview = args.heading_preview;
        scenario.validate()?;
        for method in [ControllerKind::Smpc, ControllerKind::Mbd] {
            cases.push(Case {
                scenario: scenario.clone(),
                method,
                random: false,
            });
        }
    }
    for i in 0..args.random {
        let mut scenario = random::scenario(args.seed, i);
        scenario.qp_budget = budget;
        scenario.guidance.preview = args.heading_preview;
        for method in [ControllerKind::Smpc, ControllerKind::Mbd] {
            cases.push(Case {
                scenario: scenario.clone(),
                method,
                random: true,
            });
        }
    }

    // The sweep: every tick of every case, timed.
    let started = Instant::now();
    let mut clock = WallClock::new();
    let mut samples: Vec<Vec<Sample>> = Vec::with_capacity(cases.len());
    let mut not_optimal = 0usize;
    let mut quality = Vec::with_capacity(cases.len());
    for (ci, case) in cases.iter().enumerate() {
        let mut run = Run::new(&case.scenario, case.method)?;
        let mut v = Vec::with_capacity(run.ticks);
        while !run.done() {
            v.push(timed_step(&mut run, &mut clock));
        }
        not_optimal += v.iter().filter(|s| !s.optimal && !s.budget_exit).count();
        let wp = run.ctl.guidance().waypoints_reached();
        quality.push(PathQuality::of(v.iter().map(|s| s.y_e), case.scenario.ts, wp));
        samples.push(v);
        if (ci + 1) % 50 == 0 || ci + 1 == cases.len() {
            eprintln!(
                "wcet: {}/{} runs, {:.1} s",
                ci + 1,
                cases.len(),
                started.elapsed().as_secs_f64()
            );
        }
    }
    let sweep_s = started.elapsed().as_secs_f64();
    let ticks: usize = samples.iter().map(|v| v.len()).sum();
    let budget_json = budget_effect(&cases, &samples, &quality, budget)?;

    // Per stage: order statistics, where the maximum and the iteration maximum are.
    struct StageReport {
        summary: Summary,
        max_at: (usize, usize),
        iter_max: Option<u16>,
        iter_max_at: (usize, usize),
    }
    let mut reports = BTreeMap::new();
    for stage in STAGES {
        let mut values = Vec::with_capacity(ticks);
        let mut max_at = (0, 0);
        let mut max = 0;
        let mut iter_max: Option<u16> = None;
        let mut iter_max_at = (0, 0);
        for (ci, v) in samples.iter().enumerate() {
            for (k, s) in v.iter().enumerate() {
                let Some(x) = stage.value(s, cases[ci].method) else {
                    continue;
                };
                values.push(x);
                if x > max {
                    max = x;
                    max_at = (ci, k);
                }
                if let Some(it) = stage.iterations(s) {
                    if iter_max.is_none_or(|m| it > m) {
                        iter_max = Some(it);
                        iter_max_at = (ci, k);
                    }
                }
            }
        }
        reports.insert(
            stage,
            StageReport {
                summary: summary(&mut values),
                max_at,
                iter_max,
                iter_max_at,
            },
        );
    }

    // Replays: each stage's maximum and iteration maximum, and the slowest ticks.
    let mut slowest: Vec<(u64, usize, usize)> = Vec::new();
    for (ci, v) in samples.iter().enumerate() {
        for (k, s) in v.iter().enumerate() {
            slowest.push((s.tick, ci, k));
        }
    }
    slowest.sort_unstable_by(|a, b| b.cmp(a));
    slowest.truncate(24);
    let mut wanted: BTreeSet<(usize, usize)> = slowest.iter().map(|s| (s.1, s.2)).collect();
    // And the ticks with the most iterations, with and without a re-linearization (a
    // deterministic choice, where the slowest-as-measured include preemptions).
    for relinearized in [false, true] {
        let mut by_iter: Vec<(u16, usize, usize)> = Vec::new();
        for (ci, v) in samples.iter().enumerate() {
            for (k, s) in v.iter().enumerate() {
                if s.reconfigured == relinearized {
                    by_iter.push((s.h_iter + s.s_iter, ci, k));
                }
            }
        }
        by_iter.sort_unstable_by(|a, b| b.cmp(a));
        wanted.extend(by_iter.iter().take(8).map(|s| (s.1, s.2)));
    }
    for r in reports.values() {
        wanted.insert(r.max_at);
        wanted.insert(r.iter_max_at);
    }
    let mut replays = BTreeMap::new();
    for &(ci, k) in &wanted {
        let c = &cases[ci];
        replays.insert((ci, k), replay(&c.scenario, c.method, k, args.reps)?);
    }
    // The worst tick: the largest replayed median among the candidates.
    let worst = *wanted
        .iter()
        .max_by_key(|key| replays[key].median.tick)
        .ok_or("no ticks")?;

    let mut named = BTreeSet::new();
    let mut place = |ci: usize, k: usize, stage: Option<Stage>| -> Value {
        let c = &cases[ci];
        let s = &samples[ci][k];
        let r = &replays[&(ci, k)];
        if c.random {
            named.insert(ci);
        }
        let (measured, rmin, rmed) = match stage {
            Some(st) => (
                stage_value(st, s),
                stage_value(st, &r.min),
                stage_value(st, &r.median),
            ),
            None => (s.tick, r.min.tick, r.median.tick),
        };
        json!({
            "scenario": c.scenario.name,
            "controller": c.method.name(),
            "tick": k,
            "t": k as f64 * c.scenario.ts,
            "measured_ns": measured,
            "replay_min_ns": rmin,
            "replay_median_ns": rmed,
            "heading_iterations": s.h_iter,
            "surge_iterations": s.s_iter,
            "reconfigured": s.reconfigured,
        })
    };

    let mut stages_json = serde_json::Map::new();
    for (stage, r) in &reports {
        let s = r.summary;
        stages_json.insert(
            stage.key().into(),
            json!({
                "what": stage.what(),
                "count": s.count,
                "p50_ns": s.p50,
                "p99_ns": s.p99,
                "p999_ns": s.p999,
                "max_ns": s.max,
                "iterations_max": r.iter_max,
                "max_at": place(r.max_at.0, r.max_at.1, Some(*stage)),
                "iterations_max_at": place(r.iter_max_at.0, r.iter_max_at.1, Some(*stage)),
            }),
        );
    }
    let worst_json = place(worst.0, worst.1, None);
    let mut slowest_json = Vec::new();
    for &(_, ci, k) in slowest.iter().take(10) {
        slowest_json.push(place(ci, k, None));
    }

    // The table.
    println!(
        "wcet: {} runs ({} built-in, {} random x 2 controllers), {} ticks, {:.1} s; {} ticks with a failed QP",
        cases.len(),
        BUILTIN.len() * 2,
        args.random,
        ticks,
        sweep_s,
        not_optimal
    );
    println!(
        "{:<26} {:>9} {:>9} {:>9} {:>9} {:>10} {:>5}  where the max is (replayed median us)",
        "stage", "p50 us", "p99 us", "p99.9 us", "max us", "max iter", ""
    );
    for (stage, r) in &reports {
        let s = r.summary;
        let (ci, k) = r.max_at;
        let c = &cases[ci];
        let rep = &replays[&(ci, k)];
        println!(
            "{:<26} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>10} {:>5}  {} {} tick {} ({:.2})",
            stage.what(),
            s.p50 as f64 / 1e3,
            s.p99 as f64 / 1e3,
            s.p999 as f64 / 1e3,
            s.max as f64 / 1e3,
            r.iter_max.map_or("-".to_string(), |m| m.to_string()),
            "",
            c.scenario.name,
            c.method.name(),
            k,
            stage_value(*stage, &rep.median) as f64 / 1e3
        );
    }
    for (stage, r) in &reports {
        if let Some(m) = r.iter_max {
            let (ci, k) = r.iter_max_at;
            let c = &cases[ci];
            println!(
                "  {} iteration max {m}: {} {} tick {} (replayed median {:.2} us)",
                stage.key(),
                c.scenario.name,
                c.method.name(),
                k,
                stage_value(*stage, &replays[&(ci, k)].median) as f64 / 1e3
            );
        }
    }
    {
        let c = &cases[worst.0];
        let r = &replays[&worst];
        println!(
            "worst tick (largest replayed median of {} candidates: the slowest, the maxima, the most iterations): {} {} tick {} (t = {:.1} s): measured {:.2} us, replayed min {:.2} / median {:.2} us, heading {} + surge {} iterations, re-linearized: {}",
            wanted.len(),
            c.scenario.name,
            c.method.name(),
            worst.1,
            worst.1 as f64 * c.scenario.ts,
            samples[worst.0][worst.1].tick as f64 / 1e3,
            r.min.tick as f64 / 1e3,
            r.median.tick as f64 / 1e3,
            r.min.h_iter,
            r.min.s_iter,
            r.min.reconfigured
        );
    }

    if let Some(path) = &args.json {
        let dir = Path::new(path).parent().filter(|p| !p.as_os_str().is_empty());
        if let Some(d) = dir {
            std::fs::create_dir_all(d).map_err(|e| format!("{}: {e}", d.display()))?;
        }
        let mut scenario_files = serde_json::Map::new();
        for &ci in &named {
            let s = &cases[ci].scenario;
            let file = dir.unwrap_or(Path::new(".")).join(format!("{}.toml", s.name));
            std::fs::write(&file, s.to_toml()).map_err(|e| format!("{}: {e}", file.display()))?;
            scenario_files.insert(
                s.name.clone(),
                json!({"file": file.display().to_string(), "toml": s.to_toml()}),
            );
        }
        let report = json!({
            "machine": machine(),
            "runs": cases.len(),
            "builtin_runs": BUILTIN.len() * 2,
            "random_scenarios": args.random,
            "random_seed": args.seed,
            "max_turn_deg": random::MAX_TURN_DEG,
            "ticks": ticks,
            "ticks_not_optimal": not_optimal,
            "qp_budget": budget_json,
            "heading_preview": args.heading_preview,
            "sweep_s": sweep_s,
            "replay_reps": args.reps,
            "stages": Value::Object(stages_json),
            "worst_tick": worst_json,
            "slowest_ticks": slowest_json,
            "scenarios": Value::Object(scenario_files),
        });
        let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
        std::fs::write(path, text + "\n").map_err(|e| format!("{path}: {e}"))?;
        eprintln!("wcet: wrote {path}");
    }
    Ok(())
}
