//! The solve: checks and the unconstrained optimum, the early exit, the warm start, then the
//! dual active-set iteration as a loop of its steps (the step toward lambda*, removing the
//! member that blocks it, or taking the full step and adding the most violated constraint,
//! until none is violated).

use super::working_set::{AddOutcome, Degeneracy};
use super::{ActiveSetQp, ConstraintId, QpData, QpInfo, QpStatus, SetupStage, Start};
use crate::real::Real;

impl<T: Real, const N: usize, const M: usize> ActiveSetQp<T, N, M> {
    /// Solves for a new linear term and new bounds ([`QpData`]). [`Start::Warm`] starts
    /// from the working set of the previous solve (with its factorization);
    /// [`Start::Cold`] from the empty set.
    ///
    /// # Certificate
    ///
    /// An `Optimal` is returned only after its KKT conditions are checked in the caller's
    /// terms, with tolerances relative to the data ([`QpSettings::certify_tol`]): every
    /// side of every constraint met to the tolerance times 1 + |b| + sum |a_j x_j|, the
    /// working set's members active with multipliers of the right sign, and the
    /// stationarity residual small. A failed check rebuilds the working set's factor and
    /// resumes once, then gives [`QpStatus::Inaccurate`].
    ///
    /// If the setup regularized a semidefinite H (see [`QpSettings::eps_prox`]), the solve
    /// is a sequence of proximal-point iterations: x_{k+1} solves the QP with H + eps I and
    /// the linear term f - eps x_k (from x_0 = 0, or the last solution if warm), each
    /// warm-started from the one before (only the linear term changes, so the factor
    /// stays), until eps |x_{k+1} - x_k|_inf is within dual_tol of the size of the terms
    /// of H x + f + A' mu: the stationarity error of the original problem at x_{k+1} with
    /// the last multipliers is exactly eps (x_k - x_{k+1}). A step repeated exactly is
    /// checked as a direction of unboundedness ([`QpStatus::Unbounded`]). The working-set
    /// changes of all of them count against one budget (each iteration at least one).
    ///
    /// [`QpSettings::eps_prox`]: super::QpSettings::eps_prox
    /// [`QpSettings::certify_tol`]: super::QpSettings::certify_tol
    /// [`QpData`]: super::QpData
    /// [`Start::Warm`]: super::Start::Warm
    /// [`Start::Cold`]: super::Start::Cold
    pub fn solve(&mut self, data: &QpData<'_, T, N, M>, start: Start) -> QpInfo {
        let QpData { f, lb, ub, lba, uba } = *data;
        let warm = start == Start::Warm;
        self.ray = false;
        let info = if self.prox > T::zero() {
            self.solve_proximal(f, lb, ub, lba, uba, warm)
        } else {
            let c = self.setup.f_scale;
            self.solve_once(f, c, lb, ub, lba, uba, warm, self.settings.max_iter)
        };
        self.last = info.status;
        info
    }

