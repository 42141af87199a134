//! A property test of ill-scaled problems: Hessians at scales 1e-12 to 1e12 (H and f scaled
//! together, so the minimizer is that of the unscaled problem), positive definite over eight
//! decades of conditioning, semidefinite and indefinite by a little, bounds at every
//! magnitude up to 1e30 (and infinite), equalities, duplicated, negated and all-zero rows.
//! The rule: no `Optimal` for a wrong answer. Each answer is judged on the unscaled data by
//! the KKT conditions checked directly (`kkt` of the reference machinery, the multipliers
//! divided by the scale) and, on a stride of the cases, against Clarabel's objective; an
//! `Unbounded` direction is checked on its own, an indefinite H must be refused.
//!
//! The counts are printed (`cargo test -p dense-qp --test ill_scaled -- --nocapture`);
//! `ILL_SCALED_CASES` sets the number of cases (default 100,000).

#![allow(
    clippy::neg_cmp_op_on_partial_ord,
    clippy::needless_range_loop,
    clippy::too_many_arguments,
    dead_code
)]

include!("common/reference.rs");

use std::collections::BTreeMap;

const N: usize = 5;
const M: usize = 4;

/// Beyond this KKT residual (the reference machinery's dimensionless measures) an
/// `Optimal` is wrong; between KKT_TOL and this it is counted as imprecise.
const WRONG: f64 = 1e-6;

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Kind {
    Definite,
    Semidefinite,
    Indefinite,
}

/// A random bound pair of one of the kinds a user writes.
fn bound_pair(r: &mut ChaCha8Rng, centre: f64) -> (f64, f64) {
    let w = log_uniform(r, -1.0, 1.0);
    match r.random_range(0..20) {
        0..=7 => (centre - w, centre + w),
        8 | 9 => (f64::NEG_INFINITY, centre + w),
        10 | 11 => (centre - w, f64::INFINITY),
        12 => (f64::NEG_INFINITY, f64::INFINITY),
        // Far, finite, on either side or both.
        13 => (-log_uniform(r, 12.0, 30.0), centre + w),
        14 => (centre - w, log_uniform(r, 12.0, 30.0)),
        15 => (-log_uniform(r, 12.0, 30.0), log_uniform(r, 12.0, 30.0)),
        // At the infinite-bound magnitude and beyond, on the far side.
        16 => (-1e30 * (1.0 + r.random_range(0.0..1e3)), centre + w),
        // An equality.
        17 => (centre, centre),
        // Far on the near side: the optimum is pushed far out.
        18 => (log_uniform(r, 3.0, 9.0), f64::INFINITY),
        _ => (0.0, 0.0),
    }
}

/// One random problem: its kind, the unscaled data and the scale.
fn problem(r: &mut ChaCha8Rng) -> (Kind, Problem<N, M>, f64) {
    let kind = match r.random_range(0..10) {
        0..=5 => Kind::Definite,
        6..=8 => Kind::Semidefinite,
        _ => Kind::Indefinite,
    };
    let mut h = match kind {
        Kind::Definite => {
            let spread = log_uniform(r, -2.0, 0.6);
            random_spd::<N>(r, spread)
        }
        _ => {
            // B'B with B of rank k < N.
            let k = r.random_range(1..N);
            let mut b = vec![[0.0; N]; k];
            for row in b.iter_mut() {
                for v in row.iter_mut() {
                    *v = r.random_range(-1.0..1.0);
                }
            }
            let mut h = [[0.0; N]; N];
            for i in 0..N {
                for j in 0..N {
                    h[i][j] = (0..k).map(|l| b[l][i] * b[l][j]).sum();
                }
            }
            h
        }
    };
    if kind == Kind::Indefinite {
        // A negative eigenvalue of -delta |H| along a random unit vector.
        let big = h.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        let delta = log_uniform(r, -10.0, -3.0) * big;
        let mut v = [0.0; N];
        for x in v.iter_mut() {
            *x = r.random_range(-1.0..1.0);
        }
        let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        // Project v onto H's null space (rank < N) so that the negative curvature is not
        // hidden behind a positive one: v - H (H^+ v) is approximated by v minus its
        // components along the rows of H, orthogonalized.
        let hm = nalgebra::DMatrix::from_fn(N, N, |i, j| h[i][j]);
        let eig = hm.symmetric_eigen();
        let (imin, _) = eig
            .eigenvalues
            .iter()
            .enumerate()
            .fold(
                (0, f64::INFINITY),
                |(bi, bv), (i, &x)| if x < bv { (i, x) } else { (bi, bv) },
            );
        for i in 0..N {
            v[i] = eig.eigenvectors[(i, imin)];
        }
        let _ = n;
        for i in 0..N {
            for j in 0..N {
                h[i][j] -= delta * v[i] * v[j];
            }
        }
        // Exactly symmetric.
        for i in 0..N {
            for j in 0..i {
                h[i][j] = h[j][i];
            }
        }
    }
    let fscale = log_uniform(r, -1.0, 2.0);
    let mut f = [0.0; N];
    for v in f.iter_mut() {
        *v = r.random_range(-1.0..1.0) * fscale;
    }
    let (mut lb, mut ub) = ([0.0; N], [0.0; N]);
    for i in 0..N {
        let c = r.random_range(-0.5..0.5);
        (lb[i], ub[i]) = bound_pair(r, c);
    }
    let mut a = [[0.0; N]; M];
    let (mut lba, mut uba) = ([0.0; M], [0.0; M]);
    for i in 0..M {
        match r.random_range(0..10) {
            // A multiple (or the negation) of the row before: degenerate.
            0 | 1 if i > 0 => {
                let c = if r.random_bool(0.5) {
                    -1.0
                } else {
                    log_uniform(r, -1.0, 1.0)
                };
                a[i] = a[i - 1].map(|v| v * c);
            }
            // All zero.
            2 => {}
            _ => {
                for v in a[i].iter_mut() {
                    *v = if r.random_bool(0.3) {
                        0.0
                    } else {
                        r.random_range(-1.0..1.0)
                    };
                }
            }
        }
        let c = r.random_range(-0.5..0.5);
        (lba[i], uba[i]) = bound_pair(r, c);
        if a[i].iter().all(|v| *v == 0.0) && r.random_bool(0.8) {
            // A zero row with bounds around 0 (else it is infeasible, also a valid case).
            lba[i] = lba[i].min(0.0);
            uba[i] = uba[i].max(0.0);
        }
    }
    let scale = log_uniform(r, -12.0, 12.0);
    (
        kind,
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
        scale,
    )
}

