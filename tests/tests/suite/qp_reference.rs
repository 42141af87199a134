//! The dual active-set QP solver (`controller::qp::ActiveSetQp`) against a reference
//! interior-point solver (Clarabel) and against the KKT conditions checked directly.
//!
//! Problem: minimize 0.5 x'Hx + f'x  s.t.  lb <= x <= ub,  lbA <= A x <= ubA.
//!
//! Every solution of ours is certified by its own KKT residuals (stationarity, primal
//! feasibility, dual feasibility, complementarity), which is the primary check and is
//! independent of the reference; Clarabel is a second, independent opinion on the objective
//! value and the solution. Statistics are printed with `eprintln!` (see them with
//! `cargo test -p tests --test suite qp_reference:: -- --nocapture`).
//!
//! Every random problem comes from a seeded ChaCha8 generator: the tests are deterministic.
//! Each test collects all its failures and prints its statistics before it fails, so a
//! failing run still shows how far off the solver is.

// `!(err <= tol)` rather than `err > tol` throughout, so that a NaN fails; index loops
// over matrix rows and columns read like the formulas.
#![allow(
    clippy::neg_cmp_op_on_partial_ord,
    clippy::needless_range_loop,
    clippy::too_many_arguments
)]

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use controller::discretize::zoh3;
use controller::model::{ParamSet, Vessel, VesselParams};
use controller::qp::{ActiveSetQp, QpInfo, QpSettings, QpStatus, RowStructure};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::fmt::Write as _;

// ---- tolerances --------------------------------------------------------------------------

/// KKT residuals of our solution, each scaled as described in [`Kkt`].
const KKT_TOL: f64 = 1e-8;
/// Objective against Clarabel's, relative to max(1, |J|).
const OBJ_TOL: f64 = 1e-7;
/// Clarabel's raw x against ours, relative to 1 + |x|_inf: the floor of the tolerance.
/// Clarabel stops at a duality gap of ~1e-10 (relative), so its objective is good to about
/// that, but its x only to sqrt(2 dJ / lambda_min(H)) along the weakest direction of H
/// (strong convexity): with |J| ~ 1e3 and lambda_min ~ 0.01, as in the heading problems,
/// that is ~5e-3. The tolerance is therefore max(X_TOL (1 + |x|), sqrt(2 RAW_DJ (1 + |J|) /
/// lambda_min)), with RAW_DJ a hundred times Clarabel's gap tolerance; the polished
/// reference below is the tight check on x.
const X_TOL: f64 = 1e-5;
const RAW_DJ: f64 = 1e-8;
/// The polished reference (Clarabel's active set, the equality-constrained QP solved by
/// nalgebra) against ours, relative to 1 + |x|_inf: max(POLISH_TOL, POLISH_COND_FACTOR eps
/// cond(H)), the forward error two backward-stable solutions of a system with condition
/// number cond(H) can differ by. (Measured: ~2e-12 at cond 1e2, ~5e-9 at 1e8, ~2e-7 at 1e9.)
const POLISH_TOL: f64 = 1e-9;
const POLISH_COND_FACTOR: f64 = 10.0;
/// Warm against cold solution, relative to 1 + |x|_inf, whatever cond(H) (measured: 5e-12 on
/// Hessians up to cond 4e8).
const WARM_TOL: f64 = 1e-9;
/// A designed problem's known optimum x*, relative to 1 + |x*|_inf: max(DESIGN_TOL, the
/// rounding tolerance above), since f = -(H x* + ...) is itself rounded and the optimum of
/// the rounded problem is x* only to ~eps cond(H) (1e-12 for the dense designs, cond <= 1e3;
/// up to ~1e-6 for the heading designs, cond up to 5e9).
const DESIGN_TOL: f64 = 1e-9;

// ---- problem data ------------------------------------------------------------------------

/// One QP. `a` always holds the explicit rows (for `CumulativeSum` the prefix-sum rows, which
/// the solver does not read but the checks and the reference do).
#[derive(Clone, Debug)]
struct Problem<const N: usize, const M: usize> {
    h: [[f64; N]; N],
    a: [[f64; N]; M],
    structure: RowStructure,
    f: [f64; N],
    lb: [f64; N],
    ub: [f64; N],
    lba: [f64; M],
    uba: [f64; M],
}

fn cumsum_rows<const N: usize, const M: usize>() -> [[f64; N]; M] {
    let mut a = [[0.0; N]; M];
    for (i, row) in a.iter_mut().enumerate() {
        for v in row.iter_mut().take(i + 1) {
            *v = 1.0;
        }
    }
    a
}

impl<const N: usize, const M: usize> Problem<N, M> {
    fn objective(&self, x: &[f64]) -> f64 {
        let mut j = 0.0;
        for i in 0..N {
            let mut hx = 0.0;
            for k in 0..N {
                hx += self.h[i][k] * x[k];
            }
            j += 0.5 * x[i] * hx + self.f[i] * x[i];
        }
        j
    }

    fn row_value(&self, i: usize, x: &[f64]) -> f64 {
        self.a[i].iter().zip(x.iter()).map(|(a, b)| a * b).sum()
    }

    fn describe(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "structure {:?}", self.structure);
        let _ = writeln!(s, "h = {:?}", self.h);
        if self.structure == RowStructure::Dense {
            let _ = writeln!(s, "a = {:?}", self.a);
        }
        let _ = writeln!(s, "f = {:?}", self.f);
        let _ = writeln!(s, "lb = {:?}\nub = {:?}", self.lb, self.ub);
        let _ = writeln!(s, "lba = {:?}\nuba = {:?}", self.lba, self.uba);
        s
    }
}

// ---- our solver --------------------------------------------------------------------------

#[derive(Clone, Debug)]
struct Ours<const N: usize, const M: usize> {
    info: QpInfo,
    x: [f64; N],
    mu_b: [f64; N],
    mu_a: [f64; M],
    working_set: Vec<(usize, i8)>,
}

fn solve_ours<const N: usize, const M: usize>(p: &Problem<N, M>) -> Ours<N, M> {
    let mut qp = Box::new(ActiveSetQp::<f64, N, M>::new(QpSettings::default()));
    let st = qp.setup(&p.h, &p.a, p.structure);
    assert_eq!(
        st,
        QpStatus::Optimal,
        "setup failed for a convex problem:\n{}",
        p.describe()
    );
    let info = qp.solve(&p.f, &p.lb, &p.ub, &p.lba, &p.uba, false);
    collect(&qp, info)
}

fn collect<const N: usize, const M: usize>(qp: &ActiveSetQp<f64, N, M>, info: QpInfo) -> Ours<N, M> {
    let mut mu_b = [0.0; N];
    let mut mu_a = [0.0; M];
    qp.multipliers(&mut mu_b, &mut mu_a);
    Ours {
        info,
        x: *qp.solution(),
        mu_b,
        mu_a,
        working_set: qp.working_set().collect(),
    }
}

// ---- KKT conditions ----------------------------------------------------------------------

/// KKT residuals of (x, mu) for a problem, each made dimensionless:
/// - `stat`: |H x + f + mu_b + A' mu_A|_inf over 1 + the largest magnitude of the terms that
///   are summed, componentwise: max_i of sum_k |H_ik x_k|, |f_i|, |mu_b,i|, sum_j |A_ji mu_j|.
///   This is the scale of the rounding error of the sum itself: a Hessian with entries of
///   1e9 and an x of 0.1 give terms of 1e8 that cancel to |f| ~ 0.03, and even the correctly
///   rounded optimum then has a residual of ~1e-8 against 1 + |Hx|_inf ~ 1. The residual
///   against the narrower scale 1 + max(|Hx|_inf, |f|_inf) is `stat_hx`, reported only;
/// - `primal`: the largest bound or row violation / (1 + max(|x|_inf, |A x|_inf));
/// - `dual`: the largest multiplier on a side that does not exist (mu > 0 with ub = +inf,
///   mu < 0 with lb = -inf), or of the sign opposite to the side the solver says it has
///   in its working set, or nonzero outside the working set, over 1 + the term scale of
///   `stat` (which includes the multipliers);
/// - `compl`: max |mu_i| * (slack of the side mu_i's sign points to), over the same. The
///   multipliers, not only |Hx| and |f|, belong in the scale: nearly dependent active
///   constraints (a bound and a prefix row) carry large multipliers of opposite signs that
///   cancel in A' mu, and then |mu_i| / (1 + |Hx|) ~ 30 turns a slack at the rounding level
///   into a residual above 1e-8. With this scale compl is the slack of the active
///   constraints weighted by |mu_i| / max|mu| <= 1, a relative measure like `primal`.
#[derive(Clone, Copy, Debug, Default)]
struct Kkt {
    stat: f64,
    stat_hx: f64,
    primal: f64,
    dual: f64,
    compl: f64,
}

impl Kkt {
    fn worst(&self) -> f64 {
        self.stat.max(self.primal).max(self.dual).max(self.compl)
    }

    fn merge_max(&mut self, k: &Kkt) {
        self.stat = self.stat.max(k.stat);
        self.stat_hx = self.stat_hx.max(k.stat_hx);
        self.primal = self.primal.max(k.primal);
        self.dual = self.dual.max(k.dual);
        self.compl = self.compl.max(k.compl);
    }
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

fn kkt<const N: usize, const M: usize>(p: &Problem<N, M>, o: &Ours<N, M>) -> Kkt {
    let x = &o.x;
    let mut hx = [0.0; N];
    let mut term_scale: f64 = 0.0;
    for i in 0..N {
        let mut habs = 0.0;
        for k in 0..N {
            hx[i] += p.h[i][k] * x[k];
            habs += (p.h[i][k] * x[k]).abs();
        }
        term_scale = term_scale.max(habs).max(p.f[i].abs()).max(o.mu_b[i].abs());
    }
    let mut r = [0.0; N];
    for i in 0..N {
        r[i] = hx[i] + p.f[i] + o.mu_b[i];
    }
    let mut at_mu_abs = [0.0; N];
    for (i, row) in p.a.iter().enumerate() {
        for k in 0..N {
            r[k] += row[k] * o.mu_a[i];
            at_mu_abs[k] += (row[k] * o.mu_a[i]).abs();
        }
    }
    term_scale = term_scale.max(inf_norm(&at_mu_abs));
    let gscale = 1.0 + inf_norm(&hx).max(inf_norm(&p.f));
    let ax: Vec<f64> = (0..M).map(|i| p.row_value(i, x)).collect();
    let xscale = 1.0 + inf_norm(x).max(inf_norm(&ax));

    let mut primal: f64 = 0.0;
    let mut dual: f64 = 0.0;
    let mut compl: f64 = 0.0;
    // (value, lo, hi, mu, working-set side or 0)
    let mut items: Vec<(f64, f64, f64, f64, i8)> = Vec::with_capacity(N + M);
    for i in 0..N {
        items.push((x[i], p.lb[i], p.ub[i], o.mu_b[i], 0));
    }
    for i in 0..M {
        items.push((ax[i], p.lba[i], p.uba[i], o.mu_a[i], 0));
    }
    for &(id, side) in &o.working_set {
        items[id].4 = side;
    }
    for (value, lo, hi, mu, side) in items {
        primal = primal.max(lo - value).max(value - hi);
        if mu > 0.0 {
            if hi == f64::INFINITY {
                dual = dual.max(mu);
            } else {
                compl = compl.max(mu * (hi - value).abs());
            }
        } else if mu < 0.0 {
            if lo == f64::NEG_INFINITY {
                dual = dual.max(-mu);
            } else {
                compl = compl.max(-mu * (value - lo).abs());
            }
        }
        match side {
            0 => dual = dual.max(mu.abs()),
            s => dual = dual.max((-(s as f64) * mu).max(0.0)),
        }
    }
    Kkt {
        stat: inf_norm(&r) / (1.0 + term_scale),
        stat_hx: inf_norm(&r) / gscale,
        primal: primal.max(0.0) / xscale,
        dual: dual / (1.0 + term_scale),
        compl: compl / (1.0 + term_scale),
    }
}

// ---- the reference: Clarabel ---------------------------------------------------------------

/// Tight settings: gap and residuals to 1e-10 (Clarabel's defaults are 1e-8), and a wider
/// equilibration range (the heading Hessians reach 1e9 on the diagonal).
fn clarabel_settings() -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(400)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .tol_ktratio(1e-8)
        .equilibrate_min_scaling(1e-8)
        .equilibrate_max_scaling(1e8)
        .equilibrate_max_iter(30)
        .build()
        .unwrap()
}

