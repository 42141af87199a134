//! A plant of the user's: `--plant FILE.fmu` and a scenario's `[plant]` section, in `plant
//! simulate` and `plant hil`. With the FMU of `plant fmu` as the plant, every run is the
//! built-in plant's to the bit (in process and over iceoryx2), and an FMI 2.0 FMU (a C
//! fixture) steps as its model says; what cannot be a plant (not an FMU, FMI 1.0, model
//! exchange only, no binary for this machine, a variable missing, of the
//! wrong causality, type or shape, a disturbance or hull fault the FMU cannot take) is exit 2
//! naming it, before anything in --out is touched; an FMU that fails mid-run ends the run with
//! its rows kept (exit 1). The hand-made FMUs need no build; the round trips build `plant fmu`
//! (libclang), else one `skipped:` line.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tests::hil::text;
use tests::{cybership2_fmu, plant_bin, scratch};

/// A modelDescription.xml of a co-simulation FMU with the default names, plus an Int32
/// input `mode` and an array output `arr`; `interfaces` replaces the <CoSimulation> line.
fn description(fmi_version: &str, interfaces: &str) -> String {
    let mut vars = String::new();
    let mut vr = 1;
    for n in ["tau_x", "tau_z"] {
        vars += &format!(
            "<Float64 name=\"{n}\" valueReference=\"{vr}\" causality=\"input\" start=\"0\" unit=\"N\"/>\n"
        );
        vr += 1;
    }
    for n in ["x", "y", "psi", "u", "v", "r"] {
        vars += &format!("<Float64 name=\"{n}\" valueReference=\"{vr}\" causality=\"output\"/>\n");
        vr += 1;
    }
    vars += "<Int32 name=\"mode\" valueReference=\"20\" causality=\"input\" start=\"0\"/>\n";
    vars += "<Float64 name=\"arr\" valueReference=\"21\" causality=\"output\"><Dimension start=\"3\"/></Float64>\n";
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="{fmi_version}" modelName="handmade" instantiationToken="{{0}}" guid="{{0}}">
{interfaces}
<ModelVariables>
<Float64 name="time" valueReference="0" causality="independent"/>
{vars}</ModelVariables>
</fmiModelDescription>"#
    )
}

const CS: &str = r#"<CoSimulation modelIdentifier="handmade"/>"#;

/// A zip of `entries` (name, bytes) at `path`.
fn archive(path: &Path, entries: &[(&str, &[u8])]) -> PathBuf {
    let mut z = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
    let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for (name, bytes) in entries {
        z.start_file(*name, opts).unwrap();
        z.write_all(bytes).unwrap();
    }
    z.finish().unwrap();
    path.to_path_buf()
}

/// This machine's binary entry of the hand-made FMU.
fn binary_entry() -> String {
    let (platform, ext) = fmu_host::platform().expect("a platform FMI names");
    format!("binaries/{platform}/handmade.{ext}")
}

