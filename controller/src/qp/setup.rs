//! What is done once per Hessian: the factor R of H = R'R, R^-1 (with its transpose), the
//! normalized constraint rows in u-space and their scales, and for cumulative-sum rows the
//! x-space directions H^-1 c_i.

use super::linalg::dot;
use super::{ActiveSetQp, QpStatus, RowStructure};
use crate::real::Real;

impl<T: Real, const N: usize, const M: usize> ActiveSetQp<T, N, M> {
    /// Factors H and precomputes the normalized constraint rows. Done once per Hessian.
    /// With `RowStructure::CumulativeSum`, `a` is ignored (the rows are implied) and M <= N
    /// is required. Clears the working set.
    pub fn setup(&mut self, h: &[[T; N]; N], a: &[[T; N]; M], structure: RowStructure) -> QpStatus {
        self.begin_setup(structure);
        if structure == RowStructure::CumulativeSum && M > N {
            return QpStatus::InvalidInput;
        }
        if h.iter().flatten().any(|v| !v.is_finite()) {
            return QpStatus::InvalidInput;
        }
        if let Err(status) = self.store_rows(a) {
            return status;
        }
        let Some(r) = cholesky(h) else {
            return QpStatus::NonConvex;
        };
        self.r = r;
        self.setup_rows()
    }

    /// Like [`setup`](Self::setup), but given the upper-triangular Cholesky factor R of
    /// H = R'R directly. The MPCs build R from the square root of the Hessian by Givens
    /// rotations, which in f32 keeps the accuracy that forming H = Theta'Theta + rI and
    /// factoring it would lose (its condition number is the square of the factor's).
    pub fn setup_factored(&mut self, r: &[[T; N]; N], a: &[[T; N]; M], structure: RowStructure) -> QpStatus {
        self.begin_setup(structure);
        if let Err(status) = self.store_rows(a) {
            return status;
        }
        self.r = *r;
        self.setup_rows()
    }

    /// [`setup_factored`](Self::setup_factored) for cumulative-sum rows, with R written in
    /// place by `fill` (which gets a zeroed N x N matrix): no N x N temporary on the stack,
    /// which matters on a microcontroller whose stack is a few KiB.
    pub fn setup_factored_cumulative(&mut self, fill: impl FnOnce(&mut [[T; N]; N])) -> QpStatus {
        self.begin_setup(RowStructure::CumulativeSum);
        if M > N {
            return QpStatus::InvalidInput;
        }
        self.cumulative_a();
        for row in self.r.iter_mut() {
            *row = [T::zero(); N];
        }
        fill(&mut self.r);
        self.setup_rows()
    }

    /// [`setup_factored_cumulative`](Self::setup_factored_cumulative) that keeps the working
    /// set: the factor of its Gram matrix is rebuilt for the new rows (one row per member, in
    /// the old order; a member that became dependent on the ones before it is left out), and
    /// the multipliers start at zero (the old ones belong to the old rows' normalization).
    /// The first solve after a change of operating point then starts from the last tick's
    /// active set instead of the empty one; over the re-linearization ticks of the worst-case
    /// sweep (heading QP) that takes far fewer working-set changes in all than a start from
    /// the empty set, and fewer than keeping the old multipliers.
    pub fn setup_factored_cumulative_warm(&mut self, fill: impl FnOnce(&mut [[T; N]; N])) -> QpStatus {
        let (n, ids, signs) = (self.nw, self.w_id, self.w_sign);
        let status = self.setup_factored_cumulative(fill);
        if status != QpStatus::Optimal {
            return status;
        }
        // Re-appending a member costs what a working-set change does: at most the budget of
        // them (the first taken in; a solve adds back any other it needs), and they count
        // against the next solve's budget, so the re-linearization tick's factor updates
        // stay within it too.
        let keep = n.min(usize::from(self.settings.max_iter));
        for k in 0..keep {
            self.try_append(ids[k], signs[k], T::zero());
        }
        self.charged = keep as u16;
        self.fwd_len = 0;
        status
    }

    /// A new setup starts: not ready, no working set, nothing charged to the next solve.
    fn begin_setup(&mut self, structure: RowStructure) {
        self.ready = false;
        self.nw = 0;
        self.charged = 0;
        self.structure = structure;
    }

    /// Copies (or, for cumulative sums, generates) the general rows.
    fn store_rows(&mut self, a: &[[T; N]; M]) -> Result<(), QpStatus> {
        if self.structure == RowStructure::CumulativeSum {
            self.cumulative_a();
            return Ok(());
        }
        if a.iter().flatten().any(|v| !v.is_finite()) {
            return Err(QpStatus::InvalidInput);
        }
        self.a = *a;
        Ok(())
    }

