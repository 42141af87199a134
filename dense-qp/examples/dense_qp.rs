//! The QP solver on its own, for an MPC of your own: a condensed double-integrator MPC
//! (position p, velocity v, input a, horizon 10), one solve per tick warm-started from the
//! last, as the controller runs its heading and surge QPs.
//!
//!     cargo run -p dense-qp --example dense_qp
//!
//! Sizes are compile-time constants (N variables, M general rows): `ActiveSetQp<f64, N, M>`
//! is one fixed-size value, no heap, no_std; on a microcontroller it lives in a `static`
//! (a `static` cell of your RTOS or a `cortex_m::singleton!`) or on the stack if it fits
//! (about 8 (4 N^2 + 2 M N) bytes in f64; here 5 KiB).

use dense_qp::{ActiveSetQp, QpData, QpSettings, RowStructure, Start};

/// Horizon: the inputs a_0..a_9 are the variables.
const N: usize = 10;
/// General rows: the predicted positions p_1..p_10 (each a linear function of the inputs).
const M: usize = 10;
const TS: f64 = 0.1;

fn main() {
    // p_{k+1} = p_0 + (k+1) Ts v_0 + sum_{j<=k} (k - j + 0.5) Ts^2 a_j: row k of A maps the
    // inputs to p_{k+1} less its free response.
    let mut a = [[0.0; N]; M];
    for (k, row) in a.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate().take(k + 1) {
            *v = (k - j) as f64 * TS * TS + 0.5 * TS * TS;
        }
    }
    // Cost: sum_k (p_{k+1} - r)^2 + 0.01 a_k^2, so H = 2 (A'A + 0.01 I), f = 2 A'(free - r).
    let mut h = [[0.0; N]; N];
    for i in 0..N {
        for j in 0..N {
            h[i][j] = 2.0 * (0..M).map(|k| a[k][i] * a[k][j]).sum::<f64>();
        }
        h[i][i] += 0.02;
    }
    // The defaults suit a QP of any origin; `QpSettings::mpc()` is what the controller's own
    // MPCs run with (budget 400).
    let mut qp = ActiveSetQp::<f64, N, M>::new(QpSettings::default());
    // Once per Hessian: the factor of H and the rows in the solver's metric.
    assert_eq!(qp.setup(&h, &a, RowStructure::Dense), Ok(()));

    let (mut p, mut v) = (0.0f64, 0.0f64);
    let target = 1.0;
    // |a| <= 2, positions within [-inf, 1.05] (an overshoot of at most 5 cm).
    let (lb, ub) = ([-2.0; N], [2.0; N]);
    for tick in 0..40 {
        let mut free = [0.0; M];
        for (k, fr) in free.iter_mut().enumerate() {
            *fr = p + (k + 1) as f64 * TS * v;
        }
        let mut f = [0.0; N];
        for (i, fi) in f.iter_mut().enumerate() {
            *fi = 2.0 * (0..M).map(|k| a[k][i] * (free[k] - target)).sum::<f64>();
        }
        // The rows bound p_{k+1} - free_k: shift the position limits by the free response.
        let lba = [f64::NEG_INFINITY; M];
        let mut uba = [0.0; M];
        for k in 0..M {
            uba[k] = 1.05 - free[k];
        }
        // Warm: from the last tick's working set and its factor.
        let info = qp.solve(
            &QpData {
                f: &f,
                lb: &lb,
                ub: &ub,
                lba: &lba,
                uba: &uba,
            },
            Start::Warm,
        );
        let Some(x) = qp.optimal_solution() else {
            // A status, never a panic: hold a safe input (here: brake).
            println!("tick {tick}: {:?}, braking", info.status);
            v *= 0.5;
            continue;
        };
        let u = x[0];
        p += TS * v + 0.5 * TS * TS * u;
        v += TS * u;
        if tick % 5 == 0 {
            println!(
                "tick {tick:2}: a = {u:+.3}  p = {p:.4}  v = {v:+.4}  ({} changes, {} active)",
                info.iterations, info.active
            );
        }
    }
    assert!(p <= 1.05 + 1e-9, "the position limit holds");
}