/// The same with almost no static regularization (which helps Clarabel on the worst
/// conditioned Hessians, where a regularization of 1e-8 is not small against the data).
fn clarabel_settings_lowreg() -> DefaultSettings<f64> {
    let mut s = clarabel_settings();
    s.static_regularization_constant = 1e-12;
    s
}

/// One constraint in Clarabel's orientation: `row . x <= b`, or `= b` if `eq`.
#[derive(Clone, Debug)]
struct RefRow {
    row: Vec<f64>,
    b: f64,
    eq: bool,
}

/// All the constraints of `p` as rows: the equalities (lo == hi) first, then each finite
/// side of the others (x <= hi as row x <= hi, x >= lo as -row x <= -lo).
fn reference_rows<const N: usize, const M: usize>(p: &Problem<N, M>) -> Vec<RefRow> {
    let mut eq_rows = vec![];
    let mut ineq_rows = vec![];
    let mut push = |row: Vec<f64>, lo: f64, hi: f64| {
        if lo == hi {
            eq_rows.push(RefRow { row, b: hi, eq: true });
            return;
        }
        if hi.is_finite() {
            ineq_rows.push(RefRow {
                row: row.clone(),
                b: hi,
                eq: false,
            });
        }
        if lo.is_finite() {
            ineq_rows.push(RefRow {
                row: row.iter().map(|v| -v).collect(),
                b: -lo,
                eq: false,
            });
        }
    };
    for i in 0..N {
        let mut e = vec![0.0; N];
        e[i] = 1.0;
        push(e, p.lb[i], p.ub[i]);
    }
    for i in 0..M {
        push(p.a[i].to_vec(), p.lba[i], p.uba[i]);
    }
    eq_rows.into_iter().chain(ineq_rows).collect()
}

struct RawSolution {
    status: SolverStatus,
    x: Vec<f64>,
    s: Vec<f64>,
    z: Vec<f64>,
}

