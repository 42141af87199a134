//! The incremental (velocity-form) linear MPC that both controllers share: the heading MPC
//! of eqs (15)-(20) and the surge MPC of eqs (22)-(25) and (26)-(29) are one formulation
//! with different models and sizes.
//!
//! The paper augments the sampled model x_{k+1} = Ad x_k + Bd tau_k with the last input,
//! z = [x; tau_{k-1}], A = [[Ad, Bd], [0, 1]], B = [Bd; 1] (eq (15a), eq (22a)), and corrects the
//! prediction with the disturbance d_k = z_k - (A z_{k-1} + B dtau_{k-1}) (eq (19), eq (23)).
//! The tau row of that model is exact (tau is known), so its part of d is always zero; the
//! code keeps x and tau_{k-1} apart instead of building the augmented matrices, which is the
//! same model with less arithmetic. With the increments held at zero after the control
//! horizon Nu, the output's response to the increments is the lower-triangular Toeplitz
//! matrix Theta of eq (18), whose entries are the step-response coefficients
//! s_m = c' sum_{i<=m} Ad^i Bd. The free response P z_k + E d_k of eq (18) is rolled out
//! recursively, so neither P nor E is stored.
//!
//! An optional known input sequence w_j (MBD's predicted added resistance pc, an
//! acceleration) enters the state update through a gain vector e:
//! x_{k+j+1} = Ad x_{k+j} + Bd tau_{k+j} + e w_j + d_k.

use crate::qp::{ActiveSetQp, QpData, QpInfo, QpSettings, QpStatus, Start};
#[cfg(not(feature = "no-prepare-ahead"))]
use crate::qp::{QpSetup, SetupStage};
use crate::real::{wrap_angle, Real};

/// The sampled linear model of one MPC: state x (NS), scalar input tau, scalar output c'x.
#[derive(Clone, Copy, Debug)]
pub struct LinearModel<T, const NS: usize> {
    /// State matrix Ad of the sampled model (row-major: `ad[i][j]` is row i, column j):
    /// e^{Ac Ts} of eq (14) for heading, A1 of eq (21) for surge.
    pub ad: [[T; NS]; NS],
    /// Input vector Bd of the sampled model: eq (14) for heading, B1 = G a7 of eq (21) for
    /// surge.
    pub bd: [T; NS],
    /// Output row C (eq (15b), eq (22b)).
    pub c: [T; NS],
    /// Gain of the known input sequence (zero where there is none).
    pub e: [T; NS],
    /// Index of a state that is an angle: its disturbance residual is wrapped to (-pi, pi].
    pub angle_state: Option<usize>,
}

impl<T: Real, const NS: usize> LinearModel<T, NS> {
    /// x_{k+1} = Ad x + Bd tau + e w: the state update of eqs (14)/(15a) (heading), (21)
    /// (SMPC) and (26a) (MBD, w = pc).
    pub fn propagate(&self, x: &[T; NS], tau: T, w: T) -> [T; NS] {
        let mut out = [T::zero(); NS];
        for (i, o) in out.iter_mut().enumerate() {
            let mut s = self.bd[i] * tau + self.e[i] * w;
            for j in 0..NS {
                s += self.ad[i][j] * x[j];
            }
            *o = s;
        }
        out
    }
}

