//! A paused paced plant counts its pause as deadline misses. Its own test binary: the count
//! is a wall-clock figure, and cargo runs test binaries one after another, so no sibling test
//! loads the machine's cores while it runs (in hard_loop.rs, beside 16 tests with their own
//! processes on a 2-core machine, it counted 375 misses for a 100-tick pause once).

use std::time::Duration;
use tests::hil::{hil, short_scenario, signal, summary, text};
use tests::scratch;

/// A paused plant (SIGSTOP for 1 s of a paced 100 Hz run) misses the ticks of its pause: the
/// deadlines passed while it was stopped.
#[test]
fn a_paused_paced_plant_counts_its_pause_as_deadline_misses() {
    let dir = scratch("hard-paced-pause");
    let out = dir.join("run");
    // 40 s of the paper scenario at 10x: 4 s of wall time around the 1 s pause.
    let sc = short_scenario(&dir, 40.0);
    let plant = hil(&[
        "--scenario",
        sc.to_str().unwrap(),
        "--controller",
        "mbd",
        "--mode",
        "paced",
    ])
    .args(["--rate-scale", "10", "--spawn-controller", "--out"])
    .arg(&out)
    .spawn()
    .unwrap();
    // The pause lands in the run, not in the node's start: once the first rows are on disk
    // (the writer's first 8 KiB, about 0.8 s of the 4 s), however long the start took.
    let waited = std::time::Instant::now();
    while std::fs::read_to_string(out.join("trajectory.csv")).map_or(0, |t| t.lines().count()) < 2 {
        assert!(
            waited.elapsed() < Duration::from_secs(60),
            "no row on disk within 60 s"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    signal(&plant, "STOP");
    std::thread::sleep(Duration::from_secs(1));
    signal(&plant, "CONT");
    let o = plant.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let ipc = &summary(&out)["ipc"];
    let misses = ipc["deadline_misses"].as_u64().unwrap();
    assert!((95..=200).contains(&misses), "a 1 s pause at 100 Hz: {ipc}");
    assert!(ipc["plant_overruns"].as_u64().unwrap() >= 95, "{ipc}");
    assert_eq!(
        ipc["faults"].as_array().unwrap().len(),
        0,
        "a paused plant is not a faulty node"
    );
}
