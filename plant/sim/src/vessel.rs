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
}

impl Plant {
    pub fn new(params: VesselParams<f64>, state: VesselState<f64>) -> Result<Self, PlantError> {
        let vessel = Vessel::new(params).ok_or_else(|| PlantError::usage("singular mass matrix"))?;
        Ok(Plant { vessel, state })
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
