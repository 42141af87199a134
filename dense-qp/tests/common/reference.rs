// The reference machinery of the solver's tests, included (`include!`) by dense-qp/tests/reference.rs
// and by the tests crate's coupled_qps.rs: the problem data, our solve, the KKT conditions
// checked directly, Clarabel as the reference, the statistics and the generators.


use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use controller::discretize::zoh3;
use controller::model::{ParamSet, Vessel, VesselParams};
use dense_qp::{ActiveSetQp, QpData, QpInfo, QpSettings, QpStatus, RowStructure, Start};
#[allow(unused_imports)]
use dense_qp::SetupError;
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
    /// The data of a solve of this problem.
    fn data(&self) -> QpData<'_, f64, N, M> {
        QpData { f: &self.f, lb: &self.lb, ub: &self.ub, lba: &self.lba, uba: &self.uba }
    }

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
        Ok(()),
        "setup failed for a convex problem:\n{}",
        p.describe()
    );
    let info = qp.solve(&p.data(), Start::Cold);
    collect(&qp, info)
}

fn collect<const N: usize, const M: usize>(qp: &ActiveSetQp<f64, N, M>, info: QpInfo) -> Ours<N, M> {
    let (mu_b, mu_a) = qp.multipliers();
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

