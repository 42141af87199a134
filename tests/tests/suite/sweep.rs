//! `plant sweep` and `plant sweep-merge`: the same cases.csv whatever the number of threads
//! and however the sweep is sliced, the refusals of bad input (exit 2), a stop that keeps
//! the finished rows, and the spec file of docs/.

use plant_sim::sweep::spec::{Points, Spec};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use tests::{plant_bin, scratch};

fn plant(args: &[&str]) -> Output {
    Command::new(plant_bin()).args(args).output().expect("run plant")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn sweep(spec: &str, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["sweep", "--spec", spec, "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    plant(&args)
}

fn ok(o: Output) -> Output {
    assert!(o.status.success(), "exit {:?}: {}", o.status.code(), stderr(&o));
    o
}

/// Exit 2 with a message that contains `needle`.
fn refused(o: Output, needle: &str) {
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains(needle),
        "expected \"{needle}\" in: {}",
        stderr(&o)
    );
}

fn files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| !n.starts_with('.'))
        .collect();
    v.sort();
    v
}

/// A spec file `file` of 30 deg turns at `speeds`, cs2 without disturbance.
fn tiny_spec(dir: &Path, file: &str, name: &str, speeds: &str) -> PathBuf {
    let p = dir.join(file);
    std::fs::write(
        &p,
        format!(
            "name = \"{name}\"\ncontrollers = [\"smpc\", \"mbd\"]\nparams = [\"cs2\"]\ndisturbances = [\"none\"]\n[grid]\nangle_deg = [30.0]\nspeed = {speeds}\n"
        ),
    )
    .unwrap();
    p
}

#[test]
fn quick_sweep_writes_the_same_cases_csv_with_one_and_two_jobs() {
    let dir = scratch("sweep-jobs");
    let (a, b) = (dir.join("j1"), dir.join("j2"));
    ok(sweep("quick", &a, &["--jobs", "1"]));
    ok(sweep("quick", &b, &["--jobs", "2"]));
    let csv = read(&a.join("cases.csv"));
    assert!(
        csv == read(&b.join("cases.csv")),
        "cases.csv differs between --jobs 1 and 2"
    );
    assert!(read(&a.join("report.md")) == read(&b.join("report.md")));

    // One row per case and controller, in the spec's order: case, then smpc before mbd.
    let text = String::from_utf8(csv).unwrap();
    let mut r = csv::Reader::from_reader(text.as_bytes());
    let h = r.headers().unwrap().clone();
    let col = |n: &str| {
        h.iter()
            .position(|c| c == n)
            .unwrap_or_else(|| panic!("no column {n}"))
    };
    let rows: Vec<csv::StringRecord> = r.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), 24 * 2);
    for (i, row) in rows.iter().enumerate() {
        assert_eq!(row[col("case")], (i / 2).to_string());
        assert_eq!(&row[col("controller")], ["smpc", "mbd"][i % 2]);
        assert_eq!(&row[col("status")], "ok", "row {i}: {}", &row[col("failure")]);
        assert_eq!(
            &row[col("waypoints_total")],
            "4",
            "three turns: four way-points after the start"
        );
        assert_eq!(row.len(), h.len());
        assert!(!row[col("loops")].is_empty() && !row[col("speed_dip_max")].is_empty());
        // A run that kept the path has all three turns; one that circled a way-point fewer.
        let turns = ["speed_dip_turn1", "speed_dip_turn2", "speed_dip_turn3"];
        let kept = &row[col("path_kept")] == "1";
        assert_eq!(turns.iter().all(|c| !row[col(c)].is_empty()), kept, "row {i}");
    }
    // The two controllers run the same case: the same conditions, different surge loops.
    assert_eq!(rows[0][col("angle_deg")], rows[1][col("angle_deg")]);
    assert_ne!(
        rows[0][col("speed_overshoot_max")],
        rows[1][col("speed_overshoot_max")]
    );
    // The report states the answer per parameter set, and the figures are there.
    let report = String::from_utf8(read(&a.join("report.md"))).unwrap();
    for p in ["`cs2`, mbd against smpc", "`cs2-table-literal`, mbd against smpc"] {
        assert!(report.contains(p), "report lacks {p}");
    }
    for f in [
        "relative-cs2.png",
        "relative-cs2-table-literal.png",
        "path-lost.png",
        "manifest.json",
    ] {
        assert!(a.join(f).is_file(), "{f} missing");
    }
    assert!(
        !a.join("cases.unordered.csv").exists(),
        "the in-progress copy is removed at the end"
    );
}

