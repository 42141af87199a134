//! `plant sweep` and `plant sweep-merge`: every controller over a map of generated cases
//! (turn angle x commanded speed x parameter set x disturbance and seed), on a thread pool
//! of `--jobs` threads, or in `--shard K/N` slices on several machines merged afterwards.
//!
//! - [`spec`]: the axes and the controllers (built-ins `quick`, `default` and `coupled`, or a file);
//! - [`cases`]: a case's generated scenario, its run, its row of cases.csv;
//! - [`report`]: report.md, the study's answer in numbers;
//! - [`figures`]: the heatmaps of each controller's dip and overshoot relative to SMPC,
//!   and the map of the cases where a controller loses the path.
//!
//! cases.csv depends on the spec and the build only: the rows are in the spec's order
//! (case, then the spec's controller order) whatever the thread that ran them, and a merge
//! of the shards writes exactly the file one unsharded run writes; report.md and the
//! figures are drawn from cases.csv as written, so they are identical too.

pub mod figures;
pub mod report;

pub use plant_sim::sweep::{cases, spec, Controller};

use crate::progress::progress_bar;
use cases::{header, row_ok, run_case, Record};
use plant_sim::output::{claim_dir, remove_owned};
use plant_sim::stop::{signal_name, Stop};
use plant_sim::PlantError;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use spec::{Case, Spec};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The controller the relative figures compare every other one against.
pub const REFERENCE: &str = "smpc";

/// The files a sweep writes into its directory (the figures come from [`figures::all_files`]).
pub const CASES: &str = "cases.csv";
pub const REPORT: &str = "report.md";
pub const MANIFEST: &str = "manifest.json";
/// Written only when a stop request ended the sweep: the (case, controller) runs missing.
pub const MISSING: &str = "missing.txt";
/// The rows as they finish (in completion order), while the sweep runs; removed once
/// cases.csv is written. What a killed sweep leaves.
pub const UNORDERED: &str = "cases.unordered.csv";

/// The K-th of N disjoint slices of a sweep: the cases whose index is K - 1 modulo N (so
/// that each slice has its share of slow, low-speed cases).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub k: usize,
    pub n: usize,
}

/// The most shards a sweep may be cut into.
pub const MAX_SHARDS: usize = 100_000;

impl Shard {
    /// The whole sweep.
    pub const ALL: Shard = Shard { k: 1, n: 1 };

    /// "K/N" with 1 <= K <= N <= [`MAX_SHARDS`].
    pub fn parse(s: &str) -> Result<Self, PlantError> {
        let bad = |why: &str| PlantError::usage(format!("--shard {s}: {why}"));
        let (k, n) = s.split_once('/').ok_or_else(|| bad("needs K/N, as 1/4"))?;
        let k: usize = k.trim().parse().map_err(|_| bad("K is not a whole number"))?;
        let n: usize = n.trim().parse().map_err(|_| bad("N is not a whole number"))?;
        if n == 0 || n > MAX_SHARDS {
            return Err(bad(&format!("N must be 1 to {MAX_SHARDS}")));
        }
        if k == 0 || k > n {
            return Err(bad(&format!("K must be 1 to N = {n} (slices count from 1)")));
        }
        Ok(Shard { k, n })
    }

    /// Whether case `id` is in this slice.
    pub fn holds(self, id: usize) -> bool {
        id % self.n == self.k - 1
    }
}

/// manifest.json: what a sweep directory holds, so that sweep-merge can check its shards.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub spec_name: String,
    /// [`Spec::hash`] of `spec`.
    pub spec_hash: String,
    /// The spec as TOML, every default written out.
    pub spec: String,
    pub shard: Shard,
    /// Cases of the whole spec, and of this slice.
    pub cases_total: usize,
    pub cases_in_shard: usize,
    pub controllers: Vec<String>,
    /// Rows of cases.csv, and whether that is every (case, controller) of the slice.
    pub rows: usize,
    pub complete: bool,
    /// 64-bit FNV-1a of cases.csv, hex: a merge takes no shard whose rows were changed.
    pub cases_hash: String,
    /// The plant package version and a fingerprint of the binary that ran the sweep.
    pub version: String,
    pub build: String,
}

