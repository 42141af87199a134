//! The constraint rows in u-space: constraint k is the normalized row a_k (a row of R^-1 for
//! a bound, of A R^-1 for a general row) with right-hand side d_k, a_k u <= d_k.

use super::linalg::dot;
use super::{ActiveSetQp, ConstraintId, RowStructure};
use crate::real::Real;

impl<T: Real, const N: usize, const M: usize> ActiveSetQp<T, N, M> {
    /// A x for general row i at the current primal iterate.
    #[inline]
    pub(super) fn row_value(&self, i: usize, x: &[T; N]) -> T {
        match self.setup.structure {
            RowStructure::CumulativeSum => x[..=i].iter().fold(T::zero(), |s, v| s + *v),
            RowStructure::Dense => self.a[i]
                .iter()
                .zip(x.iter())
                .fold(T::zero(), |s, (a, v)| s + *a * *v),
        }
    }

    /// The normalized right-hand side d of constraint `id` on side `sign` (a_i u <= d_i).
    pub(super) fn rhs(&self, id: ConstraintId, sign: i8) -> T {
        let id = id as usize;
        let (value, lo, hi, scale) = if id < N {
            (
                self.x_unc[id],
                self.lb[id],
                self.ub[id],
                self.setup.bound_scale[id],
            )
        } else {
            let i = id - N;
            (
                self.row_value(i, &self.x_unc),
                self.lba[i],
                self.uba[i],
                self.setup.row_scale[i],
            )
        };
        if sign > 0 {
            (hi - value) * scale
        } else {
            -(lo - value) * scale
        }
    }

    /// Row a of constraint id (normalized, unsigned) dotted with a vector in u-space.
    #[inline]
    pub(super) fn row_dot(&self, id: ConstraintId, w: &[T; N]) -> T {
        let id = id as usize;
        if id < N {
            dot(&self.setup.rinv[id][id..], &w[id..]) * self.setup.bound_scale[id]
        } else {
            dot(&self.setup.mrow[id - N], w)
        }
    }

    /// Writes the normalized unsigned row of constraint id into `out`.
    pub(super) fn row_into(&self, id: ConstraintId, out: &mut [T; N]) {
        let id = id as usize;
        if id < N {
            for j in 0..N {
                out[j] = if j >= id {
                    self.setup.rinv[id][j] * self.setup.bound_scale[id]
                } else {
                    T::zero()
                };
            }
        } else {
            *out = self.setup.mrow[id - N];
        }
    }

    /// out -= c a for the normalized unsigned row a of constraint id, term by term as
    /// `row_into` followed by an axpy would compute it (a bound row is zero left of id).
    #[inline]
    pub(super) fn sub_row(&self, id: ConstraintId, c: T, out: &mut [T; N]) {
        let id = id as usize;
        if id < N {
            let scale = self.setup.bound_scale[id];
            for (o, r) in out[id..].iter_mut().zip(self.setup.rinv[id][id..].iter()) {
                *o -= c * (*r * scale);
            }
        } else {
            for (o, r) in out.iter_mut().zip(self.setup.mrow[id - N].iter()) {
                *o -= c * *r;
            }
        }
    }
}
