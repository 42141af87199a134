//! The float type the controller runs in (the plant is always f64).

/// Controller float type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    /// f64: the host's default.
    F64,
    /// f32: what the Cortex-M4F's FPU computes in.
    F32,
}

impl Precision {
    /// Both float types.
    pub const ALL: [Precision; 2] = [Precision::F64, Precision::F32];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F64 => "f64",
            Precision::F32 => "f32",
        }
    }
}
