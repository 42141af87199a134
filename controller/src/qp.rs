//! A dense dual active-set QP solver, written for the condensed MPC problems of eqs (20)
//! and (28):
//!
//! ```text
//! minimize 0.5 x'Hx + f'x   subject to   lb <= x <= ub,   lbA <= A x <= ubA
//! ```
//!
//! with H symmetric positive definite and fixed between ticks (only f and the bounds change).
//!
//! The method is the dual active-set method of Goldfarb and Idnani in the form DAQP uses
//! (Arnstrom, Bemporad, Axehill 2022): with the Cholesky factor H = R'R, the substitution
//! u = R (x - x_unc), where x_unc = -H^-1 f is the unconstrained optimum, turns the problem
//! into a least-distance problem `min 0.5 |u|^2 s.t. a_i u <= d_i` whose rows a_i (the
//! constraint rows times R^-1, normalized) depend on H and A only. Its dual is solved by a
//! primal active-set method on the multipliers, keeping an LDL' factor of the Gram matrix of
//! the working set that is updated by one row per added constraint and downdated by a rank-one
//! update per removed one.
//!
//! What is known about these problems is used where it pays:
//! - `setup` factors H once (the Hessian is constant per operating point); a solve does two
//!   triangular products for x_unc and nothing else of O(n^3);
//! - the early exit: if x_unc is feasible it is the optimum, at O(n^2) cost;
//! - the warm start keeps the last working set, *its LDL' factor* (the Gram matrix does not
//!   depend on f or the bounds) *and its multipliers*, so a tick whose active set did not
//!   change is one solve, and one whose set changed in a few members costs about those few
//!   changes (see [`solve`](ActiveSetQp::solve));
//! - iterative refinement of x runs once, when the plain iterate looks optimal, not after
//!   every step (the steps between only pick the next constraint);
//! - the products with R^-1 run over contiguous memory (R^-1 keeps its transpose in its lower
//!   triangle) in axpy form, and the dot products in four partial sums, so they vectorize;
//! - the primal iterate is a sum of precomputed x-space directions H^-1 c_i (no triangular
//!   product per iteration), and the forward half of the multipliers' solve is extended by
//!   one row per added constraint instead of redone;
//! - the constraint rows of both MPCs are cumulative sums (tau_{k+j} = tau_{k-1} + sum of the
//!   increments, eqs (17b), (25b)): with [`RowStructure::CumulativeSum`] A x is a prefix sum.
//!
//! Degeneracy: a constraint that is linearly dependent on the working set is brought in by
//! exchanging it against the working-set member that its dual ray blocks first; a dual ray
//! with no blocking member proves the problem infeasible. After a run of zero-length dual
//! steps the entering rule switches from "most violated" to "lowest index" (Bland's rule),
//! which cannot cycle. An iteration cap bounds the work in any case. Every failure is a
//! [`QpStatus`], never a panic.

use crate::real::Real;

/// The outcome of a solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum QpStatus {
    /// KKT conditions met to the tolerances.
    Optimal,
    /// The iteration cap was reached; the returned x is the last primal iterate, which
    /// may violate constraints.
    IterationLimit,
    /// The constraints admit no point (lower above upper, or a dual ray).
    Infeasible,
    /// H is not positive definite (its Cholesky factorization failed).
    NonConvex,
    /// A NaN or infinite value in the data where a finite one is required.
    InvalidInput,
    /// `solve` was called before a successful `setup`.
    #[default]
    NotSetUp,
}

/// The structure of the general constraint rows A.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RowStructure {
    /// Any dense M x N matrix.
    Dense,
    /// Row i is [1, 1, ..., 1 (i + 1 ones), 0, ..., 0]: the cumulative sum of the increments.
    CumulativeSum,
}

/// Solver settings; tolerances are scaled from the float type's epsilon by default.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpSettings<T> {
    /// Largest number of working-set changes per solve.
    pub max_iter: u16,
    /// Largest accepted constraint violation, in the normalized (u-space) metric.
    pub primal_tol: T,
    /// A multiplier below -dual_tol counts as negative.
    pub dual_tol: T,
    /// A new working-set row whose squared distance from the span of the others is below
    /// this is linearly dependent.
    pub pivot_tol: T,
    /// Zero-length dual steps in a row after which the entering rule turns to Bland's.
    pub bland_after: u16,
}

impl<T: Real> Default for QpSettings<T> {
    fn default() -> Self {
        let sqrt_eps = T::EPS.sqrt();
        QpSettings {
            max_iter: 400,
            primal_tol: sqrt_eps * T::of(1e-2),
            dual_tol: sqrt_eps * T::of(1e-2),
            pivot_tol: T::EPS * T::of(1e3),
            bland_after: 8,
        }
    }
}

/// What a solve did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct QpInfo {
    /// How the solve ended; only [`QpStatus::Optimal`] makes the MPC use the solution.
    pub status: QpStatus,
    /// Working-set changes (constraints added plus removed).
    pub iterations: u16,
    /// The unconstrained optimum was feasible: no active-set iteration was needed.
    pub early_exit: bool,
    /// Size of the final working set.
    pub active: u16,
}

/// A constraint of the problem: a bound on x_i (`id < N`) or general row `id - N`.
type ConstraintId = u16;