#[test]
fn two_shards_merged_give_exactly_the_unsharded_sweep() {
    let dir = scratch("sweep-shards");
    let (whole, s1, s2, merged) = (
        dir.join("whole"),
        dir.join("s1"),
        dir.join("s2"),
        dir.join("merged"),
    );
    ok(sweep("quick", &whole, &["--jobs", "2"]));
    ok(sweep("quick", &s1, &["--shard", "1/2", "--jobs", "1"]));
    ok(sweep("quick", &s2, &["--shard", "2/2", "--jobs", "2"]));
    // A shard holds its slice only: neither is the whole, and neither has a report.
    let n1 = String::from_utf8(read(&s1.join("cases.csv")))
        .unwrap()
        .lines()
        .count();
    let n2 = String::from_utf8(read(&s2.join("cases.csv")))
        .unwrap()
        .lines()
        .count();
    assert_eq!((n1 - 1) + (n2 - 1), 48);
    assert!(n1 > 1 && n2 > 1);
    assert!(!s1.join("report.md").exists());
    // Given in either order.
    ok(plant(&[
        "sweep-merge",
        "--out",
        merged.to_str().unwrap(),
        s2.to_str().unwrap(),
        s1.to_str().unwrap(),
    ]));
    assert_eq!(files(&whole), files(&merged));
    for f in files(&whole) {
        assert!(
            read(&whole.join(&f)) == read(&merged.join(&f)),
            "{f} of the merge differs"
        );
    }

    // Refused: a slice twice, a slice missing, the output one of the shards.
    let m = dir.join("bad");
    let (p1, p2, pm) = (s1.to_str().unwrap(), s2.to_str().unwrap(), m.to_str().unwrap());
    refused(plant(&["sweep-merge", "--out", pm, p1, p1]), "both slice 1/2");
    refused(plant(&["sweep-merge", "--out", pm, p2]), "slice(s) 1/2 missing");
    refused(
        plant(&["sweep-merge", "--out", p1, p1, p2]),
        "one of the shard directories",
    );
    // A slice of another sharding (1/1 against 2/2): overlapping.
    refused(
        plant(&["sweep-merge", "--out", pm, whole.to_str().unwrap(), p2]),
        "overlap",
    );
    // A shard whose manifest says it did not finish.
    let unfinished = dir.join("unfinished");
    std::fs::create_dir_all(&unfinished).unwrap();
    for f in ["cases.csv", "manifest.json"] {
        std::fs::copy(s1.join(f), unfinished.join(f)).unwrap();
    }
    let mf = unfinished.join("manifest.json");
    let text = String::from_utf8(read(&mf))
        .unwrap()
        .replace("\"complete\": true", "\"complete\": false");
    std::fs::write(&mf, text).unwrap();
    refused(
        plant(&["sweep-merge", "--out", pm, unfinished.to_str().unwrap(), p2]),
        "unfinished",
    );
    // A number changed in a shard's cases.csv: its manifest's hash of the file tells.
    let edited = dir.join("edited");
    std::fs::create_dir_all(&edited).unwrap();
    std::fs::copy(s1.join("manifest.json"), edited.join("manifest.json")).unwrap();
    let csv = String::from_utf8(read(&s1.join("cases.csv"))).unwrap();
    let changed = csv.replacen(",ok,,", ",ok,,1", 1);
    assert_ne!(changed, csv);
    std::fs::write(edited.join("cases.csv"), &changed).unwrap();
    refused(
        plant(&["sweep-merge", "--out", pm, edited.to_str().unwrap(), p2]),
        "changed after the sweep wrote it",
    );
    // A row taken out, the manifest's hash made to match: the row is missed.
    let lines: Vec<&str> = csv.lines().collect();
    let short = lines[..lines.len() - 1].join("\n") + "\n";
    std::fs::write(edited.join("cases.csv"), &short).unwrap();
    let m = String::from_utf8(read(&s1.join("manifest.json"))).unwrap();
    let hash = |t: &str| format!("{:016x}", plant_sim::sweep::spec::fnv1a(t.as_bytes()));
    assert!(m.contains(&hash(&csv)));
    std::fs::write(
        edited.join("manifest.json"),
        m.replace(&hash(&csv), &hash(&short)),
    )
    .unwrap();
    refused(
        plant(&["sweep-merge", "--out", pm, edited.to_str().unwrap(), p2]),
        "missing from the shards",
    );
    // A manifest whose N was edited to an absurd size: refused before anything is sized by
    // it (2^62 panicked with a capacity overflow, 1e9 exhausted the memory).
    let huge = dir.join("huge");
    std::fs::create_dir_all(&huge).unwrap();
    std::fs::copy(s1.join("cases.csv"), huge.join("cases.csv")).unwrap();
    let m = String::from_utf8(read(&s1.join("manifest.json"))).unwrap();
    for n in ["4611686018427387904", "1000000000", "0"] {
        let edited_n = m.replacen("\"n\": 2", &format!("\"n\": {n}"), 1);
        assert_ne!(edited_n, m, "the manifest names its N");
        std::fs::write(huge.join("manifest.json"), edited_n).unwrap();
        refused(
            plant(&["sweep-merge", "--out", pm, huge.to_str().unwrap(), p2]),
            "outside 1 to",
        );
    }
}

