//! The coupled MPC's recorded QPs against the solver's reference checks (the KKT conditions
//! checked directly, Clarabel): the solver's own tests are dense-qp's (dense-qp/tests), whose
//! machinery this file includes; these QPs come from a closed loop, so they live here.

#![allow(
    dead_code,
    clippy::neg_cmp_op_on_partial_ord,
    clippy::needless_range_loop,
    clippy::too_many_arguments
)]

include!("../../../dense-qp/tests/common/reference.rs");

/// The coupled MPC's QPs (docs/model.md eq (C10): 35 variables, two cumulative-sum blocks as
/// dense rows, a new Hessian every tick) recorded from a closed loop through the sharp
/// scenario's first turn: each meets the KKT conditions, agrees with Clarabel, and is the
/// solution the controller used (which set the QP up from its factor R, not from H).
#[test]
fn coupled_mpc_recorded_qps_meet_kkt_and_agree_with_clarabel() {
    const N: usize = controller::controller::PAPER_NC;
    let mut sc = plant_sim::Scenario::builtin("sharp").unwrap();
    sc.duration = 30.0;
    let mut buf: Vec<u8> = Vec::new();
    plant_sim::simulate(
        &sc,
        plant_sim::SimOptions {
            method: controller::ControllerKind::Coupled,
            precision: plant_sim::Precision::F64,
            dump_qp: Some(&mut buf),
            ..plant_sim::SimOptions::default()
        },
    )
    .unwrap();
    let records: Vec<serde_json::Value> = buf
        .split(|b| *b == b'\n')
        .filter(|l| !l.is_empty())
        .map(|l| serde_json::from_slice(l).unwrap())
        .collect();
    assert_eq!(records.len(), 300, "one coupled QP per tick");
    let vec = |v: &serde_json::Value| -> [f64; N] {
        let a: Vec<f64> = v
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        a.try_into().unwrap()
    };
    let mat = |v: &serde_json::Value| -> [[f64; N]; N] {
        let rows: Vec<[f64; N]> = v.as_array().unwrap().iter().map(vec).collect();
        rows.try_into().unwrap()
    };
    let mut stats = Stats::new("coupled MPC, recorded");
    let mut constrained = 0;
    for q in records.iter().step_by(5) {
        assert_eq!(q["controller"], "coupled");
        assert_eq!(q["status"], "optimal");
        let p = Problem::<N, N> {
            h: mat(&q["H"]),
            a: mat(&q["A"]),
            structure: RowStructure::Dense,
            f: vec(&q["f"]),
            lb: vec(&q["lb"]),
            ub: vec(&q["ub"]),
            lba: vec(&q["lbA"]),
            uba: vec(&q["ubA"]),
        };
        let label = format!("coupled tick {}", q["tick"]);
        let o = check(&p, &mut stats, &label, None, true);
        constrained += usize::from(o.info.active > 0);
        let x_loop = vec(&q["x"]);
        let scale = 1.0 + inf_norm(&o.x);
        assert!(
            max_abs_diff(&o.x, &x_loop) <= 1e-7 * scale,
            "{label}: ours from H vs the loop's from R: {}",
            max_abs_diff(&o.x, &x_loop)
        );
    }
    stats.finish();
    assert!(constrained > 0, "the turn drives some constraint active");
}
