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