/// The largest violation of a constraint relative to its own size, 1 + |b| + sum |a_j x_j|
/// (component by component: a far bound or a large x_i loosens no other constraint's test,
/// as the reference machinery's global `primal` would).
fn primal_componentwise(p: &Problem<N, M>, x: &[f64; N]) -> f64 {
    let mut worst = 0.0f64;
    let mut side = |v: f64, lo: f64, hi: f64, size: f64| {
        if hi.is_finite() {
            worst = worst.max((v - hi) / (size + hi.abs()));
        }
        if lo.is_finite() {
            worst = worst.max((lo - v) / (size + lo.abs()));
        }
        if !v.is_finite() {
            worst = f64::INFINITY;
        }
    };
    for i in 0..N {
        side(x[i], p.lb[i], p.ub[i], 1.0 + x[i].abs());
    }
    for i in 0..M {
        let size = 1.0 + (0..N).map(|k| (p.a[i][k] * x[k]).abs()).sum::<f64>();
        side(p.row_value(i, x), p.lba[i], p.uba[i], size);
    }
    worst
}

/// The largest slack of a constraint whose multiplier is not zero (beyond WRONG times the
/// largest), relative to the constraint's size as in `primal_componentwise`: the reference
/// machinery's `compl` is absolute in the slack, which a solution with components of 1e10
/// cannot meet to 1e-6 and need not.
fn compl_componentwise(p: &Problem<N, M>, o: &Ours<N, M>) -> f64 {
    let x = &o.x;
    let mu_max = o
        .mu_b
        .iter()
        .chain(o.mu_a.iter())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let mut worst = 0.0f64;
    let mut side = |v: f64, lo: f64, hi: f64, size: f64, mu: f64| {
        if mu > WRONG * mu_max {
            worst = worst.max((hi - v).abs() / (size + hi.abs()));
        }
        if mu < -WRONG * mu_max {
            worst = worst.max((v - lo).abs() / (size + lo.abs()));
        }
    };
    for i in 0..N {
        side(x[i], p.lb[i], p.ub[i], 1.0 + x[i].abs(), o.mu_b[i]);
    }
    for i in 0..M {
        let size = 1.0 + (0..N).map(|k| (p.a[i][k] * x[k]).abs()).sum::<f64>();
        side(p.row_value(i, x), p.lba[i], p.uba[i], size, o.mu_a[i]);
    }
    worst
}

fn objective(p: &Problem<N, M>, x: &[f64]) -> f64 {
    let mut j = 0.0;
    for i in 0..N {
        j += p.f[i] * x[i];
        for k in 0..N {
            j += 0.5 * x[i] * p.h[i][k] * x[k];
        }
    }
    j
}

