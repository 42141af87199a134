//! The whole controller of Figure 1: guidance, heading MPC, MBD predictor, surge MPC; or,
//! as the baseline ([`ControllerKind::Coupled`]), guidance and the coupled MPC of
//! [`coupled`](crate::coupled). One value owns every buffer; [`Controller::step`] allocates nothing and never panics on
//! bad input: it reports a status.

use crate::coupled::{CoupledMpc, CoupledStages};
use crate::decoupled::Decoupled;
use crate::guidance::{Guidance, GuidanceConfig, GuidanceError, GuidanceOutput, MAX_WAYPOINTS};
use crate::heading::HeadingMpc;
use crate::model::{SurgeCoefficients, Vessel, VesselParams};
use crate::mpc::MpcTuning;
use crate::qp::{QpInfo, QpSettings, QpStatus};
use crate::real::Real;
use crate::surge::{SurgeModelForm, SurgeMpc};
use crate::variant::{Models, TickInput, Variant};

/// Plausibility limit of the measured position |x|, |y|, m (10,000 km).
///
/// This and the three limits below are the plausibility limits of a measurement: beyond
/// them it is refused like a NaN ([`StepStatus::InvalidMeasurement`]). A finite but absurd
/// value (1e300 m/s) would otherwise overflow the predictions and, through the adaptive LOS
/// integrator, poison every later tick.
pub const MAX_POSITION: f64 = 1.0e7;
/// Plausibility limit of the measured body velocities |u|, |v|, m/s (CyberShip II, a 1.255 m
/// model, runs below 1 m/s).
pub const MAX_SPEED: f64 = 50.0;
/// Plausibility limit of the measured yaw rate |r|, rad/s.
pub const MAX_YAW_RATE: f64 = 50.0;
/// Plausibility limit of the measured heading |psi|, rad (psi may be unwrapped; 1e6 rad is
/// ~160,000 turns).
pub const MAX_HEADING: f64 = 1.0e6;

/// The longest gap between two measurements, in sample times Ts, that is not a time jump
/// ([`StepStatus::TimeJump`]): 10 ticks, 1 s at the paper's Ts = 0.1 s.
pub const MAX_SAMPLE_GAP: f64 = 10.0;

/// How many sample times before a scheduled change of the commanded speed the controller
/// starts building the new operating point's heading model, factor and QP setup (it needs
/// 1 + ceil(NP / [`FACTOR_ROWS_PER_TICK`]) + 2 ticks: 10 for the paper's NP = 70).
pub const PREPARE_AHEAD_TICKS: usize = 16;

/// Rows of Theta folded into the factor being prepared per tick (each costs about NU^2
/// multiply-adds: 10 rows are about a tenth of a re-linearization's work).
pub const FACTOR_ROWS_PER_TICK: usize = 10;

/// Capacity of the speed schedule [`ControllerConfig::speed`] (the paper's scenario uses 2
/// steps).
pub const MAX_SPEED_STEPS: usize = 16;

/// The paper's heading prediction horizon Np = 70 samples (7 s at Ts = 0.1 s), eq (18).
///
/// The paper's horizons: heading Np = 70, Nu = 30; surge Npu = 30, Nuu = 5.
pub const PAPER_NP: usize = 70;
/// The paper's heading control horizon Nu = 30 samples: the number of increments dtau_z
/// the heading QP (20) optimizes; later increments are held at zero.
pub const PAPER_NU: usize = 30;
/// The paper's surge prediction horizon Npu = 30 samples (3 s at Ts = 0.1 s), eq (24) / (28);
/// also the length of MBD's predicted added resistance sequence pc.
pub const PAPER_NPU: usize = 30;
/// The paper's surge control horizon Nuu = 5 samples: the number of increments dtau_x the
/// surge QP optimizes.
pub const PAPER_NUU: usize = 5;
/// The coupled MPC's QP variables, [`PAPER_NU`] + [`PAPER_NUU`]: the increments of both
/// inputs in one QP (docs/model.md, eq (C10)).
pub const PAPER_NC: usize = PAPER_NU + PAPER_NUU;

