//! What is done once per Hessian: the factor R of H = R'R, R^-1 (with its transpose), the
//! normalized constraint rows in u-space and their scales, and for cumulative-sum rows the
//! x-space directions H^-1 c_i. They live in a [`QpSetup`] of their own, so that one can be
//! built beside the one in use, a stage per tick, and swapped in
//! ([`ActiveSetQp::adopt_setup_warm`]): how a change of operating point keeps its work off
//! one tick.

use super::linalg::dot;
use super::{ActiveSetQp, QpStatus, RowStructure, SetupError};
use crate::real::Real;

/// The data a solver derives from H and the row structure, once per Hessian: the factor R
/// of H = R'R, R^-1, the normalized rows in u-space and their scales, and the x-space
/// directions of cumulative-sum rows.
///
/// [`ActiveSetQp::setup`] and its variants build it in place. A second one, built
/// beside the solver's ([`begin_cumulative`](Self::begin_cumulative), then
/// [`advance`](Self::advance) a stage at a time) and handed to
/// [`ActiveSetQp::adopt_setup_warm`], moves that work off the tick that switches to it.
#[derive(Clone, Debug)]
pub struct QpSetup<T, const N: usize, const M: usize> {
    /// The stages done, [`SetupStage::Done`] once the data is complete and checked.
    pub(super) stage: SetupStage,
    pub(super) structure: RowStructure,
    /// The Cholesky factor R of H = R'R, upper triangular.
    pub(super) r: [[T; N]; N],
    /// R^-1 (upper triangular) with its transpose in the lower triangle: row i holds column
    /// i of R^-1 in 0..=i and row i of R^-1 in i..N. Both are needed contiguous: the rows are
    /// the bound constraints in u-space, and R^-1 w is formed as a sum of columns (axpy
    /// form, which vectorizes) instead of dot products over strided columns.
    pub(super) rinv: [[T; N]; N],
    /// Rows of A R^-1, normalized to unit length.
    pub(super) mrow: [[T; N]; M],
    /// For cumulative-sum rows: row i holds H^-1 c_i, c_i = (1, .., 1, 0, ..) with i + 1
    /// ones (not normalized), i = 0..N. Constraint k's direction in x-space, R^-1 a_k', is
    /// then one of these rows (general row i) or the difference of two (bound j:
    /// H^-1 e_j = H^-1 c_j - H^-1 c_{j-1}), so x = x_unc + R^-1 u is a sum of at most
    /// 2 |W| rows, without the triangular product with R^-1 per iteration.
    pub(super) xdir: [[T; N]; N],
    /// 1 / |row i of R^-1|: the scale of bound i.
    pub(super) bound_scale: [T; N],
    /// 1 / |A_i R^-1|: the scale of row i (0 for an all-zero row).
    pub(super) row_scale: [T; M],
    /// The power of two the problem is scaled by inside the solver: R is the factor of
    /// f_scale H, and a solve multiplies f by it (exactly, a power of two), so that the
    /// tolerances, written for data of unit scale, meet every problem at that scale; the
    /// multipliers are divided by it on the way out. 1 for a Hessian whose largest entry is
    /// within 1/4..2^40 (see `SCALE_ZONE`; the controller's MPCs: their bits are those of
    /// the unscaled solver), else the power of four (of two for a given factor) that brings
    /// it to about 1.
    pub(super) f_scale: T,
}

/// Largest entries of H within 1/4..2^ZONE (of a factor R, 1/2..2^(ZONE/2)) are not
/// rescaled (see `f_scale`). Why one-sided: the iteration's tolerances are absolute in
/// u-space, whose magnitudes go as sqrt|H|; for a large H they are relatively tighter than
/// at unit scale (the solution as accurate or more), for a small one looser (at |H| =
/// 1e-11 a semidefinite problem's multipliers came out wrong by 1e-6 of the data's scale).
const SCALE_ZONE: i32 = 40;

