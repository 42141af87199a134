//! An adversarial search for the worst tick (`benches::search`): seeded random restarts with
//! local moves over turn angles, leg lengths, speed schedules, initial states, disturbances
//! and their seeds, per controller, maximizing the instructions of the scenario's worst tick
//! as callgrind counts them (`Controller::step` on this host, in f32 as on the Cortex-M4F
//! or in f64, `--precision`; collection on for that call only: the same number every run). A scenario's candidate ticks (the `--candidates` with
//! the most QP changes, re-linearizations and preparing ticks of a native run) are counted
//! in one valgrind run. It stops after `--evaluations` (or `--seconds`, which makes the
//! search depend on the machine's speed), and writes, per controller, the worst case as a
//! scenario TOML that reproduces it (`plant simulate --scenario FILE`, or `plant hil --link
//! qemu --scenario FILE` for the Cortex-M4F's count) and a report against the built-ins'
//! worst, counted the same way, with the bound under `qp_budget` stated from the counts:
//!
//! ```text
//! cargo run --release -p benches --bin wcet-search -- --evaluations 40 --out out/wcet-search
//! ```

use benches::closed_loop::Run;
use benches::search::{candidates, profile, search, Settings, TickCost};
use clap::Parser;
use controller::real::Real;
use controller::{ControllerKind, Measurement, NoClock, PaperController, StepOutput};
use plant_sim::scenario::BUILTIN;
use plant_sim::Scenario;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use std::time::Instant;

const CHILD_ENV: &str = "WCET_SEARCH_CHILD";

#[derive(Parser)]
#[command(
    name = "wcet-search",
    about = "Adversarial search for the controller's worst tick"
)]
struct Args {
    /// Controllers to search (smpc, mbd, coupled; repeatable).
    #[arg(long = "controller", default_values_t = [String::from("smpc"), String::from("mbd")])]
    controllers: Vec<String>,
    /// Evaluations (scenarios run and counted) per controller.
    #[arg(long, default_value_t = 40)]
    evaluations: usize,
    /// Also stop a controller's search after this many seconds.
    #[arg(long)]
    seconds: Option<f64>,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Local moves from a start before a random restart.
    #[arg(long, default_value_t = 7)]
    moves: usize,
    /// Ticks of each scenario counted under callgrind.
    #[arg(long, default_value_t = 3)]
    candidates: usize,
    /// The scenarios' qp_budget (1 to 400).
    #[arg(long, default_value_t = 400, value_parser = clap::value_parser!(u16).range(1..=400))]
    qp_budget: u16,
    /// The controller's float type: f32 (the Cortex-M4F's) or f64.
    #[arg(long, default_value = "f32", value_parser = ["f32", "f64"])]
    precision: String,
    /// Directory for `worst-<controller>.toml` and report.json.
    #[arg(long, default_value = "out/wcet-search")]
    out: PathBuf,
}

/// The f64 tick under callgrind's collection, one dump after each call.
#[no_mangle]
#[inline(never)]
pub fn wcet_search_tick_f64(ctl: &mut PaperController<f64>, m: &Measurement<f64>) -> StepOutput<f64> {
    ctl.step(m, &mut NoClock)
}

/// The f32 tick under callgrind's collection.
#[no_mangle]
#[inline(never)]
pub fn wcet_search_tick_f32(ctl: &mut PaperController<f32>, m: &Measurement<f32>) -> StepOutput<f32> {
    ctl.step(m, &mut NoClock)
}

/// A float type the search runs the controller in.
trait Precision: Real {
    const NAME: &'static str;
    fn counted(ctl: &mut PaperController<Self>, m: &Measurement<Self>) -> StepOutput<Self>;
}

impl Precision for f64 {
    const NAME: &'static str = "f64";
    fn counted(ctl: &mut PaperController<f64>, m: &Measurement<f64>) -> StepOutput<f64> {
        wcet_search_tick_f64(ctl, m)
    }
}

impl Precision for f32 {
    const NAME: &'static str = "f32";
    fn counted(ctl: &mut PaperController<f32>, m: &Measurement<f32>) -> StepOutput<f32> {
        wcet_search_tick_f32(ctl, m)
    }
}

/// Under valgrind: run the scenario, the given ticks through the counted function.
fn child<T: Precision>(spec: &str) {
    let v: Value = serde_json::from_str(spec).expect("spec");
    let sc = Scenario::load(v["scenario"].as_str().expect("scenario")).expect("scenario");
    let method =
        ControllerKind::from_name(v["controller"].as_str().expect("controller")).expect("controller");
    let ticks: Vec<usize> = v["ticks"]
        .as_array()
        .expect("ticks")
        .iter()
        .map(|t| t.as_u64().unwrap() as usize)
        .collect();
    let last = *ticks.iter().max().expect("a tick");
    let mut run = Run::<T>::new_in(&sc, method).expect("run");
    while run.tick <= last && !run.done() {
        let m = run.measurement();
        let out = if ticks.contains(&run.tick) {
            T::counted(std::hint::black_box(&mut run.ctl), std::hint::black_box(&m))
        } else {
            run.ctl.step(&m, &mut NoClock)
        };
        run.advance(&out);
    }
}

