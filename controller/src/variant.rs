//! The controller that runs, as one of two types with one tick each: the paper's decoupled
//! pair ([`Decoupled`], SMPC and MBD) or the coupled MPC ([`CoupledMpc`], the baseline).
//! [`Controller::step`](crate::Controller::step) does what is shared (the plausibility and
//! time checks, the operating point, the guidance, the status) and hands the rest to
//! [`Variant::tick`].

use crate::controller::{Clock, Command, ConfigError, ControllerConfig, Measurement, Telemetry};
use crate::coupled::CoupledMpc;
use crate::decoupled::Decoupled;
use crate::guidance::{Guidance, GuidanceOutput};
use crate::model::{SurgeCoefficients, Vessel};
use crate::real::Real;

/// The models every variant is built on, and the configuration.
pub(crate) struct Models<'a, T> {
    pub config: &'a ControllerConfig<T>,
    pub vessel: &'a Vessel<T>,
    pub coeffs: &'a SurgeCoefficients<T>,
}

/// What a variant's tick reads.
pub(crate) struct TickInput<'a, T> {
    pub models: Models<'a, T>,
    pub m: &'a Measurement<T>,
    /// The guidance of this tick (eqs (7), (12)).
    pub g: GuidanceOutput<T>,
    /// The guidance itself, for the heading preview of the next leg.
    pub guidance: &'a Guidance<T>,
    /// The commanded speed at this tick.
    pub u_d: T,
    /// The command of the previous tick.
    pub last: Command<T>,
}

/// What a variant's tick gives back, beside the telemetry it fills in.
pub(crate) struct TickOutcome<T> {
    pub tau_x: T,
    pub tau_z: T,
    /// A QP failed and its increment came from the fallback.
    pub fallback: bool,
    /// A QP used up its budget.
    pub budget_exit: bool,
}

impl<T> TickOutcome<T> {
    /// The command of the tick.
    pub fn command(&self) -> Command<T>
    where
        T: Copy,
    {
        Command {
            tau_x: self.tau_x,
            tau_z: self.tau_z,
        }
    }
}

/// The state of one [`ControllerKind`](crate::ControllerKind).
// Both are tens of KB, of similar size (30 KB and 42 KB in f32): boxing one would need a
// heap the controller does not have.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub(crate) enum Variant<
    T,
    const NP: usize,
    const NU: usize,
    const NPU: usize,
    const NUU: usize,
    const NC: usize,
> {
    Decoupled(Decoupled<T, NP, NU, NPU, NUU>),
    Coupled(CoupledMpc<T, NP, NU, NPU, NUU, NC>),
}

impl<T: Real, const NP: usize, const NU: usize, const NPU: usize, const NUU: usize, const NC: usize>
    Variant<T, NP, NU, NPU, NUU, NC>
{
    /// Linearizes at the operating speed u0 (the coupled MPC re-linearizes every tick
    /// instead: nothing to do).
    pub fn configure(&mut self, models: &Models<'_, T>, u0: T) -> Result<(), ConfigError> {
        match self {
            Variant::Decoupled(d) => d.configure(models, u0),
            Variant::Coupled(_) => Ok(()),
        }
    }

    /// Whether the models are those of the commanded speed u_d.
    pub fn at_operating_point(&self, u_d: T) -> bool {
        match self {
            Variant::Decoupled(d) => d.at_operating_point(u_d),
            Variant::Coupled(_) => true,
        }
    }

    /// Forgets the disturbance estimates (after a time jump).
    pub fn reset(&mut self) {
        match self {
            Variant::Decoupled(d) => d.reset(),
            Variant::Coupled(c) => c.reset(),
        }
    }

    /// The tick after the guidance.
    pub fn tick<C: Clock>(
        &mut self,
        input: &TickInput<'_, T>,
        clock: &mut C,
        tm: &mut Telemetry<T>,
    ) -> TickOutcome<T> {
        match self {
            Variant::Decoupled(d) => d.tick(input, clock, tm),
            Variant::Coupled(c) => c.tick(input, clock, tm),
        }
    }
}

impl<T: Real, const NP: usize, const NU: usize, const NPU: usize, const NUU: usize, const NC: usize>
    CoupledMpc<T, NP, NU, NPU, NUU, NC>
{
    /// One tick of the coupled MPC after the guidance: one QP over both inputs, eqs
    /// (C5)-(C11) (both QP fields of the telemetry report it).
    fn tick<C: Clock>(
        &mut self,
        input: &TickInput<'_, T>,
        clock: &mut C,
        tm: &mut Telemetry<T>,
    ) -> TickOutcome<T> {
        let (m, last) = (input.m, input.last);
        let t0 = clock.now_ns();
        let x = [m.u, m.v, m.r, m.psi];
        let c = self.step(
            input.models.vessel,
            &x,
            input.g.psi_d,
            input.u_d,
            [last.tau_x, last.tau_z],
            clock,
        );
        tm.heading_solve_ns = clock.now_ns().saturating_sub(t0);
        tm.coupled = c.stages;
        (tm.heading_qp, tm.surge_qp) = (c.qp, c.qp);
        (tm.heading_fallback, tm.surge_fallback) = (c.fallback, c.fallback);
        (tm.heading_budget_exit, tm.surge_budget_exit) = (c.budget_exit, c.budget_exit);
        TickOutcome {
            tau_x: c.tau_x,
            tau_z: c.tau_z,
            fallback: c.fallback,
            budget_exit: c.budget_exit,
        }
    }
}
