//! The checks a status passes before it is given: the KKT conditions of an `Optimal` point
//! and the certificate of an `Unbounded` direction.
//!
//! The iteration decides in u-space with absolute tolerances (`primal_tol`, `dual_tol`),
//! which is what makes it fast; these checks judge its answer in the caller's terms, with
//! tolerances relative to the data (`certify_tol`, 10 sqrt(eps)), so that no data, at any
//! scale, gets an `Optimal` for a point that is not one:
//! - primal: every finite side of every constraint met to `certify_tol` times the size of
//!   what it compares, 1 + |b| + sum_j |a_j x_j|: relative to the bound and the row's
//!   terms at x, component by component (a bound far from the rest, or a large component
//!   of x, loosens no other constraint's test), with an absolute floor of `certify_tol`
//!   in the units of x (which the scaling of H and f together leaves as they are: a bound
//!   at 0 met by a rounding-level x_i has nothing else to be relative to);
//! - the working set: an inequality member's multiplier not negative (beyond `certify_tol`
//!   times the largest) and its constraint active (complementarity), to the same relative
//!   tolerance;
//! - stationarity, in the metric of H^-1 that the method works in: e = R x + v - u
//!   (R^-T of H x + f + A' mu) small against the largest of |R x|, |v|, |u|. It holds by
//!   construction (x = x_unc + R^-1 u) up to the rounding of R^-1 against R, which is what
//!   it guards; the x-space form (R' e against |f| and |A'| |mu|) costs a second triangular
//!   product, 5,000 more instructions on the turn-onset tick of the instruction gate, and
//!   found nothing more in the ill-scaled property test (with no stationarity check at all
//!   it finds no wrong answer either: the other checks are the ones that fail).
//!
//! A failed check is a rebuilt factor and a resumed iteration, once; then
//! [`QpStatus::Inaccurate`](super::QpStatus::Inaccurate).

use super::linalg::dot;
use super::{ActiveSetQp, RowStructure};
use crate::real::Real;

/// Whether `value` meets [lo, hi] on each side to `tol` times the size of the comparison,
/// `size` (1 plus the value's terms) plus the side's own magnitude. Without branches: a
/// side at INFINITE_BOUND or beyond (or infinite) on its far side gives a violation far
/// below any tolerance, so it is absent without a test, and a NaN fails.
#[inline(always)]
fn within<T: Real>(value: T, lo: T, hi: T, size: T, tol: T) -> bool {
    (value - hi <= tol * (size + hi.abs())) & (lo - value <= tol * (size + lo.abs()))
}

/// What one pass over the constraints found: every violation within the iteration's
/// `primal_tol` (u-space, as `most_violated` judges one), and every constraint met
/// relative to its size, the working set's members active on their sides.
#[derive(Clone, Copy)]
struct Verdict {
    feasible: bool,
    certified: bool,
}

impl Verdict {
    /// Judges one constraint: `value` against [lo, hi], `size` its terms' magnitude (1 +
    /// sum |a_j x_j|), `scale` its u-space scale, `side` its member side (0: not a member).
    /// Branch-free, so that the passes compile to straight-line code. The u-space test only
    /// where it is asked for (the early exit's pass, `MEMBERS` false).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn judge<T: Real, const MEMBERS: bool>(
        &mut self,
        value: T,
        lo: T,
        hi: T,
        size: T,
        scale: T,
        side: i8,
        ptol: T,
        tol: T,
    ) {
        if !MEMBERS {
            let (up, down) = ((value - hi) * scale, (lo - value) * scale);
            self.feasible &= !(up > ptol) & !(down > ptol);
        }
        let (slack_hi, slack_lo) = (tol * (size + hi.abs()), tol * (size + lo.abs()));
        self.certified &= within(value, lo, hi, size, tol)
            & ((side <= 0) | (hi - value <= slack_hi))
            & ((side >= 0) | (value - lo <= slack_lo));
    }
}

impl<T: Real, const N: usize, const M: usize> ActiveSetQp<T, N, M> {
    /// One pass over every constraint at `x` (see [`Verdict`]); `MEMBERS` checks the
    /// working set's activity, from the side of each member in `bound_side` and `row_side`
    /// (0 elsewhere), instead of the u-space feasibility.
    #[inline(always)]
    fn pass<const MEMBERS: bool>(&self, x: &[T; N], bound_side: &[i8; N], row_side: &[i8; M]) -> Verdict {
        let (ptol, tol) = (self.settings.primal_tol, self.settings.certify_tol);
        let mut verdict = Verdict {
            feasible: true,
            certified: true,
        };
        let side = |s: i8| if MEMBERS { s } else { 0 };
        for i in 0..N {
            let size = T::one() + x[i].abs();
            let scale = self.setup.bound_scale[i];
            verdict.judge::<T, MEMBERS>(
                x[i],
                self.lb[i],
                self.ub[i],
                size,
                scale,
                side(bound_side[i]),
                ptol,
                tol,
            );
        }
        // Row i's value and size: a prefix sum for cumulative-sum rows (the loop is
        // unswitched on the structure, which does not change within it).
        let (mut acc, mut acc_size) = (T::zero(), T::one());
        for i in 0..M {
            let (value, size) = match self.setup.structure {
                RowStructure::CumulativeSum => {
                    acc += x[i];
                    acc_size += x[i].abs();
                    (acc, acc_size)
                }
                RowStructure::Dense => (0..N).fold((T::zero(), T::one()), |(v, size), j| {
                    let ax = self.a[i][j] * x[j];
                    (v + ax, size + ax.abs())
                }),
            };
            let scale = self.setup.row_scale[i];
            verdict.judge::<T, MEMBERS>(
                value,
                self.lba[i],
                self.uba[i],
                size,
                scale,
                side(row_side[i]),
                ptol,
                tol,
            );
        }
        verdict
    }

