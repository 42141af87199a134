//! The exact ZOH discretization (`controller::discretize`) against independent computations:
//! `zoh3` of the sway-yaw model against a long Taylor series of the block matrix and a
//! fine-step RK4 integration, `expm` against nalgebra's `Matrix::exp` (std) and against
//! closed forms, and `zoh1` against its closed form, including a -> 0.
//!
//! (This file lives in the workspace `tests` crate because nalgebra's `exp` needs its `std`
//! feature, which the no_std controller crate does not enable.)

use controller::discretize::{expm, zoh1, zoh3};
use controller::model::{ParamSet, Vessel, VesselParams};
use nalgebra::{Matrix3, Matrix4, SMatrix, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn max_abs<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> f64 {
    m.iter().fold(0.0, |a, v| a.max(v.abs()))
}

/// |a - b|_max / max(floor, |b|_max).
fn rel_err<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    b: &SMatrix<f64, R, C>,
    floor: f64,
) -> f64 {
    max_abs(&(a - b)) / max_abs(b).max(floor)
}

/// e^M by its Taylor series, `terms` terms, in f64 (for a small |M|).
fn taylor_exp<const N: usize>(m: &SMatrix<f64, N, N>, terms: usize) -> SMatrix<f64, N, N> {
    let mut sum = SMatrix::<f64, N, N>::identity();
    let mut term = SMatrix::<f64, N, N>::identity();
    for k in 1..terms {
        term = term * m / k as f64;
        sum += term;
    }
    sum
}

/// The sway-yaw model of CS2 linearized at u0 (eq (13)).
fn sway_yaw(u0: f64) -> (Matrix3<f64>, Vector3<f64>) {
    Vessel::new(VesselParams::named(ParamSet::Cs2))
        .unwrap()
        .sway_yaw_linearization(u0)
}

/// Ad and Bd by RK4 over Ts with `steps` steps: Phi' = Ac Phi, Phi(0) = I for Ad, and
/// x' = Ac x + Bc, x(0) = 0 for Bd (the response to a unit input held over the interval).
fn rk4_zoh(ac: &Matrix3<f64>, bc: &Vector3<f64>, ts: f64, steps: usize) -> (Matrix3<f64>, Vector3<f64>) {
    let h = ts / steps as f64;
    let mut phi = Matrix3::<f64>::identity();
    let mut x = Vector3::<f64>::zeros();
    let fm = |p: &Matrix3<f64>| ac * p;
    let fv = |v: &Vector3<f64>| ac * v + bc;
    for _ in 0..steps {
        let k1 = fm(&phi);
        let k2 = fm(&(phi + k1 * (h / 2.0)));
        let k3 = fm(&(phi + k2 * (h / 2.0)));
        let k4 = fm(&(phi + k3 * h));
        phi += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        let l1 = fv(&x);
        let l2 = fv(&(x + l1 * (h / 2.0)));
        let l3 = fv(&(x + l2 * (h / 2.0)));
        let l4 = fv(&(x + l3 * h));
        x += (l1 + l2 * 2.0 + l3 * 2.0 + l4) * (h / 6.0);
    }
    (phi, x)
}

/// The block [[Ac, Bc], [0, 0]] Ts of eq (14).
fn block(ac: &Matrix3<f64>, bc: &Vector3<f64>, ts: f64) -> Matrix4<f64> {
    let mut m = Matrix4::zeros();
    for i in 0..3 {
        for j in 0..3 {
            m[(i, j)] = ac[(i, j)] * ts;
        }
        m[(i, 3)] = bc[i] * ts;
    }
    m
}