fn simulate(scenario: &str, out: &Path, extra: &[&str]) -> Output {
    Command::new(plant_bin())
        .args(["simulate", "--scenario", scenario, "--controller", "mbd", "--out"])
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

/// Every FMU that cannot be the plant, and every scenario it cannot run, is exit 2 with a
/// message that names what is wrong, and an earlier run's files in --out stay.
#[test]
fn an_fmu_that_cannot_be_the_plant_is_exit_2_naming_why_and_touches_nothing() {
    let dir = scratch("fmu-plant-refused");
    let md = description("3.0", CS);
    let good_xml = archive(
        &dir.join("no-binary.fmu"),
        &[("modelDescription.xml", md.as_bytes())],
    );
    let entry = binary_entry();
    let cases: Vec<(String, PathBuf, Vec<String>, &str)> = {
        let f = |name: &str, entries: &[(&str, &[u8])]| archive(&dir.join(name), entries);
        let not_zip = dir.join("not-a-zip.fmu");
        std::fs::write(&not_zip, "hello").unwrap();
        let empty = dir.join("empty.fmu");
        std::fs::write(&empty, "").unwrap();
        let fmi1 = f(
            "fmi1.fmu",
            &[("modelDescription.xml", description("1.0", CS).as_bytes())],
        );
        // FMI 2.0's header with FMI 3.0's variables: read as FMI 2.0, refused naming why.
        let mixed = f(
            "mixed.fmu",
            &[("modelDescription.xml", description("2.0", CS).as_bytes())],
        );
        let me = f(
            "me.fmu",
            &[(
                "modelDescription.xml",
                description("3.0", r#"<ModelExchange modelIdentifier="handmade"/>"#).as_bytes(),
            )],
        );
        let none = f(
            "none.fmu",
            &[("modelDescription.xml", description("3.0", "").as_bytes())],
        );
        let no_md = f("no-md.fmu", &[("readme.txt", b"x")]);
        let windows = f(
            "windows.fmu",
            &[
                ("modelDescription.xml", md.as_bytes()),
                ("binaries/x86_64-windows/handmade.dll", b"MZ"),
            ],
        );
        let garbage = f(
            "garbage.fmu",
            &[
                ("modelDescription.xml", md.as_bytes()),
                (&entry, b"not a shared library"),
            ],
        );
        let slip = f(
            "slip.fmu",
            &[
                ("modelDescription.xml", md.as_bytes()),
                (&entry, b"x"),
                ("resources/../../../escaped.txt", b"x"),
            ],
        );
        let p = |p: &Path| p.display().to_string();
        let args = |fmu: &Path, more: &[&str]| {
            let mut v = vec!["--plant".to_string(), p(fmu)];
            v.extend(more.iter().map(|s| s.to_string()));
            v
        };
        vec![
            (
                "not a zip".into(),
                not_zip.clone(),
                args(&not_zip, &[]),
                "not an FMU",
            ),
            ("empty".into(), empty.clone(), args(&empty, &[]), "not an FMU"),
            ("a directory".into(), dir.clone(), args(&dir, &[]), "a directory"),
            (
                "missing".into(),
                dir.join("nope.fmu"),
                args(&dir.join("nope.fmu"), &[]),
                "cannot open",
            ),
            (
                "FMI 1.0".into(),
                fmi1.clone(),
                args(&fmi1, &[]),
                "an FMI 1.0 FMU: FMI 2.0 and 3.0",
            ),
            (
                "FMI 2.0 with FMI 3.0's variables".into(),
                mixed.clone(),
                args(&mixed, &[]),
                "variable \"time\" has no type element",
            ),
            (
                "model exchange only".into(),
                me.clone(),
                args(&me, &[]),
                "a model exchange FMU without co-simulation",
            ),
            (
                "no interface".into(),
                none.clone(),
                args(&none, &[]),
                "offers no interface",
            ),
            (
                "no description".into(),
                no_md.clone(),
                args(&no_md, &[]),
                "no modelDescription.xml",
            ),
            (
                "another platform's binary".into(),
                windows.clone(),
                args(&windows, &[]),
                "no binary for this platform",
            ),
            (
                "a binary that is not one".into(),
                garbage.clone(),
                args(&garbage, &[]),
                "cannot load the FMU's binary",
            ),
            (
                "an entry outside the archive".into(),
                slip.clone(),
                args(&slip, &[]),
                "points outside the archive",
            ),
            (
                "--plant-param without an FMU".into(),
                PathBuf::new(),
                vec!["--plant-param".into(), "seed=1".into()],
                "--plant-param sets a parameter of an FMU plant",
            ),
            (
                "--plant-param without =".into(),
                good_xml.clone(),
                args(&good_xml, &["--plant-param", "seed"]),
                "needs NAME=VALUE",
            ),
            (
                "--plant-param of a string".into(),
                good_xml.clone(),
                args(&good_xml, &["--plant-param", "seed=abc"]),
                "VALUE must be a number",
            ),
        ]
    };
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("summary.json"), "an earlier run's").unwrap();
    let check = |what: &str, o: &Output, says: &str| {
        assert_eq!(o.status.code(), Some(2), "{what}: {}", text(o));
        assert!(text(o).contains(says), "{what}: wanted {says:?} in {}", text(o));
        assert_eq!(
            std::fs::read_to_string(out.join("summary.json")).unwrap(),
            "an earlier run's",
            "{what}: --out was touched"
        );
        assert!(
            !out.join("trajectory.csv").exists(),
            "{what}: a trajectory was written"
        );
    };
    for (what, _, extra, says) in &cases {
        let extra: Vec<&str> = extra.iter().map(String::as_str).collect();
        check(what, &simulate("paper", &out, &extra), says);
    }
    assert!(!dir.parent().unwrap().join("escaped.txt").exists());

    // The mapping, checked against the description before any binary is looked for.
    let scenario = |name: &str, plant: &str, more: &str| {
        let base = Command::new(plant_bin())
            .args(["scenarios", "--show", "paper"])
            .output()
            .unwrap();
        let text = format!(
            "{}\n{more}\n[plant]\nfmu = \"no-binary.fmu\"\n{plant}\n",
            String::from_utf8_lossy(&base.stdout)
        );
        let p = dir.join(format!("{name}.toml"));
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    for (what, plant, more, says) in [
        ("a missing output", "outputs = { psi = \"heading\" }", "", "outputs.psi: the FMU has no variable \"heading\" (its output: x, y, psi, u, v, r, arr)"),
        ("an output as an input", "inputs = { tau_x = \"x\" }", "", "inputs.tau_x: \"x\" is a variable of causality output, not input"),
        ("an Int32 input", "inputs = { tau_z = \"mode\" }", "", "inputs.tau_z: \"mode\" is of type Int32, not Float64"),
        ("an array output", "outputs = { r = \"arr\" }", "", "outputs.r: \"arr\" is an array"),
        ("a missing parameter", "parameters = { gain = 2.0 }", "", "parameters.gain: the FMU has no variable \"gain\""),
        ("an unknown field", "colour = 1", "", "colour"),
        ("an unknown input", "inputs = { tau_y = \"tau_x\" }", "", "tau_y"),
        (
            "a disturbance",
            "",
            "[disturbance]\nnoise_power = 0.01\nseed = 1\nnoise_channels = [1.0, 1.0, 1.0]\nconstant = [0.0, 0.0, 0.0]",
            "the scenario has a [disturbance]",
        ),
        (
            "a current",
            "",
            "[[fault]]\nkind = \"current\"\ntarget = \"environment\"\nfrom = 10.0\nspeed = 0.1\ndirection = 0.0",
            "a `current` fault acts inside the built-in hull",
        ),
        ("no binary (the mapping good)", "", "", "no binary for this platform"),
    ] {
        let file = scenario(&what.replace(' ', "-"), plant, more);
        check(what, &simulate(&file, &out, &[]), says);
    }
    // And hil: refused before any node is started.
    let o = Command::new(plant_bin())
        .args([
            "hil",
            "--scenario",
            "paper",
            "--controller",
            "mbd",
            "--mode",
            "lockstep",
            "--spawn-controller",
            "--out",
        ])
        .arg(&out)
        .arg("--plant")
        .arg(dir.join("fmi1.fmu"))
        .output()
        .unwrap();
    check("hil with an FMI 1.0 FMU", &o, "FMI 2.0 and 3.0");
}

/// A run killed with SIGKILL leaves its unpacked FMU behind; the next run that unpacks one
/// removes the directories of processes that are gone (and its own when it ends), and none
/// of a process that runs.
#[test]
fn the_unpacked_fmus_of_dead_processes_are_removed_by_the_next_run() {
    let dir = scratch("fmu-plant-stale");
    let tmp = dir.join("tmp");
    std::fs::create_dir_all(&tmp).unwrap();
    let mut gone = Command::new("true").spawn().unwrap();
    let dead = gone.id();
    gone.wait().unwrap();
    let stale = tmp.join(format!("fmu-host-{dead}-0"));
    std::fs::create_dir_all(stale.join("binaries")).unwrap();
    let alive = tmp.join(format!("fmu-host-{}-0", std::process::id()));
    std::fs::create_dir_all(&alive).unwrap();
    let md = description("3.0", CS);
    let fmu = archive(
        &dir.join("garbage.fmu"),
        &[
            ("modelDescription.xml", md.as_bytes()),
            (&binary_entry(), b"junk"),
        ],
    );
    let o = Command::new(plant_bin())
        .env("TMPDIR", &tmp)
        .args(["simulate", "--scenario", "paper", "--controller", "mbd", "--out"])
        .arg(dir.join("out"))
        .arg("--plant")
        .arg(&fmu)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(!stale.exists(), "the dead process's directory stayed");
    assert!(alive.exists(), "a running process's directory was removed");
    let left: Vec<_> = std::fs::read_dir(&tmp)
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .collect();
    assert_eq!(
        left,
        vec![alive.file_name().unwrap().to_owned()],
        "the run left its own directory"
    );
}

/// The FMU of `plant fmu` as the plant: every non-disturbed built-in, MBD and SMPC, gives
/// the built-in plant's trajectory.csv byte for byte (the same RK4 in the same code; the
/// parameter set and the initial state reach the FMU through its parameters); summary.json
/// names the FMU; two runs at once on one FMU are each the same.
#[test]
fn plant_fmus_fmu_as_the_plant_is_the_built_in_plant_to_the_bit() {
    let Some(fmu) = cybership2_fmu("the FMU of plant fmu as the plant") else {
        return;
    };
    let dir = scratch("fmu-plant-round-trip");
    let fmu_s = fmu.to_str().unwrap();
    for scenario in ["paper", "sharp", "paper-table1", "sharp-table1"] {
        for controller in ["mbd", "smpc"] {
            let run = |name: &str, extra: &[&str]| {
                let out = dir.join(format!("{scenario}-{controller}-{name}"));
                let o = Command::new(plant_bin())
                    .args([
                        "simulate",
                        "--scenario",
                        scenario,
                        "--controller",
                        controller,
                        "--out",
                    ])
                    .arg(&out)
                    .args(extra)
                    .spawn()
                    .unwrap();
                (out, o)
            };
            // The FMU twice at once (two processes, two unpacked copies) beside the built-in.
            let runs = [
                run("builtin", &[]),
                run("fmu", &["--plant", fmu_s]),
                run("fmu2", &["--plant", fmu_s]),
            ];
            let mut outs = Vec::new();
            for (out, mut child) in runs {
                assert!(
                    child.wait().unwrap().success(),
                    "{scenario} {controller} {}",
                    out.display()
                );
                outs.push(out);
            }
            let builtin = std::fs::read(outs[0].join("trajectory.csv")).unwrap();
            for out in &outs[1..] {
                assert!(
                    std::fs::read(out.join("trajectory.csv")).unwrap() == builtin,
                    "{scenario} {controller}: {} differs from the built-in plant's",
                    out.display()
                );
                let s: serde_json::Value =
                    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                        .unwrap();
                assert_eq!(s["plant_fmu"], fmu_s, "{scenario} {controller}");
            }
            let s: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(outs[0].join("summary.json")).unwrap())
                    .unwrap();
            assert!(s.get("plant_fmu").is_none());
        }
    }
}

/// Over iceoryx2 in lockstep, with the FMU as the plant: the trajectory of `simulate` with
/// it, byte for byte; an FMU that fails mid-run (its state made non-finite by a disturbance
/// of 1e300 through its own parameters) ends the run with exit 1, its rows and summary
/// written, the failing call in the failure; an initial state the FMU does not take, and a
/// parameter the initial state sets as well, are exit 2.
#[test]
fn the_fmu_plant_runs_over_iceoryx2_as_in_process_and_its_failures_are_the_runs() {
    let Some(fmu) = cybership2_fmu("the FMU plant over iceoryx2") else {
        return;
    };
    let dir = scratch("fmu-plant-hil");
    let fmu_s = fmu.to_str().unwrap();
    let sim = dir.join("sim");
    let o = simulate("sharp", &sim, &["--plant", fmu_s]);
    assert!(o.status.success(), "{}", text(&o));
    let hil = dir.join("hil");
    let o = Command::new(plant_bin())
        .args([
            "hil",
            "--scenario",
            "sharp",
            "--controller",
            "mbd",
            "--mode",
            "lockstep",
            "--spawn-controller",
        ])
        .args(["--plant", fmu_s, "--out"])
        .arg(&hil)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        std::fs::read(hil.join("trajectory.csv")).unwrap()
            == std::fs::read(sim.join("trajectory.csv")).unwrap(),
        "hil with the FMU plant differs from simulate with it"
    );

    let failed = dir.join("failed");
    let o = simulate(
        "paper",
        &failed,
        &[
            "--plant",
            fmu_s,
            "--plant-param",
            "noise_power=1e300",
            "--plant-param",
            "noise_ts=0.1",
            "--plant-param",
            "noise_surge=1",
        ],
    );
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(failed.join("summary.json")).unwrap()).unwrap();
    let why = s["failure"].as_str().unwrap_or_default();
    assert!(why.contains("the FMU plant: fmi3DoStep at t = "), "{why}");
    let rows = std::fs::read_to_string(failed.join("trajectory.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    assert_eq!(rows, s["ticks"].as_u64().unwrap() as usize);
    assert!((1..4000).contains(&rows), "{rows} rows");

    // A parameter that the initial state sets too is refused, not overwritten silently.
    let o = simulate(
        "paper",
        &dir.join("twice"),
        &["--plant", fmu_s, "--plant-param", "x0=5"],
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("parameters.x0 is also initial.x"),
        "{}",
        text(&o)
    );

    let swapped = dir.join("swapped.toml");
    let base = Command::new(plant_bin())
        .args(["scenarios", "--show", "paper"])
        .output()
        .unwrap();
    std::fs::write(
        &swapped,
        format!(
            "{}\n[plant]\nfmu = \"{fmu_s}\"\ninitial = {{ x = \"x0\", y = \"y0\", psi = \"psi0\", u = \"v0\", v = \"u0\", r = \"r0\" }}\n",
            String::from_utf8_lossy(&base.stdout)
        ),
    )
    .unwrap();
    let o = simulate(swapped.to_str().unwrap(), &dir.join("swapped"), &[]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("after its initialization the FMU's state is"),
        "{}",
        text(&o)
    );
}

/// tests/fixtures/fmi2/vessel2.c compiled and packed as an FMI 2.0 co-simulation FMU.
fn fmi2_fixture(dir: &Path) -> Option<PathBuf> {
    if !tests::can_run(
        "the FMI 2.0 FMU plant (a C fixture)",
        tests::tool_missing("cc", "a C compiler"),
    ) {
        return None;
    }
    let Some((platform, ext)) = fmu_host::platform_for(fmu_host::FmiMajor::Fmi2) else {
        tests::can_run(
            "the FMI 2.0 FMU plant",
            Some("FMI 2.0 names no platform for this machine".into()),
        );
        return None;
    };
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/fmi2/vessel2.c");
    let so = dir.join("vessel2.so");
    // No contraction into fused multiply-adds: the test recomputes the model in Rust.
    let o = Command::new("cc")
        .args(["-shared", "-fPIC", "-O1", "-ffp-contract=off", "-o"])
        .arg(&so)
        .arg(&src)
        .output()
        .unwrap();
    assert!(o.status.success(), "cc: {}", text(&o));
    let mut vars = String::new();
    let mut var = |name: &str, vr: u32, causality: &str, ty: &str| {
        vars += &format!(
            "<ScalarVariable name=\"{name}\" valueReference=\"{vr}\" causality=\"{causality}\"><{ty}/></ScalarVariable>\n"
        );
    };
    var("tau_x", 1, "input", "Real start=\"0\"");
    var("tau_z", 2, "input", "Real start=\"0\"");
    for (i, n) in ["x", "y", "psi", "u", "v", "r"].iter().enumerate() {
        var(n, 3 + i as u32, "output", "Real");
        var(&format!("{n}0"), 9 + i as u32, "parameter", "Real start=\"0\"");
    }
    var("m", 15, "parameter", "Real start=\"25\"");
    var("fail_at", 16, "parameter", "Real start=\"-1\"");
    var("yaw_gain", 17, "parameter", "Integer start=\"1\"");
    var("reverse", 18, "parameter", "Boolean start=\"false\"");
    let md = format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="vessel2" guid="{{vessel2-3f1c}}">
<CoSimulation modelIdentifier="vessel2" canHandleVariableCommunicationStepSize="true"/>
<ModelVariables>
{vars}</ModelVariables>
<ModelStructure/>
</fmiModelDescription>"#
    );
    let binary = std::fs::read(&so).unwrap();
    Some(archive(
        &dir.join("vessel2.fmu"),
        &[
            ("modelDescription.xml", md.as_bytes()),
            (&format!("binaries/{platform}/vessel2.{ext}"), &binary),
        ],
    ))
}

