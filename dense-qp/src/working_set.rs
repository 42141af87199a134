//! The working set: its members (constraint ids), their sides and multipliers, the
//! constraints skipped given it, the state of the entering rule (most violated, or Bland's
//! lowest index after a run of zero-length steps), the choice of the entering constraint,
//! and adding (with the exchange of a dependent row) and removing a member.

use super::{ActiveSetQp, ConstraintId, RowStructure};
use crate::real::Real;

/// What the check of a dual ray found (see `certified_infeasible`).
#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum Certificate {
    /// The rows combine to zero and the right-hand sides to a violation beyond the
    /// tolerances: the problem is infeasible.
    Infeasible,
    /// The rows combine to zero, the right-hand sides within the tolerances: the entering
    /// constraint is met (to the tolerance) wherever the working set is.
    Consistent,
    /// The combination from the factor does not reproduce the row: rounding spoiled it.
    Spoiled,
}

/// What adding a constraint to the working set did.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum AddOutcome {
    Added,
    /// Dependent on the working set and already satisfied given it: not added.
    Satisfied,
    /// Added after exchanging out dependent members; true if the exchange was a zero step.
    Exchanged(bool),
    /// Dependent with no member to exchange, and the dual ray checked against the rows
    /// proves the problem infeasible (`certified_infeasible`).
    Infeasible,
    /// Dependent with no member to exchange, but the ray did not survive the check: the
    /// factor or the multipliers are spoiled by rounding, and the caller restarts from the
    /// working set with a fresh factor (`refactor`), not a verdict.
    Restarted,
}

/// The state of the entering rule over one solve: the run of zero-length dual steps (after
/// `bland_after` of them in a row the rule turns to Bland's, which cannot cycle) and the
/// constraint the last step added.
#[derive(Default)]
pub(super) struct Degeneracy {
    /// Zero-length dual steps in a row.
    run: u16,
    /// The constraint the last step added (`None` after a step that removed one).
    last_added: Option<ConstraintId>,
    /// Constraints (ids below 64) taken in beside the most violated one since the last full
    /// step (`QpSettings::adds_per_step`): one of them leaving at a zero-length step is the
    /// dual step correcting a guess, not degeneracy and not a rounding bounce.
    extras: u64,
    /// Extras were taken in since the last full step: the first constraint's leaving at a
    /// zero-length step may be the dual step's doing, not a rounding bounce.
    with_extras: bool,
}

impl Degeneracy {
    /// Whether the entering rule is Bland's, after `bland_after` zero-length steps in a row.
    pub(super) fn bland(&self, bland_after: u16) -> bool {
        self.run >= bland_after
    }

    /// A step added (or tried to add) constraint `id`.
    pub(super) fn entered(&mut self, id: ConstraintId) {
        self.last_added = Some(id);
    }

    /// Constraint `id` entered beside the most violated one (see `extras`).
    pub(super) fn entered_extra(&mut self, id: ConstraintId) {
        self.extras |= 1u64 << id;
        self.with_extras = true;
    }

    /// A full step: the extras taken in before it stayed.
    pub(super) fn full_step(&mut self) {
        self.extras = 0;
        self.with_extras = false;
    }

    /// An add exchanged out dependent members, by a zero-length step if `zero_step`.
    pub(super) fn exchanged(&mut self, zero_step: bool) {
        if zero_step {
            self.run = self.run.saturating_add(1);
        }
    }

    /// A partial dual step removed member `removed`, a zero-length one if `zero_step`.
    /// Returns whether that member was the constraint just added, leaving again at once.
    pub(super) fn removed(&mut self, removed: ConstraintId, zero_step: bool) -> bool {
        let bit = 1u64.checked_shl(u32::from(removed)).unwrap_or(0);
        if self.extras & bit != 0 {
            self.extras &= !bit;
            if zero_step {
                return false;
            }
        }
        let bounced = zero_step && Some(removed) == self.last_added && !self.with_extras;
        self.last_added = None;
        if zero_step {
            self.run = self.run.saturating_add(1);
        } else {
            self.run = 0;
        }
        bounced
    }
}

