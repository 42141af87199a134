//! Exact zero-order-hold discretization (eq (14)): Ad = e^{Ac Ts}, Bd = int_0^Ts e^{Ac t} dt Bc,
//! both read off one block matrix exponential, since Ac of the sway-yaw model is singular
//! (psi is a pure integrator) and the textbook Ac^-1 (Ad - I) Bc does not exist.
//!
//! nalgebra's `Matrix::exp` needs its `std` feature; this is a no_std scaling-and-squaring
//! Pade approximant of its own.

use crate::real::Real;
use nalgebra::{Matrix3, Matrix4, Matrix4x2, SMatrix, Vector3, Vector4};

/// Pade degree; with the scaled norm below 0.5 the truncation error is far below f64 epsilon.
const PADE_DEGREE: usize = 8;

/// The matrix exponential e^A by scaling and squaring with a [8/8] Pade approximant.
/// Returns `None` if A holds a non-finite value or the Pade denominator is singular.
pub fn expm<T: Real, const N: usize>(a: &SMatrix<T, N, N>) -> Option<SMatrix<T, N, N>> {
    if a.iter().any(|x| !x.is_finite()) {
        return None;
    }
    // 1-norm: the largest column sum.
    let mut norm = T::zero();
    for j in 0..N {
        let mut s = T::zero();
        for i in 0..N {
            s += a[(i, j)].abs();
        }
        norm = norm.max(s);
    }
    let mut squarings = 0u32;
    let mut scale = T::one();
    let half = T::of(0.5);
    while norm * scale > half && squarings < 64 {
        scale *= half;
        squarings += 1;
    }
    let x = a * scale;
    let ident = SMatrix::<T, N, N>::identity();
    let mut num = ident;
    let mut den = ident;
    let mut power = ident;
    let mut c = T::one();
    let q = PADE_DEGREE;
    for k in 1..=q {
        c = c * T::of((q - k + 1) as f64) / T::of((k * (2 * q - k + 1)) as f64);
        power *= x;
        let term = power * c;
        num += term;
        if k % 2 == 0 {
            den += term;
        } else {
            den -= term;
        }
    }
    let mut e = solve_square(den, num)?;
    for _ in 0..squarings {
        e = e * e;
    }
    Some(e)
}

/// eq (14): ZOH of x' = Ac x + Bc u over Ts for the 3-state sway-yaw-heading model,
/// from exp([[Ac, Bc], [0, 0]] Ts) = [[Ad, Bd], [0, 1]].
pub fn zoh3<T: Real>(ac: &Matrix3<T>, bc: &Vector3<T>, ts: T) -> Option<(Matrix3<T>, Vector3<T>)> {
    let mut blk = Matrix4::<T>::zeros();
    for i in 0..3 {
        for j in 0..3 {
            blk[(i, j)] = ac[(i, j)] * ts;
        }
        blk[(i, 3)] = bc[i] * ts;
    }
    let e = expm(&blk)?;
    let ad = Matrix3::from_fn(|i, j| e[(i, j)]);
    let bd = Vector3::new(e[(0, 3)], e[(1, 3)], e[(2, 3)]);
    Some((ad, bd))
}

/// docs/model.md eq (C4): ZOH over Ts of the coupled MPC's affine model
/// dx/dt = f + Ac (x - xbar) + Bc (tau - taubar), 4 states and 2 inputs, from
/// exp([[Ac, Bc, f], [0, 0, 0]] Ts) = [[Ad, Bd, g], [0, I, 0], [0, 0, 1]]: Ad = e^{Ac Ts},
/// Bd = Gamma Bc and g = Gamma f with Gamma = int_0^Ts e^{Ac t} dt (the state's drift over
/// the interval), one 7 x 7 exponential for the three.
pub fn zoh_affine<T: Real>(
    ac: &Matrix4<T>,
    bc: &Matrix4x2<T>,
    f: &Vector4<T>,
    ts: T,
) -> Option<(Matrix4<T>, Matrix4x2<T>, Vector4<T>)> {
    let mut blk = SMatrix::<T, 7, 7>::zeros();
    for i in 0..4 {
        for j in 0..4 {
            blk[(i, j)] = ac[(i, j)] * ts;
        }
        blk[(i, 4)] = bc[(i, 0)] * ts;
        blk[(i, 5)] = bc[(i, 1)] * ts;
        blk[(i, 6)] = f[i] * ts;
    }
    let e = expm(&blk)?;
    Some((
        Matrix4::from_fn(|i, j| e[(i, j)]),
        Matrix4x2::from_fn(|i, j| e[(i, 4 + j)]),
        Vector4::from_fn(|i, _| e[(i, 6)]),
    ))
}