/// Weights and input limits of one MPC: cost q |y - y_ref|^2 + r |dtau|^2 (eq (16), eq (24))
/// subject to |dtau| <= dtau_max (eq (17a), eq (25a)) and |tau| <= tau_max (eq (17b), eq (25b)).
///
/// The units follow the MPC: for heading y = psi (rad) and tau = tau_z (N), for surge
/// y = u (m/s) and tau = tau_x (N). The paper scenario's tuning
/// ([`paper_config`](crate::selftest::paper_config), the tools' defaults): Q = R = I
/// (q = r = 1, the paper's) for both; |tau_z| <= 1 N, |dtau_z| <= 0.5 N; |tau_x| <= 5 N,
/// |dtau_x| <= 5 N.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MpcTuning<T> {
    /// Output weight q (Q = q I): cost per unit squared tracking error over the prediction
    /// horizon. Positive and finite.
    pub q: T,
    /// Increment weight r (R = r I): cost per unit squared input increment over the control
    /// horizon. Positive and finite.
    pub r: T,
    /// Input limit |tau| <= tau_max (eq (17b), eq (25b)), N. Positive and finite.
    pub tau_max: T,
    /// Limit on the input increment per sample |dtau| <= dtau_max (eq (17a), eq (25a)),
    /// N per Ts. Positive and finite.
    pub dtau_max: T,
}

/// What one MPC step produced.
#[derive(Clone, Copy, Debug, Default)]
pub struct MpcStep<T> {
    /// The input to apply, tau_k = tau_{k-1} + dtau_k.
    pub tau: T,
    /// The first increment dtau_k.
    pub dtau: T,
    /// What the QP solve did (status, iterations, active set).
    pub qp: QpInfo,
    /// True if the QP failed (neither optimal nor stopped by its budget) and the increment
    /// came from the previous plan, shifted and clamped.
    pub fallback: bool,
    /// True if the QP used up its budget of working-set changes
    /// ([`QpSettings::max_iter`]): the increment came from the solver's last iterate made
    /// feasible ([`feasible_plan`]), and the next tick's solve resumes from its working set.
    pub budget_exit: bool,
}

/// The output reference over the prediction horizon: `value` for the predicted outputs
/// y_{k+j+1}, j < `from`, and `next` from j = `from` on. [`Reference::held`] is the paper's
/// reference, one value held over the horizon (eq (16), eq (24)); a step within the horizon
/// is the heading MPC's preview of the next leg
/// ([`GuidanceConfig::preview`](crate::GuidanceConfig::preview)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reference<T> {
    /// The reference before the step.
    pub value: T,
    /// The reference from the step on.
    pub next: T,
    /// The index j of the first predicted output y_{k+j+1} that takes `next`.
    pub from: usize,
}

impl<T: Copy> Reference<T> {
    /// One value held over the whole horizon.
    pub fn held(value: T) -> Self {
        Reference {
            value,
            next: value,
            from: usize::MAX,
        }
    }
}

/// The incremental MPC with prediction horizon NP and control horizon NU.
#[derive(Clone, Debug)]
pub struct IncrementalMpc<T, const NS: usize, const NP: usize, const NU: usize> {
    model: LinearModel<T, NS>,
    tuning: MpcTuning<T>,
    /// Step-response coefficients s_m, m = 0..NP-1: the entries of Theta in eq (18).
    step_response: [T; NP],
    qp: ActiveSetQp<T, NU, NU>,
    configured: bool,
    /// eq (19) / eq (23): the disturbance estimate, held over the horizon.
    disturbance: [T; NS],
    x_prev: [T; NS],
    tau_applied_prev: T,
    known_prev: T,
    have_prev: bool,
    /// Data of the last QP (for export and diagnostics).
    f: [T; NU],
    tau_prev: T,
    plan: [T; NU],
    /// The next operating point's model and Hessian factor, built ahead a slice at a time.
    ahead: Ahead<T, NS, NP, NU>,
}

