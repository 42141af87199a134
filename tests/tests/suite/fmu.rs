//! `plant fmu`: the vessel as an FMI 3.0 co-simulation FMU, checked by a client no one here
//! wrote: FMPy validates it and simulates it with the inputs of a recorded closed-loop run;
//! its states agree with `plant replay` of the same inputs and with the run's own plant.
//! Needs Python 3 with FMPy (`.ci/run` installs it) and builds `plant/fmu` (outside the
//! workspace) in release; elsewhere one `skipped:` line.

use std::process::Command;
use tests::hil::text;
use tests::{can_run, plant_bin, scratch};

/// FMPy's check and run, then the comparison; prints the largest differences.
const CHECK: &str = r#"
import csv, sys
import numpy as np
import fmpy
from fmpy.validation import validate_fmu

fmu, trajectory, replayed, dist_scenario, dist_trajectory = sys.argv[1:6]
problems = validate_fmu(fmu)
print("fmpy", fmpy.__version__, "validate_fmu:", problems)
assert problems == [], problems
md = fmpy.read_model_description(fmu)
assert md.fmiVersion == "3.0" and md.coSimulation is not None and md.modelExchange is None
units = {v.name: (v.declaredType.unit if v.declaredType else None) for v in md.modelVariables}
assert units["tau_x"] == "N" and units["tau_z"] == "N.m" and units["x"] == "m", units
assert units["psi"] == "rad" and units["u"] == "m/s" and units["r"] == "rad/s", units

rows = list(csv.DictReader(open(trajectory)))
t = np.array([float(r["t"]) for r in rows])
names = ["x", "y", "psi", "u", "v", "r"]
closed = np.array([[float(r[n]) for n in names] for r in rows])
ts = 0.1
# The input at each communication point (FMPy's grid is k * ts; its linear interpolation
# returns a sample exactly there), held by the FMU over the step.
signals = np.array(
    [(k * ts, float(r["tau_x"]), float(r["tau_z"])) for k, r in enumerate(rows)],
    dtype=[("time", np.double), ("tau_x", np.double), ("tau_z", np.double)],
)
x0 = dict(zip(["x0", "y0", "psi0", "u0", "v0", "r0"], closed[0]))
res = fmpy.simulate_fmu(
    fmu, fmi_type="CoSimulation", start_time=0.0, stop_time=(len(rows) - 1) * ts,
    output_interval=ts, input=signals, start_values=x0, output=names,
)
assert len(res) == len(rows), (len(res), len(rows))
fmu_states = np.array([[row[n] for n in names] for row in res])
rep = list(csv.DictReader(open(replayed)))
replay = np.array([[float(r[n]) for n in names] for r in rep[: len(rows)]])
d_replay = np.abs(fmu_states - replay).max()
scale = np.abs(replay).max()
# The closed loop steps by Ts = 0.1 exactly; FMPy's steps are (k + 1) 0.1 - k 0.1, an ulp
# off now and then (so are replay's, from the printed t), and the hull is unstable in yaw
# in open loop: an ulp grows to metres over a minute. The first 10 s show the same plant.
d_closed = np.abs(fmu_states[:101] - closed[:101]).max()
print(f"{len(rows)} steps: max |FMU - replay| = {d_replay:.3e} (states up to {scale:.1f}); first 10 s: max |FMU - closed loop| = {d_closed:.3e}")
assert d_replay <= 1e-12 * max(1.0, scale), d_replay
assert d_closed <= 1e-12, d_closed

# The seeded disturbance: the scenario's, as the FMU's parameters, against the closed loop
# of that scenario (noise drawn once a step as the plant draws it once a tick).
import tomllib
d = tomllib.load(open(dist_scenario, "rb"))["disturbance"]
rows = list(csv.DictReader(open(dist_trajectory)))[:101]
closed = np.array([[float(r[n]) for n in names] for r in rows])
signals = np.array(
    [(k * ts, float(r["tau_x"]), float(r["tau_z"])) for k, r in enumerate(rows)],
    dtype=[("time", np.double), ("tau_x", np.double), ("tau_z", np.double)],
)
params = dict(zip(["x0", "y0", "psi0", "u0", "v0", "r0"], closed[0]))
params.update(noise_power=d["noise_power"], noise_ts=ts, seed=d["seed"])
params.update(dict(zip(["noise_surge", "noise_sway", "noise_yaw"], d["noise_channels"])))
params.update(dict(zip(["force_surge", "force_sway", "force_yaw"], d["constant"])))
res = fmpy.simulate_fmu(
    fmu, fmi_type="CoSimulation", start_time=0.0, stop_time=100 * ts,
    output_interval=ts, input=signals, start_values=params, output=names,
)
d_dist = np.abs(np.array([[row[n] for n in names] for row in res]) - closed).max()
print(f"disturbed (seed {d['seed']}), first 10 s: max |FMU - closed loop| = {d_dist:.3e}")
assert d_dist <= 1e-12, d_dist