/// (Ad, Bd, g) of eq (C4') as arrays (row-major; Bd's columns tau_x, tau_z).
pub type AffineZoh<T> = ([[T; 4]; 4], [[T; 2]; 4], [T; 4]);

/// The most Taylor terms [`zoh_affine_integrator`] takes (f64 at the largest norm it keeps
/// unscaled, 1/2, needs 13; f32 at the paper's norms 6).
const TAYLOR_MAX_TERMS: usize = 16;

/// docs/model.md eq (C4'): the coupled MPC's affine ZOH, eq (C4), for a model whose fourth
/// state is the integral of the third (psi' = r): x = (nu, psi), nu' = J nu + Bn tau + fn,
/// psi' = r. The same Ad, Bd and g as [`zoh_affine`] (to rounding: both are within a few
/// ulps of the exact exponential), at about a tenth of the arithmetic: with
/// phi1(X) = sum_k X^k / (k+1)! and phi2(X) = sum_k X^k / (k+2)! of the 3 x 3 X = J Ts,
///
/// ```text
/// Ad = [[I + X phi1, 0], [Ts e3' phi1, 1]]
/// Bd = [[Ts phi1 Bn], [Ts^2 e3' phi2 Bn]]
/// g  = [[Ts phi1 fn], [Ts^2 e3' phi2 fn + Ts r]]
/// ```
///
/// (the blocks of exp([[Ac, Bc, f], [0, 0, 0]] Ts) for Ac = [[J, 0], [e3', 0]]), phi1 by
/// Horner's rule on 3 x 3 products and the row e3' phi2 on row vectors, truncated where the
/// next term's bound |X|^(K+1) / (K+2)! is below eps/8 (|X| the 1-norm). A norm above 1/2
/// is halved s times first and the result squared back: Ad(2h) = Ad(h)^2,
/// (Bd, g)(2h) = (I + Ad(h)) (Bd, g)(h). The 7 x 7 Pade exponential of [`zoh_affine`] costs
/// eight 7 x 7 products and a 7 x 7 solve per sample; this costs K 3 x 3 products (K = 6 in
/// f32 at CyberShip II's |X| ~ 0.3, 12 in f64). `None` if an input is not finite.
pub fn zoh_affine_integrator<T: Real>(
    j: &[[T; 3]; 3],
    bn: &[[T; 2]; 3],
    fnu: &[T; 3],
    r: T,
    ts: T,
) -> Option<AffineZoh<T>> {
    let finite = j
        .iter()
        .flatten()
        .chain(bn.iter().flatten())
        .chain(fnu.iter())
        .all(|v| v.is_finite());
    if !(finite && r.is_finite() && ts.is_finite()) {
        return None;
    }
    // X = J h with h = Ts / 2^s, |X|_1 <= 1/2.
    let mut norm = T::zero();
    for c in 0..3 {
        norm = norm.max(j[0][c].abs() + j[1][c].abs() + j[2][c].abs());
    }
    let half = T::of(0.5);
    let mut h = ts;
    let mut squarings = 0u32;
    while norm * h > half && squarings < 64 {
        h *= half;
        squarings += 1;
    }
    let nx = norm * h;
    let x: [[T; 3]; 3] = core::array::from_fn(|a| core::array::from_fn(|b| j[a][b] * h));
    // Terms: the smallest K with |X|^(K+1) / (K+2)! <= eps / 8 (the remainder of phi1's
    // series after X^K / (K+1)! is below twice that for |X| <= 1/2).
    let mut terms = 1usize;
    let mut bound = nx * nx / T::of(6.0);
    while bound > T::EPS * T::of(0.125) && terms < TAYLOR_MAX_TERMS {
        terms += 1;
        bound = bound * nx / T::of((terms + 2) as f64);
    }
    let ident = |a: usize, b: usize| if a == b { T::one() } else { T::zero() };
    // phi1 = I + X/2 (I + X/3 (... (I + X/(K+1)))).
    let mut p: [[T; 3]; 3] = core::array::from_fn(|a| core::array::from_fn(|b| ident(a, b)));
    // e3' phi2 = (e3' + e3' X/3 (I + X/4 (... (I + X/(K+2))))) / 2, as a row.
    let mut y = [T::zero(), T::zero(), T::one()];
    for m in (2..=terms + 1).rev() {
        let inv = T::one() / T::of(m as f64);
        let xp = mul3(&x, &p);
        for a in 0..3 {
            for b in 0..3 {
                p[a][b] = ident(a, b) + xp[a][b] * inv;
            }
        }
        let inv_y = T::one() / T::of((m + 1) as f64);
        let yx = row_mul3(&y, &x);
        for b in 0..3 {
            y[b] = ident(2, b) + yx[b] * inv_y;
        }
    }
    for v in y.iter_mut() {
        *v *= half;
    }
    // The blocks over h.
    let xp = mul3(&x, &p);
    let mut ad = [[T::zero(); 4]; 4];
    for a in 0..3 {
        for b in 0..3 {
            ad[a][b] = ident(a, b) + xp[a][b];
        }
        ad[3][a] = h * p[2][a];
    }
    ad[3][3] = T::one();
    // [Bd g] as one 4 x 3 block: columns tau_x, tau_z, the drift.
    let h2 = h * h;
    let mut bg = [[T::zero(); 3]; 4];
    for a in 0..3 {
        for c in 0..3 {
            let mut s = T::zero();
            for k in 0..3 {
                let col = if c < 2 { bn[k][c] } else { fnu[k] };
                s += p[a][k] * col;
            }
            bg[a][c] = h * s;
        }
    }
    for c in 0..3 {
        let mut s = T::zero();
        for k in 0..3 {
            let col = if c < 2 { bn[k][c] } else { fnu[k] };
            s += y[k] * col;
        }
        bg[3][c] = h2 * s;
    }
    bg[3][2] += h * r;
    // Back to Ts: E(2h) = E(h)^2 on the top block rows.
    for _ in 0..squarings {
        let mut bg2 = bg;
        for a in 0..4 {
            for c in 0..3 {
                let mut s = T::zero();
                for k in 0..4 {
                    s += ad[a][k] * bg[k][c];
                }
                bg2[a][c] += s;
            }
        }
        bg = bg2;
        let mut ad2 = [[T::zero(); 4]; 4];
        for a in 0..4 {
            for b in 0..4 {
                let mut s = T::zero();
                for k in 0..4 {
                    s += ad[a][k] * ad[k][b];
                }
                ad2[a][b] = s;
            }
        }
        ad = ad2;
    }
    let bd = core::array::from_fn(|a| [bg[a][0], bg[a][1]]);
    let g = core::array::from_fn(|a| bg[a][2]);
    Some((ad, bd, g))
}

