//! The .fmu archive: a zip file (FMI 3.0 standard, section 2.5). modelDescription.xml is
//! read from it in memory; the platform's binary and the resources are unpacked into a
//! directory of this process's own, removed when the FMU is dropped.

use crate::FmuError;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

/// The most modelDescription.xml may hold (a description is kilobytes; an FMU with ten
/// thousand variables is a few megabytes).
const MAX_DESCRIPTION: u64 = 64 << 20;

/// The most the unpacked entries may hold together (a zip bomb stops here, said).
const MAX_UNPACKED: u64 = 2 << 30;

/// The prefix of the directories this crate unpacks into, under the system's temp dir.
const PREFIX: &str = "fmu-host-";

/// The archive at `path`, opened.
pub struct Archive {
    path: PathBuf,
    zip: zip::ZipArchive<File>,
}

fn unusable(path: &Path, m: impl std::fmt::Display) -> FmuError {
    FmuError::Unusable(format!("{}: {m}", path.display()))
}

impl Archive {
    pub fn open(path: &Path) -> Result<Self, FmuError> {
        let file = File::open(path).map_err(|e| unusable(path, format!("cannot open: {e}")))?;
        if file.metadata().map(|m| m.is_dir()).unwrap_or(false) {
            return Err(unusable(path, "a directory, not an .fmu file"));
        }
        let zip = zip::ZipArchive::new(file)
            .map_err(|e| unusable(path, format!("not an FMU (an FMU is a zip archive): {e}")))?;
        Ok(Archive {
            path: path.to_path_buf(),
            zip,
        })
    }

    /// The text of modelDescription.xml.
    pub fn description(&mut self) -> Result<String, FmuError> {
        let path = self.path.clone();
        let entry = self
            .zip
            .by_name("modelDescription.xml")
            .map_err(|_| unusable(&path, "no modelDescription.xml at the archive's root"))?;
        if entry.size() > MAX_DESCRIPTION {
            return Err(unusable(
                &path,
                format!(
                    "modelDescription.xml is {} bytes (at most {MAX_DESCRIPTION})",
                    entry.size()
                ),
            ));
        }
        let mut text = String::new();
        entry
            .take(MAX_DESCRIPTION)
            .read_to_string(&mut text)
            .map_err(|e| unusable(&path, format!("modelDescription.xml: {e}")))?;
        Ok(text)
    }

    /// The names of the archive's entries under `binaries/`: the platforms it has binaries for.
    pub fn platforms(&self) -> Vec<String> {
        let mut p: Vec<String> = self
            .zip
            .file_names()
            .filter_map(|n| n.strip_prefix("binaries/"))
            .filter_map(|n| n.split_once('/'))
            .filter(|(_, file)| !file.is_empty())
            .map(|(platform, _)| platform.to_string())
            .collect();
        p.sort();
        p.dedup();
        p
    }

    /// Whether the archive has the entry `name`.
    pub fn has(&self, name: &str) -> bool {
        self.zip.index_for_name(name).is_some()
    }

    /// Unpacks `binaries/<platform>/` and `resources/` into a fresh directory.
    pub fn unpack(&mut self, platform: &str) -> Result<Unpacked, FmuError> {
        let dir = Unpacked::create().map_err(|e| unusable(&self.path, format!("cannot unpack: {e}")))?;
        std::fs::create_dir_all(dir.path().join("resources"))
            .map_err(|e| unusable(&self.path, format!("cannot unpack: {e}")))?;
        let binaries = format!("binaries/{platform}/");
        let mut total = 0u64;
        for i in 0..self.zip.len() {
            let mut entry = self
                .zip
                .by_index(i)
                .map_err(|e| unusable(&self.path, format!("entry {i}: {e}")))?;
            let name = entry.name().to_string();
            if !(name.starts_with(&binaries) || name.starts_with("resources/")) {
                continue;
            }
            // An entry that would land outside the directory (`..`, an absolute path).
            let Some(rel) = entry.enclosed_name() else {
                return Err(unusable(
                    &self.path,
                    format!("entry \"{name}\" points outside the archive"),
                ));
            };
            let out = dir.path().join(rel);
            if entry.is_dir() {
                std::fs::create_dir_all(&out)
            } else {
                total = total.saturating_add(entry.size());
                if total > MAX_UNPACKED {
                    return Err(unusable(
                        &self.path,
                        format!("its binaries and resources unpack to more than {MAX_UNPACKED} bytes"),
                    ));
                }
                out.parent()
                    .map_or(Ok(()), std::fs::create_dir_all)
                    .and_then(|_| File::create(&out))
                    .and_then(|mut f| std::io::copy(&mut (&mut entry).take(MAX_UNPACKED), &mut f))
                    .map(drop)
            }
            .map_err(|e| unusable(&self.path, format!("cannot unpack \"{name}\": {e}")))?;
        }
        Ok(dir)
    }
}

/// A directory of this process's own under the temp dir, removed on drop. A process killed
/// with SIGKILL leaves its directory behind: the next [`Unpacked::create`] removes those of
/// processes that no longer run (Linux; elsewhere they stay until the system cleans them).
pub struct Unpacked {
    dir: PathBuf,
}

impl Unpacked {
    fn create() -> std::io::Result<Self> {
        static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let tmp = std::env::temp_dir();
        remove_stale(&tmp);
        let pid = std::process::id();
        loop {
            let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let dir = tmp.join(format!("{PREFIX}{pid}-{n}"));
            match std::fs::create_dir(&dir) {
                Ok(()) => return Ok(Unpacked { dir }),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(e),
            }
        }
    }

    pub fn path(&self) -> &Path {
        &self.dir
    }
}

impl Drop for Unpacked {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Removes the unpacked directories of processes that are gone.
fn remove_stale(tmp: &Path) {
    if !cfg!(target_os = "linux") {
        return;
    }
    let Ok(entries) = std::fs::read_dir(tmp) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(pid) = name
            .to_str()
            .and_then(|n| n.strip_prefix(PREFIX))
            .and_then(|n| n.split_once('-'))
            .and_then(|(pid, _)| pid.parse::<u32>().ok())
        else {
            continue;
        };
        if !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}
