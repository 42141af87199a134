//! CyberShip II, 3 DOF: Table 1 parameters, the matrix model of eqs (1)-(5), and the
//! coefficients and linearizations the controllers are built on (eqs (6), (13), (21)).
//!
//! Every coefficient is *derived* here from M, C(nu), D(nu) and B by evaluating the
//! matrix model, never typed in, so a change of Table 1 carries through.

use crate::real::Real;
use nalgebra::{Matrix3, Vector3};

/// Table 1 of the paper (Skjetne 2005, CyberShip II), SI units, angles in rad.
///
/// The hydrodynamic derivatives carry the usual sign (damping and added mass negative):
/// M of eq (3) subtracts the added masses, D(nu) of eq (4) negates the damping terms.
/// Rust names spell the notation out: `x_absu_u` is X_|u|u, `y_vdot` is Y_v' (the
/// derivative with respect to v-dot).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VesselParams<T> {
    /// Rigid-body mass m, kg (23.8).
    pub m: T,
    /// Moment of inertia about the z axis Iz, kg m^2 (1.76 in [`ParamSet::Cs2`], the printed
    /// 17.6 in [`ParamSet::Cs2TableLiteral`]).
    pub iz: T,
    /// Longitudinal position of the centre of gravity xg, m (body x, forward of the origin).
    pub xg: T,
    /// Surge added mass X_u', kg (a hydrodynamic derivative: negative; M11 = m - X_u').
    pub x_udot: T,
    /// Linear surge damping X_u, kg/s (negative; d11 of eq (4)).
    pub x_u: T,
    /// Quadratic surge damping X_|u|u, kg/m (negative; d11 of eq (4)).
    pub x_absu_u: T,
    /// Cubic surge damping X_uuu, kg s/m^2 (negative; d11 of eq (4)).
    pub x_uuu: T,
    /// Sway added mass Y_v', kg (negative; M22 = m - Y_v').
    pub y_vdot: T,
    /// Sway added mass due to yaw acceleration Y_r', kg m (M23 = m xg - Y_r').
    pub y_rdot: T,
    /// Linear sway damping Y_v, kg/s (d22 of eq (4)).
    pub y_v: T,
    /// Sway damping Y_|v|v, kg/m (d22 of eq (4)).
    pub y_absv_v: T,
    /// Sway damping Y_|r|v, kg (the coefficient of |r| v; d22 of eq (4)).
    pub y_absr_v: T,
    /// Linear sway damping due to yaw rate Y_r, kg m/s (d23 of eq (4)).
    pub y_r: T,
    /// Sway damping Y_|v|r, kg (the coefficient of |v| r; d23 of eq (4)).
    pub y_absv_r: T,
    /// Sway damping Y_|r|r, kg m (d23 of eq (4)).
    pub y_absr_r: T,
    /// Yaw added inertia due to sway acceleration N_v', kg m (M32 = m xg - N_v').
    pub n_vdot: T,
    /// Yaw added inertia N_r', kg m^2 (negative; M33 = Iz - N_r').
    pub n_rdot: T,
    /// Linear yaw damping due to sway N_v, kg m/s (d32 of eq (4)).
    pub n_v: T,
    /// Yaw damping N_|v|v, kg (d32 of eq (4)).
    pub n_absv_v: T,
    /// Yaw damping N_|r|v, kg m (the coefficient of |r| v; d32 of eq (4), where the paper
    /// prints N_|r|r by mistake: see [`Vessel::damping`]).
    pub n_absr_v: T,
    /// Linear yaw damping N_r, kg m^2/s (d33 of eq (4)).
    pub n_r: T,
    /// Yaw damping N_|v|r, kg m (the coefficient of |v| r; d33 of eq (4)).
    pub n_absv_r: T,
    /// Yaw damping N_|r|r, kg m^2 (d33 of eq (4)).
    pub n_absr_r: T,
    /// Longitudinal position of rudder 1, lxR1, m (negative: aft of the origin). Only
    /// |lxR1| + |lxR2| enters, as the yaw arm of tau_z in B of eq (5).
    pub lx_r1: T,
    /// Longitudinal position of rudder 2, lxR2, m (negative: aft).
    pub lx_r2: T,
}