/// Whether `d` certifies the unscaled problem unbounded: H d = 0, f'd < 0, d in the
/// recession cone (with this file's own tolerance).
fn is_ray(p: &Problem<N, M>, d: &[f64; N]) -> bool {
    let tol = 1e-7;
    let hd = (0..N)
        .map(|i| (0..N).map(|k| p.h[i][k] * d[k]).sum::<f64>().abs())
        .fold(0.0, f64::max);
    let hs = p.h.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    let fd: f64 = (0..N).map(|i| p.f[i] * d[i]).sum();
    let recedes = |v: f64, lo: f64, hi: f64| (v <= tol || hi >= 1e30) && (v >= -tol || lo <= -1e30);
    hd <= tol * hs.max(1e-300)
        && fd < 0.0
        && (0..N).all(|i| recedes(d[i], p.lb[i], p.ub[i]))
        && (0..M).all(|i| recedes(p.row_value(i, d), p.lba[i], p.uba[i]))
}

/// Whether Clarabel may be asked (no bound beyond 1e12, which its scaling does not meet).
fn reference_fits(p: &Problem<N, M>) -> bool {
    p.lb.iter()
        .chain(p.ub.iter())
        .chain(p.lba.iter())
        .chain(p.uba.iter())
        .all(|b| !b.is_finite() || b.abs() < 1e12)
}