/// The solver: setup data, workspace and result in one fixed-size value (no heap).
#[derive(Clone, Debug)]
pub struct ActiveSetQp<T, const N: usize, const M: usize> {
    settings: QpSettings<T>,
    ready: bool,
    structure: RowStructure,
    /// The Cholesky factor R of H = R'R, upper triangular.
    r: [[T; N]; N],
    /// R^-1 (upper triangular) with its transpose in the lower triangle: row i holds column
    /// i of R^-1 in 0..=i and row i of R^-1 in i..N. Both are needed contiguous: the rows are
    /// the bound constraints in u-space, and R^-1 w is formed as a sum of columns (axpy
    /// form, which vectorizes) instead of dot products over strided columns.
    rinv: [[T; N]; N],
    /// The general rows A (kept for A x in the dense case).
    a: [[T; N]; M],
    /// Rows of A R^-1, normalized to unit length.
    mrow: [[T; N]; M],
    /// For cumulative-sum rows: row i holds H^-1 c_i, c_i = (1, .., 1, 0, ..) with i + 1
    /// ones (not normalized), i = 0..N. Constraint k's direction in x-space, R^-1 a_k', is
    /// then one of these rows (general row i) or the difference of two (bound j:
    /// H^-1 e_j = H^-1 c_j - H^-1 c_{j-1}), so x = x_unc + R^-1 u is a sum of at most
    /// 2 |W| rows, without the triangular product with R^-1 per iteration.
    xdir: [[T; N]; N],
    /// 1 / |row i of R^-1|: the scale of bound i.
    bound_scale: [T; N],
    /// 1 / |A_i R^-1|: the scale of row i (0 for an all-zero row).
    row_scale: [T; M],
    /// This solve's bounds.
    lb: [T; N],
    ub: [T; N],
    lba: [T; M],
    uba: [T; M],
    /// v = R^-T f, and the unconstrained optimum x_unc = -R^-1 v = -H^-1 f.
    v: [T; N],
    x_unc: [T; N],
    /// The primal iterate x = x_unc + R^-1 u.
    x: [T; N],
    /// u = -sum over the working set of lambda_k a_k.
    u: [T; N],
    /// Working set: constraint ids, sides (+1 upper, -1 lower), multipliers.
    nw: usize,
    w_id: [ConstraintId; N],
    w_sign: [i8; N],
    lam: [T; N],
    lam_star: [T; N],
    /// Normalized right-hand sides d_k of the working set.
    w_rhs: [T; N],
    /// The forward substitution L^-1 (-d_W) of lambda*'s system, valid in its first
    /// `fwd_len` entries: appending a member leaves the leading rows of L (and so those
    /// entries) unchanged, removing member p changes rows p.., new right-hand sides all.
    fwd: [T; N],
    fwd_len: usize,
    /// LDL' of the Gram matrix of the working set (unit lower L, diagonal D).
    ldl_l: [[T; N]; N],
    ldl_d: [T; N],
    /// Scratch vectors.
    tmp_g: [T; N],
    tmp_p: [T; N],
    /// Constraints found satisfied given the working set (linearly dependent on it, with
    /// a right-hand side its members already meet): not candidates until a member leaves.
    skip_bound: [bool; N],
    skip_row: [bool; M],
}

impl<T: Real, const N: usize, const M: usize> Default for ActiveSetQp<T, N, M> {
    fn default() -> Self {
        Self::new(QpSettings::default())
    }
}

impl<T: Real, const N: usize, const M: usize> ActiveSetQp<T, N, M> {
    /// An empty solver; call [`setup`](Self::setup) before solving.
    pub fn new(settings: QpSettings<T>) -> Self {
        let z = T::zero();
        ActiveSetQp {
            settings,
            ready: false,
            structure: RowStructure::Dense,
            r: [[z; N]; N],
            rinv: [[z; N]; N],
            a: [[z; N]; M],
            mrow: [[z; N]; M],
            xdir: [[z; N]; N],
            bound_scale: [z; N],
            row_scale: [z; M],
            lb: [z; N],
            ub: [z; N],
            lba: [z; M],
            uba: [z; M],
            v: [z; N],
            x_unc: [z; N],
            x: [z; N],
            u: [z; N],
            nw: 0,
            w_id: [0; N],
            w_sign: [0; N],
            lam: [z; N],
            lam_star: [z; N],
            w_rhs: [z; N],
            fwd: [z; N],
            fwd_len: 0,
            ldl_l: [[z; N]; N],
            ldl_d: [z; N],
            tmp_g: [z; N],
            tmp_p: [z; N],
            skip_bound: [false; N],
            skip_row: [false; M],
        }
    }

    /// The settings in force.
    pub fn settings(&self) -> &QpSettings<T> {
        &self.settings
    }

    /// Replaces the settings (takes effect at the next solve).
    pub fn set_settings(&mut self, settings: QpSettings<T>) {
        self.settings = settings;
    }