/// The named parameter sets (`params = "..."` in a scenario).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParamSet {
    /// Table 1 with Iz = 1.76 kg m^2, the value of every public CyberShip II set
    /// (the printed 17.6 would be a radius of gyration of 0.86 m on a 1.255 m hull).
    Cs2,
    /// Table 1 exactly as printed, Iz = 17.6 kg m^2.
    Cs2TableLiteral,
}

impl ParamSet {
    /// Every named set.
    pub const ALL: [ParamSet; 2] = [ParamSet::Cs2, ParamSet::Cs2TableLiteral];

    /// The scenario-file name of the set.
    pub const fn name(self) -> &'static str {
        match self {
            ParamSet::Cs2 => "cs2",
            ParamSet::Cs2TableLiteral => "cs2-table-literal",
        }
    }
    /// Looks a set up by its scenario-file name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == s)
    }
}

impl<T: Real> VesselParams<T> {
    /// Table 1 of the paper, with `iz` as given.
    fn table1(iz: f64) -> Self {
        let c = T::of;
        VesselParams {
            m: c(23.8),
            iz: c(iz),
            xg: c(0.046),
            x_udot: c(-2.0),
            x_u: c(-0.72253),
            x_absu_u: c(-1.32742),
            x_uuu: c(-5.86643),
            y_vdot: c(-10.0),
            y_rdot: c(-0.0),
            y_v: c(-0.88965),
            y_absv_v: c(-36.47287),
            y_absr_v: c(-0.805),
            y_r: c(-7.250),
            y_absv_r: c(-0.845),
            y_absr_r: c(-3.450),
            n_vdot: c(0.0),
            n_rdot: c(-1.0),
            n_v: c(0.03130),
            n_absv_v: c(3.95645),
            n_absr_v: c(0.130),
            n_r: c(-1.900),
            n_absv_r: c(0.080),
            n_absr_r: c(-0.750),
            lx_r1: c(-0.549),
            lx_r2: c(-0.549),
        }
    }

    /// A named parameter set.
    pub fn named(set: ParamSet) -> Self {
        match set {
            ParamSet::Cs2 => Self::table1(1.76),
            ParamSet::Cs2TableLiteral => Self::table1(17.6),
        }
    }

    /// Converts to another float type.
    pub fn cast<U: Real>(&self) -> VesselParams<U> {
        let c = |x: T| U::of(x.as_f64());
        VesselParams {
            m: c(self.m),
            iz: c(self.iz),
            xg: c(self.xg),
            x_udot: c(self.x_udot),
            x_u: c(self.x_u),
            x_absu_u: c(self.x_absu_u),
            x_uuu: c(self.x_uuu),
            y_vdot: c(self.y_vdot),
            y_rdot: c(self.y_rdot),
            y_v: c(self.y_v),
            y_absv_v: c(self.y_absv_v),
            y_absr_v: c(self.y_absr_v),
            y_r: c(self.y_r),
            y_absv_r: c(self.y_absv_r),
            y_absr_r: c(self.y_absr_r),
            n_vdot: c(self.n_vdot),
            n_rdot: c(self.n_rdot),
            n_v: c(self.n_v),
            n_absv_v: c(self.n_absv_v),
            n_absr_v: c(self.n_absr_v),
            n_r: c(self.n_r),
            n_absv_r: c(self.n_absv_r),
            n_absr_r: c(self.n_absr_r),
            lx_r1: c(self.lx_r1),
            lx_r2: c(self.lx_r2),
        }
    }
}

/// Vessel state: eta = [x, y, psi] (NED, psi clockwise from north) and nu = [u, v, r] of
/// eq (1).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VesselState<T> {
    /// North position, m.
    pub x: T,
    /// East position, m.
    pub y: T,
    /// Heading psi, rad, clockwise from north.
    pub psi: T,
    /// Surge speed u (body x, forward), m/s.
    pub u: T,
    /// Sway speed v (body y, starboard), m/s.
    pub v: T,
    /// Yaw rate r, rad/s.
    pub r: T,
}

impl<T: Real> VesselState<T> {
    /// As an array [x, y, psi, u, v, r].
    pub fn to_array(&self) -> [T; 6] {
        [self.x, self.y, self.psi, self.u, self.v, self.r]
    }
    /// From an array [x, y, psi, u, v, r].
    pub fn from_array(a: [T; 6]) -> Self {
        VesselState {
            x: a[0],
            y: a[1],
            psi: a[2],
            u: a[3],
            v: a[4],
            r: a[5],
        }
    }
}