/// Which controller runs: the one choice every tool reads (the command line's
/// `--controller`, the scenario file's `controller`, the wire protocol's config frame, the
/// columns of `compare`, the figures and `hil`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ControllerKind {
    /// Standard MPC: heading MPC and surge MPC apart; the added resistance is left to the
    /// surge MPC's disturbance estimate (eq (23)).
    Smpc,
    /// Model-based decoupling: the added resistance predicted from the heading plan is a
    /// known input of the surge prediction (eqs (26)-(29)).
    Mbd,
    /// The coupled MPC (not in the paper): one QP over both inputs, re-linearized along its
    /// predicted trajectory every tick (docs/model.md, eqs (C1)-(C11)); the baseline.
    Coupled,
}

impl ControllerKind {
    /// Every controller, in the order of the tables, figures and sweeps (the two of the
    /// paper, then the baseline).
    pub const ALL: [ControllerKind; 3] = [ControllerKind::Smpc, ControllerKind::Mbd, ControllerKind::Coupled];

    /// The command-line name (`--controller mbd|smpc|coupled`).
    pub const fn name(self) -> &'static str {
        match self {
            ControllerKind::Mbd => "mbd",
            ControllerKind::Smpc => "smpc",
            ControllerKind::Coupled => "coupled",
        }
    }

    /// The name in tables and figures ("MBD", "SMPC", "Coupled").
    pub const fn label(self) -> &'static str {
        match self {
            ControllerKind::Mbd => "MBD",
            ControllerKind::Smpc => "SMPC",
            ControllerKind::Coupled => "Coupled",
        }
    }

    /// Looks a controller up by its command-line name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == s)
    }
}

/// The controller with the paper's sizes ([`PAPER_NP`], [`PAPER_NU`], [`PAPER_NPU`],
/// [`PAPER_NUU`]). About 43 KB in f32 and twice that in f64 (the largest variant, the coupled MPC): box it on a host
/// (`Box::new(PaperController::<f64>::new(config)?)`) rather than keep it on a thread's stack.
pub type PaperController<T> = Controller<T, PAPER_NP, PAPER_NU, PAPER_NPU, PAPER_NUU, PAPER_NC>;

/// Everything the controller is configured with. [`selftest::paper_config`](crate::selftest::paper_config)
/// builds the paper's section 4 configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerConfig<T> {
    /// The vessel parameters (Table 1) the controller's models are derived from: the MPC
    /// models of eqs (13), (21) and MBD's coefficients a4, a5 of eq (6a).
    pub params: VesselParams<T>,
    /// Sample time Ts, s (the paper: 0.1 s). The control tick, and the ZOH interval of
    /// eqs (14) and (21).
    pub ts: T,
    /// Which controller runs: SMPC (eqs (21)-(25)), MBD (eqs (26)-(29)) or the coupled MPC
    /// (docs/model.md, eqs (C1)-(C11)).
    pub method: ControllerKind,
    /// Way-points (NED, m): x north, y east. At least two, consecutive ones distinct.
    pub waypoints: heapless::Vec<[T; 2], MAX_WAYPOINTS>,
    /// Commanded speed steps [t, u_d] (s, m/s), ascending in t. The first step's u_d also
    /// holds before its t; each change of u_d re-linearizes both MPCs at the new speed.
    pub speed: heapless::Vec<[T; 2], MAX_SPEED_STEPS>,
    /// LOS guidance parameters, eq (12).
    pub guidance: GuidanceConfig<T>,
    /// Heading MPC weights and rudder limits (eqs (16), (17)): y = psi in rad, tau = tau_z in N.
    pub heading: MpcTuning<T>,
    /// Surge MPC weights and propeller limits (eqs (24), (25)): y = u in m/s, tau = tau_x in N.
    pub surge: MpcTuning<T>,
    /// How eq (21) linearizes the surge model (6a): the Jacobian at the commanded speed (the
    /// default) or the paper's literal A1 = exp(a1 Ts).
    pub surge_model: SurgeModelForm,
    /// Settings of both active-set QP solvers.
    pub qp: QpSettings<T>,
}

