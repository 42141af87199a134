//! Figures and reports: `compare` writes every figure as a PNG of the expected size and
//! tables holding the metrics of the runs' summary.json; `simulate --plot` draws one run;
//! `compare --all` links every figure from report.md and stays quiet on a non-terminal;
//! the commented example scenario file names every field and runs as the built-in it copies.

use plant::figures::{draw_figure, Drawn, DrawnLine, Track, FIGURES};
use plant_sim::Row;
use plant_sim::{Precision, Scenario, SimOptions};
use std::path::Path;
use std::process::{Command, Output};
use tests::{plant_bin, scratch};

/// Every figure file and its pixel size (width, height).
const EXPECTED: [(&str, u32, u32); 5] = [
    ("path.png", 1000, 600),
    ("surge.png", 1000, 900),
    ("cross_track.png", 1000, 500),
    ("heading.png", 1000, 900),
    ("added_resistance.png", 1000, 700),
];

fn plant(args: &[&str]) -> Output {
    Command::new(plant_bin()).args(args).output().expect("run plant")
}

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "plant failed ({:?}): {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The `paper` scenario, 60 s long (its first turn is at 14 s).
fn short_scenario(dir: &Path) -> String {
    let o = plant(&["scenarios", "--show", "paper"]);
    ok(&o);
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.contains("duration = 400.0\n"), "{text}");
    let text = text
        .replace("duration = 400.0\n", "duration = 60.0\n")
        .replace("name = \"paper\"", "name = \"short\"");
    let file = dir.join("short.toml");
    std::fs::write(&file, text).unwrap();
    file.to_str().unwrap().to_string()
}

