//! The Maros-Meszaros problems of qpbenchmark's "dense positive definite subset" (19 QPs,
//! n <= 1000 and at most 1000 constraints, P positive definite), vendored in
//! tests/data/maros-meszaros/ (converted from the MAT files of the public repository
//! qpsolvers/maros_meszaros_qpbenchmark by `benches/scripts/maros-meszaros-convert.py`; see
//! that folder's README), and qpbenchmark's measures of a returned solution.
//!
//! The problems are `minimize 0.5 x'Px + q'x  s.t.  l <= C x <= u,  lb <= x <= ub`, some
//! sides infinite, rows with l = u equalities.
//!
//! Success as qpbenchmark counts it (its `Results.build_success_rate_df`): the solver
//! reports a solution found, and the primal residual, the dual residual and the duality gap
//! of the returned primal-dual pair, computed as qpsolvers' `Solution` computes them on the
//! problem as qpbenchmark poses it, are each below the tolerance of the settings: 1 for
//! "default", 1e-9 for "high accuracy" (absolute, the same for all three). The problem as
//! qpbenchmark poses it (maros_meszaros.py, `convert_problem_from_double_sided`): a row
//! with u - l < 1e-10 is an equality `C_i x = u_i`; every other row becomes the inequalities
//! `C_i x <= u_i` and `-C_i x <= -l_i`, an infinite side dropped; the bounds stay bounds.
//! Then, with y the equality multipliers, z >= 0 the inequalities', z_box the bounds'
//! (negative on an active lower bound):
//!
//! ```text
//! primal residual = max(0, max(G x - h), |A x - b|_inf, max(lb - x), max(x - ub))
//! dual residual   = |P x + q + G'z + A'y + z_box|_inf
//! duality gap     = |x'Px + q'x + h'z + b'y + lb'min(z_box, 0) + ub'max(z_box, 0)|
//! ```
//!
//! (the gap's bound terms over the finite bounds only). A two-sided row's signed multiplier
//! mu (positive on an active upper side) is z = max(mu, 0) on its upper inequality and
//! max(-mu, 0) on its lower one, which is what ours and DAQP return.

use clarabel::algebra::CscMatrix as ClCsc;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use controller::qp::{ActiveSetQp, QpData, QpSettings, QpStatus, RowStructure, Start};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// qpbenchmark's equality test on a two-sided row (maros_meszaros.py: `u - l < 1e-10`).
const EQUALITY_GAP: f64 = 1e-10;

/// One problem, dense.
#[derive(Clone, Debug)]
pub struct Problem {
    pub name: String,
    /// P (symmetric), n x n.
    pub p: Vec<Vec<f64>>,
    pub q: Vec<f64>,
    /// The general rows C, m x n.
    pub c: Vec<Vec<f64>>,
    pub l: Vec<f64>,
    pub u: Vec<f64>,
    pub lb: Vec<f64>,
    pub ub: Vec<f64>,
}

impl Problem {
    pub fn n(&self) -> usize {
        self.q.len()
    }

    pub fn m(&self) -> usize {
        self.c.len()
    }

    /// Whether row i is an equality as qpbenchmark takes it.
    pub fn is_equality(&self, i: usize) -> bool {
        self.u[i] - self.l[i] < EQUALITY_GAP
    }

    /// 0.5 x'Px + q'x.
    pub fn objective(&self, x: &[f64]) -> f64 {
        let px = mat_vec(&self.p, x);
        (0..self.n()).map(|i| x[i] * (0.5 * px[i] + self.q[i])).sum()
    }
}

fn mat_vec(a: &[Vec<f64>], x: &[f64]) -> Vec<f64> {
    a.iter()
        .map(|row| row.iter().zip(x).map(|(a, b)| a * b).sum())
        .collect()
}

/// The folder of the vendored problems.
pub fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data/maros-meszaros")
}

/// The names of the vendored problems (problems.txt), in its order.
pub fn names(dir: &Path) -> Result<Vec<String>, String> {
    let path = dir.join("problems.txt");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(text
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(str::to_string)
        .collect())
}

/// Reads `DIR/NAME.txt` (the format of benches/scripts/maros-meszaros-convert.py).
pub fn read(dir: &Path, name: &str) -> Result<Problem, String> {
    let path = dir.join(format!("{name}.txt"));
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    parse(name, &text).map_err(|e| format!("{}: {e}", path.display()))
}

