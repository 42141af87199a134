//! A dense dual active-set QP solver, written for the condensed MPC problems of the
//! `controller` crate (eqs (20) and (28) of the MBD paper it implements):
//!
//! ```text
//! minimize 0.5 x'Hx + f'x   subject to   lb <= x <= ub,   lbA <= A x <= ubA
//! ```
//!
//! with H symmetric positive definite and fixed between ticks (only f and the bounds change).
//! It is a dense QP solver of its own, usable for any MPC (or any small dense QP): sizes
//! at compile time (`ActiveSetQp<T, N, M>`, N variables, M general rows, T = f32 or f64),
//! every buffer inside the value (no heap, no_std, no unsafe), a status for every failure
//! (example: `cargo run -p dense-qp --example dense_qp`; its README.md, "Use"). Its
//! limits: a positive semidefinite H only through proximal-point iterations
//! ([`QpSettings::eps_prox`], on by default), an indefinite one refused; O(N^3) per
//! Hessian and O(N^2) per working-set change, so it is meant for N and M up to a few
//! hundred; about 8 (4 N^2 + 3 M N) bytes in f64. [`QpSettings::default`] is for a QP of
//! any origin, [`QpSettings::mpc`] what this controller's MPCs run with. On the
//! Maros-Meszaros problems of qpbenchmark's dense positive definite subset it solves all
//! 19 at qpbenchmark's "default" criterion (`cargo run --release -p benches --bin
//! maros-meszaros`).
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
//! with no blocking member is checked against the rows themselves before it counts as a
//! proof of infeasibility (a ray spoiled by rounding restarts the solve from the working
//! set with a fresh factor instead; see `certified_infeasible`). An equality (both sides
//! equal) has a multiplier free in sign: a cold solve takes the equalities in first, and
//! they never leave. After a run of zero-length dual
//! steps the entering rule switches from "most violated" to "lowest index" (Bland's rule),
//! which cannot cycle. An iteration cap bounds the work in any case. Every failure is a
//! [`QpStatus`], never a panic.
//!
//! # Layout
//!
//! The files split the method as DAQP splits its core (the iteration in daqp.c a short loop
//! of named steps, the factor's updates in factorization.c):
//! - `setup.rs`: what is done once per Hessian (the factor R, R^-1, the normalized rows and
//!   their scales, the x-space directions);
//! - `rows.rs`: the constraint rows in u-space: values A x, right-hand sides d_k, products
//!   with a row;
//! - `linalg.rs`: the dot product and the products with R^-1 and R^-T;
//! - `factor.rs`: the LDL' factor of the working set's Gram matrix, its updates when a member
//!   is added or removed, and the solves with it (lambda*);
//! - `working_set.rs`: the working set's members, signs and multipliers, the constraints
//!   skipped, the state of Bland's rule, the entering constraint, adding (with the exchange
//!   of a dependent row) and removing a member;
//! - `primal.rs`: the primal iterate from the multipliers, and its refinement;
//! - `solve.rs`: the solve, a loop of the steps of the method.

#![no_std]
#![deny(unsafe_code)]
#![deny(missing_docs)]
// Index loops over fixed-size matrices read like the algebra they implement; the iterator
// forms clippy suggests obscure which index runs over what.
#![allow(clippy::needless_range_loop)]
// `!(x > tol)` is deliberate throughout: it is also true for NaN, which must fail the test.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod real;
pub use real::Real;

mod certify;
mod factor;
mod linalg;
mod primal;
mod rows;
mod setup;
mod solve;
mod working_set;

pub use setup::{QpSetup, SetupStage};

// Some forms here are chosen for the code they compile to, checked with the instruction counts
// (`cargo bench -p benches --bench instructions`) and the firmware's stack figure: the steps
// `solve`, `setup_rows` and the factor's updates are made of, each called once, are
// `#[inline(always)]` (inlined before the optimizer runs, they compile as one function would;
// inlined late, some made the frame of `solve`'s caller on the microcontroller larger);
// `blocking_member` writes alpha through a reference and `mul_rinv_t` into the caller's array
// (returned by value, they cost a register copy per iteration of the ratio test and an array
// copy); `load_problem` clears the working set in each failing branch, and `try_append` reads
// `nw` before the factor is extended (so the compiler knows the new member's index in range).