impl<T: Real, const N: usize, const M: usize> ActiveSetQp<T, N, M> {
    /// Every constraint is a candidate again.
    pub(super) fn clear_skips(&mut self) {
        self.skip_bound = [false; N];
        self.skip_row = [false; M];
    }

    /// Whether constraint id is an equality (both sides equal and finite): in the working
    /// set its multiplier is free in sign (it never blocks a dual step and never leaves),
    /// where a two-sided inequality would leave on one side and enter on the other.
    pub(super) fn is_equality(&self, id: ConstraintId) -> bool {
        let id = id as usize;
        let (lo, hi) = if id < N {
            (self.lb[id], self.ub[id])
        } else {
            match (self.lba.get(id - N), self.uba.get(id - N)) {
                (Some(lo), Some(hi)) => (*lo, *hi),
                _ => return false,
            }
        };
        lo == hi && lo.is_finite()
    }

    /// Constraint id is not a candidate until the working set shrinks.
    pub(super) fn skip(&mut self, id: ConstraintId) {
        let id = id as usize;
        if id < N {
            self.skip_bound[id] = true;
        } else if let Some(f) = self.skip_row.get_mut(id - N) {
            *f = true;
        }
    }

    fn is_skipped(&self, id: usize) -> bool {
        if id < N {
            self.skip_bound[id]
        } else {
            self.skip_row.get(id - N).copied().unwrap_or(false)
        }
    }

    /// The constraint (not in the working set) with the largest normalized violation at
    /// the primal iterate self.x, or with `bland` the violated one of lowest id.
    pub(super) fn most_violated(&self, bland: bool) -> Option<(ConstraintId, i8)> {
        let tol = self.settings.primal_tol;
        let mut best: Option<(ConstraintId, i8)> = None;
        let mut worst = tol;
        let in_ws = |id: usize| self.w_id[..self.nw].iter().any(|w| *w as usize == id);
        let mut consider = |id: usize, value: T, lo: T, hi: T, scale: T| -> bool {
            let up = (value - hi) * scale;
            let down = (lo - value) * scale;
            let (viol, sign) = if up >= down { (up, 1i8) } else { (down, -1i8) };
            if viol > worst && !in_ws(id) && !self.is_skipped(id) {
                best = Some((id as ConstraintId, sign));
                if bland {
                    return true;
                }
                worst = viol;
            }
            false
        };
        for i in 0..N {
            if consider(i, self.x[i], self.lb[i], self.ub[i], self.setup.bound_scale[i]) {
                return best;
            }
        }
        match self.setup.structure {
            RowStructure::CumulativeSum => {
                let mut acc = T::zero();
                for i in 0..M {
                    acc += self.x[i];
                    if consider(N + i, acc, self.lba[i], self.uba[i], self.setup.row_scale[i]) {
                        return best;
                    }
                }
            }
            RowStructure::Dense => {
                for i in 0..M {
                    let v = self.row_value(i, &self.x);
                    if consider(N + i, v, self.lba[i], self.uba[i], self.setup.row_scale[i]) {
                        return best;
                    }
                }
            }
        }
        best
    }

    /// Appends constraint (id, sign) to the working set, with multiplier `lam` (the
    /// right-hand side left to the caller), if its row is independent of the set's (see
    /// [`ldl_append`](Self::ldl_append), which extends the factor). Returns whether it was.
    pub(super) fn try_append(&mut self, id: ConstraintId, sign: i8, lam: T) -> bool {
        let n = self.nw;
        if !self.ldl_append(id, sign) {
            return false;
        }
        self.w_id[n] = id;
        self.w_sign[n] = sign;
        self.lam[n] = lam;
        self.nw = n + 1;
        true
    }