#[test]
fn no_wrong_optimal_on_ill_scaled_problems() {
    let cases: usize = std::env::var("ILL_SCALED_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100_000);
    let mut r = rng(0x1115_ca1e);
    let mut counts: BTreeMap<(Kind, String), usize> = BTreeMap::new();
    let mut limits: BTreeMap<(String, String), usize> = BTreeMap::new();
    let (mut scale_compared, mut scale_status_differs, mut scale_dx) = (0usize, 0usize, 0.0f64);
    let mut wrong: Vec<String> = vec![];
    let (mut imprecise, mut referenced, mut ref_disagrees, mut wrong_infeasible) = (0, 0, 0, 0);
    for case in 0..cases {
        let (kind, p, s) = problem(&mut r);
        let h_s = p.h.map(|row| row.map(|v| v * s));
        let f_s = p.f.map(|v| v * s);
        let mut qp = ActiveSetQp::<f64, N, M>::new(QpSettings::default());
        let setup = qp.setup(&h_s, &p.a, RowStructure::Dense);
        let status = match setup {
            Ok(()) => {
                qp.solve(
                    &QpData {
                        f: &f_s,
                        lb: &p.lb,
                        ub: &p.ub,
                        lba: &p.lba,
                        uba: &p.uba,
                    },
                    Start::Cold,
                )
                .status
            }
            Err(e) => e.into(),
        };
        *counts.entry((kind, format!("{status:?}"))).or_default() += 1;
        let label = format!("case {case} ({kind:?}, scale {s:.1e})");
        if std::env::var("DEBUG_CASE")
            .ok()
            .and_then(|v| v.parse::<usize>().ok())
            == Some(case)
        {
            let info = qp.solve(
                &QpData {
                    f: &f_s,
                    lb: &p.lb,
                    ub: &p.ub,
                    lba: &p.lba,
                    uba: &p.uba,
                },
                Start::Cold,
            );
            let mut o = collect(&qp, info);
            o.mu_b = o.mu_b.map(|v| v / s);
            o.mu_a = o.mu_a.map(|v| v / s);
            let mut res = [0.0; N];
            for i in 0..N {
                res[i] = p.f[i]
                    + o.mu_b[i]
                    + (0..N).map(|k| p.h[i][k] * o.x[k]).sum::<f64>()
                    + (0..M).map(|j| p.a[j][i] * o.mu_a[j]).sum::<f64>();
            }
            eprintln!(
                "DEBUG {info:?}\nx {:?}\nmu_b {:?}\nmu_a {:?}\nws {:?}\nres {res:?}\n{}",
                o.x,
                o.mu_b,
                o.mu_a,
                o.working_set,
                p.describe()
            );
            let eig = nalgebra::DMatrix::from_fn(N, N, |i, j| p.h[i][j]).symmetric_eigen();
            eprintln!("eig {:?}", eig.eigenvalues.as_slice());
        }
        if kind == Kind::Indefinite && !matches!(status, QpStatus::NonConvex) {
            wrong.push(format!("{label}: indefinite H gave {status:?}\n{}", p.describe()));
            continue;
        }
        let reference = case % 10 == 0 && kind != Kind::Indefinite && reference_fits(&p);
        let clarabel = reference.then(|| {
            let rows = reference_rows(&p);
            let h = nalgebra::DMatrix::from_fn(N, N, |i, j| p.h[i][j]);
            clarabel_raw(&h, &p.f, &rows, clarabel_settings())
        });
        match status {
            QpStatus::Optimal => {
                let mut o = collect(&qp, QpInfo::default());
                // Scale invariance: the unscaled problem, solved as given, has the same
                // status and, H definite (a unique minimizer), the same solution to the
                // conditioning's rounding.
                if kind == Kind::Definite {
                    let mut q1 = ActiveSetQp::<f64, N, M>::new(QpSettings::default());
                    q1.setup(&p.h, &p.a, RowStructure::Dense).expect("definite");
                    let i1 = q1.solve(&p.data(), Start::Cold);
                    scale_compared += 1;
                    if i1.status != QpStatus::Optimal {
                        scale_status_differs += 1;
                        // Optimal (and certified) at one scale: never Infeasible at another.
                        if i1.status == QpStatus::Infeasible {
                            wrong.push(format!(
                                "{label}: Optimal, but Infeasible unscaled\n{}",
                                p.describe()
                            ));
                        }
                    } else {
                        let xs = o.x.iter().fold(1.0f64, |m, v| m.max(v.abs()));
                        let dx = (0..N).fold(0.0f64, |m, i| m.max((o.x[i] - q1.solution()[i]).abs()));
                        scale_dx = scale_dx.max(dx / xs);
                    }
                }
                // The multipliers of the scaled problem, for the unscaled one.
                o.mu_b = o.mu_b.map(|v| v / s);
                o.mu_a = o.mu_a.map(|v| v / s);
                let k = kkt(&p, &o);
                let primal = primal_componentwise(&p, &o.x);
                let compl = compl_componentwise(&p, &o);
                // Stationarity and the multipliers' signs as the reference machinery
                // measures them; feasibility and complementarity component by component.
                if !(k.stat.max(k.dual) <= WRONG && primal <= WRONG && compl <= WRONG) {
                    wrong.push(format!(
                        "{label}: Optimal with KKT {k:?}, componentwise primal {primal:e} compl {compl:e}\nx = {:?}\n{}",
                        o.x,
                        p.describe()
                    ));
                    continue;
                }
                if !(k.worst() <= KKT_TOL) {
                    imprecise += 1;
                }
                if let Some(c) = clarabel {
                    referenced += 1;
                    if c.status == SolverStatus::Solved {
                        let (jo, jr) = (objective(&p, &o.x), objective(&p, &c.x));
                        if !(jo <= jr + WRONG * (1.0 + jr.abs())) {
                            wrong.push(format!(
                                "{label}: Optimal with J = {jo:e} against Clarabel's {jr:e}\n{}",
                                p.describe()
                            ));
                        }
                    } else {
                        ref_disagrees += 1;
                    }
                }
            }
            QpStatus::Unbounded => {
                let d = *qp.unbounded_direction().expect("a direction with Unbounded");
                if !is_ray(&p, &d) {
                    wrong.push(format!(
                        "{label}: Unbounded with d = {d:?}, not a ray\n{}",
                        p.describe()
                    ));
                }
                if let Some(c) = clarabel {
                    referenced += 1;
                    if c.status == SolverStatus::Solved {
                        wrong.push(format!(
                            "{label}: Unbounded, Clarabel solved it\n{}",
                            p.describe()
                        ));
                    }
                }
            }
            QpStatus::Infeasible => {
                if let Some(c) = clarabel {
                    referenced += 1;
                    if c.status == SolverStatus::Solved {
                        wrong_infeasible += 1;
                    }
                }
            }
            other => {
                if let Some(c) = clarabel {
                    *limits
                        .entry((format!("{other:?}"), format!("{:?}", c.status)))
                        .or_default() += 1;
                }
            }
        }
    }
    eprintln!("  the other statuses against Clarabel's: {limits:?}");
    eprintln!("[ill-scaled] {cases} problems, statuses by kind:");
    for ((kind, status), n) in &counts {
        eprintln!("  {kind:?} {status}: {n}");
    }
    eprintln!(
        "  Optimal with KKT between {KKT_TOL:e} and {WRONG:e}: {imprecise}; against Clarabel: {referenced} \
         ({ref_disagrees} where Clarabel did not solve what we did, {wrong_infeasible} Infeasible where Clarabel solved)"
    );
    eprintln!(
        "  scale invariance: {scale_compared} definite Optimal compared with the unscaled solve: \
         {scale_status_differs} of another status, max |dx| / max(1, |x|) {scale_dx:.1e}"
    );
    eprintln!("  wrong: {}", wrong.len());
    assert!(
        scale_dx <= 1e-9,
        "scaled and unscaled solutions differ by {scale_dx:e}"
    );
    assert!(
        scale_status_differs * 10_000 <= scale_compared.max(1),
        "{scale_status_differs} of {scale_compared} of another status unscaled"
    );
    for w in wrong.iter().take(60) {
        eprintln!("    {}", w.lines().next().unwrap_or(""));
    }
    assert!(
        wrong.is_empty(),
        "{} wrong answers; the first:\n{}",
        wrong.len(),
        wrong[0]
    );
}