#[test]
fn zoh3_sway_yaw_at_0_8_matches_taylor_and_rk4() {
    let (ac, bc) = sway_yaw(0.8);
    let ts = 0.1;
    let (ad, bd) = zoh3(&ac, &bc, ts).expect("zoh3");
    // The model itself: psi' = r, no input into psi, and an unstable sway-yaw pair at 0.8 m/s.
    assert_eq!(ac.row(2), nalgebra::RowVector3::new(0.0, 1.0, 0.0));
    assert_eq!(bc[2], 0.0);

    // 1. Taylor series of the block matrix, 40 terms (|block|_1 ~ 0.4: the truncation is
    //    ~0.4^40 / 40!, nothing).
    let e = taylor_exp(&block(&ac, &bc, ts), 40);
    let ad_t = Matrix3::from_fn(|i, j| e[(i, j)]);
    let bd_t = Vector3::new(e[(0, 3)], e[(1, 3)], e[(2, 3)]);
    let ea = rel_err(&ad, &ad_t, 1.0);
    let eb = rel_err(&bd, &bd_t, 0.0);
    eprintln!("zoh3 (u0 = 0.8, Ts = 0.1) vs Taylor: Ad {ea:.2e}, Bd {eb:.2e} (relative)");
    assert!(
        ea <= 1e-10 && eb <= 1e-10,
        "Taylor: Ad {ea:e}, Bd {eb:e}\nAd {ad}\nAd_t {ad_t}\nBd {bd}\nBd_t {bd_t}"
    );
    // The last row of the block exponential is [0, 0, 0, 1].
    assert!((e[(3, 3)] - 1.0).abs() < 1e-15 && e[(3, 0)] == 0.0);

    // 2. RK4 with 2000 steps of 5e-5 s (local error ~ (h |Ac|)^5 / 120 ~ 1e-20).
    let (ad_r, bd_r) = rk4_zoh(&ac, &bc, ts, 2000);
    let ea = rel_err(&ad, &ad_r, 1.0);
    let eb = rel_err(&bd, &bd_r, 0.0);
    eprintln!("zoh3 (u0 = 0.8, Ts = 0.1) vs RK4:    Ad {ea:.2e}, Bd {eb:.2e} (relative)");
    assert!(
        ea <= 1e-10 && eb <= 1e-10,
        "RK4: Ad {ea:e}, Bd {eb:e}\nAd {ad}\nAd_r {ad_r}\nBd {bd}\nBd_r {bd_r}"
    );

    // 3. The identity Ac Bd = (Ad - I) Bc (A int_0^T e^{At} dt = e^{AT} - I), which holds
    //    although Ac is singular.
    let lhs = ac * bd;
    let rhs = (ad - Matrix3::identity()) * bc;
    let ei = max_abs(&(lhs - rhs)) / max_abs(&rhs);
    assert!(ei <= 1e-10, "Ac Bd vs (Ad - I) Bc: {ei:e}");
    // 4. psi is the integral of r: the psi row of Ad is [int v-part, int r-part, 1].
    assert!((ad[(2, 2)] - 1.0).abs() < 1e-15, "Ad[2][2] = {}", ad[(2, 2)]);
}

/// Other speeds and sample times, including Ts where |block| > 0.5 (the scaling and
/// squaring path of expm): against RK4, and against the Taylor series of the block scaled
/// by 2^-s and squared back (a different approximant than expm's Pade).
#[test]
fn zoh3_other_speeds_and_sample_times() {
    let mut worst: f64 = 0.0;
    for u0 in [0.2, 0.5, 0.8, 1.2] {
        let (ac, bc) = sway_yaw(u0);
        for ts in [0.01, 0.1, 0.5, 1.0, 3.0] {
            let (ad, bd) = zoh3(&ac, &bc, ts).expect("zoh3");
            // h <= 1e-4 s: local error ~ (h |Ac|)^5 / 120 ~ 1e-19, over 3e4 steps ~ 3e-15.
            let steps = (ts / 1e-4).ceil() as usize;
            let (ad_r, bd_r) = rk4_zoh(&ac, &bc, ts, steps);
            // Taylor with scaling and squaring: |M / 2^s| <= 1/8, 30 terms.
            let m = block(&ac, &bc, ts);
            let norm = (0..4)
                .map(|j| (0..4).map(|i| m[(i, j)].abs()).sum::<f64>())
                .fold(0.0, f64::max);
            let s = (norm * 8.0).log2().ceil().max(0.0) as i32;
            let mut e = taylor_exp(&(m / 2f64.powi(s)), 30);
            for _ in 0..s {
                e = e * e;
            }
            let ad_t = Matrix3::from_fn(|i, j| e[(i, j)]);
            let bd_t = Vector3::new(e[(0, 3)], e[(1, 3)], e[(2, 3)]);
            let errs = [
                rel_err(&ad, &ad_r, 1.0),
                rel_err(&bd, &bd_r, 0.0),
                rel_err(&ad, &ad_t, 1.0),
                rel_err(&bd, &bd_t, 0.0),
            ];
            let w = errs.iter().cloned().fold(0.0, f64::max);
            worst = worst.max(w);
            assert!(
                w <= 1e-10,
                "u0 {u0} Ts {ts}: errors (Ad rk4, Bd rk4, Ad taylor, Bd taylor) {errs:?}"
            );
        }
    }
    eprintln!("zoh3 over u0 in [0.2, 1.2], Ts in [0.01, 3]: worst relative error {worst:.2e}");
}

fn random_matrix<const N: usize>(rng: &mut ChaCha8Rng, scale: f64) -> SMatrix<f64, N, N> {
    SMatrix::<f64, N, N>::from_fn(|_, _| scale * rng.random_range(-1.0..1.0))
}