/// Parses one problem file.
pub fn parse(name: &str, text: &str) -> Result<Problem, String> {
    let mut r = Lines {
        lines: text.lines().enumerate(),
    };
    let (line, head) = r.next()?;
    if head.first().map(String::as_str) != Some("maros-meszaros") {
        return Err(format!("line {line}: not a maros-meszaros problem file"));
    }
    let n = r.count("n")?;
    let m = r.count("m")?;
    let p = r.matrix("P", n, n)?;
    let q = r.vector("q", n)?;
    let c = r.matrix("C", m, n)?;
    let l = r.vector("l", m)?;
    let u = r.vector("u", m)?;
    let lb = r.vector("lb", n)?;
    let ub = r.vector("ub", n)?;
    if q.iter().any(|v| !v.is_finite()) {
        return Err("q not finite".into());
    }
    Ok(Problem {
        name: name.to_string(),
        p,
        q,
        c,
        l,
        u,
        lb,
        ub,
    })
}

/// The reader of a problem file: numbered lines split into words.
struct Lines<'a> {
    lines: std::iter::Enumerate<std::str::Lines<'a>>,
}

impl Lines<'_> {
    fn next(&mut self) -> Result<(usize, Vec<String>), String> {
        self.lines
            .next()
            .map(|(i, l)| (i + 1, l.split_whitespace().map(str::to_string).collect()))
            .ok_or_else(|| "unexpected end of file".to_string())
    }

    /// A line `KEY rest..`: its number and the rest.
    fn header(&mut self, key: &str) -> Result<(usize, Vec<String>), String> {
        let (line, mut words) = self.next()?;
        if words.first().map(String::as_str) != Some(key) {
            return Err(format!("line {line}: expected `{key}`"));
        }
        words.remove(0);
        Ok((line, words))
    }

    /// A line `KEY COUNT`.
    fn count(&mut self, key: &str) -> Result<usize, String> {
        let (line, w) = self.header(key)?;
        w.first()
            .and_then(|s| s.parse::<usize>().ok())
            .ok_or_else(|| format!("line {line}: expected `{key} COUNT`"))
    }

    fn number(line: usize, s: &str) -> Result<f64, String> {
        match s.parse::<f64>() {
            Ok(v) if !v.is_nan() => Ok(v),
            _ => Err(format!("line {line}: not a number: {s:?}")),
        }
    }

    fn index(line: usize, s: &str, below: usize) -> Result<usize, String> {
        s.parse::<usize>()
            .ok()
            .filter(|i| *i < below)
            .ok_or_else(|| format!("line {line}: index {s:?} not below {below}"))
    }

    /// `KEY NNZ` then NNZ lines `i j value` (finite).
    fn matrix(&mut self, key: &str, rows: usize, cols: usize) -> Result<Vec<Vec<f64>>, String> {
        let nnz = self.count(key)?;
        let mut mat = vec![vec![0.0; cols]; rows];
        for _ in 0..nnz {
            let (line, t) = self.next()?;
            if t.len() != 3 {
                return Err(format!("line {line}: expected `i j value`"));
            }
            let (i, j) = (Self::index(line, &t[0], rows)?, Self::index(line, &t[1], cols)?);
            let v = Self::number(line, &t[2])?;
            if !v.is_finite() {
                return Err(format!("line {line}: matrix entry not finite"));
            }
            mat[i][j] = v;
        }
        Ok(mat)
    }

    /// `KEY` then `len` lines of one number each (infinite allowed).
    fn vector(&mut self, key: &str, len: usize) -> Result<Vec<f64>, String> {
        self.header(key)?;
        (0..len)
            .map(|_| {
                let (line, t) = self.next()?;
                Self::number(line, t.first().map(String::as_str).unwrap_or(""))
            })
            .collect()
    }
}

