//! Section 3.1: the heading MPC, eqs (13) to (20).

use crate::discretize::zoh3;
use crate::model::Vessel;
use crate::mpc::{IncrementalMpc, LinearModel, MpcStep, MpcTuning, Reference};
use crate::qp::{QpSettings, QpStatus};
use crate::real::{wrap_angle, Real};

/// The heading MPC with prediction horizon NP and control horizon NU (the paper: 70, 30).
#[derive(Clone, Debug)]
pub struct HeadingMpc<T, const NP: usize, const NU: usize> {
    mpc: IncrementalMpc<T, 3, NP, NU>,
    /// The surge speed the sway-yaw model is linearized at.
    u0: T,
    /// The speed of the model being prepared ahead, if one is.
    ahead_u0: Option<T>,
}

impl<T: Real, const NP: usize, const NU: usize> HeadingMpc<T, NP, NU> {
    /// An unconfigured heading MPC.
    pub fn new(settings: QpSettings<T>) -> Self {
        HeadingMpc {
            mpc: IncrementalMpc::new(settings),
            u0: T::zero(),
            ahead_u0: None,
        }
    }

    /// eq (13) linearized at (u0, 0, 0), eq (14) discretized exactly over Ts, eq (15)
    /// augmented, eq (20) Hessian factored. Called again when the operating point changes;
    /// if that point was [`prepare`](Self::prepare)d (and [`advance`](Self::advance)d), only
    /// what is left is done now (the same bits either way).
    pub fn configure(&mut self, vessel: &Vessel<T>, u0: T, ts: T, tuning: MpcTuning<T>) -> QpStatus {
        if self.ahead_u0 != Some(u0) {
            let status = self.prepare(vessel, u0, ts, tuning);
            if status != QpStatus::Optimal {
                return status;
            }
        }
        self.ahead_u0 = None;
        let status = self.mpc.adopt();
        if status == QpStatus::Optimal {
            self.u0 = u0;
        }
        status
    }

    /// Starts preparing the model of operating point u0 beside the one in use (eqs (13),
    /// (14) and the step response now; the factor of eq (20) with [`advance`](Self::advance)),
    /// for a [`configure`](Self::configure) at u0 to come. The same `ts` and `tuning` as
    /// that configure's.
    pub fn prepare(&mut self, vessel: &Vessel<T>, u0: T, ts: T, tuning: MpcTuning<T>) -> QpStatus {
        self.ahead_u0 = None;
        let (ac, bc) = vessel.sway_yaw_linearization(u0);
        let Some((ad, bd)) = zoh3(&ac, &bc, ts) else {
            return QpStatus::InvalidInput;
        };
        let model = LinearModel {
            ad: [
                [ad[(0, 0)], ad[(0, 1)], ad[(0, 2)]],
                [ad[(1, 0)], ad[(1, 1)], ad[(1, 2)]],
                [ad[(2, 0)], ad[(2, 1)], ad[(2, 2)]],
            ],
            bd: [bd[0], bd[1], bd[2]],
            // eq (15b): psi = C z.
            c: [T::zero(), T::zero(), T::one()],
            e: [T::zero(); 3],
            angle_state: Some(2),
        };
        self.mpc.prepare(model, tuning);
        self.ahead_u0 = Some(u0);
        QpStatus::Optimal
    }

    /// The next slice of the preparation (up to `rows` rows of the factor, or a stage of the
    /// QP setup on it); true once it is finished.
    pub fn advance(&mut self, rows: usize) -> bool {
        self.mpc.advance(rows)
    }

    /// The speed being prepared ahead and whether its preparation is finished.
    pub fn prepared(&self) -> Option<(T, bool)> {
        self.ahead_u0.map(|u| (u, self.mpc.prepared_complete()))
    }

    /// The operating point of the current model.
    pub fn operating_speed(&self) -> T {
        self.u0
    }

    /// eqs (16)-(20): one step toward the reference heading psi_d. The heading error is
    /// wrapped: the reference is psi + wrap(psi_d - psi), so the cost never sees a 2 pi jump.
    pub fn step(&mut self, v: T, r: T, psi: T, psi_d: T, tau_z_prev: T) -> MpcStep<T> {
        let reference = psi + wrap_angle(psi_d - psi);
        self.mpc.step(&[v, r, psi], tau_z_prev, reference, &[])
    }

    /// [`step`](Self::step) with a preview of the next leg: from the `ticks`-th predicted
    /// heading on, the reference is psi_d + `step` (rad; [`Guidance::preview`](crate::guidance::Guidance::preview)
    /// gives the step of the next leg).
    pub fn step_with_preview(
        &mut self,
        v: T,
        r: T,
        psi: T,
        psi_d: T,
        (ticks, step): (usize, T),
        tau_z_prev: T,
    ) -> MpcStep<T> {
        let value = psi + wrap_angle(psi_d - psi);
        let reference = Reference {
            value,
            next: value + step,
            from: ticks.saturating_sub(1),
        };
        self.mpc.step_to(&[v, r, psi], tau_z_prev, reference, &[])
    }

    /// The underlying incremental MPC (QP data, plan, disturbance estimate).
    pub fn mpc(&self) -> &IncrementalMpc<T, 3, NP, NU> {
        &self.mpc
    }

    /// Forgets the disturbance estimate and the previous sample.
    pub fn reset(&mut self) {
        self.mpc.reset();
    }
}