/// The fingerprint of the running binary: 64-bit FNV-1a of its bytes (two builds of one
/// source may still differ in a last bit of a result; a merge takes shards of one build).
fn build_id() -> String {
    std::env::current_exe()
        .and_then(std::fs::read)
        .map(|b| format!("{:016x}", spec::fnv1a(&b)))
        .unwrap_or_else(|_| "unknown".into())
}

/// What a sweep did.
pub struct Outcome {
    pub rows: usize,
    pub expected: usize,
    /// Rows whose run did not end `ok` (refused, failed, panicked).
    pub not_ok: usize,
    /// Files written besides cases.csv and the manifest.
    pub written: Vec<PathBuf>,
    pub stopped: Option<i32>,
}

/// The column a row of cases.unordered.csv carries after the row's own: its check
/// ([`row_check`]).
pub const ROW_CHECK: &str = "row_check";

/// The check of a streamed row: 64-bit FNV-1a, hex, of the spec's hash, the build and the
/// row's cells, each ended by a unit separator (0x1f, which no cell holds). A row changed
/// after it was written (a value edited by hand, a disk that lost a byte) fails it, and so
/// does a row of another spec or build; the whole cases.csv has the manifest's hash instead.
pub fn row_check(spec_hash: &str, build: &str, row: &[String]) -> String {
    let mut bytes = Vec::new();
    for cell in [spec_hash, build]
        .into_iter()
        .chain(row.iter().map(String::as_str))
    {
        bytes.extend_from_slice(cell.as_bytes());
        bytes.push(0x1f);
    }
    format!("{:016x}", spec::fnv1a(&bytes))
}

/// What an unfinished earlier run in the directory left that is kept.
struct Earlier {
    /// The row of each run, by the index of the run, if kept (empty: no earlier run).
    rows: Vec<Option<Vec<String>>>,
    /// Streamed rows that failed their check (they run again).
    failed_check: usize,
    /// The earlier run's cases.csv did not match its manifest's hash (none of its rows is
    /// kept).
    cases_changed: bool,
}

/// The rows of `runs` that an unfinished earlier run of the same spec, slice and build left
/// in `out` (its cases.csv after a stop, if it matches the manifest's hash; or the streamed
/// cases.unordered.csv after a kill, each row with its own check), by the index of their
/// run. A row is taken only whole (a line cut by a kill is dropped), with its case's
/// conditions, and once.
fn earlier_rows(out: &Path, spec: &Spec, shard: Shard, build: &str, runs: &[(Case, Controller)]) -> Earlier {
    let mut earlier = Earlier {
        rows: Vec::new(),
        failed_check: 0,
        cases_changed: false,
    };
    let Ok(m) = read_manifest(out) else {
        return earlier;
    };
    let spec_hash = spec.hash();
    if m.complete
        || m.spec_hash != spec_hash
        || m.spec != spec.canonical
        || m.shard != shard
        || m.build != build
    {
        return earlier;
    }
    let width = header(spec.turns).len();
    let index: std::collections::HashMap<(usize, &str), usize> = runs
        .iter()
        .enumerate()
        .map(|(i, (c, ctl))| ((c.id, ctl.name()), i))
        .collect();
    earlier.rows = vec![None; runs.len()];
    for file in [CASES, UNORDERED] {
        let Ok(text) = std::fs::read_to_string(out.join(file)) else {
            continue;
        };
        let streamed = file == UNORDERED;
        if !streamed && format!("{:016x}", spec::fnv1a(text.as_bytes())) != m.cases_hash {
            earlier.cases_changed = true;
            continue;
        }
        // Whole lines only: the last one of a killed run may be cut.
        let whole = match text.rfind('\n') {
            Some(i) => &text[..=i],
            None => continue,
        };
        let mut r = csv::ReaderBuilder::new()
            .flexible(true)
            .from_reader(whole.as_bytes());
        for rec in r.records().flatten() {
            let mut row: Vec<String> = rec.iter().map(String::from).collect();
            if row.len() != width + usize::from(streamed) {
                continue;
            }
            if streamed {
                let check = row.pop().unwrap_or_default();
                if check != row_check(&spec_hash, build, &row) {
                    earlier.failed_check += 1;
                    continue;
                }
            }
            let key = row
                .first()
                .and_then(|id| id.parse::<usize>().ok())
                .zip(row.get(1));
            let found = key
                .and_then(|(id, ctl)| index.get(&(id, ctl.as_str())).copied())
                .filter(|&i| cases::row_has_conditions(row.iter().map(String::as_str), &runs[i].0));
            if let Some(i) = found {
                if earlier.rows[i].is_none() {
                    earlier.rows[i] = Some(row);
                }
            }
        }
    }
    earlier
}

