//! The controller-node process a run spawns (`--spawn-controller`), always reaped.

use plant_sim::PlantError;
use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::{Duration, Instant};

/// How to start the node again (a `kill` fault's replacement, as a supervisor would).
pub type Respawn = Box<dyn FnMut() -> std::io::Result<Child>>;

/// The spawned controller node; always reaped.
pub struct ChildGuard(pub Option<Child>, pub Option<Respawn>);

impl ChildGuard {
    /// No node of the plant's own (one started by hand, or the byte link's board).
    pub fn none() -> Self {
        ChildGuard(None, None)
    }

    /// A `kill` fault: the node killed (SIGKILL, no cleanup of its shared memory) and, as a
    /// supervisor would, started again at once. Whether there was a node the plant started
    /// and knows how to start again.
    pub fn kill_and_respawn(&mut self) -> Result<bool, PlantError> {
        let Some(respawn) = self.1.as_mut() else {
            return Ok(false);
        };
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
        let c =
            respawn().map_err(|e| PlantError::run(format!("cannot start the controller node again: {e}")))?;
        self.0 = Some(c);
        Ok(true)
    }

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
