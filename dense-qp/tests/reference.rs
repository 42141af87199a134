//! The dual active-set QP solver (`dense_qp::ActiveSetQp`) against a reference
//! interior-point solver (Clarabel) and against the KKT conditions checked directly.
//!
//! Problem: minimize 0.5 x'Hx + f'x  s.t.  lb <= x <= ub,  lbA <= A x <= ubA.
//!
//! Every solution of ours is certified by its own KKT residuals (stationarity, primal
//! feasibility, dual feasibility, complementarity), which is the primary check and is
//! independent of the reference; Clarabel is a second, independent opinion on the objective
//! value and the solution. Statistics are printed with `eprintln!` (see them with
//! `cargo test -p dense-qp --test reference -- --nocapture`).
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

include!("common/reference.rs");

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
    assert_eq!(qp.setup(&p.h, &p.a, p.structure), Ok(()), "{label}: setup");
    let info = qp.solve(&p.data(), Start::Cold);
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
    let ok = qp.solve(
        &QpData {
            f: &[0.0; N],
            lb: &[-1.0; N],
            ub: &[1.0; N],
            lba: &[-1.0; M],
            uba: &[1.0; M],
        },
        Start::Warm,
    );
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
        assert_eq!(qp.setup(&p.h, &p.a, p.structure), Ok(()));
        let info = qp.solve(&p.data(), Start::Cold);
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
        assert_eq!(qp.setup(&p.h, &p.a, p.structure), Ok(()));
        let info = qp.solve(&p.data(), Start::Cold);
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
                Ok(())
            );
            assert_eq!(cold.setup(&h, &a, RowStructure::CumulativeSum), Ok(()));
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
        let iw = warm.solve(&p.data(), Start::Warm);
        let ic = cold.solve(&p.data(), Start::Cold);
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
    let data = QpData {
        f: &f,
        lb: &lb,
        ub: &ub,
        lba: &lba,
        uba: &uba,
    };

    // Solve before setup.
    let mut qp = ActiveSetQp::<f64, 3, 1>::new(QpSettings::default());
    let info = qp.solve(&data, Start::Cold);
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
            Err(SetupError::NonConvex),
            "H = {h:?}"
        );
        assert_eq!(qp.solve(&data, Start::Cold).status, QpStatus::NotSetUp);
    }
    // Singular (positive semidefinite, not strictly convex): refused without proximal
    // iterations (the MPCs' settings), solved with them (the default).
    let mut qp = ActiveSetQp::<f64, 3, 1>::new(QpSettings::mpc());
    let h_psd = [[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    assert_eq!(
        qp.setup(&h_psd, &a, RowStructure::Dense),
        Err(SetupError::NonConvex)
    );
    let mut prox = ActiveSetQp::<f64, 3, 1>::new(QpSettings::default());
    assert_eq!(prox.setup(&h_psd, &a, RowStructure::Dense), Ok(()));
    let info = prox.solve(&data, Start::Cold);
    assert_eq!(info.status, QpStatus::Optimal, "{info:?}");
    // Stationarity of the original problem (H, not H + eps I): H x + f + mu_b + A' mu_a = 0.
    let x = *prox.solution();
    let (mu_b, mu_a) = prox.multipliers();
    for i in 0..3 {
        let g: f64 = (0..3).map(|j| h_psd[i][j] * x[j]).sum::<f64>() + f[i] + mu_b[i] + a[0][i] * mu_a[0];
        assert!(g.abs() <= 1e-9, "stationarity {i}: {g}");
    }
    // A failed setup after a good one leaves the solver not set up.
    let mut qp = ActiveSetQp::<f64, 3, 1>::new(QpSettings::mpc());
    assert_eq!(qp.setup(&ok_h, &a, RowStructure::Dense), Ok(()));
    assert_eq!(qp.solve(&data, Start::Cold).status, QpStatus::Optimal);
    assert_eq!(
        qp.setup(&h_psd, &a, RowStructure::Dense),
        Err(SetupError::NonConvex)
    );
    assert_eq!(qp.solve(&data, Start::Warm).status, QpStatus::NotSetUp);

    // Non-finite data.
    let mut qp = ActiveSetQp::<f64, 3, 1>::new(QpSettings::default());
    let mut h_nan = ok_h;
    h_nan[1][2] = f64::NAN;
    assert_eq!(
        qp.setup(&h_nan, &a, RowStructure::Dense),
        Err(SetupError::InvalidInput)
    );
    assert_eq!(
        qp.setup(&ok_h, &[[1.0, f64::INFINITY, 0.0]], RowStructure::Dense),
        Err(SetupError::InvalidInput)
    );
    assert_eq!(qp.setup(&ok_h, &a, RowStructure::Dense), Ok(()));
    for (i, bad) in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY]
        .into_iter()
        .enumerate()
    {
        let mut fb = f;
        fb[i] = bad;
        assert_eq!(
            qp.solve(
                &QpData {
                    f: &fb,
                    lb: &lb,
                    ub: &ub,
                    lba: &lba,
                    uba: &uba
                },
                Start::Cold
            )
            .status,
            QpStatus::InvalidInput,
            "f = {fb:?}"
        );
    }
    let mut lbn = lb;
    lbn[0] = f64::NAN;
    assert_eq!(
        qp.solve(
            &QpData {
                f: &f,
                lb: &lbn,
                ub: &ub,
                lba: &lba,
                uba: &uba
            },
            Start::Cold
        )
        .status,
        QpStatus::InvalidInput
    );
    let mut ubn = ub;
    ubn[2] = f64::NAN;
    assert_eq!(
        qp.solve(
            &QpData {
                f: &f,
                lb: &lb,
                ub: &ubn,
                lba: &lba,
                uba: &uba
            },
            Start::Cold
        )
        .status,
        QpStatus::InvalidInput
    );
    assert_eq!(
        qp.solve(
            &QpData {
                f: &f,
                lb: &lb,
                ub: &ub,
                lba: &[f64::NAN],
                uba: &uba
            },
            Start::Cold
        )
        .status,
        QpStatus::InvalidInput
    );
    assert_eq!(
        qp.solve(
            &QpData {
                f: &f,
                lb: &lb,
                ub: &ub,
                lba: &lba,
                uba: &[f64::NAN]
            },
            Start::Warm
        )
        .status,
        QpStatus::InvalidInput
    );
    // Infinite bounds are valid (no constraint on that side).
    let info = qp.solve(
        &QpData {
            f: &[100.0, -100.0, 1.0],
            lb: &[f64::NEG_INFINITY; 3],
            ub: &[f64::INFINITY, 0.5, f64::INFINITY],
            lba: &[f64::NEG_INFINITY],
            uba: &[f64::INFINITY],
        },
        Start::Cold,
    );
    assert_eq!(info.status, QpStatus::Optimal);
    assert!((qp.solution()[1] - 0.5).abs() < 1e-12, "x = {:?}", qp.solution());
    // CumulativeSum with more rows than variables.
    let mut qp = ActiveSetQp::<f64, 3, 4>::new(QpSettings::default());
    assert_eq!(
        qp.setup(&ok_h, &[[0.0; 3]; 4], RowStructure::CumulativeSum),
        Err(SetupError::InvalidInput)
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
            Ok(())
        );
        // Warm after a constrained solve, and cold: both exit early.
        let big: Vec<f64> = f.iter().map(|v| v * 1e4).collect();
        let big: [f64; 30] = big.try_into().unwrap();
        let pre = qp.solve(
            &QpData {
                f: &big,
                lb: &[-0.5; 30],
                ub: &[0.5; 30],
                lba: &[-1.0 - t; 30],
                uba: &[1.0 - t; 30],
            },
            Start::Cold,
        );
        assert_eq!(pre.status, QpStatus::Optimal);
        assert!(!pre.early_exit && pre.active > 0, "{pre:?}");
        for warm in [true, false] {
            let info = qp.solve(
                &QpData {
                    f: &f,
                    lb: &[-0.5; 30],
                    ub: &[0.5; 30],
                    lba: &[-1.0 - t; 30],
                    uba: &[1.0 - t; 30],
                },
                Start::from(warm),
            );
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
            let (mb, ma) = qp.multipliers();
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
        Ok(())
    );
    let info = qp.solve(
        &QpData {
            f: &f,
            lb: &[-1.0; 3],
            ub: &[1.0; 3],
            lba: &[-1.0; 2],
            uba: &[1.0; 2],
        },
        Start::Cold,
    );
    assert!(info.early_exit && info.iterations == 0 && info.status == QpStatus::Optimal);
    let xu = unconstrained(&h, &f);
    assert!(
        max_abs_diff(qp.solution(), &xu) <= 1e-14 * inf_norm(&xu),
        "{:?} vs {xu:?}",
        qp.solution()
    );
    eprintln!("[early exit] {count} solves, max |x - x_unc| at {worst:.2} of its tolerance");
}
