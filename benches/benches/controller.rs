//! Criterion benchmarks on QPs and states from real closed-loop runs of the built-in
//! scenarios (f64): the heading QP solve (n = 30) and the surge QP solve (n = 5) over whole
//! recorded sequences and on single QPs (the typical one, and the one with the most
//! active-set iterations, from the working set the loop had), the MBD predictor, the whole
//! `Controller::step` at a typical tick, at the turn tick with the most iterations and at the
//! speed step that re-linearizes both MPCs, and one 400 s closed-loop run.
//!
//! `cargo bench -p benches --bench controller`

use benches::closed_loop::Run;
use controller::qp::{ActiveSetQp, QpData, QpSettings, Start};
use controller::surge::added_resistance;
use controller::{ControllerKind, Measurement, NoClock, PaperController};
use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use plant_sim::{Precision, Scenario, SimOptions};
use std::hint::black_box;
use std::time::Duration;

/// One recorded QP: the data that changes per tick, and whether the controller set up a new
/// Hessian (operating point) at this tick.
#[derive(Clone, Copy)]
struct QpInput<const N: usize> {
    f: [f64; N],
    lb: [f64; N],
    ub: [f64; N],
    lba: [f64; N],
    uba: [f64; N],
    new_setup: bool,
    iterations: u16,
}

impl<const N: usize> QpInput<N> {
    /// The data of this QP's solve.
    fn data(&self) -> QpData<'_, f64, N, N> {
        QpData {
            f: &self.f,
            lb: &self.lb,
            ub: &self.ub,
            lba: &self.lba,
            uba: &self.uba,
        }
    }
}

/// A recorded sequence with a solver per operating point, set up from the controller's own
/// Hessian factor (so the solves are the loop's, iteration for iteration, but for the first
/// after a re-linearization: the loop's solver carries its working set over, these start
/// from the empty one).
struct Sequence<const N: usize> {
    qps: Vec<QpInput<N>>,
    /// Solver of each segment between set-ups.
    solvers: Vec<ActiveSetQp<f64, N, N>>,
}

impl<const N: usize> Sequence<N> {
    fn solve_all(&mut self) -> u32 {
        let mut seg = 0;
        let mut iters = 0u32;
        for s in self.solvers.iter_mut() {
            s.clear_working_set();
        }
        for (k, q) in self.qps.iter().enumerate() {
            if q.new_setup && k > 0 {
                seg += 1;
            }
            let info = self.solvers[seg].solve(&q.data(), Start::Warm);
            iters += info.iterations as u32;
        }
        iters
    }

    /// The solver of QP k with the working set the loop had before it.
    fn warm_before(&self, k: usize) -> ActiveSetQp<f64, N, N> {
        let mut seg = 0;
        let mut solvers = self.solvers.clone();
        for s in solvers.iter_mut() {
            s.clear_working_set();
        }
        for (j, q) in self.qps[..k].iter().enumerate() {
            if q.new_setup && j > 0 {
                seg += 1;
            }
            solvers[seg].solve(&q.data(), Start::Warm);
        }
        if self.qps[k].new_setup && k > 0 {
            seg += 1;
        }
        solvers.swap_remove(seg)
    }
}

/// A solver set up as the MPC sets up its own, from the factor `fill` writes.
fn solver<const N: usize>(fill: impl FnOnce(&mut [[f64; N]; N])) -> ActiveSetQp<f64, N, N> {
    let mut qp = ActiveSetQp::new(QpSettings::mpc());
    assert_eq!(qp.setup_factored_cumulative(fill), Ok(()));
    qp
}

/// Runs a scenario and records both QP sequences.
fn record(name: &str) -> (Sequence<30>, Sequence<5>) {
    let sc = Scenario::builtin(name).expect("built-in scenario");
    let mut run = Run::new(&sc, ControllerKind::Mbd).expect("run");
    let mut heading = Sequence {
        qps: Vec::new(),
        solvers: Vec::new(),
    };
    let mut surge = Sequence {
        qps: Vec::new(),
        solvers: Vec::new(),
    };
    while !run.done() {
        let out = run.tick_with(&mut NoClock);
        let first = heading.qps.is_empty();
        let new_setup = first || out.telemetry.reconfigured;
        if new_setup {
            heading.solvers.push(solver(|r| {
                run.ctl
                    .heading()
                    .expect("SMPC or MBD")
                    .mpc()
                    .hessian_factor_into(r)
            }));
            surge.solvers.push(solver(|r| {
                run.ctl.surge().expect("SMPC or MBD").mpc().hessian_factor_into(r)
            }));
        }
        let h = run.ctl.heading().expect("SMPC or MBD").mpc();
        let (lb, ub, lba, uba) = h.bounds();
        heading.qps.push(QpInput {
            f: *h.linear_term(),
            lb,
            ub,
            lba,
            uba,
            new_setup,
            iterations: out.telemetry.heading_qp.iterations,
        });
        let s = run.ctl.surge().expect("SMPC or MBD").mpc();
        let (lb, ub, lba, uba) = s.bounds();
        surge.qps.push(QpInput {
            f: *s.linear_term(),
            lb,
            ub,
            lba,
            uba,
            new_setup,
            iterations: out.telemetry.surge_qp.iterations,
        });
    }
    (heading, surge)
}