/// Counts the instructions of `ticks` (ascending) of a scenario in one callgrind run.
fn count<T: Precision>(
    exe: &Path,
    dir: &Path,
    sc: &Scenario,
    method: ControllerKind,
    ticks: &[usize],
) -> Result<Vec<u64>, String> {
    let file = dir.join("scenario.toml");
    std::fs::write(&file, sc.to_toml()).map_err(|e| e.to_string())?;
    for e in std::fs::read_dir(dir).map_err(|e| e.to_string())? {
        let p = e.map_err(|e| e.to_string())?.path();
        if p.file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with("cg.out"))
        {
            let _ = std::fs::remove_file(p);
        }
    }
    let spec = json!({"scenario": file.display().to_string(), "controller": method.name(),
                      "ticks": ticks, "precision": T::NAME});
    let f = format!("wcet_search_tick_{}", T::NAME);
    let out = Command::new("valgrind")
        .arg("--tool=callgrind")
        .arg(format!("--callgrind-out-file={}", dir.join("cg.out").display()))
        .arg("--collect-atstart=no")
        .arg(format!("--toggle-collect={f}"))
        .arg(format!("--dump-after={f}"))
        .arg(exe)
        .env(CHILD_ENV, spec.to_string())
        .output()
        .map_err(|e| format!("valgrind: {e}"))?;
    if !out.status.success() {
        return Err(format!("valgrind: {}", String::from_utf8_lossy(&out.stderr)));
    }
    // One dump per call, cg.out.1, cg.out.2, ... in call order (the last, cg.out, at exit).
    (1..=ticks.len())
        .map(|i| {
            let text = std::fs::read_to_string(dir.join(format!("cg.out.{i}")))
                .map_err(|e| format!("dump {i}: {e}"))?;
            text.lines()
                .find_map(|l| l.strip_prefix("totals:").or_else(|| l.strip_prefix("summary:")))
                .and_then(|s| s.trim().parse::<u64>().ok())
                .ok_or_else(|| format!("dump {i}: no totals"))
        })
        .collect()
}

/// The worst counted tick of a scenario, and every counted tick.
fn worst<T: Precision>(
    exe: &Path,
    dir: &Path,
    sc: &Scenario,
    method: ControllerKind,
    k: usize,
    all: &mut Vec<TickCost>,
) -> Option<TickCost> {
    let p = profile::<T>(sc, method).ok()?;
    let mut c = candidates(&p, k);
    let ticks: Vec<usize> = c.iter().map(|t| t.tick).collect();
    match count::<T>(exe, dir, sc, method, &ticks) {
        Ok(n) => {
            for (t, n) in c.iter_mut().zip(n) {
                t.cost = n;
            }
        }
        Err(e) => {
            eprintln!("wcet-search: {}: {e}", sc.name);
            return None;
        }
    }
    all.extend(c.iter().copied());
    c.into_iter()
        .max_by(|a, b| a.cost.cmp(&b.cost).then(b.tick.cmp(&a.tick)))
}

fn tick_json(t: &TickCost) -> Value {
    json!({"tick": t.tick, "instructions": t.cost, "changes": t.changes, "reconfigured": t.reconfigured, "prepared_ahead": t.prepared_ahead})
}

fn main() -> ExitCode {
    if let Ok(spec) = std::env::var(CHILD_ENV) {
        if spec.contains("\"precision\":\"f32\"") {
            child::<f32>(&spec);
        } else {
            child::<f64>(&spec);
        }
        return ExitCode::SUCCESS;
    }
    let args = Args::parse();
    if args.precision == "f32" {
        run::<f32>(&args)
    } else {
        run::<f64>(&args)
    }
}