/// The outcome of a solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum QpStatus {
    /// KKT conditions met to the tolerances.
    Optimal,
    /// The budget ([`QpSettings::max_iter`]) was used up; the returned x is the last primal
    /// iterate, which may violate constraints, and the working set is kept for a warm
    /// solve to resume from.
    IterationLimit,
    /// The constraints admit no point (lower above upper, or a dual ray).
    Infeasible,
    /// H is not positive definite (its Cholesky factorization failed).
    NonConvex,
    /// The objective decreases without limit along a direction the constraints allow
    /// (possible only for a semidefinite H, solved by proximal-point iterations):
    /// [`ActiveSetQp::unbounded_direction`] returns it, a d with H d = 0, f'd < 0 and
    /// A d within the recession cone of the constraints.
    Unbounded,
    /// The iteration ended at a point whose KKT check failed (see
    /// [`ActiveSetQp::solve`], "Certificate"), also after the working set's factor was
    /// rebuilt: the data is beyond what this method resolves in this float type (a bound
    /// far from the rest, a Hessian near singular). The point is returned but is not
    /// certified optimal.
    Inaccurate,
    /// A NaN or infinite value in the data where a finite one is required.
    InvalidInput,
    /// `solve` was called before a successful `setup`.
    #[default]
    NotSetUp,
}

/// Why a setup was refused ([`ActiveSetQp::setup`] and its variants). The solver is then
/// not set up: a solve returns [`QpStatus::NotSetUp`] until a setup succeeds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SetupError {
    /// A NaN or infinite entry, or cumulative-sum rows with more rows than variables (M > N).
    InvalidInput,
    /// H is not positive definite (its Cholesky factorization failed, with the proximal
    /// shift too where [`QpSettings::eps_prox`] allows one).
    NonConvex,
    /// A setup built ahead ([`QpSetup`]) is not complete yet.
    Unfinished,
}

impl SetupError {
    /// The result of a setup from the status the setup computed internally (`Optimal`: set
    /// up).
    #[inline(always)]
    pub(crate) fn of(status: QpStatus) -> Result<(), SetupError> {
        match status {
            QpStatus::Optimal => Ok(()),
            QpStatus::NonConvex => Err(SetupError::NonConvex),
            QpStatus::NotSetUp => Err(SetupError::Unfinished),
            _ => Err(SetupError::InvalidInput),
        }
    }
}

/// A setup's result as the status a caller that reports one status keeps (`Optimal`: set
/// up), as the controller's MPCs do.
impl From<Result<(), SetupError>> for QpStatus {
    #[inline(always)]
    fn from(r: Result<(), SetupError>) -> Self {
        match r {
            Ok(()) => QpStatus::Optimal,
            Err(e) => e.into(),
        }
    }
}

impl From<SetupError> for QpStatus {
    fn from(e: SetupError) -> Self {
        match e {
            SetupError::InvalidInput => QpStatus::InvalidInput,
            SetupError::NonConvex => QpStatus::NonConvex,
            SetupError::Unfinished => QpStatus::NotSetUp,
        }
    }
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
    /// The budget of a solve: the most working-set changes it may make. A solve that uses
    /// it up returns [`QpStatus::IterationLimit`] with the working set and factor of its last
    /// iterate intact, so that the next (warm) solve resumes from there; the MPC then plans
    /// from that iterate made feasible (the budget exit of `IncrementalMpc::step`). Since a
    /// change costs at most a bounded amount of work, the budget bounds the solve's cost: it
    /// is how a deployed controller states its worst tick (README, "A budget per tick").
    /// The MPCs' budget ([`QpSettings::mpc`]), 400, is a safety net that the controller's
    /// problems do not reach; the default for a problem of any other origin, 10,000, is
    /// DAQP's (the Maros-Meszaros problems of the benchmark need up to about 500).
    pub max_iter: u16,
    /// Largest accepted constraint violation, in the normalized (u-space) metric.
    pub primal_tol: T,
    /// A multiplier below -dual_tol counts as negative.
    pub dual_tol: T,
    /// A new working-set row whose squared distance from the span of the others is below
    /// this is linearly dependent (the rows are normalized: 1 is the distance of an
    /// orthogonal one). The default, 1e-8 (f64; 1e3 eps in f32), keeps the Gram matrix's
    /// factor away from rows dependent to rounding, whose multipliers grow by the inverse
    /// of the pivot (a Maros-Meszaros problem, QPCBOEI1, drove them to 1e16 with 1e3 eps);
    /// the MPCs keep 1e3 eps ([`QpSettings::mpc`]).
    pub pivot_tol: T,
    /// Zero-length dual steps in a row after which the entering rule turns to Bland's.
    pub bland_after: u16,
    /// Constraints taken into the working set per full step: the most violated one, then,
    /// at the same iterate, the next most violated, up to this many (each with multiplier
    /// 0; the next dual step drops any that should not stay). Where many constraints become
    /// active at once, at a turn's onset, this saves the multiplier solve and the primal
    /// update between them; each is still one working-set change, counted against
    /// `max_iter`. 1 is the textbook method, and the default; the MPCs take 4
    /// ([`QpSettings::mpc`]). Under Bland's rule one at a time.
    pub adds_per_step: u16,
    /// Positive semidefinite Hessians: if the Cholesky factorization of H fails in
    /// [`setup`](ActiveSetQp::setup) and this is positive, H + eps_prox I is factored instead
    /// and each solve is a sequence of proximal-point iterations (each a warm solve of
    /// `min 0.5 x'Hx + f'x + eps_prox/2 |x - x_k|^2`, until x stops moving; see
    /// [`solve`](ActiveSetQp::solve)); 0 refuses such an H as [`QpStatus::NonConvex`].
    /// A Hessian that factors takes the plain path whatever this is. Relative to the
    /// Hessian's scale (times its largest diagonal entry). Default 1e-6 (f64; 1e2 eps in
    /// f32), as DAQP's automatic proximal regularization; the MPCs 0.
    pub eps_prox: T,
    /// The relative tolerance of the KKT check every `Optimal` passes (see
    /// [`solve`](ActiveSetQp::solve), "Certificate"): 10 sqrt(eps) (1.5e-7 in f64, 3.5e-3
    /// in f32), loose against the solver's own accuracy, tight against a wrong answer.
    pub certify_tol: T,
}