/// The 3-DOF matrix model of eq (1b) with M, C(nu), D(nu) of eqs (3), (4) and B of eq (5).
#[derive(Clone, Copy, Debug)]
pub struct Vessel<T> {
    /// The parameters M, C(nu), D(nu) and B are built from.
    pub params: VesselParams<T>,
    m_inv: Matrix3<T>,
}

impl<T: Real> Vessel<T> {
    /// Builds the model; `None` if M is singular (a nonsense parameter set).
    pub fn new(params: VesselParams<T>) -> Option<Self> {
        let m_inv = Self::mass_matrix_of(&params).try_inverse()?;
        Some(Vessel { params, m_inv })
    }

    fn mass_matrix_of(p: &VesselParams<T>) -> Matrix3<T> {
        let z = T::zero();
        Matrix3::new(
            p.m - p.x_udot,
            z,
            z,
            z,
            p.m - p.y_vdot,
            p.m * p.xg - p.y_rdot,
            z,
            p.m * p.xg - p.n_vdot,
            p.iz - p.n_rdot,
        )
    }

    /// eq (3): the inertia matrix M (rigid body plus added mass).
    pub fn mass_matrix(&self) -> Matrix3<T> {
        Self::mass_matrix_of(&self.params)
    }

    /// eq (3): the Coriolis-centripetal matrix C(nu).
    pub fn coriolis(&self, u: T, v: T, r: T) -> Matrix3<T> {
        let p = &self.params;
        let z = T::zero();
        let half = T::of(0.5);
        let c13 = -p.m * (p.xg * r + v) + p.y_vdot * v + half * (p.y_rdot + p.n_vdot) * r;
        let c23 = (p.m - p.x_udot) * u;
        Matrix3::new(z, z, c13, z, z, c23, -c13, -c23, z)
    }

    /// eq (4): the damping matrix D(nu). The printed d32 ends in N|r|r |r|; Table 1's
    /// N|r|v belongs there (a typo in the paper, see docs/model.md, section Vessel model).
    pub fn damping(&self, u: T, v: T, r: T) -> Matrix3<T> {
        let p = &self.params;
        let z = T::zero();
        let (au, av, ar) = (u.abs(), v.abs(), r.abs());
        let d11 = -p.x_u - p.x_absu_u * au - p.x_uuu * u * u;
        let d22 = -p.y_v - p.y_absv_v * av - p.y_absr_v * ar;
        let d23 = -p.y_r - p.y_absv_r * av - p.y_absr_r * ar;
        let d32 = -p.n_v - p.n_absv_v * av - p.n_absr_v * ar;
        let d33 = -p.n_r - p.n_absv_r * av - p.n_absr_r * ar;
        Matrix3::new(d11, z, z, z, d22, d23, z, d32, d33)
    }

    /// eq (5): B tau for tau = [tau_x, tau_z]. B = [[2, 0], [0, 2], [0, -(|lxR1| + |lxR2|)]]:
    /// the rudders are aft, so a positive rudder force gives a negative yaw moment. The
    /// printed sign is lost in the text; this is the one that makes the heading loop stable.
    pub fn actuator_forces(&self, tau_x: T, tau_z: T) -> Vector3<T> {
        let two = T::of(2.0);
        let arm = self.params.lx_r1.abs() + self.params.lx_r2.abs();
        Vector3::new(two * tau_x, two * tau_z, -arm * tau_z)
    }

    /// eq (1b) solved for nu': M^-1 (B tau + tau_ext - C(nu) nu - D(nu) nu).
    pub fn acceleration(&self, nu: Vector3<T>, tau_x: T, tau_z: T, tau_ext: Vector3<T>) -> Vector3<T> {
        let (u, v, r) = (nu[0], nu[1], nu[2]);
        let forces = self.actuator_forces(tau_x, tau_z) + tau_ext
            - self.coriolis(u, v, r) * nu
            - self.damping(u, v, r) * nu;
        self.m_inv * forces
    }