fn run<T: Precision>(args: &Args) -> ExitCode {
    if Command::new("valgrind").arg("--version").output().is_err() {
        eprintln!("wcet-search: needs valgrind (apt-get install valgrind)");
        return ExitCode::from(2);
    }
    let exe = std::env::current_exe().expect("own executable");
    let dir = args.out.join("work");
    std::fs::create_dir_all(&dir).expect("output directory");
    let mut report = serde_json::Map::new();
    for name in &args.controllers {
        let Some(method) = ControllerKind::from_name(name) else {
            eprintln!("wcet-search: unknown controller {name}");
            return ExitCode::from(2);
        };
        // The built-ins, counted the same way: the worst of each, and the counts that state
        // the bound (the most a tick without a change costs, the most a change adds).
        let mut counted = Vec::new();
        let mut builtin = Vec::new();
        for b in BUILTIN {
            let mut sc = Scenario::builtin(b).expect("built-in");
            sc.qp_budget = args.qp_budget;
            if let Some(w) = worst::<T>(&exe, &dir, &sc, method, args.candidates, &mut counted) {
                eprintln!(
                    "{name} {b}: tick {} {} instructions ({} changes)",
                    w.tick, w.cost, w.changes
                );
                builtin.push((b.to_string(), w));
            }
        }
        let (bw_name, bw) = builtin
            .iter()
            .max_by_key(|(_, w)| w.cost)
            .cloned()
            .expect("a built-in counted");
        // The bound: base + per_change * changes over every counted built-in tick.
        let base_typ = counted
            .iter()
            .filter(|t| t.changes == 0)
            .map(|t| t.cost)
            .min()
            .unwrap_or(0);
        let per_change = counted
            .iter()
            .filter(|t| t.changes > 0 && !t.reconfigured && !t.prepared_ahead)
            .map(|t| t.cost.saturating_sub(base_typ).div_ceil(t.changes as u64))
            .max()
            .unwrap_or(0);
        let base = counted
            .iter()
            .map(|t| t.cost.saturating_sub(per_change * t.changes as u64))
            .max()
            .unwrap_or(0);
        // Each of the tick's QPs stops after qp_budget changes (the coupled MPC has one).
        let qps = if method == ControllerKind::Coupled { 1 } else { 2 };
        let bound = base + per_change * qps * args.qp_budget as u64;

        let t0 = Instant::now();
        let settings = Settings {
            seed: args.seed,
            evaluations: args.evaluations,
            moves_per_restart: args.moves,
            qp_budget: args.qp_budget,
        };
        let mut searched = Vec::new();
        let found = search(
            &format!("wcet-search-{name}"),
            settings,
            |sc| {
                let w = worst::<T>(&exe, &dir, sc, method, args.candidates, &mut searched);
                if let Some(w) = w {
                    eprintln!(
                        "{name} search: tick {} {} instructions ({} changes)",
                        w.tick, w.cost, w.changes
                    );
                }
                w
            },
            || args.seconds.is_some_and(|s| t0.elapsed().as_secs_f64() > s),
        );
        let Some(found) = found else {
            eprintln!("wcet-search: {name}: nothing counted");
            return ExitCode::from(1);
        };
        let toml = args.out.join(format!("worst-{name}.toml"));
        std::fs::write(&toml, found.scenario.to_toml()).expect("write the worst scenario");
        let exceeded: Vec<&TickCost> = searched.iter().filter(|t| t.cost > bound).collect();
        println!(
            "{name}: search worst {} instructions (tick {}, {} changes{}) in {} evaluations, {:.0} s -> {}",
            found.worst.cost,
            found.worst.tick,
            found.worst.changes,
            if found.worst.reconfigured {
                ", re-linearization"
            } else {
                ""
            },
            found.evaluations,
            t0.elapsed().as_secs_f64(),
            toml.display()
        );
        println!(
            "{name}: built-ins' worst {} ({bw_name} tick {}, {} changes): search / built-ins {:.2}x",
            bw.cost,
            bw.tick,
            bw.changes,
            found.worst.cost as f64 / bw.cost as f64
        );
        println!(
            "{name}: bound at qp_budget {}: {base} + {per_change} x {qps} x {} = {bound}; {} of {} counted search ticks above it",
            args.qp_budget,
            args.qp_budget,
            exceeded.len(),
            searched.len()
        );
        report.insert(
            name.clone(),
            json!({
                "search": {"worst": tick_json(&found.worst), "scenario": toml.display().to_string(),
                           "evaluations": found.evaluations, "trace": found.trace,
                           "ticks_counted": searched.len(), "ticks_above_bound": exceeded.len()},
                "builtins": builtin.iter().map(|(n, w)| json!({"scenario": n, "worst": tick_json(w)})).collect::<Vec<_>>(),
                "builtins_worst": {"scenario": bw_name, "worst": tick_json(&bw)},
                "bound": {"qp_budget": args.qp_budget, "base": base, "per_change": per_change, "qps": qps, "instructions": bound},
            }),
        );
    }
    let report = json!({
        "unit": format!("instructions (callgrind, x86_64, {} Controller::step)", T::NAME),
        "precision": T::NAME,
        "seed": args.seed, "evaluations": args.evaluations, "candidates": args.candidates,
        "qp_budget": args.qp_budget, "controllers": report,
    });
    let path = args.out.join("report.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report).unwrap()).expect("write the report");
    println!("report: {}", path.display());
    ExitCode::SUCCESS
}