# One instance, run, reset, run again: the same rows (fmi3Reset forgets the first run).
from fmpy import extract, instantiate_fmu
unzipped = extract(fmu)
instance = instantiate_fmu(unzipped, md, fmi_type="CoSimulation")
runs = []
for _ in range(2):
    runs.append(fmpy.simulate_fmu(
        unzipped, fmi_type="CoSimulation", stop_time=5.0, output_interval=ts,
        input=signals[:51], start_values={"u0": 0.5}, output=names,
        fmu_instance=instance, model_description=md,
    ))
    instance.reset()
assert all((runs[0][n] == runs[1][n]).all() for n in names), "a reset instance ran differently"
print("reset: the second run of one instance is the first")

# Parameters that describe no plant: the FMU refuses them (an error leaving initialization).
for bad in [{"param_set": 7}, {"noise_power": -1.0}, {"noise_power": 0.01, "noise_ts": 0.0}]:
    try:
        fmpy.simulate_fmu(fmu, fmi_type="CoSimulation", stop_time=1.0, output_interval=ts, start_values=bad)
    except Exception as e:
        print("refused", bad, "-", type(e).__name__)
        continue
    raise SystemExit(f"{bad} accepted")
"#;

fn fmpy_missing() -> Option<String> {
    let ok = Command::new("python3")
        .args(["-c", "import fmpy, numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    (!ok).then(|| "python3 with fmpy not found (python3 -m pip install fmpy)".to_string())
}

/// The FMU of `plant fmu`, validated and run by FMPy on the inputs of a `paper` MBD run:
/// its states within 1e-12 of `plant replay`'s over the whole run (the same integrator,
/// the same code: 0 here) and of the closed loop's own plant over its first 10 s (beyond,
/// an ulp of step size grows in the open-loop hull); with `paper-dist1`'s disturbance as
/// its parameters, the same closed-loop states; an instance reset runs again as new;
/// parameters that describe no plant refused; a second pack is the same bytes.
#[test]
fn fmpy_validates_the_fmu_and_its_states_are_the_replays() {
    if !can_run(
        "the FMU checked by FMPy",
        fmpy_missing().or_else(tests::libclang_missing),
    ) {
        return;
    }
    let dir = scratch("fmu-fmpy");
    let run = |args: &[&str]| {
        let o = Command::new(plant_bin()).args(args).output().unwrap();
        assert!(o.status.success(), "plant {args:?}: {}", text(&o));
        o
    };
    let out = dir.join("fmu");
    run(&["fmu", "--out", out.to_str().unwrap()]);
    let fmu = out.join("CyberShip2.fmu");
    let first = std::fs::read(&fmu).unwrap();
    run(&["fmu", "--out", out.to_str().unwrap()]);
    assert!(
        std::fs::read(&fmu).unwrap() == first,
        "two packs of one build differ"
    );

    let sim = dir.join("sim");
    run(&[
        "simulate",
        "--scenario",
        "paper",
        "--controller",
        "mbd",
        "--out",
        sim.to_str().unwrap(),
    ]);
    let trajectory = sim.join("trajectory.csv");
    let mut inputs = String::from("t,tau_x,tau_z\n");
    let mut reader = csv::Reader::from_path(&trajectory).unwrap();
    let header = reader.headers().unwrap().clone();
    let col = |n: &str| header.iter().position(|h| h == n).unwrap();
    let (t, tx, tz) = (col("t"), col("tau_x"), col("tau_z"));
    let mut x0 = None;
    for r in reader.records() {
        let r = r.unwrap();
        x0.get_or_insert_with(|| (1..=6).map(|i| r[i].to_string()).collect::<Vec<_>>().join(","));
        inputs += &format!("{},{},{}\n", &r[t], &r[tx], &r[tz]);
    }
    let inputs_file = dir.join("inputs.csv");
    std::fs::write(&inputs_file, inputs).unwrap();
    let replayed = dir.join("replay.csv");
    run(&[
        "replay",
        "--inputs",
        inputs_file.to_str().unwrap(),
        "--x0",
        &x0.unwrap(),
        "--out",
        replayed.to_str().unwrap(),
    ]);
    let dist = dir.join("dist");
    let dist_toml = dir.join("paper-dist1.toml");
    let o = run(&["scenarios", "--show", "paper-dist1"]);
    std::fs::write(&dist_toml, &o.stdout).unwrap();
    run(&[
        "simulate",
        "--scenario",
        "paper-dist1",
        "--controller",
        "mbd",
        "--out",
        dist.to_str().unwrap(),
    ]);
    let o = Command::new("python3")
        .args(["-c", CHECK])
        .arg(&fmu)
        .arg(&trajectory)
        .arg(&replayed)
        .arg(&dist_toml)
        .arg(dist.join("trajectory.csv"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    eprintln!("{}", String::from_utf8_lossy(&o.stdout).trim());
}

/// `plant fmu` refuses what it cannot write: an --out that is a file.
#[test]
fn plant_fmu_into_a_file_is_exit_2() {
    let dir = scratch("fmu-bad-out");
    let file = dir.join("a-file");
    std::fs::write(&file, "x").unwrap();
    let o = Command::new(plant_bin())
        .args(["fmu", "--out"])
        .arg(&file)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("--out"), "{}", text(&o));
}
