//! The float type the solver runs in.
//!
//! One trait carries the numeric type through the whole crate (as Clarabel's `FloatT`
//! does): `f64` on a host, `f32` on a microcontroller whose FPU is single precision.
//! Elementary functions come from nalgebra's `RealField`, which in `no_std` builds is
//! backed by `libm`.

use nalgebra::RealField;

/// A real scalar the solver (and the controller built on it) can be instantiated with
/// (`f32` or `f64`).
pub trait Real: RealField + Copy + core::fmt::Debug + Default {
    /// Machine epsilon of the type; every solver tolerance is scaled from it.
    const EPS: Self;
    /// Converts a constant written in f64 (parameters, tolerances).
    fn of(x: f64) -> Self;
    /// Widens to f64 (telemetry, logging).
    fn as_f64(self) -> f64;
    /// True for NaN.
    #[allow(clippy::eq_op)]
    #[inline(always)]
    fn isnan(self) -> bool {
        self != self
    }
}

impl Real for f64 {
    const EPS: Self = f64::EPSILON;
    #[inline(always)]
    fn of(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn as_f64(self) -> f64 {
        self
    }
}

impl Real for f32 {
    const EPS: Self = f32::EPSILON;
    #[inline(always)]
    fn of(x: f64) -> Self {
        x as f32
    }
    #[inline(always)]
    fn as_f64(self) -> f64 {
        self as f64
    }
}
