//! The plant: the CyberShip II vessel of eq (1b) integrated with RK4 at 0.01 s, its inputs
//! held over each controller tick, and the seeded disturbances of section 4.

use crate::error::PlantError;
use crate::scenario::{Disturbance, Scenario};
use controller::{Vessel, VesselParams, VesselState};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// The plant's integration step, s.
pub const RK4_STEP: f64 = 0.01;

/// The seeded disturbance of section 4: band-limited white noise of power P (samples
/// N(0, P / Ts), held for one tick) on the weighted channels plus a constant force.
pub struct DisturbanceSource {
    spec: Option<Disturbance>,
    rng: ChaCha8Rng,
    normal: Normal<f64>,
}

impl DisturbanceSource {
    pub fn new(spec: Option<Disturbance>, ts: f64, seed_override: Option<u64>) -> Result<Self, PlantError> {
        let seed = seed_override.or(spec.as_ref().map(|d| d.seed)).unwrap_or(0);
        let sigma = spec.as_ref().map_or(0.0, |d| (d.noise_power / ts).sqrt());
        let normal = Normal::new(0.0, sigma)
            .map_err(|e| PlantError::usage(format!("disturbance.noise_power: {e}")))?;
        Ok(DisturbanceSource {
            spec,
            rng: ChaCha8Rng::seed_from_u64(seed),
            normal,
        })
    }

    /// The generalized force [surge N, sway N, yaw N m] for the next tick.
    pub fn sample(&mut self) -> Vector3<f64> {
        let Some(d) = &self.spec else {
            return Vector3::zeros();
        };
        let mut f = Vector3::new(d.constant[0], d.constant[1], d.constant[2]);
        for i in 0..3 {
            // Draw for every channel, weighted, so a channel's weight never shifts the others' draws.
            let n = self.normal.sample(&mut self.rng);
            f[i] += d.noise_channels[i] * n;
        }
        f
    }
}

/// The plant: holds [tau_x, tau_z] and the external force for one interval of length `ts`
/// and integrates eq (1b) with RK4 at 0.01 s.
pub struct Plant {
    pub vessel: Vessel<f64>,
    pub state: VesselState<f64>,
    /// The parameters the plant was built with (a `plant_change` fault scales a copy).
    params: VesselParams<f64>,
    /// The factors on (mass and inertia, damping) in effect: (1, 1) unchanged.
    change: (f64, f64),
}

impl Plant {
    pub fn new(params: VesselParams<f64>, state: VesselState<f64>) -> Result<Self, PlantError> {
        let vessel = Vessel::new(params).ok_or_else(|| PlantError::usage("singular mass matrix"))?;
        Ok(Plant {
            vessel,
            state,
            params,
            change: (1.0, 1.0),
        })
    }

    /// The plant with its rigid-body mass and inertia (m, Iz) scaled by `mass` and every
    /// damping coefficient of eq (4) by `damping` (a `plant_change` fault; `None` or (1, 1):
    /// the plant as built). The added masses, the centre of gravity and the rudders' arms
    /// stay: the hull's shape is the same, its loading and its fouling are not.
    pub fn set_change(&mut self, change: Option<(f64, f64)>) -> Result<(), PlantError> {
        let change = change.unwrap_or((1.0, 1.0));
        if change == self.change {
            return Ok(());
        }
        let (m, d) = change;
        let mut p = self.params;
        p.m *= m;
        p.iz *= m;
        for c in [
            &mut p.x_u,
            &mut p.x_absu_u,
            &mut p.x_uuu,
            &mut p.y_v,
            &mut p.y_absv_v,
            &mut p.y_absr_v,
            &mut p.y_r,
            &mut p.y_absv_r,
            &mut p.y_absr_r,
            &mut p.n_v,
            &mut p.n_absv_v,
            &mut p.n_absr_v,
            &mut p.n_r,
            &mut p.n_absv_r,
            &mut p.n_absr_r,
        ] {
            *c *= d;
        }
        self.vessel = Vessel::new(p)
            .ok_or_else(|| PlantError::run(format!("plant_change ({m}, {d}): singular mass matrix")))?;
        self.change = change;
        Ok(())
    }

