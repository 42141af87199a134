//! Instruction counts of single controller ticks on callgrind (valgrind), deterministic
//! where wall-clock time on a shared machine is not: a change that makes a tick slower shows
//! as a larger number. Counted, for the f64 `Controller::step` of one tick (collection on
//! for that call only, `--toggle-collect`):
//!
//! - a typical tick: `paper`, MBD, tick 1000 (t = 100 s, on a straight leg);
//! - the tick with the most heading-QP iterations over the built-in runs (both controllers);
//! - the speed step of `paper` (tick 2000), which switches both MPCs to the new operating
//!   point (the heading's factor and QP setup prepared over the ticks before);
//! - if the worst-case sweep's report exists (`WCET_JSON`, default `out/wcet/wcet.json`
//!   of `cargo run --release -p benches --bin wcet -- --json out/wcet/wcet.json`): its worst
//!   tick, its tick with the most iterations and the same without a re-linearization,
//!   replayed from the scenario TOML it wrote.
//!
//! `cargo bench -p benches --bench instructions` (needs valgrind; without it, says so and
//! exits 0). The counts are also written to `<target>/callgrind/instructions.json`.
//!
//! A regression gate: `cargo bench -p benches --bench instructions -- --check` counts the
//! gated ticks ([`GATED`]: typical, turn onset, speed step, two ticks preparing the step
//! ahead, two of the coupled MPC) and fails when one grows by
//! more than 2 % over the figure recorded in `benches/instructions.json`; `-- --record`
//! writes that file (a visible change in a commit). CI runs `--check`; with `CI=true` a
//! missing valgrind is a failure, not a skip.

use benches::closed_loop::Run;
use controller::{ControllerKind, Measurement, NoClock, PaperController, StepOutput};
use plant_sim::scenario::BUILTIN;
use plant_sim::Scenario;
use serde_json::{json, Value};
use std::path::Path;
use std::process::Command;

const CHILD_ENV: &str = "MBD_CALLGRIND_SPEC";

/// The ticks the regression gate counts: (label, scenario, controller, tick).
const GATED: [(&str, &str, ControllerKind, usize); 7] = [
    ("typical (straight leg)", "paper", ControllerKind::Mbd, 1000),
    (
        "turn onset (sharp SMPC tick 144)",
        "sharp",
        ControllerKind::Smpc,
        144,
    ),
    (
        "speed step (re-linearization)",
        "paper",
        ControllerKind::Mbd,
        2000,
    ),
    // A tick that folds a slice of rows into the next operating point's factor ahead of the
    // step, and the heaviest of the preparing ticks, the QP setup's first stage (R^-1).
    (
        "preparing ahead (paper MBD tick 1988)",
        "paper",
        ControllerKind::Mbd,
        1988,
    ),
    (
        "preparing ahead, R^-1 (paper MBD tick 1992)",
        "paper",
        ControllerKind::Mbd,
        1992,
    ),
    // The coupled MPC (docs/model.md eqs (C3)-(C10')): a tick on the straight leg (an
    // early exit of its QP) and the second turn's (14 QP changes), where its worst ticks on
    // the microcontroller are (docs/microcontroller.md).
    (
        "coupled, straight leg (paper tick 1000)",
        "paper",
        ControllerKind::Coupled,
        1000,
    ),
    (
        "coupled, second turn (paper tick 1202)",
        "paper",
        ControllerKind::Coupled,
        1202,
    ),
];

/// How much a gated count may grow over its record.
const GATE_GROWTH: f64 = 0.02;

/// The record file, relative to the workspace root.
const RECORD: &str = "benches/instructions.json";
/// The key of the record that names the compiler the counts were taken with.
const RUSTC_KEY: &str = "rustc";

/// One counted tick: the scenario (a built-in name, or a TOML file), controller, tick.
struct Case {
    label: String,
    scenario: String,
    method: ControllerKind,
    tick: usize,
}

/// The tick under callgrind's collection (`--toggle-collect=mbd_callgrind_tick`).
#[no_mangle]
#[inline(never)]
pub fn mbd_callgrind_tick(ctl: &mut PaperController<f64>, m: &Measurement<f64>) -> StepOutput<f64> {
    ctl.step(m, &mut NoClock)
}

fn child(spec: &str) {
    let v: Value = serde_json::from_str(spec).expect("spec");
    let scenario = Scenario::load(v["scenario"].as_str().expect("scenario")).expect("scenario");
    let method =
        ControllerKind::from_name(v["controller"].as_str().expect("controller")).expect("controller");
    let tick = v["tick"].as_u64().expect("tick") as usize;
    let run = Run::at(&scenario, method, tick).expect("run");
    let m = run.measurement();
    let mut ctl = run.ctl.clone();
    let out = mbd_callgrind_tick(std::hint::black_box(&mut ctl), std::hint::black_box(&m));
    println!(
        "{} {} {}",
        out.telemetry.heading_qp.iterations, out.telemetry.surge_qp.iterations, out.telemetry.reconfigured
    );
}

