//! The path as the plant owns it: the scenario's way-point legs, followed from the plant's
//! own state. Every path metric and verdict comes from here (the leg, the cross-track
//! error y_e, the way-points reached, the turns), never from what the controller under test
//! reports about itself.
//!
//! The leg switch is the one the controller's guidance is configured with (the scenario's
//! `guidance.switch_distance`: the next leg once the along-track distance left on this one
//! is below it; after the final way-point the final leg's line is held), and y_e is eq (7)
//! on the current leg, computed in f64 from the true state by the guidance's own
//! [`controller::guidance::leg_frame`]: for an f64 controller on an unfaulted run the two
//! agree to the bit, which
//! tests/tests/suite/metrics.rs checks.

/// The legs of a way-point path and where along them the vessel is.
#[derive(Clone, Debug)]
pub struct PathTracker {
    waypoints: Vec<[f64; 2]>,
    switch_distance: f64,
    leg: usize,
    reached: usize,
    finished: bool,
}

/// Where the vessel is on the path at one tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PathPoint {
    /// The current leg (from way-point `leg` to `leg + 1`).
    pub leg: usize,
    /// Cross-track error of eq (7) on that leg, m (positive: starboard of the line).
    pub y_e: f64,
    /// The leg's path angle gamma_p, rad.
    pub gamma_p: f64,
    /// Way-points after the start reached so far.
    pub reached: usize,
}

impl PathTracker {
    /// The path of `waypoints` (at least two, consecutive ones distinct: the scenario's check)
    /// with the leg switch `switch_distance` before each way-point.
    pub fn new(waypoints: &[[f64; 2]], switch_distance: f64) -> Self {
        PathTracker {
            waypoints: waypoints.to_vec(),
            switch_distance,
            leg: 0,
            reached: 0,
            finished: false,
        }
    }

    /// Eq (7) on leg `leg`: (x_e, y_e, gamma_p, length), by the guidance's own function.
    fn leg_frame(&self, leg: usize, x: f64, y: f64) -> (f64, f64, f64, f64) {
        controller::guidance::leg_frame(&self.waypoints, leg, x, y)
    }

    /// The vessel at (x, y): the leg switches it has passed, and where it is on its leg.
    pub fn step(&mut self, x: f64, y: f64) -> PathPoint {
        let last_leg = self.waypoints.len().saturating_sub(2);
        let (mut x_e, mut y_e, mut gamma, mut length) = self.leg_frame(self.leg, x, y);
        while length - x_e < self.switch_distance && !self.finished {
            if self.leg < last_leg {
                self.leg += 1;
                self.reached += 1;
                (x_e, y_e, gamma, length) = self.leg_frame(self.leg, x, y);
            } else {
                self.reached += 1;
                self.finished = true;
            }
        }
        PathPoint {
            leg: self.leg,
            y_e,
            gamma_p: gamma,
            reached: self.reached,
        }
    }

    /// Way-points after the start reached so far.
    pub fn reached(&self) -> usize {
        self.reached
    }
}