/// The files of a sweep directory, removed before a sweep or merge writes there.
fn owned_files() -> Vec<String> {
    let mut v: Vec<String> = [CASES, REPORT, MANIFEST, MISSING, UNORDERED]
        .map(String::from)
        .to_vec();
    v.extend(figures::all_files());
    v
}

fn write(path: &Path, text: &str) -> Result<(), PlantError> {
    std::fs::write(path, text).map_err(|e| PlantError::run(format!("cannot write {}: {e}", path.display())))
}

/// Writes `rows` as cases.csv (through a temporary file, renamed: a reader never sees half
/// of it); returns its [`spec::fnv1a`] in hex, the manifest's `cases_hash`.
fn write_cases(dir: &Path, turns: usize, rows: &[Vec<String>]) -> Result<String, PlantError> {
    let tmp = dir.join(format!("{CASES}.tmp"));
    let err = |e: &dyn std::fmt::Display| PlantError::run(format!("cannot write {}: {e}", tmp.display()));
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header(turns)).map_err(|e| err(&e))?;
    for r in rows {
        w.write_record(r).map_err(|e| err(&e))?;
    }
    let bytes = w.into_inner().map_err(|e| err(&e))?;
    std::fs::write(&tmp, &bytes).map_err(|e| err(&e))?;
    std::fs::rename(&tmp, dir.join(CASES)).map_err(|e| err(&e))?;
    Ok(format!("{:016x}", spec::fnv1a(&bytes)))
}

fn manifest(
    spec: &Spec,
    shard: Shard,
    in_shard: usize,
    rows: usize,
    complete: bool,
    cases_hash: String,
) -> Manifest {
    Manifest {
        spec_name: spec.name.clone(),
        spec_hash: spec.hash(),
        spec: spec.canonical.clone(),
        shard,
        cases_total: spec.cases().len(),
        cases_in_shard: in_shard,
        controllers: spec.controllers.iter().map(|c| c.name().to_string()).collect(),
        rows,
        complete,
        cases_hash,
        version: env!("CARGO_PKG_VERSION").into(),
        build: build_id(),
    }
}

fn write_manifest(dir: &Path, m: &Manifest) -> Result<(), PlantError> {
    let text = serde_json::to_string_pretty(m).map_err(|e| PlantError::run(format!("manifest: {e}")))?;
    write(&dir.join(MANIFEST), &(text + "\n"))
}