    /// The proximal-point iterations of [`solve`](Self::solve) for a semidefinite H.
    #[inline(never)]
    fn solve_proximal(
        &mut self,
        f: &[T; N],
        lb: &[T; N],
        ub: &[T; N],
        lba: &[T; M],
        uba: &[T; M],
        warm: bool,
    ) -> QpInfo {
        let eps = self.prox;
        let c = self.setup.f_scale;
        let mut xk = if warm { self.x } else { [T::zero(); N] };
        let mut fk = [T::zero(); N];
        // The last step, in the solver (not this frame: the proximal path is on the
        // microcontroller's static stack bound, 8 KiB, even where no MPC takes it).
        self.prox_step = [T::zero(); N];
        let mut spent: u16 = 0;
        let mut warm_k = warm;
        // The stationarity error eps (x_k - x_{k+1}) is small against the problem's own
        // scale: the linear term's and the multipliers' (both in the solver's scaling, so
        // the test is the same at any scale of H and f).
        let f_size = (0..N).fold(T::zero(), |m, i| m.max((f[i] * c).abs()));
        loop {
            for i in 0..N {
                fk[i] = f[i] * c - eps * xk[i];
            }
            let left = self.settings.max_iter.saturating_sub(spent);
            let mut info = self.solve_once(&fk, T::one(), lb, ub, lba, uba, warm_k, left);
            spent = spent.saturating_add(info.iterations.max(1));
            info.iterations = spent.min(self.settings.max_iter);
            info.early_exit = false;
            if info.status != QpStatus::Optimal {
                return info;
            }
            let dx = (0..N).fold(T::zero(), |m, i| m.max((self.x[i] - xk[i]).abs()));
            // The size of the terms of H x + f + A' mu (|H x| is within the other two's sum
            // at a stationary point), with the floor |H| (an x of unit size, as the
            // certificate's primal floor: TAME of the Maros-Meszaros set has f = 0 and
            // mu = 0 at its optimum). Not |H| |x|: for an x run far out along a null
            // direction of H that let an unbounded problem's drift pass as converged.
            let size = f_size.max(self.multiplier_terms()).max(self.h_size);
            if eps * dx <= self.settings.dual_tol * size {
                return info;
            }
            // The same step twice (to the certificate's tolerance): x runs off along a
            // direction of H's null space; if it is a certified one, the problem is
            // unbounded.
            let mut same = true;
            for i in 0..N {
                let d = self.x[i] - xk[i];
                if !((d - self.prox_step[i]).abs() <= self.settings.certify_tol * dx) {
                    same = false;
                }
                self.prox_step[i] = d;
            }
            if same && self.certify_ray(f, lb, ub, lba, uba) {
                info.status = QpStatus::Unbounded;
                return info;
            }
            if spent >= self.settings.max_iter {
                info.status = QpStatus::IterationLimit;
                return info;
            }
            xk = self.x;
            warm_k = true;
        }
    }