/// Why a configuration was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConfigError {
    /// The way-point list was refused (too few, too many, a zero-length leg, or not finite).
    Guidance(GuidanceError),
    /// The mass matrix is singular.
    Model,
    /// Ts not positive and finite.
    SampleTime,
    /// The speed schedule is empty, not ascending, or not finite.
    SpeedSchedule,
    /// A tuning value is not positive and finite (which one: "heading" or "surge").
    Tuning(&'static str),
    /// The heading or surge Hessian could not be set up.
    Qp(&'static str, QpStatus),
    /// The coupled MPC's sizes do not fit together (NC = NU + NUU, NU <= NP, NUU <= NPU <= NP),
    /// or the crate was built with its feature `no-coupled`.
    Sizes,
}

/// A measurement of the full state at time t: eta = [x, y, psi] and nu = [u, v, r] of
/// eq (1), the same quantities as [`VesselState`](crate::model::VesselState).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Measurement<T> {
    /// Time of the measurement, s. Consecutive measurements must be about one Ts apart
    /// (more than Ts/2, less than [`MAX_SAMPLE_GAP`] Ts), else the tick is a
    /// [`StepStatus::TimeJump`].
    pub t: T,
    /// North position, m (NED).
    pub x: T,
    /// East position, m (NED).
    pub y: T,
    /// Heading psi, rad, clockwise from north (may be unwrapped: the heading MPC wraps the
    /// error, not the angle).
    pub psi: T,
    /// Surge speed u (body x, forward), m/s.
    pub u: T,
    /// Sway speed v (body y, starboard), m/s.
    pub v: T,
    /// Yaw rate r, rad/s.
    pub r: T,
}

impl<T: Copy> Measurement<T> {
    /// The measurement of the full state [x, y, psi, u, v, r] (the order of
    /// [`VesselState::to_array`](crate::model::VesselState::to_array)) at time t: what a
    /// simulation's perfect sensor gives.
    pub fn of_state(t: T, s: [T; 6]) -> Self {
        let [x, y, psi, u, v, r] = s;
        Measurement {
            t,
            x,
            y,
            psi,
            u,
            v,
            r,
        }
    }
}

/// The actuator command [tau_x, tau_z] of eq (5), held by the plant over the next Ts.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Command<T> {
    /// Force of each of the two main propellers, N: B of eq (5) makes it a surge force
    /// 2 tau_x. Limited by [`ControllerConfig::surge`] (|tau_x| <= tau_max, and per tick
    /// |dtau_x| <= dtau_max, eq (25)).
    pub tau_x: T,
    /// Lateral force of each of the two rudders, N: B of eq (5) makes it a sway force
    /// 2 tau_z and a yaw moment -(|lxR1| + |lxR2|) tau_z, N m. Limited by
    /// [`ControllerConfig::heading`] (eq (17)).
    pub tau_z: T,
}

/// How a step went.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum StepStatus {
    /// Both QPs optimal.
    #[default]
    Ok,
    /// A QP failed (neither optimal nor stopped by its budget); its increment came from the
    /// fallback (the previous plan, shifted and clamped).
    QpFallback,
    /// The measurement held a NaN or infinite value, or one beyond the plausibility limits
    /// ([`MAX_POSITION`], [`MAX_SPEED`], [`MAX_YAW_RATE`], [`MAX_HEADING`]): a safe command
    /// was returned and the controller state was not touched.
    InvalidMeasurement,
    /// An operating-point change could not be set up; the previous models stay in use.
    ReconfigureFailed,
    /// The measurement's time went backwards, repeated (less than half a sample time after
    /// the previous one) or jumped ahead by more than [`MAX_SAMPLE_GAP`] sample times: a
    /// safe command was returned and the disturbance estimates were reset, so the next
    /// regular tick starts them afresh.
    TimeJump,
    /// A QP used up its budget of working-set changes ([`QpSettings::max_iter`]): its
    /// increment is the solver's last iterate made feasible, and the next tick resumes the
    /// solve (see [`crate::mpc::MpcStep::budget_exit`]). The command meets every limit.
    BudgetExit,
}