/// The power of `base` (2 or 4) that brings `s` > 0 into [1 / base, 1), or `None` if that
/// power is not a finite normal number of T (a scale beyond the solver's range). Exact:
/// a product with a power of two rounds nothing.
fn power_toward_one<T: Real>(s: T, base: T) -> Option<T> {
    let (mut v, mut c) = (s, T::one());
    let big = T::of(4294967296.0); // 2^32, a power of 4
    let inv_big = T::one() / big;
    let inv_base = T::one() / base;
    while v >= big {
        v *= inv_big;
        c *= inv_big;
    }
    while v < inv_big {
        v *= big;
        c *= big;
    }
    while v >= T::one() {
        v *= inv_base;
        c *= inv_base;
    }
    while v < inv_base {
        v *= base;
        c *= base;
    }
    (c.is_finite() && c > T::zero()).then_some(c)
}

/// Whether `s` is within `lo`..2^zone.
fn in_zone<T: Real>(s: T, lo: f64, zone: i32) -> bool {
    s <= T::of((1u64 << zone) as f64) && s >= T::of(lo)
}

/// How far a [`QpSetup`] is built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SetupStage {
    /// Nothing usable: the factor R is being written (or nothing was set up yet).
    Factor,
    /// R checked, R^-1 and the bound scales computed.
    Inverted,
    /// Complete: the solver can use it.
    Done,
    /// The factor was refused (not finite, or a diagonal entry not positive).
    Failed(QpStatus),
}

impl<T: Real, const N: usize, const M: usize> Default for QpSetup<T, N, M> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Real, const N: usize, const M: usize> QpSetup<T, N, M> {
    /// Calls of [`advance`](Self::advance) a cumulative-sum build takes once its factor is
    /// written.
    pub const STAGES: usize = 2;

    /// Empty (not usable until built).
    pub fn new() -> Self {
        let z = T::zero();
        QpSetup {
            stage: SetupStage::Factor,
            structure: RowStructure::Dense,
            r: [[z; N]; N],
            rinv: [[z; N]; N],
            mrow: [[z; N]; M],
            xdir: [[z; N]; N],
            bound_scale: [z; N],
            row_scale: [z; M],
            f_scale: T::one(),
        }
    }

    /// Starts a build for cumulative-sum rows ([`RowStructure::CumulativeSum`], M <= N
    /// required): returns the factor R, zeroed, for the caller to write (its upper triangle;
    /// the lower is ignored), possibly over several calls to this method's result before
    /// the first [`advance`](Self::advance).
    pub fn begin_cumulative(&mut self) -> &mut [[T; N]; N] {
        self.stage = if M > N {
            SetupStage::Failed(QpStatus::InvalidInput)
        } else {
            SetupStage::Factor
        };
        self.structure = RowStructure::CumulativeSum;
        self.f_scale = T::one();
        for row in self.r.iter_mut() {
            *row = [T::zero(); N];
        }
        &mut self.r
    }

    /// The factor being written since [`begin_cumulative`](Self::begin_cumulative) (for a
    /// caller that writes it over several ticks).
    pub fn factor_mut(&mut self) -> &mut [[T; N]; N] {
        &mut self.r
    }

    /// Runs the next stage of a cumulative-sum build (each about N^3/6 multiply-adds: R^-1
    /// and the scales; then the rows, H^-1 c_i and the normalization). `Ok(true)` once the
    /// setup is complete, `Err` if the factor was refused.
    pub fn advance(&mut self) -> Result<bool, QpStatus> {
        match self.stage {
            SetupStage::Factor => {
                if let Err(status) = self.check_factor().and_then(|_| self.scale_factor()) {
                    self.stage = SetupStage::Failed(status);
                    return Err(status);
                }
                self.invert_factor();
                self.scale_bounds();
                self.stage = SetupStage::Inverted;
                Ok(false)
            }
            SetupStage::Inverted => {
                // Cumulative-sum rows are prefix sums of the rows of R^-1 (O(N^2), the same
                // additions in the same order as the products with A).
                self.cumulative_rows();
                self.x_directions();
                self.normalize_rows();
                self.stage = SetupStage::Done;
                Ok(true)
            }
            SetupStage::Done => Ok(true),
            SetupStage::Failed(status) => Err(status),
        }
    }