    /// The early exit's two tests of x = x_unc in one pass: feasible to the iteration's
    /// tolerance, and certified (see [`Verdict`]): `(feasible, certified)`.
    #[inline(never)]
    pub(super) fn unconstrained_checks(&self) -> (bool, bool) {
        let v = self.pass::<false>(&self.x_unc, &[0; N], &[0; M]);
        (v.feasible, v.certified)
    }

    /// The KKT check of an iterate the iteration found optimal (after its refinement):
    /// primal and the working set's activity in one pass, the members' signs,
    /// stationarity (see the module).
    #[inline(never)]
    pub(super) fn certified(&self) -> bool {
        let tol = self.settings.certify_tol;
        let (mut bound_side, mut row_side) = ([0i8; N], [0i8; M]);
        let lam_max = self.lam[..self.nw].iter().fold(T::zero(), |m, v| m.max(v.abs()));
        let mut signs = true;
        for k in 0..self.nw {
            let id = self.w_id[k] as usize;
            // An equality's multiplier is free in sign, and both its sides are its bound.
            let equality = self.is_equality(self.w_id[k]);
            signs &= equality | !(self.lam[k] < -tol * lam_max);
            let s = self.w_sign[k];
            if id < N {
                bound_side[id] = s;
            } else if let Some(r) = row_side.get_mut(id - N) {
                *r = s;
            }
        }
        if !(signs && self.pass::<true>(&self.x, &bound_side, &row_side).certified) {
            return false;
        }
        if self.nw == 0 {
            // x = x_unc: stationary by construction.
            return true;
        }
        // Stationarity in u-space, e = R x + v - u, with u as the refinement left it
        // (-sum lambda_k s_k a_k of the refined multipliers).
        let (mut worst, mut size) = (T::zero(), T::zero());
        for i in 0..N {
            let rx = dot(&self.setup.r[i][i..], &self.x[i..]);
            let e = (self.v[i] - self.u[i]) + rx;
            worst = worst.max(e.abs());
            size = size.max(rx.abs()).max(self.v[i].abs()).max(self.u[i].abs());
        }
        worst <= tol * size
    }

    /// The largest entry of |A'| |mu| (each multiplier times its row's entries, in
    /// absolute value, summed per variable) in the solver's scaling: the size of the
    /// constraints' terms in H x + f + A' mu.
    pub(super) fn multiplier_terms(&self) -> T {
        // Bounds' terms per variable, and for cumulative-sum rows each row's |mu| at its
        // last variable, summed from the end (row r has ones in 0..=r): O(N + |W|).
        let (mut terms, mut tail) = ([T::zero(); N], [T::zero(); N]);
        for k in 0..self.nw {
            let id = self.w_id[k] as usize;
            let mu = self.lam[k].abs();
            if id < N {
                terms[id] += mu * self.setup.bound_scale[id];
            } else {
                let row = id - N;
                let mu = mu * self.setup.row_scale.get(row).copied().unwrap_or(T::zero());
                match self.setup.structure {
                    RowStructure::CumulativeSum => tail[row.min(N - 1)] += mu,
                    RowStructure::Dense => {
                        for (t, a) in terms.iter_mut().zip(self.a[row].iter()) {
                            *t += mu * a.abs();
                        }
                    }
                }
            }
        }
        let (mut acc, mut size) = (T::zero(), T::zero());
        for i in (0..N).rev() {
            acc += tail[i];
            size = size.max(terms[i] + acc);
        }
        size
    }