    /// eqs (1a), (2) and (1b): the time derivative of the state.
    pub fn derivative(&self, s: &VesselState<T>, tau_x: T, tau_z: T, tau_ext: Vector3<T>) -> VesselState<T> {
        let (sp, cp) = (s.psi.sin(), s.psi.cos());
        let a = self.acceleration(Vector3::new(s.u, s.v, s.r), tau_x, tau_z, tau_ext);
        VesselState {
            x: s.u * cp - s.v * sp,
            y: s.u * sp + s.v * cp,
            psi: s.r,
            u: a[0],
            v: a[1],
            r: a[2],
        }
    }

    /// One classical Runge-Kutta step of length `h` with the inputs held.
    pub fn rk4_step(
        &self,
        s: &VesselState<T>,
        tau_x: T,
        tau_z: T,
        tau_ext: Vector3<T>,
        h: T,
    ) -> VesselState<T> {
        let add = |a: &VesselState<T>, k: &VesselState<T>, c: T| {
            let (a, k) = (a.to_array(), k.to_array());
            let mut o = [T::zero(); 6];
            for i in 0..6 {
                o[i] = a[i] + c * k[i];
            }
            VesselState::from_array(o)
        };
        let half = T::of(0.5);
        let k1 = self.derivative(s, tau_x, tau_z, tau_ext);
        let k2 = self.derivative(&add(s, &k1, half * h), tau_x, tau_z, tau_ext);
        let k3 = self.derivative(&add(s, &k2, half * h), tau_x, tau_z, tau_ext);
        let k4 = self.derivative(&add(s, &k3, h), tau_x, tau_z, tau_ext);
        let (s0, k1, k2, k3, k4) = (
            s.to_array(),
            k1.to_array(),
            k2.to_array(),
            k3.to_array(),
            k4.to_array(),
        );
        let sixth = h / T::of(6.0);
        let mut o = [T::zero(); 6];
        for i in 0..6 {
            o[i] = s0[i] + sixth * (k1[i] + T::of(2.0) * (k2[i] + k3[i]) + k4[i]);
        }
        VesselState::from_array(o)
    }

    /// Free acceleration (no actuator, no external force) at nu.
    pub fn free_acceleration(&self, u: T, v: T, r: T) -> Vector3<T> {
        self.acceleration(Vector3::new(u, v, r), T::zero(), T::zero(), Vector3::zeros())
    }

    /// eq (6a): the surge coefficients, extracted from M^-1 (-C nu - D nu + B tau) by
    /// evaluating the matrix model at chosen points (the model is exactly of the form
    /// a1 u + a2 |u| u + a3 u^3 + a4 v r + a5 r^2 + a7 tau_x, so the extraction is exact).
    pub fn surge_coefficients(&self) -> SurgeCoefficients<T> {
        let f = |u: f64, v: f64, r: f64| self.free_acceleration(T::of(u), T::of(v), T::of(r))[0];
        // u-polynomial from u = 1, 2, 3: [1 1 1; 2 4 8; 3 9 27] [a1 a2 a3]' = f.
        let (f1, f2, f3) = (f(1.0, 0.0, 0.0), f(2.0, 0.0, 0.0), f(3.0, 0.0, 0.0));
        let vdm = Matrix3::new(
            T::of(1.0),
            T::of(1.0),
            T::of(1.0),
            T::of(2.0),
            T::of(4.0),
            T::of(8.0),
            T::of(3.0),
            T::of(9.0),
            T::of(27.0),
        );
        let a123 = vdm
            .lu()
            .solve(&Vector3::new(f1, f2, f3))
            .unwrap_or_else(Vector3::zeros);
        let a5 = f(0.0, 0.0, 1.0);
        let a4 = f(0.0, 1.0, 1.0) - f(0.0, 1.0, 0.0) - a5;
        let a7 = (self.m_inv * self.actuator_forces(T::one(), T::zero()))[0];
        SurgeCoefficients {
            a1: a123[0],
            a2: a123[1],
            a3: a123[2],
            a4,
            a5,
            // There is no rudder angle in this model: M^-1 (C + D) has no u^2 delta^2
            // term, so the printed a6 of eq (6a) is zero (see docs/model.md, section Actuators).
            a6: T::zero(),
            a7,
        }
    }

