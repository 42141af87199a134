//! The limits a command must keep before the plant applies it, and the approach to the safe
//! command at the rate limits.

use plant_sim::metrics::violation_slack;
use plant_sim::Scenario;

/// The limits a command must keep, and their slack in the node's float type.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    tau_x: f64,
    tau_z: f64,
    dtau_x: f64,
    dtau_z: f64,
}

impl Limits {
    pub fn of(sc: &Scenario) -> Self {
        Limits {
            tau_x: sc.surge.tau_max,
            tau_z: sc.heading.tau_max,
            dtau_x: sc.surge.dtau_max,
            dtau_z: sc.heading.dtau_max,
        }
    }

    /// The command to apply after `prev` on the way to `target`: `target` itself when the
    /// rate limits allow it (bit for bit: a controller's own commands pass unchanged), else
    /// one rate limit's step toward it. So the safe command after a fault is approached, and
    /// a resumed controller's command rejoined, without breaking a limit.
    ///
    /// "Allow" is the same test as [`check`](Self::check)'s, with the slack of the node's
    /// float type: an f32 controller's dtau of 0.5000000042 is its own rounding, not a move
    /// to clamp (clamping it would make a lockstep f32 run differ from `simulate`'s).
    pub fn toward(&self, prev: (f64, f64), target: (f64, f64), precision: &str) -> (f64, f64) {
        let step = |p: f64, t: f64, rate: f64| {
            if (t - p).abs() <= rate + violation_slack(precision, rate) {
                t
            } else {
                p + rate.copysign(t - p)
            }
        };
        (
            step(prev.0, target.0, self.dtau_x),
            step(prev.1, target.1, self.dtau_z),
        )
    }

    /// What is wrong with command (tau_x, tau_z) after `prev` (the node's previous command,
    /// if it was for the previous tick), if anything.
    pub fn check(&self, c: (f64, f64), prev: Option<(f64, f64)>, precision: &str) -> Option<String> {
        let (tx, tz) = c;
        if !(tx.is_finite() && tz.is_finite()) {
            return Some(format!("non-finite command ({tx}, {tz})"));
        }
        let over = |v: f64, limit: f64| v > limit + violation_slack(precision, limit);
        if over(tx.abs(), self.tau_x) {
            return Some(format!("|tau_x| = {} beyond {}", tx.abs(), self.tau_x));
        }
        if over(tz.abs(), self.tau_z) {
            return Some(format!("|tau_z| = {} beyond {}", tz.abs(), self.tau_z));
        }
        if let Some((px, pz)) = prev {
            if over((tx - px).abs(), self.dtau_x) {
                return Some(format!("|dtau_x| = {} beyond {}", (tx - px).abs(), self.dtau_x));
            }
            if over((tz - pz).abs(), self.dtau_z) {
                return Some(format!("|dtau_z| = {} beyond {}", (tz - pz).abs(), self.dtau_z));
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_command_beyond_the_limits_or_their_rates_is_bad() {
        let sc = Scenario::builtin("paper").unwrap();
        let l = Limits::of(&sc);
        assert_eq!(l.check((5.0, 1.0), None, "f64"), None, "at the limits");
        assert!(l.check((5.0 + 1e-6, 0.0), None, "f64").is_some());
        assert!(l.check((0.0, -1.1), None, "f64").is_some());
        assert!(l.check((f64::NAN, 0.0), None, "f64").is_some());
        assert_eq!(l.check((0.0, 0.5), Some((0.0, 0.0)), "f64"), None);
        assert!(l
            .check((0.0, 0.6), Some((0.0, 0.0)), "f64")
            .unwrap()
            .contains("dtau_z"));
        // f32 rounding at a limit is not a fault.
        assert_eq!(l.check((0.0, 1.0 + 1e-7), None, "f32"), None);
    }

    #[test]
    fn the_safe_command_is_approached_at_the_rate_limits_and_a_good_command_passes_bit_for_bit() {
        let l = Limits::of(&Scenario::builtin("paper").unwrap());
        // From a hard turn (tau_z 0.9) to the safe command 0: two steps of dtau_z = 0.5.
        assert_eq!(l.toward((2.3, 0.9), (0.0, 0.0), "f64"), (0.0, 0.4));
        assert_eq!(l.toward((0.0, 0.4), (0.0, 0.0), "f64"), (0.0, 0.0));
        // Within the rates: the target exactly, not prev + (target - prev).
        let (p, t) = ((0.1f64, 0.3f64), (0.1 + 1.0 / 3.0, 0.3 - 0.1 / 7.0));
        assert_eq!(l.toward(p, t, "f64"), t);
        // An f32 controller's rounding at the rate limit passes as it is (found by review:
        // it was clamped, and lockstep f32 runs on `sharp` differed from `simulate`).
        let t32 = (0.0, 0.5000000042);
        assert_eq!(l.toward((0.0, 0.0), t32, "f32"), t32);
        assert_eq!(l.toward((0.0, 0.0), t32, "f64"), (0.0, 0.5));
    }
}