/// Clarabel on min 0.5 x'Px + q'x s.t. row_i x + s_i = b_i, s in {0}^n_eq x R+^n_ineq.
fn clarabel_raw(
    h: &nalgebra::DMatrix<f64>,
    q: &[f64],
    rows: &[RefRow],
    settings: DefaultSettings<f64>,
) -> RawSolution {
    let n = q.len();
    // P: the upper triangle, column by column.
    let mut colptr = vec![0usize];
    let mut rowval = vec![];
    let mut nzval = vec![];
    for j in 0..n {
        for i in 0..=j {
            let v = 0.5 * (h[(i, j)] + h[(j, i)]);
            if v != 0.0 {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    let pm = CscMatrix::new(n, n, colptr, rowval, nzval);
    let m = rows.len();
    let mut colptr = vec![0usize];
    let mut rowval = vec![];
    let mut nzval = vec![];
    for j in 0..n {
        for (i, r) in rows.iter().enumerate() {
            if r.row[j] != 0.0 {
                rowval.push(i);
                nzval.push(r.row[j]);
            }
        }
        colptr.push(rowval.len());
    }
    let am = CscMatrix::new(m, n, colptr, rowval, nzval);
    let b: Vec<f64> = rows.iter().map(|r| r.b).collect();
    let n_eq = rows.iter().filter(|r| r.eq).count();
    let mut cones = vec![];
    if n_eq > 0 {
        cones.push(SupportedConeT::ZeroConeT(n_eq));
    }
    if m > n_eq {
        cones.push(SupportedConeT::NonnegativeConeT(m - n_eq));
    }
    let mut solver = DefaultSolver::new(&pm, q, &am, &b, &cones, settings).unwrap();
    solver.solve();
    RawSolution {
        status: solver.solution.status,
        x: solver.solution.x.clone(),
        s: solver.solution.s.clone(),
        z: solver.solution.z.clone(),
    }
}

/// The reference solution of a problem.
struct Reference {
    status: SolverStatus,
    /// Which formulation solved it: 0 the data as given (low regularization), 1 the same with
    /// Clarabel's default regularization, 2 the problem in y = L'x (H = L L'), where the
    /// objective is 0.5|y|^2 + g'y; 3 none, but an `AlmostSolved` iterate polished; 4 none.
    attempt: usize,
    /// Clarabel's x.
    x: Vec<f64>,
    /// Clarabel's x polished on its own active set (see [`polish`]), if that succeeded.
    polished: Option<Vec<f64>>,
}

/// Clarabel's solution of `p`. The data as given first; if Clarabel does not report
/// `Solved` (on Hessians with condition numbers above ~1e6 it can stop on
/// `InsufficientProgress` at these tolerances), with its default regularization, and then in
/// the variables y = L'x (nalgebra's Cholesky factor, independent of our solver), where the
/// objective is perfectly conditioned and the conditioning moves to the constraint rows.
fn clarabel_solve<const N: usize, const M: usize>(p: &Problem<N, M>) -> Reference {
    let rows = reference_rows(p);
    let h = nalgebra::DMatrix::from_fn(N, N, |i, j| p.h[i][j]);
    let mut failed = vec![];
    for attempt in 0..3 {
        let sol = match attempt {
            0 | 1 => {
                let settings = if attempt == 0 {
                    clarabel_settings_lowreg()
                } else {
                    clarabel_settings()
                };
                clarabel_raw(&h, &p.f, &rows, settings)
            }
            _ => {
                // x = L^-T y: rows become (L^-1 row')', the objective 0.5 y'y + (L^-1 f)'y.
                let l = h.clone().cholesky().expect("SPD").l();
                let solve_l = |v: &[f64]| -> Vec<f64> {
                    let rhs = nalgebra::DVector::from_column_slice(v);
                    l.solve_lower_triangular(&rhs)
                        .expect("nonsingular")
                        .iter()
                        .copied()
                        .collect()
                };
                let g = solve_l(&p.f);
                let yrows: Vec<RefRow> = rows
                    .iter()
                    .map(|r| RefRow {
                        row: solve_l(&r.row),
                        b: r.b,
                        eq: r.eq,
                    })
                    .collect();
                let ident = nalgebra::DMatrix::<f64>::identity(N, N);
                let mut sol = clarabel_raw(&ident, &g, &yrows, clarabel_settings_lowreg());
                let y = nalgebra::DVector::from_column_slice(&sol.x);
                let x = l.transpose().solve_upper_triangular(&y).expect("nonsingular");
                sol.x = x.iter().copied().collect();
                sol
            }
        };
        if sol.status == SolverStatus::Solved {
            let polished = polish(p, &rows, &sol);
            return Reference {
                status: sol.status,
                attempt,
                x: sol.x,
                polished,
            };
        }
        failed.push(sol);
    }
    // No formulation reached `Solved`: an `AlmostSolved` iterate still serves if it polishes
    // (the polished point is then verified on its own, see [`polish`]).
    for sol in &failed {
        if sol.status == SolverStatus::AlmostSolved {
            if let Some(px) = polish(p, &rows, sol) {
                return Reference {
                    status: sol.status,
                    attempt: 3,
                    x: sol.x.clone(),
                    polished: Some(px),
                };
            }
        }
    }
    let sol = failed.pop().unwrap();
    Reference {
        status: sol.status,
        attempt: 4,
        x: sol.x,
        polished: None,
    }
}

/// Clarabel's status alone, on the data as given (for the infeasible problems).
fn clarabel_status<const N: usize, const M: usize>(p: &Problem<N, M>) -> SolverStatus {
    let rows = reference_rows(p);
    let h = nalgebra::DMatrix::from_fn(N, N, |i, j| p.h[i][j]);
    clarabel_raw(&h, &p.f, &rows, clarabel_settings()).status
}

/// Polishes an interior-point solution on its own active set: the constraints Clarabel
/// finds active (equalities, and inequalities whose dual z_i exceeds the slack s_i) are
/// imposed as equalities G x = b and the equality-constrained QP is solved exactly with
/// nalgebra (null-space method: x = x_p + Z w, x_p = G^+ b and Z from an SVD of G, whose rows
/// are O(1) and well scaled, then the reduced system Z'HZ w = -Z'(H x_p + f) by Cholesky).
/// The result is accepted only if it is feasible for every constraint (to 1e-9) and its
/// least-squares multipliers of the inequalities are nonnegative (to 1e-9 of the gradient
/// scale): then it is the optimum to rounding, independent of our solver's code.
fn polish<const N: usize, const M: usize>(
    p: &Problem<N, M>,
    rows: &[RefRow],
    sol: &RawSolution,
) -> Option<Vec<f64>> {
    use nalgebra::{DMatrix, DVector};
    let active: Vec<&RefRow> = rows
        .iter()
        .enumerate()
        .filter(|(i, r)| r.eq || sol.z[*i] > sol.s[*i])
        .map(|(_, r)| r)
        .collect();
    let k = active.len();
    let h = DMatrix::from_fn(N, N, |i, j| p.h[i][j]);
    let f = DVector::from_column_slice(&p.f);
    let (xp, z) = if k == 0 {
        (DVector::zeros(N), DMatrix::identity(N, N))
    } else {
        // Pad G to at least N rows so the SVD returns all N right singular vectors.
        let m = k.max(N);
        let g = DMatrix::from_fn(m, N, |i, j| if i < k { active[i].row[j] } else { 0.0 });
        let b = DVector::from_fn(m, |i, _| if i < k { active[i].b } else { 0.0 });
        let svd = g.clone().svd(true, true);
        let (u, vt) = (svd.u.as_ref()?, svd.v_t.as_ref()?);
        let smax = svd.singular_values.max();
        let tol = 1e-9 * smax.max(1e-300);
        let mut xp = DVector::zeros(N);
        let mut null_cols = vec![];
        for (idx, &s) in svd.singular_values.iter().enumerate() {
            if s > tol {
                let coef = u.column(idx).dot(&b) / s;
                xp += vt.row(idx).transpose() * coef;
            } else {
                null_cols.push(vt.row(idx).transpose());
            }
        }
        // The active equalities must be consistent.
        let resid = (&g * &xp - &b).amax();
        if resid > 1e-9 * (1.0 + b.amax()) {
            return None;
        }
        let z = if null_cols.is_empty() {
            DMatrix::zeros(N, 0)
        } else {
            DMatrix::from_columns(&null_cols)
        };
        (xp, z)
    };
    let x = if z.ncols() == 0 {
        xp
    } else {
        let zhz = z.transpose() * &h * &z;
        let rhs = -(z.transpose() * (&h * &xp + &f));
        let w = zhz.cholesky()?.solve(&rhs);
        &xp + &z * w
    };
    // Feasibility for every constraint.
    for r in rows {
        let v: f64 = r.row.iter().zip(x.iter()).map(|(a, b)| a * b).sum();
        let viol = if r.eq { (v - r.b).abs() } else { v - r.b };
        if viol > 1e-9 * (1.0 + r.b.abs()) {
            return None;
        }
    }
    // Multipliers: G' lambda = -(H x + f) in the least-squares sense; inequalities need
    // lambda >= 0 and the residual must vanish (stationarity).
    let grad = &h * &x + &f;
    let gscale = 1.0 + grad.amax().max((&h * &x).amax()).max(f.amax());
    if k > 0 {
        let gt = DMatrix::from_fn(N, k, |i, j| active[j].row[i]);
        let lam = gt.clone().svd(true, true).solve(&(-&grad), 1e-12).ok()?;
        let stat = (&gt * &lam + &grad).amax();
        if stat > 1e-7 * gscale {
            return None;
        }
        for (j, r) in active.iter().enumerate() {
            if !r.eq && lam[j] < -1e-9 * gscale {
                return None;
            }
        }
    } else if grad.amax() > 1e-7 * gscale {
        return None;
    }
    Some(x.iter().copied().collect())
}

// ---- statistics and the per-problem check -------------------------------------------------

#[derive(Default)]
struct Stats {
    name: String,
    problems: usize,
    early_exits: usize,
    active_total: usize,
    max_active: usize,
    heavily_constrained: usize,
    iter_total: usize,
    max_iter: u16,
    kkt: Kkt,
    max_cond: f64,
    /// Against Clarabel's raw x, relative to 1 + |x|_inf, and as a fraction of its tolerance.
    max_dx: f64,
    max_dx_ratio: f64,
    max_dobj: f64,
    /// Against the polished reference, relative to 1 + |x|_inf, and as a fraction of its
    /// tolerance.
    polished: usize,
    max_dx_polished: f64,
    max_dx_polished_ratio: f64,
    /// Which Clarabel formulation solved the problems (see [`Reference::attempt`]).
    attempts: [usize; 5],
    max_dstar: f64,
    /// Problems where Clarabel found no solution in any formulation (KKT-checked only).
    ref_unavailable: usize,
    ours_s: f64,
    ref_s: f64,
    failures: usize,
    messages: String,
}

impl Stats {
    fn new(name: &str) -> Self {
        Stats {
            name: name.to_string(),
            ..Stats::default()
        }
    }

    /// Records a failure: the first one with its full message (the problem data), the next
    /// few with their first line.
    fn fail(&mut self, msg: String) {
        self.failures += 1;
        if self.failures == 1 {
            self.messages.push_str(&msg);
            self.messages.push('\n');
        } else if self.failures <= 8 {
            self.messages.push_str(msg.lines().next().unwrap_or(""));
            self.messages.push('\n');
        }
    }

    fn report(&self) {
        let n = self.problems.max(1) as f64;
        eprintln!(
            "[{}] {} problems (max cond(H) {:.1e}): early exits {}, >= N/3 active {}, active mean {:.1} max {}, \
             iterations mean {:.1} max {}\n  KKT max: stat {:.2e} (vs 1+|Hx|,|f| only: {:.2e}) primal {:.2e} \
             dual {:.2e} compl {:.2e}\n  Clarabel (formulation 0/1/2/almost+polished/failed: {:?}): max |dJ| {:.2e}, \
             raw max |dx| {:.2e} ({:.2} of tol); polished on {} problems: max |dx| {:.2e} ({:.2} of tol); \
             designed x*: max |dx| {:.2e}; no reference {}\n  time: ours {:.2} s, Clarabel {:.2} s; failures {}",
            self.name,
            self.problems,
            self.max_cond,
            self.early_exits,
            self.heavily_constrained,
            self.active_total as f64 / n,
            self.max_active,
            self.iter_total as f64 / n,
            self.max_iter,
            self.kkt.stat,
            self.kkt.stat_hx,
            self.kkt.primal,
            self.kkt.dual,
            self.kkt.compl,
            self.attempts,
            self.max_dobj,
            self.max_dx,
            self.max_dx_ratio,
            self.polished,
            self.max_dx_polished,
            self.max_dx_polished_ratio,
            self.max_dstar,
            self.ref_unavailable,
            self.ours_s,
            self.ref_s,
            self.failures,
        );
    }

    fn finish(&self) {
        self.report();
        assert!(
            self.failures == 0,
            "[{}] {} of {} problems failed; the first:\n{}",
            self.name,
            self.failures,
            self.problems,
            self.messages
        );
    }
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b.iter())
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
}

/// Checks one solution of ours: status Optimal, consistent info, KKT residuals; then against
/// `x_star` when the optimum is known by construction, and against Clarabel.
fn check_solution<const N: usize, const M: usize>(
    p: &Problem<N, M>,
    o: &Ours<N, M>,
    stats: &mut Stats,
    label: &str,
    x_star: Option<&[f64; N]>,
    reference: bool,
) {
    stats.problems += 1;
    stats.iter_total += o.info.iterations as usize;
    stats.max_iter = stats.max_iter.max(o.info.iterations);
    stats.active_total += o.info.active as usize;
    stats.max_active = stats.max_active.max(o.info.active as usize);
    if o.info.active as usize * 3 >= N {
        stats.heavily_constrained += 1;
    }
    if o.info.early_exit {
        stats.early_exits += 1;
    }
    // The spectrum of H (for the conditioning-aware tolerances), when a comparison needs it.
    let (lmin, cond) = if x_star.is_some() || reference {
        let eig = nalgebra::DMatrix::from_fn(N, N, |i, j| p.h[i][j]).symmetric_eigenvalues();
        (eig.min(), eig.max() / eig.min())
    } else {
        (f64::NAN, f64::NAN)
    };
    if cond.is_finite() {
        stats.max_cond = stats.max_cond.max(cond);
    }
    if o.info.status != QpStatus::Optimal {
        stats.fail(format!(
            "{label}: status {:?} (want Optimal), info {:?}\n{}",
            o.info.status,
            o.info,
            p.describe()
        ));
        return;
    }
    if o.info.active as usize != o.working_set.len() {
        stats.fail(format!(
            "{label}: info.active {} but working set {:?}",
            o.info.active, o.working_set
        ));
    }
    if o.info.early_exit && (o.info.iterations != 0 || o.info.active != 0) {
        stats.fail(format!("{label}: early exit with info {:?}", o.info));
    }
    let k = kkt(p, o);
    stats.kkt.merge_max(&k);
    if !(k.worst() <= KKT_TOL) {
        stats.fail(format!(
            "{label}: KKT residuals {k:?} above {KKT_TOL:e}; info {:?}\nx = {:?}\nmu_b = {:?}\nmu_a = {:?}\nworking set {:?}\n{}",
            o.info,
            o.x,
            o.mu_b,
            o.mu_a,
            o.working_set,
            p.describe()
        ));
    }
    let xs = 1.0 + inf_norm(&o.x);
    // Two solutions that are both exact to rounding differ by ~eps cond(H) (relative).
    let rounding_tol = POLISH_TOL.max(POLISH_COND_FACTOR * f64::EPSILON * cond);
    if let Some(xst) = x_star {
        let d = max_abs_diff(&o.x, xst) / (1.0 + inf_norm(xst));
        let tol = DESIGN_TOL.max(rounding_tol);
        stats.max_dstar = stats.max_dstar.max(d);
        if !(d <= tol) {
            stats.fail(format!(
                "{label}: |x - x*| / (1 + |x*|) = {d:.3e} above {tol:.3e} (cond(H) {cond:.2e})\nx = {:?}\nx* = {:?}\nworking set {:?}\n{}",
                o.x,
                xst,
                o.working_set,
                p.describe()
            ));
        }
    }

    if !reference {
        return;
    }
    let t0 = std::time::Instant::now();
    let r = clarabel_solve(p);
    stats.ref_s += t0.elapsed().as_secs_f64();
    stats.attempts[r.attempt] += 1;
    if r.status != SolverStatus::Solved {
        match &r.polished {
            Some(px) => {
                // Only the polished point is a reference; the raw iterate is not accurate.
                let j_ours = p.objective(&o.x);
                let j_ref = p.objective(px);
                let dobj = (j_ours - j_ref).abs() / j_ref.abs().max(1.0);
                stats.max_dobj = stats.max_dobj.max(dobj);
                stats.polished += 1;
                let d = max_abs_diff(&o.x, px);
                let tol = rounding_tol * xs;
                stats.max_dx_polished = stats.max_dx_polished.max(d / xs);
                stats.max_dx_polished_ratio = stats.max_dx_polished_ratio.max(d / tol);
                if !(dobj <= OBJ_TOL) || !(d <= tol) {
                    stats.fail(format!(
                        "{label}: against the polished reference (Clarabel {:?}): dJ {dobj:.3e}, |dx| = {d:.3e} above {tol:.3e}\nx ours = {:?}\nx ref = {:?}\n{}",
                        r.status,
                        o.x,
                        px,
                        p.describe()
                    ));
                }
            }
            // Clarabel failed in every formulation and its iterate does not polish: this
            // problem is verified by the KKT check alone (counted and printed).
            None => stats.ref_unavailable += 1,
        }
        return;
    }
    let j_ours = p.objective(&o.x);
    let j_ref = p.objective(&r.x);
    let dobj = (j_ours - j_ref).abs() / j_ref.abs().max(1.0);
    stats.max_dobj = stats.max_dobj.max(dobj);
    if !(dobj <= OBJ_TOL) {
        stats.fail(format!(
            "{label}: objective against Clarabel: |dJ| / max(1, |J|) = {dobj:.3e} above {OBJ_TOL:e} (J ours {j_ours}, ref {j_ref})\nx ours = {:?}\nx ref = {:?}\ninfo {:?} working set {:?}\n{}",
            o.x,
            r.x,
            o.info,
            o.working_set,
            p.describe()
        ));
    }
    // Raw Clarabel x: strong convexity bounds |x_ref - x*|_2 by sqrt(2 dJ / lambda_min)
    // with dJ Clarabel's objective error; RAW_DJ (1 + |J|) is a hundredfold margin over its
    // 1e-10 gap tolerance.
    let dx = max_abs_diff(&o.x, &r.x);
    let tol_raw = (X_TOL * xs).max((2.0 * RAW_DJ * (1.0 + j_ours.abs()) / lmin).sqrt());
    stats.max_dx = stats.max_dx.max(dx / xs);
    stats.max_dx_ratio = stats.max_dx_ratio.max(dx / tol_raw);
    if !(dx <= tol_raw) {
        stats.fail(format!(
            "{label}: x against Clarabel: |dx| = {dx:.3e} above {tol_raw:.3e} (lambda_min {lmin:.3e})\nx ours = {:?}\nx ref = {:?}\ninfo {:?} working set {:?}\n{}",
            o.x,
            r.x,
            o.info,
            o.working_set,
            p.describe()
        ));
    }
    // Polished x: both are the optimum up to rounding, which is ~eps cond(H) relative.
    if let Some(px) = &r.polished {
        stats.polished += 1;
        let d = max_abs_diff(&o.x, px);
        let tol = rounding_tol * xs;
        stats.max_dx_polished = stats.max_dx_polished.max(d / xs);
        stats.max_dx_polished_ratio = stats.max_dx_polished_ratio.max(d / tol);
        if !(d <= tol) {
            stats.fail(format!(
                "{label}: x against the polished reference: |dx| = {d:.3e} above {tol:.3e} (cond(H) {cond:.2e})\nx ours = {:?}\nx ref = {:?}\ninfo {:?} working set {:?}\n{}",
                o.x,
                px,
                o.info,
                o.working_set,
                p.describe()
            ));
        }
    }
}

/// Solves `p` cold with a fresh solver and checks the result (see [`check_solution`]).
fn check<const N: usize, const M: usize>(
    p: &Problem<N, M>,
    stats: &mut Stats,
    label: &str,
    x_star: Option<&[f64; N]>,
    reference: bool,
) -> Ours<N, M> {
    let t0 = std::time::Instant::now();
    let o = solve_ours(p);
    stats.ours_s += t0.elapsed().as_secs_f64();
    check_solution(p, &o, stats, label, x_star, reference);
    o
}

/// Every how many random N = 30 problems Clarabel is consulted: every one. (The workspace
/// builds clarabel with opt-level 3 in the dev profile, so the comparison costs ~1 ms a
/// problem in debug test builds too.)
fn reference_stride() -> usize {
    1
}

// ---- generators ----------------------------------------------------------------------------

fn log_uniform(rng: &mut ChaCha8Rng, lo_exp: f64, hi_exp: f64) -> f64 {
    10f64.powf(rng.random_range(lo_exp..hi_exp))
}

/// A step response s_m = sum_{i<=m} c rho^i, m < np (a growing one for rho > 1, as the
/// open-loop-unstable heading model has).
fn geometric_step_response(rng: &mut ChaCha8Rng, np: usize) -> Vec<f64> {
    let rho = rng.random_range(0.9..1.15);
    let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let c = sign * log_uniform(rng, -3.0, -1.0);
    let mut s = Vec::with_capacity(np);
    let mut acc = 0.0;
    let mut pw = 1.0;
    for _ in 0..np {
        acc += c * pw;
        pw *= rho;
        s.push(acc);
    }
    s
}

/// The heading step response s_m = c' sum_{i<=m} Ad^i Bd of the real CS2 sway-yaw model,
/// linearized at u0 and sampled at 0.1 s (open-loop unstable above u0 ~ 0.5 m/s).
fn heading_model_step_response(u0: f64, np: usize) -> Vec<f64> {
    let vessel = Vessel::new(VesselParams::named(ParamSet::Cs2)).unwrap();
    let (ac, bc) = vessel.sway_yaw_linearization(u0);
    let (ad, bd) = zoh3(&ac, &bc, 0.1).unwrap();
    let mut x = bd;
    let mut acc = nalgebra::Vector3::zeros();
    let mut s = Vec::with_capacity(np);
    for _ in 0..np {
        acc += x;
        s.push(acc[2]);
        x = ad * x;
    }
    s
}

/// H = q Theta' Theta + r I with Theta[j][i] = s_{j-i} (j >= i), as eq (20) builds it.
fn toeplitz_hessian<const N: usize>(s: &[f64], q: f64, r: f64) -> [[f64; N]; N] {
    let np = s.len();
    let mut h = [[0.0; N]; N];
    for i in 0..N {
        for l in i..N {
            let mut acc = 0.0;
            for j in l..np {
                acc += s[j - i] * s[j - l];
            }
            let v = q * acc + if i == l { r } else { 0.0 };
            h[i][l] = v;
            h[l][i] = v;
        }
    }
    h
}

/// f = q Theta' err.
fn toeplitz_gradient<const N: usize>(s: &[f64], q: f64, err: &[f64]) -> [f64; N] {
    let np = s.len();
    let mut f = [0.0; N];
    for (i, fi) in f.iter_mut().enumerate() {
        let mut acc = 0.0;
        for j in i..np {
            acc += s[j - i] * err[j];
        }
        *fi = q * acc;
    }
    f
}

/// A random SPD matrix B'B + delta I with Gaussian-like B, diagonal scaling spread
/// over `spread` decades (condition number up to ~10^(2 spread) times that of B'B + delta I).
fn random_spd<const N: usize>(rng: &mut ChaCha8Rng, spread: f64) -> [[f64; N]; N] {
    let mut b = [[0.0; N]; N];
    for row in b.iter_mut() {
        for v in row.iter_mut() {
            *v = rng.random_range(-1.0..1.0);
        }
    }
    let delta = log_uniform(rng, -1.0, 0.5);
    let d: Vec<f64> = (0..N).map(|_| log_uniform(rng, 0.0, spread.max(1e-9))).collect();
    let mut h = [[0.0; N]; N];
    for i in 0..N {
        for j in 0..N {
            let mut acc = 0.0;
            for k in 0..N {
                acc += b[k][i] * b[k][j];
            }
            if i == j {
                acc += delta;
            }
            h[i][j] = d[i] * acc * d[j];
        }
    }
    h
}

/// A random Hessian of the heading or surge kind: Toeplitz of a geometric step response
/// (most), of the real heading model (heading shape only), or random SPD.
fn random_hessian<const N: usize>(
    rng: &mut ChaCha8Rng,
    np: usize,
    heading: bool,
) -> ([[f64; N]; N], Option<Vec<f64>>) {
    let pick = rng.random_range(0..10);
    if pick < 6 {
        let s = geometric_step_response(rng, np);
        let q = log_uniform(rng, -1.0, 1.0);
        let r = log_uniform(rng, -2.0, 1.0);
        (toeplitz_hessian::<N>(&s, q, r), Some(s))
    } else if pick < 8 && heading {
        let s = heading_model_step_response(rng.random_range(0.2..1.2), np);
        let q = log_uniform(rng, -1.0, 1.0);
        let r = log_uniform(rng, -1.0, 1.0);
        (toeplitz_hessian::<N>(&s, q, r), Some(s))
    } else {
        (random_spd::<N>(rng, 1.0), None)
    }
}

/// A random linear term: from a tracking error (err_j = e0 + e1 j) through Theta' where the
/// Hessian came from a step response, else random; its scale is spread over decades so that
/// some problems are unconstrained and some have most constraints active.
fn random_gradient<const N: usize>(
    rng: &mut ChaCha8Rng,
    h: &[[f64; N]; N],
    s: Option<&[f64]>,
    x_scale: f64,
) -> [f64; N] {
    let mut f = [0.0; N];
    match s {
        Some(s) if rng.random_bool(0.7) => {
            let e0 = rng.random_range(-3.2..3.2);
            let e1 = rng.random_range(-0.05..0.05);
            let err: Vec<f64> = (0..s.len()).map(|j| e0 + e1 * j as f64).collect();
            f = toeplitz_gradient::<N>(s, 1.0, &err);
        }
        _ => {
            for v in f.iter_mut() {
                *v = rng.random_range(-1.0..1.0);
            }
        }
    }
    // Rescale so that the unconstrained optimum -H^-1 f has a chosen size relative to the
    // bounds (x_scale): from 1e-3 (unconstrained) to 1e3 (all bounds in play).
    let xu = unconstrained(h, &f);
    let target = x_scale * log_uniform(rng, -3.0, 3.0);
    let k = target / inf_norm(&xu).max(1e-300);
    for v in f.iter_mut() {
        *v *= k;
    }
    f
}

/// -H^-1 f by nalgebra's Cholesky (independent of the solver).
fn unconstrained<const N: usize>(h: &[[f64; N]; N], f: &[f64; N]) -> [f64; N] {
    let hm = nalgebra::DMatrix::from_fn(N, N, |i, j| h[i][j]);
    let fv = nalgebra::DVector::from_fn(N, |i, _| f[i]);
    let x = hm.cholesky().expect("SPD").solve(&fv);
    let mut out = [0.0; N];
    for i in 0..N {
        out[i] = -x[i];
    }
    out
}

/// The heading shape: N = 30 increments, |x_i| <= 0.5, 30 cumulative-sum rows
/// -1 - t <= sum_{j<=i} x_j <= 1 - t with t in [-1, 1]; Np = 70.
fn heading_problem(rng: &mut ChaCha8Rng) -> Problem<30, 30> {
    let (h, s) = random_hessian::<30>(rng, 70, true);
    let f = random_gradient(rng, &h, s.as_deref(), 0.5);
    let t = rng.random_range(-1.0..1.0);
    Problem {
        h,
        a: cumsum_rows(),
        structure: RowStructure::CumulativeSum,
        f,
        lb: [-0.5; 30],
        ub: [0.5; 30],
        lba: [-1.0 - t; 30],
        uba: [1.0 - t; 30],
    }
}

/// The surge shape: N = 5, |x_i| <= 5, 5 cumulative-sum rows -5 - t <= . <= 5 - t, t in
/// [-5, 5]; Np = 30.
fn surge_problem(rng: &mut ChaCha8Rng) -> Problem<5, 5> {
    let (h, s) = random_hessian::<5>(rng, 30, false);
    let f = random_gradient(rng, &h, s.as_deref(), 5.0);
    let t = rng.random_range(-5.0..5.0);
    Problem {
        h,
        a: cumsum_rows(),
        structure: RowStructure::CumulativeSum,
        f,
        lb: [-5.0; 5],
        ub: [5.0; 5],
        lba: [-5.0 - t; 5],
        uba: [5.0 - t; 5],
    }
}

/// A dense random problem: Gaussian A, a feasible point x0 in the box, rows around A x0
/// (some one-sided, some equalities), bounds |x| <= 1 (a few free variables).
fn dense_problem<const N: usize, const M: usize>(rng: &mut ChaCha8Rng) -> Problem<N, M> {
    let h = if rng.random_bool(0.5) {
        random_spd::<N>(rng, 1.0)
    } else {
        let s = geometric_step_response(rng, N + 20);
        toeplitz_hessian::<N>(&s, 1.0, log_uniform(rng, -2.0, 1.0))
    };
    let mut a = [[0.0; N]; M];
    for row in a.iter_mut() {
        for v in row.iter_mut() {
            *v = rng.random_range(-1.0..1.0);
        }
    }
    let mut lb = [-1.0; N];
    let mut ub = [1.0; N];
    for i in 0..N {
        if rng.random_bool(0.1) {
            lb[i] = f64::NEG_INFINITY;
        }
        if rng.random_bool(0.1) {
            ub[i] = f64::INFINITY;
        }
    }
    let x0: Vec<f64> = (0..N).map(|_| rng.random_range(-0.9..0.9)).collect();
    let n_eq = if rng.random_bool(0.3) {
        rng.random_range(1..=(N / 4).max(1))
    } else {
        0
    };
    let mut lba = [0.0; M];
    let mut uba = [0.0; M];
    for i in 0..M {
        let v: f64 = a[i].iter().zip(x0.iter()).map(|(a, b)| a * b).sum();
        if i < n_eq {
            lba[i] = v;
            uba[i] = v;
            continue;
        }
        lba[i] = v - rng.random_range(0.0..1.0);
        uba[i] = v + rng.random_range(0.0..1.0);
        match rng.random_range(0..6) {
            0 => lba[i] = f64::NEG_INFINITY,
            1 => uba[i] = f64::INFINITY,
            _ => {}
        }
    }
    let f = random_gradient(rng, &h, None, 1.0);
    Problem {
        h,
        a,
        structure: RowStructure::Dense,
        f,
        lb,
        ub,
        lba,
        uba,
    }
}

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

// ---- random problems against the reference -------------------------------------------------

fn heading_family(seed: u64, count: usize, name: &str) {
    let mut r = rng(seed);
    let stride = reference_stride();
    let mut stats = Stats::new(name);
    let t0 = std::time::Instant::now();
    for k in 0..count {
        let p = heading_problem(&mut r);
        check(&p, &mut stats, &format!("{name} #{k}"), None, k % stride == 0);
    }
    eprintln!(
        "[{name}] {:.2} s (Clarabel on every {stride}. problem)",
        t0.elapsed().as_secs_f64()
    );
    stats.finish();
}

/// 1000 heading-shape problems in two halves (so that the test harness runs them on two
/// threads).
#[test]
fn heading_shape_random_problems_a() {
    heading_family(0x4e4144494e47, 500, "heading A N=30 M=30 cumulative");
}

#[test]
fn heading_shape_random_problems_b() {
    heading_family(0x4e4144494e48, 500, "heading B N=30 M=30 cumulative");
}

#[test]
fn surge_shape_random_problems() {
    let mut r = rng(0x5355524745);
    let mut stats = Stats::new("surge N=5 M=5 cumulative");
    for k in 0..1000 {
        let p = surge_problem(&mut r);
        check(&p, &mut stats, &format!("surge #{k}"), None, true);
    }
    stats.finish();
}

fn dense_family<const N: usize, const M: usize>(seed: u64, count: usize) {
    let mut r = rng(seed);
    let mut stats = Stats::new(&format!("dense N={N} M={M}"));
    for k in 0..count {
        let p = dense_problem::<N, M>(&mut r);
        check(&p, &mut stats, &format!("dense {N}x{M} #{k}"), None, true);
    }
    stats.finish();
}

#[test]
fn dense_random_problems() {
    dense_family::<10, 6>(101, 80);
    dense_family::<10, 25>(102, 80);
    dense_family::<20, 20>(103, 40);
}

#[test]
fn dense_random_problems_large() {
    dense_family::<30, 15>(104, 25);
    dense_family::<30, 45>(105, 15);
}

// ---- degenerate problems with a known optimum -----------------------------------------------

/// f = -(H x* + mu_b + A' mu_A): with x* feasible, the multipliers of the right signs and
/// nonzero only on active constraints, x* is the (unique) optimum by the KKT conditions.
fn designed_gradient<const N: usize, const M: usize>(
    h: &[[f64; N]; N],
    a: &[[f64; N]; M],
    x_star: &[f64; N],
    mu_b: &[f64; N],
    mu_a: &[f64; M],
) -> [f64; N] {
    let mut f = [0.0; N];
    for i in 0..N {
        let mut g = mu_b[i];
        for k in 0..N {
            g += h[i][k] * x_star[k];
        }
        for (j, row) in a.iter().enumerate() {
            g += row[i] * mu_a[j];
        }
        f[i] = -g;
    }
    f
}

fn hx_scale<const N: usize>(h: &[[f64; N]; N], x: &[f64; N]) -> f64 {
    let mut m: f64 = 0.0;
    for row in h {
        m = m.max(row.iter().zip(x.iter()).map(|(a, b)| a * b).sum::<f64>().abs());
    }
    1.0 + m
}

/// A multiplier magnitude for an active constraint: zero (weakly active, the degenerate
/// case) with probability `p_zero`, else spread over three decades of `scale`.
fn multiplier(rng: &mut ChaCha8Rng, scale: f64, p_zero: f64) -> f64 {
    if rng.random_bool(p_zero) {
        0.0
    } else {
        scale * log_uniform(rng, -2.0, 1.0)
    }
}

/// The heading shape with a designed optimum: |x_i| <= 0.5 with several components exactly
/// at +-0.5, the cumulative-sum rows' common upper (lower) bound equal to the largest
/// (smallest) prefix sum, with zero increments after it so that several rows are active at
/// once (linearly dependent on the bounds and each other), some multipliers zero.
fn designed_heading_problem(
    rng: &mut ChaCha8Rng,
    all_zero_multipliers: bool,
) -> (Problem<30, 30>, [f64; 30]) {
    const N: usize = 30;
    let (h, _) = random_hessian::<N>(rng, 70, true);
    let mut x = [0.0; N];
    for v in x.iter_mut() {
        *v = match rng.random_range(0..10) {
            0..=2 => {
                if rng.random_bool(0.5) {
                    0.5
                } else {
                    -0.5
                }
            }
            3 => 0.0,
            _ => rng.random_range(-0.45..0.45),
        };
    }
    // Zero increments after a random index: equal prefix sums there.
    let k = rng.random_range(0..N - 4);
    for v in x[k + 1..k + 1 + rng.random_range(1..4)].iter_mut() {
        *v = 0.0;
    }
    let a: [[f64; N]; N] = cumsum_rows();
    let mut sums = [0.0; N];
    let mut acc = 0.0;
    for i in 0..N {
        acc += x[i];
        sums[i] = acc;
    }
    let smax = sums.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let smin = sums.iter().cloned().fold(f64::INFINITY, f64::min);
    let upper_active = rng.random_bool(0.7);
    let lower_active = rng.random_bool(0.5);
    let uba_v = if upper_active {
        smax
    } else {
        smax + rng.random_range(0.01..0.5)
    };
    let lba_v = if lower_active {
        smin
    } else {
        smin - rng.random_range(0.01..0.5)
    };
    let scale = hx_scale(&h, &x);
    let pz = if all_zero_multipliers { 1.0 } else { 0.3 };
    let mut mu_b = [0.0; N];
    for i in 0..N {
        if x[i] == 0.5 {
            mu_b[i] = multiplier(rng, scale, pz);
        } else if x[i] == -0.5 {
            mu_b[i] = -multiplier(rng, scale, pz);
        }
    }
    let mut mu_a = [0.0; N];
    for i in 0..N {
        if upper_active && sums[i] == uba_v {
            mu_a[i] = multiplier(rng, scale, pz);
        } else if lower_active && sums[i] == lba_v {
            mu_a[i] = -multiplier(rng, scale, pz);
        }
    }
    let f = designed_gradient(&h, &a, &x, &mu_b, &mu_a);
    (
        Problem {
            h,
            a,
            structure: RowStructure::CumulativeSum,
            f,
            lb: [-0.5; N],
            ub: [0.5; N],
            lba: [lba_v; N],
            uba: [uba_v; N],
        },
        x,
    )
}

/// Which side of a constraint is active at the designed optimum.
#[derive(Clone, Copy, PartialEq, Debug)]
enum Side {
    Free,
    Upper,
    Lower,
    Equal,
}

fn random_side(rng: &mut ChaCha8Rng) -> Side {
    match rng.random_range(0..10) {
        0..=3 => Side::Free,
        4..=6 => Side::Upper,
        7..=8 => Side::Lower,
        _ => Side::Equal,
    }
}

/// Bounds for a constraint with value v at x* and the given active side, and its signed
/// multiplier.
fn designed_bounds(rng: &mut ChaCha8Rng, v: f64, side: Side, mu: f64) -> (f64, f64, f64) {
    let gap = |rng: &mut ChaCha8Rng| {
        if rng.random_bool(0.15) {
            f64::INFINITY
        } else {
            rng.random_range(0.05..1.0)
        }
    };
    match side {
        Side::Free => (v - gap(rng), v + gap(rng), 0.0),
        Side::Upper => (v - gap(rng), v, mu),
        Side::Lower => (v, v + gap(rng), -mu),
        Side::Equal => (v, v, if rng.random_bool(0.5) { mu } else { -mu }),
    }
}

/// A dense N = 8 problem with a designed optimum and the degenerate row patterns:
/// row 1 duplicates row 0 (same bounds), row 2 is e_1 with the bounds of x_1, row 5 =
/// row 3 + row 4 with the bounds summed where both are active on the same side, row 7 =
/// 2 row 6 with doubled bounds, row 8 an equality (lbA == ubA), row 9 duplicates row 0
/// with a looser upper bound. Bounds and rows active at random, multipliers split over
/// the dependent copies at random, some zero.
fn designed_dense_problem(rng: &mut ChaCha8Rng, all_zero_multipliers: bool) -> (Problem<8, 10>, [f64; 8]) {
    const N: usize = 8;
    const M: usize = 10;
    let h = random_spd::<N>(rng, 0.5);
    let mut x = [0.0; N];
    for v in x.iter_mut() {
        *v = rng.random_range(-1.0..1.0);
    }
    let rand_row = |rng: &mut ChaCha8Rng| -> [f64; N] {
        let mut r = [0.0; N];
        for v in r.iter_mut() {
            *v = rng.random_range(-1.0..1.0);
        }
        r
    };
    let mut a = [[0.0; N]; M];
    a[0] = rand_row(rng);
    a[1] = a[0];
    a[2][1] = 1.0;
    a[3] = rand_row(rng);
    a[4] = rand_row(rng);
    for j in 0..N {
        a[5][j] = a[3][j] + a[4][j];
    }
    a[6] = rand_row(rng);
    for j in 0..N {
        a[7][j] = 2.0 * a[6][j];
    }
    a[8] = rand_row(rng);
    a[9] = a[0];
    let scale = hx_scale(&h, &x);
    let pz = if all_zero_multipliers { 1.0 } else { 0.3 };
    let mu = |rng: &mut ChaCha8Rng| multiplier(rng, scale, pz);

    let mut lb = [0.0; N];
    let mut ub = [0.0; N];
    let mut mu_b = [0.0; N];
    let mut bound_side = [Side::Free; N];
    for i in 0..N {
        let mut side = random_side(rng);
        if side == Side::Equal && rng.random_bool(0.7) {
            side = Side::Upper;
        }
        bound_side[i] = side;
        let m = mu(rng);
        let (lo, hi, mb) = designed_bounds(rng, x[i], side, m);
        lb[i] = lo;
        ub[i] = hi;
        mu_b[i] = mb;
    }
    let value = |row: &[f64; N]| -> f64 { row.iter().zip(x.iter()).map(|(a, b)| a * b).sum() };
    let mut lba = [0.0; M];
    let mut uba = [0.0; M];
    let mut mu_a = [0.0; M];
    // Independent rows 0, 3, 4, 6, 8.
    let mut row_side = [Side::Free; M];
    for &i in &[0usize, 3, 4, 6] {
        row_side[i] = random_side(rng);
        let m = mu(rng);
        let (lo, hi, ma) = designed_bounds(rng, value(&a[i]), row_side[i], m);
        lba[i] = lo;
        uba[i] = hi;
        mu_a[i] = ma;
    }
    row_side[8] = Side::Equal;
    let m = mu(rng);
    let (lo, hi, ma) = designed_bounds(rng, value(&a[8]), Side::Equal, m);
    lba[8] = lo;
    uba[8] = hi;
    mu_a[8] = ma;
    // Row 1: the same row with the same bounds; split row 0's multiplier between the copies.
    lba[1] = lba[0];
    uba[1] = uba[0];
    let t = rng.random_range(0.0..1.0);
    mu_a[1] = mu_a[0] * t;
    mu_a[0] *= 1.0 - t;
    // Row 9: row 0 again with a looser upper bound (and the same lower bound).
    lba[9] = lba[0];
    uba[9] = uba[0] + rng.random_range(0.01..0.5);
    if mu_a[0] < 0.0 || mu_a[1] < 0.0 {
        // Lower side active: row 9's lower bound is active too; give it a share.
        let t = rng.random_range(0.0..1.0);
        mu_a[9] = mu_a[0] * t;
        mu_a[0] *= 1.0 - t;
    }
    // Row 2: e_1 with the bounds of x_1; split the bound's multiplier.
    lba[2] = lb[1];
    uba[2] = ub[1];
    let t = rng.random_range(0.0..1.0);
    mu_a[2] = mu_b[1] * t;
    mu_b[1] *= 1.0 - t;
    // Row 5 = row 3 + row 4: active (weakly, or with a multiplier share) when both are on the
    // same side; else loose.
    let v5 = value(&a[5]);
    match (row_side[3], row_side[4]) {
        (Side::Upper, Side::Upper) => {
            lba[5] = v5 - 1.0;
            uba[5] = v5;
            mu_a[5] = mu(rng);
        }
        (Side::Lower, Side::Lower) => {
            lba[5] = v5;
            uba[5] = v5 + 1.0;
            mu_a[5] = -mu(rng);
        }
        _ => {
            lba[5] = v5 - rng.random_range(0.05..1.0);
            uba[5] = v5 + rng.random_range(0.05..1.0);
        }
    }
    // Row 7 = 2 row 6 with its bounds doubled: active exactly when row 6 is; split.
    lba[7] = 2.0 * lba[6];
    uba[7] = 2.0 * uba[6];
    let t = rng.random_range(0.0..1.0);
    mu_a[7] = 0.5 * mu_a[6] * t;
    mu_a[6] *= 1.0 - t;
    let f = designed_gradient(&h, &a, &x, &mu_b, &mu_a);
    (
        Problem {
            h,
            a,
            structure: RowStructure::Dense,
            f,
            lb,
            ub,
            lba,
            uba,
        },
        x,
    )
}

#[test]
fn degenerate_heading_shape_known_optimum() {
    let mut r = rng(0xde6e);
    let mut stats = Stats::new("designed heading (ties, weakly active)");
    let stride = reference_stride();
    for k in 0..200 {
        let (p, x) = designed_heading_problem(&mut r, k % 4 == 0);
        check(
            &p,
            &mut stats,
            &format!("designed heading #{k}"),
            Some(&x),
            k % stride == 0,
        );
    }
    stats.finish();
}

#[test]
fn degenerate_dense_known_optimum() {
    let mut r = rng(0xde6f);
    let mut stats = Stats::new("designed dense N=8 M=10 (duplicate/redundant/equality rows)");
    for k in 0..300 {
        let (p, x) = designed_dense_problem(&mut r, k % 5 == 0);
        check(&p, &mut stats, &format!("designed dense #{k}"), Some(&x), true);
    }
    stats.finish();
}

/// Hand-written degenerate cases, each with its optimum known.
#[test]
fn degenerate_hand_written_cases() {
    let mut stats = Stats::new("hand-written degenerate");
    let h2 = [[2.0, 0.5], [0.5, 1.0]];
    // 1. The unconstrained optimum exactly on a bound: x* = (0.5, 0.2), f = -H x*.
    {
        let xs = [0.5, 0.2];
        let f = designed_gradient::<2, 1>(&h2, &[[0.0, 0.0]], &xs, &[0.0; 2], &[0.0]);
        let p = Problem {
            h: h2,
            a: [[1.0, 1.0]],
            structure: RowStructure::Dense,
            f,
            lb: [-0.5; 2],
            ub: [0.5; 2],
            lba: [-10.0],
            uba: [10.0],
        };
        check(&p, &mut stats, "optimum on a bound", Some(&xs), true);
    }
    // 2. Three constraints meet at a vertex in 2-D: x0 <= 0.5, x1 <= 0.5, x0 + x1 <= 1, all
    //    active with positive multipliers; and the same with the unconstrained optimum at it.
    for (mu0, mu1, mua) in [(1.0, 2.0, 3.0), (0.0, 0.0, 0.0), (0.0, 0.0, 5.0), (1.0, 0.0, 0.0)] {
        let xs = [0.5, 0.5];
        let a = [[1.0, 1.0]];
        let f = designed_gradient::<2, 1>(&h2, &a, &xs, &[mu0, mu1], &[mua]);
        let p = Problem {
            h: h2,
            a,
            structure: RowStructure::Dense,
            f,
            lb: [-0.5; 2],
            ub: [0.5; 2],
            lba: [-1.0],
            uba: [1.0],
        };
        check(
            &p,
            &mut stats,
            &format!("vertex mu ({mu0}, {mu1}, {mua})"),
            Some(&xs),
            true,
        );
        // The same as cumulative-sum rows (row 1 is x0 + x1).
        let a2 = cumsum_rows::<2, 2>();
        let f = designed_gradient::<2, 2>(&h2, &a2, &xs, &[mu0, mu1], &[0.0, mua]);
        let p = Problem {
            h: h2,
            a: a2,
            structure: RowStructure::CumulativeSum,
            f,
            lb: [-0.5; 2],
            ub: [0.5; 2],
            lba: [-1.0; 2],
            uba: [1.0; 2],
        };
        check(
            &p,
            &mut stats,
            &format!("vertex cumsum mu ({mu0}, {mu1}, {mua})"),
            Some(&xs),
            true,
        );
    }
    // 3. The same row three times (Dense), active, with the multiplier on one copy.
    {
        let h = [[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]];
        let row = [1.0, -2.0, 0.5];
        let a = [row, row, row];
        let xs = [0.3, -0.1, 0.4];
        let v: f64 = row.iter().zip(xs.iter()).map(|(a, b)| a * b).sum();
        let f = designed_gradient::<3, 3>(&h, &a, &xs, &[0.0; 3], &[0.0, 2.5, 0.0]);
        let p = Problem {
            h,
            a,
            structure: RowStructure::Dense,
            f,
            lb: [-1.0; 3],
            ub: [1.0; 3],
            lba: [-5.0, -5.0, -5.0],
            uba: [v, v, v],
        };
        check(&p, &mut stats, "triplicate row", Some(&xs), true);
    }
    // 4. A row equal to a bound: row e_0 with the bounds of x_0, and x_0 at its upper bound.
    {
        let h = [[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]];
        let a = [[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]];
        let xs = [0.7, 0.2, -0.3];
        let f = designed_gradient::<3, 2>(&h, &a, &xs, &[1.0, 0.0, 0.0], &[1.0, 0.0]);
        let p = Problem {
            h,
            a,
            structure: RowStructure::Dense,
            f,
            lb: [-0.7, -1.0, -1.0],
            ub: [0.7, 1.0, 1.0],
            lba: [-0.7, -3.0],
            uba: [0.7, 3.0],
        };
        check(&p, &mut stats, "row equals a bound", Some(&xs), true);
    }
    // 5. Equality constraints: two lbA == ubA rows in 3-D plus an active bound: x* is a
    //    vertex of the equalities and the bound (all three dependent-free), multipliers of
    //    both signs.
    {
        let h = [[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]];
        let a = [[1.0, 1.0, 1.0], [1.0, -1.0, 0.0]];
        let xs = [0.2, 0.1, 0.5];
        let f = designed_gradient::<3, 2>(&h, &a, &xs, &[0.0, 0.0, 0.8], &[-1.5, 0.7]);
        let p = Problem {
            h,
            a,
            structure: RowStructure::Dense,
            f,
            lb: [-1.0, -1.0, -1.0],
            ub: [1.0, 1.0, 0.5],
            lba: [0.8, 0.1],
            uba: [0.8, 0.1],
        };
        check(&p, &mut stats, "equalities", Some(&xs), true);
    }
    // 6. A fixed variable (lb == ub) and an equality cumulative-sum row.
    {
        let h = [[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]];
        let a = cumsum_rows::<3, 3>();
        let xs = [0.25, -0.25, 0.1];
        let f = designed_gradient::<3, 3>(&h, &a, &xs, &[0.0, -2.0, 0.0], &[0.0, 0.0, 1.0]);
        let p = Problem {
            h,
            a,
            structure: RowStructure::CumulativeSum,
            f,
            lb: [-0.5, -0.25, -0.5],
            ub: [0.5, -0.25, 0.5],
            lba: [-1.0, -1.0, 0.1],
            uba: [1.0, 1.0, 0.1],
        };
        check(
            &p,
            &mut stats,
            "fixed variable and equality cumsum row",
            Some(&xs),
            true,
        );
    }
    // 7. Every bound active (a vertex of the box) in the heading shape, with the rows
    //    through the vertex active too: x* = (0.5, -0.5, 0.5, -0.5, ...), prefix sums 0.5, 0.
    {
        const N: usize = 30;
        let s = heading_model_step_response(0.8, 70);
        let h = toeplitz_hessian::<N>(&s, 1.0, 1.0);
        let a = cumsum_rows::<N, N>();
        let mut xs = [0.0; N];
        let mut mu_b = [0.0; N];
        let mut mu_a = [0.0; N];
        for i in 0..N {
            xs[i] = if i % 2 == 0 { 0.5 } else { -0.5 };
            mu_b[i] = if i % 3 == 0 { 0.0 } else { xs[i] * 4.0 };
            mu_a[i] = if i % 2 == 0 { 1.0 } else { -1.0 } * if i % 5 == 0 { 0.0 } else { 3.0 };
        }
        let f = designed_gradient::<N, N>(&h, &a, &xs, &mu_b, &mu_a);
        let p = Problem {
            h,
            a,
            structure: RowStructure::CumulativeSum,
            f,
            lb: [-0.5; N],
            ub: [0.5; N],
            lba: [0.0; N],
            uba: [0.5; N],
        };
        check(&p, &mut stats, "box vertex with rows through it", Some(&xs), true);
    }
    stats.finish();
}

// ---- infeasible problems -------------------------------------------------------------------

fn expect_infeasible<const N: usize, const M: usize>(
    p: &Problem<N, M>,
    label: &str,
    inside_iteration: bool,
) -> QpInfo {
    let mut qp = Box::new(ActiveSetQp::<f64, N, M>::new(QpSettings::default()));
    assert_eq!(
        qp.setup(&p.h, &p.a, p.structure),
        QpStatus::Optimal,
        "{label}: setup"
    );
    let info = qp.solve(&p.f, &p.lb, &p.ub, &p.lba, &p.uba, false);
    assert_eq!(
        info.status,
        QpStatus::Infeasible,
        "{label}: info {info:?}\n{}",
        p.describe()
    );
    if inside_iteration {
        assert!(
            info.iterations > 0,
            "{label}: expected detection inside the iteration, info {info:?}"
        );
    }
    // The solver is usable afterwards, warm or cold, on a feasible problem.
    let ok = qp.solve(&[0.0; N], &[-1.0; N], &[1.0; N], &[-1.0; M], &[1.0; M], true);
    assert_eq!(
        ok.status,
        QpStatus::Optimal,
        "{label}: solve after Infeasible: {ok:?}"
    );
    // The reference agrees that there is no feasible point (a check of the test problem).
    let cs = clarabel_status(p);
    assert!(
        matches!(
            cs,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible
        ),
        "{label}: Clarabel says {cs:?}"
    );
    info
}

#[test]
fn infeasible_problems() {
    let h3 = [[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]];
    let base = Problem {
        h: h3,
        a: [[1.0, 1.0, 0.0], [0.0, 1.0, -1.0]],
        structure: RowStructure::Dense,
        f: [1.0, -1.0, 0.5],
        lb: [-1.0; 3],
        ub: [1.0; 3],
        lba: [-1.0; 2],
        uba: [1.0; 2],
    };
    // lb > ub.
    let mut p = base.clone();
    p.lb[1] = 0.6;
    p.ub[1] = 0.4;
    let info = expect_infeasible(&p, "lb > ub", false);
    assert_eq!(info.iterations, 0);
    // lbA > ubA.
    let mut p = base.clone();
    p.lba[1] = 0.2;
    p.uba[1] = 0.1;
    let info = expect_infeasible(&p, "lbA > ubA", false);
    assert_eq!(info.iterations, 0);
    // lbA > ubA in cumulative-sum rows.
    let mut p = Problem {
        h: h3,
        a: cumsum_rows::<3, 3>(),
        structure: RowStructure::CumulativeSum,
        f: base.f,
        lb: base.lb,
        ub: base.ub,
        lba: [-1.0; 3],
        uba: [1.0; 3],
    };
    p.lba[2] = 0.5;
    p.uba[2] = 0.4;
    expect_infeasible(&p, "cumsum lbA > ubA", false);
    // Two rows that contradict each other: x0 + x1 >= 1 and x0 + x1 <= 0.5.
    let mut p = base.clone();
    p.a = [[1.0, 1.0, 0.0], [1.0, 1.0, 0.0]];
    p.lba = [1.0, -5.0];
    p.uba = [5.0, 0.5];
    expect_infeasible(&p, "contradicting duplicate rows", true);
    // Two equalities on the same row with different values.
    let mut p = base.clone();
    p.a = [[1.0, -1.0, 2.0], [1.0, -1.0, 2.0]];
    p.lba = [1.0, 2.0];
    p.uba = [1.0, 2.0];
    expect_infeasible(&p, "conflicting equalities", true);
    // A combination: x0 - x1 >= 0.6 and x0 + x1 >= 0.6 force x0 >= 0.6 > ub0 = 0.5.
    let mut p = base.clone();
    p.a = [[1.0, -1.0, 0.0], [1.0, 1.0, 0.0]];
    p.ub = [0.5, 1.0, 1.0];
    p.lba = [0.6, 0.6];
    p.uba = [f64::INFINITY, f64::INFINITY];
    expect_infeasible(&p, "combination of rows and a bound", true);
    // The heading shape: |x_i| <= 0.5 but x0 + x1 >= 1.5 (row 1), only visible inside the
    // iteration (each constraint alone is satisfiable).
    let s = heading_model_step_response(0.8, 70);
    let h = toeplitz_hessian::<30>(&s, 1.0, 1.0);
    let mut lba = [-1.0e3; 30];
    let uba = [1.0e3; 30];
    lba[1] = 1.5;
    let p = Problem {
        h,
        a: cumsum_rows(),
        structure: RowStructure::CumulativeSum,
        f: [0.0; 30],
        lb: [-0.5; 30],
        ub: [0.5; 30],
        lba,
        uba,
    };
    let info = expect_infeasible(&p, "heading x0 + x1 >= 1.5", true);
    eprintln!("[infeasible] heading x0 + x1 >= 1.5: {info:?}");
}

/// A heading-shape problem with one prefix row sum_{j<=k} x_j >= 0.5 (k + 1) + delta: the
/// bounds allow at most 0.5 (k + 1), so it is infeasible for delta > 0 and feasible (with
/// the bounds x_0..x_k nearly all active) for delta < 0.
fn prefix_row_problem(r: &mut ChaCha8Rng, infeasible: bool) -> (Problem<30, 30>, usize, f64) {
    let mut p = heading_problem(r);
    let k = r.random_range(1..30);
    let cap = 0.5 * (k + 1) as f64;
    let delta = log_uniform(r, -6.0, 0.0);
    p.lba = [-1e3; 30];
    p.uba = [1e3; 30];
    p.lba[k] = if infeasible { cap + delta } else { cap - delta };
    (p, k, delta)
}

/// 200 random infeasible prefix rows (delta from 1e-6 to 1): all must be Infeasible.
#[test]
fn infeasible_random_prefix_rows() {
    let mut r = rng(0x1f);
    let mut qp = Box::new(ActiveSetQp::<f64, 30, 30>::new(QpSettings::default()));
    let mut max_it = 0;
    let mut bad = vec![];
    for n in 0..200 {
        let (p, k, delta) = prefix_row_problem(&mut r, true);
        assert_eq!(qp.setup(&p.h, &p.a, p.structure), QpStatus::Optimal);
        let info = qp.solve(&p.f, &p.lb, &p.ub, &p.lba, &p.uba, false);
        max_it = max_it.max(info.iterations);
        if info.status != QpStatus::Infeasible {
            bad.push(format!("#{n} (k = {k}, delta = {delta:e}): {info:?}"));
        }
    }
    eprintln!(
        "[infeasible random] 200 problems, max iterations to detect {max_it}, wrong status {}",
        bad.len()
    );
    assert!(bad.is_empty(), "not Infeasible:\n{}", bad.join("\n"));
}

/// The feasible side of the same: 200 problems with the row just reachable (most bounds
/// active, large multipliers); each must be Optimal and pass the KKT check.
#[test]
fn near_infeasible_prefix_rows_kkt() {
    let mut r = rng(0x2f);
    let mut stats = Stats::new("feasible near-infeasible prefix rows");
    let mut qp = Box::new(ActiveSetQp::<f64, 30, 30>::new(QpSettings::default()));
    for n in 0..200 {
        let (p, k, delta) = prefix_row_problem(&mut r, false);
        assert_eq!(qp.setup(&p.h, &p.a, p.structure), QpStatus::Optimal);
        let info = qp.solve(&p.f, &p.lb, &p.ub, &p.lba, &p.uba, false);
        let o = collect(&qp, info);
        check_solution(
            &p,
            &o,
            &mut stats,
            &format!("near-infeasible #{n} (k = {k}, delta = {delta:e})"),
            None,
            n % 5 == 0,
        );
    }
    stats.finish();
}

// ---- minimal reproducers of solver failures found by the tests above ----------------------

/// The solution of a 2-variable cumulative-sum problem, checked like every other one, after
/// confirming that the reference solves it (so that the problem, not the check, is sound).
fn check_two_variable(name: &str, p: &Problem<2, 2>, x_star: &[f64; 2]) {
    let r = clarabel_solve(p);
    let x_ref = r.polished.as_ref().unwrap_or(&r.x);
    assert!(
        matches!(r.status, SolverStatus::Solved | SolverStatus::AlmostSolved),
        "{name}: Clarabel {:?}",
        r.status
    );
    assert!(
        max_abs_diff(x_ref, x_star) <= 1e-5,
        "{name}: Clarabel x {x_ref:?} vs x* {x_star:?}"
    );
    let mut stats = Stats::new(name);
    check(p, &mut stats, name, Some(x_star), true);
    stats.finish();
}

/// Bound x_0 >= -0.5 and row 0 (x_0 <= -0.5) pin x_0 = -0.5; x_1 is free. H is well
/// conditioned (cond ~3e4) but large (~3e6), so |x_unc| ~ 3e4 and x = x_unc + R^-1 u is
/// computed with an error of ~1e-11: once the bound is in the working set, row 0 looks
/// violated by more than primal_tol (1.5e-10 in the normalized metric, absolute), it is
/// linearly dependent on the bound with the opposite orientation, no working-set member
/// blocks its dual ray, and the solver returns Infeasible. The same problem with H and f
/// scaled by 1e-3 solves. Expected: Optimal, x = x*.
#[test]
fn regression_pinned_variable_reported_infeasible() {
    let h = [
        [3119774.6608139556, 2679593.67969991],
        [2679593.67969991, 2301870.1310925195],
    ];
    let x_star = [-0.5, -0.14646605334827872];
    // H x* + f = (1.597e7, 0): x_1 is at its unconstrained optimum, and the lower bound on
    // x_0 alone carries the force (mu_b,0 = -1.597e7; row 0 is weakly active).
    let p = Problem {
        h,
        a: cumsum_rows(),
        structure: RowStructure::CumulativeSum,
        f: [17919334.03306836, 1676942.6732713613],
        lb: [-0.5; 2],
        ub: [0.5; 2],
        lba: [-10.0, -10.0],
        uba: [-0.5, 10.0],
    };
    check_two_variable("pinned variable", &p, &x_star);
}

/// Row 0 (x_0 >= -0.5) duplicates bound 0 (x_0 >= -0.5), as in the heading MPC whenever
/// tau_prev = -(tau_max - dtau_max); row 1 is weakly active. H x* + f = (2.26e9, 0): row 0
/// (or, equally, the bound) carries mu = -2.26e9. With H ~ 2e9 (cond ~2e4) the
/// rounding in x makes whichever of the two duplicates is outside the working set look
/// violated; adding it exchanges it against the other at a zero step, forever:
/// working set {row 1, bound 0} -> {row 1, row 0} -> {row 1, bound 0} ... until the
/// iteration cap (Bland's rule does not help: there is one candidate). Expected: Optimal,
/// x = x*; the same problem scaled by 1e-3 solves in one iteration.
#[test]
fn regression_duplicate_row_and_bound_cycle() {
    let h = [
        [2030789955.9389257, 1747597215.6890407],
        [1747597215.6890407, 1504136150.599792],
    ];
    let x_star = [-0.5, 0.3763806903363844];
    let p = Problem {
        h,
        a: cumsum_rows(),
        structure: RowStructure::CumulativeSum,
        f: [2618975540.4351153, 307670805.12185884],
        lb: [-0.5; 2],
        ub: [0.5; 2],
        lba: [-0.5, -0.5],
        uba: [-0.12361930966361562; 2],
    };
    check_two_variable("duplicate row and bound", &p, &x_star);
}

/// The two reproducers above scaled by 1e-3 (the same solutions): these solve, which
/// shows that the failures come from the absolute primal tolerance against the rounding of
/// a large |x_unc|, not from the problems.
#[test]
fn regression_problems_scaled_down_solve() {
    for (name, h, f, lba, uba, x_star) in [
        (
            "pinned variable / 1e3",
            [
                [3119774.6608139556, 2679593.67969991],
                [2679593.67969991, 2301870.1310925195],
            ],
            [17919334.03306836, 1676942.6732713613],
            [-10.0, -10.0],
            [-0.5, 10.0],
            [-0.5, -0.14646605334827872],
        ),
        (
            "duplicate row and bound / 1e3",
            [
                [2030789955.9389257, 1747597215.6890407],
                [1747597215.6890407, 1504136150.599792],
            ],
            [2618975540.4351153, 307670805.12185884],
            [-0.5, -0.5],
            [-0.12361930966361562; 2],
            [-0.5, 0.3763806903363844],
        ),
    ] {
        let scale = 1e-3;
        let p = Problem {
            h: [
                [h[0][0] * scale, h[0][1] * scale],
                [h[1][0] * scale, h[1][1] * scale],
            ],
            a: cumsum_rows(),
            structure: RowStructure::CumulativeSum,
            f: [f[0] * scale, f[1] * scale],
            lb: [-0.5; 2],
            ub: [0.5; 2],
            lba,
            uba,
        };
        check_two_variable(name, &p, &x_star);
    }
}

// ---- warm start ----------------------------------------------------------------------------

/// The upper Cholesky factor R of H = R'R, into `out`.
fn cholesky_upper<const N: usize>(h: &[[f64; N]; N], out: &mut [[f64; N]; N]) {
    let l = nalgebra::DMatrix::from_fn(N, N, |i, j| h[i][j])
        .cholesky()
        .expect("positive definite")
        .unpack();
    for i in 0..N {
        for j in 0..N {
            out[i][j] = if j >= i { l[(j, i)] } else { 0.0 };
        }
    }
}

/// An MPC-like sequence of QPs: the tracking error moves slowly (with two reference jumps)
/// and the previous input t follows the first planned increment, which moves the
/// cumulative-sum bounds. Each QP is solved warm by one solver and cold by another. The
/// model switches every `period` ticks among the step responses `ss` (an MPC re-linearized
/// at a speed change): the warm solver is then set up again with
/// `setup_factored_cumulative_warm` (working set and multipliers carried over), the cold one
/// from scratch. Returns the iterations warm and cold, the largest relative difference, and
/// the iterations of the first QPs after the switches, warm and cold.
fn warm_sequence<const N: usize>(
    name: &str,
    ss: &[Vec<f64>],
    period: usize,
    q: f64,
    r: f64,
    dmax: f64,
    tmax: f64,
    err_amp: f64,
    ticks: usize,
    stats: &mut Stats,
) -> (usize, usize, f64, usize, usize) {
    let hs: Vec<[[f64; N]; N]> = ss.iter().map(|s| toeplitz_hessian::<N>(s, q, r)).collect();
    let mut warm = Box::new(ActiveSetQp::<f64, N, N>::new(QpSettings::default()));
    let mut cold = Box::new(ActiveSetQp::<f64, N, N>::new(QpSettings::default()));
    let a = cumsum_rows::<N, N>();
    let tol = WARM_TOL;
    let (mut it_warm, mut it_cold) = (0usize, 0usize);
    let (mut switch_warm, mut switch_cold) = (0usize, 0usize);
    let mut max_d: f64 = 0.0;
    let mut t = 0.0;
    let mut h = hs[0];
    let mut s: &[f64] = &ss[0];
    let mut cond = 0.0;
    for k in 0..ticks {
        let switched = k % period == 0;
        if switched {
            let m = (k / period) % hs.len();
            h = hs[m];
            s = &ss[m];
            assert_eq!(
                warm.setup_factored_cumulative_warm(|r| cholesky_upper(&h, r)),
                QpStatus::Optimal
            );
            assert_eq!(cold.setup(&h, &a, RowStructure::CumulativeSum), QpStatus::Optimal);
            let eig = nalgebra::DMatrix::from_fn(N, N, |i, j| h[i][j]).symmetric_eigenvalues();
            cond = eig.max() / eig.min();
        }
        let kf = k as f64;
        let jump = if k >= ticks / 3 { 1.0 } else { 0.0 } - if k >= 2 * ticks / 3 { 1.7 } else { 0.0 };
        let e0 = err_amp * ((0.03 * kf).sin() + jump) * (-0.01 * (k % (ticks / 3)) as f64).exp();
        let e1 = 0.01 * err_amp * (0.05 * kf).cos();
        let err: Vec<f64> = (0..s.len()).map(|j| e0 + e1 * j as f64).collect();
        let f = toeplitz_gradient::<N>(s, q, &err);
        let p = Problem {
            h,
            a,
            structure: RowStructure::CumulativeSum,
            f,
            lb: [-dmax; N],
            ub: [dmax; N],
            lba: [-tmax - t; N],
            uba: [tmax - t; N],
        };
        let iw = warm.solve(&p.f, &p.lb, &p.ub, &p.lba, &p.uba, true);
        let ic = cold.solve(&p.f, &p.lb, &p.ub, &p.lba, &p.uba, false);
        it_warm += iw.iterations as usize;
        it_cold += ic.iterations as usize;
        if switched && k > 0 {
            switch_warm += iw.iterations as usize;
            switch_cold += ic.iterations as usize;
        }
        let ow = collect(&warm, iw);
        let oc = collect(&cold, ic);
        if iw.status != ic.status {
            stats.fail(format!(
                "{name} tick {k}: warm status {:?}, cold {:?}",
                iw.status, ic.status
            ));
        }
        let d = max_abs_diff(&ow.x, &oc.x) / (1.0 + inf_norm(&oc.x));
        max_d = max_d.max(d);
        if !(d <= tol) {
            stats.fail(format!(
                "{name} tick {k}: warm and cold differ by {d:.3e} (tol {tol:.1e}, cond(H) {cond:.1e})\nwarm {:?}\ncold {:?}\nwarm set {:?}\ncold set {:?}",
                ow.x, oc.x, ow.working_set, oc.working_set
            ));
        }
        check_solution(&p, &ow, stats, &format!("{name} tick {k} (warm)"), None, false);
        t = (t + ow.x[0]).clamp(-tmax, tmax);
    }
    (it_warm, it_cold, max_d, switch_warm, switch_cold)
}

#[test]
fn warm_start_matches_cold_start() {
    let mut stats = Stats::new("warm start sequences");
    let mut report = String::new();
    let mut rr = rng(0x3a3a);
    let mut run = |name: String, res: (usize, usize, f64, usize, usize)| {
        let _ = writeln!(
            report,
            "  {name}: iterations warm {} cold {}, max |x_warm - x_cold| / (1 + |x|) {:.2e}",
            res.0, res.1, res.2
        );
    };
    for u0 in [0.5, 0.8, 1.0] {
        let s = heading_model_step_response(u0, 70);
        let name = format!("heading u0 = {u0}");
        let res = warm_sequence::<30>(&name, &[s], 300, 1.0, 1.0, 0.5, 1.0, 0.8, 300, &mut stats);
        run(name, res);
    }
    for i in 0..3 {
        let s = geometric_step_response(&mut rr, 70);
        let name = format!("heading geometric #{i}");
        let res = warm_sequence::<30>(&name, &[s], 300, 1.0, 0.3, 0.5, 1.0, 0.8, 300, &mut stats);
        run(name, res);
    }
    for i in 0..3 {
        // The surge model: first order, time constant ~1.8 s, Ts = 0.1 s.
        let a1 = (-0.547f64 * 0.1).exp();
        let b = 0.0775 * (1.0 - a1) / 0.547;
        let mut s = vec![];
        let (mut x, mut acc) = (b, 0.0);
        for _ in 0..30 {
            acc += x;
            s.push(acc);
            x *= a1;
        }
        let name = format!("surge #{i}");
        let res = warm_sequence::<5>(
            &name,
            &[s],
            300,
            1.0,
            [1.0, 0.1, 0.01][i],
            5.0,
            5.0,
            0.3,
            300,
            &mut stats,
        );
        run(name, res);
    }
    eprintln!("[warm start]\n{report}");
    stats.finish();
}

/// The heading MPC re-linearized every 10 ticks among three speeds: the warm solver keeps
/// its working set across each new factor. Every solution must match the cold solver's and
/// pass the KKT check, and the first QPs after the switches must cost at most half the
/// working-set changes of cold starts in all (the point of carrying the set over; measured:
/// 156 against 1,649).
#[test]
fn warm_start_across_a_new_hessian() {
    let mut stats = Stats::new("warm start across re-linearizations");
    let ss: Vec<Vec<f64>> = [0.5, 0.8, 1.1]
        .iter()
        .map(|u0| heading_model_step_response(*u0, 70))
        .collect();
    let (w, c, d, sw, sc) =
        warm_sequence::<30>("switching", &ss, 10, 1.0, 1.0, 0.5, 1.0, 0.8, 600, &mut stats);
    eprintln!(
        "[warm start across new Hessians] iterations warm {w} cold {c}; first QP after the 59 switches: warm {sw} cold {sc}; max |x_warm - x_cold| / (1 + |x|) {d:.2e}"
    );
    stats.finish();
    assert!(sc > 0, "the sequence never needs an iteration after a switch");
    assert!(
        2 * sw <= sc,
        "warm after a new Hessian: {sw} working-set changes, cold {sc}"
    );
}

// ---- setup and input errors ----------------------------------------------------------------

#[test]
fn non_convex_and_invalid_inputs() {
    let a = [[1.0, 1.0, 0.0]];
    let ok_h = [[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]];
    let (lb, ub, lba, uba) = ([-1.0; 3], [1.0; 3], [-1.0], [1.0]);
    let f = [1.0, -2.0, 0.5];

    // Solve before setup.
    let mut qp = ActiveSetQp::<f64, 3, 1>::new(QpSettings::default());
    let info = qp.solve(&f, &lb, &ub, &lba, &uba, false);
    assert_eq!(info.status, QpStatus::NotSetUp);
    assert_eq!(info.iterations, 0);

    // A negative eigenvalue: diagonal, and hidden behind a positive diagonal.
    for h in [
        [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]],
        [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        [[2.0, 0.0, 1.9], [0.0, 1.0, 0.0], [1.9, 0.0, 1.8]],
    ] {
        let mut qp = ActiveSetQp::<f64, 3, 1>::new(QpSettings::default());
        assert_eq!(
            qp.setup(&h, &a, RowStructure::Dense),
            QpStatus::NonConvex,
            "H = {h:?}"
        );
        assert_eq!(
            qp.solve(&f, &lb, &ub, &lba, &uba, false).status,
            QpStatus::NotSetUp
        );
    }
    // Singular (positive semidefinite, not strictly convex): refused without proximal
    // iterations (the MPCs' settings), solved with them (the default).
    let mut qp = ActiveSetQp::<f64, 3, 1>::new(QpSettings::mpc());
    let h_psd = [[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    assert_eq!(qp.setup(&h_psd, &a, RowStructure::Dense), QpStatus::NonConvex);
    let mut prox = ActiveSetQp::<f64, 3, 1>::new(QpSettings::default());
    assert_eq!(prox.setup(&h_psd, &a, RowStructure::Dense), QpStatus::Optimal);
    let info = prox.solve(&f, &lb, &ub, &lba, &uba, false);
    assert_eq!(info.status, QpStatus::Optimal, "{info:?}");
    // Stationarity of the original problem (H, not H + eps I): H x + f + mu_b + A' mu_a = 0.
    let x = *prox.solution();
    let (mut mu_b, mut mu_a) = ([0.0; 3], [0.0; 1]);
    prox.multipliers(&mut mu_b, &mut mu_a);
    for i in 0..3 {
        let g: f64 = (0..3).map(|j| h_psd[i][j] * x[j]).sum::<f64>() + f[i] + mu_b[i] + a[0][i] * mu_a[0];
        assert!(g.abs() <= 1e-9, "stationarity {i}: {g}");
    }
    // A failed setup after a good one leaves the solver not set up.
    let mut qp = ActiveSetQp::<f64, 3, 1>::new(QpSettings::mpc());
    assert_eq!(qp.setup(&ok_h, &a, RowStructure::Dense), QpStatus::Optimal);
    assert_eq!(
        qp.solve(&f, &lb, &ub, &lba, &uba, false).status,
        QpStatus::Optimal
    );
    assert_eq!(qp.setup(&h_psd, &a, RowStructure::Dense), QpStatus::NonConvex);
    assert_eq!(
        qp.solve(&f, &lb, &ub, &lba, &uba, true).status,
        QpStatus::NotSetUp
    );

    // Non-finite data.
    let mut qp = ActiveSetQp::<f64, 3, 1>::new(QpSettings::default());
    let mut h_nan = ok_h;
    h_nan[1][2] = f64::NAN;
    assert_eq!(qp.setup(&h_nan, &a, RowStructure::Dense), QpStatus::InvalidInput);
    assert_eq!(
        qp.setup(&ok_h, &[[1.0, f64::INFINITY, 0.0]], RowStructure::Dense),
        QpStatus::InvalidInput
    );
    assert_eq!(qp.setup(&ok_h, &a, RowStructure::Dense), QpStatus::Optimal);
    for (i, bad) in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY]
        .into_iter()
        .enumerate()
    {
        let mut fb = f;
        fb[i] = bad;
        assert_eq!(
            qp.solve(&fb, &lb, &ub, &lba, &uba, false).status,
            QpStatus::InvalidInput,
            "f = {fb:?}"
        );
    }
    let mut lbn = lb;
    lbn[0] = f64::NAN;
    assert_eq!(
        qp.solve(&f, &lbn, &ub, &lba, &uba, false).status,
        QpStatus::InvalidInput
    );
    let mut ubn = ub;
    ubn[2] = f64::NAN;
    assert_eq!(
        qp.solve(&f, &lb, &ubn, &lba, &uba, false).status,
        QpStatus::InvalidInput
    );
    assert_eq!(
        qp.solve(&f, &lb, &ub, &[f64::NAN], &uba, false).status,
        QpStatus::InvalidInput
    );
    assert_eq!(
        qp.solve(&f, &lb, &ub, &lba, &[f64::NAN], true).status,
        QpStatus::InvalidInput
    );
    // Infinite bounds are valid (no constraint on that side).
    let info = qp.solve(
        &[100.0, -100.0, 1.0],
        &[f64::NEG_INFINITY; 3],
        &[f64::INFINITY, 0.5, f64::INFINITY],
        &[f64::NEG_INFINITY],
        &[f64::INFINITY],
        false,
    );
    assert_eq!(info.status, QpStatus::Optimal);
    assert!((qp.solution()[1] - 0.5).abs() < 1e-12, "x = {:?}", qp.solution());
    // CumulativeSum with more rows than variables.
    let mut qp = ActiveSetQp::<f64, 3, 4>::new(QpSettings::default());
    assert_eq!(
        qp.setup(&ok_h, &[[0.0; 3]; 4], RowStructure::CumulativeSum),
        QpStatus::InvalidInput
    );
}

// ---- the early exit ------------------------------------------------------------------------

#[test]
fn early_exit_returns_the_unconstrained_optimum() {
    let mut r = rng(0xea);
    let mut worst: f64 = 0.0;
    let mut count = 0;
    let mut qp = Box::new(ActiveSetQp::<f64, 30, 30>::new(QpSettings::default()));
    for k in 0..200 {
        let (h, s) = random_hessian::<30>(&mut r, 70, k % 2 == 0);
        // A small f: the unconstrained optimum strictly inside the bounds and the rows
        // (scaled to a random fraction of the largest feasible multiple).
        let mut f = random_gradient(&mut r, &h, s.as_deref(), 0.5);
        let t: f64 = r.random_range(-0.5..0.5);
        let xu = unconstrained(&h, &f);
        let mut psum: f64 = 0.0;
        let mut pmax: f64 = 0.0;
        for v in xu.iter() {
            psum += v;
            pmax = pmax.max(psum.abs());
        }
        let room = (0.5 / inf_norm(&xu)).min((1.0 - t.abs()) / pmax);
        let shrink = room * r.random_range(0.01..0.9);
        for v in f.iter_mut() {
            *v *= shrink;
        }
        let xu = unconstrained(&h, &f);
        let eig = nalgebra::DMatrix::from_fn(30, 30, |i, j| h[i][j]).symmetric_eigenvalues();
        let cond = eig.max() / eig.min();
        assert_eq!(
            qp.setup(&h, &[[0.0; 30]; 30], RowStructure::CumulativeSum),
            QpStatus::Optimal
        );
        // Warm after a constrained solve, and cold: both exit early.
        let big: Vec<f64> = f.iter().map(|v| v * 1e4).collect();
        let big: [f64; 30] = big.try_into().unwrap();
        let pre = qp.solve(
            &big,
            &[-0.5; 30],
            &[0.5; 30],
            &[-1.0 - t; 30],
            &[1.0 - t; 30],
            false,
        );
        assert_eq!(pre.status, QpStatus::Optimal);
        assert!(!pre.early_exit && pre.active > 0, "{pre:?}");
        for warm in [true, false] {
            let info = qp.solve(&f, &[-0.5; 30], &[0.5; 30], &[-1.0 - t; 30], &[1.0 - t; 30], warm);
            assert_eq!(info.status, QpStatus::Optimal);
            assert!(
                info.early_exit,
                "#{k} warm {warm}: {info:?}, |x_unc| {}",
                inf_norm(&xu)
            );
            assert_eq!(info.iterations, 0);
            assert_eq!(info.active, 0);
            assert_eq!(qp.working_set().count(), 0);
            let x = *qp.solution();
            assert_eq!(
                &x,
                qp.unconstrained_solution(),
                "solution is not the unconstrained optimum"
            );
            let mut mb = [1.0; 30];
            let mut ma = [1.0; 30];
            qp.multipliers(&mut mb, &mut ma);
            assert!(mb.iter().chain(ma.iter()).all(|v| *v == 0.0));
            // Against nalgebra's Cholesky solve; two solutions exact to rounding differ by
            // ~eps cond(H).
            let d = max_abs_diff(&x, &xu) / inf_norm(&xu);
            let tol = 1e-12f64.max(POLISH_COND_FACTOR * f64::EPSILON * cond);
            assert!(
                d <= tol,
                "#{k}: |x - x_unc| / |x_unc| = {d:e} above {tol:e} (cond {cond:e})"
            );
            worst = worst.max(d / tol);
            count += 1;
        }
    }
    // A dense one with a small, well-conditioned H: exactly -H^-1 f to 1e-14.
    let h = [[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]];
    let f = [0.1, -0.2, 0.05];
    let mut qp = ActiveSetQp::<f64, 3, 2>::new(QpSettings::default());
    assert_eq!(
        qp.setup(&h, &[[1.0, 1.0, 1.0], [1.0, -1.0, 0.0]], RowStructure::Dense),
        QpStatus::Optimal
    );
    let info = qp.solve(&f, &[-1.0; 3], &[1.0; 3], &[-1.0; 2], &[1.0; 2], false);
    assert!(info.early_exit && info.iterations == 0 && info.status == QpStatus::Optimal);
    let xu = unconstrained(&h, &f);
    assert!(
        max_abs_diff(qp.solution(), &xu) <= 1e-14 * inf_norm(&xu),
        "{:?} vs {xu:?}",
        qp.solution()
    );
    eprintln!("[early exit] {count} solves, max |x - x_unc| at {worst:.2} of its tolerance");
}

// ---- the coupled MPC's recorded QPs ----------------------------------------------------------

/// The coupled MPC's QPs (docs/model.md eq (C10): 35 variables, two cumulative-sum blocks as
/// dense rows, a new Hessian every tick) recorded from a closed loop through the sharp
/// scenario's first turn: each meets the KKT conditions, agrees with Clarabel, and is the
/// solution the controller used (which set the QP up from its factor R, not from H).
#[test]
fn coupled_mpc_recorded_qps_meet_kkt_and_agree_with_clarabel() {
    const N: usize = controller::controller::PAPER_NC;
    let mut sc = plant_sim::Scenario::builtin("sharp").unwrap();
    sc.duration = 30.0;
    let mut buf: Vec<u8> = Vec::new();
    plant_sim::simulate(
        &sc,
        plant_sim::SimOptions {
            method: controller::ControllerKind::Coupled,
            precision: plant_sim::Precision::F64,
            dump_qp: Some(&mut buf),
            ..plant_sim::SimOptions::default()
        },
    )
    .unwrap();
    let records: Vec<serde_json::Value> = buf
        .split(|b| *b == b'\n')
        .filter(|l| !l.is_empty())
        .map(|l| serde_json::from_slice(l).unwrap())
        .collect();
    assert_eq!(records.len(), 300, "one coupled QP per tick");
    let vec = |v: &serde_json::Value| -> [f64; N] {
        let a: Vec<f64> = v
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        a.try_into().unwrap()
    };
    let mat = |v: &serde_json::Value| -> [[f64; N]; N] {
        let rows: Vec<[f64; N]> = v.as_array().unwrap().iter().map(vec).collect();
        rows.try_into().unwrap()
    };
    let mut stats = Stats::new("coupled MPC, recorded");
    let mut constrained = 0;
    for q in records.iter().step_by(5) {
        assert_eq!(q["controller"], "coupled");
        assert_eq!(q["status"], "optimal");
        let p = Problem::<N, N> {
            h: mat(&q["H"]),
            a: mat(&q["A"]),
            structure: RowStructure::Dense,
            f: vec(&q["f"]),
            lb: vec(&q["lb"]),
            ub: vec(&q["ub"]),
            lba: vec(&q["lbA"]),
            uba: vec(&q["ubA"]),
        };
        let label = format!("coupled tick {}", q["tick"]);
        let o = check(&p, &mut stats, &label, None, true);
        constrained += usize::from(o.info.active > 0);
        let x_loop = vec(&q["x"]);
        let scale = 1.0 + inf_norm(&o.x);
        assert!(
            max_abs_diff(&o.x, &x_loop) <= 1e-7 * scale,
            "{label}: ours from H vs the loop's from R: {}",
            max_abs_diff(&o.x, &x_loop)
        );
    }
    stats.finish();
    assert!(constrained > 0, "the turn drives some constraint active");
}