/// The 3 x 3 product A B.
#[inline(always)]
fn mul3<T: Real>(a: &[[T; 3]; 3], b: &[[T; 3]; 3]) -> [[T; 3]; 3] {
    core::array::from_fn(|i| {
        core::array::from_fn(|k| a[i][0] * b[0][k] + a[i][1] * b[1][k] + a[i][2] * b[2][k])
    })
}

/// The row vector y' A.
#[inline(always)]
fn row_mul3<T: Real>(y: &[T; 3], a: &[[T; 3]; 3]) -> [T; 3] {
    core::array::from_fn(|k| y[0] * a[0][k] + y[1] * a[1][k] + y[2] * a[2][k])
}

/// eq (21): ZOH of the scalar model u' = a u + b tau over Ts: A1 = e^{a Ts},
/// B1 = G b with G = int_0^Ts e^{a t} dt = (e^{a Ts} - 1) / a (-> Ts as a -> 0).
/// Returns (A1, G); G is also the gain with which an acceleration such as MBD's pc
/// enters the sampled state.
pub fn zoh1<T: Real>(a: T, ts: T) -> (T, T) {
    let at = a * ts;
    let a1 = at.exp();
    // (e^x - 1)/x by its series where x is small, to avoid cancellation.
    let g = if at.abs() < T::of(1e-4) {
        ts * (T::one() + at * (T::of(0.5) + at / T::of(6.0)))
    } else {
        (a1 - T::one()) / a
    };
    (a1, g)
}

/// Solves D X = B by Gaussian elimination with partial pivoting (small N, no_std).
fn solve_square<T: Real, const N: usize>(
    mut d: SMatrix<T, N, N>,
    mut b: SMatrix<T, N, N>,
) -> Option<SMatrix<T, N, N>> {
    for col in 0..N {
        let mut piv = col;
        for row in col + 1..N {
            if d[(row, col)].abs() > d[(piv, col)].abs() {
                piv = row;
            }
        }
        if !(d[(piv, col)].abs() > T::zero()) {
            return None;
        }
        d.swap_rows(piv, col);
        b.swap_rows(piv, col);
        for row in col + 1..N {
            let factor = d[(row, col)] / d[(col, col)];
            for k in col..N {
                let v = d[(col, k)];
                d[(row, k)] -= factor * v;
            }
            for k in 0..N {
                let v = b[(col, k)];
                b[(row, k)] -= factor * v;
            }
        }
    }
    for col in (0..N).rev() {
        for k in 0..N {
            let mut s = b[(col, k)];
            for j in col + 1..N {
                s -= d[(col, j)] * b[(j, k)];
            }
            b[(col, k)] = s / d[(col, col)];
        }
    }
    Some(b)
}
