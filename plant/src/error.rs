//! Errors of the `plant` tool, with the exit code each one gets.

use std::fmt;

/// An error and its exit code: 2 for bad arguments or files, 1 for a run that failed.
#[derive(Debug)]
pub struct PlantError {
    pub code: i32,
    pub message: String,
}

impl PlantError {
    /// Bad arguments or input files: exit code 2.
    pub fn usage(message: impl Into<String>) -> Self {
        PlantError {
            code: 2,
            message: message.into(),
        }
    }
    /// A run stopped by signal `sig` (its files written): exit code 128 + sig.
    pub fn signal(sig: i32, message: impl Into<String>) -> Self {
        PlantError {
            code: 128 + sig,
            message: message.into(),
        }
    }
    /// A run that failed: exit code 1.
    pub fn run(message: impl Into<String>) -> Self {
        PlantError {
            code: 1,
            message: message.into(),
        }
    }
}

impl fmt::Display for PlantError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for PlantError {}