/// A model and its QP setup, built ahead of their use: the step response at once, then the
/// rows of Theta folded into the Hessian factor R a slice at a time, then the QP's setup on
/// that factor (R^-1, the normalized rows, the x-space directions) in two stages
/// ([`IncrementalMpc::advance`]), so that the work of a change of operating point need not
/// land on one tick.
#[derive(Clone, Debug)]
struct Ahead<T, const NS: usize, const NP: usize, const NU: usize> {
    model: LinearModel<T, NS>,
    tuning: MpcTuning<T>,
    step_response: [T; NP],
    /// The QP setup on the new factor; its factor R is written first. Without the feature
    /// `prepare-ahead` there is none (14.6 KB in f32 for the paper's heading MPC): the
    /// factor and the setup are built at the change itself, in the QP's own setup.
    #[cfg(not(feature = "no-prepare-ahead"))]
    setup: QpSetup<T, NU, NU>,
    /// Rows of Theta folded into the factor so far (NP: the factor is complete).
    rows_done: usize,
    /// A preparation is under way or finished and not yet adopted (an adopted one is spent:
    /// its slot then holds the setup swapped out, which must not be adopted back).
    pending: bool,
}

impl<T: Real, const NS: usize, const NP: usize, const NU: usize> IncrementalMpc<T, NS, NP, NU> {
    /// An MPC with no model yet; [`configure`](Self::configure) it before stepping.
    pub fn new(settings: QpSettings<T>) -> Self {
        let z = T::zero();
        // No model yet: zeros, unit weights (replaced by the first configure).
        let model = LinearModel {
            ad: [[z; NS]; NS],
            bd: [z; NS],
            c: [z; NS],
            e: [z; NS],
            angle_state: None,
        };
        let tuning = MpcTuning {
            q: T::one(),
            r: T::one(),
            tau_max: T::one(),
            dtau_max: T::one(),
        };
        IncrementalMpc {
            model,
            tuning,
            step_response: [z; NP],
            qp: ActiveSetQp::new(settings),
            configured: false,
            disturbance: [z; NS],
            x_prev: [z; NS],
            tau_applied_prev: z,
            known_prev: z,
            have_prev: false,
            f: [z; NU],
            tau_prev: z,
            plan: [z; NU],
            ahead: Ahead {
                model,
                tuning,
                step_response: [z; NP],
                #[cfg(not(feature = "no-prepare-ahead"))]
                setup: QpSetup::new(),
                rows_done: 0,
                pending: false,
            },
        }
    }

    /// Sets the model and tuning, and builds and factors the Hessian S = Theta' Q Theta + R
    /// of eq (20). The disturbance estimate is kept (it carries over an operating-point
    /// change), and so is the QP's working set: the first solve after a re-linearization
    /// starts from the last tick's active set (see the README's Performance section).
    ///
    /// The same as [`prepare`](Self::prepare), [`advance`](Self::advance) to the end and
    /// [`adopt`](Self::adopt), which is how it is done: a change prepared ahead over several
    /// ticks and one made at once give the same bits.
    pub fn configure(&mut self, model: LinearModel<T, NS>, tuning: MpcTuning<T>) -> QpStatus {
        self.prepare(model, tuning);
        self.adopt()
    }

    /// Starts building the model and QP setup of another operating point beside the one in
    /// use: the step response of `model` now (the entries of Theta in eq (18), NP products
    /// with the NS x NS state matrix), the factor's rows and the setup on it with
    /// [`advance`](Self::advance). The MPC keeps running on its current model meanwhile.
    pub fn prepare(&mut self, model: LinearModel<T, NS>, tuning: MpcTuning<T>) {
        let a = &mut self.ahead;
        a.model = model;
        a.tuning = tuning;
        // s_m = c' sum_{i<=m} Ad^i Bd.
        let mut x = model.bd;
        let mut acc = [T::zero(); NS];
        for m in 0..NP {
            for i in 0..NS {
                acc[i] += x[i];
            }
            a.step_response[m] = dot(&model.c, &acc);
            x = model.propagate(&x, T::zero(), T::zero());
        }
        #[cfg(not(feature = "no-prepare-ahead"))]
        hessian_factor_start(&a.tuning, a.setup.begin_cumulative());
        a.rows_done = 0;
        a.pending = true;
    }