    /// Factors H and precomputes the normalized constraint rows. Done once per Hessian.
    /// With `RowStructure::CumulativeSum`, `a` is ignored (the rows are implied) and M <= N
    /// is required. Clears the working set.
    pub fn setup(&mut self, h: &[[T; N]; N], a: &[[T; N]; M], structure: RowStructure) -> QpStatus {
        self.ready = false;
        self.nw = 0;
        self.structure = structure;
        if structure == RowStructure::CumulativeSum && M > N {
            return QpStatus::InvalidInput;
        }
        if h.iter().flatten().any(|v| !v.is_finite()) {
            return QpStatus::InvalidInput;
        }
        if let Err(status) = self.store_rows(a) {
            return status;
        }
        // Cholesky H = R'R (upper R; the upper triangle of H is used).
        let mut r = [[T::zero(); N]; N];
        for j in 0..N {
            let mut s = h[j][j];
            for k in 0..j {
                s -= r[k][j] * r[k][j];
            }
            // A pivot at or below the rounding level of the diagonal: not positive definite.
            if !(s > T::EPS * h[j][j].abs()) {
                return QpStatus::NonConvex;
            }
            let rjj = s.sqrt();
            r[j][j] = rjj;
            for i in j + 1..N {
                let mut s = h[j][i];
                for k in 0..j {
                    s -= r[k][j] * r[k][i];
                }
                r[j][i] = s / rjj;
            }
        }
        self.r = r;
        self.setup_rows()
    }

    /// Like [`setup`](Self::setup), but given the upper-triangular Cholesky factor R of
    /// H = R'R directly. The MPCs build R from the square root of the Hessian by Givens
    /// rotations, which in f32 keeps the accuracy that forming H = Theta'Theta + rI and
    /// factoring it would lose (its condition number is the square of the factor's).
    pub fn setup_factored(&mut self, r: &[[T; N]; N], a: &[[T; N]; M], structure: RowStructure) -> QpStatus {
        self.ready = false;
        self.nw = 0;
        self.structure = structure;
        if let Err(status) = self.store_rows(a) {
            return status;
        }
        self.r = *r;
        self.setup_rows()
    }

