//! Every built-in scenario run once per test process, with every controller in both float
//! types (48 runs, on the cores side by side), so that the tests over them (golden
//! trajectories, the results tables, f32 against f64, every path followed) share one set of
//! runs instead of each running its own.

use controller::ControllerKind;
use plant_sim::metrics::{summarize, Summary};
use plant_sim::scenario::BUILTIN;
use plant_sim::{simulate, Precision, Scenario, SimOptions};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::OnceLock;

/// One run of a built-in scenario.
pub struct BuiltinRun {
    pub scenario: &'static str,
    pub method: ControllerKind,
    pub precision: Precision,
    pub summary: Summary,
    /// 64-bit FNV-1a of its trajectory.csv, as `plant simulate` writes it (hex).
    pub digest: String,
}

/// 64-bit FNV-1a.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

fn run(scenario: &'static str, method: ControllerKind, precision: Precision) -> BuiltinRun {
    let sc = Scenario::builtin(scenario).expect("a built-in");
    let dir = crate::scratch(&format!(
        "builtin-{scenario}-{}-{}",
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
            ..SimOptions::default()
        },
    )
    .unwrap_or_else(|e| panic!("{scenario} {}: {e}", method.name()));
    let digest = format!("{:016x}", fnv1a(&std::fs::read(&file).unwrap()));
    BuiltinRun {
        scenario,
        method,
        precision,
        summary: summarize(&sc, method.name(), precision.name(), &r, false),
        digest,
    }
}

/// Every run, in the order of [`BUILTIN`], then [`ControllerKind::ALL`], then
/// [`Precision::ALL`]; computed on the first call.
pub fn builtin_runs() -> &'static [BuiltinRun] {
    static RUNS: OnceLock<Vec<BuiltinRun>> = OnceLock::new();
    RUNS.get_or_init(|| {
        let cases: Vec<_> = BUILTIN
            .iter()
            .flat_map(|s| {
                ControllerKind::ALL
                    .iter()
                    .flat_map(move |m| Precision::ALL.iter().map(move |p| (*s, *m, *p)))
            })
            .collect();
        // The coupled runs cost most: first, so that no core waits for one at the end.
        let mut order: Vec<usize> = (0..cases.len()).collect();
        order.sort_by_key(|&i| cases[i].1 != ControllerKind::Coupled);
        let next = AtomicUsize::new(0);
        let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
        let mut done: Vec<(usize, BuiltinRun)> = std::thread::scope(|s| {
            let workers: Vec<_> = (0..threads)
                .map(|_| {
                    s.spawn(|| {
                        let mut mine = Vec::new();
                        loop {
                            let k = next.fetch_add(1, Ordering::Relaxed);
                            let Some(&i) = order.get(k) else { break };
                            let (sc, m, p) = cases[i];
                            mine.push((i, run(sc, m, p)));
                        }
                        mine
                    })
                })
                .collect();
            workers
                .into_iter()
                .flat_map(|w| w.join().expect("a run panicked"))
                .collect()
        });
        done.sort_by_key(|(i, _)| *i);
        done.into_iter().map(|(_, r)| r).collect()
    })
}

/// The run of `scenario` with `method` in `precision`.
pub fn builtin_run(scenario: &str, method: ControllerKind, precision: Precision) -> &'static BuiltinRun {
    builtin_runs()
        .iter()
        .find(|r| r.scenario == scenario && r.method == method && r.precision == precision)
        .unwrap_or_else(|| panic!("no built-in run {scenario} {}", method.name()))
}