/// A solver's answer: the primal-dual pair and what the solve cost.
#[derive(Clone, Debug, Default)]
pub struct Solution {
    /// The solver reported success (qpbenchmark's `found`).
    pub found: bool,
    /// The solver's status, for the table.
    pub status: String,
    pub x: Vec<f64>,
    /// Signed multipliers of the bounds (positive on an active upper bound) and rows.
    pub z_box: Vec<f64>,
    pub z_rows: Vec<f64>,
    /// Working-set changes (ours), DAQP's iteration count (its loop passes).
    pub iterations: u32,
    pub setup_ns: u64,
    pub solve_ns: u64,
}

/// qpbenchmark's three measures of a solution (see the module's doc).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Residuals {
    pub primal: f64,
    pub dual: f64,
    pub gap: f64,
}

/// qpbenchmark's settings whose success this reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Accuracy {
    /// "default": primal, dual and gap tolerance 1.
    Default,
    /// "high_accuracy": 1e-9.
    High,
}

impl Accuracy {
    pub fn tolerance(self) -> f64 {
        match self {
            Accuracy::Default => 1.0,
            Accuracy::High => 1e-9,
        }
    }
}

impl Residuals {
    /// qpbenchmark's success: found, and all three strictly below the tolerance.
    pub fn success(&self, found: bool, accuracy: Accuracy) -> bool {
        let tol = accuracy.tolerance();
        found && self.primal < tol && self.dual < tol && self.gap < tol
    }
}

/// The residuals of a primal-dual pair on the problem as qpbenchmark poses it. An absent
/// solution (empty x) has infinite residuals, as in qpsolvers.
pub fn residuals(p: &Problem, s: &Solution) -> Residuals {
    let (n, m) = (p.n(), p.m());
    if s.x.len() != n || s.z_box.len() != n || s.z_rows.len() != m {
        return Residuals {
            primal: f64::INFINITY,
            dual: f64::INFINITY,
            gap: f64::INFINITY,
        };
    }
    let x = &s.x;
    let cx = mat_vec(&p.c, x);
    let px = mat_vec(&p.p, x);
    let mut primal = 0.0f64;
    // The dual residual's vector P x + q + G'z + A'y + z_box, and the gap's sum.
    let mut stat: Vec<f64> = (0..n).map(|i| px[i] + p.q[i] + s.z_box[i]).collect();
    let mut gap: f64 = (0..n).map(|i| x[i] * px[i] + p.q[i] * x[i]).sum();
    for i in 0..m {
        let mu = s.z_rows[i];
        // The multiplier this row contributes to C'(.): y for an equality, z_u - z_l for
        // the finite sides of an inequality.
        let mut coef = 0.0;
        if p.is_equality(i) {
            primal = primal.max((cx[i] - p.u[i]).abs());
            coef = mu;
            gap += p.u[i] * mu;
        } else {
            if p.u[i].is_finite() {
                let z = mu.max(0.0);
                primal = primal.max(cx[i] - p.u[i]);
                coef += z;
                gap += p.u[i] * z;
            }
            if p.l[i].is_finite() {
                let z = (-mu).max(0.0);
                primal = primal.max(p.l[i] - cx[i]);
                coef -= z;
                gap += -p.l[i] * z;
            }
        }
        if coef != 0.0 {
            for (sv, cij) in stat.iter_mut().zip(&p.c[i]) {
                *sv += coef * cij;
            }
        }
    }
    for i in 0..n {
        primal = primal.max(p.lb[i] - x[i]).max(x[i] - p.ub[i]);
        if p.lb[i].is_finite() {
            gap += p.lb[i] * s.z_box[i].min(0.0);
        }
        if p.ub[i].is_finite() {
            gap += p.ub[i] * s.z_box[i].max(0.0);
        }
    }
    let dual = stat.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    Residuals {
        primal,
        dual,
        gap: gap.abs(),
    }
}

/// Our solver on a problem, cold (from the empty working set), with `settings`: set up
/// (the factor of P and the rows), then one solve. Runs on a thread of its own with a large
/// stack: `ActiveSetQp<f64, N, M>` holds several N x N arrays (about 10 MB at the largest
/// size here), which `ActiveSetQp::new` returns by value and `setup` factors into a
/// temporary of N x N.
/// With `reps` > 1 the setup and the solve are repeated on the same solver (a solve after a
/// setup starts from the empty working set) and the times are the minimum over the
/// repetitions after the first (a fresh solver's first touch of its memory is not the
/// solver's work); the answer is the last repetition's (every one computes the same).
pub fn solve_ours(p: &Problem, settings: QpSettings<f64>, reps: usize) -> Solution {
    let p = p.clone();
    std::thread::Builder::new()
        .stack_size(256 << 20)
        .spawn(move || dispatch(&p, settings, reps))
        .expect("spawn the solver's thread")
        .join()
        .expect("the solver's thread")
}