    /// Adds constraint (id, sign) to the working set with multiplier 0, or, if its row is
    /// linearly dependent on the working set, exchanges it against the member its dual
    /// ray blocks first.
    /// `set_aside`: a constraint found satisfied given the working set active is no candidate
    /// until the set shrinks, which is right only at an iterate where the set is active (after
    /// a full step), not for one taken in beside another at the same iterate.
    pub(super) fn add_to_working_set(&mut self, id: ConstraintId, sign: i8, set_aside: bool) -> AddOutcome {
        let mut exchanged = None;
        // At most N exchanges can be needed; bound the loop for safety.
        for _ in 0..=N {
            let n = self.nw;
            if self.try_append(id, sign, exchanged.map_or(T::zero(), |(t, _)| t)) {
                self.w_rhs[n] = self.rhs(id, sign);
                return match exchanged {
                    None => AddOutcome::Added,
                    Some((_, degenerate)) => AddOutcome::Exchanged(degenerate),
                };
            }
            // Dependent: a_j = sum p_k a_k with p = L^-T r.
            self.ldl_dependence();
            // The violation of j given that the working set is active: a_j u - d_j =
            // sum p_k d_k - d_j, from the right-hand sides alone (no rounding of x). If it is
            // not positive, j only looked violated through rounding (a duplicate of a member,
            // or a row through the same vertex): leave it out until the working set shrinks.
            let d_j = self.rhs(id, sign);
            let mut combo = T::zero();
            let mut size = d_j.abs();
            for k in 0..n {
                combo += self.tmp_p[k] * self.w_rhs[k];
                size += (self.tmp_p[k] * self.w_rhs[k]).abs();
            }
            let violation = combo - d_j;
            if violation <= self.settings.primal_tol + T::of(64.0) * T::EPS * size {
                if set_aside {
                    self.skip(id);
                }
                return AddOutcome::Satisfied;
            }
            // Raise lambda_j by t, lower lambda_W by t p: blocked by the first lambda_k -> 0.
            let mut blocking: Option<usize> = None;
            let mut t = T::zero();
            for k in 0..n {
                // An equality's multiplier is free in sign: it never blocks.
                if self.tmp_p[k] > self.settings.pivot_tol && !self.is_equality(self.w_id[k]) {
                    let tk = self.lam[k] / self.tmp_p[k];
                    if blocking.is_none() || tk < t {
                        t = tk;
                        blocking = Some(k);
                    }
                }
            }
            let Some(kb) = blocking else {
                return match self.certified_infeasible(id, sign) {
                    Certificate::Infeasible => AddOutcome::Infeasible,
                    Certificate::Consistent => {
                        if set_aside {
                            self.skip(id);
                        }
                        AddOutcome::Satisfied
                    }
                    Certificate::Spoiled => AddOutcome::Restarted,
                };
            };
            for k in 0..n {
                self.lam[k] -= t * self.tmp_p[k];
            }
            self.lam[kb] = T::zero();
            let carried = exchanged.map_or(T::zero(), |(t0, _)| t0);
            exchanged = Some((carried + t, t <= T::EPS));
            self.remove_from_working_set(kb);
        }
        // More exchanges than the set can have members: rounding, not a verdict.
        AddOutcome::Restarted
    }

