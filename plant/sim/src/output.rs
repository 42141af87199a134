//! The files of a run: trajectory.csv and summary.json (docs/formats.md).

use crate::error::PlantError;
use serde::Serialize;
use std::path::Path;

/// Writes summary.json (pretty, keys in the order docs/formats.md lists them): a run's
/// [`Summary`](crate::metrics::Summary), or a tool's summary that holds it.
pub fn write_summary<S: Serialize + ?Sized>(path: &Path, summary: &S) -> Result<(), PlantError> {
    let text = serde_json::to_string_pretty(summary)
        .map_err(|e| PlantError::run(format!("cannot encode the summary: {e}")))?;
    std::fs::write(path, text + "\n")
        .map_err(|e| PlantError::run(format!("cannot write {}: {e}", path.display())))
}

/// Creates the output directory.
pub fn ensure_dir(dir: &Path) -> Result<(), PlantError> {
    std::fs::create_dir_all(dir).map_err(|e| {
        PlantError::usage(format!(
            "cannot create the output directory {}: {e}",
            dir.display()
        ))
    })
}

/// Removes the files named `files` from `dir` where they exist: the files a command writes,
/// so that none of an earlier run's is left beside this run's (other files stay).
pub fn remove_owned(dir: &Path, files: &[&str]) -> Result<(), PlantError> {
    for f in files {
        let p = dir.join(f);
        match std::fs::remove_file(&p) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => {
                return Err(PlantError::usage(format!(
                    "cannot remove {} of an earlier run: {e}",
                    p.display()
                )))
            }
        }
    }
    Ok(())
}

/// An output directory this process writes into, locked against other runs until dropped
/// (two runs into one directory would leave one's trajectory beside the other's summary).
#[derive(Debug)]
pub struct DirLock {
    _file: std::fs::File,
}

/// The lock file in an output directory (it holds the pid of the run that writes there).
pub const LOCK_FILE: &str = ".plant-lock";

/// Creates `dir` if needed and claims it for this run: a second run into the same directory
/// is refused (exit 2) naming the pid of the run that writes there. The lock is the
/// operating system's (flock), so a killed run's lock is gone with it.
pub fn claim_dir(dir: &Path) -> Result<DirLock, PlantError> {
    use std::io::{Read, Seek, Write};
    ensure_dir(dir)?;
    let path = dir.join(LOCK_FILE);
    let mut file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(|e| PlantError::usage(format!("cannot create {}: {e}", path.display())))?;
    match file.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let mut pid = String::new();
            let _ = file.read_to_string(&mut pid);
            return Err(PlantError::usage(format!(
                "output directory {} is in use by another run (pid {}); give this one another --out",
                dir.display(),
                pid.trim()
            )));
        }
        Err(std::fs::TryLockError::Error(e)) => {
            return Err(PlantError::usage(format!("cannot lock {}: {e}", path.display())))
        }
    }
    let _ = file.set_len(0);
    let _ = file.rewind();
    let _ = write!(file, "{}", std::process::id());
    Ok(DirLock { _file: file })
}

/// Writes summary.json with the verdicts of the scenario's expectations (`verdicts`, after
/// the summary's own fields; none without `[[expect]]`), judged by the plant from `rows`, the
/// faults applied and the summary itself, and the digest of `trajectory` where it was
/// written. The verdicts, for the caller's exit code and reports.
pub fn write_judged_summary<S: Serialize + ?Sized>(
    path: &Path,
    summary: &S,
    scenario: &crate::Scenario,
    rows: &[crate::stepping::Row],
    faults: &[crate::faults::Applied],
    controller: &str,
    trajectory: Option<&Path>,
) -> Result<Vec<crate::expect::Verdict>, PlantError> {
    if scenario.expect.is_empty() {
        write_summary(path, summary)?;
        return Ok(Vec::new());
    }
    let value = serde_json::to_value(summary)
        .map_err(|e| PlantError::run(format!("cannot encode the summary: {e}")))?;
    let digest = match trajectory {
        Some(p) if p.is_file() => {
            Some(crate::expect::digest(&std::fs::read(p).map_err(|e| {
                PlantError::run(format!("cannot read {}: {e}", p.display()))
            })?))
        }
        _ => None,
    };
    let verdicts = crate::expect::judge(&crate::expect::Evidence {
        scenario,
        rows,
        summary: &value,
        faults,
        controller,
        digest: digest.as_deref(),
    });
    // The summary's own fields in their order, then the verdicts.
    #[derive(Serialize)]
    struct Judged<'a, S: Serialize + ?Sized> {
        #[serde(flatten)]
        summary: &'a S,
        verdicts: &'a [crate::expect::Verdict],
    }
    write_summary(
        path,
        &Judged {
            summary,
            verdicts: &verdicts,
        },
    )?;
    Ok(verdicts)
}

/// An exit-1 error naming the failed expectations, if any failed.
pub fn verdicts_failed(verdicts: &[crate::expect::Verdict], out: &Path) -> Result<(), PlantError> {
    let failed: Vec<String> = verdicts
        .iter()
        .filter(|v| !v.pass)
        .map(|v| {
            format!(
                "expect[{}] {}: {}",
                v.index,
                v.name,
                v.why.as_deref().unwrap_or("failed")
            )
        })
        .collect();
    if failed.is_empty() {
        Ok(())
    } else {
        Err(PlantError::run(format!(
            "{} of {} expectation(s) failed ({} has them): {}",
            failed.len(),
            verdicts.len(),
            out.join("summary.json").display(),
            failed.join("; ")
        )))
    }
}