#[test]
fn merge_refuses_shards_of_different_specs() {
    let dir = scratch("sweep-merge-specs");
    // One name, other speeds: the spec, not its name, tells them apart.
    let a = tiny_spec(&dir, "a.toml", "tiny", "[1.0, 0.9]");
    let b = tiny_spec(&dir, "b.toml", "tiny", "[1.0, 0.8]");
    let (sa, sb) = (dir.join("a"), dir.join("b"));
    ok(sweep(
        a.to_str().unwrap(),
        &sa,
        &["--shard", "1/2", "--jobs", "2"],
    ));
    ok(sweep(
        b.to_str().unwrap(),
        &sb,
        &["--shard", "2/2", "--jobs", "2"],
    ));
    refused(
        plant(&[
            "sweep-merge",
            "--out",
            dir.join("m").to_str().unwrap(),
            sa.to_str().unwrap(),
            sb.to_str().unwrap(),
        ]),
        "shards of different specs do not merge",
    );
    // A directory that is no sweep's.
    refused(
        plant(&[
            "sweep-merge",
            "--out",
            dir.join("m").to_str().unwrap(),
            dir.to_str().unwrap(),
        ]),
        "not the directory of a plant sweep",
    );
}

#[test]
fn bad_sweep_arguments_and_specs_exit_2_naming_the_problem() {
    let dir = scratch("sweep-bad");
    let out = dir.join("o");
    refused(sweep("quick", &out, &["--shard", "0/2"]), "K must be 1 to N");
    refused(sweep("quick", &out, &["--shard", "3/2"]), "K must be 1 to N");
    refused(sweep("quick", &out, &["--shard", "1/0"]), "N must be");
    refused(sweep("quick", &out, &["--shard", "half"]), "needs K/N");
    refused(sweep("quick", &out, &["--jobs", "0"]), "--jobs");
    refused(sweep("nosuch", &out, &[]), "unknown spec 'nosuch'");
    let head =
        "name = \"b\"\ncontrollers = [\"smpc\", \"mbd\"]\nparams = [\"cs2\"]\ndisturbances = [\"none\"]\n";
    let cases = [
        ("empty-angles", format!("{head}[grid]\nangle_deg = []\nspeed = [0.5]\n"), "`grid.angle_deg` is an empty list"),
        ("fast", format!("{head}[grid]\nangle_deg = [30.0]\nspeed = [50.0]\n"), "`grid.speed[0]` = 50 is outside"),
        ("u-turn", format!("{head}[grid]\nangle_deg = [180.0]\nspeed = [0.5]\n"), "`grid.angle_deg[0]` = 180 is outside"),
        ("backwards", format!("{head}[grid]\nangle_deg = {{ from = 90.0, to = 30.0, step = 15.0 }}\nspeed = [0.5]\n"), "is below `from`"),
        ("zero-step", format!("{head}[grid]\nangle_deg = {{ from = 30.0, to = 90.0, step = 0.0 }}\nspeed = [0.5]\n"), "step` must be positive"),
        ("huge", format!("{head}[grid]\nangle_deg = {{ from = 1.0, to = 175.0, step = 0.001 }}\nspeed = [0.5]\n"), "more than 1000"),
        ("no-points", head.to_string(), "needs `[grid]` or `[random]`"),
        ("both", format!("{head}[grid]\nangle_deg = [30.0]\nspeed = [0.5]\n[random]\ndraws = 3\nseed = 1\nangle_deg = [15.0, 150.0]\nspeed = [0.3, 1.0]\n"), "not both"),
        ("controller", "name = \"b\"\ncontrollers = [\"pid\"]\nparams = [\"cs2\"]\ndisturbances = [\"none\"]\n[grid]\nangle_deg = [30.0]\nspeed = [0.5]\n".to_string(), "`controllers[0]` must be one of"),
        ("twice", "name = \"b\"\ncontrollers = [\"mbd\", \"mbd\"]\nparams = [\"cs2\"]\ndisturbances = [\"none\"]\n[grid]\nangle_deg = [30.0]\nspeed = [0.5]\n".to_string(), "names \"mbd\" twice"),
        ("no-seeds", "name = \"b\"\ncontrollers = [\"mbd\"]\nparams = [\"cs2\"]\ndisturbances = [\"dist1\"]\nseeds = []\n[grid]\nangle_deg = [30.0]\nspeed = [0.5]\n".to_string(), "`seeds` is an empty list"),
        ("disturbance", "name = \"b\"\ncontrollers = [\"mbd\"]\nparams = [\"cs2\"]\ndisturbances = [\"storm\"]\n[grid]\nangle_deg = [30.0]\nspeed = [0.5]\n".to_string(), "`disturbances[0]` must be one of none, dist1, dist2"),
        ("turns", format!("{head}turns = 0\n[grid]\nangle_deg = [30.0]\nspeed = [0.5]\n"), "`turns` must be 1 to 8"),
        ("unknown", format!("{head}angles = [30.0]\n[grid]\nangle_deg = [30.0]\nspeed = [0.5]\n"), "unknown field `angles`"),
        ("draws", format!("{head}[random]\ndraws = 0\nseed = 1\nangle_deg = [15.0, 150.0]\nspeed = [0.3, 1.0]\n"), "`random.draws` must be 1 to"),
        ("range", format!("{head}[random]\ndraws = 5\nseed = 1\nangle_deg = [150.0, 15.0]\nspeed = [0.3, 1.0]\n"), "the maximum is below the minimum"),
    ];
    for (name, text, needle) in cases {
        let f = dir.join(format!("{name}.toml"));
        std::fs::write(&f, text).unwrap();
        refused(sweep(f.to_str().unwrap(), &out, &[]), needle);
    }
    // Nothing ran: the output directory holds no rows.
    assert!(!out.join("cases.csv").exists());
}

