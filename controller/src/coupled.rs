//! A coupled MPC (not in the paper), the baseline the two decoupled controllers are compared
//! with: one QP over the increments of both inputs, tau_z and tau_x, whose prediction keeps
//! the surge-sway-yaw coupling of eq (1b). The formulation, eqs (C1)-(C11), is in
//! docs/model.md, section "A coupled MPC (not in the paper)".
//!
//! Linearized at the straight-line operating point (u0, 0, 0) the model has no coupling at
//! all (the gradients of a4 v r + a5 r^2 vanish at v = r = 0), so this MPC re-linearizes every
//! tick along the trajectory it predicts: the last plan shifted by one tick, rolled out from
//! the measured state (a linear time-varying MPC in the manner of a real-time iteration). On
//! the first tick there is no plan: the inputs are held, so the trajectory starts along the
//! straight line from the measured state.
//!
//! The horizons, weights and limits are the two MPCs': tau_z has Nu increments and psi is
//! weighted over Np samples (eqs (16)-(17)), tau_x has Nuu increments and u is weighted over
//! Npu samples (eqs (24)-(25)); the disturbance estimate is the offset-free one of
//! eqs (19)/(23), on all four states.

use crate::discretize::zoh_affine;
use crate::model::Vessel;
use crate::mpc::{clamped_input, feasible_plan, fold_row, MpcTuning};
use crate::qp::{ActiveSetQp, QpInfo, QpSettings, QpStatus, RowStructure};
use crate::real::{wrap_angle, Real};
use nalgebra::{Matrix4, Matrix4x2, Vector3, Vector4};

/// States of the coupled prediction x = (u, v, r, psi), eq (C1).
pub const NX: usize = 4;
/// Index of u in x.
const U: usize = 0;
/// Index of psi in x.
const PSI: usize = 3;

/// What one coupled MPC step produced.
#[derive(Clone, Copy, Debug, Default)]
pub struct CoupledStep<T> {
    /// The propeller force to apply, tau_x = tau_x,k-1 + dtau_x,k (eq (C2)).
    pub tau_x: T,
    /// The rudder force to apply, tau_z = tau_z,k-1 + dtau_z,k.
    pub tau_z: T,
    /// What the one QP (eq (C10)) did.
    pub qp: QpInfo,
    /// True if the QP failed (neither optimal nor stopped by its budget), or the model could
    /// not be discretized: the increments came from the previous plan, shifted and clamped.
    pub fallback: bool,
    /// True if the QP used up its budget: the increments came from its last iterate made
    /// feasible, block by block.
    pub budget_exit: bool,
}

/// The coupled MPC: heading horizons NP (psi weighted), NU (tau_z increments), surge
/// horizons NPU (u weighted), NUU (tau_x increments); NC = NU + NUU QP variables, the NU
/// increments of tau_z first.
#[derive(Clone, Debug)]
pub struct CoupledMpc<
    T,
    const NP: usize,
    const NU: usize,
    const NPU: usize,
    const NUU: usize,
    const NC: usize,
> {
    heading: MpcTuning<T>,
    surge: MpcTuning<T>,
    ts: T,
    qp: ActiveSetQp<T, NC, NC>,
    /// The factor R of this tick's Hessian S = R'R (eq (C9)).
    r: [[T; NC]; NC],
    /// The constraint rows of eq (C10): two cumulative-sum blocks (fixed).
    a: [[T; NC]; NC],
    /// The linear term of the last QP (eq (C9)).
    f: [T; NC],
    /// The last plan of increments [dtau_z; dtau_x].
    plan: [T; NC],
    /// The inputs [tau_x, tau_z] applied over the last interval, as the last QP saw them.
    tau_prev: [T; 2],
    /// eq (C7): the disturbance estimate of (u, v, r, psi), held over the horizon.
    disturbance: [T; NX],
    /// The last tick's one-step model, for eq (C7): x_k + g_0 (the drift, no disturbance),
    /// Bd_0 and the nominal input it was linearized at.
    drift0: [T; NX],
    bd0: [[T; 2]; NX],
    taubar0: [T; 2],
    have_prev: bool,
}