/// Checks the PNG signature and reads width and height from the IHDR chunk.
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(b.len() > 33, "{}: too short for a PNG", path.display());
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{}: PNG signature", path.display());
    assert_eq!(&b[8..12], &[0, 0, 0, 13], "{}: IHDR length", path.display());
    assert_eq!(&b[12..16], b"IHDR", "{}: first chunk is IHDR", path.display());
    let w = u32::from_be_bytes(b[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(b[20..24].try_into().unwrap());
    assert_eq!(
        &b[b.len() - 8..b.len() - 4],
        b"IEND",
        "{}: ends with IEND",
        path.display()
    );
    (w, h)
}

fn check_figures(dir: &Path) {
    for (file, w, h) in EXPECTED {
        let path = dir.join(file);
        assert_eq!(png_size(&path), (w, h), "{}: pixel size", path.display());
        // A figure with axes, text and lines compresses to tens of kB; a blank one to ~1 kB.
        let len = std::fs::metadata(&path).unwrap().len();
        assert!(len > 20_000, "{}: {len} bytes, nothing drawn?", path.display());
        assert!(len < 1_000_000, "{}: {len} bytes, too large", path.display());
    }
}

fn summary(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

fn f(v: &serde_json::Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("summary.json: {key} is not a number"))
}

fn list(v: &serde_json::Value, key: &str) -> String {
    v[key]
        .as_array()
        .unwrap_or_else(|| panic!("summary.json: {key} is not an array"))
        .iter()
        .map(|x| format!("{:.4}", x.as_f64().unwrap()))
        .collect::<Vec<_>>()
        .join(" / ")
}

/// The table.md rows that must hold these summaries' values, formatted as the table does.
fn expected_rows(s: &serde_json::Value) -> Vec<(&'static str, String)> {
    let rms = |key: &str| {
        s[key]
            .as_f64()
            .map_or_else(|| "n/a".to_string(), |v| format!("{v:.4}"))
    };
    vec![
        (
            "way-points reached",
            format!("{} of {}", s["waypoints_reached"], s["waypoints_total"]),
        ),
        ("loops (full turns beyond the path's)", s["loops"].to_string()),
        (
            "path kept",
            if s["path_kept"] == true { "yes" } else { "no" }.to_string(),
        ),
        ("speed dip per turn (m/s)", list(s, "speed_dip_per_turn")),
        ("speed dip max (m/s)", format!("{:.4}", f(s, "speed_dip_max"))),
        (
            "speed overshoot per turn (m/s)",
            list(s, "speed_overshoot_per_turn"),
        ),
        (
            "speed overshoot max (m/s)",
            format!("{:.4}", f(s, "speed_overshoot_max")),
        ),
        ("speed RMS (m/s)", rms("speed_rmse")),
        ("cross-track RMS (m)", rms("cross_track_rmse")),
        (
            "cross-track overshoot per turn (m)",
            list(s, "cross_track_overshoot_after_turn"),
        ),
        (
            "cross-track final (m)",
            format!("{:.4}", f(s, "cross_track_final")),
        ),
        ("heading RMS (rad)", rms("heading_rmse")),
        ("constraint violations", s["constraint_violations"].to_string()),
        (
            "QP iterations max (heading/surge)",
            format!(
                "{}/{}",
                s["qp_iterations_max"]["heading"], s["qp_iterations_max"]["surge"]
            ),
        ),
        ("QP fallbacks", s["qp_fallbacks"].to_string()),
        ("ended early", "no".to_string()),
    ]
}

/// The value table.csv must hold in column `col` for summary `s`: one number per cell,
/// per-turn metrics a column per turn (`..._turnN`, empty past the run's turns).
fn expected_cell(s: &serde_json::Value, col: &str) -> String {
    let num = |v: &serde_json::Value| v.as_f64().map_or_else(String::new, |x| format!("{x}"));
    let per_turn = [
        ("speed_dip", "speed_dip_per_turn"),
        ("speed_overshoot", "speed_overshoot_per_turn"),
        ("cross_track_overshoot", "cross_track_overshoot_after_turn"),
    ];
    for (stem, key) in per_turn {
        if let Some(i) = col.strip_prefix(&format!("{stem}_turn")) {
            let i: usize = i.parse().unwrap();
            return num(&s[key][i - 1]);
        }
        if col == format!("{stem}_max") {
            let m = s[key]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .fold(0.0, f64::max);
            return format!("{m}");
        }
    }
    match col {
        "path_kept" => (if s["path_kept"] == true { "1" } else { "0" }).into(),
        "qp_iterations_max_heading" => s["qp_iterations_max"]["heading"].to_string(),
        "qp_iterations_max_surge" => s["qp_iterations_max"]["surge"].to_string(),
        c if s[c].is_f64() => num(&s[c]),
        c => s[c].to_string(),
    }
}

#[test]
fn compare_writes_figures_and_tables_holding_the_summaries() {
    let dir = scratch("figures-compare");
    let sc = short_scenario(&dir);
    let out = dir.join("cmp");
    let o = plant(&["compare", "--scenario", &sc, "--out", out.to_str().unwrap()]);
    ok(&o);
    let stdout = String::from_utf8_lossy(&o.stdout);
    let last = stdout.lines().last().unwrap_or_default();
    assert!(
        last.contains(out.to_str().unwrap()) && last.contains("path.png"),
        "the last line says where the files went: {last}"
    );
    check_figures(&out);

    let smpc = summary(&out.join("smpc/summary.json"));
    let mbd = summary(&out.join("mbd/summary.json"));
    let coupled = summary(&out.join("coupled/summary.json"));
    assert_eq!(smpc["controller"], "smpc");
    assert_eq!(mbd["controller"], "mbd");
    assert_eq!(coupled["controller"], "coupled");
    assert_eq!(smpc["ticks"], 600);
    assert!(
        smpc["turn_times"].as_array().is_some_and(|t| !t.is_empty()),
        "the short scenario has a turn, so the figures show one"
    );

    // table.csv: a row per controller, one number per cell, every value as the summaries
    // give it (read back as numbers, not quoted strings).
    let mut rd = csv::Reader::from_path(out.join("table.csv")).unwrap();
    let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
    assert_eq!(header[0], "controller");
    let turns = smpc["turn_times"].as_array().unwrap().len();
    assert!(header.contains(&format!("speed_dip_turn{turns}")));
    let rows: Vec<csv::StringRecord> = rd.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), 3, "one row per controller");
    for (row, (label, s)) in rows
        .iter()
        .zip([("SMPC", &smpc), ("MBD", &mbd), ("Coupled", &coupled)])
    {
        assert_eq!(&row[0], label);
        for (col, cell) in header.iter().zip(row.iter()).skip(1) {
            assert!(
                cell.is_empty() || cell.parse::<f64>().is_ok(),
                "table.csv {label} {col}: `{cell}` is one number"
            );
            assert_eq!(cell, expected_cell(s, col), "table.csv {label} {col}");
        }
    }
    let md = std::fs::read_to_string(out.join("table.md")).unwrap();
    let (es, em, ec) = (expected_rows(&smpc), expected_rows(&mbd), expected_rows(&coupled));
    for (((name, vs), (_, vm)), (_, vc)) in es.iter().zip(&em).zip(&ec) {
        let line = format!("| {name} | {vs} | {vm} | {vc} |");
        assert!(md.contains(&line), "table.md lacks `{line}`:\n{md}");
    }
    // The headline numbers differ between the controllers, so a swapped column would show.
    assert_ne!(
        format!("{:.4}", f(&smpc, "speed_dip_max")),
        format!("{:.4}", f(&mbd, "speed_dip_max"))
    );
    assert_ne!(
        format!("{:.4}", f(&mbd, "speed_dip_max")),
        format!("{:.4}", f(&coupled, "speed_dip_max"))
    );
}

