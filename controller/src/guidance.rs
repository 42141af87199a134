//! Section 2.2 and eq (12): way-point legs, the cross-track error and LOS guidance.

use crate::real::{wrap_angle, Real};

/// Capacity of the way-point list (the paper's scenario has 5).
pub const MAX_WAYPOINTS: usize = 32;

/// How the sideslip angle beta of eq (12) is obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BetaMode {
    /// beta = atan2(v, u) fed back raw each tick, as the paper writes eq (12).
    Measured,
    /// atan2(v, u) through a first-order low-pass filter with time constant `beta_time_constant`.
    Filtered,
    /// No sideslip compensation.
    Zero,
    /// Adaptive LOS (Fossen, Pettersen, Galeazzi 2015): beta estimated from the cross-track error.
    Adaptive,
}

impl BetaMode {
    /// Every mode, in the order the scenario-file documentation lists them.
    pub const ALL: [BetaMode; 4] = [
        BetaMode::Measured,
        BetaMode::Filtered,
        BetaMode::Zero,
        BetaMode::Adaptive,
    ];

    /// The scenario-file name.
    pub const fn name(self) -> &'static str {
        match self {
            BetaMode::Measured => "measured",
            BetaMode::Filtered => "filtered",
            BetaMode::Zero => "zero",
            BetaMode::Adaptive => "adaptive",
        }
    }
    /// Looks a mode up by its scenario-file name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == s)
    }
}

/// Guidance parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GuidanceConfig<T> {
    /// Lookahead distance Delta of eq (12), m.
    pub delta: T,
    /// Switch to the next leg when the along-track distance left is below this, m.
    pub switch_distance: T,
    /// How the sideslip beta of eq (12) is obtained (the tools default to
    /// [`BetaMode::Adaptive`]).
    pub beta_mode: BetaMode,
    /// Time constant of the beta filter, s (used by [`BetaMode::Filtered`] only).
    pub beta_time_constant: T,
    /// Adaptation gain gamma of the adaptive mode (used by [`BetaMode::Adaptive`] only),
    /// 1/m^2: beta_hat' = gamma U Delta / sqrt(Delta^2 + (y_e + Delta beta_hat)^2) y_e is in
    /// rad/s with U in m/s and y_e, Delta in m. The tools use 0.005.
    pub adaptive_gain: T,
    /// Give the heading MPC a preview of the next leg (not in the paper, off by default):
    /// its reference over the horizon switches, at the tick the vessel is predicted to
    /// switch legs, from this leg's LOS heading to the next leg's
    /// ([`Guidance::preview`]). Off, the reference is held over the horizon, eq (16).
    pub preview: bool,
}

/// Why a way-point list was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GuidanceError {
    /// Fewer than two way-points: there is no leg.
    TooFewWaypoints,
    /// More than [`MAX_WAYPOINTS`] way-points.
    TooManyWaypoints,
    /// Way-points `index` and `index + 1` coincide.
    ZeroLengthLeg {
        /// The index of the leg's first way-point.
        index: usize,
    },
    /// A way-point coordinate is NaN or infinite.
    NonFinite,
    /// A guidance parameter is out of its range: `delta` and `beta_time_constant` must be
    /// positive (delta^2 too, not underflowing to 0), `switch_distance` and `adaptive_gain`
    /// non-negative, all finite (the field's name). With delta = 0, y_e / delta of eq (12)
    /// is NaN on the line; with delta = 1e-200 the adaptive law's delta^2 is 0 and so is
    /// its denominator on the line.
    Parameter(&'static str),
}

/// The guidance output of one tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GuidanceOutput<T> {
    /// Desired heading psi_d, eq (12), rad, wrapped to (-pi, pi].
    pub psi_d: T,
    /// Cross-track error y_e, eq (7), m: positive when the vessel is to the right of the leg
    /// (looking along it).
    pub y_e: T,
    /// Along-track distance from the leg's start, m.
    pub x_e: T,
    /// Path angle gamma_p of the current leg, rad: atan2 of the leg's east and north extents.
    pub gamma_p: T,
    /// The sideslip compensation beta used in eq (12), rad (0 in [`BetaMode::Zero`]; the
    /// estimate beta_hat in [`BetaMode::Adaptive`]).
    pub beta: T,
    /// Index of the current leg (from way-point `leg` to `leg + 1`).
    pub leg: usize,
}