impl<T: Real, const NP: usize, const NU: usize, const NPU: usize, const NUU: usize, const NC: usize>
    CoupledMpc<T, NP, NU, NPU, NUU, NC>
{
    /// The sizes are consistent: NC = NU + NUU increments, control horizons within their
    /// prediction horizons, the surge horizon within the heading one (the prediction runs
    /// NP samples and weights u over the first NPU).
    pub const SIZES_OK: bool = NC == NU + NUU && NU >= 1 && NUU >= 1 && NU <= NP && NUU <= NPU && NPU <= NP;

    /// A coupled MPC with the two MPCs' tunings and sample time Ts. The sizes must satisfy
    /// [`SIZES_OK`](Self::SIZES_OK) (the controller refuses a configuration otherwise).
    pub fn new(settings: QpSettings<T>, heading: MpcTuning<T>, surge: MpcTuning<T>, ts: T) -> Self {
        let z = T::zero();
        // eq (C10): row i < NU sums the tau_z increments 0..=i, row NU + l the tau_x
        // increments 0..=l.
        let mut a = [[z; NC]; NC];
        for (i, row) in a.iter_mut().enumerate() {
            let start = if i < NU { 0 } else { NU };
            for v in row[start..=i].iter_mut() {
                *v = T::one();
            }
        }
        CoupledMpc {
            heading,
            surge,
            ts,
            qp: ActiveSetQp::new(settings),
            r: [[z; NC]; NC],
            a,
            f: [z; NC],
            plan: [z; NC],
            tau_prev: [z; 2],
            disturbance: [z; NX],
            drift0: [z; NX],
            bd0: [[z; 2]; NX],
            taubar0: [z; 2],
            have_prev: false,
        }
    }

    /// One step, eqs (C5)-(C11): x = (u, v, r, psi) measured, the guidance's psi_d, the
    /// commanded speed u_d, the inputs [tau_x, tau_z] applied over the last interval.
    pub fn step(
        &mut self,
        vessel: &Vessel<T>,
        x: &[T; NX],
        psi_d: T,
        u_d: T,
        tau_prev: [T; 2],
    ) -> CoupledStep<T> {
        let z = T::zero();
        // eq (C7): d_k = x_k - (x_{k-1} + g_0 + Bd_0 (tau_{k-1} - taubar_0)), psi wrapped.
        if self.have_prev {
            for i in 0..NX {
                let mut pred = self.drift0[i];
                for (b, (t, tb)) in self.bd0[i].iter().zip(tau_prev.iter().zip(self.taubar0.iter())) {
                    pred += *b * (*t - *tb);
                }
                let res = x[i] - pred;
                self.disturbance[i] = if i == PSI { wrap_angle(res) } else { res };
            }
        }
        self.tau_prev = tau_prev;
        // The reference of eq (16) with the error wrapped, as the heading MPC has it.
        let psi_ref = x[PSI] + wrap_angle(psi_d - x[PSI]);
        // eq (C5): the nominal increments, the last plan shifted by one tick in each block.
        let nominal = self.shifted_plan();
        // eq (C9): R starts as R^(1/2) = diag(sqrt(r_z) I, sqrt(r_x) I), f at zero.
        let (sr_z, sr_x) = (self.heading.r.sqrt(), self.surge.r.sqrt());
        for (i, row) in self.r.iter_mut().enumerate() {
            *row = [z; NC];
            row[i] = if i < NU { sr_z } else { sr_x };
        }
        self.f = [z; NC];
        let [bx, bz] = vessel.input_matrix();
        let bc = Matrix4x2::new(bx[0], bz[0], bx[1], bz[1], bx[2], bz[2], z, z);
        // The nominal trajectory (eq (C5)) and the sensitivities of x to the increments
        // (eq (C6)), marched together; each sample's output rows are folded in as they come.
        let mut xbar = *x;
        let mut taubar = tau_prev;
        let mut sens = [[z; NC]; NX];
        for j in 0..NP {
            if j < NUU {
                taubar[0] += nominal[NU + j];
            }
            if j < NU {
                taubar[1] += nominal[j];
            }
            // eq (C3): the Jacobian of (1b) and psi' = r at the nominal state.
            let (u, v, r) = (xbar[0], xbar[1], xbar[2]);
            let jn = vessel.velocity_jacobian(u, v, r);
            let acc = vessel.acceleration(Vector3::new(u, v, r), taubar[0], taubar[1], Vector3::zeros());
            let mut ac = Matrix4::zeros();
            for i in 0..3 {
                for k in 0..3 {
                    ac[(i, k)] = jn[(i, k)];
                }
            }
            ac[(PSI, 2)] = T::one();
            let fbar = Vector4::new(acc[0], acc[1], acc[2], r);
            // eq (C4): Ad_j, Bd_j and the drift g_j over one Ts.
            let Some((ad, bd, g)) = zoh_affine(&ac, &bc, &fbar, self.ts) else {
                return self.fail(QpStatus::InvalidInput);
            };
            if j == 0 {
                for i in 0..NX {
                    self.drift0[i] = x[i] + g[i];
                    self.bd0[i] = [bd[(i, 0)], bd[(i, 1)]];
                }
                self.taubar0 = taubar;
            }
            for i in 0..NX {
                xbar[i] += g[i] + self.disturbance[i];
            }
            // eq (C6): S_{j+1} = Ad_j S_j + Bd_j E_j; increment l of an input acts from
            // sample l on (and is held after its control horizon).
            let mut next = [[z; NC]; NX];
            for i in 0..NX {
                for c in 0..NC {
                    let mut s = z;
                    for k in 0..NX {
                        s += ad[(i, k)] * sens[k][c];
                    }
                    let acts = if c < NU { c <= j } else { c - NU <= j };
                    if acts {
                        s += bd[(i, if c < NU { 1 } else { 0 })];
                    }
                    next[i][c] = s;
                }
            }
            sens = next;
            // eq (C8): psi is weighted over NP samples, u over the first NPU.
            self.fold_output(&sens[PSI], xbar[PSI] - psi_ref, self.heading.q, &nominal);
            if j < NPU {
                self.fold_output(&sens[U], xbar[U] - u_d, self.surge.q, &nominal);
            }
        }
        let (lb, ub, lba, uba) = self.bounds();
        let status = self.qp.setup_factored(&self.r, &self.a, RowStructure::Dense);
        let info = if status == QpStatus::Optimal {
            self.qp.solve(&self.f, &lb, &ub, &lba, &uba, true)
        } else {
            QpInfo {
                status,
                ..QpInfo::default()
            }
        };
        let [tx, tz] = tau_prev;
        let mut out = CoupledStep {
            qp: info,
            ..CoupledStep::default()
        };
        if info.status == QpStatus::Optimal {
            self.plan = *self.qp.solution();
            out.tau_z = clamped_input(tz, self.plan[0], &self.heading);
            out.tau_x = clamped_input(tx, self.plan[NU], &self.surge);
        } else if info.status == QpStatus::IterationLimit {
            // The budget exit, as the two MPCs take it: the last iterate made feasible.
            let x = *self.qp.solution();
            let pz: [T; NU] = feasible_plan(&core::array::from_fn(|i| x[i]), tz, &self.heading);
            let px: [T; NUU] = feasible_plan(&core::array::from_fn(|i| x[NU + i]), tx, &self.surge);
            for c in 0..NC {
                self.plan[c] = if c < NU { pz[c] } else { px[c - NU] };
            }
            out.tau_z = tz + pz[0];
            out.tau_x = tx + px[0];
            out.budget_exit = true;
        } else {
            let qp = out.qp;
            out = self.fail(qp.status);
            out.qp = qp;
            return out;
        }
        self.have_prev = true;
        out
    }

    /// eq (C9): output row s (the sensitivity of a predicted output to the increments) with
    /// its error ebar along the nominal trajectory; the free response's error is
    /// e = ebar - s dtaubar (the nominal increments taken out), f += q e s', and sqrt(q) s is
    /// folded into R.
    fn fold_output(&mut self, s: &[T; NC], ebar: T, q: T, nominal: &[T; NC]) {
        let mut e = ebar;
        for (si, ni) in s.iter().zip(nominal.iter()) {
            e -= *si * *ni;
        }
        let sq = q.sqrt();
        let mut w = [T::zero(); NC];
        for c in 0..NC {
            self.f[c] += q * e * s[c];
            w[c] = sq * s[c];
        }
        fold_row(&mut self.r, &mut w);
    }

    /// The last plan shifted by one tick in each input's block, its last increment 0.
    fn shifted_plan(&self) -> [T; NC] {
        core::array::from_fn(|c| {
            let block_end = c + 1 == NU || c + 1 == NC;
            if block_end {
                T::zero()
            } else {
                self.plan[c + 1]
            }
        })
    }

    /// The fallback: the previous plan shifted by one tick in each block, clamped to the
    /// limits; the working set and the disturbance's previous sample forgotten.
    fn fail(&mut self, status: QpStatus) -> CoupledStep<T> {
        let z = T::zero();
        let [tx, tz] = self.tau_prev;
        let next = |v: T| if v.is_finite() { v } else { z };
        let cz = if NU > 1 { next(self.plan[1]) } else { z };
        let cx = if NUU > 1 { next(self.plan[NU + 1]) } else { z };
        self.plan = self.shifted_plan();
        self.qp.clear_working_set();
        self.have_prev = false;
        CoupledStep {
            tau_x: clamped_input(tx, cx, &self.surge),
            tau_z: clamped_input(tz, cz, &self.heading),
            qp: QpInfo {
                status,
                ..QpInfo::default()
            },
            fallback: true,
            budget_exit: false,
        }
    }

    /// The bounds of the last QP (eq (C10)): (lb, ub, lbA, ubA), the tau_z block first.
    pub fn bounds(&self) -> ([T; NC], [T; NC], [T; NC], [T; NC]) {
        let [tx, tz] = self.tau_prev;
        let (h, s) = (&self.heading, &self.surge);
        let pick = |c: usize, vz: T, vx: T| if c < NU { vz } else { vx };
        (
            core::array::from_fn(|c| pick(c, -h.dtau_max, -s.dtau_max)),
            core::array::from_fn(|c| pick(c, h.dtau_max, s.dtau_max)),
            core::array::from_fn(|c| pick(c, -h.tau_max - tz, -s.tau_max - tx)),
            core::array::from_fn(|c| pick(c, h.tau_max - tz, s.tau_max - tx)),
        )
    }

    /// The Hessian S = R'R of the last QP (eq (C9)).
    pub fn hessian_into(&self, h: &mut [[T; NC]; NC]) {
        for i in 0..NC {
            for l in 0..NC {
                let mut s = T::zero();
                for k in 0..=i.min(l) {
                    s += self.r[k][i] * self.r[k][l];
                }
                h[i][l] = s;
            }
        }
    }

    /// The constraint matrix of eq (C10).
    pub fn constraint_matrix_into(&self, a: &mut [[T; NC]; NC]) {
        *a = self.a;
    }

    /// The linear term f of the last QP.
    pub fn linear_term(&self) -> &[T; NC] {
        &self.f
    }

    /// The plan of the last step: [dtau_z (NU); dtau_x (NUU)].
    pub fn plan(&self) -> &[T; NC] {
        &self.plan
    }

    /// The disturbance estimate (u, v, r, psi) of the last step (eq (C7)).
    pub fn disturbance(&self) -> &[T; NX] {
        &self.disturbance
    }

    /// Forgets the disturbance estimate, the previous sample and the plan (a restart).
    pub fn reset(&mut self) {
        self.disturbance = [T::zero(); NX];
        self.have_prev = false;
        self.plan = [T::zero(); NC];
        self.qp.clear_working_set();
    }
}