    /// The next slice of the preparation: up to `rows` more rows of Theta folded into the
    /// factor (each row costs about NU^2 multiply-adds) while any are left, else the next
    /// stage of the QP setup on it (each about NU^3/6 multiply-adds). True once nothing is
    /// left to do (the setup complete, or its factor refused: [`adopt`](Self::adopt) says).
    ///
    /// With the feature `no-prepare-ahead` there is nothing to do ahead (true at once): the
    /// factor and the setup are [`adopt`](Self::adopt)'s.
    pub fn advance(&mut self, rows: usize) -> bool {
        let a = &mut self.ahead;
        if !a.pending {
            return true;
        }
        #[cfg(feature = "no-prepare-ahead")]
        {
            let _ = rows;
            a.rows_done = NP;
            true
        }
        #[cfg(not(feature = "no-prepare-ahead"))]
        if a.rows_done < NP {
            let end = (a.rows_done + rows.max(1)).min(NP);
            hessian_factor_rows(
                &a.step_response,
                &a.tuning,
                a.rows_done..end,
                a.setup.factor_mut(),
            );
            a.rows_done = end;
            false
        } else {
            a.setup.advance() != Ok(false)
        }
    }

    /// Whether the preparation is finished (see [`advance`](Self::advance)).
    pub fn prepared_complete(&self) -> bool {
        #[cfg(not(feature = "no-prepare-ahead"))]
        let setup_done = !matches!(
            self.ahead.setup.stage(),
            SetupStage::Factor | SetupStage::Inverted
        );
        #[cfg(feature = "no-prepare-ahead")]
        let setup_done = true;
        self.ahead.pending && self.ahead.rows_done == NP && setup_done
    }

    /// Switches to the prepared model (completing its preparation first, if it is not) and
    /// its QP setup, keeping the working set (see [`configure`](Self::configure)). If the
    /// prepared factor is refused, the MPC is left as it was (without the feature
    /// `prepare-ahead`, its model is, its QP has no setup until the next adopt) and the
    /// status says why; with
    /// nothing prepared (or a preparation already adopted) it is [`QpStatus::NotSetUp`] and
    /// the MPC is left as it was.
    pub fn adopt(&mut self) -> QpStatus {
        if !self.ahead.pending {
            return QpStatus::NotSetUp;
        }
        // The factor's rows, then the setup's two stages: at most four calls.
        for _ in 0..4 {
            if self.advance(NP) {
                break;
            }
        }
        let a = &mut self.ahead;
        #[cfg(not(feature = "no-prepare-ahead"))]
        let status: QpStatus = self.qp.adopt_setup_warm(&mut a.setup).into();
        // Without a second setup: the factor and the setup in the QP's own, the same
        // operations in the same order as the prepared path's (the same bits; the
        // firmware built with `no-prepare-ahead` reproduces the paper self-test's digest),
        // all on this tick. A refused factor leaves the QP without a setup; the controller
        // then configures the old operating point again.
        #[cfg(feature = "no-prepare-ahead")]
        let status = {
            let (sr, tuning) = (&a.step_response, &a.tuning);
            QpStatus::from(
                self.qp
                    .setup_factored_cumulative_warm(|r| hessian_factor(sr, tuning, r)),
            )
        };
        if status == QpStatus::Optimal {
            a.pending = false;
            self.model = a.model;
            self.tuning = a.tuning;
            self.step_response = a.step_response;
            self.configured = true;
        }
        status
    }

    /// eq (20): S = Theta' Q Theta + R with Q = q I, R = r I; `Theta[j][i] = s_{j-i}` for j >= i.
    pub fn hessian_into(&self, h: &mut [[T; NU]; NU]) {
        for i in 0..NU {
            for l in i..NU {
                let mut s = T::zero();
                for j in l..NP {
                    s += self.step_response[j - i] * self.step_response[j - l];
                }
                let v = self.tuning.q * s + if i == l { self.tuning.r } else { T::zero() };
                h[i][l] = v;
                h[l][i] = v;
            }
        }
    }