#[test]
fn the_example_spec_of_the_docs_reads_as_documented() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/sweep-example.toml");
    let spec = Spec::load(path.to_str().unwrap()).unwrap();
    assert_eq!(spec.name, "example");
    assert_eq!(spec.turns, 3);
    assert_eq!(
        spec.points,
        Points::Grid {
            angles: vec![60.0, 90.0, 120.0],
            speeds: vec![0.5, 0.7, 0.9]
        }
    );
    // 9 points x (none + dist2 x 2 seeds) x 1 parameter set.
    let cases = spec.cases();
    assert_eq!(cases.len(), 27);
    assert!(cases.iter().enumerate().all(|(i, c)| c.id == i));
    // Every generated path has its turns at the case's angle, alternately to each side.
    for c in &cases {
        let w = &c.scenario(spec.turns).waypoints;
        assert_eq!(w.len(), spec.turns + 2);
        for (k, t) in w.windows(3).enumerate() {
            let a = (t[1][1] - t[0][1]).atan2(t[1][0] - t[0][0]);
            let b = (t[2][1] - t[1][1]).atan2(t[2][0] - t[1][0]);
            let turn = controller::real::wrap_angle(b - a).to_degrees();
            let side = if k % 2 == 0 { 1.0 } else { -1.0 };
            assert!(
                (turn - side * c.angle_deg).abs() < 0.01,
                "case {}: turn {k} is {turn}",
                c.id
            );
        }
    }
}

