//! The LDL' factor of the Gram matrix G_W of the working set's rows (unit lower L in
//! `ldl_l`, diagonal D in `ldl_d`): extended by one row when a member is added, updated by a
//! rank one when one is removed, and the solves with it, G_W lambda* = -d_W among them.
//! The Gram matrix depends on H and A only, so the factor survives a change of f and bounds.

use super::linalg::dot;
use super::{ActiveSetQp, ConstraintId};
use crate::real::Real;

impl<T: Real, const N: usize, const M: usize> ActiveSetQp<T, N, M> {
    /// The new row of the LDL' factor for constraint (id, sign) against the working set:
    /// g_k = a_k . a_j (signed), y = L^-1 g in `tmp_g`, r = D^-1 y in `tmp_p`; the row is
    /// appended to the factor (the caller records the member) if its pivot
    /// gamma - y' D^-1 y shows it independent of the set. Returns whether it was.
    #[inline(always)]
    pub(super) fn ldl_append(&mut self, id: ConstraintId, sign: i8) -> bool {
        let n = self.nw;
        let mut row = [T::zero(); N];
        self.row_into(id, &mut row);
        let sj = T::of(sign as f64);
        let gamma = dot(&row, &row);
        for k in 0..n {
            self.tmp_g[k] = sj * T::of(self.w_sign[k] as f64) * self.row_dot(self.w_id[k], &row);
        }
        let mut pivot = gamma;
        for i in 0..n {
            let (done, rest) = self.tmp_g.split_at_mut(i);
            rest[0] -= dot(&self.ldl_l[i][..i], done);
        }
        for i in 0..n {
            let r = self.tmp_g[i] / self.ldl_d[i];
            pivot -= r * self.tmp_g[i];
            self.tmp_p[i] = r;
        }
        if !(n < N && pivot > self.settings.pivot_tol * gamma) {
            return false;
        }
        for k in 0..n {
            self.ldl_l[n][k] = self.tmp_p[k];
        }
        self.ldl_l[n][n] = T::one();
        self.ldl_d[n] = pivot;
        self.fwd_len = self.fwd_len.min(n);
        true
    }

    /// After [`ldl_append`](Self::ldl_append) found the row of a_j dependent on the working
    /// set: a_j = sum p_k a_k with p = L^-T r, into `tmp_p` (which holds r).
    #[inline(always)]
    pub(super) fn ldl_dependence(&mut self) {
        ldl_back_solve(&self.ldl_l, self.nw, &mut self.tmp_p);
    }

    /// Removes row and column p from the factor of the working set (of `nw` members, which
    /// the caller then updates): a rank-one update of the trailing block (Gill, Golub, Murray,
    /// Saunders, method C1), then the row and column are dropped.
    #[inline(always)]
    pub(super) fn ldl_remove(&mut self, p: usize) {
        let n = self.nw;
        // Trailing block update with w = L[p+1.., p], alpha = D[p].
        let mut alpha = self.ldl_d[p];
        let mut w = [T::zero(); N];
        for i in p + 1..n {
            w[i] = self.ldl_l[i][p];
        }
        for j in p + 1..n {
            let pj = w[j];
            let dj = self.ldl_d[j] + alpha * pj * pj;
            let beta = pj * alpha / dj;
            alpha = self.ldl_d[j] * alpha / dj;
            self.ldl_d[j] = dj;
            for i in j + 1..n {
                w[i] -= pj * self.ldl_l[i][j];
                self.ldl_l[i][j] += beta * w[i];
            }
        }
        // Drop row and column p.
        for i in p + 1..n {
            for j in 0..p {
                self.ldl_l[i - 1][j] = self.ldl_l[i][j];
            }
            for j in p + 1..=i {
                self.ldl_l[i - 1][j - 1] = self.ldl_l[i][j];
            }
            self.ldl_d[i - 1] = self.ldl_d[i];
        }
        self.fwd_len = self.fwd_len.min(p);
    }

    /// Rebuilds the factor of the working set from its rows, member by member in the
    /// working set's order (one that became dependent on those before it leaves), with
    /// every multiplier 0: the restart after a sequence of updates whose rounding spoiled
    /// the factor or the multipliers (see `certified_infeasible`). Any multipliers >= 0 are
    /// dual feasible, so the method may go on from there. Returns the members re-appended
    /// (each a factor update, counted as a working-set change).
    #[inline(never)]
    pub(super) fn refactor(&mut self) -> u16 {
        let (n, ids, signs, rhs) = (self.nw, self.w_id, self.w_sign, self.w_rhs);
        self.nw = 0;
        self.fwd_len = 0;
        for k in 0..n {
            if self.try_append(ids[k], signs[k], T::zero()) {
                self.w_rhs[self.nw - 1] = rhs[k];
            }
        }
        self.clear_skips();
        n as u16
    }

    /// Solves G_W y = b in place with the LDL' factor of the working set's Gram matrix.
    pub(super) fn ldl_solve(&self, b: &mut [T; N]) {
        let n = self.nw;
        for i in 0..n {
            let (done, rest) = b.split_at_mut(i);
            rest[0] -= dot(&self.ldl_l[i][..i], done);
        }
        for i in 0..n {
            b[i] /= self.ldl_d[i];
        }
        ldl_back_solve(&self.ldl_l, n, b);
    }

    /// Solves G_W lambda* = -d_W. The forward substitution is extended from the entries
    /// still valid (`fwd`), the same operations in the same order as a full one: after an
    /// added constraint it costs one row, which takes the longest dependent chain of an
    /// iteration off it (each row of a forward substitution waits on the one before).
    pub(super) fn solve_lambda_star(&mut self) {
        let n = self.nw;
        for i in self.fwd_len.min(n)..n {
            self.fwd[i] = -self.w_rhs[i] - dot(&self.ldl_l[i][..i], &self.fwd[..i]);
        }
        self.fwd_len = n;
        let mut b = [T::zero(); N];
        for i in 0..n {
            b[i] = self.fwd[i] / self.ldl_d[i];
        }
        ldl_back_solve(&self.ldl_l, n, &mut b);
        self.lam_star = b;
    }
}

/// Solves L' y = b in place for the unit lower triangular L of the leading n x n block,
/// by columns of L' (rows of L, contiguous; the updates of a column vectorize).
#[inline]
fn ldl_back_solve<T: Real, const N: usize>(l: &[[T; N]; N], n: usize, b: &mut [T; N]) {
    for k in (0..n).rev() {
        let bk = b[k];
        for (bi, lk) in b[..k].iter_mut().zip(l[k][..k].iter()) {
            *bi -= *lk * bk;
        }
    }
}