/// A source of time for per-stage timing (a monotonic clock on the host, a cycle counter on
/// an MCU, or [`NoClock`]).
pub trait Clock {
    /// A monotonic reading, nominally in ns. The controller only takes differences of two
    /// readings, so any monotonic unit works (the Cortex-M4F firmware returns core clock
    /// cycles); the `*_ns` fields of [`Telemetry`] are then in that unit.
    fn now_ns(&mut self) -> u64;
}

/// A clock that always reads 0 (no timing).
#[derive(Clone, Copy, Debug, Default)]
pub struct NoClock;

impl Clock for NoClock {
    fn now_ns(&mut self) -> u64 {
        0
    }
}

/// What one tick computed, beside the command. On a tick that returned a safe command
/// ([`StepStatus::InvalidMeasurement`], [`StepStatus::TimeJump`]) only the current leg,
/// the way-points reached and the commanded speed are filled in; the rest is zero.
#[derive(Clone, Copy, Debug, Default)]
pub struct Telemetry<T> {
    /// The guidance of this tick: desired heading psi_d (eq (12)), cross-track error y_e
    /// (eq (7)), the current leg.
    pub guidance: GuidanceOutput<T>,
    /// The commanded surge speed u_d at this tick, m/s (from [`ControllerConfig::speed`]).
    pub u_d: T,
    /// The added resistance pc_k used at this tick, m/s^2 (an acceleration, a4 v r + a5 r^2
    /// of eq (6a); 0 for SMPC).
    pub pc: T,
    /// What the heading QP (20) did: status, working-set changes, active constraints.
    pub heading_qp: QpInfo,
    /// What the surge QP (eq (24) / (28)) did.
    pub surge_qp: QpInfo,
    /// The heading QP failed: tau_z came from the previous plan, shifted and clamped.
    pub heading_fallback: bool,
    /// The surge QP failed: tau_x came from the previous plan, shifted and clamped.
    pub surge_fallback: bool,
    /// The heading QP used up its budget: tau_z came from its last iterate made feasible.
    pub heading_budget_exit: bool,
    /// The surge QP used up its budget: tau_x came from its last iterate made feasible.
    pub surge_budget_exit: bool,
    /// The MPC models were re-linearized at this tick (operating-point change).
    pub reconfigured: bool,
    /// This tick built part of the next operating point's model and factor ahead
    /// ([`PREPARE_AHEAD_TICKS`]).
    pub prepared_ahead: bool,
    /// Way-points after the start reached so far (see
    /// [`Guidance::waypoints_reached`](crate::guidance::Guidance::waypoints_reached)): all
    /// of them, `waypoints.len() - 1`, once the final one is reached.
    pub waypoints_reached: usize,
    /// Time of the heading MPC step (disturbance update, free response, QP), in
    /// [`Clock`] units (0 with [`NoClock`]).
    pub heading_solve_ns: u64,
    /// Time of MBD's added-resistance predictor, in [`Clock`] units.
    pub predictor_ns: u64,
    /// Time of the surge MPC step, in [`Clock`] units.
    pub surge_solve_ns: u64,
    /// The coupled MPC's stages, in [`Clock`] units (its whole step is `heading_solve_ns`;
    /// zero for SMPC and MBD).
    pub coupled: CoupledStages,
}

/// The result of one tick.
#[derive(Clone, Copy, Debug, Default)]
pub struct StepOutput<T> {
    /// The command to apply until the next tick; within the limits of both tunings, on
    /// every status.
    pub command: Command<T>,
    /// How the tick went.
    pub status: StepStatus,
    /// What the tick computed.
    pub telemetry: Telemetry<T>,
}

