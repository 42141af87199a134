//! Solves the heading QPs of a recorded closed-loop run in order, warm-started, as the
//! controller does: a workload for a profiler or callgrind, e.g.
//!
//! ```sh
//! cargo build --release -p benches --example qp-profile
//! valgrind --tool=callgrind target/release/examples/qp-profile sharp 1
//! ```
//!
//! Arguments: scenario (built-in or TOML file; default `sharp`), repetitions (default 1), and
//! `worst` to solve only the QP with the most iterations (from the working set the loop had
//! before it), or `cold` to solve every QP from the empty working set.

use benches::qpdata::{self, QpRecord};
use controller::qp::{ActiveSetQp, QpData, QpSettings, RowStructure, Start};
use controller::ControllerKind;
use plant_sim::Scenario;

const N: usize = 30;

fn arr(v: &[f64]) -> [f64; N] {
    let mut o = [0.0; N];
    o.copy_from_slice(v);
    o
}

fn setup(qp: &mut ActiveSetQp<f64, N, N>, r: &QpRecord) {
    let mut h = [[0.0; N]; N];
    for (hi, ri) in h.iter_mut().zip(&r.h) {
        *hi = arr(ri);
    }
    qp.setup(&h, &[[0.0; N]; N], RowStructure::CumulativeSum)
        .expect("the heading QP's Hessian sets up");
}

static COLD: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

fn solve(qp: &mut ActiveSetQp<f64, N, N>, r: &QpRecord) -> u16 {
    let warm = !COLD.load(std::sync::atomic::Ordering::Relaxed);
    let info = qp.solve(
        &QpData {
            f: &arr(&r.f),
            lb: &arr(&r.lb),
            ub: &arr(&r.ub),
            lba: &arr(&r.lba),
            uba: &arr(&r.uba),
        },
        Start::from(warm),
    );
    info.iterations
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map_or("sharp", |s| s.as_str());
    let reps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let worst = args.get(3).is_some_and(|s| s == "worst");
    let cold = args.get(3).is_some_and(|s| s == "cold");
    let sc = Scenario::load(name).expect("a built-in scenario or a TOML file");
    let qps = qpdata::of_controller(&qpdata::record(&sc, ControllerKind::Mbd).expect("run"), "heading");
    let mut qp: Box<ActiveSetQp<f64, N, N>> = Box::new(ActiveSetQp::new(QpSettings::default()));
    if worst {
        let k = (0..qps.len()).max_by_key(|&k| qps[k].iterations).unwrap_or(0);
        let mut warm = qp.clone();
        let mut h = Vec::new();
        for r in &qps[..k] {
            if r.h != h {
                setup(&mut warm, r);
                h = r.h.clone();
            }
            solve(&mut warm, r);
        }
        let mut total = 0u64;
        let mut ns = Vec::with_capacity(reps);
        for _ in 0..reps {
            *qp = (*warm).clone();
            let t0 = std::time::Instant::now();
            total += solve_marked(&mut qp, &qps[k]) as u64;
            ns.push(t0.elapsed().as_nanos() as u64);
        }
        ns.sort_unstable();
        println!(
            "tick {}: {} iterations x {reps}, min {:.2} us, median {:.2} us",
            qps[k].tick,
            total / reps as u64,
            ns[0] as f64 / 1e3,
            ns[ns.len() / 2] as f64 / 1e3
        );
        return;
    }
    COLD.store(cold, std::sync::atomic::Ordering::Relaxed);
    let mut iters = 0u64;
    let mut max_it = 0u16;
    for _ in 0..reps {
        let mut h = Vec::new();
        for r in &qps {
            if r.h != h {
                setup(&mut qp, r);
                h = r.h.clone();
            }
            let it = solve_marked(&mut qp, r);
            iters += it as u64;
            max_it = max_it.max(it);
        }
    }
    println!("{} QPs x {reps}, {iters} iterations, at most {max_it}", qps.len());
}

/// The solve alone, for `--toggle-collect=qp_profile_solve`.
#[no_mangle]
#[inline(never)]
fn qp_profile_solve(qp: &mut ActiveSetQp<f64, N, N>, r: &QpRecord) -> u16 {
    solve(qp, r)
}

fn solve_marked(qp: &mut ActiveSetQp<f64, N, N>, r: &QpRecord) -> u16 {
    qp_profile_solve(std::hint::black_box(qp), r)
}
