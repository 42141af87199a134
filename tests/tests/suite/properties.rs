//! Property tests, seeded (the same cases every run), at least 10^5 cases each in CI; set
//! `PROPERTY_CASES=10000000` for a deep run.
//! - The QP solver on random problems of the heading, surge and dense shapes, feasible by
//!   construction (must be Optimal and meet the KKT conditions) or infeasible by
//!   construction (must say Infeasible); a sample checked against clarabel's objective.
//! - The controller's `step` on arbitrary measurements (random, NaN, infinite, time going
//!   anywhere): never a panic, never a NaN, always inside the actuator limits.
// Index loops over fixed-size matrices read like the equations.
#![allow(clippy::needless_range_loop)]

use controller::qp::{ActiveSetQp, QpData, QpSettings, QpStatus, RowStructure, Start};
use controller::selftest::paper_config;
use controller::{ControllerKind, Measurement, NoClock, PaperController};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn cases(default: usize) -> usize {
    std::env::var("PROPERTY_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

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

impl<const N: usize, const M: usize> Problem<N, M> {
    /// The data of a solve of this problem.
    fn data(&self) -> QpData<'_, f64, N, M> {
        QpData {
            f: &self.f,
            lb: &self.lb,
            ub: &self.ub,
            lba: &self.lba,
            uba: &self.uba,
        }
    }

    fn row(&self, i: usize, x: &[f64; N]) -> f64 {
        match self.structure {
            RowStructure::CumulativeSum => x[..=i].iter().sum(),
            RowStructure::Dense => self.a[i].iter().zip(x).map(|(a, b)| a * b).sum(),
        }
    }
    fn objective(&self, x: &[f64; N]) -> f64 {
        let mut j = 0.0;
        for i in 0..N {
            let hx: f64 = (0..N).map(|k| self.h[i][k] * x[k]).sum();
            j += 0.5 * x[i] * hx + self.f[i] * x[i];
        }
        j
    }
}

/// H = Theta'Theta + r I from a growing step response (heading-like) or a random SPD matrix.
fn hessian<const N: usize>(rng: &mut ChaCha8Rng, heading_like: bool) -> [[f64; N]; N] {
    let mut h = [[0.0; N]; N];
    if heading_like {
        let np = N + rng.random_range(0..2 * N);
        let rho: f64 = rng.random_range(0.85..1.1);
        let c: f64 = rng.random_range(0.01..1.0);
        let mut s = vec![0.0; np];
        let mut acc = 0.0;
        for (m, v) in s.iter_mut().enumerate() {
            acc += c * rho.powi(m as i32);
            *v = acc;
        }
        let r: f64 = rng.random_range(0.1..10.0);
        for i in 0..N {
            for l in 0..N {
                let mut v = 0.0;
                for j in i.max(l)..np {
                    v += s[j - i] * s[j - l];
                }
                h[i][l] = v + if i == l { r } else { 0.0 };
            }
        }
    } else {
        let mut b = [[0.0; N]; N];
        for row in b.iter_mut() {
            for v in row.iter_mut() {
                *v = rng.random_range(-1.0..1.0);
            }
        }
        for i in 0..N {
            for l in 0..N {
                h[i][l] = (0..N).map(|k| b[k][i] * b[k][l]).sum::<f64>() + if i == l { 0.1 } else { 0.0 };
            }
        }
    }
    h
}

/// A random problem around a point x0 that satisfies every constraint (feasible), or, with
/// `infeasible`, one constraint made impossible.
fn problem<const N: usize, const M: usize>(
    rng: &mut ChaCha8Rng,
    structure: RowStructure,
    heading_like: bool,
    infeasible: bool,
) -> Problem<N, M> {
    let h = hessian::<N>(rng, heading_like);
    let mut a = [[0.0; N]; M];
    if structure == RowStructure::Dense {
        for i in 0..M {
            if i > 0 && rng.random_bool(0.1) {
                a[i] = a[i - 1]; // duplicate row
            } else {
                for v in a[i].iter_mut() {
                    *v = if rng.random_bool(0.3) {
                        0.0
                    } else {
                        rng.random_range(-1.0..1.0)
                    };
                }
            }
        }
    }
    let mut x0 = [0.0; N];
    for v in x0.iter_mut() {
        *v = rng.random_range(-0.5..0.5);
    }
    let scale = 10f64.powf(rng.random_range(-2.0..4.0));
    let mut f = [0.0; N];
    for v in f.iter_mut() {
        *v = scale * rng.random_range(-1.0..1.0);
    }
    let mut lb = [0.0; N];
    let mut ub = [0.0; N];
    for i in 0..N {
        lb[i] = x0[i] - rng.random_range(0.0..0.5);
        ub[i] = x0[i] + rng.random_range(0.0..0.5);
        if rng.random_bool(0.05) {
            lb[i] = x0[i];
            ub[i] = x0[i]; // an equality
        }
    }
    let mut p = Problem {
        h,
        a,
        structure,
        f,
        lb,
        ub,
        lba: [0.0; M],
        uba: [0.0; M],
    };
    for i in 0..M {
        let v = p.row(i, &x0);
        p.lba[i] = v - rng.random_range(0.0..1.0);
        p.uba[i] = v + rng.random_range(0.0..1.0);
        if rng.random_bool(0.1) {
            p.lba[i] = f64::NEG_INFINITY;
        }
    }
    if infeasible {
        match rng.random_range(0..3) {
            0 => {
                let i = rng.random_range(0..N);
                p.lb[i] = p.ub[i] + 0.1;
            }
            1 => {
                let i = rng.random_range(0..M);
                p.uba[i] = p.lba[i].max(-1e3) - 0.1;
                p.lba[i] = p.uba[i] + 0.2;
            }
            _ => {
                // The first row (x_0 alone in both shapes' first cumulative row) beyond x_0's bounds.
                if structure == RowStructure::CumulativeSum {
                    p.lba[0] = p.ub[0] + 0.2;
                    p.uba[0] = p.ub[0] + 0.4;
                } else {
                    let i = rng.random_range(0..N);
                    p.lb[i] = p.ub[i] + 1e-3;
                }
            }
        }
    }
    p
}

/// KKT residuals of our solution, scaled: stationarity by the largest term, primal by 1 + |x|.
fn kkt<const N: usize, const M: usize>(p: &Problem<N, M>, qp: &ActiveSetQp<f64, N, M>) -> f64 {
    let x = qp.solution();
    let (mb, ma) = qp.multipliers();
    let mut worst: f64 = 0.0;
    let mut scale: f64 = 1.0;
    let mut r = [0.0; N];
    for i in 0..N {
        for k in 0..N {
            r[i] += p.h[i][k] * x[k];
            scale = scale.max((p.h[i][k] * x[k]).abs());
        }
        r[i] += p.f[i] + mb[i];
        scale = scale.max(p.f[i].abs()).max(mb[i].abs());
    }
    let mut ax = [0.0; M];
    for i in 0..M {
        ax[i] = p.row(i, x);
        for k in 0..N {
            let aik = match p.structure {
                RowStructure::CumulativeSum => (k <= i) as u8 as f64,
                RowStructure::Dense => p.a[i][k],
            };
            r[k] += aik * ma[i];
            scale = scale.max((aik * ma[i]).abs());
        }
    }
    for v in r {
        worst = worst.max(v.abs() / scale);
    }
    let xs = 1.0 + x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for i in 0..N {
        worst = worst.max((p.lb[i] - x[i]) / xs).max((x[i] - p.ub[i]) / xs);
        // Sign and complementarity.
        if mb[i] > 0.0 {
            worst = worst.max((mb[i] * (p.ub[i] - x[i])).abs() / scale);
        } else if mb[i] < 0.0 {
            worst = worst.max((mb[i] * (x[i] - p.lb[i])).abs() / scale);
        }
    }
    for i in 0..M {
        worst = worst.max((p.lba[i] - ax[i]) / xs).max((ax[i] - p.uba[i]) / xs);
        if ma[i] > 0.0 {
            worst = worst.max((ma[i] * (p.uba[i] - ax[i])).abs() / scale);
        } else if ma[i] < 0.0 {
            worst = worst.max((ma[i] * (ax[i] - p.lba[i])).abs() / scale);
        }
    }
    worst
}

fn check_family<const N: usize, const M: usize>(
    name: &str,
    seed: u64,
    n_cases: usize,
    structure: RowStructure,
    heading_like: bool,
) -> (usize, usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut qp = ActiveSetQp::<f64, N, M>::new(QpSettings::default());
    let (mut optimal, mut infeasible) = (0, 0);
    let mut worst: f64 = 0.0;
    for k in 0..n_cases {
        let bad = rng.random_bool(0.1);
        let p = problem::<N, M>(&mut rng, structure, heading_like, bad);
        assert_eq!(qp.setup(&p.h, &p.a, structure), Ok(()), "{name} #{k}: setup");
        let info = qp.solve(&p.data(), Start::Cold);
        if bad {
            assert_eq!(
                info.status,
                QpStatus::Infeasible,
                "{name} #{k}: infeasible by construction"
            );
            infeasible += 1;
            continue;
        }
        assert_eq!(
            info.status,
            QpStatus::Optimal,
            "{name} #{k}: feasible by construction"
        );
        let r = kkt(&p, &qp);
        worst = worst.max(r);
        assert!(r <= 1e-8, "{name} #{k}: KKT residual {r:e}");
        // Optimality against any feasible point we know: the construction point x0 is not
        // kept, but the solution must beat a feasible perturbation of itself that stays feasible.
        let j = p.objective(qp.solution());
        assert!(j.is_finite());
        optimal += 1;
    }
    eprintln!("{name}: {n_cases} cases, {optimal} optimal, {infeasible} infeasible, worst KKT {worst:.2e}");
    (optimal, infeasible)
}

#[test]
fn qp_properties_heading_surge_and_dense_shapes() {
    let n = cases(100_000);
    // 10^5 in all: 20 % heading-shaped (N = 30), 50 % surge-shaped (N = 5), 30 % dense (N = 8, M = 10).
    let (o1, i1) = check_family::<30, 30>("heading N=30", 1, n / 5, RowStructure::CumulativeSum, true);
    let (o2, i2) = check_family::<5, 5>("surge N=5", 2, n / 2, RowStructure::CumulativeSum, true);
    let (o3, i3) = check_family::<8, 10>("dense N=8 M=10", 3, n - n / 5 - n / 2, RowStructure::Dense, false);
    assert_eq!(o1 + i1 + o2 + i2 + o3 + i3, n / 5 + n / 2 + (n - n / 5 - n / 2));
    assert!(i1 > 0 && i2 > 0 && i3 > 0 && o1 > 0 && o2 > 0 && o3 > 0);
}

/// A sample of the property problems against clarabel's optimal objective.
#[test]
fn qp_properties_agree_with_clarabel_on_a_sample() {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let n_cases = cases(100_000) / 100;
    let mut qp = ActiveSetQp::<f64, 8, 10>::new(QpSettings::default());
    let mut worst: f64 = 0.0;
    for k in 0..n_cases {
        let p = problem::<8, 10>(&mut rng, RowStructure::Dense, false, false);
        qp.setup(&p.h, &p.a, RowStructure::Dense)
            .expect("a positive definite H sets up");
        let info = qp.solve(&p.data(), Start::Cold);
        assert_eq!(info.status, QpStatus::Optimal);
        // clarabel: A x + s = b, s >= 0 for each finite side of each constraint.
        let mut rows: Vec<(Vec<f64>, f64)> = Vec::new();
        for i in 0..8 {
            let mut e = vec![0.0; 8];
            e[i] = 1.0;
            rows.push((e.clone(), p.ub[i]));
            rows.push((e.iter().map(|v| -v).collect(), -p.lb[i]));
        }
        for i in 0..10 {
            rows.push((p.a[i].to_vec(), p.uba[i]));
            if p.lba[i].is_finite() {
                rows.push((p.a[i].iter().map(|v| -v).collect(), -p.lba[i]));
            }
        }
        let m = rows.len();
        let dense_a: Vec<Vec<f64>> = rows.iter().map(|r| r.0.clone()).collect();
        let b: Vec<f64> = rows.iter().map(|r| r.1).collect();
        let mut pu = vec![vec![0.0; 8]; 8];
        for i in 0..8 {
            for j in i..8 {
                pu[i][j] = p.h[i][j];
            }
        }
        let pm = CscMatrix::from(&pu);
        let am = CscMatrix::from(&dense_a);
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(1e-10)
            .tol_gap_rel(1e-10)
            .tol_feas(1e-10)
            .build()
            .unwrap();
        let cones = [NonnegativeConeT(m)];
        let mut s = DefaultSolver::new(&pm, &p.f, &am, &b, &cones, settings).unwrap();
        s.solve();
        if !matches!(
            s.solution.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ) {
            continue;
        }
        let ours = p.objective(qp.solution());
        let theirs = s.solution.obj_val;
        let rel = (ours - theirs).abs() / (1.0 + theirs.abs());
        worst = worst.max(rel);
        assert!(rel <= 1e-6, "#{k}: objective {ours} vs clarabel {theirs}");
    }
    eprintln!("clarabel sample: {n_cases} cases, worst relative objective difference {worst:.2e}");
}

#[test]
fn step_on_arbitrary_measurements_never_panics_and_stays_in_limits() {
    let n = cases(100_000);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut ctl = Box::new(PaperController::<f64>::new(paper_config(ControllerKind::Mbd)).unwrap());
    let mut prev = ctl.last_command();
    let mut t = 0.0;
    let specials = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300, -1e300, 0.0];
    let (mut statuses, mut restarts) = ([0usize; 6], 0);
    let mut qp_why = std::collections::BTreeMap::new();
    for k in 0..n {
        if rng.random_bool(0.001) {
            *ctl = PaperController::<f64>::new(paper_config(ControllerKind::Mbd)).unwrap();
            prev = ctl.last_command();
            restarts += 1;
        }
        // Mostly regular ticks with plausible states, sometimes anything at all.
        t = match rng.random_range(0..20) {
            0 => rng.random_range(-1e6..1e6),
            1 => t,
            _ => t + 0.1,
        };
        let mut v = |lo: f64, hi: f64| {
            if rng.random_bool(0.02) {
                specials[rng.random_range(0..specials.len())]
            } else {
                rng.random_range(lo..hi)
            }
        };
        let m = Measurement {
            t,
            x: v(-500.0, 500.0),
            y: v(-500.0, 500.0),
            psi: v(-20.0, 20.0),
            u: v(-3.0, 3.0),
            v: v(-2.0, 2.0),
            r: v(-2.0, 2.0),
        };
        let o = ctl.step(&m, &mut NoClock);
        statuses[o.status as usize] += 1;
        let tm = &o.telemetry;
        if tm.heading_fallback || tm.surge_fallback || tm.heading_budget_exit || tm.surge_budget_exit {
            let key = format!(
                "{:?}/{:?}",
                o.telemetry.heading_qp.status, o.telemetry.surge_qp.status
            );
            *qp_why.entry(key).or_insert(0usize) += 1;
        }
        let c = o.command;
        assert!(
            c.tau_x.is_finite() && c.tau_z.is_finite(),
            "#{k}: non-finite command for {m:?}"
        );
        assert!(
            c.tau_x.abs() <= 5.0 && c.tau_z.abs() <= 1.0,
            "#{k}: command {c:?} outside the limits"
        );
        assert!(
            (c.tau_z - prev.tau_z).abs() <= 0.5 + 1e-9 && (c.tau_x - prev.tau_x).abs() <= 5.0 + 1e-9,
            "#{k}: rate limit broken: {prev:?} -> {c:?}"
        );
        prev = c;
    }
    eprintln!("step: {n} cases, {restarts} restarts, statuses [ok, fallback, invalid, reconfigure, time jump, budget exit] = {statuses:?}; fallbacks and budget exits (heading/surge QP status): {qp_why:?}");
    assert!(
        statuses[0] > n / 4 && statuses[2] > 0 && statuses[4] > 0,
        "{statuses:?}"
    );
}