    /// [`setup_factored`](Self::setup_factored) for cumulative-sum rows, with R written in
    /// place by `fill` (which gets a zeroed N x N matrix): no N x N temporary on the stack,
    /// which matters on a microcontroller whose stack is a few KiB.
    pub fn setup_factored_cumulative(&mut self, fill: impl FnOnce(&mut [[T; N]; N])) -> QpStatus {
        self.ready = false;
        self.nw = 0;
        self.structure = RowStructure::CumulativeSum;
        if M > N {
            return QpStatus::InvalidInput;
        }
        for (i, row) in self.a.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = if j <= i { T::one() } else { T::zero() };
            }
        }
        for row in self.r.iter_mut() {
            *row = [T::zero(); N];
        }
        fill(&mut self.r);
        self.setup_rows()
    }

    /// [`setup_factored_cumulative`](Self::setup_factored_cumulative) that keeps the working
    /// set: the factor of its Gram matrix is rebuilt for the new rows (one row per member, in
    /// the old order; a member that became dependent on the ones before it is left out), and
    /// the multipliers start at zero (the old ones belong to the old rows' normalization).
    /// The first solve after a change of operating point then starts from the last tick's
    /// active set instead of the empty one. Measured over the 408 re-linearization ticks of
    /// the worst-case sweep (heading QP): 702 working-set changes in all and at most 54,
    /// against 3,924 and 53 from the empty set, and 847 and 58 keeping the old multipliers.
    pub fn setup_factored_cumulative_warm(&mut self, fill: impl FnOnce(&mut [[T; N]; N])) -> QpStatus {
        let (n, ids, signs) = (self.nw, self.w_id, self.w_sign);
        let status = self.setup_factored_cumulative(fill);
        if status != QpStatus::Optimal {
            return status;
        }
        for k in 0..n {
            self.try_append(ids[k], signs[k], T::zero());
        }
        self.fwd_len = 0;
        status
    }

    /// Copies (or, for cumulative sums, generates) the general rows.
    fn store_rows(&mut self, a: &[[T; N]; M]) -> Result<(), QpStatus> {
        for (i, row) in self.a.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = match self.structure {
                    RowStructure::Dense => a[i][j],
                    RowStructure::CumulativeSum => {
                        if j <= i {
                            T::one()
                        } else {
                            T::zero()
                        }
                    }
                };
                if !v.is_finite() {
                    return Err(QpStatus::InvalidInput);
                }
            }
        }
        Ok(())
    }

    /// From the factor R in self.r: checks, R^-1 and the normalized constraint rows.
    fn setup_rows(&mut self) -> QpStatus {
        if self.structure == RowStructure::CumulativeSum && M > N {
            return QpStatus::InvalidInput;
        }
        for i in 0..N {
            for j in 0..N {
                if j < i {
                    self.r[i][j] = T::zero();
                }
                if !self.r[i][j].is_finite() {
                    return QpStatus::InvalidInput;
                }
            }
            if !(self.r[i][i] > T::zero()) {
                return QpStatus::NonConvex;
            }
        }
        let r = &self.r;
        // R^-1 by back substitution, column by column (upper triangular).
        for j in 0..N {
            for i in (0..N).rev() {
                let mut s = if i == j { T::one() } else { T::zero() };
                if i > j {
                    self.rinv[i][j] = T::zero();
                    continue;
                }
                for k in i + 1..=j {
                    s -= r[i][k] * self.rinv[k][j];
                }
                self.rinv[i][j] = s / r[i][i];
            }
        }
        // The transpose into the lower triangle (the back substitution reads only the upper).
        for i in 0..N {
            for j in i + 1..N {
                self.rinv[j][i] = self.rinv[i][j];
            }
        }
        // Bound rows: row i of R^-1.
        for i in 0..N {
            let n2: T = self.rinv[i][i..].iter().fold(T::zero(), |s, v| s + *v * *v);
            self.bound_scale[i] = T::one() / n2.sqrt();
        }
        // General rows: A R^-1, normalized. Cumulative-sum rows are prefix sums of the rows
        // of R^-1 (O(N^2), the same additions in the same order as the products with A).
        match self.structure {
            RowStructure::CumulativeSum => {
                let mut p = [T::zero(); N];
                for i in 0..M {
                    for j in i..N {
                        p[j] += self.rinv[i][j];
                    }
                    self.mrow[i] = p;
                }
                // H^-1 = R^-1 R^-T (its upper triangle from the rows of R^-1, n^3/6
                // multiply-adds, mirrored), then H^-1 c_i as prefix sums of its rows (H^-1
                // is symmetric): a third of the work of R^-1 (R^-T c_i) for every i, which
                // counts on a microcontroller's re-linearization tick.
                for i in 0..N {
                    for j in i..N {
                        let v = dot(&self.rinv[i][j..], &self.rinv[j][j..]);
                        self.xdir[i][j] = v;
                        self.xdir[j][i] = v;
                    }
                }
                for i in 1..N {
                    let (done, rest) = self.xdir.split_at_mut(i);
                    if let (Some(prev), Some(row)) = (done.last(), rest.first_mut()) {
                        for (r, q) in row.iter_mut().zip(prev.iter()) {
                            *r += *q;
                        }
                    }
                }
            }
            RowStructure::Dense => {
                for i in 0..M {
                    for j in 0..N {
                        let mut s = T::zero();
                        for k in 0..=j {
                            s += self.a[i][k] * self.rinv[k][j];
                        }
                        self.mrow[i][j] = s;
                    }
                }
            }
        }
        for i in 0..M {
            let mut n2 = T::zero();
            for j in 0..N {
                let s = self.mrow[i][j];
                n2 += s * s;
            }
            let scale = if n2 > T::zero() {
                T::one() / n2.sqrt()
            } else {
                T::zero()
            };
            self.row_scale[i] = scale;
            for v in self.mrow[i].iter_mut() {
                *v *= scale;
            }
        }
        self.ready = true;
        QpStatus::Optimal
    }

    /// Solves for a new linear term and new bounds. `warm` starts from the working set of
    /// the previous solve (with its factorization); otherwise from the empty set.
    pub fn solve(
        &mut self,
        f: &[T; N],
        lb: &[T; N],
        ub: &[T; N],
        lba: &[T; M],
        uba: &[T; M],
        warm: bool,
    ) -> QpInfo {
        let mut info = QpInfo::default();
        if !self.ready {
            info.status = QpStatus::NotSetUp;
            return info;
        }
        if !warm {
            self.nw = 0;
        }
        // Data checks: finite f, no NaN bounds, lower <= upper.
        for i in 0..N {
            if !f[i].is_finite() || lb[i].isnan() || ub[i].isnan() {
                info.status = QpStatus::InvalidInput;
                self.nw = 0;
                return info;
            }
            if lb[i] > ub[i] {
                info.status = QpStatus::Infeasible;
                self.nw = 0;
                return info;
            }
        }
        for i in 0..M {
            if lba[i].isnan() || uba[i].isnan() {
                info.status = QpStatus::InvalidInput;
                self.nw = 0;
                return info;
            }
            // An all-zero row constrains nothing but 0 itself.
            let zero_row_bad = self.row_scale[i] == T::zero() && (lba[i] > T::zero() || uba[i] < T::zero());
            if lba[i] > uba[i] || zero_row_bad {
                info.status = QpStatus::Infeasible;
                self.nw = 0;
                return info;
            }
        }
        self.lb = *lb;
        self.ub = *ub;
        self.lba = *lba;
        self.uba = *uba;
        self.clear_skips();

        // x_unc = -R^-1 R^-T f. (R^-T f)_j = sum_{i <= j} rinv[i][j] f_i, accumulated row by
        // row of R^-1 (contiguous); each sum is formed in the same order as a dot product.
        let mut t = [T::zero(); N];
        for i in 0..N {
            let fi = f[i];
            for (tj, rij) in t[i..].iter_mut().zip(self.rinv[i][i..].iter()) {
                *tj += *rij * fi;
            }
        }
        let s = self.mul_rinv(&t);
        for i in 0..N {
            self.x_unc[i] = -s[i];
        }
        self.v = t;

        // Early exit: the unconstrained optimum is feasible (checked against every
        // constraint, so the warm working set is set aside for the check).
        self.x = self.x_unc;
        let warm_size = self.nw;
        self.nw = 0;
        if self.most_violated(false).is_none() {
            self.u = [T::zero(); N];
            info.status = QpStatus::Optimal;
            info.early_exit = true;
            return info;
        }

        // Warm start: keep the working set and its factor, refresh the right-hand sides and
        // start from the last solve's multipliers. Any lambda >= 0 is dual feasible, so the
        // method may start there; the first dual step then goes from the old optimum toward
        // the new lambda* and removes only the members whose multiplier crosses zero on the
        // way. Starting from lambda = 0 instead blocks at a zero step on *every* member with
        // a negative lambda*, which near a degenerate vertex (the plan saturated over the
        // horizon, many multipliers near zero) is half the set, and a fresh start from the
        // empty set re-adds every member. Measured on the heading QPs of the built-in and
        // 200 randomized scenarios (`qp-explore`-style replay, 1.28 million QPs): 445 k
        // working-set changes in all, at most 55 per QP, against 867 k and 61 for the zero
        // start that dropped a set most of whose lambda* were negative. A member whose bound
        // is no longer finite leaves the set.
        self.nw = warm_size;
        self.fwd_len = 0;
        let mut k = 0;
        while k < self.nw {
            let d = self.rhs(self.w_id[k], self.w_sign[k]);
            if d.is_finite() {
                self.w_rhs[k] = d;
                self.lam[k] = self.lam[k].max(T::zero());
                k += 1;
            } else {
                self.remove_from_working_set(k);
            }
        }

        let mut degenerate_run: u16 = 0;
        let mut last_added: Option<ConstraintId> = None;
        loop {
            if info.iterations >= self.settings.max_iter {
                info.status = QpStatus::IterationLimit;
                break;
            }
            self.solve_lambda_star();
            // Partial step toward lambda* if it has a negative component.
            let mut blocking: Option<usize> = None;
            let mut alpha = T::one();
            let dual_tol = self.dual_tolerance();
            for k in 0..self.nw {
                if self.lam_star[k] < -dual_tol {
                    let denom = self.lam[k] - self.lam_star[k];
                    let ak = if denom > T::zero() {
                        self.lam[k] / denom
                    } else {
                        T::zero()
                    };
                    if blocking.is_none() || ak < alpha {
                        alpha = ak;
                        blocking = Some(k);
                    }
                }
            }
            if let Some(kb) = blocking {
                for k in 0..self.nw {
                    self.lam[k] += alpha * (self.lam_star[k] - self.lam[k]);
                }
                let removed = self.w_id[kb];
                self.remove_from_working_set(kb);
                info.iterations += 1;
                if alpha <= T::EPS && Some(removed) == last_added {
                    // The constraint just added leaves again at once: its violation was
                    // rounding. Not a candidate again until the working set shrinks.
                    self.skip(removed);
                }
                last_added = None;
                if alpha <= T::EPS {
                    degenerate_run = degenerate_run.saturating_add(1);
                } else {
                    degenerate_run = 0;
                }
                continue;
            }
            // Full step: lambda = lambda*, then look for a violated constraint.
            for k in 0..self.nw {
                self.lam[k] = self.lam_star[k].max(T::zero());
            }
            self.update_primal();
            let bland = degenerate_run >= self.settings.bland_after;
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
            let Some((id, sign)) = next else {
                info.status = QpStatus::Optimal;
                break;
            };
            info.iterations += 1;
            last_added = Some(id);
            match self.add_to_working_set(id, sign) {
                AddOutcome::Added | AddOutcome::Satisfied => {}
                AddOutcome::Exchanged(degenerate) => {
                    if degenerate {
                        degenerate_run = degenerate_run.saturating_add(1);
                    }
                }
                AddOutcome::Infeasible => {
                    info.status = QpStatus::Infeasible;
                    break;
                }
            }
        }
        if info.status != QpStatus::Optimal {
            self.update_primal();
        }
        info.active = self.nw as u16;
        info
    }

    /// The solution (or last iterate) of the last solve.
    pub fn solution(&self) -> &[T; N] {
        &self.x
    }

    /// The unconstrained optimum -H^-1 f of the last solve.
    pub fn unconstrained_solution(&self) -> &[T; N] {
        &self.x_unc
    }

    /// Signed Lagrange multipliers in the original problem's scaling: H x + f + sum
    /// mu_i e_i + A' mu_A = 0, with mu > 0 on an active upper side and mu < 0 on a lower.
    pub fn multipliers(&self, bounds: &mut [T; N], rows: &mut [T; M]) {
        *bounds = [T::zero(); N];
        *rows = [T::zero(); M];
        for k in 0..self.nw {
            let id = self.w_id[k] as usize;
            let s = T::of(self.w_sign[k] as f64);
            if id < N {
                bounds[id] = s * self.lam[k] * self.bound_scale[id];
            } else if let Some(r) = rows.get_mut(id - N) {
                *r = s * self.lam[k] * self.row_scale[id - N];
            }
        }
    }

    /// The working set: (constraint id, side) pairs, bound ids first-come.
    /// Id `i < N` is the bound on x_i, `N + j` the general row j; side +1 is upper.
    pub fn working_set(&self) -> impl Iterator<Item = (usize, i8)> + '_ {
        self.w_id[..self.nw]
            .iter()
            .zip(self.w_sign[..self.nw].iter())
            .map(|(i, s)| (*i as usize, *s))
    }

    /// Forgets the working set (the next warm solve starts cold).
    pub fn clear_working_set(&mut self) {
        self.nw = 0;
    }

    // ---- the steps of the method ------------------------------------------------------

    /// A x for general row i at the current primal iterate.
    #[inline]
    fn row_value(&self, i: usize, x: &[T; N]) -> T {
        match self.structure {
            RowStructure::CumulativeSum => x[..=i].iter().fold(T::zero(), |s, v| s + *v),
            RowStructure::Dense => self.a[i]
                .iter()
                .zip(x.iter())
                .fold(T::zero(), |s, (a, v)| s + *a * *v),
        }
    }

    /// R^-1 w, as the sum of w_j times column j of R^-1. Entry i sums its
    /// terms j = i..N in ascending order, as the dot product of row i of R^-1 with w would.
    #[inline]
    fn mul_rinv(&self, w: &[T; N]) -> [T; N] {
        let mut out = [T::zero(); N];
        for j in 0..N {
            let wj = w[j];
            // Column j of R^-1: rows 0..=j, stored as row j's lower part.
            for (o, c) in out[..=j].iter_mut().zip(self.rinv[j][..=j].iter()) {
                *o += *c * wj;
            }
        }
        out
    }

    /// The normalized right-hand side d of constraint `id` on side `sign` (a_i u <= d_i).
    fn rhs(&self, id: ConstraintId, sign: i8) -> T {
        let id = id as usize;
        let (value, lo, hi, scale) = if id < N {
            (self.x_unc[id], self.lb[id], self.ub[id], self.bound_scale[id])
        } else {
            let i = id - N;
            (
                self.row_value(i, &self.x_unc),
                self.lba[i],
                self.uba[i],
                self.row_scale[i],
            )
        };
        if sign > 0 {
            (hi - value) * scale
        } else {
            -(lo - value) * scale
        }
    }

    /// Row a of constraint id (normalized, unsigned) dotted with a vector in u-space.
    #[inline]
    fn row_dot(&self, id: ConstraintId, w: &[T; N]) -> T {
        let id = id as usize;
        if id < N {
            dot(&self.rinv[id][id..], &w[id..]) * self.bound_scale[id]
        } else {
            dot(&self.mrow[id - N], w)
        }
    }

    /// Writes the normalized unsigned row of constraint id into `out`.
    fn row_into(&self, id: ConstraintId, out: &mut [T; N]) {
        let id = id as usize;
        if id < N {
            for j in 0..N {
                out[j] = if j >= id {
                    self.rinv[id][j] * self.bound_scale[id]
                } else {
                    T::zero()
                };
            }
        } else {
            *out = self.mrow[id - N];
        }
    }

    /// out -= c a for the normalized unsigned row a of constraint id, term by term as
    /// `row_into` followed by an axpy would compute it (a bound row is zero left of id).
    #[inline]
    fn sub_row(&self, id: ConstraintId, c: T, out: &mut [T; N]) {
        let id = id as usize;
        if id < N {
            let scale = self.bound_scale[id];
            for (o, r) in out[id..].iter_mut().zip(self.rinv[id][id..].iter()) {
                *o -= c * (*r * scale);
            }
        } else {
            for (o, r) in out.iter_mut().zip(self.mrow[id - N].iter()) {
                *o -= c * *r;
            }
        }
    }

    /// Solves G_W y = b in place with the LDL' factor of the working set's Gram matrix.
    fn ldl_solve(&self, b: &mut [T; N]) {
        let n = self.nw;
        for i in 0..n {
            let (done, rest) = b.split_at_mut(i);
            rest[0] -= dot(&self.ldl_l[i][..i], done);
        }
        for i in 0..n {
            b[i] /= self.ldl_d[i];
        }
        ldl_back_solve(&self.ldl_l, n, b);
    }

    /// The dual tolerance for lambda*: the setting plus the rounding error the multipliers
    /// carry relative to their size.
    fn dual_tolerance(&self) -> T {
        let lam_size = self.lam_star[..self.nw]
            .iter()
            .fold(T::zero(), |m, v| m.max(v.abs()));
        self.settings.dual_tol + T::of(64.0) * T::EPS * lam_size
    }

    /// Solves G_W lambda* = -d_W. The forward substitution is extended from the entries
    /// still valid (`fwd`), the same operations in the same order as a full one: after an
    /// added constraint it costs one row, which takes the longest dependent chain of an
    /// iteration off it (each row of a forward substitution waits on the one before).
    fn solve_lambda_star(&mut self) {
        let n = self.nw;
        for i in self.fwd_len.min(n)..n {
            self.fwd[i] = -self.w_rhs[i] - dot(&self.ldl_l[i][..i], &self.fwd[..i]);
        }
        self.fwd_len = n;
        let mut b = [T::zero(); N];
        for i in 0..n {
            b[i] = self.fwd[i] / self.ldl_d[i];
        }
        ldl_back_solve(&self.ldl_l, n, &mut b);
        self.lam_star = b;
    }

    /// x = x_unc + R^-1 u with u = -sum lambda_k s_k a_k. For cumulative-sum rows as
    /// x_unc - sum_i beta_i H^-1 c_i (see `xdir`): one axpy per row of `xdir` that the
    /// working set touches, instead of the accumulation of u and a triangular product
    /// (measured: about a third of a cold solve's instructions). u itself is formed only
    /// where it is needed, in [`refine_primal`](Self::refine_primal). (Not inlined, like
    /// `refine_primal`: the scratch vectors then live only during the call instead of in the
    /// frame of `solve`, which matters on a microcontroller.)
    #[inline(never)]
    fn update_primal(&mut self) {
        match self.structure {
            RowStructure::CumulativeSum => {
                let mut beta = [T::zero(); N];
                for k in 0..self.nw {
                    let id = self.w_id[k] as usize;
                    let c = self.lam[k] * T::of(self.w_sign[k] as f64);
                    if id < N {
                        let c = c * self.bound_scale[id];
                        beta[id] += c;
                        if id > 0 {
                            beta[id - 1] -= c;
                        }
                    } else if let (Some(b), Some(scale)) = (beta.get_mut(id - N), self.row_scale.get(id - N))
                    {
                        *b += c * *scale;
                    }
                }
                self.x = self.x_unc;
                for (b, dir) in beta.iter().zip(self.xdir.iter()) {
                    if *b != T::zero() {
                        for (x, d) in self.x.iter_mut().zip(dir.iter()) {
                            *x -= *b * *d;
                        }
                    }
                }
            }
            RowStructure::Dense => {
                let u = self.u_of_working_set();
                let s = self.mul_rinv(&u);
                for i in 0..N {
                    self.x[i] = self.x_unc[i] + s[i];
                }
            }
        }
    }

    /// u = -sum over the working set of lambda_k s_k a_k.
    fn u_of_working_set(&self) -> [T; N] {
        let mut u = [T::zero(); N];
        for k in 0..self.nw {
            let c = self.lam[k] * T::of(self.w_sign[k] as f64);
            self.sub_row(self.w_id[k], c, &mut u);
        }
        u
    }

    /// One step of iterative refinement of the KKT system of the working set (taken as
    /// active) at the iterate of [`update_primal`](Self::update_primal). When x_unc is far
    /// outside the feasible set, x is the small difference of two large vectors and carries
    /// an error of order eps |x_unc| |R^-1|, in the active constraints and in stationarity
    /// alike. The residuals, computed from x itself (R x + v - u and bound - A x), are
    /// accurate, and one correction solve with the factors at hand (the LDL' of the working
    /// set, R^-1) brings x to the accuracy the conditioning allows.
    #[inline(never)]
    fn refine_primal(&mut self) {
        if self.nw == 0 {
            return;
        }
        // Stationarity residual in u-space, e = R x + v - u (zero in exact arithmetic).
        self.u = self.u_of_working_set();
        let mut e = [T::zero(); N];
        for i in 0..N {
            e[i] = (self.v[i] - self.u[i]) + dot(&self.r[i][i..], &self.x[i..]);
        }
        // Right-hand side rho_k + a_k e, with rho_k = s_k scale_k (bound_k - A_k x) the
        // residual of active constraint k.
        let mut rhs = [T::zero(); N];
        for k in 0..self.nw {
            let id = self.w_id[k] as usize;
            let up = self.w_sign[k] > 0;
            let (value, bound, scale) = if id < N {
                (
                    self.x[id],
                    if up { self.ub[id] } else { self.lb[id] },
                    self.bound_scale[id],
                )
            } else {
                let i = id - N;
                let b = if up { self.uba[i] } else { self.lba[i] };
                (self.row_value(i, &self.x), b, self.row_scale[i])
            };
            let sign = T::of(self.w_sign[k] as f64);
            rhs[k] = sign * scale * (bound - value) + sign * self.row_dot(self.w_id[k], &e);
        }
        // alpha = G^-1 rhs; dw = sum alpha_k a_k - e; x += R^-1 dw, u += sum alpha_k a_k,
        // lambda -= alpha.
        self.ldl_solve(&mut rhs);
        let mut da = [T::zero(); N];
        for k in 0..self.nw {
            let c = rhs[k] * T::of(self.w_sign[k] as f64);
            self.sub_row(self.w_id[k], -c, &mut da);
            self.lam[k] -= rhs[k];
        }
        // e becomes dw = da - e (in place: this runs at the deepest point of a solve, and a
        // microcontroller's stack is small).
        for j in 0..N {
            e[j] = da[j] - e[j];
        }
        let s = self.mul_rinv(&e);
        for i in 0..N {
            self.x[i] += s[i];
            self.u[i] += da[i];
        }
    }

    fn clear_skips(&mut self) {
        self.skip_bound = [false; N];
        self.skip_row = [false; M];
    }

    fn skip(&mut self, id: ConstraintId) {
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
    fn most_violated(&self, bland: bool) -> Option<(ConstraintId, i8)> {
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
            if consider(i, self.x[i], self.lb[i], self.ub[i], self.bound_scale[i]) {
                return best;
            }
        }
        match self.structure {
            RowStructure::CumulativeSum => {
                let mut acc = T::zero();
                for i in 0..M {
                    acc += self.x[i];
                    if consider(N + i, acc, self.lba[i], self.uba[i], self.row_scale[i]) {
                        return best;
                    }
                }
            }
            RowStructure::Dense => {
                for i in 0..M {
                    let v = self.row_value(i, &self.x);
                    if consider(N + i, v, self.lba[i], self.uba[i], self.row_scale[i]) {
                        return best;
                    }
                }
            }
        }
        best
    }

    /// The new row of the LDL' factor for constraint (id, sign) against the working set:
    /// g_k = a_k . a_j (signed), y = L^-1 g in `tmp_g`, r = D^-1 y in `tmp_p`; the member
    /// is appended (multiplier `lam`, right-hand side left to the caller) if its pivot
    /// gamma - y' D^-1 y shows it independent of the set. Returns whether it was.
    fn try_append(&mut self, id: ConstraintId, sign: i8, lam: T) -> bool {
        let n = self.nw;
        let mut row = [T::zero(); N];
        self.row_into(id, &mut row);
        let sj = T::of(sign as f64);
        let gamma = dot(&row, &row);
        for k in 0..n {
            self.tmp_g[k] = sj * T::of(self.w_sign[k] as f64) * self.row_dot(self.w_id[k], &row);
        }
        let mut pivot = gamma;
        for i in 0..n {
            let (done, rest) = self.tmp_g.split_at_mut(i);
            rest[0] -= dot(&self.ldl_l[i][..i], done);
        }
        for i in 0..n {
            let r = self.tmp_g[i] / self.ldl_d[i];
            pivot -= r * self.tmp_g[i];
            self.tmp_p[i] = r;
        }
        if !(n < N && pivot > self.settings.pivot_tol * gamma) {
            return false;
        }
        for k in 0..n {
            self.ldl_l[n][k] = self.tmp_p[k];
        }
        self.ldl_l[n][n] = T::one();
        self.ldl_d[n] = pivot;
        self.fwd_len = self.fwd_len.min(n);
        self.w_id[n] = id;
        self.w_sign[n] = sign;
        self.lam[n] = lam;
        self.nw = n + 1;
        true
    }

    /// Adds constraint (id, sign) to the working set with multiplier 0, or, if its row is
    /// linearly dependent on the working set, exchanges it against the member its dual
    /// ray blocks first.
    fn add_to_working_set(&mut self, id: ConstraintId, sign: i8) -> AddOutcome {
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
            ldl_back_solve(&self.ldl_l, n, &mut self.tmp_p);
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
                self.skip(id);
                return AddOutcome::Satisfied;
            }
            // Raise lambda_j by t, lower lambda_W by t p: blocked by the first lambda_k -> 0.
            let mut blocking: Option<usize> = None;
            let mut t = T::zero();
            for k in 0..n {
                if self.tmp_p[k] > self.settings.pivot_tol {
                    let tk = self.lam[k] / self.tmp_p[k];
                    if blocking.is_none() || tk < t {
                        t = tk;
                        blocking = Some(k);
                    }
                }
            }
            let Some(kb) = blocking else {
                return AddOutcome::Infeasible;
            };
            for k in 0..n {
                self.lam[k] -= t * self.tmp_p[k];
            }
            self.lam[kb] = T::zero();
            let carried = exchanged.map_or(T::zero(), |(t0, _)| t0);
            exchanged = Some((carried + t, t <= T::EPS));
            self.remove_from_working_set(kb);
        }
        AddOutcome::Infeasible
    }

    /// Removes working-set member p: a rank-one update of the trailing block of the LDL'
    /// factor (Gill, Golub, Murray, Saunders, method C1), then the row and column are dropped.
    fn remove_from_working_set(&mut self, p: usize) {
        let n = self.nw;
        if p >= n {
            return;
        }
        // Trailing block update with w = L[p+1.., p], alpha = D[p].
        let mut alpha = self.ldl_d[p];
        let mut w = [T::zero(); N];
        for i in p + 1..n {
            w[i] = self.ldl_l[i][p];
        }
        for j in p + 1..n {
            let pj = w[j];
            let dj = self.ldl_d[j] + alpha * pj * pj;
            let beta = pj * alpha / dj;
            alpha = self.ldl_d[j] * alpha / dj;
            self.ldl_d[j] = dj;
            for i in j + 1..n {
                w[i] -= pj * self.ldl_l[i][j];
                self.ldl_l[i][j] += beta * w[i];
            }
        }
        // Drop row and column p.
        for i in p + 1..n {
            for j in 0..p {
                self.ldl_l[i - 1][j] = self.ldl_l[i][j];
            }
            for j in p + 1..=i {
                self.ldl_l[i - 1][j - 1] = self.ldl_l[i][j];
            }
            self.ldl_d[i - 1] = self.ldl_d[i];
            self.w_id[i - 1] = self.w_id[i];
            self.w_sign[i - 1] = self.w_sign[i];
            self.lam[i - 1] = self.lam[i];
            self.lam_star[i - 1] = self.lam_star[i];
            self.w_rhs[i - 1] = self.w_rhs[i];
        }
        self.nw = n - 1;
        self.fwd_len = self.fwd_len.min(p);
        self.clear_skips();
    }
}