    /// The upper-triangular factor R of S = R'R (eq (20)); see [`hessian_factor`].
    pub fn hessian_factor_into(&self, r: &mut [[T; NU]; NU]) {
        hessian_factor(&self.step_response, &self.tuning, r);
    }

    /// The constraint matrix of the last QP: row i is the cumulative sum of increments 0..=i.
    pub fn constraint_matrix_into(&self, a: &mut [[T; NU]; NU]) {
        for (i, row) in a.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = if j <= i { T::one() } else { T::zero() };
            }
        }
    }

    /// The linear term f of the last QP.
    pub fn linear_term(&self) -> &[T; NU] {
        &self.f
    }

    /// The bounds of the last QP: (lb, ub, lbA, ubA) of eqs (17) / (25) and (29).
    pub fn bounds(&self) -> ([T; NU], [T; NU], [T; NU], [T; NU]) {
        let t = &self.tuning;
        (
            [-t.dtau_max; NU],
            [t.dtau_max; NU],
            [-t.tau_max - self.tau_prev; NU],
            [t.tau_max - self.tau_prev; NU],
        )
    }

    /// The optimal increment sequence of the last step (dtau*).
    pub fn plan(&self) -> &[T; NU] {
        &self.plan
    }

    /// The model in use.
    pub fn model(&self) -> &LinearModel<T, NS> {
        &self.model
    }

    /// The tuning in use.
    pub fn tuning(&self) -> &MpcTuning<T> {
        &self.tuning
    }

    /// The disturbance estimate d_k of the last step.
    pub fn disturbance(&self) -> &[T; NS] {
        &self.disturbance
    }

    /// The step-response coefficients (the entries of Theta).
    pub fn step_response(&self) -> &[T; NP] {
        &self.step_response
    }

    /// Forgets the disturbance estimate and the previous sample (a restart).
    pub fn reset(&mut self) {
        self.disturbance = [T::zero(); NS];
        self.have_prev = false;
        self.qp.clear_working_set();
        self.plan = [T::zero(); NU];
    }

    /// One MPC step, eqs (18)-(20) (heading), (23)-(25) (SMPC), (27)-(29) (MBD): x_k
    /// measured, tau_prev the input applied over the last interval, the output reference
    /// y_ref held over the horizon, and the known input sequence (zeros for none; entries
    /// past its end hold its last value).
    pub fn step(&mut self, x: &[T; NS], tau_prev: T, y_ref: T, known: &[T]) -> MpcStep<T> {
        self.step_to(x, tau_prev, Reference::held(y_ref), known)
    }

    /// [`step`](Self::step) toward a reference that may step within the horizon.
    pub fn step_to(&mut self, x: &[T; NS], tau_prev: T, y_ref: Reference<T>, known: &[T]) -> MpcStep<T> {
        let known_at = |j: usize| -> T {
            match known.get(j) {
                Some(v) => *v,
                None => known.last().copied().unwrap_or(T::zero()),
            }
        };
        // eq (19) / eq (23) / eq (27): d_k = x_k - (Ad x_{k-1} + Bd tau_{k-1} + e w_{k-1}).
        if self.have_prev {
            let pred = self
                .model
                .propagate(&self.x_prev, self.tau_applied_prev, self.known_prev);
            for i in 0..NS {
                let mut res = x[i] - pred[i];
                if self.model.angle_state == Some(i) {
                    res = wrap_angle(res);
                }
                self.disturbance[i] = res;
            }
        }
        // eq (18): free response P z_k + E d_k, rolled out; err_j = y_{k+j+1} - y_ref.
        let mut err = [T::zero(); NP];
        let mut xf = *x;
        for (j, e) in err.iter_mut().enumerate() {
            let mut next = self.model.propagate(&xf, tau_prev, known_at(j));
            for i in 0..NS {
                next[i] += self.disturbance[i];
            }
            xf = next;
            *e = dot(&self.model.c, &xf) - y_ref.value;
        }
        // A reference that steps within the horizon: the later errors against `next` (a
        // separate pass, so that a held reference costs nothing more).
        if let Some(tail) = err.get_mut(y_ref.from..) {
            let step = y_ref.next - y_ref.value;
            for e in tail {
                *e -= step;
            }
        }
        // eq (20): f = Theta' Q (P z_k + E d_k - y_ref).
        for i in 0..NU {
            let mut s = T::zero();
            for j in i..NP {
                s += self.step_response[j - i] * err[j];
            }
            self.f[i] = self.tuning.q * s;
        }
        self.tau_prev = tau_prev;
        let (lb, ub, lba, uba) = self.bounds();
        let info = if self.configured {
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
                status: QpStatus::NotSetUp,
                ..QpInfo::default()
            }
        };
        let mut out = MpcStep {
            qp: info,
            ..MpcStep::default()
        };
        if info.status == QpStatus::Optimal {
            self.plan = *self.qp.solution();
            out.dtau = clamped_input(tau_prev, self.plan[0], &self.tuning) - tau_prev;
        } else if info.status == QpStatus::IterationLimit {
            // The budget exit. The dual iterate meets its working set's constraints and
            // is on its way to the optimum through constraints taken in by how much they
            // were violated, the largest first: made feasible, it is a better plan than the
            // last tick's, shifted, when the reference has just turned (the only ticks that
            // need many changes). The working set and its factor stay, so the next tick's
            // warm start resumes the interrupted solve.
            self.plan = feasible_plan(self.qp.solution(), tau_prev, &self.tuning);
            out.dtau = self.plan[0];
            out.budget_exit = true;
        } else {
            // Fallback: the previous plan shifted by one tick, clamped to the limits.
            let candidate = if NU > 1 { self.plan[1] } else { T::zero() };
            let candidate = if candidate.is_finite() {
                candidate
            } else {
                T::zero()
            };
            out.dtau = clamped_input(tau_prev, candidate, &self.tuning) - tau_prev;
            out.fallback = true;
            self.plan.copy_within(1.., 0);
            if let Some(last) = self.plan.last_mut() {
                *last = T::zero();
            }
            self.qp.clear_working_set();
        }
        out.tau = tau_prev + out.dtau;
        self.x_prev = *x;
        self.tau_applied_prev = out.tau;
        self.known_prev = known_at(0);
        self.have_prev = true;
        out
    }

    /// Rolls the last plan out through the model (with the disturbance estimate, as eq (15a)
    /// does): states x_{k+1}, ..., x_{k+K} from x_k, for MBD's step (1) in section 3.2.
    pub fn predict_states<const K: usize>(&self, x: &[T; NS], tau_prev: T, out: &mut [[T; NS]; K]) {
        let mut xs = *x;
        let mut tau = tau_prev;
        for (j, o) in out.iter_mut().enumerate() {
            if let Some(d) = self.plan.get(j) {
                tau += *d;
            }
            let mut next = self.model.propagate(&xs, tau, T::zero());
            for i in 0..NS {
                next[i] += self.disturbance[i];
            }
            xs = next;
            *o = xs;
        }
    }
}

