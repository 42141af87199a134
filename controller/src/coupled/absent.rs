//! With the feature `no-coupled`: no coupled MPC. [`CoupledMpc`] keeps its name and its
//! methods, so that the controller and every consumer compile unchanged, but holds an
//! uninhabited field: no value of it can exist ([`CoupledMpc::new`] is `None`,
//! [`CoupledMpc::SIZES_OK`] false, and the controller refuses a coupled configuration with
//! `ConfigError::Sizes`), its methods are statically unreachable, and the controller's
//! state has no coupled variant to make room for.

use super::{CoupledStep, NX};
use crate::controller::Clock;
use crate::model::Vessel;
use crate::mpc::MpcTuning;
use crate::qp::QpSettings;
use core::convert::Infallible;
use core::marker::PhantomData;

/// The coupled MPC, not built in (the feature `no-coupled`): a type with no values.
#[derive(Clone, Debug)]
pub struct CoupledMpc<
    T,
    const NP: usize,
    const NU: usize,
    const NPU: usize,
    const NUU: usize,
    const NC: usize,
> {
    never: Infallible,
    _float: PhantomData<T>,
}

impl<T, const NP: usize, const NU: usize, const NPU: usize, const NUU: usize, const NC: usize>
    CoupledMpc<T, NP, NU, NPU, NUU, NC>
{
    /// False: no sizes make a coupled MPC in this build.
    pub const SIZES_OK: bool = false;

    /// `None`: not built in.
    pub fn new(
        _settings: QpSettings<T>,
        _heading: MpcTuning<T>,
        _surge: MpcTuning<T>,
        _ts: T,
    ) -> Option<Self> {
        None
    }

    /// Unreachable (no value exists).
    pub fn step<C: Clock>(
        &mut self,
        _vessel: &Vessel<T>,
        _x: &[T; NX],
        _psi_d: T,
        _u_d: T,
        _tau_prev: [T; 2],
        _clock: &mut C,
    ) -> CoupledStep<T> {
        match self.never {}
    }

    /// Unreachable (no value exists).
    pub fn bounds(&self) -> ([T; NC], [T; NC], [T; NC], [T; NC]) {
        match self.never {}
    }

    /// Unreachable (no value exists).
    pub fn hessian_into(&self, _h: &mut [[T; NC]; NC]) {
        match self.never {}
    }

    /// Unreachable (no value exists).
    pub fn constraint_matrix_into(&self, _a: &mut [[T; NC]; NC]) {
        match self.never {}
    }

    /// Unreachable (no value exists).
    pub fn linear_term(&self) -> &[T; NC] {
        match self.never {}
    }

    /// Unreachable (no value exists).
    pub fn plan(&self) -> &[T; NC] {
        match self.never {}
    }

    /// Unreachable (no value exists).
    pub fn disturbance(&self) -> &[T; NX] {
        match self.never {}
    }

    /// Unreachable (no value exists).
    pub fn reset(&mut self) {
        match self.never {}
    }
}
