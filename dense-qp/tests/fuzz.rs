//! A fuzz test of `setup` and `solve` with shrinking (proptest): random Hessians (definite,
//! semidefinite, indefinite by a little, asymmetric), scales of H and f from 1e-200 to
//! 1e200, bounds of every kind (boxes, one-sided, free, equal, crossed, far, at and beyond
//! the infinite-bound magnitude, NaN), rows random, repeated or zero, budgets from 0 up,
//! and a warm solve after a cold one. The properties: nothing panics; a refused setup is
//! `NonConvex` or `InvalidInput` and leaves the solver not set up; an `Optimal` passes the
//! KKT oracle (tests/common/oracle.rs) on the data as given; an indefinite H is never
//! solved; an `Unbounded` direction is a ray. A failure is shrunk to a small case and
//! proptest records its seed in tests/fuzz.proptest-regressions, which is replayed first.
//!
//! Bounded in time for CI: `PROPTEST_CASES` cases (default 4,000, about a second).

// The shared oracle (common/oracle.rs) has helpers this file does not call.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord, dead_code)]

use dense_qp::{ActiveSetQp, QpData, QpInfo, QpSettings, QpStatus, RowStructure, SetupError, Start};
use proptest::prelude::*;

include!("common/oracle.rs");

const N: usize = 4;
const M: usize = 3;

/// An `Optimal` whose KKT residuals (relative) exceed this is wrong.
const WRONG: f64 = 1e-6;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Curvature {
    Definite,
    Semidefinite,
    /// Indefinite by this fraction of |H|.
    Indefinite(f64),
    /// H[0][1] off its mirror by this fraction of |H|.
    Asymmetric(f64),
}

fn curvature() -> impl Strategy<Value = Curvature> {
    prop_oneof![
        4 => Just(Curvature::Definite),
        3 => Just(Curvature::Semidefinite),
        2 => (-10.0f64..-3.0).prop_map(|e| Curvature::Indefinite(10f64.powf(e))),
        1 => (-4.0f64..0.0).prop_map(|e| Curvature::Asymmetric(10f64.powf(e))),
    ]
}

/// A side pair of one of the kinds a user writes.
fn sides() -> impl Strategy<Value = (f64, f64)> {
    let w = -1.0f64..1.0;
    prop_oneof![
        6 => (w.clone(), 0.01f64..3.0).prop_map(|(c, r)| (c - r, c + r)),
        2 => (w.clone(), 0.01f64..3.0).prop_map(|(c, r)| (f64::NEG_INFINITY, c + r)),
        2 => (w.clone(), 0.01f64..3.0).prop_map(|(c, r)| (c - r, f64::INFINITY)),
        1 => Just((f64::NEG_INFINITY, f64::INFINITY)),
        1 => w.clone().prop_map(|c| (c, c)),
        1 => (w.clone(), 0.01f64..1.0).prop_map(|(c, r)| (c + r, c - r)),
        1 => (12.0f64..40.0, w.clone()).prop_map(|(e, c)| (-(10f64.powf(e)), c)),
        1 => (12.0f64..40.0, w.clone()).prop_map(|(e, c)| (c, 10f64.powf(e))),
        1 => (3.0f64..9.0).prop_map(|e| (10f64.powf(e), f64::INFINITY)),
        1 => prop_oneof![Just((f64::NAN, 1.0)), Just((-1.0, f64::NAN))],
    ]
}

#[derive(Clone, Debug)]
struct Case {
    curvature: Curvature,
    b: [[f64; N]; N],
    rank: usize,
    scale: f64,
    f: [f64; N],
    a: [[f64; N]; M],
    bounds: [(f64, f64); N],
    rows: [(f64, f64); M],
    max_iter: u16,
}

fn case() -> impl Strategy<Value = Case> {
    (
        curvature(),
        prop::array::uniform4(prop::array::uniform4(-1.0f64..1.0)),
        1usize..=N,
        -200.0f64..200.0,
        prop::array::uniform4(-10.0f64..10.0),
        prop::array::uniform3(prop::array::uniform4(
            prop_oneof![3 => -1.0f64..1.0, 1 => Just(0.0)],
        )),
        prop::array::uniform4(sides()),
        prop::array::uniform3(sides()),
        prop_oneof![1 => Just(0u16), 1 => 1u16..8, 4 => Just(10_000u16)],
    )
        .prop_map(|(curvature, b, rank, e, f, a, bounds, rows, max_iter)| Case {
            curvature,
            b,
            rank,
            scale: 10f64.powf(e),
            f,
            a,
            bounds,
            rows,
            max_iter,
        })
}