/// An FMI 2.0 co-simulation FMU as the plant (a C fixture): every row of trajectory.csv is
/// the fixture's model recomputed from the row before and its command, bit for bit (its
/// Real, Integer and Boolean parameters and the scenario's initial state reach it); over
/// iceoryx2 the same bytes; a step the FMU fails, with the reason it logged, ends the run
/// with its rows (exit 1).
#[test]
fn an_fmi2_fmu_runs_as_the_plant_with_its_parameters_and_its_log() {
    let dir = scratch("fmu-plant-fmi2");
    let Some(fmu) = fmi2_fixture(&dir) else {
        return;
    };
    let fmu_s = fmu.to_str().unwrap();
    let params = [
        "--plant-param",
        "m=30",
        "--plant-param",
        "yaw_gain=2",
        "--plant-param",
        "reverse=false",
    ];
    let sim = dir.join("sim");
    let mut args = vec!["--plant", fmu_s];
    args.extend(params);
    let o = simulate("paper", &sim, &args);
    assert!(o.status.success(), "{}", text(&o));
    let mut reader = csv::Reader::from_path(sim.join("trajectory.csv")).unwrap();
    let rows: Vec<Vec<f64>> = reader
        .records()
        .map(|r| r.unwrap().iter().take(9).map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 4000);
    assert_eq!(
        &rows[0][1..7],
        &[0.0, 0.0, 0.0, 0.5, 0.0, 0.0],
        "the scenario's initial state"
    );
    let (h, m, gain) = (0.1, 30.0, 2.0);
    for k in 0..rows.len() - 1 {
        let [x, y, psi, u, v, r, tx, tz] = <[f64; 8]>::try_from(&rows[k][1..9]).unwrap();
        let next = [
            x + h * u,
            y + h * v,
            psi + h * r,
            u + h * ((tx - 2.0 * u) / m),
            v + h * (-v),
            r + h * ((gain * tz - r) / 2.0),
        ];
        assert_eq!(
            &rows[k + 1][1..7],
            &next,
            "row {}: not the model's step from row {k}",
            k + 1
        );
    }
    let hil = dir.join("hil");
    let o = Command::new(plant_bin())
        .args([
            "hil",
            "--scenario",
            "paper",
            "--controller",
            "mbd",
            "--mode",
            "lockstep",
            "--spawn-controller",
        ])
        .args(&args)
        .arg("--out")
        .arg(&hil)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        std::fs::read(hil.join("trajectory.csv")).unwrap()
            == std::fs::read(sim.join("trajectory.csv")).unwrap(),
        "hil with the FMI 2.0 plant differs from simulate with it"
    );

    let failed = dir.join("failed");
    let o = simulate(
        "paper",
        &failed,
        &["--plant", fmu_s, "--plant-param", "fail_at=4.95"],
    );
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(failed.join("summary.json")).unwrap()).unwrap();
    let why = s["failure"].as_str().unwrap_or_default();
    assert!(
        why.contains("fmi2DoStep at t = ")
            && why.contains("returned Error")
            && why.contains("fail_at reached"),
        "{why}"
    );
    assert_eq!(s["ticks"], 51, "the rows up to the failed step");
    // A parameter the FMU refuses at initialization: exit 2, with its reason.
    let o = simulate(
        "paper",
        &dir.join("bad-m"),
        &["--plant", fmu_s, "--plant-param", "m=-1"],
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("m must be positive"), "{}", text(&o));
}