/// The first tick with the most heading iterations, and a typical tick (no iteration, on a
/// straight leg of `paper`: tick 1000, t = 100 s).
fn worst_tick<const N: usize>(seq: &Sequence<N>) -> usize {
    let max = seq.qps.iter().map(|q| q.iterations).max().unwrap_or(0);
    seq.qps.iter().position(|q| q.iterations == max).unwrap_or(0)
}

const TYPICAL_TICK: usize = 1000;
const SPEED_STEP_TICK: usize = 2000;

fn qp_benches(c: &mut Criterion) {
    let (mut paper_h, mut paper_s) = record("paper");
    let (mut sharp_h, _) = record("sharp");

    let mut g = c.benchmark_group("heading_qp");
    for (name, seq) in [("paper", &mut paper_h), ("sharp", &mut sharp_h)] {
        g.throughput(Throughput::Elements(seq.qps.len() as u64));
        g.bench_function(format!("sequence_{name}"), |b| {
            b.iter(|| black_box(seq.solve_all()))
        });
    }
    g.throughput(Throughput::Elements(1));
    for (name, seq, k) in [
        ("typical_paper", &paper_h, TYPICAL_TICK),
        ("most_iterations_sharp", &sharp_h, worst_tick(&sharp_h)),
    ] {
        let warm = seq.warm_before(k);
        let q = seq.qps[k];
        g.bench_function(format!("{name}_tick{k}_{}iter", q.iterations), |b| {
            b.iter_batched_ref(
                || warm.clone(),
                |s| black_box(s.solve(&q.data(), Start::Warm)),
                BatchSize::SmallInput,
            )
        });
    }
    g.finish();

    let mut g = c.benchmark_group("surge_qp");
    g.throughput(Throughput::Elements(paper_s.qps.len() as u64));
    g.bench_function("sequence_paper", |b| b.iter(|| black_box(paper_s.solve_all())));
    g.throughput(Throughput::Elements(1));
    let warm = paper_s.warm_before(TYPICAL_TICK);
    let q = paper_s.qps[TYPICAL_TICK];
    g.bench_function(format!("typical_paper_tick{TYPICAL_TICK}"), |b| {
        b.iter_batched_ref(
            || warm.clone(),
            |s| black_box(s.solve(&q.data(), Start::Warm)),
            BatchSize::SmallInput,
        )
    });
    g.finish();
}

/// The controller at tick k of a run (before its step) and the tick's measurement.
fn state_at(name: &str, method: ControllerKind, k: usize) -> (Box<PaperController<f64>>, Measurement<f64>) {
    let sc = Scenario::builtin(name).expect("built-in scenario");
    let run = Run::at(&sc, method, k).expect("run");
    let m = run.measurement();
    (run.ctl, m)
}

fn controller_benches(c: &mut Criterion) {
    let (sharp_h, _) = record("sharp");
    let turn = worst_tick(&sharp_h);

    let mut g = c.benchmark_group("mbd_predictor");
    {
        // The predictor after the heading MPC of the turn tick planned the turn.
        let (mut ctl, m) = state_at("sharp", ControllerKind::Mbd, turn);
        ctl.step(&m, &mut NoClock);
        let mut pc = [0.0; controller::controller::PAPER_NPU];
        let tau_z = ctl.last_command().tau_z;
        g.bench_function(format!("turn_sharp_tick{turn}"), |b| {
            b.iter(|| {
                added_resistance(
                    ctl.heading().expect("SMPC or MBD"),
                    ctl.surge_coefficients(),
                    black_box(m.v),
                    m.r,
                    m.psi,
                    tau_z,
                    &mut pc,
                );
                black_box(pc[0])
            })
        });
    }
    g.finish();

    let mut g = c.benchmark_group("controller_step");
    for (label, name, k) in [
        ("typical", "paper", TYPICAL_TICK),
        ("turn_most_iterations", "sharp", turn),
        ("speed_step_relinearize", "paper", SPEED_STEP_TICK),
    ] {
        let (ctl, m) = state_at(name, ControllerKind::Mbd, k);
        g.bench_function(format!("{label}_{name}_tick{k}"), |b| {
            b.iter_batched_ref(
                || ctl.clone(),
                |c| black_box(c.step(&m, &mut NoClock).command),
                BatchSize::SmallInput,
            )
        });
    }
    g.finish();

    let mut g = c.benchmark_group("closed_loop");
    g.sample_size(10);
    let sc = Scenario::builtin("paper").expect("built-in scenario");
    g.bench_function("paper_mbd_400s", |b| {
        b.iter(|| {
            let r = plant_sim::simulate(
                &sc,
                SimOptions {
                    method: ControllerKind::Mbd,
                    precision: Precision::F64,
                    ..SimOptions::default()
                },
            )
            .expect("run");
            black_box(r.rows.len())
        })
    });
    g.finish();
}

fn config() -> Criterion {
    Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        // No HTML plots: criterion's plotters backend needs system fonts this machine lacks.
        .without_plots()
}

criterion_group! {
    name = benches;
    config = config();
    targets = qp_benches, controller_benches
}
criterion_main!(benches);