#[test]
fn random_draws_are_seeded_and_within_their_ranges() {
    let text = |seed: u64| {
        format!(
            "name = \"r\"\ncontrollers = [\"smpc\", \"mbd\"]\nparams = [\"cs2\"]\ndisturbances = [\"none\"]\n[random]\ndraws = 30\nseed = {seed}\nangle_deg = [15.0, 150.0]\nspeed = [0.3, 1.2]\n"
        )
    };
    let a = Spec::load_str(&text(7), "a").unwrap();
    assert_eq!(a, Spec::load_str(&text(7), "a").unwrap());
    assert_ne!(a.points, Spec::load_str(&text(8), "b").unwrap().points);
    assert_ne!(a.hash(), Spec::load_str(&text(8), "b").unwrap().hash());
    let Points::Random(p) = &a.points else {
        panic!("not random")
    };
    assert_eq!(p.len(), 30);
    assert!(p
        .iter()
        .all(|(a, u)| (15.0..=150.0).contains(a) && (0.3..=1.2).contains(u)));
}

/// A `quick` sweep on one thread into `out`, returned still running once `rows` runs have
/// finished (counted in its in-progress copy, cases.unordered.csv).
fn quick_sweep_until_rows(out: &Path, rows: usize) -> std::process::Child {
    let mut child = Command::new(plant_bin())
        .args([
            "sweep",
            "--spec",
            "quick",
            "--out",
            out.to_str().unwrap(),
            "--jobs",
            "1",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let partial = out.join("cases.unordered.csv");
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(&partial).map_or(0, |s| s.lines().count()) < rows + 1 {
        assert!(t0.elapsed().as_secs() < 300, "no rows after 300 s");
        assert!(
            child.try_wait().unwrap().is_none(),
            "the sweep ended before it was stopped"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child
}

/// Ctrl-C during a sweep: exit 130, the finished rows in cases.csv (a subset of the whole
/// sweep's, row for row), what is missing named, and a manifest that a merge refuses.
#[test]
fn sigint_stops_a_sweep_keeping_its_finished_rows() {
    let dir = scratch("sweep-sigint");
    let out = dir.join("o");
    // Two finished runs in the in-progress copy.
    let child = quick_sweep_until_rows(&out, 2);
    tests::hil::signal(&child, "INT");
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    let csv = String::from_utf8(read(&out.join("cases.csv"))).unwrap();
    let rows = csv.lines().count() - 1;
    assert!((2..48).contains(&rows), "{rows} rows");
    let missing = String::from_utf8(read(&out.join("missing.txt"))).unwrap();
    assert_eq!(
        missing.lines().filter(|l| l.starts_with("case ")).count(),
        48 - rows
    );
    let manifest = String::from_utf8(read(&out.join("manifest.json"))).unwrap();
    assert!(manifest.contains("\"complete\": false"));
    assert!(!out.join("report.md").exists(), "no report of half a sweep");
    // The rows that finished are the whole sweep's rows.
    let whole = dir.join("whole");
    ok(sweep("quick", &whole, &["--jobs", "2"]));
    let all = String::from_utf8(read(&whole.join("cases.csv"))).unwrap();
    for line in csv.lines() {
        assert!(
            all.lines().any(|l| l == line),
            "a stopped sweep's row differs: {line}"
        );
    }
    refused(
        plant(&[
            "sweep-merge",
            "--out",
            dir.join("m").to_str().unwrap(),
            out.to_str().unwrap(),
        ]),
        "unfinished",
    );
    // Run again into the same directory: the finished rows are kept, not run again (a
    // reviewer found them deleted first), and the result is the whole sweep's, byte for
    // byte.
    let o = ok(sweep("quick", &out, &["--jobs", "2"]));
    assert!(
        stderr(&o).contains(&format!("{rows} of 48 runs kept")),
        "{}",
        stderr(&o)
    );
    assert_eq!(read(&out.join("cases.csv")), read(&whole.join("cases.csv")));
    assert!(!out.join("missing.txt").exists());
}

/// A sweep killed -9 leaves its streamed rows and an incomplete manifest; the next run into
/// the directory keeps those rows (a line cut by the kill is dropped) and ends with the
/// whole sweep's cases.csv.
#[test]
fn a_killed_sweep_run_again_keeps_its_streamed_rows() {
    let dir = scratch("sweep-kill9");
    let out = dir.join("o");
    let mut child = quick_sweep_until_rows(&out, 3);
    let partial = out.join("cases.unordered.csv");
    child.kill().unwrap();
    child.wait().unwrap();
    let streamed = std::fs::read_to_string(&partial).unwrap().lines().count() - 1;
    assert!(
        out.join("manifest.json").exists(),
        "an incomplete manifest from the start"
    );
    // A cut line at the end, as a kill in the middle of a write leaves it.
    let mut text = std::fs::read_to_string(&partial).unwrap();
    text.push_str("7,smpc,90,0.4");
    std::fs::write(&partial, text).unwrap();
    let o = ok(sweep("quick", &out, &["--jobs", "2"]));
    assert!(
        stderr(&o).contains(&format!("{streamed} of 48 runs kept")),
        "{}",
        stderr(&o)
    );
    let whole = dir.join("whole");
    ok(sweep("quick", &whole, &["--jobs", "2"]));
    assert_eq!(read(&out.join("cases.csv")), read(&whole.join("cases.csv")));
}

/// Changes the `ticks` cell (column 12) of the first data row of the CSV file `path`:
/// a value a user could edit by hand, the row still whole and of the right width.
fn tamper_first_row(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut cells: Vec<String> = lines[1].split(',').map(String::from).collect();
    let ticks: u64 = cells[11].parse().expect("ticks is a number");
    cells[11] = (ticks + 1).to_string();
    lines[1] = cells.join(",");
    std::fs::write(path, lines.join("\n") + "\n").unwrap();
    format!("{},{}", cells[0], cells[1])
}

/// A resumed sweep checks the rows it keeps (was: a value changed by hand in
/// cases.unordered.csv after a kill -9 was kept, and the cases.csv it wrote differed from an
/// uninterrupted sweep's under a hash that covered it): a streamed row carries a check of
/// its own, a row that fails it runs again; the cases.csv kept after a stop is checked
/// against its manifest's hash, and none of its rows is kept when it fails. Either way the
/// result is the uninterrupted sweep's, byte for byte.
#[test]
fn a_resumed_sweep_runs_again_the_rows_that_fail_their_check() {
    let dir = scratch("sweep-tampered");
    let whole = dir.join("whole");
    ok(sweep("quick", &whole, &["--jobs", "2"]));
    // kill -9, one value changed in the streamed rows.
    let out = dir.join("killed");
    let mut child = quick_sweep_until_rows(&out, 3);
    child.kill().unwrap();
    child.wait().unwrap();
    let partial = out.join("cases.unordered.csv");
    let streamed = std::fs::read_to_string(&partial).unwrap().lines().count() - 1;
    let run = tamper_first_row(&partial);
    let o = ok(sweep("quick", &out, &["--jobs", "2"]));
    let says = stderr(&o);
    assert!(
        says.contains(&format!("{} of 48 runs kept", streamed - 1)),
        "{run} changed: {says}"
    );
    assert!(says.contains("1 kept row failed its check"), "{says}");
    assert_eq!(read(&out.join("cases.csv")), read(&whole.join("cases.csv")));
    // SIGINT, one value changed in the cases.csv it wrote.
    let out = dir.join("stopped");
    let child = quick_sweep_until_rows(&out, 2);
    tests::hil::signal(&child, "INT");
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    tamper_first_row(&out.join("cases.csv"));
    let o = ok(sweep("quick", &out, &["--jobs", "2"]));
    let says = stderr(&o);
    assert!(!says.contains("runs kept"), "{says}");
    assert!(says.contains("cases.csv does not match its manifest"), "{says}");
    assert_eq!(read(&out.join("cases.csv")), read(&whole.join("cases.csv")));
}