    /// How far the build is.
    pub fn stage(&self) -> SetupStage {
        self.stage
    }

    /// From the factor R: checks, R^-1 and the normalized rows of `a` (dense) or of the
    /// cumulative sums, in one go.
    #[inline(always)]
    fn finish(&mut self, a: &[[T; N]; M]) -> QpStatus {
        if self.structure == RowStructure::CumulativeSum && M > N {
            self.stage = SetupStage::Failed(QpStatus::InvalidInput);
            return QpStatus::InvalidInput;
        }
        if let Err(status) = self.check_factor().and_then(|_| self.scale_factor()) {
            self.stage = SetupStage::Failed(status);
            return status;
        }
        self.invert_factor();
        self.scale_bounds();
        match self.structure {
            RowStructure::CumulativeSum => {
                self.cumulative_rows();
                self.x_directions();
            }
            RowStructure::Dense => self.dense_rows(a),
        }
        self.normalize_rows();
        self.stage = SetupStage::Done;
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

    /// A factor whose largest diagonal entry is outside 1/2..2^20 is brought to about 1
    /// by a power of two c (exact), and f_scale takes c^2: the solver then meets every
    /// problem at unit scale (scaling H and f together by any factor leaves the answer as
    /// it was). The diagonal (R_00 = sqrt(H_00), and R_ii <= sqrt(H_ii)) stands for the
    /// factor's scale: N entries read, not N^2, on the re-linearization tick.
    #[inline(always)]
    fn scale_factor(&mut self) -> Result<(), QpStatus> {
        let big = (0..N).fold(T::zero(), |m, i| m.max(self.r[i][i]));
        if in_zone(big, 0.5, SCALE_ZONE / 2) {
            return Ok(());
        }
        self.rescale_factor(big)
    }

    /// The rescaling of [`scale_factor`](Self::scale_factor), out of line (MPC factors do
    /// not take it).
    #[inline(never)]
    fn rescale_factor(&mut self, big: T) -> Result<(), QpStatus> {
        let Some(c) = power_toward_one(big, T::of(2.0)) else {
            return Err(QpStatus::InvalidInput);
        };
        for v in self.r.iter_mut().flatten() {
            *v *= c;
        }
        self.f_scale *= c * c;
        if !(self.f_scale.is_finite() && self.f_scale > T::zero()) {
            return Err(QpStatus::InvalidInput);
        }
        Ok(())
    }

    /// R^-1 into the upper triangle of `rinv`, its transpose into the lower.
    #[inline(always)]
    fn invert_factor(&mut self) {
        let r = &self.r;
        // R^-1 by back substitution, a row at a time from the last (upper triangular):
        // row i = (e_i - sum_{k > i} R[i][k] row k) / R[i][i], each row k an axpy over
        // contiguous memory. Entry (i, j) takes its terms k = i+1..=j in ascending order,
        // as the column-by-column substitution does: the same bits, in a form that
        // vectorizes (the column form's strided reads cost 3x the instructions).
        for i in (0..N).rev() {
            let (upper, lower) = self.rinv.split_at_mut(i + 1);
            let Some(row) = upper.last_mut() else {
                continue;
            };
            *row = [T::zero(); N];
            row[i] = T::one();
            for (k, done) in (i + 1..N).zip(lower.iter()) {
                let rik = r[i][k];
                for (o, x) in row[k..].iter_mut().zip(done[k..].iter()) {
                    *o -= rik * *x;
                }
            }
            let d = r[i][i];
            for o in row[i..].iter_mut() {
                *o /= d;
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

    /// Dense rows (not yet normalized): A R^-1, row i as the sum over k of A[i][k] times
    /// row k of R^-1 (axpy form over contiguous memory; entry j takes its terms k = 0..=j in
    /// ascending order, as the dot product with column j would), skipping the zeros of A:
    /// the general rows of a sparse problem (Maros-Meszaros QPCBOEI1: 384 variables, 351
    /// rows of a few nonzeros each) cost their nonzeros times N, not N^2 each.
    #[inline(always)]
    fn dense_rows(&mut self, a: &[[T; N]; M]) {
        for i in 0..M {
            let mut row = [T::zero(); N];
            for k in 0..N {
                let aik = a[i][k];
                if aik == T::zero() {
                    continue;
                }
                for (o, x) in row[k..].iter_mut().zip(self.rinv[k][k..].iter()) {
                    *o += aik * *x;
                }
            }
            self.mrow[i] = row;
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

impl<T: Real, const N: usize, const M: usize> ActiveSetQp<T, N, M> {
    /// Factors H and precomputes the normalized constraint rows. Done once per Hessian.
    /// With `RowStructure::CumulativeSum`, `a` is ignored (the rows are implied) and M <= N
    /// is required. Clears the working set.
    fn setup_status(&mut self, h: &[[T; N]; N], a: &[[T; N]; M], structure: RowStructure) -> QpStatus {
        self.begin_setup(structure);
        if structure == RowStructure::CumulativeSum && M > N {
            return QpStatus::InvalidInput;
        }
        if h.iter().flatten().any(|v| !v.is_finite()) {
            return QpStatus::InvalidInput;
        }
        // The scale of H, and the power of four that brings it to about 1 (see `f_scale`).
        let big = h.iter().flatten().fold(T::zero(), |m, v| m.max(v.abs()));
        let big = if big > T::zero() { big } else { T::one() };
        // Symmetric to within sqrt(eps) of its largest entry (a product formed in another
        // order differs by rounding); only the upper triangle is read, so a non-symmetric H
        // would be solved as another problem.
        let asym = T::EPS.sqrt() * big;
        for i in 0..N {
            for j in i + 1..N {
                if !((h[i][j] - h[j][i]).abs() <= asym) {
                    return QpStatus::InvalidInput;
                }
            }
        }
        let c = if in_zone(big, 0.25, SCALE_ZONE) {
            T::one()
        } else {
            match power_toward_one(big, T::of(4.0)) {
                Some(c) => c,
                None => return QpStatus::InvalidInput,
            }
        };
        let scale = big * c;
        self.h_size = scale;
        if let Err(status) = self.store_rows(a) {
            return status;
        }
        let r = match cholesky(h, c, T::zero()) {
            Some(r) => r,
            // Semidefinite or indefinite. Semidefinite to rounding if H + delta I factors,
            // delta = 64 N eps |H| (the backward error of the factorization): then
            // H + eps_prox |H| I is factored and solved by proximal-point iterations; if it
            // does not, an eigenvalue is below -delta, and H is refused.
            None if self.settings.eps_prox > T::zero() => {
                let delta = T::of(64.0 * N as f64) * T::EPS * scale;
                if cholesky(h, c, delta).is_none() {
                    return QpStatus::NonConvex;
                }
                let prox = self.settings.eps_prox * scale;
                match cholesky(h, c, prox) {
                    Some(r) => {
                        self.prox = prox;
                        r
                    }
                    None => return QpStatus::NonConvex,
                }
            }
            None => return QpStatus::NonConvex,
        };
        self.setup.r = r;
        self.setup.f_scale = c;
        let status = self.setup.finish(&self.a);
        // The factor may have been rescaled once more (by a power of two; see
        // `scale_factor`): the proximal weight and the Hessian's size are in its units.
        let more = self.setup.f_scale / c;
        self.prox *= more;
        self.h_size *= more;
        status
    }

    /// Like [`setup`](Self::setup), but given the upper-triangular Cholesky factor R of
    /// H = R'R directly. The MPCs build R from the square root of the Hessian by Givens
    /// rotations, which in f32 keeps the accuracy that forming H = Theta'Theta + rI and
    /// factoring it would lose (its condition number is the square of the factor's).
    fn setup_factored_status(
        &mut self,
        r: &[[T; N]; N],
        a: &[[T; N]; M],
        structure: RowStructure,
    ) -> QpStatus {
        self.begin_setup(structure);
        if let Err(status) = self.store_rows(a) {
            return status;
        }
        self.setup.r = *r;
        self.setup.finish(&self.a)
    }

    /// [`setup_factored`](Self::setup_factored) for cumulative-sum rows, with R written in
    /// place by `fill` (which gets a zeroed N x N matrix): no N x N temporary on the stack,
    /// which matters on a microcontroller whose stack is a few KiB.
    fn setup_factored_cumulative_status(&mut self, fill: impl FnOnce(&mut [[T; N]; N])) -> QpStatus {
        self.begin_setup(RowStructure::CumulativeSum);
        if M > N {
            return QpStatus::InvalidInput;
        }
        self.cumulative_a();
        fill(self.setup.begin_cumulative());
        self.setup.finish(&self.a)
    }

    /// [`setup_factored_cumulative`](Self::setup_factored_cumulative) that keeps the working
    /// set: the factor of its Gram matrix is rebuilt for the new rows (one row per member, in
    /// the old order; a member that became dependent on the ones before it is left out), and
    /// the multipliers start at zero (the old ones belong to the old rows' normalization).
    /// The first solve after a change of operating point then starts from the last tick's
    /// active set instead of the empty one; over the re-linearization ticks of the worst-case
    /// sweep (heading QP) that takes far fewer working-set changes in all than a start from
    /// the empty set, and fewer than keeping the old multipliers.
    fn setup_factored_cumulative_warm_status(&mut self, fill: impl FnOnce(&mut [[T; N]; N])) -> QpStatus {
        let kept = self.take_working_set();
        let status = self.setup_factored_cumulative_status(fill);
        if status == QpStatus::Optimal {
            self.reappend(kept);
        }
        status
    }

    /// Switches to `next`, a complete cumulative-sum setup built beside this one
    /// ([`QpSetup::begin_cumulative`], [`QpSetup::advance`]), keeping the working set as
    /// [`setup_factored_cumulative_warm`](Self::setup_factored_cumulative_warm) does; the
    /// one in use until now is left in `next` (as it was: adopting it back restores it). The
    /// same bits as that call with next's
    /// factor, at the cost of a swap and the members' re-appending instead of the setup's
    /// O(N^3). An incomplete or refused `next` is not adopted: the solver is left as it was
    /// and the status says why ([`QpStatus::NotSetUp`] for an unfinished build).
    fn adopt_setup_warm_status(&mut self, next: &mut QpSetup<T, N, M>) -> QpStatus {
        match next.stage {
            SetupStage::Done if next.structure == RowStructure::CumulativeSum => {}
            SetupStage::Failed(status) => return status,
            _ => return QpStatus::NotSetUp,
        }
        let kept = self.take_working_set();
        self.ray = false;
        self.last = QpStatus::NotSetUp;
        core::mem::swap(&mut self.setup, next);
        self.nw = 0;
        self.cumulative_a();
        self.reappend(kept);
        QpStatus::Optimal
    }

    /// Factors H and precomputes the normalized constraint rows. Done once per Hessian.
    /// With `RowStructure::CumulativeSum`, `a` is ignored (the rows are implied) and M <= N
    /// is required. Clears the working set. A refused H or `a` is a [`SetupError`]; the
    /// solver is then not set up (a solve returns [`QpStatus::NotSetUp`]).
    #[inline]
    pub fn setup(
        &mut self,
        h: &[[T; N]; N],
        a: &[[T; N]; M],
        structure: RowStructure,
    ) -> Result<(), SetupError> {
        SetupError::of(self.setup_status(h, a, structure))
    }

    /// Like [`setup`](Self::setup), but given the upper-triangular Cholesky factor R of
    /// H = R'R directly. The MPCs build R from the square root of the Hessian by Givens
    /// rotations, which in f32 keeps the accuracy that forming H = Theta'Theta + rI and
    /// factoring it would lose (its condition number is the square of the factor's).
    #[inline]
    pub fn setup_factored(
        &mut self,
        r: &[[T; N]; N],
        a: &[[T; N]; M],
        structure: RowStructure,
    ) -> Result<(), SetupError> {
        SetupError::of(self.setup_factored_status(r, a, structure))
    }

    /// [`setup_factored`](Self::setup_factored) for cumulative-sum rows, R written in place
    /// by `fill` (no N x N temporary on the stack).
    #[inline]
    pub fn setup_factored_cumulative(
        &mut self,
        fill: impl FnOnce(&mut [[T; N]; N]),
    ) -> Result<(), SetupError> {
        SetupError::of(self.setup_factored_cumulative_status(fill))
    }

    /// [`setup_factored_cumulative`](Self::setup_factored_cumulative) that keeps the working
    /// set: the factor of its Gram matrix is rebuilt for the new rows (one row per member, in
    /// the old order; a member that became dependent on the ones before it is left out), and
    /// the multipliers start at zero. The first solve after a change of operating point then
    /// starts from the last tick's active set instead of the empty one.
    #[inline]
    pub fn setup_factored_cumulative_warm(
        &mut self,
        fill: impl FnOnce(&mut [[T; N]; N]),
    ) -> Result<(), SetupError> {
        SetupError::of(self.setup_factored_cumulative_warm_status(fill))
    }

    /// Switches to `next`, a complete cumulative-sum setup built beside this one, keeping
    /// the working set as [`setup_factored_cumulative_warm`](Self::setup_factored_cumulative_warm)
    /// does, at the cost of a swap and the members' re-appending instead of the setup's
    /// O(N^3); the one in use until now is left in `next`. An unfinished `next` is
    /// [`SetupError::Unfinished`], a refused one its error, and the solver stays as it was.
    #[inline]
    pub fn adopt_setup_warm(&mut self, next: &mut QpSetup<T, N, M>) -> Result<(), SetupError> {
        SetupError::of(self.adopt_setup_warm_status(next))
    }

    /// The working set (size, ids, signs), as it was before a re-setup clears it.
    fn take_working_set(&self) -> (usize, [super::ConstraintId; N], [i8; N]) {
        (self.nw, self.w_id, self.w_sign)
    }

    /// Re-appends the members of an earlier working set to a new setup's factor.
    /// Re-appending a member costs what a working-set change does: at most the budget of
    /// them (the first taken in; a solve adds back any other it needs), and they count
    /// against the next solve's budget, so the re-linearization tick's factor updates
    /// stay within it too.
    fn reappend(&mut self, (n, ids, signs): (usize, [super::ConstraintId; N], [i8; N])) {
        let keep = n.min(usize::from(self.settings.max_iter));
        for k in 0..keep {
            self.try_append(ids[k], signs[k], T::zero());
        }
        self.charged = keep as u16;
        self.fwd_len = 0;
    }

    /// A new setup starts: not ready, no working set, nothing charged to the next solve.
    fn begin_setup(&mut self, structure: RowStructure) {
        self.prox = T::zero();
        self.h_size = T::one();
        self.ray = false;
        self.last = QpStatus::NotSetUp;
        self.setup.f_scale = T::one();
        self.setup.stage = SetupStage::Factor;
        self.nw = 0;
        self.charged = 0;
        self.setup.structure = structure;
    }

    /// Copies (or, for cumulative sums, generates) the general rows.
    fn store_rows(&mut self, a: &[[T; N]; M]) -> Result<(), QpStatus> {
        if self.setup.structure == RowStructure::CumulativeSum {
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
}

/// Cholesky c H + shift I = R'R (upper R; the upper triangle of H is used; c a power of
/// four, exact); `None` if that is not positive definite.
#[inline(always)]
fn cholesky<T: Real, const N: usize>(h: &[[T; N]; N], c: T, shift: T) -> Option<[[T; N]; N]> {
    let mut r = [[T::zero(); N]; N];
    for j in 0..N {
        let hjj = h[j][j] * c;
        let mut s = hjj + shift;
        for k in 0..j {
            s -= r[k][j] * r[k][j];
        }
        // A pivot at or below the rounding level of the diagonal: not positive definite.
        if !(s > T::EPS * hjj.abs()) {
            return None;
        }
        let rjj = s.sqrt();
        r[j][j] = rjj;
        for i in j + 1..N {
            let mut s = h[j][i] * c;
            for k in 0..j {
                s -= r[k][j] * r[k][i];
            }
            r[j][i] = s / rjj;
        }
    }
    Some(r)
}
