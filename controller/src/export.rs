//! The last QP of an MPC as plain numbers, for tools that write it out or hand it to another
//! solver (the plant's `--dump-qp`, the benches' reference solvers): one trait over the
//! heading, surge and coupled MPCs, whatever their sizes. The QP is the solver's form,
//! minimize 0.5 x'Hx + f'x subject to lb <= x <= ub and lbA <= A x <= ubA, with as many rows
//! of A as variables.

use crate::coupled::CoupledMpc;
use crate::mpc::IncrementalMpc;
use crate::real::Real;

/// An MPC whose last QP can be read out.
pub trait QpExport<T> {
    /// The number of variables n (A is n x n).
    fn variables(&self) -> usize;
    /// H, row-major, into `h` (n * n values).
    fn hessian(&self, h: &mut [T]);
    /// A, row-major, into `a` (n * n values).
    fn constraint_matrix(&self, a: &mut [T]);
    /// f (n values).
    fn linear_term(&self) -> &[T];
    /// lb, ub, lbA, ubA (n values each).
    fn bounds(&self, lb: &mut [T], ub: &mut [T], lba: &mut [T], uba: &mut [T]);
    /// The solution of the last step (n values).
    fn solution(&self) -> &[T];
}

/// Copies an n x n array into a row-major slice.
fn flatten<T: Copy, const N: usize>(m: &[[T; N]; N], out: &mut [T]) {
    for (row, dst) in m.iter().zip(out.chunks_mut(N)) {
        dst.copy_from_slice(row);
    }
}

/// Copies the four bound arrays out.
fn copy_bounds<T: Copy, const N: usize>(b: ([T; N], [T; N], [T; N], [T; N]), out: [&mut [T]; 4]) {
    let [lb, ub, lba, uba] = out;
    lb.copy_from_slice(&b.0);
    ub.copy_from_slice(&b.1);
    lba.copy_from_slice(&b.2);
    uba.copy_from_slice(&b.3);
}

impl<T: Real, const NS: usize, const NP: usize, const NU: usize> QpExport<T>
    for IncrementalMpc<T, NS, NP, NU>
{
    fn variables(&self) -> usize {
        NU
    }
    fn hessian(&self, h: &mut [T]) {
        let mut m = [[T::zero(); NU]; NU];
        self.hessian_into(&mut m);
        flatten(&m, h);
    }
    fn constraint_matrix(&self, a: &mut [T]) {
        let mut m = [[T::zero(); NU]; NU];
        self.constraint_matrix_into(&mut m);
        flatten(&m, a);
    }
    fn linear_term(&self) -> &[T] {
        IncrementalMpc::linear_term(self)
    }
    fn bounds(&self, lb: &mut [T], ub: &mut [T], lba: &mut [T], uba: &mut [T]) {
        copy_bounds(IncrementalMpc::bounds(self), [lb, ub, lba, uba]);
    }
    fn solution(&self) -> &[T] {
        self.plan()
    }
}

impl<T: Real, const NP: usize, const NU: usize, const NPU: usize, const NUU: usize, const NC: usize>
    QpExport<T> for CoupledMpc<T, NP, NU, NPU, NUU, NC>
{
    fn variables(&self) -> usize {
        NC
    }
    fn hessian(&self, h: &mut [T]) {
        let mut m = [[T::zero(); NC]; NC];
        self.hessian_into(&mut m);
        flatten(&m, h);
    }
    fn constraint_matrix(&self, a: &mut [T]) {
        let mut m = [[T::zero(); NC]; NC];
        self.constraint_matrix_into(&mut m);
        flatten(&m, a);
    }
    fn linear_term(&self) -> &[T] {
        CoupledMpc::linear_term(self)
    }
    fn bounds(&self, lb: &mut [T], ub: &mut [T], lba: &mut [T], uba: &mut [T]) {
        copy_bounds(CoupledMpc::bounds(self), [lb, ub, lba, uba]);
    }
    fn solution(&self) -> &[T] {
        self.plan()
    }
}
