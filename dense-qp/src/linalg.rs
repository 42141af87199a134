//! The dot product, and the products with R^-1 and R^-T over contiguous memory (R^-1 keeps
//! its transpose in its lower triangle, see `rinv`).

use super::ActiveSetQp;
use crate::real::Real;

impl<T: Real, const N: usize, const M: usize> ActiveSetQp<T, N, M> {
    /// R^-1 w, as the sum of w_j times column j of R^-1. Entry i sums its
    /// terms j = i..N in ascending order, as the dot product of row i of R^-1 with w would.
    #[inline]
    pub(super) fn mul_rinv(&self, w: &[T; N]) -> [T; N] {
        let mut out = [T::zero(); N];
        for j in 0..N {
            let wj = w[j];
            // Column j of R^-1: rows 0..=j, stored as row j's lower part.
            for (o, c) in out[..=j].iter_mut().zip(self.setup.rinv[j][..=j].iter()) {
                *o += *c * wj;
            }
        }
        out
    }

    /// R^-T (c f), c = f_scale (a power of two: c f is exact). `(R^-T f)_j =
    /// sum_{i <= j} rinv[i][j] f_i`, accumulated row by row of R^-1 (contiguous); each sum
    /// is formed in the same order as a dot product.
    #[inline(always)]
    pub(super) fn mul_rinv_t(&self, f: &[T; N], c: T, t: &mut [T; N]) {
        for i in 0..N {
            let fi = f[i] * c;
            for (tj, rij) in t[i..].iter_mut().zip(self.setup.rinv[i][i..].iter()) {
                *tj += *rij * fi;
            }
        }
    }
}

/// The dot product of two slices (to the shorter length) in four partial sums: four
/// independent chains of additions pipeline (and vectorize) where one chain waits on each
/// addition's latency. Differs from the left-to-right sum by rounding only.
// `as_chunks` (clippy's suggestion from 1.100 on) compiles to code that costs the speed-step
// tick 6.8 % more instructions (the gate in benches/instructions.json caught it).
#[allow(unknown_lints, clippy::chunks_exact_to_as_chunks)]
#[inline(always)]
pub(super) fn dot<T: Real>(a: &[T], b: &[T]) -> T {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut ca = a.chunks_exact(4);
    let mut cb = b.chunks_exact(4);
    let (mut s0, mut s1, mut s2, mut s3) = (T::zero(), T::zero(), T::zero(), T::zero());
    for (x, y) in (&mut ca).zip(&mut cb) {
        s0 += x[0] * y[0];
        s1 += x[1] * y[1];
        s2 += x[2] * y[2];
        s3 += x[3] * y[3];
    }
    for (x, y) in ca.remainder().iter().zip(cb.remainder().iter()) {
        s0 += *x * *y;
    }
    (s0 + s1) + (s2 + s3)
}