    /// After [`add_to_working_set`](Self::add_to_working_set) found constraint (id, sign)
    /// dependent on the working set with no member to exchange it against (`tmp_p` holds
    /// the combination p from the factor, s_j a_j = sum p_k s_k a_k): what that dual ray is
    /// worth, checked against the rows themselves rather than taken from the factor.
    /// It proves the problem infeasible (Farkas) if p_k <= 0 on every inequality member,
    /// the rows combine to zero, r = s_j a_j - sum p_k s_k a_k = 0, and the right-hand sides
    /// do not, sum p_k d_k > d_j: then any u that meets the members has s_j a_j u =
    /// sum p_k s_k a_k u >= sum p_k d_k > d_j. Here r is recomputed from the rows and
    /// allowed what the dependence test lets through, sqrt(pivot_tol), plus the rounding
    /// of the sum, 1e3 eps (|p|_1 + 1), and p_k > 0 up to the pivot tolerance (which the
    /// ratio test takes for 0); beyond that the factor (or the multipliers it moved) is spoiled by rounding over many
    /// updates, and the solve restarts from the working set with a fresh factor instead of
    /// a verdict ([`Certificate::Spoiled`]). The violation must exceed what the tolerances
    /// allow the combination, primal_tol (|p|_1 + 1) (each member may be violated by
    /// primal_tol) plus the rounding of the sum; within that the constraint is met to the
    /// tolerance wherever the members are ([`Certificate::Consistent`]). QPCBOEI1 of the
    /// Maros-Meszaros set was reported infeasible by the unchecked ray after its multipliers
    /// had grown to 1e16: its ray has |r| = 1.6e-11 but a violation of 2e-8 against
    /// |p|_1 = 964, an inconsistency of 2e-11 per unit of p, below primal_tol.
    #[inline(never)]
    pub(super) fn certified_infeasible(&self, id: ConstraintId, sign: i8) -> Certificate {
        let n = self.nw;
        let mut r = [T::zero(); N];
        self.sub_row(id, -T::of(sign as f64), &mut r);
        let d_j = self.rhs(id, sign);
        let p_size = self.tmp_p[..n].iter().fold(T::one(), |s, v| s + v.abs());
        let rounding = T::of(1e3) * T::EPS * p_size;
        // A row counts as dependent when its squared distance from the members' span is
        // below pivot_tol (the rows have unit length): r may be up to sqrt(pivot_tol).
        let r_tol = rounding + self.settings.pivot_tol.sqrt();
        let mut combo = T::zero();
        let mut size = d_j.abs();
        // Farkas needs p_k <= 0 on every inequality: one above the pivot tolerance (below
        // it the ratio test takes it for 0) voids the proof.
        let mut signs_hold = true;
        for k in 0..n {
            let pk = self.tmp_p[k];
            if pk > self.settings.pivot_tol && !self.is_equality(self.w_id[k]) {
                signs_hold = false;
            }
            self.sub_row(self.w_id[k], pk * T::of(self.w_sign[k] as f64), &mut r);
            combo += pk * self.w_rhs[k];
            size += (pk * self.w_rhs[k]).abs();
        }
        let r_size = r.iter().fold(T::zero(), |m, v| m.max(v.abs()));
        if r_size > r_tol {
            return Certificate::Spoiled;
        }
        // Each constraint of the combination may be violated by primal_tol: an inconsistency
        // within primal_tol (|p|_1 + 1), or within the rounding of the sum, is none (and
        // needs no sign condition: with the members active, a_j u = sum p_k d_k).
        let violation = combo - d_j;
        if violation <= self.settings.primal_tol * p_size + T::of(64.0) * T::EPS * size {
            Certificate::Consistent
        } else if signs_hold && self.farkas_in_x_space(id, sign) {
            Certificate::Infeasible
        } else {
            Certificate::Spoiled
        }
    }

    /// Removes working-set member p: its row and column leave the LDL' factor (a rank-one
    /// update, see [`ldl_remove`](Self::ldl_remove)), the members after it move up one
    /// place, and the skipped constraints are candidates again.
    pub(super) fn remove_from_working_set(&mut self, p: usize) {
        let n = self.nw;
        if p >= n {
            return;
        }
        self.ldl_remove(p);
        for i in p + 1..n {
            self.w_id[i - 1] = self.w_id[i];
            self.w_sign[i - 1] = self.w_sign[i];
            self.lam[i - 1] = self.lam[i];
            self.lam_star[i - 1] = self.lam_star[i];
            self.w_rhs[i - 1] = self.w_rhs[i];
        }
        self.nw = n - 1;
        self.clear_skips();
    }
}
