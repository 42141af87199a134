//! The primal iterate from the multipliers of the working set, x = x_unc + R^-1 u with
//! u = -sum lambda_k s_k a_k, and its iterative refinement on the KKT residuals.

use super::linalg::dot;
use super::{ActiveSetQp, RowStructure};
use crate::real::Real;

impl<T: Real, const N: usize, const M: usize> ActiveSetQp<T, N, M> {
    /// x = x_unc + R^-1 u with u = -sum lambda_k s_k a_k. For cumulative-sum rows as
    /// x_unc - sum_i beta_i H^-1 c_i (see `xdir`): one axpy per row of `xdir` that the
    /// working set touches, instead of the accumulation of u and a triangular product per
    /// iteration. u itself is formed only where it is needed, in
    /// [`refine_primal`](Self::refine_primal). (Not inlined, like
    /// `refine_primal`: the scratch vectors then live only during the call instead of in the
    /// frame of `solve`, which matters on a microcontroller.)
    #[inline(never)]
    pub(super) fn update_primal(&mut self) {
        match self.setup.structure {
            RowStructure::CumulativeSum => {
                let mut beta = [T::zero(); N];
                for k in 0..self.nw {
                    let id = self.w_id[k] as usize;
                    let c = self.lam[k] * T::of(self.w_sign[k] as f64);
                    if id < N {
                        let c = c * self.setup.bound_scale[id];
                        beta[id] += c;
                        if id > 0 {
                            beta[id - 1] -= c;
                        }
                    } else if let (Some(b), Some(scale)) =
                        (beta.get_mut(id - N), self.setup.row_scale.get(id - N))
                    {
                        *b += c * *scale;
                    }
                }
                self.x = self.x_unc;
                for (b, dir) in beta.iter().zip(self.setup.xdir.iter()) {
                    if *b != T::zero() {
                        for (x, d) in self.x.iter_mut().zip(dir.iter()) {
                            *x -= *b * *d;
                        }
                    }
                }
            }
            RowStructure::Dense => {
                let u = self.u_of_working_set();
                let s = self.mul_rinv(&u);
                for i in 0..N {
                    self.x[i] = self.x_unc[i] + s[i];
                }
            }
        }
    }

    /// u = -sum over the working set of lambda_k s_k a_k.
    fn u_of_working_set(&self) -> [T; N] {
        let mut u = [T::zero(); N];
        for k in 0..self.nw {
            let c = self.lam[k] * T::of(self.w_sign[k] as f64);
            self.sub_row(self.w_id[k], c, &mut u);
        }
        u
    }

    /// One step of iterative refinement of the KKT system of the working set (taken as
    /// active) at the iterate of [`update_primal`](Self::update_primal). When x_unc is far
    /// outside the feasible set, x is the small difference of two large vectors and carries
    /// an error of order eps |x_unc| |R^-1|, in the active constraints and in stationarity
    /// alike. The residuals, computed from x itself (R x + v - u and bound - A x), are
    /// accurate, and one correction solve with the factors at hand (the LDL' of the working
    /// set, R^-1) brings x to the accuracy the conditioning allows.
    #[inline(never)]
    pub(super) fn refine_primal(&mut self) {
        if self.nw == 0 {
            return;
        }
        // Stationarity residual in u-space, e = R x + v - u (zero in exact arithmetic).
        self.u = self.u_of_working_set();
        let mut e = [T::zero(); N];
        for i in 0..N {
            e[i] = (self.v[i] - self.u[i]) + dot(&self.setup.r[i][i..], &self.x[i..]);
        }
        // Right-hand side rho_k + a_k e, with rho_k = s_k scale_k (bound_k - A_k x) the
        // residual of active constraint k.
        let mut rhs = [T::zero(); N];
        for k in 0..self.nw {
            let id = self.w_id[k] as usize;
            let up = self.w_sign[k] > 0;
            let (value, bound, scale) = if id < N {
                (
                    self.x[id],
                    if up { self.ub[id] } else { self.lb[id] },
                    self.setup.bound_scale[id],
                )
            } else {
                let i = id - N;
                let b = if up { self.uba[i] } else { self.lba[i] };
                (self.row_value(i, &self.x), b, self.setup.row_scale[i])
            };
            let sign = T::of(self.w_sign[k] as f64);
            rhs[k] = sign * scale * (bound - value) + sign * self.row_dot(self.w_id[k], &e);
        }
        // alpha = G^-1 rhs; dw = sum alpha_k a_k - e; x += R^-1 dw, u += sum alpha_k a_k,
        // lambda -= alpha.
        self.ldl_solve(&mut rhs);
        let mut da = [T::zero(); N];
        for k in 0..self.nw {
            let c = rhs[k] * T::of(self.w_sign[k] as f64);
            self.sub_row(self.w_id[k], -c, &mut da);
            self.lam[k] -= rhs[k];
        }
        // e becomes dw = da - e (in place: this runs at the deepest point of a solve, and a
        // microcontroller's stack is small).
        for j in 0..N {
            e[j] = da[j] - e[j];
        }
        let s = self.mul_rinv(&e);
        for i in 0..N {
            self.x[i] += s[i];
            self.u[i] += da[i];
        }
    }
}