/// A plan of increments that meets eq (17) / (25) exactly, from one that may not: each
/// increment in turn clamped to |dtau| <= dtau_max, then to the input limit
/// |tau_{k-1} + sum dtau| <= tau_max given the increments before it (a NaN increment is 0).
/// Where tau_prev is within the input limit, clamping the sum moves the increment toward
/// zero, so the increment limit still holds: the plan is feasible by construction.
pub fn feasible_plan<T: Real, const NU: usize>(x: &[T; NU], tau_prev: T, t: &MpcTuning<T>) -> [T; NU] {
    let mut plan = [T::zero(); NU];
    let mut tau = tau_prev;
    for (p, xi) in plan.iter_mut().zip(x.iter()) {
        let next = clamped_input(tau, if xi.isnan() { T::zero() } else { *xi }, t);
        *p = next - tau;
        tau = next;
    }
    plan
}

/// The input after increment `d` from `tau_prev` within the limits of eq (17) / (25): the
/// increment clamped to |dtau| <= dtau_max (17a)/(25a), then the input to |tau| <= tau_max
/// (17b)/(25b). Every command the MPC gives passes through it: the solver's plan meets the
/// limits only to its tolerance (a few ulps), the actuator gets them exactly.
#[inline]
pub(crate) fn clamped_input<T: Real>(tau_prev: T, d: T, t: &MpcTuning<T>) -> T {
    (tau_prev + d.max(-t.dtau_max).min(t.dtau_max))
        .max(-t.tau_max)
        .min(t.tau_max)
}