fn one_norm<const N: usize>(a: &SMatrix<f64, N, N>) -> f64 {
    (0..N)
        .map(|j| (0..N).map(|i| a[(i, j)].abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// expm against nalgebra's exp (Higham's scaling and squaring with Pade up to degree 13),
/// relative to |e^A|_max, for random 4x4 and 6x6 matrices with 1-norms from 0.01 to ~100.
/// The tolerance 1e-12 holds for the random (far from normal) matrices where both are
/// accurate; for a norm of ~100 the squarings amplify rounding by ~2^8, which is why the
/// norm is capped there.
fn expm_family<const N: usize>(seed: u64) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut worst: f64 = 0.0;
    for k in 0..60 {
        let scale = 10f64.powf(-2.0 + 4.0 * k as f64 / 59.0) / N as f64;
        let a = random_matrix::<N>(&mut rng, scale);
        let ours = expm(&a).expect("finite");
        let theirs_d = nalgebra::DMatrix::from_fn(N, N, |i, j| a[(i, j)]).exp();
        let theirs = SMatrix::<f64, N, N>::from_fn(|i, j| theirs_d[(i, j)]);
        let e = rel_err(&ours, &theirs, 0.0);
        worst = worst.max(e);
        assert!(
            e <= 1e-12,
            "{N}x{N} #{k} (|A|_1 = {:.3}): relative error {e:e}\nA = {a}",
            one_norm(&a)
        );
    }
    worst
}

#[test]
fn expm_matches_nalgebra_exp() {
    let w4 = expm_family::<4>(4);
    let w6 = expm_family::<6>(6);
    eprintln!("expm vs nalgebra exp: worst relative error 4x4 {w4:.2e}, 6x6 {w6:.2e}");
}

/// expm against exact exponentials: a 4x4 Jordan block lambda I + N, whose exponential is
/// e^lambda (I + N + N^2/2 + N^3/6), for lambdas that need many squarings; a rotation
/// generator (cos/sin); and a similarity transform of a diagonal matrix with a
/// well-conditioned basis.
#[test]
fn expm_matches_closed_forms() {
    let mut worst: f64 = 0.0;
    for lambda in [-30.0, -5.0, -0.3, 0.0, 0.7, 4.0, 20.0] {
        for nu in [0.1, 1.0, 3.0] {
            let mut a = Matrix4::<f64>::identity() * lambda;
            let mut n = Matrix4::<f64>::zeros();
            for i in 0..3 {
                n[(i, i + 1)] = nu;
            }
            a += n;
            let exact = (Matrix4::identity() + n + n * n / 2.0 + n * n * n / 6.0) * lambda.exp();
            let e = rel_err(&expm(&a).unwrap(), &exact, 0.0);
            worst = worst.max(e);
            assert!(e <= 1e-12, "Jordan lambda {lambda} nu {nu}: {e:e}");
        }
    }
    for w in [0.1, 1.0, 10.0, 60.0] {
        let a = SMatrix::<f64, 2, 2>::new(0.0, -w, w, 0.0);
        let exact = SMatrix::<f64, 2, 2>::new(w.cos(), -w.sin(), w.sin(), w.cos());
        let e = max_abs(&(expm(&a).unwrap() - exact));
        worst = worst.max(e);
        // Absolute: the entries are O(1) and the squarings of a rotation lose ~|w| eps.
        assert!(e <= 1e-12 * w.max(1.0), "rotation w {w}: {e:e}");
    }
    // V diag(d) V^-1 with V = I + 0.3 (random), d spread over [-8, 8].
    let mut rng = ChaCha8Rng::seed_from_u64(66);
    for _ in 0..10 {
        let v = SMatrix::<f64, 6, 6>::identity() + random_matrix::<6>(&mut rng, 0.3 / 6.0);
        let vi = v.try_inverse().unwrap();
        let d: Vec<f64> = (0..6).map(|_| rng.random_range(-8.0..8.0)).collect();
        let dm = SMatrix::<f64, 6, 6>::from_diagonal(&nalgebra::Vector6::from_column_slice(&d));
        let ed =
            SMatrix::<f64, 6, 6>::from_diagonal(&nalgebra::Vector6::from_iterator(d.iter().map(|x| x.exp())));
        let a = v * dm * vi;
        let exact = v * ed * vi;
        let e = rel_err(&expm(&a).unwrap(), &exact, 0.0);
        worst = worst.max(e);
        assert!(e <= 1e-12, "similar to diagonal {d:?}: {e:e}");
    }
    // The zero matrix, and non-finite input.
    assert_eq!(expm(&Matrix4::<f64>::zeros()).unwrap(), Matrix4::identity());
    let mut bad = Matrix4::<f64>::identity();
    bad[(1, 2)] = f64::NAN;
    assert!(expm(&bad).is_none());
    bad[(1, 2)] = f64::INFINITY;
    assert!(expm(&bad).is_none());
    eprintln!("expm vs closed forms: worst error {worst:.2e}");
}

/// zoh1 against (e^{a Ts}, (e^{a Ts} - 1) / a) computed with exp_m1 (accurate at any a Ts),
/// and G = Ts at a = 0. Includes a -> 0 from both sides and the switch of zoh1 between its
/// series and the closed form at |a Ts| = 1e-4.
#[test]
fn zoh1_matches_closed_form() {
    let ts_values = [0.01, 0.1, 1.0];
    let mut a_values: Vec<f64> = vec![
        -0.547, -0.028, 0.3, -5.0, -50.0, 2.0, 1e-3, -1e-3, 1e-5, -1e-5, 1e-7, -1e-7, 1e-12, -1e-12, 0.0,
    ];
    // Around the switch |a Ts| = 1e-4 (for Ts = 0.1: |a| = 1e-3), on both sides.
    for k in 0..200 {
        let x = 1e-4 * (0.5 + k as f64 / 100.0);
        a_values.push(x / 0.1);
        a_values.push(-x / 0.1);
    }
    let mut worst_a1: f64 = 0.0;
    let mut worst_g: f64 = 0.0;
    let mut worst_at: f64 = 0.0;
    for &ts in &ts_values {
        for &a in &a_values {
            let (a1, g) = zoh1(a, ts);
            let at = a * ts;
            let a1_ref = at.exp();
            let g_ref = if a == 0.0 { ts } else { at.exp_m1() / a };
            let e1 = (a1 - a1_ref).abs() / a1_ref;
            let eg = (g - g_ref).abs() / g_ref.abs();
            worst_a1 = worst_a1.max(e1);
            if eg > worst_g {
                worst_g = eg;
                worst_at = at;
            }
            assert!(e1 <= 1e-15, "a {a} Ts {ts}: A1 {a1} vs {a1_ref}");
            assert!(
                eg <= ZOH1_G_TOL,
                "a {a} Ts {ts} (a Ts = {at:e}): G {g} vs {g_ref}, relative {eg:e}"
            );
        }
    }
    // The limit a -> 0 exactly.
    assert_eq!(zoh1(0.0, 0.1), (1.0, 0.1));
    // G is continuous across the switch: no jump above the tolerance between a Ts = 1e-4
    // -+ one ulp-ish step.
    let (_, g_lo) = zoh1(0.999_999_99e-3f64, 0.1);
    let (_, g_hi) = zoh1(1.000_000_01e-3f64, 0.1);
    assert!(
        (g_hi - g_lo).abs() / 0.1 <= 1e-11,
        "jump across the switch: {g_lo} vs {g_hi}"
    );
    // The 2x2 block exponential of the same scalar system (expm on a singular matrix, the
    // path zoh3 takes) against the same references: expm is within a few ulps; zoh1's closed
    // form (e^{a Ts} - 1) / a is not (for a Ts = -2.8e-3 it is ~1e-14 off: the cancellation
    // covered by ZOH1_G_TOL).
    for &a in &[-0.547, -0.028, 1e-6, 0.3] {
        let m = SMatrix::<f64, 2, 2>::new(a * 0.1, 0.1, 0.0, 0.0);
        let e = expm(&m).unwrap();
        let at: f64 = a * 0.1;
        let (a1_ref, g_ref) = (at.exp(), at.exp_m1() / a);
        assert!(
            (e[(0, 0)] - a1_ref).abs() <= 1e-14 * a1_ref && (e[(0, 1)] - g_ref).abs() <= 1e-14 * g_ref,
            "a {a}: {e} vs ({a1_ref}, {g_ref})"
        );
    }
    eprintln!("zoh1: worst relative error A1 {worst_a1:.2e}, G {worst_g:.2e} (at a Ts = {worst_at:e})");
}

/// The tolerance on G = (e^{a Ts} - 1) / a: zoh1 switches from the series to the closed
/// form at |a Ts| = 1e-4, where e^{a Ts} - 1 cancels all but ~4 of the 16 digits of
/// e^{a Ts}: with e^{a Ts} good to 1 ulp (1.1e-16 near 1), the closed form is good to
/// ~1.1e-16 / |a Ts| = 1.1e-12 there (2.2e-12 with a 2-ulp exp), which bounds what any
/// implementation switching at 1e-4 can reach; 5e-12 is that bound with a margin. (The
/// series side is good to (a Ts)^3 / 24 ~ 4e-14. Moving the switch to |a Ts| ~ 3e-4,
/// where both errors are equal, would give ~5e-13.)
const ZOH1_G_TOL: f64 = 5e-12;