    /// The cumulative-sum rows: row i has ones in columns 0..=i.
    fn cumulative_a(&mut self) {
        for (i, row) in self.a.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = if j <= i { T::one() } else { T::zero() };
            }
        }
    }

    /// From the factor R in self.r: checks, R^-1 and the normalized constraint rows.
    fn setup_rows(&mut self) -> QpStatus {
        if self.structure == RowStructure::CumulativeSum && M > N {
            return QpStatus::InvalidInput;
        }
        if let Err(status) = self.check_factor() {
            return status;
        }
        self.invert_factor();
        self.scale_bounds();
        // General rows: A R^-1, normalized. Cumulative-sum rows are prefix sums of the rows
        // of R^-1 (O(N^2), the same additions in the same order as the products with A).
        match self.structure {
            RowStructure::CumulativeSum => {
                self.cumulative_rows();
                self.x_directions();
            }
            RowStructure::Dense => self.dense_rows(),
        }
        self.normalize_rows();
        self.ready = true;
        QpStatus::Optimal
    }

    /// Zeroes the strict lower triangle of self.r and checks the factor: finite, with a
    /// positive diagonal.
    #[inline(always)]
    fn check_factor(&mut self) -> Result<(), QpStatus> {
        for i in 0..N {
            for j in 0..N {
                if j < i {
                    self.r[i][j] = T::zero();
                }
                if !self.r[i][j].is_finite() {
                    return Err(QpStatus::InvalidInput);
                }
            }
            if !(self.r[i][i] > T::zero()) {
                return Err(QpStatus::NonConvex);
            }
        }
        Ok(())
    }

    /// R^-1 into the upper triangle of `rinv`, its transpose into the lower.
    #[inline(always)]
    fn invert_factor(&mut self) {
        let r = &self.r;
        // R^-1 by back substitution, column by column (upper triangular).
        for j in 0..N {
            for i in (0..N).rev() {
                let mut s = if i == j { T::one() } else { T::zero() };
                if i > j {
                    self.rinv[i][j] = T::zero();
                    continue;
                }
                for k in i + 1..=j {
                    s -= r[i][k] * self.rinv[k][j];
                }
                self.rinv[i][j] = s / r[i][i];
            }
        }
        // The transpose into the lower triangle (the back substitution reads only the upper).
        for i in 0..N {
            for j in i + 1..N {
                self.rinv[j][i] = self.rinv[i][j];
            }
        }
    }

    /// Bound rows: row i of R^-1; their scales 1 / |row i|.
    #[inline(always)]
    fn scale_bounds(&mut self) {
        for i in 0..N {
            let n2: T = self.rinv[i][i..].iter().fold(T::zero(), |s, v| s + *v * *v);
            self.bound_scale[i] = T::one() / n2.sqrt();
        }
    }

    /// Cumulative-sum rows (not yet normalized): row i of A R^-1 is the sum of rows 0..=i of
    /// R^-1.
    #[inline(always)]
    fn cumulative_rows(&mut self) {
        let mut p = [T::zero(); N];
        for i in 0..M {
            for j in i..N {
                p[j] += self.rinv[i][j];
            }
            self.mrow[i] = p;
        }
    }

    /// The x-space directions H^-1 c_i of cumulative-sum rows (see `xdir`).
    #[inline(always)]
    fn x_directions(&mut self) {
        // H^-1 = R^-1 R^-T (its upper triangle from the rows of R^-1, n^3/6
        // multiply-adds, mirrored), then H^-1 c_i as prefix sums of its rows (H^-1
        // is symmetric): a third of the work of R^-1 (R^-T c_i) for every i, which
        // counts on a microcontroller's re-linearization tick.
        for i in 0..N {
            for j in i..N {
                let v = dot(&self.rinv[i][j..], &self.rinv[j][j..]);
                self.xdir[i][j] = v;
                self.xdir[j][i] = v;
            }
        }
        for i in 1..N {
            let (done, rest) = self.xdir.split_at_mut(i);
            if let (Some(prev), Some(row)) = (done.last(), rest.first_mut()) {
                for (r, q) in row.iter_mut().zip(prev.iter()) {
                    *r += *q;
                }
            }
        }
    }

    /// Dense rows (not yet normalized): A R^-1.
    #[inline(always)]
    fn dense_rows(&mut self) {
        for i in 0..M {
            for j in 0..N {
                let mut s = T::zero();
                for k in 0..=j {
                    s += self.a[i][k] * self.rinv[k][j];
                }
                self.mrow[i][j] = s;
            }
        }
    }

    /// Normalizes the general rows to unit length; their scales 1 / |A_i R^-1| (0 for an
    /// all-zero row).
    #[inline(always)]
    fn normalize_rows(&mut self) {
        for i in 0..M {
            let mut n2 = T::zero();
            for j in 0..N {
                let s = self.mrow[i][j];
                n2 += s * s;
            }
            let scale = if n2 > T::zero() {
                T::one() / n2.sqrt()
            } else {
                T::zero()
            };
            self.row_scale[i] = scale;
            for v in self.mrow[i].iter_mut() {
                *v *= scale;
            }
        }
    }
}

/// Cholesky H = R'R (upper R; the upper triangle of H is used); `None` if H is not positive
/// definite.
#[inline(always)]
fn cholesky<T: Real, const N: usize>(h: &[[T; N]; N]) -> Option<[[T; N]; N]> {
    let mut r = [[T::zero(); N]; N];
    for j in 0..N {
        let mut s = h[j][j];
        for k in 0..j {
            s -= r[k][j] * r[k][j];
        }
        // A pivot at or below the rounding level of the diagonal: not positive definite.
        if !(s > T::EPS * h[j][j].abs()) {
            return None;
        }
        let rjj = s.sqrt();
        r[j][j] = rjj;
        for i in j + 1..N {
            let mut s = h[j][i];
            for k in 0..j {
                s -= r[k][j] * r[k][i];
            }
            r[j][i] = s / rjj;
        }
    }
    Some(r)
}