/// The sizes (n, m) the solver is instantiated at: those of the vendored problems.
macro_rules! sizes {
    ($mac:ident) => {
        $mac!(
            (85, 1),
            (96, 1),
            (111, 1),
            (75, 1),
            (9, 215),
            (8, 278),
            (15, 17),
            (2, 1),
            (5, 5),
            (3, 1),
            (4, 3),
            (83, 74),
            (384, 351),
            (143, 166),
            (467, 356),
            (2, 2),
        )
    };
}

/// Whether [`solve_ours`] can solve a problem of n variables and m rows (the solver is
/// instantiated at each size of the vendored set, and no other).
pub fn instantiated(n: usize, m: usize) -> bool {
    macro_rules! check {
        ($(($n:literal, $m:literal)),* $(,)?) => {
            matches!((n, m), $(($n, $m))|*)
        };
    }
    sizes!(check)
}

/// The solver instantiated at the problem's exact size (one instantiation per size of the
/// set; another size is not one of the vendored problems).
fn dispatch(p: &Problem, settings: QpSettings<f64>, reps: usize) -> Solution {
    macro_rules! run_at {
        ($(($n:literal, $m:literal)),* $(,)?) => {
            match (p.n(), p.m()) {
                $(($n, $m) => run::<$n, $m>(p, settings, reps),)*
                (n, m) => Solution {
                    status: format!("no instantiation for n = {n}, m = {m}"),
                    ..Solution::default()
                },
            }
        };
    }
    sizes!(run_at)
}

/// A Vec of N rows into a boxed array, without an N x N value on the stack.
fn boxed_rows<const N: usize, const R: usize>(rows: &[Vec<f64>]) -> Box<[[f64; N]; R]> {
    let v: Vec<[f64; N]> = rows
        .iter()
        .map(|r| {
            let mut a = [0.0; N];
            a.copy_from_slice(r);
            a
        })
        .collect();
    v.into_boxed_slice().try_into().expect("R rows")
}

fn arr<const K: usize>(v: &[f64]) -> [f64; K] {
    let mut a = [0.0; K];
    a.copy_from_slice(v);
    a
}

fn run<const N: usize, const M: usize>(p: &Problem, settings: QpSettings<f64>, reps: usize) -> Solution {
    let h = boxed_rows::<N, N>(&p.p);
    let a = boxed_rows::<N, M>(&p.c);
    let mut qp = Box::new(ActiveSetQp::<f64, N, M>::new(settings));
    let (f, lb, ub) = (arr::<N>(&p.q), arr::<N>(&p.lb), arr::<N>(&p.ub));
    let (lba, uba) = (arr::<M>(&p.l), arr::<M>(&p.u));
    let (mut setup_ns, mut solve_ns) = (u64::MAX, u64::MAX);
    let mut sol = Solution::default();
    for rep in 0..reps.max(1) {
        let t0 = Instant::now();
        let setup = qp.setup(std::hint::black_box(&h), &a, RowStructure::Dense);
        let t_setup = t0.elapsed().as_nanos() as u64;
        let timed = rep > 0 || reps <= 1;
        if timed {
            setup_ns = setup_ns.min(t_setup);
        }
        if let Err(e) = setup {
            return Solution {
                status: format!("{:?} (setup)", QpStatus::from(e)),
                setup_ns: t_setup,
                ..Solution::default()
            };
        }
        let t1 = Instant::now();
        let info = qp.solve(
            &QpData {
                f: std::hint::black_box(&f),
                lb: &lb,
                ub: &ub,
                lba: &lba,
                uba: &uba,
            },
            Start::Cold,
        );
        let t_solve = t1.elapsed().as_nanos() as u64;
        if timed {
            solve_ns = solve_ns.min(t_solve);
        }
        let (zb, zr) = qp.multipliers();
        sol = Solution {
            found: info.status == QpStatus::Optimal,
            status: format!("{:?}", info.status),
            x: qp.solution().to_vec(),
            z_box: zb.to_vec(),
            z_rows: zr.to_vec(),
            iterations: u32::from(info.iterations),
            setup_ns,
            solve_ns,
        };
    }
    sol
}

