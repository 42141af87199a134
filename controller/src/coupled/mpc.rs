//! The coupled MPC of docs/model.md, eqs (C1)-(C11) with (C3)-(C10') as computed (the
//! module [`coupled`](super)'s summary).

use super::{CoupledStages, CoupledStep, NX, PSI, U};
use crate::controller::Clock;
use crate::discretize::zoh_affine_integrator;
use crate::model::Vessel;
use crate::mpc::{clamped_input, feasible_plan, MpcTuning};
use crate::qp::{ActiveSetQp, QpData, QpInfo, QpSettings, QpStatus, Start};
use crate::real::{wrap_angle, Real};

/// The coupled MPC: heading horizons NP (psi weighted), NU (tau_z increments), surge
/// horizons NPU (u weighted), NUU (tau_x increments); NC = NU + NUU QP variables, the NU
/// increments of tau_z first.
///
/// The QP is solved in the variables xi of eq (C10'), xi = (dtau_x (NUU), dtau_z,0 - sum
/// dtau_x, dtau_z,1.. (NU - 1)), in which both inputs' limits are the cumulative sums of
/// one sequence; everything it exports ([`plan`](Self::plan),
/// [`hessian_into`](Self::hessian_into), [`bounds`](Self::bounds), ...) is in the
/// increments [dtau_z; dtau_x] of eq (C10).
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
    /// The factor R of this tick's Hessian in xi, H_xi = R'R (eq (C9')).
    r: [[T; NC]; NC],
    /// The linear term of the last QP in xi (eq (C9')).
    f: [T; NC],
    /// The same in the increments [dtau_z; dtau_x] (f_xi = T' f), for export.
    f_increments: [T; NC],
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
    /// Always `Some` (`None` is the answer of a build with the feature `no-coupled`).
    pub fn new(settings: QpSettings<T>, heading: MpcTuning<T>, surge: MpcTuning<T>, ts: T) -> Option<Self> {
        let z = T::zero();
        Some(CoupledMpc {
            heading,
            surge,
            ts,
            qp: ActiveSetQp::new(settings),
            r: [[z; NC]; NC],
            f: [z; NC],
            f_increments: [z; NC],
            plan: [z; NC],
            tau_prev: [z; 2],
            disturbance: [z; NX],
            drift0: [z; NX],
            bd0: [[z; 2]; NX],
            taubar0: [z; 2],
            have_prev: false,
        })
    }

    /// One step, eqs (C5)-(C11): x = (u, v, r, psi) measured, the guidance's psi_d, the
    /// commanded speed u_d, the inputs [tau_x, tau_z] applied over the last interval.
    /// `clock` times the stages ([`CoupledStep::stages`]; [`NoClock`](crate::NoClock) for none).
    pub fn step<C: Clock>(
        &mut self,
        vessel: &Vessel<T>,
        x: &[T; NX],
        psi_d: T,
        u_d: T,
        tau_prev: [T; 2],
        clock: &mut C,
    ) -> CoupledStep<T> {
        let z = T::zero();
        let mut stages = CoupledStages::default();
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
        // eq (C5): the nominal increments, the last plan shifted by one tick in each block,
        // and the same in xi (eq (C10')).
        let nominal = self.shifted_plan();
        let nominal_xi = to_xi::<T, NU, NUU, NC>(&nominal);
        let mut d = [z; NC];
        self.start_factor(&mut d);
        let [bx, bz] = vessel.input_matrix();
        let bn = [[bx[0], bz[0]], [bx[1], bz[1]], [bx[2], bz[2]]];
        let (qh, qs) = (self.heading.q, self.surge.q);
        // From iteration `tail` on every increment acts (eq (C6)'s E_j is all ones in both
        // blocks): the sensitivities from there on are in a 6-dimensional basis (eq (C6')),
        // and the output rows are folded in that basis.
        let tail = if NU > NUU { NU - 1 } else { NUU - 1 };
        let mut tail_fold = TailFold::<T, NC>::new();
        // The nominal trajectory (eq (C5)) and the sensitivities of x to xi (eq (C6) in xi:
        // column l < NUU is dtau_x,l's with dtau_z,0's added, NUU dtau_z,0's, NUU + c
        // dtau_z,c's), marched together; each sample's output rows are folded in as they come.
        let mut xbar = *x;
        let mut taubar = tau_prev;
        let mut sens = [[z; NC]; NX];
        for j in 0..NP {
            let t0 = clock.now_ns();
            if j < NUU {
                taubar[0] += nominal[NU + j];
            }
            if j < NU {
                taubar[1] += nominal[j];
            }
            // eq (C3): the Jacobian of (1b) and psi' = r at the nominal state.
            let (u, v, r) = (xbar[0], xbar[1], xbar[2]);
            let (acc, jn) = vessel.acceleration_and_jacobian(u, v, r, taubar[0], taubar[1]);
            let jm: [[T; 3]; 3] = core::array::from_fn(|a| core::array::from_fn(|b| jn[(a, b)]));
            // eq (C4'): Ad_j, Bd_j and the drift g_j over one Ts.
            let Some((ad, bd, g)) = zoh_affine_integrator(&jm, &bn, &[acc[0], acc[1], acc[2]], r, self.ts)
            else {
                return self.fail(QpStatus::InvalidInput);
            };
            let t1 = clock.now_ns();
            stages.linearize_ns += t1.saturating_sub(t0);
            if j == 0 {
                for i in 0..NX {
                    self.drift0[i] = x[i] + g[i];
                    self.bd0[i] = bd[i];
                }
                self.taubar0 = taubar;
            }
            for i in 0..NX {
                xbar[i] += g[i] + self.disturbance[i];
            }
            if j < tail {
                // eq (C6) in xi: S_{j+1} = Ad_j S_j + Bd_j E_j T on the columns that act by
                // now, the prefix 0..p (dtau_z,c from sample c on); the others are still 0.
                let p = NUU + (j + 1).min(NU);
                for c in 0..p {
                    let col = [sens[0][c], sens[1][c], sens[2][c], sens[3][c]];
                    // E_j T: dtau_z,0 in every column up to NUU, dtau_x,c in column c < NUU
                    // from sample c on, dtau_z,c in column NUU + c from sample c on.
                    let x_acts = c < NUU && c <= j;
                    for i in 0..NX {
                        let mut s = bd[i][1];
                        if x_acts {
                            s += bd[i][0];
                        }
                        for k in 0..NX {
                            s += ad[i][k] * col[k];
                        }
                        sens[i][c] = s;
                    }
                }
                // eq (C8): psi is weighted over NP samples, u over the first NPU (both rows
                // folded in one pass over R: the same operations as one after the other).
                let mut psi_row = self.output_row(&sens[PSI], xbar[PSI] - psi_ref, qh, &nominal_xi, p);
                if j < NPU {
                    let mut u_row = self.output_row(&sens[U], xbar[U] - u_d, qs, &nominal_xi, p);
                    fold_rows_sqrt_free(&mut d, &mut self.r, [(&mut psi_row, qh), (&mut u_row, qs)], p);
                } else {
                    fold_rows_sqrt_free(&mut d, &mut self.r, [(&mut psi_row, qh)], p);
                }
            } else {
                if j == tail {
                    tail_fold.start::<NUU>(&sens, &nominal_xi);
                }
                tail_fold.march(&ad, &bd);
                tail_fold.output(PSI, xbar[PSI] - psi_ref, qh);
                if j < NPU {
                    tail_fold.output(U, xbar[U] - u_d, qs);
                }
            }
            stages.condense_ns += clock.now_ns().saturating_sub(t1);
        }
        let t2 = clock.now_ns();
        // The tail's rows, 6 of them in the basis, into R and f (eq (C9')).
        tail_fold.finish::<NUU>(&sens, &mut d, &mut self.r, &mut self.f);
        self.finish_factor(&d);
        self.f_increments = core::array::from_fn(|c| {
            if c >= NU {
                self.f[c - NU] - self.f[NUU]
            } else {
                self.f[NUU + c]
            }
        });
        let t3 = clock.now_ns();
        stages.condense_ns += t3.saturating_sub(t2);
        // eq (C10'): cumulative-sum rows in xi, the working set of the last tick kept.
        let r = &self.r;
        let status: QpStatus = self.qp.setup_factored_cumulative(|into| *into = *r).into();
        let t4 = clock.now_ns();
        stages.setup_ns = t4.saturating_sub(t3);
        let info = if status == QpStatus::Optimal {
            let (lb, ub, lba, uba) = self.bounds_xi();
            self.qp.solve(
                &QpData {
                    f: &self.f,
                    lb: &lb,
                    ub: &ub,
                    lba: &lba,
                    uba: &uba,
                },
                Start::Warm,
            )
        } else {
            QpInfo {
                status,
                ..QpInfo::default()
            }
        };
        let t5 = clock.now_ns();
        stages.solve_ns = t5.saturating_sub(t4);
        let [tx, tz] = tau_prev;
        let mut out = CoupledStep {
            qp: info,
            stages,
            ..CoupledStep::default()
        };
        if info.status == QpStatus::Optimal {
            self.plan = from_xi::<T, NU, NUU, NC>(self.qp.solution());
            out.tau_z = clamped_input(tz, self.plan[0], &self.heading);
            out.tau_x = clamped_input(tx, self.plan[NU], &self.surge);
        } else if info.status == QpStatus::IterationLimit {
            // The budget exit, as the two MPCs take it: the last iterate made feasible.
            let x = from_xi::<T, NU, NUU, NC>(self.qp.solution());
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
            out.stages = stages;
            return out;
        }
        self.have_prev = true;
        out
    }

    /// eq (C9'): R and f of this tick start from the increments' weight alone,
    /// diag(r_z I, r_x I) in xi: r_x on dtau_x's diagonal, r_z on dtau_z,c's (c >= 1), and
    /// the row (1, .., 1, 1, 0, ..) of dtau_z,0 = xi_NUU + sum dtau_x folded in with weight
    /// r_z. R is kept as D^(1/2) Rbar (`d` the weights, `self.r` the unit upper-triangular
    /// Rbar) until [`finish_factor`](Self::finish_factor).
    fn start_factor(&mut self, d: &mut [T; NC]) {
        let z = T::zero();
        for (i, row) in self.r.iter_mut().enumerate() {
            *row = [z; NC];
            row[i] = T::one();
            d[i] = if i < NUU {
                self.surge.r
            } else if i == NUU {
                z
            } else {
                self.heading.r
            };
        }
        let mut w = [z; NC];
        for v in w[..=NUU].iter_mut() {
            *v = T::one();
        }
        fold_row_sqrt_free(d, &mut self.r, &mut w, self.heading.r, NUU + 1);
        self.f = [z; NC];
    }

    /// R = D^(1/2) Rbar, row by row: the factor of eq (C9') the QP is set up on.
    fn finish_factor(&mut self, d: &[T; NC]) {
        for (i, (row, di)) in self.r.iter_mut().zip(d.iter()).enumerate() {
            let sd = di.sqrt();
            for v in row[i..].iter_mut() {
                *v *= sd;
            }
        }
    }

    /// eq (C9'): output row s (the sensitivity of a predicted output to xi) with its error
    /// ebar along the nominal trajectory; the free response's error is e = ebar - s xibar
    /// (the nominal increments taken out), f += q e s', and the row to fold into R with
    /// weight q is returned. The row is zero past its first `p` entries (the increments that
    /// act by its sample), and R is still diagonal there (every row folded before ends at or
    /// before p): the rotations touch R's leading p x p block only
    /// ([`fold_rows_sqrt_free`]).
    fn output_row(&mut self, s: &[T; NC], ebar: T, q: T, nominal_xi: &[T; NC], p: usize) -> [T; NC] {
        let mut e = ebar;
        for (si, ni) in s[..p].iter().zip(nominal_xi[..p].iter()) {
            e -= *si * *ni;
        }
        for c in 0..p {
            self.f[c] += q * e * s[c];
        }
        // s is 0 past p (those columns are not marched yet).
        *s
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
            stages: CoupledStages::default(),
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

    /// The bounds of eq (C10') in xi: dtau_x's bounds on xi_0..NUU, none on xi_NUU (its
    /// bound, on dtau_z,0, is row NUU's, intersected with tau_z's first limit), dtau_z's on
    /// the rest; the rows tau_x's limits then tau_z's.
    fn bounds_xi(&self) -> ([T; NC], [T; NC], [T; NC], [T; NC]) {
        let [tx, tz] = self.tau_prev;
        let (h, s) = (&self.heading, &self.surge);
        let inf = T::one() / T::zero();
        let bound = |c: usize, vz: T, vx: T, v0: T| match c.cmp(&NUU) {
            core::cmp::Ordering::Less => vx,
            core::cmp::Ordering::Equal => v0,
            core::cmp::Ordering::Greater => vz,
        };
        let (lo0, hi0) = (
            (-h.tau_max - tz).max(-h.dtau_max),
            (h.tau_max - tz).min(h.dtau_max),
        );
        (
            core::array::from_fn(|c| bound(c, -h.dtau_max, -s.dtau_max, -inf)),
            core::array::from_fn(|c| bound(c, h.dtau_max, s.dtau_max, inf)),
            core::array::from_fn(|c| bound(c, -h.tau_max - tz, -s.tau_max - tx, lo0)),
            core::array::from_fn(|c| bound(c, h.tau_max - tz, s.tau_max - tx, hi0)),
        )
    }

    /// The Hessian H of the last QP (eq (C9)) in the increments [dtau_z; dtau_x]:
    /// H = (R T^-1)'(R T^-1) from the factor R of H_xi (eq (C10')).
    pub fn hessian_into(&self, h: &mut [[T; NC]; NC]) {
        // Column c of W = R T^-1 for the increment c: dtau_x,l -> R[:, l] - R[:, NUU],
        // dtau_z,0 -> R[:, NUU], dtau_z,c -> R[:, NUU + c].
        let col = |k: usize, c: usize| -> T {
            if c >= NU {
                self.r[k][c - NU] - self.r[k][NUU]
            } else {
                self.r[k][NUU + c]
            }
        };
        for i in 0..NC {
            for l in 0..NC {
                let mut s = T::zero();
                for k in 0..NC {
                    s += col(k, i) * col(k, l);
                }
                h[i][l] = s;
            }
        }
    }

    /// The constraint matrix of eq (C10): row i < NU sums the tau_z increments 0..=i, row
    /// NU + l the tau_x increments 0..=l.
    pub fn constraint_matrix_into(&self, a: &mut [[T; NC]; NC]) {
        for (i, row) in a.iter_mut().enumerate() {
            let start = if i < NU { 0 } else { NU };
            for (c, v) in row.iter_mut().enumerate() {
                *v = if c >= start && c <= i { T::one() } else { T::zero() };
            }
        }
    }

    /// The linear term f of the last QP, in the increments [dtau_z; dtau_x] (f_xi = T' f).
    pub fn linear_term(&self) -> &[T; NC] {
        &self.f_increments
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

/// eq (C10'): the increments [dtau_z; dtau_x] in xi = (dtau_x, dtau_z,0 - sum dtau_x,
/// dtau_z,1..).
fn to_xi<T: Real, const NU: usize, const NUU: usize, const NC: usize>(d: &[T; NC]) -> [T; NC] {
    let sx = d[NU..].iter().fold(T::zero(), |a, v| a + *v);
    core::array::from_fn(|c| match c.cmp(&NUU) {
        core::cmp::Ordering::Less => d[NU + c],
        core::cmp::Ordering::Equal => d[0] - sx,
        core::cmp::Ordering::Greater => d[c - NUU],
    })
}

/// eq (C10'): xi back to the increments [dtau_z; dtau_x] (dtau = T xi).
fn from_xi<T: Real, const NU: usize, const NUU: usize, const NC: usize>(xi: &[T; NC]) -> [T; NC] {
    let sx = xi[..NUU].iter().fold(T::zero(), |a, v| a + *v);
    core::array::from_fn(|c| {
        if c >= NU {
            xi[c - NU]
        } else if c == 0 {
            xi[NUU] + sx
        } else {
            xi[NUU + c]
        }
    })
}

/// The output rows of the horizon's tail in the 6-dimensional basis of eq (C6'): from
/// iteration `tail` on, every increment acts, E_j T = [Bd_j e_z 1' + Bd_j e_x 1_x'] (1_x
/// the indicator of xi's dtau_x columns), so S_j = P_j S_tail + p_j 1' + q_j 1_x'
/// (P_tail = I, p = q = 0; P_{j+1} = Ad_j P_j, p_{j+1} = Ad_j p_j + Bd_j e_z,
/// q_{j+1} = Ad_j q_j + Bd_j e_x), and an output row is s_j = k_j' V with
/// V = [S_tail; 1'; 1_x'] (6 x NC) and k_j that output's row of [P_j p_j q_j]. Their part
/// of eq (C9'), sum_j q s_j' s_j = V' (U'U) V and sum_j q e_j s_j' = V' phi, is gathered in
/// U (6 x 6, upper triangular, by Givens rotations of the rows sqrt(q) k_j) and phi, and
/// the 6 rows U V are folded into R at the end: 6 folds of NC-long rows instead of one per
/// output row (40 for the paper's horizons), and a 4 x 6 march instead of the 4 x NC one
/// of eq (C6). (U is built with the square roots: it starts at 0, and the square-root-free
/// form of [`fold_row_sqrt_free`] would divide by a first row's entry however small it is,
/// the cancellation that follows costing 1e-7 of H in f64 on the paper run; U's rotations
/// are a few hundred, R's a thousand.)
struct TailFold<T, const NC: usize> {
    /// [P_j p_j q_j], 4 x 6.
    coef: [[T; 6]; NX],
    /// V xibar: the nominal increments in the basis (for e_j of eq (C9')).
    vn: [T; 6],
    /// U: sum_j q k_j k_j' = U'U.
    u: [[T; 6]; 6],
    /// phi = sum_j q e_j k_j.
    phi: [T; 6],
    started: bool,
}

impl<T: Real, const NC: usize> TailFold<T, NC> {
    fn new() -> Self {
        let z = T::zero();
        TailFold {
            coef: [[z; 6]; NX],
            vn: [z; 6],
            u: [[z; 6]; 6],
            phi: [z; 6],
            started: false,
        }
    }

    /// The basis from S_tail (`sens` before iteration `tail`) and the nominal xi.
    fn start<const NUU: usize>(&mut self, sens: &[[T; NC]; NX], nominal_xi: &[T; NC]) {
        for (l, row) in self.coef.iter_mut().enumerate() {
            *row = [T::zero(); 6];
            row[l] = T::one();
        }
        for l in 0..NX {
            self.vn[l] = dot(&sens[l], nominal_xi);
        }
        self.vn[4] = nominal_xi.iter().fold(T::zero(), |a, n| a + *n);
        self.vn[5] = nominal_xi[..NUU].iter().fold(T::zero(), |a, n| a + *n);
        self.started = true;
    }

    /// One sample of eq (C6'): [P p q] <- Ad_j [P p q] + [0, Bd_j e_z, Bd_j e_x].
    fn march(&mut self, ad: &[[T; NX]; NX], bd: &[[T; 2]; NX]) {
        let old = self.coef;
        for i in 0..NX {
            for c in 0..6 {
                let mut s = T::zero();
                for k in 0..NX {
                    s += ad[i][k] * old[k][c];
                }
                self.coef[i][c] = s;
            }
            self.coef[i][4] += bd[i][1];
            self.coef[i][5] += bd[i][0];
        }
    }

    /// Output `row` (U or PSI) of this sample with its nominal error ebar and weight q.
    fn output(&mut self, row: usize, ebar: T, q: T) {
        let k = self.coef[row];
        let e = ebar - dot(&k, &self.vn);
        let sq = q.sqrt();
        let mut w = [T::zero(); 6];
        for c in 0..6 {
            self.phi[c] += q * e * k[c];
            w[c] = sq * k[c];
        }
        // U starts at 0: a rotation whose pivot and entry are both 0 (or underflow) is none.
        for i in 0..6 {
            let rho = (self.u[i][i] * self.u[i][i] + w[i] * w[i]).sqrt();
            if !(rho > T::zero()) {
                continue;
            }
            let (c, s) = (self.u[i][i] / rho, w[i] / rho);
            self.u[i][i] = rho;
            for k in i + 1..6 {
                let (a, b) = (self.u[i][k], w[k]);
                self.u[i][k] = c * a + s * b;
                w[k] = c * b - s * a;
            }
        }
    }

    /// The rows U V into R and V' phi into f (eq (C9')).
    fn finish<const NUU: usize>(
        &self,
        sens: &[[T; NC]; NX],
        d: &mut [T; NC],
        rbar: &mut [[T; NC]; NC],
        f: &mut [T; NC],
    ) {
        if !self.started {
            return;
        }
        let in_basis = |k: &[T; 6]| -> [T; NC] {
            core::array::from_fn(|c| {
                let mut s = k[4];
                if c < NUU {
                    s += k[5];
                }
                for l in 0..NX {
                    s += k[l] * sens[l][c];
                }
                s
            })
        };
        for row in self.u.iter() {
            let mut w = in_basis(row);
            fold_row_sqrt_free(d, rbar, &mut w, T::one(), NC);
        }
        let g = in_basis(&self.phi);
        for (fc, gc) in f.iter_mut().zip(g.iter()) {
            *fc += *gc;
        }
    }
}

/// One row w with weight delta folded into a factor kept as D^(1/2) Rbar (Rbar unit upper
/// triangular, D diagonal): afterwards Rbar' D Rbar is the old one plus delta w'w. The
/// square-root-free Givens rotations of Gentleman (1973): per entry two multiply-adds
/// (w_k -= w_i Rbar_ik, Rbar_ik += sbar w_k) instead of the four multiplications of a
/// rotation, and no square root per rotation (the M4F's libm sqrtf is about 50
/// instructions; a tick folds some 1,200 rows' entries); the factor R = D^(1/2) Rbar of the
/// same matrix, to rounding, as [`fold_row`] builds. w is zero past its first `p` entries
/// and Rbar the identity there (every row folded before ends at or before p), so only the
/// leading p x p block is touched. w is used up; a rotation whose new weight is not
/// positive (0, or underflow) is skipped.
#[inline(always)]
fn fold_row_sqrt_free<T: Real, const N: usize>(
    d: &mut [T; N],
    rbar: &mut [[T; N]; N],
    w: &mut [T; N],
    mut delta: T,
    p: usize,
) {
    let p = p.min(N);
    for i in 0..p {
        let wi = w[i];
        if wi == T::zero() {
            continue;
        }
        let dn = d[i] + delta * wi * wi;
        if !(dn > T::zero()) {
            continue;
        }
        let sbar = delta * wi / dn;
        delta = delta * d[i] / dn;
        d[i] = dn;
        for (rk, wk) in rbar[i][i + 1..p].iter_mut().zip(w[i + 1..p].iter_mut()) {
            *wk -= wi * *rk;
            *rk += sbar * *wk;
        }
        if !(delta > T::zero()) {
            break;
        }
    }
}

/// [`fold_row_sqrt_free`] of R rows w_1, .., w_R (with their weights) one after the other,
/// in one pass over R: at row i the first row's rotation, then the second's on the row i
/// the first left, and so on. Row i of R is final for w_1 once w_1's rotation at i is done
/// (the later ones touch later rows), so these are the same operations on the same values
/// as R separate folds, the same bits, with each entry of R loaded and stored once per
/// pass instead of once per row (the M4F's head of the horizon folds its psi and u rows
/// this way: about a quarter fewer instructions).
#[inline(always)]
fn fold_rows_sqrt_free<T: Real, const N: usize, const R: usize>(
    d: &mut [T; N],
    rbar: &mut [[T; N]; N],
    mut rows: [(&mut [T; N], T); R],
    p: usize,
) {
    let p = p.min(N);
    for i in 0..p {
        // Each row's rotation at i: (w_i, sbar), or none (w_i 0, or a weight used up).
        let mut rot = [(T::zero(), T::zero(), false); R];
        for (k, (w, delta)) in rows.iter_mut().enumerate() {
            let wi = w[i];
            if wi == T::zero() || !(*delta > T::zero()) {
                continue;
            }
            let dn = d[i] + *delta * wi * wi;
            if !(dn > T::zero()) {
                continue;
            }
            let sbar = *delta * wi / dn;
            *delta = *delta * d[i] / dn;
            d[i] = dn;
            rot[k] = (wi, sbar, true);
        }
        let row = &mut rbar[i];
        for c in i + 1..p {
            let mut r = row[c];
            for (k, (w, _)) in rows.iter_mut().enumerate() {
                let (wi, sbar, on) = rot[k];
                if on {
                    w[c] -= wi * r;
                    r += sbar * w[c];
                }
            }
            row[c] = r;
        }
    }
}

#[inline(always)]
fn dot<T: Real, const N: usize>(a: &[T; N], b: &[T; N]) -> T {
    a.iter().zip(b.iter()).fold(T::zero(), |s, (x, y)| s + *x * *y)
}