    /// eq (13): the sway-yaw subsystem linearized at (u0, v = 0, r = 0) with its
    /// Jacobian, keeping the linear damping that the printed eqs (6b), (6c) drop.
    /// Returns (Ac, Bc) for the state [v, r, psi] and the input tau_z.
    ///
    /// The Jacobian is taken from the matrix model with a two-step Richardson
    /// difference: every term is of the form alpha h + beta h |h| or alpha h + beta h^2,
    /// which the combination 2 N(h)/h - N(2h)/(2h) differentiates exactly.
    pub fn sway_yaw_linearization(&self, u0: T) -> (Matrix3<T>, Vector3<T>) {
        let h = T::of(1e-3);
        let two = T::of(2.0);
        let d = |dv: T, dr: T| {
            let a = self.free_acceleration(u0, dv, dr) - self.free_acceleration(u0, T::zero(), T::zero());
            Vector3::new(a[1], a[2], T::zero())
        };
        let jv = d(h, T::zero()) * (two / h) - d(two * h, T::zero()) / (two * h);
        let jr = d(T::zero(), h) * (two / h) - d(T::zero(), two * h) / (two * h);
        let z = T::zero();
        let ac = Matrix3::new(jv[0], jr[0], z, jv[1], jr[1], z, z, T::one(), z);
        let b = self.m_inv * self.actuator_forces(T::zero(), T::one());
        (ac, Vector3::new(b[1], b[2], z))
    }

    /// The Jacobian d nu'/d nu of eq (1b) at any nu = (u, v, r) (not only the straight line
    /// of eq (13)), for the coupled MPC's re-linearization along its predicted trajectory
    /// (docs/model.md, eq (C3)). Column by column with the same two-step Richardson
    /// difference as [`sway_yaw_linearization`](Self::sway_yaw_linearization): exact for the
    /// terms quadratic in the varied component (which all are away from a sign change of
    /// |v|, |r|, |u|), and off by 2 X_uuu h^2 / (m - X_u') ~ 1e-6 1/s in the cubic surge term.
    pub fn velocity_jacobian(&self, u: T, v: T, r: T) -> Matrix3<T> {
        let h = T::of(1e-3);
        let two = T::of(2.0);
        let base = self.free_acceleration(u, v, r);
        let d = |du: T, dv: T, dr: T| self.free_acceleration(u + du, v + dv, r + dr) - base;
        let z = T::zero();
        let ju = d(h, z, z) * (two / h) - d(two * h, z, z) / (two * h);
        let jv = d(z, h, z) * (two / h) - d(z, two * h, z) / (two * h);
        let jr = d(z, z, h) * (two / h) - d(z, z, two * h) / (two * h);
        Matrix3::from_columns(&[ju, jv, jr])
    }

