//! Randomized scenarios for the worst-case sweep: random way-point paths with turns up to
//! 150 deg, random initial states, random speed schedules and seeded disturbances. Each one
//! is a plain `plant_sim::Scenario` (the `paper` scenario with these fields replaced), so its
//! TOML (`Scenario::to_toml`) replays it with `plant simulate --scenario FILE.toml`.

use plant_sim::scenario::{Disturbance, Initial};
use plant_sim::Scenario;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Largest turn between two legs, deg.
pub const MAX_TURN_DEG: f64 = 150.0;

/// Random scenario number `index` of the sweep seeded with `seed` (the same pair always
/// gives the same scenario).
pub fn scenario(seed: u64, index: usize) -> Scenario {
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index as u64);
    let base = Scenario::builtin("paper").expect("the paper scenario is built in");

    // Path: 3 to 6 legs of 15 to 60 m; each turn uniform in magnitude up to 150 deg, of
    // random side; every 4th scenario has all its turns above 110 deg (the hardest ones).
    let legs = rng.random_range(3..=6);
    let sharp = index % 4 == 3;
    let mut heading: f64 = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let first_heading = heading;
    let mut p = [0.0f64, 0.0];
    let mut waypoints = vec![p];
    let mut length = 0.0;
    let mut max_turn: f64 = 0.0;
    for leg in 0..legs {
        if leg > 0 {
            let lo = if sharp { 110.0 } else { 0.0 };
            let turn = rng.random_range(lo..=MAX_TURN_DEG);
            max_turn = max_turn.max(turn);
            let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            heading += side * turn.to_radians();
        }
        let l = rng.random_range(15.0..60.0);
        length += l;
        p = [p[0] + l * heading.cos(), p[1] + l * heading.sin()];
        waypoints.push([round3(p[0]), round3(p[1])]);
    }

    // Speed: a first set-point and, in most scenarios, one or two steps (each one a
    // re-linearization of both MPCs).
    let u0 = round3(rng.random_range(0.4..1.0));
    let duration = (length / u0 + 60.0).clamp(120.0, 600.0).round();
    let mut speed = vec![[0.0, u0]];
    let steps = rng.random_range(0..=2usize);
    let mut t = 0.0;
    for _ in 0..steps {
        t = (t + rng.random_range(0.2..0.45) * duration).round();
        if t >= duration {
            break;
        }
        speed.push([t, round3(rng.random_range(0.4..1.0))]);
    }

    // Initial state: near the start, heading up to 90 deg off the first leg, moving.
    let initial = Initial {
        x: round3(rng.random_range(-5.0..5.0)),
        y: round3(rng.random_range(-5.0..5.0)),
        psi: round3(first_heading + rng.random_range(-90f64..90.0).to_radians()),
        u: round3(rng.random_range(0.0..1.0)),
        v: round3(rng.random_range(-0.1..0.1)),
        r: round3(rng.random_range(-0.1..0.1)),
    };

    // Disturbance: none in a third of the scenarios; otherwise noise of up to twice the
    // paper's power, a constant force, and a random seed.
    let disturbance = if rng.random_bool(1.0 / 3.0) {
        None
    } else {
        Some(Disturbance {
            noise_power: round3(rng.random_range(0.0..0.005) * 1000.0) / 1000.0,
            noise_channels: [1.0, 1.0, 0.0],
            constant: [
                round3(rng.random_range(-0.4..0.4)),
                round3(rng.random_range(-0.15..0.15)),
                0.0,
            ],
            seed: rng.random_range(0..1_000_000),
        })
    };

    Scenario {
        name: format!("random-{seed}-{index:03}"),
        description: format!(
            "random (sweep seed {seed}, #{index}): {legs} legs, {length:.0} m, turns up to {max_turn:.0} deg"
        ),
        duration,
        waypoints,
        speed,
        initial,
        disturbance,
        ..base
    }
}

fn round3(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use controller::{ControllerKind, PaperController};

    #[test]
    fn random_scenarios_are_valid_repeatable_and_replayable() {
        let mut turns = 0.0f64;
        for i in 0..40 {
            let s = scenario(7, i);
            assert_eq!(s, scenario(7, i));
            s.validate().unwrap();
            for m in [ControllerKind::Mbd, ControllerKind::Smpc] {
                PaperController::<f64>::new(s.controller_config(m).unwrap()).unwrap();
            }
            // The TOML written for a replay reads back as the same scenario.
            let back: Scenario = toml_roundtrip(&s);
            assert_eq!(back, s);
            for w in s.waypoints.windows(3) {
                let a = (w[1][1] - w[0][1]).atan2(w[1][0] - w[0][0]);
                let b = (w[2][1] - w[1][1]).atan2(w[2][0] - w[1][0]);
                let d = controller::real::wrap_angle(b - a).abs().to_degrees();
                assert!(d <= MAX_TURN_DEG + 0.1, "{d}");
                turns = turns.max(d);
            }
        }
        assert!(turns > 140.0, "{turns}");
        assert_ne!(scenario(7, 0), scenario(8, 0));
    }

    fn toml_roundtrip(s: &Scenario) -> Scenario {
        let dir = std::env::temp_dir().join(format!("benches-random-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("{}.toml", s.name));
        std::fs::write(&path, s.to_toml()).unwrap();
        let back = Scenario::load(path.to_str().unwrap()).unwrap();
        let _ = std::fs::remove_file(&path);
        back
    }
}