/// Runs the slice `shard` of `spec` on `jobs` threads into `out`: cases.csv and the
/// manifest, and for the whole sweep (1/1) report.md and the figures. A stop request
/// (SIGINT/SIGTERM) lets the running cases stop at their next tick, starts no new one, and
/// writes the finished rows with missing.txt.
pub fn run(
    spec: &Spec,
    out: &Path,
    shard: Shard,
    jobs: usize,
    stop: &dyn Stop,
) -> Result<Outcome, PlantError> {
    let _lock = claim_dir(out)?;
    let cases: Vec<Case> = spec.cases().into_iter().filter(|c| shard.holds(c.id)).collect();
    let runs: Vec<(Case, Controller)> = cases
        .iter()
        .flat_map(|c| spec.controllers.iter().map(move |m| (*c, *m)))
        .collect();
    // The rows an interrupted (or killed) run of the same spec, slice and build left here
    // are kept and not run again: read before the directory is cleared.
    let build = build_id();
    let spec_hash = spec.hash();
    let earlier = earlier_rows(out, spec, shard, &build, &runs);
    let done = earlier.rows;
    let owned = owned_files();
    remove_owned(out, &owned.iter().map(String::as_str).collect::<Vec<_>>())?;
    // A manifest from the start (incomplete until the end), so that a run killed -9 leaves
    // a directory the next run can tell is its own.
    write_manifest(out, &manifest(spec, shard, cases.len(), 0, false, String::new()))?;
    if earlier.cases_changed {
        eprintln!(
            "plant sweep: {} does not match its manifest's hash (changed since the sweep wrote it): none of its rows is kept",
            out.join(CASES).display()
        );
    }
    let kept = done.iter().filter(|d| d.is_some()).count();
    if kept > 0 || earlier.failed_check > 0 {
        let failed = match earlier.failed_check {
            0 => String::new(),
            1 => "; 1 kept row failed its check and runs again".into(),
            n => format!("; {n} kept rows failed their check and run again"),
        };
        eprintln!(
            "plant sweep: {kept} of {} runs kept from an earlier, unfinished run into {}{failed}",
            runs.len(),
            out.display()
        );
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| PlantError::run(format!("cannot start {jobs} threads: {e}")))?;
    let unordered_path = out.join(UNORDERED);
    let unordered = csv::Writer::from_path(&unordered_path)
        .map_err(|e| PlantError::run(format!("cannot write {}: {e}", unordered_path.display())))?;
    let unordered = Mutex::new(unordered);
    // Each streamed row with its check: a kept row is one this build wrote for this spec.
    let streamed = |row: &[String]| {
        let mut r = row.to_vec();
        r.push(row_check(&spec_hash, &build, row));
        r
    };
    if let Ok(mut w) = unordered.lock() {
        let mut h = header(spec.turns);
        h.push(ROW_CHECK.into());
        let _ = w.write_record(h);
        for row in done.iter().flatten() {
            let _ = w.write_record(streamed(row));
        }
        let _ = w.flush();
    }
    let bar = progress_bar(runs.len() as u64, "runs");
    bar.set_message(format!("{} on {jobs} thread(s)", spec.name));
    let rows: Vec<Option<Vec<String>>> = pool.install(|| {
        runs.par_iter()
            .enumerate()
            .map(|(i, (case, controller))| {
                if let Some(Some(row)) = done.get(i) {
                    bar.inc(1);
                    return Some(row.clone());
                }
                if stop.requested().is_some() {
                    return None;
                }
                let row = run_case(spec, case, *controller, stop)?;
                if let Ok(mut w) = unordered.lock() {
                    // Best effort: the file is a safety copy for a killed sweep; cases.csv
                    // is written from memory.
                    let _ = w
                        .write_record(streamed(&row))
                        .and_then(|_| w.flush().map_err(csv::Error::from));
                }
                bar.inc(1);
                Some(row)
            })
            .collect()
    });
    bar.finish_and_clear();
    drop(unordered);
    let missing: Vec<String> = runs
        .iter()
        .zip(&rows)
        .filter(|(_, r)| r.is_none())
        .map(|((c, m), _)| format!("case {} {}", c.id, m.name()))
        .collect();
    let rows: Vec<Vec<String>> = rows.into_iter().flatten().collect();
    let cases_hash = write_cases(out, spec.turns, &rows)?;
    let _ = std::fs::remove_file(&unordered_path);
    let complete = missing.is_empty();
    write_manifest(
        out,
        &manifest(spec, shard, cases.len(), rows.len(), complete, cases_hash),
    )?;
    let not_ok = rows.iter().filter(|r| !row_ok(r)).count();
    let mut written = Vec::new();
    if let Some(sig) = stop.requested() {
        let note = format!(
            "# {}: the sweep stopped with {} of {} runs done; these did not run or did not finish:\n{}\n",
            signal_name(sig),
            rows.len(),
            runs.len(),
            missing.join("\n")
        );
        write(&out.join(MISSING), &note)?;
        return Ok(Outcome {
            rows: rows.len(),
            expected: runs.len(),
            not_ok,
            written: vec![out.join(MISSING)],
            stopped: Some(sig),
        });
    }
    if shard == Shard::ALL {
        written = write_study(spec, out)?;
    }
    Ok(Outcome {
        rows: rows.len(),
        expected: runs.len(),
        not_ok,
        written,
        stopped: None,
    })
}

/// Reads a sweep directory's cases.csv: its header and its rows.
fn read_cases(dir: &Path) -> Result<(csv::StringRecord, Vec<csv::StringRecord>), PlantError> {
    let path = dir.join(CASES);
    let bad = |e: &dyn std::fmt::Display| PlantError::usage(format!("{}: {e}", path.display()));
    let mut r = csv::Reader::from_path(&path).map_err(|e| bad(&e))?;
    let h = r.headers().map_err(|e| bad(&e))?.clone();
    let rows = r.records().collect::<Result<Vec<_>, _>>().map_err(|e| bad(&e))?;
    Ok((h, rows))
}