/// The path-following controller (MBD, SMPC or the coupled MPC, [`ControllerKind`]) with
/// heading horizons NP, NU, surge horizons NPU, NUU, and NC = NU + NUU variables of the
/// coupled QP.
#[derive(Clone, Debug)]
pub struct Controller<
    T,
    const NP: usize,
    const NU: usize,
    const NPU: usize,
    const NUU: usize,
    const NC: usize,
> {
    config: ControllerConfig<T>,
    vessel: Vessel<T>,
    coeffs: SurgeCoefficients<T>,
    guidance: Guidance<T>,
    /// The state of the controller that runs (`config.method`).
    variant: Variant<T, NP, NU, NPU, NUU, NC>,
    last: Command<T>,
    /// The speed both MPCs are linearized at.
    operating_speed: T,
    /// A commanded speed whose re-linearization failed (not retried).
    failed_speed: Option<T>,
    /// Time of the previous measurement.
    last_t: Option<T>,
}

impl<T: Real, const NP: usize, const NU: usize, const NPU: usize, const NUU: usize, const NC: usize>
    Controller<T, NP, NU, NPU, NUU, NC>
{
    /// Builds the controller: derives the model coefficients, linearizes and discretizes at
    /// the first commanded speed, and factors both Hessians.
    pub fn new(config: ControllerConfig<T>) -> Result<Self, ConfigError> {
        if !(config.ts > T::zero() && config.ts.is_finite()) {
            return Err(ConfigError::SampleTime);
        }
        let speed_ok = !config.speed.is_empty()
            && config.speed.iter().all(|s| s[0].is_finite() && s[1].is_finite())
            && config.speed.windows(2).all(|w| w[0][0] < w[1][0]);
        if !speed_ok {
            return Err(ConfigError::SpeedSchedule);
        }
        let tuning_ok = |t: &MpcTuning<T>| {
            [t.q, t.r, t.tau_max, t.dtau_max]
                .iter()
                .all(|v| v.is_finite() && *v > T::zero())
        };
        if !tuning_ok(&config.heading) {
            return Err(ConfigError::Tuning("heading"));
        }
        if !tuning_ok(&config.surge) {
            return Err(ConfigError::Tuning("surge"));
        }
        let vessel = Vessel::new(config.params).ok_or(ConfigError::Model)?;
        let coeffs = vessel.surge_coefficients();
        let guidance =
            Guidance::new(config.guidance, &config.waypoints, config.ts).map_err(ConfigError::Guidance)?;
        let variant = match config.method {
            ControllerKind::Smpc | ControllerKind::Mbd => Variant::Decoupled(Decoupled::new(config.qp)),
            ControllerKind::Coupled => {
                if !CoupledMpc::<T, NP, NU, NPU, NUU, NC>::SIZES_OK {
                    return Err(ConfigError::Sizes);
                }
                Variant::Coupled(
                    CoupledMpc::new(config.qp, config.heading, config.surge, config.ts)
                        .ok_or(ConfigError::Sizes)?,
                )
            }
        };
        let mut ctl = Controller {
            variant,
            config,
            vessel,
            coeffs,
            guidance,
            last: Command::default(),
            operating_speed: T::zero(),
            failed_speed: None,
            last_t: None,
        };
        let u0 = ctl.config.speed.first().map_or(T::zero(), |s| s[1]);
        ctl.configure_models(u0)?;
        Ok(ctl)
    }

    /// Linearizes both MPCs at the operating speed u0 and factors their Hessians (the
    /// coupled MPC re-linearizes every tick instead: nothing to do).
    fn configure_models(&mut self, u0: T) -> Result<(), ConfigError> {
        let models = Models {
            config: &self.config,
            vessel: &self.vessel,
            coeffs: &self.coeffs,
        };
        self.variant.configure(&models, u0)?;
        self.operating_speed = u0;
        Ok(())
    }

    /// The configuration.
    pub fn config(&self) -> &ControllerConfig<T> {
        &self.config
    }

    /// The surge coefficients of eq (6a) derived from the model.
    pub fn surge_coefficients(&self) -> &SurgeCoefficients<T> {
        &self.coeffs
    }

    /// The vessel model the controller was built on.
    pub fn vessel(&self) -> &Vessel<T> {
        &self.vessel
    }

    /// The heading MPC (SMPC and MBD; `None` for the coupled MPC).
    pub fn heading(&self) -> Option<&HeadingMpc<T, NP, NU>> {
        match &self.variant {
            Variant::Decoupled(d) => Some(&d.heading),
            Variant::Coupled(_) => None,
        }
    }

    /// The surge MPC (SMPC and MBD; `None` for the coupled MPC).
    pub fn surge(&self) -> Option<&SurgeMpc<T, NPU, NUU>> {
        match &self.variant {
            Variant::Decoupled(d) => Some(&d.surge),
            Variant::Coupled(_) => None,
        }
    }

    /// The coupled MPC (`None` for SMPC and MBD).
    pub fn coupled(&self) -> Option<&CoupledMpc<T, NP, NU, NPU, NUU, NC>> {
        match &self.variant {
            Variant::Coupled(c) => Some(c),
            Variant::Decoupled(_) => None,
        }
    }

    /// The guidance.
    pub fn guidance(&self) -> &Guidance<T> {
        &self.guidance
    }

    /// The predicted added resistance sequence of the last MBD step, NPU long (empty for
    /// the coupled MPC, which has no such sequence: its prediction holds the coupling itself).
    pub fn added_resistance_plan(&self) -> &[T] {
        match &self.variant {
            Variant::Decoupled(d) => &d.pc,
            Variant::Coupled(_) => &[],
        }
    }

    /// The last command.
    pub fn last_command(&self) -> Command<T> {
        self.last
    }

    /// The commanded speed at time t: the last step at or before t (the first before any).
    pub fn commanded_speed(&self, t: T) -> T {
        let mut u_d = self.config.speed.first().map_or(T::zero(), |s| s[1]);
        for s in self.config.speed.iter() {
            if s[0] <= t {
                u_d = s[1];
            }
        }
        u_d
    }

    /// A command that respects the rate limits and moves toward zero: returned when the
    /// measurement cannot be used.
    fn safe_command(&self) -> Command<T> {
        let toward_zero = |tau: T, rate: T| {
            let t = tau - tau.max(-rate).min(rate);
            if t.is_finite() {
                t
            } else {
                T::zero()
            }
        };
        Command {
            tau_x: toward_zero(self.last.tau_x, self.config.surge.dtau_max),
            tau_z: toward_zero(self.last.tau_z, self.config.heading.dtau_max),
        }
    }

    /// One control tick: measurement -> guidance -> heading MPC -> MBD predictor -> surge
    /// MPC -> command (the data path of the paper's Figure 1; how the heading plan feeds the
    /// surge MPC: docs/model.md, section Surge MPC and MBD).
    pub fn step<C: Clock>(&mut self, m: &Measurement<T>, clock: &mut C) -> StepOutput<T> {
        let mut out = StepOutput::default();
        let within = |v: T, limit: f64| v.is_finite() && v.abs() <= T::of(limit);
        let plausible = m.t.is_finite()
            && within(m.x, MAX_POSITION)
            && within(m.y, MAX_POSITION)
            && within(m.psi, MAX_HEADING)
            && within(m.u, MAX_SPEED)
            && within(m.v, MAX_SPEED)
            && within(m.r, MAX_YAW_RATE);
        // A refused tick still reports where along the path the controller is (a logger
        // reading these must not see the progress fall back to leg 0).
        out.telemetry.guidance.leg = self.guidance.leg();
        out.telemetry.waypoints_reached = self.guidance.waypoints_reached();
        out.telemetry.u_d = self.commanded_speed(m.t);
        if !plausible {
            out.status = StepStatus::InvalidMeasurement;
            out.command = self.safe_command();
            self.last = out.command;
            log::warn!("controller: measurement non-finite or beyond the plausibility limits, safe command");
            return out;
        }
        if let Some(prev) = self.last_t {
            let dt = m.t - prev;
            let ts = self.config.ts;
            // Backwards or a repeat; or a gap longer than MAX_SAMPLE_GAP samples. A few missed
            // samples (a controller node that fell behind answers the newest state) are
            // tolerated: the disturbance estimate absorbs one irregular step.
            if !(dt > ts * T::of(0.5) && dt < ts * T::of(MAX_SAMPLE_GAP)) {
                self.last_t = Some(m.t);
                self.variant.reset();
                out.status = StepStatus::TimeJump;
                out.command = self.safe_command();
                self.last = out.command;
                log::warn!(
                    "controller: time jump of {} s (Ts = {} s), safe command, estimators reset",
                    dt.as_f64(),
                    ts.as_f64()
                );
                return out;
            }
        }
        self.last_t = Some(m.t);

        // Operating point: re-linearize when the commanded speed changes.
        let u_d = out.telemetry.u_d;
        if !self.variant.at_operating_point(u_d) && self.failed_speed != Some(u_d) {
            if self.configure_models(u_d).is_ok() {
                out.telemetry.reconfigured = true;
                self.failed_speed = None;
            } else {
                // Back to the operating point that worked (it set up before, so it does
                // again), and do not retry this speed every tick.
                let old = self.operating_speed;
                let _ = self.configure_models(old);
                self.failed_speed = Some(u_d);
                log::warn!("controller: re-linearization at the new speed failed; keeping the old models");
            }
        }
        if self.failed_speed == Some(u_d) {
            out.status = StepStatus::ReconfigureFailed;
        }

        // Guidance, eqs (7), (12).
        let g = self.guidance.step(m.x, m.y, m.u, m.v);
        out.telemetry.guidance = g;
        out.telemetry.waypoints_reached = self.guidance.waypoints_reached();

        // The variant's tick: heading MPC, MBD predictor and surge MPC, or the coupled MPC.
        let input = TickInput {
            models: Models {
                config: &self.config,
                vessel: &self.vessel,
                coeffs: &self.coeffs,
            },
            m,
            g,
            guidance: &self.guidance,
            u_d,
            last: self.last,
        };
        let tick = self.variant.tick(&input, clock, &mut out.telemetry);
        let tm = &out.telemetry;
        if tick.fallback && out.status == StepStatus::Ok {
            out.status = StepStatus::QpFallback;
            log::warn!(
                "controller: QP fallback at t = {} (heading {:?}, surge {:?})",
                m.t.as_f64(),
                tm.heading_qp.status,
                tm.surge_qp.status
            );
        } else if tick.budget_exit && out.status == StepStatus::Ok {
            out.status = StepStatus::BudgetExit;
        }
        out.command = tick.command();
        self.last = out.command;

        // The next operating point, ahead of its time (after the command: the tick's
        // latency is unchanged).
        out.telemetry.prepared_ahead = self.prepare_next_operating_point(m.t);
        out
    }

    /// The next change of the commanded speed after t, if it comes within
    /// [`PREPARE_AHEAD_TICKS`] sample times, is prepared a slice per tick
    /// ([`Decoupled::prepare`] says how). Returns whether this tick did any of that work.
    fn prepare_next_operating_point(&mut self, t: T) -> bool {
        let ts = self.config.ts;
        let horizon = t + ts * T::of(PREPARE_AHEAD_TICKS as f64);
        let next = self
            .config
            .speed
            .iter()
            .find(|s| s[0] > t && s[0] <= horizon)
            .map(|s| s[1]);
        let Some(u) = next.filter(|&u| u != self.operating_speed && self.failed_speed != Some(u)) else {
            return false;
        };
        let Variant::Decoupled(d) = &mut self.variant else {
            return false;
        };
        let models = Models {
            config: &self.config,
            vessel: &self.vessel,
            coeffs: &self.coeffs,
        };
        let (worked, failed) = d.prepare(&models, u);
        // A model that cannot be prepared is left to the change itself, which reports it
        // (ReconfigureFailed); it is not tried again every tick.
        if failed {
            self.failed_speed = Some(u);
        }
        worked
    }
}
