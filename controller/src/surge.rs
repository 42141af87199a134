//! Section 3.2: the surge speed MPC, standard (SMPC, eqs (21)-(25)) and model-based
//! decoupling (MBD, eqs (26)-(29)), and the MBD predictor of the added resistance.

use crate::discretize::zoh1;
use crate::heading::HeadingMpc;
use crate::model::SurgeCoefficients;
use crate::mpc::{IncrementalMpc, LinearModel, MpcStep, MpcTuning};
use crate::qp::{QpSettings, QpStatus};
use crate::real::Real;

/// How eq (21) linearizes the surge model (6a).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SurgeModelForm {
    /// The Jacobian at u0: a = a1 + 2 a2 |u0| + 3 a3 u0^2 (-0.547 1/s at 0.8 m/s, a time
    /// constant of 1.83 s). The default.
    Jacobian,
    /// The paper's literal A1 = exp(a1 Ts), a time constant of 35.7 s. The disturbance
    /// estimate of eq (23) absorbs what the model misses either way.
    Literal,
}

impl SurgeModelForm {
    /// Every form, in the order the scenario-file documentation lists them.
    pub const ALL: [SurgeModelForm; 2] = [SurgeModelForm::Jacobian, SurgeModelForm::Literal];

    /// The scenario-file name (`surge.model = "..."`).
    pub const fn name(self) -> &'static str {
        match self {
            SurgeModelForm::Jacobian => "jacobian",
            SurgeModelForm::Literal => "literal",
        }
    }

    /// Looks a form up by its scenario-file name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == s)
    }
}

/// Which surge controller runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SurgeMethod {
    /// Standard MPC: the added resistance is left to the disturbance estimate (eq (23)).
    Smpc,
    /// Model-based decoupling: the added resistance predicted from the heading plan is a
    /// known input of the surge prediction (eqs (26)-(29)).
    Mbd,
}

impl SurgeMethod {
    /// Both methods.
    pub const ALL: [SurgeMethod; 2] = [SurgeMethod::Mbd, SurgeMethod::Smpc];

    /// The command-line name (`--controller mbd|smpc`).
    pub const fn name(self) -> &'static str {
        match self {
            SurgeMethod::Mbd => "mbd",
            SurgeMethod::Smpc => "smpc",
        }
    }

    /// The name in tables and figures ("MBD", "SMPC").
    pub const fn label(self) -> &'static str {
        match self {
            SurgeMethod::Mbd => "MBD",
            SurgeMethod::Smpc => "SMPC",
        }
    }

    /// Looks a method up by its command-line name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == s)
    }
}

/// The surge MPC with prediction horizon NP and control horizon NU (the paper: 30, 5).
#[derive(Clone, Debug)]
pub struct SurgeMpc<T, const NP: usize, const NU: usize> {
    mpc: IncrementalMpc<T, 1, NP, NU>,
    u0: T,
}

impl<T: Real, const NP: usize, const NU: usize> SurgeMpc<T, NP, NU> {
    /// An unconfigured surge MPC.
    pub fn new(settings: QpSettings<T>) -> Self {
        SurgeMpc {
            mpc: IncrementalMpc::new(settings),
            u0: T::zero(),
        }
    }

    /// eq (21): u_{k+1} = A1 u_k + B1 tau_x with A1 = e^{a Ts}, B1 = G a7, G = (e^{a Ts} - 1)/a;
    /// eq (22) augmented. The added resistance pc (an acceleration) enters the state update
    /// with the same G: u_{k+1} = A1 u_k + B1 tau_x + G pc_k + w_k. The printed eq (26b) adds
    /// pc to the output without Ts, which is dimensionally wrong (see docs/model.md, section
    /// Surge MPC and MBD).
    pub fn configure(
        &mut self,
        coeffs: &SurgeCoefficients<T>,
        form: SurgeModelForm,
        u0: T,
        ts: T,
        tuning: MpcTuning<T>,
    ) -> QpStatus {
        let a = match form {
            SurgeModelForm::Jacobian => coeffs.jacobian(u0),
            SurgeModelForm::Literal => coeffs.a1,
        };
        let (a1, g) = zoh1(a, ts);
        let model = LinearModel {
            ad: [[a1]],
            bd: [g * coeffs.a7],
            c: [T::one()],
            e: [g],
            angle_state: None,
        };
        let status = self.mpc.configure(model, tuning);
        if status == QpStatus::Optimal {
            self.u0 = u0;
        }
        status
    }

    /// The operating point of the current model.
    pub fn operating_speed(&self) -> T {
        self.u0
    }

    /// eqs (24)/(28): one step toward u_d. `pc` is the predicted added resistance over the
    /// horizon (MBD) or empty (SMPC). The disturbance update is eq (23) for SMPC and eq (27)
    /// for MBD (the same code: w_k = u_k - (A1 u_{k-1} + B1 tau_{k-1} + G pc_{k-1})).
    pub fn step(&mut self, u: T, u_d: T, tau_x_prev: T, pc: &[T]) -> MpcStep<T> {
        self.mpc.step(&[u], tau_x_prev, u_d, pc)
    }

    /// The underlying incremental MPC.
    pub fn mpc(&self) -> &IncrementalMpc<T, 1, NP, NU> {
        &self.mpc
    }

    /// Forgets the disturbance estimate and the previous sample.
    pub fn reset(&mut self) {
        self.mpc.reset();
    }
}

/// Section 3.2, steps (1)-(3): the added resistance pc_{k+j}, j = 0..NPU-1, predicted from
/// the heading plan.
/// (1) roll the optimal dtau_z* through the heading model (15a) to predict v, r;
/// (2) pc_k = a4 v_k r_k + a5 r_k^2 from the measured v_k, r_k;
/// (3) pc_{k+j} = a4 v_{k+j} r_{k+j} + a5 r_{k+j}^2 from the predicted ones.
/// Beyond the heading horizon the last value is held.
pub fn added_resistance<T: Real, const NP: usize, const NU: usize, const NPU: usize>(
    heading: &HeadingMpc<T, NP, NU>,
    coeffs: &SurgeCoefficients<T>,
    v: T,
    r: T,
    psi: T,
    tau_z_prev: T,
    out: &mut [T; NPU],
) {
    let mut states = [[T::zero(); 3]; NPU];
    heading
        .mpc()
        .predict_states(&[v, r, psi], tau_z_prev, &mut states);
    let mut last = coeffs.added_resistance(v, r);
    for (j, pc) in out.iter_mut().enumerate() {
        if j == 0 {
            *pc = last;
            continue;
        }
        if j <= NP {
            if let Some(s) = states.get(j - 1) {
                last = coeffs.added_resistance(s[0], s[1]);
            }
        }
        *pc = last;
    }
}
