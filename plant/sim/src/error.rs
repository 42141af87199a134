//! The error of the simulator library: what went wrong, as a type a caller matches on. The
//! `plant` tool decides the exit code of each kind once, in its `main` (2 for bad input, 1
//! for a run that failed, 128 + the signal for a run a signal stopped).

use std::fmt;

/// Why a call of the library did not give what it was asked for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PlantError {
    /// Bad arguments or input files (a scenario field, an option's value, a CSV row): the
    /// message names the input. Nothing ran.
    Input(String),
    /// A run that failed: a file that cannot be written, a link that broke, a node that
    /// never came. What it computed up to then is written.
    Run(String),
    /// A run stopped at a tick boundary by the signal `signal` (SIGINT, SIGTERM), with
    /// every row up to then written.
    Stopped { signal: i32, message: String },
}

impl PlantError {
    /// Bad arguments or input files.
    pub fn usage(message: impl Into<String>) -> Self {
        PlantError::Input(message.into())
    }

    /// A run that failed.
    pub fn run(message: impl Into<String>) -> Self {
        PlantError::Run(message.into())
    }

    /// A run stopped by signal `signal`.
    pub fn signal(signal: i32, message: impl Into<String>) -> Self {
        PlantError::Stopped {
            signal,
            message: message.into(),
        }
    }

    /// What went wrong, in words.
    pub fn message(&self) -> &str {
        match self {
            PlantError::Input(m) | PlantError::Run(m) | PlantError::Stopped { message: m, .. } => m,
        }
    }

    /// The same error with `context` put before its message.
    pub fn context(self, context: &str) -> Self {
        match self {
            PlantError::Input(m) => PlantError::Input(format!("{context}: {m}")),
            PlantError::Run(m) => PlantError::Run(format!("{context}: {m}")),
            PlantError::Stopped { signal, message } => PlantError::Stopped {
                signal,
                message: format!("{context}: {message}"),
            },
        }
    }
}

impl fmt::Display for PlantError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.message())
    }
}

impl std::error::Error for PlantError {}