impl Case {
    /// The unscaled problem (H = B_k'B_k + the curvature's change, k the rank).
    fn problem(&self) -> Problem<N, M> {
        let rank = if self.curvature == Curvature::Definite {
            N
        } else {
            self.rank.min(N - 1)
        };
        let mut h = [[0.0; N]; N];
        for i in 0..N {
            for j in 0..N {
                h[i][j] = (0..rank).map(|l| self.b[l][i] * self.b[l][j]).sum();
            }
            if self.curvature == Curvature::Definite {
                h[i][i] += 0.1;
            }
        }
        let big = h.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-3);
        match self.curvature {
            // Negative curvature along the last axis, which B_k (rank < N) may not reach:
            // subtract delta |H| there after zeroing that row and column.
            Curvature::Indefinite(delta) => {
                for i in 0..N {
                    h[i][N - 1] = 0.0;
                    h[N - 1][i] = 0.0;
                }
                h[N - 1][N - 1] = -delta * big;
            }
            Curvature::Asymmetric(d) => h[0][1] += d * big,
            _ => {}
        }
        let mut p = Problem {
            h,
            a: self.a,
            f: self.f,
            lb: self.bounds.map(|s| s.0),
            ub: self.bounds.map(|s| s.1),
            lba: self.rows.map(|s| s.0),
            uba: self.rows.map(|s| s.1),
        };
        p.h = p.h.map(|r| r.map(|v| v * self.scale));
        p.f = p.f.map(|v| v * self.scale);
        p
    }
}

/// Whether the data holds a NaN or a crossed pair (what the solver must refuse or call
/// infeasible, not solve).
fn degenerate_data(p: &Problem<N, M>) -> bool {
    let bad = |lo: f64, hi: f64| lo.is_nan() || hi.is_nan() || lo > hi;
    (0..N).any(|i| bad(p.lb[i], p.ub[i])) || (0..M).any(|i| bad(p.lba[i], p.uba[i]))
}

fn check(c: &Case) -> Result<(), TestCaseError> {
    let p = c.problem();
    let settings = QpSettings {
        max_iter: c.max_iter,
        ..QpSettings::default()
    };
    let mut qp = ActiveSetQp::<f64, N, M>::new(settings);
    let setup = qp.setup(&p.h, &p.a, RowStructure::Dense);
    if let Err(e) = setup {
        prop_assert!(matches!(e, SetupError::NonConvex | SetupError::InvalidInput));
        let info = qp.solve(&p.data(), Start::Cold);
        prop_assert_eq!(info.status, QpStatus::NotSetUp);
        return Ok(());
    }
    prop_assert!(
        !matches!(c.curvature, Curvature::Indefinite(_)),
        "an indefinite H was set up"
    );
    if let Curvature::Asymmetric(d) = c.curvature {
        prop_assert!(false, "an H asymmetric by {d:e} of |H| was set up");
    }
    // Cold, then warm from the cold solve's working set.
    for warm in [false, true] {
        let info: QpInfo = qp.solve(&p.data(), Start::from(warm));
        // The budget bounds every solve (restarts and proximal iterations included).
        prop_assert!(info.iterations <= c.max_iter, "{info:?}");
        match info.status {
            QpStatus::Optimal => {
                prop_assert!(!degenerate_data(&p), "Optimal for NaN or crossed data");
                if let Err(e) = p.kkt_within(&qp, WRONG) {
                    return Err(TestCaseError::fail(format!("Optimal (warm {warm}) but {e}")));
                }
            }
            QpStatus::Unbounded => {
                let d = qp.unbounded_direction().expect("a direction with Unbounded");
                let fd: f64 = (0..N).map(|i| p.f[i] * d[i]).sum();
                prop_assert!(fd < 0.0, "f'd = {fd:e} for {d:?}");
            }
            _ => prop_assert!(qp.unbounded_direction().is_none()),
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(4000),
        ..ProptestConfig::default()
    })]

    #[test]
    fn setup_and_solve_never_panic_and_never_give_a_wrong_optimal(c in case()) {
        check(&c)?;
    }
}