/// Solves L' y = b in place for the unit lower triangular L of the leading n x n block,
/// by columns of L' (rows of L, contiguous; the updates of a column vectorize).
#[inline]
fn ldl_back_solve<T: Real, const N: usize>(l: &[[T; N]; N], n: usize, b: &mut [T; N]) {
    for k in (0..n).rev() {
        let bk = b[k];
        for (bi, lk) in b[..k].iter_mut().zip(l[k][..k].iter()) {
            *bi -= *lk * bk;
        }
    }
}

/// The dot product of two slices (to the shorter length) in four partial sums: four
/// independent chains of additions pipeline (and vectorize) where one chain waits on each
/// addition's latency. Differs from the left-to-right sum by rounding only.
#[inline(always)]
fn dot<T: Real>(a: &[T], b: &[T]) -> T {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut ca = a.chunks_exact(4);
    let mut cb = b.chunks_exact(4);
    let (mut s0, mut s1, mut s2, mut s3) = (T::zero(), T::zero(), T::zero(), T::zero());
    for (x, y) in (&mut ca).zip(&mut cb) {
        s0 += x[0] * y[0];
        s1 += x[1] * y[1];
        s2 += x[2] * y[2];
        s3 += x[3] * y[3];
    }
    for (x, y) in ca.remainder().iter().zip(cb.remainder().iter()) {
        s0 += *x * *y;
    }
    (s0 + s1) + (s2 + s3)
}

enum AddOutcome {
    Added,
    /// Dependent on the working set and already satisfied given it: not added.
    Satisfied,
    /// Added after exchanging out dependent members; true if the exchange was a zero step.
    Exchanged(bool),
    Infeasible,
}