/// The first tick with the most heading-QP iterations over the built-in runs.
fn builtin_most_iterations() -> (String, ControllerKind, usize, u16) {
    let mut best = (String::from("paper"), ControllerKind::Mbd, 0usize, 0u16);
    for name in BUILTIN {
        let sc = Scenario::builtin(name).expect("built-in");
        for method in [ControllerKind::Smpc, ControllerKind::Mbd] {
            let mut run = Run::new(&sc, method).expect("run");
            while !run.done() {
                let k = run.tick;
                let it = run.tick_with(&mut NoClock).telemetry.heading_qp.iterations;
                if it > best.3 {
                    best = (name.to_string(), method, k, it);
                }
            }
        }
    }
    best
}

/// The worst tick and the tick with the most iterations of a wcet report.
fn sweep_cases(path: &Path, tmp: &Path) -> Vec<Case> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Vec::new();
    };
    let Ok(v) = serde_json::from_str::<Value>(&text) else {
        eprintln!("instructions: {} is not a wcet report", path.display());
        return Vec::new();
    };
    let mut cases = Vec::new();
    for (label, at) in [
        ("sweep worst tick (replayed)", &v["worst_tick"]),
        ("sweep most iterations", &v["stages"]["tick"]["iterations_max_at"]),
        (
            "sweep most iterations, steady",
            &v["stages"]["tick_steady"]["iterations_max_at"],
        ),
    ] {
        let (Some(name), Some(ctl), Some(tick)) = (
            at["scenario"].as_str(),
            at["controller"].as_str().and_then(ControllerKind::from_name),
            at["tick"].as_u64(),
        ) else {
            continue;
        };
        let scenario = if let Some(toml) = v["scenarios"][name]["toml"].as_str() {
            let file = tmp.join(format!("{name}.toml"));
            std::fs::write(&file, toml).expect("write scenario");
            file.display().to_string()
        } else {
            name.to_string()
        };
        cases.push(Case {
            label: label.into(),
            scenario,
            method: ctl,
            tick: tick as usize,
        });
    }
    cases
}

/// Counts the instructions of `case` under callgrind: (heading+surge iterations, whether it
/// re-linearized, instructions), or why it could not.
fn count(exe: &Path, file: &Path, c: &Case) -> Result<(String, bool, u64), String> {
    let spec = json!({"scenario": c.scenario, "controller": c.method.name(), "tick": c.tick});
    let out = Command::new("valgrind")
        .arg("--tool=callgrind")
        .arg(format!("--callgrind-out-file={}", file.display()))
        .arg("--collect-atstart=no")
        .arg("--toggle-collect=mbd_callgrind_tick")
        .arg(exe)
        .env(CHILD_ENV, spec.to_string())
        .output()
        .map_err(|e| format!("valgrind: {e}"))?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    let text = std::fs::read_to_string(file).unwrap_or_default();
    let total = text
        .lines()
        .find_map(|l| l.strip_prefix("totals:").or_else(|| l.strip_prefix("summary:")))
        .and_then(|s| s.trim().parse::<u64>().ok())
        .filter(|_| out.status.success())
        .ok_or_else(|| format!("callgrind failed: {}", String::from_utf8_lossy(&out.stderr)))?;
    let f: Vec<&str> = stdout.split_whitespace().collect();
    let iters = format!("{}+{}", f.first().unwrap_or(&"?"), f.get(1).unwrap_or(&"?"));
    Ok((iters, f.get(2) == Some(&"true"), total))
}