#[test]
fn simulate_plot_draws_the_figures_of_one_run() {
    let dir = scratch("figures-simulate");
    let sc = short_scenario(&dir);
    for controller in ["smpc", "mbd"] {
        let out = dir.join(controller);
        let o = plant(&[
            "simulate",
            "--scenario",
            &sc,
            "--controller",
            controller,
            "--plot",
            "--out",
            out.to_str().unwrap(),
        ]);
        ok(&o);
        check_figures(&out);
        assert!(out.join("trajectory.csv").exists());
    }
    // Without --plot: no figures.
    let out = dir.join("noplot");
    ok(&plant(&[
        "simulate",
        "--scenario",
        &sc,
        "--controller",
        "mbd",
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(!out.join("path.png").exists());
}

#[test]
fn compare_all_report_links_every_figure_and_is_quiet_off_a_terminal() {
    let dir = scratch("figures-compare-all");
    let out = dir.join("all");
    // 30 s of each scenario (every built-in's first turn is at 14 to 15 s): the report and
    // its links are the same whatever the duration.
    let o = plant(&[
        "compare",
        "--all",
        "--duration",
        "30",
        "--out",
        out.to_str().unwrap(),
    ]);
    ok(&o);
    assert!(
        o.stderr.is_empty(),
        "no progress bar (or anything else) on a stderr that is not a terminal: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for name in plant_sim::scenario::BUILTIN {
        assert!(report.contains(&format!("### {name}: SMPC against MBD")));
        for (file, _, _) in EXPECTED {
            let link = format!("({name}/{file})");
            assert!(report.contains(&link), "report.md links {link}");
        }
        for table in ["table.md", "table.csv"] {
            assert!(report.contains(&format!("({name}/{table})")));
        }
    }
    // Every link of the report resolves to a file.
    let mut links = 0;
    for part in report.split("](").skip(1) {
        let target = &part[..part.find(')').expect("closing parenthesis")];
        assert!(out.join(target).is_file(), "report.md links a missing {target}");
        links += 1;
    }
    assert_eq!(links, plant_sim::scenario::BUILTIN.len() * (EXPECTED.len() + 2));
    check_figures(&out.join("sharp"));
}

#[test]
fn the_figure_list_is_the_one_tested() {
    let got: Vec<(&str, u32, u32)> = plant::figures::FIGURES
        .iter()
        .map(|f| (f.file, f.width, f.height))
        .collect();
    assert_eq!(got, EXPECTED);
}

/// docs/scenario-example.toml: every field a scenario file can have is in it, uncommented,
/// and it is the built-in `paper-dist1` under another name.
#[test]
fn example_scenario_file_names_every_field_and_is_paper_dist1() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/scenario-example.toml");
    let example = plant_sim::Scenario::load(path.to_str().unwrap()).unwrap_or_else(|e| panic!("{e}"));
    let builtin = plant_sim::Scenario::builtin("paper-dist1").unwrap();
    assert_eq!(
        plant_sim::Scenario {
            name: builtin.name.clone(),
            description: builtin.description.clone(),
            ..example.clone()
        },
        builtin,
        "the example is paper-dist1 but for name and description"
    );
    let text = std::fs::read_to_string(&path).unwrap();
    let keys = |t: &str| -> Vec<String> {
        let mut section = String::new();
        let mut v = Vec::new();
        for line in t.lines() {
            let line = line.split('#').next().unwrap().trim();
            if let Some(s) = line.strip_prefix('[').and_then(|s| s.strip_suffix(']')) {
                section = format!("{s}.");
                v.push(s.to_string());
            } else if let Some((k, _)) = line.split_once('=') {
                v.push(format!("{section}{}", k.trim()));
            }
        }
        v.sort();
        v
    };
    // The serialization of the scenario has every field (none is left out for being None
    // or empty here: paper-dist1 has a disturbance, the example a description).
    let all = keys(&example.to_toml());
    assert!(all.contains(&"disturbance.seed".to_string()) && all.contains(&"description".to_string()));
    assert_eq!(keys(&text), all, "the example names every field once");
    // Every field line carries a comment; every optional one states its default (those of
    // [initial] in the section's comment), every required one says so.
    let mut section = "";
    for line in text.lines().filter(|l| !l.starts_with('#')) {
        if line.starts_with('[') {
            section = line.split(']').next().unwrap();
            continue;
        }
        let Some((key, _)) = line.split_once('=') else {
            continue;
        };
        let key = key.trim();
        let required = ["name", "duration", "waypoints", "speed"].contains(&key);
        let comment = if line.contains('#') {
            line.to_string()
        } else {
            // waypoints and speed: the comment is on the lines above.
            let at = text.find(line).unwrap();
            text[..at].lines().last().unwrap_or_default().to_string()
                + text[..at].lines().rev().nth(1).unwrap_or_default()
        };
        if required {
            assert!(comment.contains("required"), "`{key}`: says it is required");
        } else if section != "[initial" {
            assert!(
                comment.contains("default:"),
                "`{key}`: the comment states the default"
            );
        }
    }
}

/// The checks added with the example file: a commanded speed that is not positive, and a
/// file that cannot be read, are errors (exit 2) that name the field and the file.
#[test]
fn scenario_file_errors_name_the_file() {
    let dir = scratch("figures-bad-scenarios");
    let base = "name = \"t\"\nduration = 5.0\nwaypoints = [[0.0, 0.0], [20.0, 0.0]]\n";
    let cases = [
        (
            "zero-speed.toml",
            format!("{base}speed = [[0.0, 0.8], [2.0, 0.0]]\n"),
            "speed[1]",
        ),
        (
            "negative.toml",
            format!("{base}speed = [[0.0, -0.5]]\n"),
            "speed[0]",
        ),
    ];
    for (name, text, field) in &cases {
        let file = dir.join(name);
        std::fs::write(&file, text).unwrap();
        for sub in ["simulate", "compare"] {
            let mut args = vec![sub, "--scenario", file.to_str().unwrap()];
            if sub == "simulate" {
                args.extend(["--controller", "mbd"]);
            }
            let out = dir.join("o");
            args.extend(["--out", out.to_str().unwrap()]);
            let o = plant(&args);
            let e = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{sub} {name}: {e}");
            assert!(
                e.contains(field) && e.contains(name),
                "{sub} {name}: names `{field}` and the file: {e}"
            );
        }
    }
    let missing = dir.join("missing.toml");
    let o = plant(&["compare", "--scenario", missing.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.toml"));
}

// ---------------------------------------------------------------------------------------
// What the figures draw, from the pixels and lines of figures drawn in memory.

/// The runs of a scenario with both controllers, in the order `compare` draws them.
fn both_runs(sc: &Scenario) -> Vec<(&'static str, controller::ControllerKind, Vec<Row>)> {
    [
        ("SMPC", controller::ControllerKind::Smpc),
        ("MBD", controller::ControllerKind::Mbd),
    ]
    .into_iter()
    .map(|(label, method)| {
        let opts = SimOptions {
            method,
            precision: Precision::F64,
            ..SimOptions::default()
        };
        let rows = plant_sim::simulate(sc, opts)
            .unwrap_or_else(|e| panic!("{}: {e}", sc.name))
            .rows;
        (label, method, rows)
    })
    .collect()
}

fn tracks<'a>(runs: &'a [(&'static str, controller::ControllerKind, Vec<Row>)]) -> Vec<Track<'a>> {
    runs.iter()
        .map(|(label, method, rows)| Track {
            label,
            rows,
            method: *method,
            precision: Precision::F64,
        })
        .collect()
}

fn figure(file: &str, sc: &Scenario, tracks: &[Track<'_>]) -> Drawn {
    let fig = FIGURES.iter().find(|f| f.file == file).unwrap();
    draw_figure(fig, sc, tracks).unwrap_or_else(|e| panic!("{} {file}: {e}", sc.name))
}

fn line<'d>(d: &'d Drawn, label: &str) -> &'d DrawnLine {
    d.lines
        .iter()
        .find(|l| l.label == label)
        .unwrap_or_else(|| panic!("no line `{label}` among {:?}", labels(d)))
}

fn labels(d: &Drawn) -> Vec<&str> {
    d.lines.iter().map(|l| l.label.as_str()).collect()
}

/// A pixel within `r` of (x, y) that passes `is`.
fn near(d: &Drawn, (x, y): (i32, i32), r: i32, is: impl Fn((u8, u8, u8)) -> bool) -> bool {
    (-r..=r).any(|dx| (-r..=r).any(|dy| d.pixel(x + dx, y + dy).is_some_and(&is)))
}

fn close_to(c: (u8, u8, u8)) -> impl Fn((u8, u8, u8)) -> bool {
    move |p| {
        let d = |a: u8, b: u8| (a as i32 - b as i32).pow(2);
        d(p.0, c.0) + d(p.1, c.1) + d(p.2, c.2) <= 40 * 40
    }
}

/// The sharp path turned so that its first leg heads into each quadrant, and a path whose
/// first leg heads west from the start; the vessel starts on the first leg's heading.
fn quadrant_scenarios() -> Vec<Scenario> {
    let base = Scenario::builtin("sharp").unwrap();
    let paths: [(&str, Vec<[f64; 2]>); 5] = [
        (
            "north-east",
            vec![[0.0, 0.0], [25.0, 25.0], [25.0, 70.0], [60.0, 70.0]],
        ),
        (
            "north-west",
            vec![[0.0, 0.0], [25.0, -25.0], [60.0, -25.0], [60.0, -70.0]],
        ),
        (
            "south-west",
            vec![[0.0, 0.0], [-25.0, -25.0], [-25.0, -70.0], [-60.0, -70.0]],
        ),
        (
            "south-east",
            vec![[0.0, 0.0], [-25.0, 25.0], [-60.0, 25.0], [-60.0, 70.0]],
        ),
        (
            "west",
            vec![[0.0, 0.0], [0.0, -45.0], [-35.0, -45.0], [-35.0, 0.0]],
        ),
    ];
    paths
        .into_iter()
        .map(|(name, waypoints)| {
            let mut sc = base.clone();
            sc.name = name.into();
            sc.duration = 150.0;
            sc.speed = vec![[0.0, 0.8]];
            let (a, b) = (waypoints[0], waypoints[1]);
            sc.initial.psi = (b[1] - a[1]).atan2(b[0] - a[0]);
            sc.waypoints = waypoints;
            sc
        })
        .collect()
}

/// Every leg of the reference path and every stretch of each track (the rows of each leg)
/// shows in the full view of path.png, and in the zoom where the zoom shows it: on paths
/// whose legs head into every quadrant and along every axis, for each run drawn alone (as
/// `simulate --plot` does) and for both (as `compare` does).
#[test]
fn path_figure_draws_every_leg_in_every_quadrant() {
    let mut scenarios = quadrant_scenarios();
    scenarios.push(Scenario::builtin("sharp").unwrap());
    let mut failures = Vec::new();
    for sc in &scenarios {
        let runs = both_runs(sc);
        let both = tracks(&runs);
        for drawn in [&both[..1], &both[1..], &both[..]] {
            let d = figure("path.png", sc, drawn);
            failures.extend(undrawn_legs(sc, drawn, &d));
        }
    }
    assert!(failures.is_empty(), "not drawn:\n{}", failures.join("\n"));
}

/// The legs of the reference and of the tracks that path.png leaves out, one line each.
fn undrawn_legs(sc: &Scenario, tracks: &[Track<'_>], d: &Drawn) -> Vec<String> {
    let mut failures = Vec::new();
    let runs = tracks.iter().map(|t| t.label).collect::<Vec<_>>().join("+");
    assert_eq!(d.views.len(), 2, "{}: the full view and the zoom", sc.name);
    // The reference is black: a pixel of it, anti-aliased on white or on a track, is dark.
    assert_eq!(line(d, "reference path (way-points)").color, (0, 0, 0));
    let dark = |p: (u8, u8, u8)| p.0.max(p.1).max(p.2) <= 110;
    let colors: Vec<(u8, u8, u8)> = tracks
        .iter()
        .map(|t| line(d, &format!("{} track", t.label)).color)
        .collect();
    for (v, view) in d.views.iter().enumerate() {
        let which = format!("{} {runs} {}", sc.name, if v == 0 { "full view" } else { "zoom" });
        // Pixels well inside the view (off its border, where the axes are) and off the
        // way-point markers, which are drawn on top.
        let marks: Vec<(i32, i32)> = sc
            .waypoints
            .iter()
            .filter_map(|w| view.pixel(w[1], w[0]))
            .collect();
        let inside = |e: f64, n: f64| {
            let m = 0.02;
            let (w, h) = (view.east.1 - view.east.0, view.north.1 - view.north.0);
            let ok = e > view.east.0 + m * w && e < view.east.1 - m * w;
            (ok && n > view.north.0 + m * h && n < view.north.1 - m * h)
                .then(|| view.pixel(e, n))
                .flatten()
                .filter(|p| marks.iter().all(|m| (p.0 - m.0).abs().max((p.1 - m.1).abs()) > 6))
        };
        // The reference, dashed (drawn on top): along each leg, no gap between its
        // pixels longer than the dashes' (5 px) with some slack.
        for (k, w) in sc.waypoints.windows(2).enumerate() {
            let (a, b) = ((w[0][1], w[0][0]), (w[1][1], w[1][0]));
            let (mut longest, mut seen, mut hits) = (0.0f64, 0usize, 0usize);
            let mut last_hit: Option<(i32, i32)> = None;
            let steps = 4000;
            for i in 0..=steps {
                let s = i as f64 / steps as f64;
                let Some(p) = inside(a.0 + s * (b.0 - a.0), a.1 + s * (b.1 - a.1)) else {
                    // Out of view or on a marker: a new stretch.
                    last_hit = None;
                    continue;
                };
                seen += 1;
                if near(d, p, 1, dark) {
                    hits += 1;
                    if let Some(h) = last_hit {
                        longest = longest.max(((p.0 - h.0) as f64).hypot((p.1 - h.1) as f64));
                    }
                    last_hit = Some(p);
                }
            }
            if seen > 100 && (hits == 0 || longest > 10.0) {
                failures.push(format!(
                    "{which}: reference leg WP{k} -> WP{}: a gap of {longest:.0} px{}",
                    k + 1,
                    if hits == 0 { " (not drawn at all)" } else { "" }
                ));
            }
        }
        // Each track, leg by leg: its color at its points, but where a run drawn later
        // covers it.
        for (i, t) in tracks.iter().enumerate() {
            let shown = |p: (u8, u8, u8)| colors[i..].iter().any(|c| close_to(*c)(p));
            let legs = t.rows.iter().map(|r| r.leg).max().unwrap_or(0);
            for leg in 0..=legs {
                let mut px: Vec<(i32, i32)> = t
                    .rows
                    .iter()
                    .filter(|r| r.leg == leg)
                    .filter_map(|r| inside(r.y, r.x))
                    .collect();
                px.dedup();
                if px.len() < 10 {
                    continue;
                }
                let missed = px.iter().filter(|p| !near(d, **p, 2, shown)).count();
                if missed > 0 {
                    failures.push(format!(
                        "{which}: {} track on leg {leg} (WP{leg} -> WP{}): {missed} of its {} pixels not drawn",
                        t.label,
                        leg + 1,
                        px.len()
                    ));
                }
            }
        }
    }
    failures
}

/// The overshoot of the new leg after each switch of a run: (leg, the largest distance
/// past the new leg on the far side from where the switch left the vessel, in the first
/// 60 s on the leg), as the zoom caption states it.
fn overshoots(rows: &[Row]) -> Vec<(usize, f64)> {
    (1..rows.len())
        .filter(|&k| rows[k].leg != rows[k - 1].leg)
        .map(|k| {
            let (leg, ts, side) = (rows[k].leg, rows[k].t, rows[k].y_e.signum());
            let over = rows[k..]
                .iter()
                .take_while(|r| r.leg == leg && r.t <= ts + 60.0)
                .map(|r| -side * r.y_e)
                .fold(0.0, f64::max);
            (leg, over)
        })
        .collect()
}

/// The zoom of path.png says which turn it shows and whose overshoot is how large: the
/// turn of the largest overshoot, with that turn's overshoot for every run drawn.
#[test]
fn path_zoom_caption_names_the_turn_and_each_runs_overshoot() {
    let sc = Scenario::builtin("sharp").unwrap();
    let runs = both_runs(&sc);
    let all = tracks(&runs);
    for drawn in [&all[..], &all[1..]] {
        let d = figure("path.png", &sc, drawn);
        let caption = d.views[1].caption.join(" ");
        let per_run: Vec<Vec<(usize, f64)>> = drawn.iter().map(|t| overshoots(t.rows)).collect();
        let (turn, _) = per_run
            .iter()
            .flatten()
            .copied()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .expect("sharp has turns");
        let wp = sc.waypoints[turn];
        assert!(
            d.views[1].pixel(wp[1], wp[0]).is_some(),
            "the zoom shows WP{turn}: {caption}"
        );
        for needle in [format!("turn {turn}"), format!("WP{turn}"), "overshoot".into()] {
            assert!(
                caption.contains(&needle),
                "the zoom caption names `{needle}`: {caption}"
            );
        }
        for (t, o) in drawn.iter().zip(&per_run) {
            let over = o
                .iter()
                .find(|(leg, _)| *leg == turn)
                .expect("each run turns there")
                .1;
            let needle = format!("{} {over:.2} m", t.label);
            assert!(
                caption.contains(&needle),
                "the zoom caption gives `{needle}`: {caption}"
            );
        }
    }
}
/// Hue (degrees) and saturation of a color.
fn hue(c: (u8, u8, u8)) -> (f64, f64) {
    let (r, g, b) = (c.0 as f64 / 255.0, c.1 as f64 / 255.0, c.2 as f64 / 255.0);
    let (max, min) = (r.max(g).max(b), r.min(g).min(b));
    let d = max - min;
    let sat = if max > 0.0 { d / max } else { 0.0 };
    if d == 0.0 {
        return (0.0, sat);
    }
    let h = if max == r {
        60.0 * ((g - b) / d).rem_euclid(6.0)
    } else if max == g {
        60.0 * ((b - r) / d + 2.0)
    } else {
        60.0 * ((r - g) / d + 4.0)
    };
    (h, sat)
}

/// In heading.png the LOS references of the two runs are told apart: each is named for its
/// run, drawn in a shade of that run's color (not the heading line's own), and the two differ
/// in color and in dash pattern.
#[test]
fn heading_figure_tells_the_two_los_references_apart() {
    let sc = Scenario::builtin("sharp").unwrap();
    let runs = both_runs(&sc);
    let tracks = tracks(&runs);
    let d = figure("heading.png", &sc, &tracks);
    let refs: Vec<&DrawnLine> = d
        .lines
        .iter()
        .filter(|l| l.label.contains("psi_d") && l.label.contains("LOS"))
        .collect();
    assert_eq!(refs.len(), 2, "one LOS reference per run: {:?}", labels(&d));
    for (t, r) in tracks.iter().zip(&refs) {
        assert!(r.label.starts_with(t.label), "`{}` names {}", r.label, t.label);
        assert!(r.dash.is_some(), "`{}` is dashed", r.label);
        let psi = line(&d, &format!("{} psi", t.label)).color;
        assert_ne!(
            r.color, psi,
            "`{}` differs from the heading line it is drawn on",
            r.label
        );
        let ((h, s), (hp, _)) = (hue(r.color), hue(psi));
        let dh = (h - hp).abs().min(360.0 - (h - hp).abs());
        assert!(
            s > 0.3 && dh < 15.0,
            "`{}` is a shade of {}'s color {psi:?}: {:?} (hue {h:.0} against {hp:.0}, saturation {s:.2})",
            r.label,
            t.label,
            r.color
        );
    }
    assert_ne!(refs[0].color, refs[1].color, "the references' colors differ");
    assert_ne!(refs[0].dash, refs[1].dash, "the references' dash patterns differ");
}