/// A way-point path and the LOS guidance along it.
#[derive(Clone, Debug)]
pub struct Guidance<T> {
    config: GuidanceConfig<T>,
    waypoints: heapless::Vec<[T; 2], MAX_WAYPOINTS>,
    leg: usize,
    reached: usize,
    finished: bool,
    beta_state: T,
    ts: T,
}

impl<T: Real> Guidance<T> {
    /// Guidance along `waypoints` (NED, m), ticking every `ts` seconds.
    pub fn new(config: GuidanceConfig<T>, waypoints: &[[T; 2]], ts: T) -> Result<Self, GuidanceError> {
        let positive = |v: T| v.is_finite() && v > T::zero();
        let non_negative = |v: T| v.is_finite() && v >= T::zero();
        for (ok, name) in [
            // delta^2 enters the adaptive law: it must not underflow to 0 (0/0 there).
            (positive(config.delta * config.delta), "delta"),
            (non_negative(config.switch_distance), "switch_distance"),
            (positive(config.beta_time_constant), "beta_time_constant"),
            (non_negative(config.adaptive_gain), "adaptive_gain"),
        ] {
            if !ok {
                return Err(GuidanceError::Parameter(name));
            }
        }
        if waypoints.len() < 2 {
            return Err(GuidanceError::TooFewWaypoints);
        }
        let mut list = heapless::Vec::new();
        for (i, w) in waypoints.iter().enumerate() {
            if !(w[0].is_finite() && w[1].is_finite()) {
                return Err(GuidanceError::NonFinite);
            }
            if let Some(prev) = list.last() {
                let p: &[T; 2] = prev;
                if (w[0] - p[0]).abs() + (w[1] - p[1]).abs() <= T::zero() {
                    return Err(GuidanceError::ZeroLengthLeg { index: i - 1 });
                }
            }
            list.push(*w).map_err(|_| GuidanceError::TooManyWaypoints)?;
        }
        Ok(Guidance {
            config,
            waypoints: list,
            leg: 0,
            reached: 0,
            finished: false,
            beta_state: T::zero(),
            ts,
        })
    }

    /// The way-points.
    pub fn waypoints(&self) -> &[[T; 2]] {
        &self.waypoints
    }

    /// Way-points after the start that the vessel has reached (switched past; the last one
    /// when the along-track distance left on the final leg fell below the switch distance).
    pub fn waypoints_reached(&self) -> usize {
        self.reached
    }

    /// The current leg.
    pub fn leg(&self) -> usize {
        self.leg
    }

    /// eq (7) and the along-track distance for leg `leg` at (x, y): (x_e, y_e, gamma_p, length).
    fn leg_frame(&self, leg: usize, x: T, y: T) -> (T, T, T, T) {
        leg_frame(&self.waypoints, leg, x, y)
    }

    /// The next leg ahead of the switch (for [`GuidanceConfig::preview`]): `out` this tick's
    /// output at speed over ground `speed`; returns the time until the leg switch, s, if the
    /// vessel keeps its speed along the leg, and the step of the heading reference there:
    /// from this tick's psi_d to the LOS heading of eq (12) on the next leg at the switch
    /// point (the point on this leg `switch_distance` before its end, with this tick's beta),
    /// taken within half a turn of the path's own turn (gamma_{k+1} - gamma_k), so that a
    /// U-turn keeps its direction whatever the sign of a small psi_d. None on the final leg,
    /// or at a speed too low to predict from.
    pub fn preview(&self, out: &GuidanceOutput<T>, speed: T) -> Option<(T, T)> {
        let last_leg = self.waypoints.len().checked_sub(2)?;
        if self.finished || out.leg >= last_leg || !(speed > T::of(1e-3)) {
            return None;
        }
        let (_, _, _, length) = self.leg_frame(out.leg, T::zero(), T::zero());
        let along = length - self.config.switch_distance;
        let time = ((along - out.x_e) / speed).max(T::zero());
        // The switch point on this leg, and its cross-track error on the next one.
        let p0 = *self.waypoints.get(out.leg)?;
        let point = [
            p0[0] + along * out.gamma_p.cos(),
            p0[1] + along * out.gamma_p.sin(),
        ];
        let (_, y_e, gamma, _) = self.leg_frame(out.leg + 1, point[0], point[1]);
        let psi_d = gamma - out.beta - (y_e / self.config.delta).atan();
        // The path turns by `turn` (in (-pi, pi], a U-turn +pi); the reference's step is the
        // one within (turn - pi, turn + pi]. Wrapping the step alone picked its direction by
        // the sign of psi_d on a U-turn, which flipped from tick to tick (82-93 changes in a
        // tick against 30 held, a reviewer's 180 deg path).
        let turn = wrap_angle(gamma - out.gamma_p);
        let step = turn + wrap_angle(psi_d - out.psi_d - turn);
        step.is_finite().then_some((time, step))
    }