    /// One solve of the QP as set up, within `max_iter` working-set changes.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn solve_once(
        &mut self,
        f: &[T; N],
        f_scale: T,
        lb: &[T; N],
        ub: &[T; N],
        lba: &[T; M],
        uba: &[T; M],
        warm: bool,
        max_iter: u16,
    ) -> QpInfo {
        let mut info = QpInfo::default();
        // What a warm re-setup spent of this solve's budget (see `setup_factored_cumulative_warm`).
        let budget = max_iter.saturating_sub(core::mem::take(&mut self.charged));
        if self.setup.stage != SetupStage::Done {
            info.status = QpStatus::NotSetUp;
            return info;
        }
        if !warm {
            self.nw = 0;
        }
        if let Err(status) = self.load_problem(f, f_scale, lb, ub, lba, uba) {
            info.status = status;
            return info;
        }
        self.unconstrained_optimum(f, f_scale);
        if let Some(certified) = self.early_exit() {
            // The unconstrained optimum is stationary by construction (two triangular
            // solves, backward stable); its feasibility is checked as every Optimal's is.
            info.status = if certified {
                QpStatus::Optimal
            } else {
                QpStatus::Inaccurate
            };
            info.early_exit = true;
            return info;
        }
        self.warm_start();
        if !warm {
            info.iterations = self.add_equalities(budget);
        }

        let mut degeneracy = Degeneracy::default();
        // A failed certificate rebuilds the working set's factor and resumes, once.
        let mut retried = false;
        info.status = loop {
            // The dual step toward lambda*, the multipliers of the working set taken as active:
            // partial if a member's multiplier reaches zero on the way, and that member leaves;
            self.solve_lambda_star();
            let mut alpha = T::one();
            if let Some(kb) = self.blocking_member(&mut alpha) {
                // The budget is checked where a change is to be made, so that a budget of
                // 0 checks the warm start (Optimal if it is, with no change made).
                if info.iterations >= budget {
                    break QpStatus::IterationLimit;
                }
                self.remove_blocking(kb, alpha, &mut degeneracy);
                info.iterations += 1;
                continue;
            }
            // else full, and the most violated constraint enters (none: the iterate is optimal
            // if the KKT check at it holds).
            self.full_step();
            degeneracy.full_step();
            let bland = degeneracy.bland(self.settings.bland_after);
            let Some((id, sign)) = self.entering_constraint(bland) else {
                if self.certified() {
                    break QpStatus::Optimal;
                }
                if retried || usize::from(info.iterations) + self.nw > usize::from(budget) {
                    break QpStatus::Inaccurate;
                }
                retried = true;
                info.iterations += self.refactor();
                continue;
            };
            if info.iterations >= budget {
                break QpStatus::IterationLimit;
            }
            info.iterations += 1;
            match self.add_constraint(id, sign, false, &mut degeneracy) {
                Err(status) => break status,
                Ok(AddOutcome::Restarted) => {
                    // Re-appending the members is a change each, within the budget.
                    if usize::from(info.iterations) + self.nw > usize::from(budget) {
                        break QpStatus::IterationLimit;
                    }
                    info.iterations += self.refactor();
                    continue;
                }
                Ok(_) => {}
            }
            if let Err(status) = self.add_more(bland, budget, &mut info, &mut degeneracy) {
                break status;
            }
        };
        if info.status != QpStatus::Optimal {
            // The returned x: the primal iterate of the last multipliers.
            self.update_primal();
        }
        info.active = self.nw as u16;
        info
    }

    /// Checks the data (finite f, no NaN bounds, lower <= upper) and takes the bounds in;
    /// every constraint is a candidate. Bad data clears the working set.
    #[inline(always)]
    fn load_problem(
        &mut self,
        f: &[T; N],
        f_scale: T,
        lb: &[T; N],
        ub: &[T; N],
        lba: &[T; M],
        uba: &[T; M],
    ) -> Result<(), QpStatus> {
        // A bound at INFINITE_BOUND or beyond on its own side (x >= 1e30, x <= -1e30) asks
        // for x beyond any finite value; on the other side it is never violated, and so
        // absent.
        let inf = T::of(crate::INFINITE_BOUND);
        // Folds without early exits (straight-line code on every solve); a NaN or an f
        // that does not stay finite in the solver's scale is InvalidInput before any
        // Infeasible.
        let (mut invalid, mut infeasible) = (false, false);
        for i in 0..N {
            invalid |= !(f[i] * f_scale).is_finite() | lb[i].isnan() | ub[i].isnan();
            infeasible |= (lb[i] > ub[i]) | (lb[i] >= inf) | (ub[i] <= -inf);
        }
        for i in 0..M {
            invalid |= lba[i].isnan() | uba[i].isnan();
            // An all-zero row constrains nothing but 0 itself.
            let zero_row_bad =
                (self.setup.row_scale[i] == T::zero()) & ((lba[i] > T::zero()) | (uba[i] < T::zero()));
            infeasible |= (lba[i] > uba[i]) | zero_row_bad | (lba[i] >= inf) | (uba[i] <= -inf);
        }
        if invalid || infeasible {
            self.nw = 0;
            return Err(if invalid {
                QpStatus::InvalidInput
            } else {
                QpStatus::Infeasible
            });
        }
        self.lb = *lb;
        self.ub = *ub;
        self.lba = *lba;
        self.uba = *uba;
        self.clear_skips();
        Ok(())
    }

    /// The unconstrained optimum x_unc = -R^-1 R^-T c f, and v = R^-T c f (c = f_scale).
    #[inline(always)]
    fn unconstrained_optimum(&mut self, f: &[T; N], c: T) {
        let mut t = [T::zero(); N];
        self.mul_rinv_t(f, c, &mut t);
        let s = self.mul_rinv(&t);
        for i in 0..N {
            self.x_unc[i] = -s[i];
        }
        self.v = t;
    }

    /// Early exit: whether the unconstrained optimum is feasible, and so the solution
    /// (checked against every constraint, the warm working set aside; if it is feasible,
    /// the working set is left empty), and if so whether it is certified.
    #[inline(always)]
    fn early_exit(&mut self) -> Option<bool> {
        self.x = self.x_unc;
        let (feasible, certified) = self.unconstrained_checks();
        if feasible {
            self.nw = 0;
            self.u = [T::zero(); N];
            return Some(certified);
        }
        None
    }

    /// Warm start: keep the working set and its factor, refresh the right-hand sides and
    /// start from the last solve's multipliers. Any lambda >= 0 is dual feasible, so the
    /// method may start there; the first dual step then goes from the old optimum toward
    /// the new lambda* and removes only the members whose multiplier crosses zero on the
    /// way. Starting from lambda = 0 instead blocks at a zero step on *every* member with
    /// a negative lambda*, which near a degenerate vertex (the plan saturated over the
    /// horizon, many multipliers near zero) is half the set, and a fresh start from the
    /// empty set re-adds every member. On the heading QPs of the built-in and randomized
    /// scenarios this takes far fewer working-set changes, in all and at most per QP, than
    /// the zero start that dropped a set most of whose lambda* were negative. A member whose
    /// bound is no longer finite leaves the set.
    #[inline(always)]
    fn warm_start(&mut self) {
        self.fwd_len = 0;
        let mut k = 0;
        while k < self.nw {
            let d = self.rhs(self.w_id[k], self.w_sign[k]);
            if d.is_finite() {
                self.w_rhs[k] = d;
                if !self.is_equality(self.w_id[k]) {
                    self.lam[k] = self.lam[k].max(T::zero());
                }
                k += 1;
            } else {
                self.remove_from_working_set(k);
            }
        }
    }

    /// A cold start takes every equality in first (multiplier 0, free in sign),
    /// as DAQP does with its equality constraints: they are active at the optimum whatever
    /// else is, and once in they never leave (see `is_equality`). One whose row is dependent
    /// on those before is left to the iteration (entering as the most violated, it is
    /// exchanged or found satisfied). Returns the working-set changes made (within `budget`).
    #[inline(never)]
    fn add_equalities(&mut self, budget: u16) -> u16 {
        let mut added = 0u16;
        // The sides compared directly: a scan of a few instructions per constraint (the
        // MPCs solve warm and do not pay even that).
        for id in 0..N + M {
            let equal = if id < N {
                self.lb[id] == self.ub[id]
            } else {
                self.lba[id - N] == self.uba[id - N]
            };
            if !equal {
                continue;
            }
            if added >= budget || self.nw >= N {
                break;
            }
            let id = id as ConstraintId;
            if self.is_equality(id) && self.try_append(id, 1, T::zero()) {
                self.w_rhs[self.nw - 1] = self.rhs(id, 1);
                added += 1;
            }
        }
        added
    }

    /// The dual tolerance for lambda*: the setting plus the rounding error the multipliers
    /// carry relative to their size.
    fn dual_tolerance(&self) -> T {
        let lam_size = self.lam_star[..self.nw]
            .iter()
            .fold(T::zero(), |m, v| m.max(v.abs()));
        self.settings.dual_tol + T::of(64.0) * T::EPS * lam_size
    }

    /// The step toward lambda*: if lambda* has a negative component, the member whose
    /// multiplier reaches zero first on the way from lambda, with the partial step length
    /// alpha to it in `alpha`; `None` if the full step is possible.
    #[inline(always)]
    fn blocking_member(&self, alpha: &mut T) -> Option<usize> {
        let mut blocking: Option<usize> = None;
        *alpha = T::one();
        let dual_tol = self.dual_tolerance();
        for k in 0..self.nw {
            // An equality's multiplier is free in sign: it never blocks.
            if self.lam_star[k] < -dual_tol && !self.is_equality(self.w_id[k]) {
                let denom = self.lam[k] - self.lam_star[k];
                let ak = if denom > T::zero() {
                    self.lam[k] / denom
                } else {
                    T::zero()
                };
                if blocking.is_none() || ak < *alpha {
                    *alpha = ak;
                    blocking = Some(k);
                }
            }
        }
        blocking
    }

    /// Removes a constraint: the partial step lambda += alpha (lambda* - lambda), after
    /// which member kb's multiplier is zero and it leaves the working set.
    #[inline(always)]
    fn remove_blocking(&mut self, kb: usize, alpha: T, degeneracy: &mut Degeneracy) {
        for k in 0..self.nw {
            self.lam[k] += alpha * (self.lam_star[k] - self.lam[k]);
        }
        let removed = self.w_id[kb];
        self.remove_from_working_set(kb);
        if degeneracy.removed(removed, alpha <= T::EPS) {
            // The constraint just added leaves again at once: its violation was
            // rounding. Not a candidate again until the working set shrinks.
            self.skip(removed);
        }
    }

    /// The full step: lambda = lambda*, and the primal iterate for it.
    #[inline(always)]
    fn full_step(&mut self) {
        for k in 0..self.nw {
            let l = self.lam_star[k];
            self.lam[k] = if l < T::zero() && !self.is_equality(self.w_id[k]) {
                T::zero()
            } else {
                l
            };
        }
        self.update_primal();
    }

    /// Checks optimality after a full step: the constraint to enter the working set (see
    /// [`most_violated`](Self::most_violated)), or `None` if the iterate is optimal.
    #[inline(always)]
    fn entering_constraint(&mut self, bland: bool) -> Option<(ConstraintId, i8)> {
        let mut next = self.most_violated(bland);
        if next.is_none() && self.nw > 0 {
            // No violation at the plain iterate: refine it (and the multipliers) on the
            // KKT residuals and look again. Refining only here, not after every full
            // step, costs one refinement per solve; the iterates between only choose
            // the next constraint, which rounding-level errors in x do not change but
            // for near ties, and a constraint taken in by rounding leaves again at once.
            self.refine_primal();
            next = self.most_violated(bland);
        }
        next
    }

    /// After the most violated constraint entered: the next most violated at the same
    /// iterate, up to `adds_per_step` in all, within the budget (none under Bland's rule).
    #[inline(always)]
    fn add_more(
        &mut self,
        bland: bool,
        budget: u16,
        info: &mut QpInfo,
        degeneracy: &mut Degeneracy,
    ) -> Result<(), QpStatus> {
        if bland {
            return Ok(());
        }
        for _ in 1..self.settings.adds_per_step {
            if info.iterations >= budget {
                break;
            }
            // Ids from 64 on are not tracked as extras (`Degeneracy::extras`): one at a time.
            let Some((id, sign)) = self.most_violated(false).filter(|(id, _)| *id < 64) else {
                break;
            };
            info.iterations += 1;
            match self.add_constraint(id, sign, true, degeneracy)? {
                AddOutcome::Satisfied => break,
                AddOutcome::Restarted => {
                    if usize::from(info.iterations) + self.nw > usize::from(budget) {
                        info.iterations = budget;
                    } else {
                        info.iterations += self.refactor();
                    }
                    break;
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// Adds a constraint to the working set (exchanging it against members if it is
    /// dependent on them), the most violated one or, `extra`, one beside it at the same
    /// iterate; a dual ray with no blocking member proves the problem infeasible.
    #[inline(always)]
    fn add_constraint(
        &mut self,
        id: ConstraintId,
        sign: i8,
        extra: bool,
        degeneracy: &mut Degeneracy,
    ) -> Result<AddOutcome, QpStatus> {
        if extra {
            degeneracy.entered_extra(id);
        } else {
            degeneracy.entered(id);
        }
        let outcome = self.add_to_working_set(id, sign, !extra);
        match outcome {
            AddOutcome::Exchanged(zero_step) => degeneracy.exchanged(zero_step),
            AddOutcome::Infeasible => return Err(QpStatus::Infeasible),
            AddOutcome::Added | AddOutcome::Satisfied | AddOutcome::Restarted => {}
        }
        Ok(outcome)
    }
}
