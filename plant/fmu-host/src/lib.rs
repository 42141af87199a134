//! An FMI 3.0 (and 2.0) co-simulation master's side, as small as `plant` needs it: open an .fmu, read
//! its modelDescription.xml, load the binary for this platform, make an instance, set
//! parameters and inputs, step it, read outputs.
//!
//! Why not the `fmi` crate: its importer (0.8) refuses FMI 3.0 descriptions that put `unit`
//! or `nominal` on a variable (valid FMI 3.0, and what most tools write), and its build runs
//! bindgen, which needs libclang on every machine that builds `plant`. The dozen FMI 3.0
//! functions a co-simulation master calls are bound here by name from the binary
//! (`libloading`), the description is read with `roxmltree`, the archive with `zip`.
//!
//! FMI 2.0 co-simulation FMUs are run the same way (fmi2Instantiate, fmi2SetupExperiment,
//! fmi2DoStep, fmi2GetReal, ...). What is not here: model exchange, FMU state get/set,
//! clocks, arrays, event mode, intermediate updates, asynchronous steps.

#![deny(unsafe_code)]

mod archive;
mod binding;
pub mod description;

pub use binding::Instance;
pub use description::{CoSimulation, FmiMajor, ModelDescription, VarType, Variable};

use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Why an FMU could not be used or a call on it failed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum FmuError {
    /// The file is not an FMU this crate can run (not a zip, FMI 2.0, model exchange only,
    /// no binary for this platform, a missing function): nothing ran.
    Unusable(String),
    /// A call on an instance failed (Error, Fatal, a discarded step), with what the FMU
    /// logged.
    Failed(String),
}

impl std::fmt::Display for FmuError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FmuError::Unusable(m) | FmuError::Failed(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for FmuError {}

/// This machine's platform tuple as FMI 3.0 names it (section 2.5.1.1) and its binaries'
/// file extension; `None` where FMI names none.
pub fn platform() -> Option<(&'static str, &'static str)> {
    let arch = match std::env::consts::ARCH {
        "x86_64" => "x86_64",
        "aarch64" => "aarch64",
        "x86" => "x86",
        "arm" => "aarch32",
        _ => return None,
    };
    let (os, ext) = match std::env::consts::OS {
        "linux" => ("linux", "so"),
        "macos" => ("darwin", "dylib"),
        "windows" => ("windows", "dll"),
        _ => return None,
    };
    // Names of the form `<arch>-<os>`, leaked once: a handful of bytes for the process.
    static NAME: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    Some((NAME.get_or_init(|| format!("{arch}-{os}")).as_str(), ext))
}

/// This machine's binaries folder in an FMU of FMI `major` and their extension: FMI 3.0's
/// platform tuple ([`platform`]), or FMI 2.0's names (section 2.4: linux64, linux32, win64,
/// win32, darwin64); `None` where the standard names none.
pub fn platform_for(major: FmiMajor) -> Option<(&'static str, &'static str)> {
    match major {
        FmiMajor::Fmi3 => platform(),
        FmiMajor::Fmi2 => {
            let (os, ext) = match std::env::consts::OS {
                "linux" => ("linux", "so"),
                "macos" => ("darwin", "dylib"),
                "windows" => ("win", "dll"),
                _ => return None,
            };
            Some(match (std::env::consts::ARCH, os) {
                ("x86_64", "linux") => ("linux64", ext),
                ("x86", "linux") => ("linux32", ext),
                ("x86_64", "win") => ("win64", ext),
                ("x86", "win") => ("win32", ext),
                ("x86_64", "darwin") => ("darwin64", ext),
                _ => return None,
            })
        }
    }
}

/// An .fmu file, its description read and checked (FMI 3.0 or 2.0, co-simulation), its binary not
/// yet loaded: what a caller checks its variables against before any of the FMU's code runs.
pub struct FmuFile {
    path: PathBuf,
    archive: archive::Archive,
    description: ModelDescription,
}

impl FmuFile {
    /// Reads the FMU at `path`: an FMI 3.0 or 2.0 archive with a co-simulation interface, or an
    /// [`FmuError::Unusable`] that says what it is instead.
    pub fn open(path: &Path) -> Result<Self, FmuError> {
        let mut archive = archive::Archive::open(path)?;
        let description = ModelDescription::parse(&archive.description()?)
            .map_err(|e| FmuError::Unusable(format!("{}: {e}", path.display())))?;
        if description.co_simulation.is_none() {
            return Err(FmuError::Unusable(format!(
                "{}: {}",
                path.display(),
                if description.model_exchange.is_some() {
                    "a model exchange FMU without co-simulation: the plant steps an FMU through its DoStep, which needs <CoSimulation>"
                } else {
                    "its modelDescription.xml offers no interface (<CoSimulation>)"
                }
            )));
        }
        Ok(FmuFile {
            path: path.to_path_buf(),
            archive,
            description,
        })
    }

    pub fn description(&self) -> &ModelDescription {
        &self.description
    }

    /// Unpacks the binary for this platform and loads it, or says why not (no binary for
    /// this platform: the ones the archive has; a function of FMI 3.0 missing).
    pub fn load(mut self) -> Result<Fmu, FmuError> {
        let path = self.path.clone();
        let unusable = |m: String| FmuError::Unusable(format!("{}: {m}", path.display()));
        let Some(cs) = &self.description.co_simulation else {
            return Err(unusable("no <CoSimulation>".into()));
        };
        let Some((platform, ext)) = platform_for(self.description.major) else {
            return Err(unusable(format!(
                "FMI names no platform for this machine ({}-{})",
                std::env::consts::ARCH,
                std::env::consts::OS
            )));
        };
        let entry = format!("binaries/{platform}/{}.{ext}", cs.model_identifier);
        if !self.archive.has(&entry) {
            let have = self.archive.platforms();
            return Err(unusable(format!(
                "no binary for this platform ({entry} is not in the archive; it has {})",
                if have.is_empty() {
                    "no binaries: a source-only FMU is not built here".to_string()
                } else {
                    format!("binaries for {}", have.join(", "))
                }
            )));
        }
        let dir = self.archive.unpack(platform)?;
        let binary = dir.path().join(&entry);
        let loaded = binding::Loaded::open(dir, &binary, self.description.major)
            .map_err(|e| unusable(e.to_string()))?;
        Ok(Fmu {
            path: self.path,
            description: self.description,
            loaded: Arc::new(loaded),
        })
    }
}

/// An FMU, loaded: its binary's functions bound.
pub struct Fmu {
    path: PathBuf,
    description: ModelDescription,
    loaded: Arc<binding::Loaded>,
}

impl Fmu {
    /// [`FmuFile::open`] then [`FmuFile::load`].
    pub fn open(path: &Path) -> Result<Self, FmuError> {
        FmuFile::open(path)?.load()
    }

    pub fn description(&self) -> &ModelDescription {
        &self.description
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// A new co-simulation instance named `name` (logging on: its messages go into the
    /// errors of the calls that follow them).
    pub fn instantiate(&self, name: &str) -> Result<Instance, FmuError> {
        Instance::new(
            self.loaded.clone(),
            name,
            &self.description.instantiation_token,
            &self.description.log_categories,
        )
    }
}