    /// One guidance tick at position (x, y) with body velocities (u, v): the leg switch, the
    /// cross-track error of eq (7) and the LOS heading of eq (12).
    pub fn step(&mut self, x: T, y: T, u: T, v: T) -> GuidanceOutput<T> {
        let last_leg = self.waypoints.len() - 2;
        let (mut x_e, mut y_e, mut gamma, mut length) = self.leg_frame(self.leg, x, y);
        // Leg switching (not in the paper): when the along-track distance left is below R.
        while length - x_e < self.config.switch_distance && !self.finished {
            if self.leg < last_leg {
                self.leg += 1;
                self.reached += 1;
                (x_e, y_e, gamma, length) = self.leg_frame(self.leg, x, y);
            } else {
                // The final way-point: reached, and the vessel holds the final leg's line.
                self.reached += 1;
                self.finished = true;
            }
        }
        let measured = v.atan2(u);
        let beta = match self.config.beta_mode {
            BetaMode::Measured => measured,
            BetaMode::Zero => T::zero(),
            BetaMode::Filtered => {
                let k = self.ts / (self.config.beta_time_constant + self.ts);
                self.beta_state += k * (measured - self.beta_state);
                self.beta_state
            }
            BetaMode::Adaptive => {
                // ALOS: beta_hat' = gamma U Delta / sqrt(Delta^2 + (y_e + Delta beta_hat)^2) y_e.
                let d = self.config.delta;
                let speed = (u * u + v * v).sqrt();
                let e = y_e + d * self.beta_state;
                let rate = self.config.adaptive_gain * speed * d / (d * d + e * e).sqrt() * y_e;
                self.beta_state += self.ts * rate;
                self.beta_state
            }
        };
        // eq (12) with the signs of docs/model.md, section Guidance:
        // psi_d = gamma_p - beta - atan(y_e / Delta).
        let psi_d = wrap_angle(gamma - beta - (y_e / self.config.delta).atan());
        GuidanceOutput {
            psi_d,
            y_e,
            x_e,
            gamma_p: gamma,
            beta,
            leg: self.leg,
        }
    }
}

/// eq (7) on leg `leg` of `waypoints` (from `waypoints[leg]` to `waypoints[leg + 1]`) at
/// (x, y): (x_e, y_e, gamma_p, the leg's length). The guidance's own frame, and the one the
/// plant judges the path by from the true state (plant-sim's `PathTracker`), so that the two
/// agree to the bit in f64. A leg past the path's end is the unit leg north from the origin.
pub fn leg_frame<T: Real>(waypoints: &[[T; 2]], leg: usize, x: T, y: T) -> (T, T, T, T) {
    let (p0, p1) = match (waypoints.get(leg), waypoints.get(leg + 1)) {
        (Some(a), Some(b)) => (*a, *b),
        _ => ([T::zero(); 2], [T::one(), T::zero()]),
    };
    let (dx, dy) = (p1[0] - p0[0], p1[1] - p0[1]);
    // gamma_p = atan2(dy, dx), not tan^-1 of the ratio, which fails on south and west legs.
    let gamma = dy.atan2(dx);
    let (s, c) = (gamma.sin(), gamma.cos());
    let (ex, ey) = (x - p0[0], y - p0[1]);
    // eq (7): y_e = -(x - x_k) sin gamma_p + (y - y_k) cos gamma_p.
    let y_e = -ex * s + ey * c;
    let x_e = ex * c + ey * s;
    let length = (dx * dx + dy * dy).sqrt();
    (x_e, y_e, gamma, length)
}
