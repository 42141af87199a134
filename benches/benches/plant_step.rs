//! One plant tick on the host: the built-in CyberShip II (`Plant::advance`, RK4 at 0.01 s
//! over Ts = 0.1 s) against the same plant as an FMU (`plant fmu`'s, through fmu-host:
//! two fmi3SetFloat64 values, one fmi3DoStep, six fmi3GetFloat64 values), with a constant
//! command that settles into a steady turn.
//!
//! `plant fmu --out target/fmu && cargo bench -p benches --bench plant_step` (the FMU from
//! `CYBERSHIP2_FMU`, else target/fmu/CyberShip2.fmu; without it only the built-in plant).

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector3;
use plant_sim::fmu_plant::{FmuPlant, PlantSection};
use plant_sim::vessel::Plant;
use plant_sim::Scenario;
use std::hint::black_box;
use std::path::PathBuf;

const COMMAND: (f64, f64) = (1.0, 0.05);

fn plant_step(c: &mut Criterion) {
    let sc = Scenario::builtin("paper").expect("the paper scenario");
    let mut g = c.benchmark_group("plant_tick");
    let (mut plant, _) = Plant::for_scenario(&sc, None).expect("the built-in plant");
    g.bench_function("builtin", |b| {
        b.iter(|| {
            plant.advance(COMMAND.0, COMMAND.1, Vector3::zeros(), sc.ts);
            black_box(plant.state)
        })
    });
    let fmu = std::env::var_os("CYBERSHIP2_FMU")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/fmu/CyberShip2.fmu"));
    if !fmu.is_file() {
        eprintln!(
            "plant_tick/fmu: no FMU at {} (plant fmu --out target/fmu, or CYBERSHIP2_FMU=FILE)",
            fmu.display()
        );
        return;
    }
    let section = PlantSection::new(fmu.display().to_string());
    let mut f = FmuPlant::new(&sc, &section).expect("the FMU plant");
    g.bench_function("fmu", |b| {
        b.iter(|| {
            f.advance(COMMAND.0, COMMAND.1, sc.ts).expect("a step");
            black_box(f.state)
        })
    });
    g.finish();
}

criterion_group!(benches, plant_step);
criterion_main!(benches);
