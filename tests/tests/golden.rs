//! Trajectories pinned to the byte: every built-in scenario with every controller, in both
//! float types, writes the trajectory.csv whose 64-bit FNV-1a digest is recorded in
//! `tests/data/golden-trajectories.txt`. A change that moves any trajectory by one bit (a
//! refactor, a new option whose default must change nothing) fails here, naming the run.
//! A change that means to move them (a new reading of an equation) records them again with
//! `GOLDEN_BLESS=1 cargo test -p tests --test golden` and says why in its commit.
//!
//! The coupled MPC costs about 90 decoupled ticks a tick, so its runs are pinned over their
//! first 60 s (600 ticks, every built-in's first turn); the decoupled ones over the whole
//! 400 s.

use plant_sim::{simulate, Precision, Scenario, SimOptions};
use std::collections::BTreeMap;
use std::path::PathBuf;

const GOLDEN: &str = "data/golden-trajectories.txt";
const COUPLED_DURATION: f64 = 60.0;

fn golden_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(GOLDEN)
}

fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// The digest of trajectory.csv of one run, as `plant simulate` writes it.
fn digest(scenario: &str, method: controller::ControllerKind, precision: Precision) -> String {
    let mut sc = Scenario::builtin(scenario).unwrap();
    if method == controller::ControllerKind::Coupled {
        sc.duration = COUPLED_DURATION;
    }
    let dir = tests::scratch(&format!(
        "golden-{scenario}-{}-{}",
        method.name(),
        precision.name()
    ));
    let file = dir.join("trajectory.csv");
    let r = simulate(
        &sc,
        SimOptions {
            method,
            precision,
            trajectory: Some(&file),
            keep_rows: false,
            ..SimOptions::default()
        },
    )
    .unwrap();
    assert!(
        r.failure.is_none(),
        "{scenario} {}: {:?}",
        method.name(),
        r.failure
    );
    format!("{:016x}", fnv1a(&std::fs::read(&file).unwrap()))
}

fn recorded() -> BTreeMap<String, String> {
    let text = std::fs::read_to_string(golden_path()).unwrap_or_default();
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let (k, v) = l.rsplit_once(' ').expect("`run digest` lines");
            (k.to_string(), v.to_string())
        })
        .collect()
}

/// Checks (or with GOLDEN_BLESS=1 records) the digests of one controller's runs.
fn check(method: controller::ControllerKind) {
    let mut got = BTreeMap::new();
    for name in plant_sim::scenario::BUILTIN {
        for p in Precision::ALL {
            got.insert(
                format!("{name} {} {}", method.name(), p.name()),
                digest(name, method, p),
            );
        }
    }
    if std::env::var("GOLDEN_BLESS").is_ok_and(|v| v == "1") {
        // The three controllers' tests bless into one file: each rewrites its own lines.
        let _guard = BLESS.lock().unwrap();
        let mut all = recorded();
        all.extend(got);
        let mut text = String::from(
            "# trajectory.csv digests (FNV-1a 64) of `plant simulate`: scenario controller precision digest\n\
             # (tests/tests/golden.rs; the coupled runs over their first 60 s)\n",
        );
        for (k, v) in all {
            text += &format!("{k} {v}\n");
        }
        std::fs::write(golden_path(), text).unwrap();
        return;
    }
    let want = recorded();
    let wrong: Vec<String> = got
        .iter()
        .filter(|(k, v)| want.get(*k) != Some(v))
        .map(|(k, v)| format!("{k}: {v}, recorded {}", want.get(k).map_or("nothing", |s| s)))
        .collect();
    assert!(
        wrong.is_empty(),
        "trajectories moved (GOLDEN_BLESS=1 records them again, for a change that means it):\n{}",
        wrong.join("\n")
    );
}

static BLESS: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn every_smpc_trajectory_is_the_recorded_one_to_the_byte() {
    check(controller::ControllerKind::Smpc);
}

#[test]
fn every_mbd_trajectory_is_the_recorded_one_to_the_byte() {
    check(controller::ControllerKind::Mbd);
}

#[test]
fn every_coupled_trajectory_is_the_recorded_one_to_the_byte() {
    check(controller::ControllerKind::Coupled);
}