/// The upper-triangular factor R of S = R'R (eq (20)), from the square root
/// S = [sqrt(q) Theta; sqrt(r) I]' [sqrt(q) Theta; sqrt(r) I]: start from sqrt(r) I and
/// fold in the rows of sqrt(q) Theta one by one with Givens rotations. Never forms S, so
/// its accuracy follows cond(R), not cond(S) = cond(R)^2 (3.9e6 for the paper's heading QP).
pub fn hessian_factor<T: Real, const NP: usize, const NU: usize>(
    step_response: &[T; NP],
    tuning: &MpcTuning<T>,
    r: &mut [[T; NU]; NU],
) {
    hessian_factor_start(tuning, r);
    hessian_factor_rows(step_response, tuning, 0..NP, r);
}

/// The start of [`hessian_factor`]: R = sqrt(r) I.
fn hessian_factor_start<T: Real, const NU: usize>(tuning: &MpcTuning<T>, r: &mut [[T; NU]; NU]) {
    let sr = tuning.r.sqrt();
    for (i, row) in r.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = if i == j { sr } else { T::zero() };
        }
    }
}

/// Rows `rows` of sqrt(q) Theta folded into R (in order: the same rotations whether the
/// rows come all at once or a slice at a time).
fn hessian_factor_rows<T: Real, const NP: usize, const NU: usize>(
    step_response: &[T; NP],
    tuning: &MpcTuning<T>,
    rows: core::ops::Range<usize>,
    r: &mut [[T; NU]; NU],
) {
    let sq = tuning.q.sqrt();
    for j in rows {
        // Row j of Theta: s_{j-i} for i <= j.
        let mut w = [T::zero(); NU];
        for (i, wi) in w.iter_mut().enumerate() {
            if i <= j {
                *wi = sq * step_response[j - i];
            }
        }
        fold_row(r, &mut w);
    }
}

/// One row w of a Hessian's square root folded into its upper-triangular factor R with
/// Givens rotations: afterwards R'R is the old R'R + w'w (w is used up). The heading and
/// surge factors of eq (20) fold the rows of Theta, the coupled MPC's (docs/model.md,
/// eq (C9)) the rows of its two output sensitivities.
#[inline(always)]
pub(crate) fn fold_row<T: Real, const NU: usize>(r: &mut [[T; NU]; NU], w: &mut [T; NU]) {
    for i in 0..NU {
        if w[i] == T::zero() {
            continue;
        }
        let rho = (r[i][i] * r[i][i] + w[i] * w[i]).sqrt();
        let (c, s) = (r[i][i] / rho, w[i] / rho);
        r[i][i] = rho;
        for k in i + 1..NU {
            let (a, b) = (r[i][k], w[k]);
            r[i][k] = c * a + s * b;
            w[k] = c * b - s * a;
        }
    }
}

#[inline]
fn dot<T: Real, const N: usize>(a: &[T; N], b: &[T; N]) -> T {
    a.iter().zip(b.iter()).fold(T::zero(), |s, (x, y)| s + *x * *y)
}
