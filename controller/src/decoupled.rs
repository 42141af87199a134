//! The paper's decoupled pair, SMPC and MBD: the heading MPC (eqs (16)-(20)), MBD's
//! added-resistance predictor (section 3.2, steps (1)-(3)) and the surge MPC (eqs (24) /
//! (28)), one tick of them after the guidance, and the preparation of the next operating
//! point ahead of a speed change.

use crate::controller::{Clock, ConfigError, ControllerKind, FACTOR_ROWS_PER_TICK};
use crate::heading::HeadingMpc;
use crate::mpc::MpcStep;
use crate::qp::{QpSettings, QpStatus};
use crate::real::Real;
use crate::surge::{added_resistance, SurgeMpc};
use crate::variant::{TickInput, TickOutcome};
use crate::Telemetry;

/// The decoupled pair of the paper (SMPC and MBD share it).
#[derive(Clone, Debug)]
pub struct Decoupled<T, const NP: usize, const NU: usize, const NPU: usize, const NUU: usize> {
    pub(crate) heading: HeadingMpc<T, NP, NU>,
    pub(crate) surge: SurgeMpc<T, NPU, NUU>,
    /// MBD's predicted added resistance over the surge horizon.
    pub(crate) pc: [T; NPU],
}

impl<T: Real, const NP: usize, const NU: usize, const NPU: usize, const NUU: usize>
    Decoupled<T, NP, NU, NPU, NUU>
{
    /// Both MPCs, not yet linearized.
    pub(crate) fn new(qp: QpSettings<T>) -> Self {
        Decoupled {
            heading: HeadingMpc::new(qp),
            surge: SurgeMpc::new(qp),
            pc: [T::zero(); NPU],
        }
    }

    /// Linearizes both MPCs at the operating speed u0 and factors their Hessians.
    pub(crate) fn configure(
        &mut self,
        input: &crate::variant::Models<'_, T>,
        u0: T,
    ) -> Result<(), ConfigError> {
        let c = input.config;
        let s = self.heading.configure(input.vessel, u0, c.ts, c.heading);
        if s != QpStatus::Optimal {
            return Err(ConfigError::Qp("heading", s));
        }
        let s = self
            .surge
            .configure(input.coeffs, c.surge_model, u0, c.ts, c.surge);
        if s != QpStatus::Optimal {
            return Err(ConfigError::Qp("surge", s));
        }
        Ok(())
    }

    /// Whether both MPCs are linearized at u_d.
    pub(crate) fn at_operating_point(&self, u_d: T) -> bool {
        u_d == self.heading.operating_speed() && u_d == self.surge.operating_speed()
    }

    /// Forgets both disturbance estimates (after a time jump).
    pub(crate) fn reset(&mut self) {
        self.heading.reset();
        self.surge.reset();
    }

    /// One tick after the guidance: heading MPC, MBD predictor (MBD only), surge MPC.
    pub(crate) fn tick<C: Clock>(
        &mut self,
        input: &TickInput<'_, T>,
        clock: &mut C,
        tm: &mut Telemetry<T>,
    ) -> TickOutcome<T> {
        let (m, g, last, config) = (input.m, &input.g, input.last, input.models.config);
        // Heading MPC, eqs (16)-(20).
        let t0 = clock.now_ns();
        let preview = if config.guidance.preview {
            input
                .guidance
                .preview(g, (m.u * m.u + m.v * m.v).sqrt())
                .and_then(|(time, step)| {
                    // The switch within the horizon (NP predicted headings): at the tick
                    // ceil(time / Ts) from now.
                    let ticks = (time / config.ts).ceil();
                    (ticks <= T::of(NP as f64)).then(|| (ticks.as_f64() as usize, step))
                })
        } else {
            None
        };
        let h: MpcStep<T> = match preview {
            Some(p) => self
                .heading
                .step_with_preview(m.v, m.r, m.psi, g.psi_d, p, last.tau_z),
            None => self.heading.step(m.v, m.r, m.psi, g.psi_d, last.tau_z),
        };
        let t1 = clock.now_ns();
        tm.heading_qp = h.qp;
        tm.heading_fallback = h.fallback;
        tm.heading_budget_exit = h.budget_exit;
        tm.heading_solve_ns = t1.saturating_sub(t0);

        // MBD predictor, section 3.2 steps (1)-(3).
        let pc: &[T] = match config.method {
            ControllerKind::Mbd => {
                added_resistance(
                    &self.heading,
                    input.models.coeffs,
                    m.v,
                    m.r,
                    m.psi,
                    last.tau_z,
                    &mut self.pc,
                );
                &self.pc
            }
            ControllerKind::Smpc | ControllerKind::Coupled => &[],
        };
        tm.pc = pc.first().copied().unwrap_or(T::zero());
        let t2 = clock.now_ns();
        tm.predictor_ns = t2.saturating_sub(t1);

        // Surge MPC, eqs (24) / (28).
        let s = self.surge.step(m.u, input.u_d, last.tau_x, pc);
        let t3 = clock.now_ns();
        tm.surge_qp = s.qp;
        tm.surge_fallback = s.fallback;
        tm.surge_budget_exit = s.budget_exit;
        tm.surge_solve_ns = t3.saturating_sub(t2);
        TickOutcome {
            tau_x: s.tau,
            tau_z: h.tau,
            fallback: h.fallback || s.fallback,
            budget_exit: h.budget_exit || s.budget_exit,
        }
    }

    /// Works ahead on the operating point at speed `u` (the next change of the commanded
    /// speed, [`PREPARE_AHEAD_TICKS`](crate::controller::PREPARE_AHEAD_TICKS) sample times away at most): its model and Hessian
    /// factor are built a slice per tick ([`FACTOR_ROWS_PER_TICK`] rows of Theta), then the
    /// heading QP's setup on that factor in two stages (R^-1 and the scales; the rows and the
    /// x-space directions), so the tick of the change only swaps the finished setup in and
    /// re-appends the working set (at most the budget of members, charged to the tick's
    /// solve) instead of computing the factor and the setup, which were most of a
    /// re-linearization tick's instructions. Returns whether this tick did any of that work
    /// and whether the model at `u` cannot be prepared (left to the change itself, which
    /// reports it).
    pub(crate) fn prepare(&mut self, input: &crate::variant::Models<'_, T>, u: T) -> (bool, bool) {
        match self.heading.prepared() {
            Some((p, true)) if p == u => (false, false),
            Some((p, false)) if p == u => {
                self.heading.advance(FACTOR_ROWS_PER_TICK);
                (true, false)
            }
            _ => {
                let c = input.config;
                let failed = self.heading.prepare(input.vessel, u, c.ts, c.heading) != QpStatus::Optimal;
                (true, failed)
            }
        }
    }
}
