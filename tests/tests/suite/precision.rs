//! The controller crate's self-test (what the firmware runs) is the tools' `paper`
//! scenario, so the firmware's digest and the host's f32 run of `paper` are one run. (f32
//! against f64 on every built-in: builtins.rs.)

use controller::ControllerKind;
use plant_sim::Scenario;

/// The controller crate's self-test scenario is the tools' `paper` scenario.
#[test]
fn selftest_scenario_is_the_builtin_paper() {
    let sc = Scenario::builtin("paper").unwrap();
    for m in ControllerKind::ALL {
        assert_eq!(
            sc.controller_config::<f64>(m).unwrap(),
            controller::selftest::paper_config::<f64>(m)
        );
        assert_eq!(
            sc.controller_config::<f32>(m).unwrap(),
            controller::selftest::paper_config::<f32>(m)
        );
    }
    assert_eq!(sc.ticks(), controller::selftest::PAPER_TICKS);
    assert_eq!(sc.initial.u, 0.5);
    assert!(sc.disturbance.is_none());
}