/// Bounds of this magnitude or beyond are infinite (DAQP's `DAQP_INF` convention): a lower
/// bound at or below -1e30 and an upper bound at or above 1e30 are absent, and a lower
/// bound at or above 1e30 (or an upper at or below -1e30) asks for x beyond any finite
/// value, [`QpStatus::Infeasible`].
pub const INFINITE_BOUND: f64 = 1e30;

/// The MPCs' budget of working-set changes per solve ([`QpSettings::mpc`]).
pub const MPC_MAX_ITER: u16 = 400;

impl<T: Real> Default for QpSettings<T> {
    /// The settings for a QP of any origin: the MPCs' ([`QpSettings::mpc`]) with the budget
    /// 10,000, the pivot tolerance 1e-8, one constraint added per step (the extras pay at
    /// the MPCs' turn onsets; on the Maros-Meszaros set they cost changes: DUALC1 23
    /// against 9, QPCBLEND 148 against 131) and proximal-point iterations for a
    /// semidefinite H.
    fn default() -> Self {
        QpSettings {
            max_iter: 10_000,
            adds_per_step: 1,
            pivot_tol: (T::EPS * T::of(1e3)).max(T::of(1e-8)),
            eps_prox: (T::EPS * T::of(1e2)).max(T::of(1e-6)),
            ..Self::mpc()
        }
    }
}

impl<T: Real> QpSettings<T> {
    /// The settings the controller's MPCs run with (the heading and surge QPs, positive
    /// definite, factored by the MPCs themselves): budget [`MPC_MAX_ITER`], the pivot
    /// tolerance 1e3 eps, no proximal iterations. Their instruction counts and trajectories
    /// are recorded with these.
    pub fn mpc() -> Self {
        let sqrt_eps = T::EPS.sqrt();
        QpSettings {
            max_iter: MPC_MAX_ITER,
            primal_tol: sqrt_eps * T::of(1e-2),
            dual_tol: sqrt_eps * T::of(1e-2),
            pivot_tol: T::EPS * T::of(1e3),
            bland_after: 8,
            adds_per_step: 4,
            eps_prox: T::zero(),
            certify_tol: sqrt_eps * T::of(10.0),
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

/// The data of one solve ([`ActiveSetQp::solve`]): the linear term and the bounds, by
/// reference (the solver copies the bounds in; nothing else is copied). A side that is
/// infinite, or at [`INFINITE_BOUND`] or beyond on its far side, is absent; `lb == ub` (or
/// `lba == uba`) is an equality.
#[derive(Clone, Copy, Debug)]
pub struct QpData<'a, T, const N: usize, const M: usize> {
    /// The linear term f.
    pub f: &'a [T; N],
    /// Lower bounds on x.
    pub lb: &'a [T; N],
    /// Upper bounds on x.
    pub ub: &'a [T; N],
    /// Lower bounds on A x.
    pub lba: &'a [T; M],
    /// Upper bounds on A x.
    pub uba: &'a [T; M],
}

/// Where a solve starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Start {
    /// From the empty working set (the equalities taken in first).
    Cold,
    /// From the last solve's working set, its factor and its multipliers: a tick whose
    /// active set did not change is one solve.
    Warm,
}

impl From<bool> for Start {
    /// `true` is [`Start::Warm`].
    fn from(warm: bool) -> Self {
        if warm {
            Start::Warm
        } else {
            Start::Cold
        }
    }
}

/// A constraint of the problem: a bound on x_i (`id < N`) or general row `id - N`.
type ConstraintId = u16;

/// The solver: setup data, workspace and result in one fixed-size value (no heap).
#[derive(Clone, Debug)]
pub struct ActiveSetQp<T, const N: usize, const M: usize> {
    settings: QpSettings<T>,
    /// The proximal weight the setup regularized H with (H + prox I factored, H only
    /// semidefinite), 0 for a positive definite H; a positive one makes `solve` run
    /// proximal-point iterations.
    prox: T,
    /// The largest entry of the Hessian the solver factors (f_scale H, see `QpSetup`), set
    /// by [`setup`](Self::setup): the scale of the proximal iterations' tests.
    h_size: T,
    /// What is derived from H and the row structure once per Hessian (setup.rs).
    setup: QpSetup<T, N, M>,
    /// The general rows A (kept for A x in the dense case).
    a: [[T; N]; M],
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
    /// Factor updates a warm re-setup made (members re-appended to the factor) that count
    /// against the next solve's budget, so that a tick's updates stay within `max_iter`.
    charged: u16,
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
    /// The last solve was [`QpStatus::Unbounded`], its direction in `tmp_g`.
    ray: bool,
    /// The last solve's status (NotSetUp after a setup).
    last: QpStatus,
    /// The proximal iterations' last step (see `solve_proximal`).
    prox_step: [T; N],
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
            prox: z,
            h_size: T::one(),
            setup: QpSetup::new(),
            a: [[z; N]; M],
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
            charged: 0,
            ldl_l: [[z; N]; N],
            ldl_d: [z; N],
            tmp_g: [z; N],
            tmp_p: [z; N],
            skip_bound: [false; N],
            skip_row: [false; M],
            ray: false,
            last: QpStatus::NotSetUp,
            prox_step: [z; N],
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

