//! The controller-node process a run spawns (`--spawn-controller`), always reaped.

use plant_sim::PlantError;
use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::{Duration, Instant};

/// The spawned controller node; always reaped.
pub struct ChildGuard(pub Option<Child>);

impl ChildGuard {
    pub fn exited(&mut self) -> bool {
        match self.0.as_mut() {
            Some(c) => matches!(c.try_wait(), Ok(Some(_))),
            None => false,
        }
    }

    pub fn pid(&self) -> Option<u32> {
        self.0.as_ref().map(Child::id)
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let until = Instant::now() + Duration::from_secs(2);
            while Instant::now() < until {
                if let Ok(Some(_)) = c.try_wait() {
                    return;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The controller-node binary next to this one; the error names the build command of this
/// binary's own profile.
pub fn controller_node_exe() -> Result<PathBuf, PlantError> {
    let exe = std::env::current_exe().map_err(|e| PlantError::run(format!("current_exe: {e}")))?;
    let p = exe.with_file_name("controller-node");
    if p.exists() {
        return Ok(p);
    }
    let release = exe
        .parent()
        .and_then(Path::file_name)
        .is_some_and(|d| d == "release");
    Err(PlantError::usage(format!(
        "--spawn-controller: {} not found (build it: cargo build{} -p shm-bridge)",
        p.display(),
        if release { " --release" } else { "" }
    )))
}