    /// The dual ray of [`certified_infeasible`](ActiveSetQp::certified_infeasible) checked
    /// once more in the caller's terms: with y_k = p_k s_k scale_k for the members and
    /// s_j scale_j for the entering constraint j, the x-space rows combine to zero to the
    /// u-space test's own tolerance, |s_j scale_j c_j - sum y_k c_k|_inf within
    /// sqrt(pivot_tol) of sum |y_k| |c_k|_inf, and the bounds do not, sum y_k b_k -
    /// s_j scale_j b_j positive beyond the rounding of its terms (64 eps). Rows close in
    /// u-space need not be in x-space where the factor is ill-conditioned (a semidefinite
    /// H's proximal factor): the u-space test alone called 7 feasible problems of the
    /// ill-scaled property test's 10,000 compared with Clarabel infeasible.
    pub(super) fn farkas_in_x_space(&self, id: super::ConstraintId, sign: i8) -> bool {
        // (coefficient, constraint id, side) of every term, j's with its sign flipped.
        let scale_of = |id: usize| {
            if id < N {
                self.setup.bound_scale[id]
            } else {
                self.setup.row_scale[id - N]
            }
        };
        let bound_of = |id: usize, side: i8| match (id < N, side > 0) {
            (true, true) => self.ub[id],
            (true, false) => self.lb[id],
            (false, true) => self.uba[id - N],
            (false, false) => self.lba[id - N],
        };
        // w in one array; the size of its terms as one scalar, sum |y_k| max_c |c_k| (an
        // upper bound of the largest component's, which keeps the microcontroller's stack
        // bound under 8 KiB: a second N-array on this deepest path took it to 8,212 B).
        let mut w = [T::zero(); N];
        let (mut g, mut g_size, mut size_max) = (T::zero(), T::zero(), T::zero());
        let mut add = |y: T, id: usize, side: i8| {
            let b = bound_of(id, side);
            g += y * b;
            g_size += (y * b).abs();
            if id < N {
                w[id] += y;
                size_max += y.abs();
            } else {
                let row = id - N;
                let mut c_max = T::zero();
                for c in 0..N {
                    let a = match self.setup.structure {
                        RowStructure::CumulativeSum if c <= row => T::one(),
                        RowStructure::CumulativeSum => T::zero(),
                        RowStructure::Dense => self.a[row][c],
                    };
                    w[c] += y * a;
                    c_max = c_max.max(a.abs());
                }
                size_max += y.abs() * c_max;
            }
        };
        for k in 0..self.nw {
            let (idk, sk) = (self.w_id[k] as usize, self.w_sign[k]);
            add(self.tmp_p[k] * T::of(sk as f64) * scale_of(idk), idk, sk);
        }
        let id = id as usize;
        add(-T::of(sign as f64) * scale_of(id), id, sign);
        let w_max = w.iter().fold(T::zero(), |m, v| m.max(v.abs()));
        let rows_cancel = w_max <= self.settings.pivot_tol.sqrt() * size_max;
        // The rows' residual w moves the combination by w x at a point x: at the iterate's
        // magnitude (1 at least) that must not explain the inconsistency either.
        let x_size = self.x.iter().fold(T::one(), |m, v| m.max(v.abs()));
        rows_cancel && g > T::of(64.0) * T::EPS * g_size + T::of(N as f64) * w_max * x_size
    }

    /// Whether d (`prox_step`), the step the proximal-point iterations repeat, certifies the problem
    /// unbounded: H d = 0 (relative to |H| |d|), f'd < 0 (beyond rounding), and d within
    /// the recession cone (a component, or a row's A d, that moves toward a finite side
    /// is none). On success the direction, scaled to unit infinity norm, is kept for
    /// [`unbounded_direction`](ActiveSetQp::unbounded_direction).
    pub(super) fn certify_ray(
        &mut self,
        f: &[T; N],
        lb: &[T; N],
        ub: &[T; N],
        lba: &[T; M],
        uba: &[T; M],
    ) -> bool {
        let tol = self.settings.certify_tol;
        let inf = T::of(crate::INFINITE_BOUND);
        let d = &self.prox_step;
        let size = d.iter().fold(T::zero(), |m, v| m.max(v.abs()));
        if !(size > T::zero()) {
            return false;
        }
        let mut dn = [T::zero(); N];
        for i in 0..N {
            dn[i] = d[i] / size;
        }
        // H d from the factor of H + prox I: R'(R d) - prox d (in the solver's scaling).
        let mut rd = [T::zero(); N];
        for i in 0..N {
            rd[i] = dot(&self.setup.r[i][i..], &dn[i..]);
        }
        let mut hd_max = T::zero();
        for j in 0..N {
            let mut s = -self.prox * dn[j];
            for i in 0..=j {
                s += self.setup.r[i][j] * rd[i];
            }
            hd_max = hd_max.max(s.abs());
        }
        if !(hd_max <= tol * self.h_size) {
            return false;
        }
        let fd = dot(f, &dn);
        let f_size = f.iter().fold(T::zero(), |s, v| s + v.abs());
        if !(fd < -tol * f_size) {
            return false;
        }
        let recedes = |v: T, lo: T, hi: T| (v <= tol || hi >= inf) && (v >= -tol || lo <= -inf);
        for i in 0..N {
            if !recedes(dn[i], lb[i], ub[i]) {
                return false;
            }
        }
        for i in 0..M {
            let v = self.row_value(i, &dn);
            if !recedes(v, lba[i], uba[i]) {
                return false;
            }
        }
        self.tmp_g = dn;
        self.ray = true;
        true
    }
}