    /// Advances by `dt` as [`advance`](Self::advance), in a current of velocity `current`
    /// over ground (NED [north, east] m/s) if one flows: the hull's forces then act on its
    /// velocity relative to the water, nu_r = nu - R(psi)^T V_c, as in Fossen's models for
    /// an irrotational constant current (M nu_r' + C(nu_r) nu_r + D(nu_r) nu_r = tau, and
    /// nu_c' = [r v_c, -r u_c, 0] in the body frame); the state stays over ground. No
    /// current: exactly [`advance`](Self::advance).
    pub fn advance_in(
        &mut self,
        tau_x: f64,
        tau_z: f64,
        tau_ext: Vector3<f64>,
        current: Option<[f64; 2]>,
        dt: f64,
    ) {
        let Some(vc) = current else {
            return self.advance(tau_x, tau_z, tau_ext, dt);
        };
        let n = ((dt / RK4_STEP) - 1e-9).ceil().max(1.0) as usize;
        let h = dt / n as f64;
        let f = |s: &[f64; 6]| -> [f64; 6] {
            let (sp, cp) = s[2].sin_cos();
            let (uc, vcb) = (cp * vc[0] + sp * vc[1], -sp * vc[0] + cp * vc[1]);
            let a =
                self.vessel
                    .acceleration(Vector3::new(s[3] - uc, s[4] - vcb, s[5]), tau_x, tau_z, tau_ext);
            [
                s[3] * cp - s[4] * sp,
                s[3] * sp + s[4] * cp,
                s[5],
                a[0] + s[5] * vcb,
                a[1] - s[5] * uc,
                a[2],
            ]
        };
        let mut s = self.state.to_array();
        for _ in 0..n {
            let at = |s: &[f64; 6], k: &[f64; 6], c: f64| core::array::from_fn(|i| s[i] + c * k[i]);
            let k1 = f(&s);
            let k2 = f(&at(&s, &k1, 0.5 * h));
            let k3 = f(&at(&s, &k2, 0.5 * h));
            let k4 = f(&at(&s, &k3, h));
            s = core::array::from_fn(|i| s[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        }
        self.state = VesselState::from_array(s);
    }

    /// The plant of a scenario at its initial state, with its seeded disturbance source
    /// (`seed` overrides the scenario's).
    pub fn for_scenario(
        scenario: &Scenario,
        seed: Option<u64>,
    ) -> Result<(Self, DisturbanceSource), PlantError> {
        let plant = Plant::new(
            VesselParams::named(scenario.param_set()),
            scenario.initial_state(),
        )?;
        let dist = DisturbanceSource::new(scenario.disturbance.clone(), scenario.ts, seed)?;
        Ok((plant, dist))
    }

    /// Advances by `dt` with zero-order-hold inputs: ceil(dt / 0.01) equal RK4 steps.
    pub fn advance(&mut self, tau_x: f64, tau_z: f64, tau_ext: Vector3<f64>, dt: f64) {
        let n = ((dt / RK4_STEP) - 1e-9).ceil().max(1.0) as usize;
        let h = dt / n as f64;
        for _ in 0..n {
            self.state = self.vessel.rk4_step(&self.state, tau_x, tau_z, tau_ext, h);
        }
    }
}

/// Why the plant state at time t is unusable, if it is: a non-finite value ends the run
/// (its rows so far are kept and written).
pub fn non_finite(s: &VesselState<f64>, t: f64) -> Option<String> {
    const NAMES: [&str; 6] = ["x", "y", "psi", "u", "v", "r"];
    let a = s.to_array();
    let i = a.iter().position(|v| !v.is_finite())?;
    Some(format!(
        "the plant state became non-finite at t = {t:.2} s ({} = {})",
        NAMES[i], a[i]
    ))
}