/// Clarabel (interior point) on a problem, to tolerance `tol` (gap and feasibility),
/// presolve on: equalities in a zero cone, each finite side of the other rows and of the
/// bounds a row of the nonnegative cone. The reference of the test; its multipliers are
/// returned signed as ours are.
pub fn solve_clarabel(p: &Problem, tol: f64) -> Solution {
    let (n, m) = (p.n(), p.m());
    // Rows as (coefficients over x, b, which multiplier and its sign): A_c x + s = b.
    enum Of {
        Bound(usize),
        Row(usize),
    }
    type Row = (Vec<(usize, f64)>, f64, Of, f64);
    let mut eq: Vec<Row> = Vec::new();
    let mut ineq: Vec<Row> = Vec::new();
    let sparse = |row: &[f64], s: f64| -> Vec<(usize, f64)> {
        row.iter()
            .enumerate()
            .filter(|(_, v)| **v != 0.0)
            .map(|(j, v)| (j, s * v))
            .collect()
    };
    for i in 0..m {
        if p.is_equality(i) {
            eq.push((sparse(&p.c[i], 1.0), p.u[i], Of::Row(i), 1.0));
            continue;
        }
        if p.u[i].is_finite() {
            ineq.push((sparse(&p.c[i], 1.0), p.u[i], Of::Row(i), 1.0));
        }
        if p.l[i].is_finite() {
            ineq.push((sparse(&p.c[i], -1.0), -p.l[i], Of::Row(i), -1.0));
        }
    }
    for j in 0..n {
        if p.ub[j].is_finite() {
            ineq.push((vec![(j, 1.0)], p.ub[j], Of::Bound(j), 1.0));
        }
        if p.lb[j].is_finite() {
            ineq.push((vec![(j, -1.0)], -p.lb[j], Of::Bound(j), -1.0));
        }
    }
    let (neq, nineq) = (eq.len(), ineq.len());
    let rows: Vec<_> = eq.into_iter().chain(ineq).collect();
    let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    for (r, (coefs, _, _, _)) in rows.iter().enumerate() {
        for (j, v) in coefs {
            cols[*j].push((r, *v));
        }
    }
    let (mut colptr, mut rowval, mut nzval) = (vec![0usize], vec![], vec![]);
    for col in &cols {
        for (r, v) in col {
            rowval.push(*r);
            nzval.push(*v);
        }
        colptr.push(rowval.len());
    }
    let a = ClCsc::new(rows.len(), n, colptr, rowval, nzval);
    let b: Vec<f64> = rows.iter().map(|r| r.1).collect();
    let (pc, pr, pv) = crate::solvers::upper_csc(&p.p);
    let pm = ClCsc::new(n, n, pc, pr, pv);
    let cones = [
        SupportedConeT::ZeroConeT(neq),
        SupportedConeT::NonnegativeConeT(nineq),
    ];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(500)
        .tol_gap_abs(tol)
        .tol_gap_rel(tol)
        .tol_feas(tol)
        .build()
        .expect("clarabel settings");
    let t0 = Instant::now();
    let mut s = DefaultSolver::new(&pm, &p.q, &a, &b, &cones, settings).expect("clarabel setup");
    let setup_ns = t0.elapsed().as_nanos() as u64;
    let t1 = Instant::now();
    s.solve();
    let solve_ns = t1.elapsed().as_nanos() as u64;
    let (mut z_box, mut z_rows) = (vec![0.0; n], vec![0.0; m]);
    for (r, (_, _, of, sign)) in rows.iter().enumerate() {
        let z = sign * s.solution.z[r];
        match of {
            Of::Bound(j) => z_box[*j] += z,
            Of::Row(i) => z_rows[*i] += z,
        }
    }
    Solution {
        found: s.solution.status == SolverStatus::Solved,
        status: format!("{:?}", s.solution.status),
        x: s.solution.x.clone(),
        z_box,
        z_rows,
        iterations: s.solution.iterations,
        setup_ns,
        solve_ns,
    }
}
