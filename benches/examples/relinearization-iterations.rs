//! Working-set changes of the QPs at the re-linearization ticks (a speed change re-factors
//! both MPCs) over the worst-case sweep's runs: every built-in scenario and the 200 random
//! ones of seed 1, both controllers. The figure behind the choice of start for the first
//! solve after a new factor (`ActiveSetQp::setup_factored_cumulative_warm`):
//!
//! ```sh
//! cargo run --release -p benches --example relinearization-iterations
//! ```

use benches::closed_loop::Run;
use controller::{ControllerKind, NoClock};
use plant_sim::scenario::BUILTIN;
use plant_sim::Scenario;

fn main() {
    let mut scenarios = Vec::new();
    for name in BUILTIN {
        scenarios.push(Scenario::load(name).unwrap_or_else(|e| panic!("{name}: {e}")));
    }
    for i in 0..200 {
        scenarios.push(benches::random::scenario(1, i));
    }
    let (mut ticks, mut heading, mut heading_max, mut surge, mut surge_max) =
        (0usize, 0u64, 0u16, 0u64, 0u16);
    for sc in &scenarios {
        for method in [ControllerKind::Mbd, ControllerKind::Smpc] {
            let mut run = Run::new(sc, method).unwrap_or_else(|e| panic!("{}: {e}", sc.name));
            while !run.done() {
                let t = run.tick_with(&mut NoClock).telemetry;
                if t.reconfigured {
                    ticks += 1;
                    heading += t.heading_qp.iterations as u64;
                    heading_max = heading_max.max(t.heading_qp.iterations);
                    surge += t.surge_qp.iterations as u64;
                    surge_max = surge_max.max(t.surge_qp.iterations);
                }
            }
        }
    }
    println!(
        "{ticks} re-linearization ticks: heading QP {heading} working-set changes in all, at most {heading_max}; surge QP {surge}, at most {surge_max}"
    );
}