    /// eq (1b)'s acceleration nu' and its Jacobian d nu'/d nu at nu = (u, v, r), in one pass
    /// and by differentiating C(nu) nu and D(nu) nu of eqs (3), (4) term by term: the coupled
    /// MPC's (C3) at each of its 70 samples (docs/model.md). The same Jacobian as
    /// [`velocity_jacobian`](Self::velocity_jacobian)'s differences, which are exact but
    /// for the cubic surge term (2 X_uuu h^2 / (m - X_u'), 1e-6 1/s) and rounding (in f32,
    /// 1e-4 of an entry: eps / h), at an eighth of the work: one evaluation of the model
    /// instead of seven, the part the Cortex-M4F spent most of a coupled sample's
    /// re-linearization on. At a kink of |u|, |v|, |r| (the component exactly 0) the
    /// derivative from above, as the forward differences take it.
    pub fn acceleration_and_jacobian(
        &self,
        u: T,
        v: T,
        r: T,
        tau_x: T,
        tau_z: T,
    ) -> (Vector3<T>, Matrix3<T>) {
        let p = &self.params;
        let half = T::of(0.5);
        let (two, three) = (T::of(2.0), T::of(3.0));
        let sgn = |x: T| if x < T::zero() { -T::one() } else { T::one() };
        let (au, av, ar) = (u.abs(), v.abs(), r.abs());
        // eq (3): c13 = a v + b r, c23 = mu u.
        let a = -p.m + p.y_vdot;
        let b = -p.m * p.xg + half * (p.y_rdot + p.n_vdot);
        let mu = p.m - p.x_udot;
        let c13 = a * v + b * r;
        let c23 = mu * u;
        // eq (4).
        let d11 = -p.x_u - p.x_absu_u * au - p.x_uuu * u * u;
        let d22 = -p.y_v - p.y_absv_v * av - p.y_absr_v * ar;
        let d23 = -p.y_r - p.y_absv_r * av - p.y_absr_r * ar;
        let d32 = -p.n_v - p.n_absv_v * av - p.n_absr_v * ar;
        let d33 = -p.n_r - p.n_absv_r * av - p.n_absr_r * ar;
        // g = -C(nu) nu - D(nu) nu and its partial derivatives.
        let g = Vector3::new(
            -c13 * r - d11 * u,
            -c23 * r - (d22 * v + d23 * r),
            c13 * u + c23 * v - (d32 * v + d33 * r),
        );
        let dd1_du = -p.x_u - two * p.x_absu_u * au - three * p.x_uuu * u * u;
        let dd2_dv = d22 - p.y_absv_v * av - p.y_absv_r * sgn(v) * r;
        let dd2_dr = d23 - p.y_absr_r * ar - p.y_absr_v * sgn(r) * v;
        let dd3_dv = d32 - p.n_absv_v * av - p.n_absv_r * sgn(v) * r;
        let dd3_dr = d33 - p.n_absr_r * ar - p.n_absr_v * sgn(r) * v;
        let dg = Matrix3::new(
            -dd1_du,
            -a * r,
            -(c13 + b * r),
            -mu * r,
            -dd2_dv,
            -c23 - dd2_dr,
            c13 + mu * v,
            a * u + c23 - dd3_dv,
            b * u - dd3_dr,
        );
        (
            self.m_inv * (g + self.actuator_forces(tau_x, tau_z)),
            self.m_inv * dg,
        )
    }

    /// M^-1 B of eq (5): the acceleration nu' per unit tau_x (column 0) and tau_z (column 1).
    pub fn input_matrix(&self) -> [Vector3<T>; 2] {
        [
            self.m_inv * self.actuator_forces(T::one(), T::zero()),
            self.m_inv * self.actuator_forces(T::zero(), T::one()),
        ]
    }
}

/// The coefficients of eq (6a): u' = a1 u + a2 |u| u + a3 u^3 + a4 v r + a5 r^2 + a6 u^2 delta^2 + a7 tau_x.
/// (The paper prints `a2 u^2`; D(nu) gives |u| u, which is what is simulated.)
///
/// The values quoted below are those of [`ParamSet::Cs2`] (Iz does not enter surge).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurgeCoefficients<T> {
    /// Linear term a1, 1/s (-0.028: X_u / (m - X_u')).
    pub a1: T,
    /// Quadratic term a2 of |u| u, 1/m (-0.051: X_|u|u / (m - X_u')).
    pub a2: T,
    /// Cubic term a3 of u^3, s/m^2 (-0.227: X_uuu / (m - X_u')).
    pub a3: T,
    /// Coefficient a4 of v r, per rad (1.310: (m - Y_v') / (m - X_u')). Part of MBD's
    /// added resistance, eq (26).
    pub a4: T,
    /// Coefficient a5 of r^2, m/rad^2 (0.042: (m xg - (Y_r' + N_v') / 2) / (m - X_u')).
    /// Part of MBD's added resistance, eq (26).
    pub a5: T,
    /// Coefficient a6 of u^2 delta^2 (delta the rudder angle), always 0 here: the model
    /// commands rudder force, not angle.
    pub a6: T,
    /// Input gain a7 of tau_x, 1/kg (0.0775: 2 / (m - X_u'), the 2 of B in eq (5)).
    pub a7: T,
}

impl<T: Real> SurgeCoefficients<T> {
    /// The Jacobian of the surge model at u0: a(u0) = a1 + 2 a2 |u0| + 3 a3 u0^2 (eq (21)).
    pub fn jacobian(&self, u0: T) -> T {
        self.a1 + T::of(2.0) * self.a2 * u0.abs() + T::of(3.0) * self.a3 * u0 * u0
    }

    /// The part of eq (6a) that MBD treats as time-varying added resistance: a4 v r + a5 r^2.
    pub fn added_resistance(&self, v: T, r: T) -> T {
        self.a4 * v * r + self.a5 * r * r
    }
}