/// report.md and the figures of a whole sweep, from its cases.csv as written.
fn write_study(spec: &Spec, out: &Path) -> Result<Vec<PathBuf>, PlantError> {
    let (h, raw) = read_cases(out)?;
    let records = raw
        .iter()
        .enumerate()
        .map(|(i, r)| Record::read(&h, r, i + 1))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| PlantError::run(format!("{}: {e}", out.join(CASES).display())))?;
    let mut files = figures::write(spec, &records, out)?;
    let text = report::markdown(spec, &records, &files);
    write(&out.join(REPORT), &text)?;
    files.insert(0, out.join(REPORT));
    Ok(files)
}

fn read_manifest(dir: &Path) -> Result<Manifest, PlantError> {
    let path = dir.join(MANIFEST);
    let text = std::fs::read_to_string(&path).map_err(|e| {
        PlantError::usage(format!(
            "{}: {e} (not the directory of a plant sweep?)",
            path.display()
        ))
    })?;
    serde_json::from_str(&text).map_err(|e| PlantError::usage(format!("{}: {e}", path.display())))
}

/// Merges the shard directories `shards` of one sweep into `out`: exactly the cases.csv of
/// the unsharded sweep, its manifest, report.md and figures. Refused (exit 2): shards of
/// different specs or builds, unfinished shards, a slice twice or missing, rows that do not
/// belong to their slice.
pub fn merge(out: &Path, shards: &[PathBuf]) -> Result<Outcome, PlantError> {
    if shards.is_empty() {
        return Err(PlantError::usage("sweep-merge needs the shard directories"));
    }
    let manifests = shards
        .iter()
        .map(|d| read_manifest(d))
        .collect::<Result<Vec<_>, _>>()?;
    let first = &manifests[0];
    let spec = Spec::load_str(&first.spec, &format!("{}", shards[0].join(MANIFEST).display()))?;
    if spec.hash() != first.spec_hash {
        return Err(PlantError::usage(format!(
            "{}: the spec does not match its hash (edited by hand?)",
            shards[0].join(MANIFEST).display()
        )));
    }
    let n = first.shard.n;
    // The manifest is a file a user can edit: its N goes through the same bounds as
    // `--shard` before anything is sized by it (N = 2^62 panicked, 1e9 exhausted memory).
    if n == 0 || n > MAX_SHARDS {
        return Err(PlantError::usage(format!(
            "{}: shard N = {n} is outside 1 to {MAX_SHARDS} (edited by hand?)",
            shards[0].join(MANIFEST).display()
        )));
    }
    let mut seen = vec![None::<&Path>; n];
    for (dir, m) in shards.iter().zip(&manifests) {
        let d = dir.display();
        if m.spec_hash != first.spec_hash || m.spec != first.spec {
            return Err(PlantError::usage(format!(
                "{d} is a shard of spec {} ({}), {} of spec {} ({}): shards of different specs do not merge",
                m.spec_name,
                m.spec_hash,
                shards[0].display(),
                first.spec_name,
                first.spec_hash
            )));
        }
        if m.version != first.version || m.build != first.build {
            return Err(PlantError::usage(format!(
                "{d} was run by plant {} build {}, {} by plant {} build {}: run every shard with the same binary",
                m.version,
                m.build,
                shards[0].display(),
                first.version,
                first.build
            )));
        }
        if m.shard.n != n {
            return Err(PlantError::usage(format!(
                "{d} is slice {}/{}, {} is slice {}/{n}: the slices overlap",
                m.shard.k,
                m.shard.n,
                shards[0].display(),
                first.shard.k
            )));
        }
        if !m.complete {
            return Err(PlantError::usage(format!(
                "{d} (slice {}/{n}) is unfinished: {} of its runs are in it (see {}); run that slice again",
                m.shard.k,
                m.rows,
                dir.join(MISSING).display()
            )));
        }
        let slot = m.shard.k.checked_sub(1).and_then(|i| seen.get_mut(i));
        match slot {
            Some(Some(other)) => {
                return Err(PlantError::usage(format!(
                    "{d} and {} are both slice {}/{n}",
                    other.display(),
                    m.shard.k
                )))
            }
            Some(s) => *s = Some(dir.as_path()),
            None => {
                return Err(PlantError::usage(format!(
                    "{d}: slice {}/{n} is not a slice",
                    m.shard.k
                )))
            }
        }
    }
    let absent: Vec<String> = (1..=n)
        .filter(|k| seen[k - 1].is_none())
        .map(|k| format!("{k}/{n}"))
        .collect();
    if !absent.is_empty() {
        return Err(PlantError::usage(format!(
            "slice(s) {} missing: a merge needs every slice of the sweep",
            absent.join(", ")
        )));
    }
    let out_abs = out.canonicalize().ok();
    if shards
        .iter()
        .any(|d| d.canonicalize().ok().is_some_and(|d| Some(d) == out_abs))
    {
        return Err(PlantError::usage(format!(
            "--out {} is one of the shard directories: merge into a directory of its own",
            out.display()
        )));
    }
    // Every row in its place: (case, controller index) -> row.
    let all = spec.cases();
    let controllers: Vec<&str> = spec.controllers.iter().map(|c| c.name()).collect();
    let mut slots: Vec<Option<csv::StringRecord>> = vec![None; all.len() * controllers.len()];
    let want = csv::StringRecord::from(header(spec.turns));
    for (dir, m) in shards.iter().zip(&manifests) {
        let d = dir.join(CASES);
        let bytes = std::fs::read(&d).map_err(|e| PlantError::usage(format!("{}: {e}", d.display())))?;
        if format!("{:016x}", spec::fnv1a(&bytes)) != m.cases_hash {
            return Err(PlantError::usage(format!(
                "{}: not the cases.csv its manifest names (changed after the sweep wrote it)",
                d.display()
            )));
        }
        let (h, rows) = read_cases(dir)?;
        if h != want {
            return Err(PlantError::usage(format!(
                "{}: not the header of this spec's cases.csv",
                d.display()
            )));
        }
        for (i, r) in rows.into_iter().enumerate() {
            let line = i + 2;
            let case: usize = r
                .get(0)
                .and_then(|c| c.parse().ok())
                .filter(|c| *c < all.len())
                .ok_or_else(|| {
                    PlantError::usage(format!("{} line {line}: not a case of this spec", d.display()))
                })?;
            let ctl = r
                .get(1)
                .and_then(|c| controllers.iter().position(|n| *n == c))
                .ok_or_else(|| {
                    PlantError::usage(format!(
                        "{} line {line}: not a controller of this spec",
                        d.display()
                    ))
                })?;
            if !m.shard.holds(case) {
                return Err(PlantError::usage(format!(
                    "{} line {line}: case {case} is not in slice {}/{n}",
                    d.display(),
                    m.shard.k
                )));
            }
            if !cases::row_has_conditions(r.iter(), &all[case]) {
                return Err(PlantError::usage(format!(
                    "{} line {line}: the conditions of case {case} are not the spec's ({})",
                    d.display(),
                    cases::conditions(&all[case]).join(",")
                )));
            }
            let slot = &mut slots[case * controllers.len() + ctl];
            if slot.is_some() {
                return Err(PlantError::usage(format!(
                    "{} line {line}: case {case} {} twice",
                    d.display(),
                    controllers[ctl]
                )));
            }
            *slot = Some(r);
        }
    }
    let lacking: Vec<String> = slots
        .iter()
        .enumerate()
        .filter(|(_, s)| s.is_none())
        .map(|(i, _)| {
            format!(
                "case {} {}",
                i / controllers.len(),
                controllers[i % controllers.len()]
            )
        })
        .collect();
    if !lacking.is_empty() {
        return Err(PlantError::usage(format!(
            "{} run(s) missing from the shards: {}",
            lacking.len(),
            lacking.iter().take(10).cloned().collect::<Vec<_>>().join(", ")
        )));
    }
    let rows: Vec<Vec<String>> = slots
        .into_iter()
        .flatten()
        .map(|r| r.iter().map(String::from).collect())
        .collect();
    let _lock = claim_dir(out)?;
    let owned = owned_files();
    remove_owned(out, &owned.iter().map(String::as_str).collect::<Vec<_>>())?;
    let cases_hash = write_cases(out, spec.turns, &rows)?;
    write_manifest(
        out,
        &manifest(&spec, Shard::ALL, all.len(), rows.len(), true, cases_hash),
    )?;
    let not_ok = rows.iter().filter(|r| !row_ok(r)).count();
    let written = write_study(&spec, out)?;
    Ok(Outcome {
        rows: rows.len(),
        expected: rows.len(),
        not_ok,
        written,
        stopped: None,
    })
}