/// `--check` and `--record`: the gated ticks against (or into) the record file.
fn gate(exe: &Path, out_dir: &Path, record: bool) -> Result<(), String> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(RECORD);
    let recorded: Value = if record {
        Value::Null
    } else {
        let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?
    };
    let rustc = env!("BENCHES_RUSTC_VERSION");
    if !record {
        let was = recorded[RUSTC_KEY].as_str().unwrap_or("an unrecorded compiler");
        if was != rustc {
            // Instruction counts are a property of the binary: another compiler's code is a
            // different binary, and the 2 % gate would measure the compiler, not our change.
            let why = format!(
                "{} was recorded with {was}, this is {rustc}: the counts are not comparable (.ci/run pins the toolchain; `-- --record` records for this one)",
                path.display()
            );
            if std::env::var("CI").is_ok_and(|v| v == "true") {
                return Err(why);
            }
            println!("skipped: instruction gate: {why}");
            return Ok(());
        }
    }
    let mut counts = serde_json::Map::new();
    counts.insert(RUSTC_KEY.to_string(), json!(rustc));
    let mut grown = Vec::new();
    for (i, (label, scenario, method, tick)) in GATED.iter().enumerate() {
        let c = Case {
            label: label.to_string(),
            scenario: scenario.to_string(),
            method: *method,
            tick: *tick,
        };
        let (iters, _, n) = count(exe, &out_dir.join(format!("gate-{i}.out")), &c)?;
        counts.insert(label.to_string(), json!(n));
        if record {
            println!("{label:<36} {iters:>6} {n:>12}");
            continue;
        }
        let was = recorded[label].as_u64().ok_or_else(|| {
            format!(
                "{} has no count for `{label}` (record it: -- --record)",
                path.display()
            )
        })?;
        let change = n as f64 / was as f64 - 1.0;
        println!(
            "{label:<36} {iters:>6} {n:>12}  recorded {was:>12}  {:+.2} %",
            100.0 * change
        );
        if change > GATE_GROWTH {
            grown.push(format!("{label}: {n} against {was} ({:+.2} %)", 100.0 * change));
        }
    }
    if record {
        let text = serde_json::to_string_pretty(&Value::Object(counts)).map_err(|e| e.to_string())?;
        std::fs::write(&path, text + "\n").map_err(|e| format!("{}: {e}", path.display()))?;
        println!("instructions: recorded in {}", path.display());
        return Ok(());
    }
    if grown.is_empty() {
        println!(
            "instructions: every gated tick within {:.0} % of its record",
            100.0 * GATE_GROWTH
        );
        Ok(())
    } else {
        Err(format!(
            "more than {:.0} % over the record (if intended, `-- --record` and commit {RECORD}): {}",
            100.0 * GATE_GROWTH,
            grown.join("; ")
        ))
    }
}

fn main() {
    if let Ok(spec) = std::env::var(CHILD_ENV) {
        child(&spec);
        return;
    }
    let args: Vec<String> = std::env::args().skip(1).collect();
    let check = args.iter().any(|a| a == "--check");
    let record = args.iter().any(|a| a == "--record");
    if Command::new("valgrind").arg("--version").output().is_err() {
        println!(
            "instructions: valgrind not found; install it (apt-get install valgrind) to count instructions"
        );
        if (check || record) && std::env::var("CI").is_ok_and(|v| v == "true") {
            eprintln!("instructions: the gate cannot run under CI=true without valgrind");
            std::process::exit(1);
        }
        return;
    }
    let exe = std::env::current_exe().expect("current exe");
    // <target>/<profile>/deps/instructions-<hash> -> <target>/callgrind
    let out_dir = exe
        .parent()
        .and_then(Path::parent)
        .and_then(Path::parent)
        .map_or_else(std::env::temp_dir, Path::to_path_buf)
        .join("callgrind");
    std::fs::create_dir_all(&out_dir).expect("callgrind dir");
    if check || record {
        if let Err(e) = gate(&exe, &out_dir, record) {
            eprintln!("instructions: {e}");
            std::process::exit(1);
        }
        return;
    }

    let (name, method, tick, iters) = builtin_most_iterations();
    let mut cases = vec![
        Case {
            label: "typical (straight leg)".into(),
            scenario: "paper".into(),
            method: ControllerKind::Mbd,
            tick: 1000,
        },
        Case {
            label: format!("built-in most iterations ({iters})"),
            scenario: name,
            method,
            tick,
        },
        Case {
            label: "speed step (re-linearization)".into(),
            scenario: "paper".into(),
            method: ControllerKind::Mbd,
            tick: 2000,
        },
    ];
    // A relative WCET_JSON is taken from the workspace root (cargo runs a bench in its
    // crate's directory).
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let report = root.join(std::env::var("WCET_JSON").unwrap_or_else(|_| "out/wcet/wcet.json".into()));
    let sweep = sweep_cases(&report, &out_dir);
    if sweep.is_empty() {
        println!(
            "instructions: no wcet report at {} (run the sweep with --json there to count its worst tick too)",
            report.display()
        );
    }
    cases.extend(sweep);

    println!(
        "{:<34} {:<28} {:>6} {:>9} {:>6} {:>12}",
        "case", "scenario", "ctl", "tick", "iter", "instructions"
    );
    let mut rows = Vec::new();
    for (i, c) in cases.iter().enumerate() {
        let (iters, reconfigured, total) = match count(&exe, &out_dir.join(format!("tick-{i}.out")), c) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("instructions: {}: {e}", c.label);
                continue;
            }
        };
        let shown = Path::new(&c.scenario)
            .file_stem()
            .map_or(c.scenario.clone(), |s| s.to_string_lossy().into_owned());
        println!(
            "{:<34} {:<28} {:>6} {:>9} {:>6} {:>12}",
            c.label,
            shown,
            c.method.name(),
            c.tick,
            iters,
            total
        );
        rows.push(json!({
            "case": c.label, "scenario": shown, "controller": c.method.name(), "tick": c.tick,
            "iterations": iters, "reconfigured": reconfigured, "instructions": total,
        }));
    }
    let path = out_dir.join("instructions.json");
    let _ = std::fs::write(&path, serde_json::to_string_pretty(&rows).unwrap_or_default());
    println!("instructions: wrote {}", path.display());
}