    /// The last solve's point, whatever its status: the solution after `Optimal`, the
    /// last iterate otherwise (which may violate constraints: the MPCs plan from it made
    /// feasible after `IterationLimit`). [`optimal_solution`](Self::optimal_solution) gives
    /// it only when it is the solution.
    pub fn solution(&self) -> &[T; N] {
        &self.x
    }

    /// The solution of the last solve if it was [`QpStatus::Optimal`]; `None` after any
    /// other outcome, or before a solve since the last setup (the point is stale).
    pub fn optimal_solution(&self) -> Option<&[T; N]> {
        (self.last == QpStatus::Optimal).then_some(&self.x)
    }

    /// The status of the last solve ([`QpStatus::NotSetUp`] before one since the last
    /// setup).
    pub fn last_status(&self) -> QpStatus {
        self.last
    }

    /// The unconstrained optimum -H^-1 f of the last solve.
    pub fn unconstrained_solution(&self) -> &[T; N] {
        &self.x_unc
    }

    /// Signed Lagrange multipliers of the bounds and the rows, in the caller's scaling:
    /// H x + f + sum mu_i e_i + A' mu_A = 0, with mu > 0 on an active upper side and
    /// mu < 0 on a lower; zero off the working set.
    pub fn multipliers(&self) -> ([T; N], [T; M]) {
        let mut bounds = [T::zero(); N];
        let mut rows = [T::zero(); M];
        // The solver's problem is f_scale times the caller's (see `QpSetup::f_scale`).
        let unscale = T::one() / self.setup.f_scale;
        for k in 0..self.nw {
            let id = self.w_id[k] as usize;
            let s = T::of(self.w_sign[k] as f64) * unscale;
            if id < N {
                bounds[id] = s * self.lam[k] * self.setup.bound_scale[id];
            } else if let Some(r) = rows.get_mut(id - N) {
                *r = s * self.lam[k] * self.setup.row_scale[id - N];
            }
        }
        (bounds, rows)
    }

    /// The working set: (constraint id, side) pairs, bound ids first-come.
    /// Id `i < N` is the bound on x_i, `N + j` the general row j; side +1 is upper.
    /// An equality (both sides equal) is on both sides; its side here is the one its
    /// multiplier's sign points to (free in sign in the working set).
    pub fn working_set(&self) -> impl Iterator<Item = (usize, i8)> + '_ {
        (0..self.nw).map(move |k| {
            let (id, s) = (self.w_id[k], self.w_sign[k]);
            let flip = self.lam[k] < T::zero() && self.is_equality(id);
            (id as usize, if flip { -s } else { s })
        })
    }

    /// The direction of an [`Unbounded`](QpStatus::Unbounded) solve (unit infinity norm):
    /// H d = 0, f'd < 0 and d within the constraints' recession cone, each checked before
    /// the status was given; `None` after any other outcome.
    pub fn unbounded_direction(&self) -> Option<&[T; N]> {
        self.ray.then_some(&self.tmp_g)
    }

    /// Forgets the working set (the next warm solve starts cold).
    pub fn clear_working_set(&mut self) {
        self.nw = 0;
    }
}
