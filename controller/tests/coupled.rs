#![cfg(not(feature = "no-coupled"))]
//! The coupled MPC's cheaper forms (docs/model.md, eqs (C4'), (C6'), (C9'), (C10')) against
//! the exact ones they replace: the ZOH of the structured model against the 7 x 7 Pade
//! exponential, and the condensed QP (its Hessian and linear term, in the increments)
//! against the textbook condensing of eqs (C3)-(C9), built here from scratch.

use controller::discretize::{zoh_affine, zoh_affine_integrator};
use controller::selftest::{paper_config, RK4_SUBSTEPS};
use controller::{
    ControllerKind, Measurement, NoClock, PaperController, ParamSet, Vessel, VesselParams, VesselState,
};
use nalgebra::{Matrix4, Matrix4x2, Vector3, Vector4};

const NP: usize = controller::controller::PAPER_NP;
const NU: usize = controller::controller::PAPER_NU;
const NPU: usize = controller::controller::PAPER_NPU;
const NUU: usize = controller::controller::PAPER_NUU;
const NC: usize = NU + NUU;

/// Both ZOHs of x' = [[J, 0], [e3', 0]] x + [Bn; 0] tau + (fn, r): (Ad, Bd, g) as arrays.
#[allow(clippy::type_complexity)]
fn both(j: [[f64; 3]; 3], bn: [[f64; 2]; 3], f: [f64; 3], r: f64, ts: f64) -> ([f64; 28], [f64; 28]) {
    let mut ac = Matrix4::zeros();
    for a in 0..3 {
        for b in 0..3 {
            ac[(a, b)] = j[a][b];
        }
    }
    ac[(3, 2)] = 1.0;
    let bc = Matrix4x2::new(
        bn[0][0], bn[0][1], bn[1][0], bn[1][1], bn[2][0], bn[2][1], 0.0, 0.0,
    );
    let (ad, bd, g) = zoh_affine(&ac, &bc, &Vector4::new(f[0], f[1], f[2], r), ts).unwrap();
    let (ad2, bd2, g2) = zoh_affine_integrator(&j, &bn, &f, r, ts).unwrap();
    let mut p = [0.0; 28];
    let mut q = [0.0; 28];
    for a in 0..4 {
        for b in 0..4 {
            p[7 * a + b] = ad[(a, b)];
            q[7 * a + b] = ad2[a][b];
        }
        for b in 0..2 {
            p[7 * a + 4 + b] = bd[(a, b)];
            q[7 * a + 4 + b] = bd2[a][b];
        }
        p[7 * a + 6] = g[a];
        q[7 * a + 6] = g2[a];
    }
    (p, q)
}

/// eq (C4'): the structured ZOH is the exact one to rounding, on CyberShip II's Jacobians
/// (straight, turning, fast) and on a stiff model whose |J Ts| = 40 takes scaling and
/// squaring; a non-finite input is refused.
#[test]
fn the_structured_zoh_is_the_exponential_of_eq_c4() {
    let vessel = Vessel::new(VesselParams::named(ParamSet::Cs2)).unwrap();
    let [bx, bz] = vessel.input_matrix();
    let bn = [[bx[0], bz[0]], [bx[1], bz[1]], [bx[2], bz[2]]];
    let mut cases = Vec::new();
    for (u, v, r) in [
        (0.8, 0.0, 0.0),
        (0.6, 0.05, 0.12),
        (0.4, -0.1, -0.3),
        (1.5, 0.2, 0.5),
    ] {
        let jn = vessel.velocity_jacobian(u, v, r);
        let j: [[f64; 3]; 3] = core::array::from_fn(|a| core::array::from_fn(|b| jn[(a, b)]));
        let acc = vessel.acceleration(Vector3::new(u, v, r), 1.5, -0.3, Vector3::zeros());
        cases.push((j, [acc[0], acc[1], acc[2]], r));
    }
    cases.push((
        [[-400.0, 10.0, 3.0], [5.0, -250.0, 40.0], [1.0, -30.0, -120.0]],
        [0.3, -0.2, 0.1],
        0.2,
    ));
    cases.push(([[0.0; 3]; 3], [0.0; 3], 0.0));
    for (k, (j, f, r)) in cases.iter().enumerate() {
        let (p, q) = both(*j, bn, *f, *r, 0.1);
        let scale = p.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let err = p
            .iter()
            .zip(q.iter())
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(err <= 1e-13 * scale, "case {k}: {err:e} (scale {scale})");
    }
    let mut bad = cases[0].0;
    bad[1][2] = f64::NAN;
    assert!(zoh_affine_integrator(&bad, &bn, &[0.0; 3], 0.0, 0.1).is_none());
    assert!(zoh_affine_integrator(&cases[0].0, &bn, &[0.0; 3], f64::INFINITY, 0.1).is_none());
}

/// eq (C3): the analytic Jacobian is the Richardson differences' (to their truncation in
/// the cubic surge term, 1e-6 1/s) and the acceleration is eq (1b)'s, over states of both
/// signs, away from the kinks of |u|, |v|, |r|.
#[test]
fn the_analytic_jacobian_is_the_differences_of_eq_c3() {
    for set in [ParamSet::Cs2, ParamSet::Cs2TableLiteral] {
        let vessel = Vessel::new(VesselParams::named(set)).unwrap();
        let mut worst = (0.0f64, 0.0f64);
        for i in 0..200 {
            // A deterministic spread over |u| < 1.6, |v| < 0.5, |r| < 0.8 (golden-ratio steps).
            let f = |k: f64| ((i as f64 * k).fract() - 0.5) * 2.0;
            let (u, v, r) = (1.6 * f(0.618_034), 0.5 * f(0.414_214), 0.8 * f(0.732_051));
            if u.abs() < 0.01 || v.abs() < 0.01 || r.abs() < 0.01 {
                continue;
            }
            let (tx, tz) = (2.0 * f(0.236_068), f(0.302_776));
            let (acc, jac) = vessel.acceleration_and_jacobian(u, v, r, tx, tz);
            let acc_ref = vessel.acceleration(Vector3::new(u, v, r), tx, tz, Vector3::zeros());
            let jac_ref = vessel.velocity_jacobian(u, v, r);
            worst.0 = worst.0.max((acc - acc_ref).amax());
            worst.1 = worst.1.max((jac - jac_ref).amax());
        }
        assert!(worst.0 < 1e-13, "{set:?}: acceleration differs by {:e}", worst.0);
        assert!(worst.1 < 2e-5, "{set:?}: Jacobian differs by {:e}", worst.1);
    }
}

/// The QP of one coupled tick by the textbook: the nominal trajectory and the
/// sensitivities S_j marched with the 7 x 7 exponential of eq (C4) (of the analytic
/// Jacobian of eq (C3)) in the increments
/// [dtau_z; dtau_x], H = sum q s_j' s_j + diag(r) and f = sum q e_j s_j' formed directly.
fn textbook_qp(
    vessel: &Vessel<f64>,
    x: [f64; 4],
    psi_ref: f64,
    u_d: f64,
    tau_prev: [f64; 2],
    nominal: [f64; NC],
    dist: [f64; 4],
) -> ([[f64; NC]; NC], [f64; NC]) {
    let cfg = paper_config::<f64>(ControllerKind::Coupled);
    let (qh, rh, qs, rs) = (cfg.heading.q, cfg.heading.r, cfg.surge.q, cfg.surge.r);
    let [bx, bz] = vessel.input_matrix();
    let bc = Matrix4x2::new(bx[0], bz[0], bx[1], bz[1], bx[2], bz[2], 0.0, 0.0);
    let mut h = [[0.0; NC]; NC];
    let mut f = [0.0; NC];
    for (i, row) in h.iter_mut().enumerate() {
        row[i] = if i < NU { rh } else { rs };
    }
    let mut xbar = x;
    let mut taubar = tau_prev;
    let mut sens = [[0.0; NC]; 4];
    let mut add = |s: &[f64; NC], ebar: f64, q: f64| {
        let e = ebar - s.iter().zip(nominal.iter()).map(|(a, b)| a * b).sum::<f64>();
        for i in 0..NC {
            f[i] += q * e * s[i];
            for l in 0..NC {
                h[i][l] += q * s[i] * s[l];
            }
        }
    };
    for j in 0..NP {
        if j < NUU {
            taubar[0] += nominal[NU + j];
        }
        if j < NU {
            taubar[1] += nominal[j];
        }
        // eq (C3) (its differences against the analytic form: the test above).
        let (_, jn) = vessel.acceleration_and_jacobian(xbar[0], xbar[1], xbar[2], taubar[0], taubar[1]);
        let acc = vessel.acceleration(
            Vector3::new(xbar[0], xbar[1], xbar[2]),
            taubar[0],
            taubar[1],
            Vector3::zeros(),
        );
        let mut ac = Matrix4::zeros();
        for a in 0..3 {
            for b in 0..3 {
                ac[(a, b)] = jn[(a, b)];
            }
        }
        ac[(3, 2)] = 1.0;
        let fbar = Vector4::new(acc[0], acc[1], acc[2], xbar[2]);
        let (ad, bd, g) = zoh_affine(&ac, &bc, &fbar, 0.1).unwrap();
        for i in 0..4 {
            xbar[i] += g[i] + dist[i];
        }
        let mut next = [[0.0; NC]; 4];
        for i in 0..4 {
            for c in 0..NC {
                let mut s = 0.0;
                for k in 0..4 {
                    s += ad[(i, k)] * sens[k][c];
                }
                let acts = if c < NU { c <= j } else { c - NU <= j };
                if acts {
                    s += bd[(i, if c < NU { 1 } else { 0 })];
                }
                next[i][c] = s;
            }
        }
        sens = next;
        add(&sens[3], xbar[3] - psi_ref, qh);
        if j < NPU {
            add(&sens[0], xbar[0] - u_d, qs);
        }
    }
    (h, f)
}

/// eqs (C6'), (C9'), (C10'): the QP the coupled MPC solves (in xi, from the tail's basis,
/// the square-root-free fold) is the textbook condensing's, to rounding: its Hessian and
/// linear term in the increments agree with H and f formed directly, on the paper run's
/// straight leg and through its first turn (f64).
#[test]
fn the_coupled_qp_is_the_textbook_condensing() {
    let mut ctl = Box::new(PaperController::<f64>::new(paper_config(ControllerKind::Coupled)).unwrap());
    let vessel = *ctl.vessel();
    let mut state = VesselState {
        u: 0.5,
        ..VesselState::default()
    };
    let mut checked = 0;
    for k in 0..170 {
        let m = Measurement::of_state(k as f64 * 0.1, state.to_array());
        let before = ctl.coupled().map(|c| (*c.plan(), *c.disturbance())).unwrap();
        let tau_prev = ctl.last_command();
        let out = ctl.step(&m, &mut NoClock);
        if [1, 40, 120, 145, 150, 160].contains(&k) {
            let c = ctl.coupled().unwrap();
            let plan = before.0;
            // eq (C5): the last plan shifted by one tick in each block.
            let nominal: [f64; NC] = core::array::from_fn(|i| {
                if i + 1 == NU || i + 1 == NC {
                    0.0
                } else {
                    plan[i + 1]
                }
            });
            let x = [m.u, m.v, m.r, m.psi];
            let psi_d = out.telemetry.guidance.psi_d;
            let psi_ref = m.psi + controller::real::wrap_angle(psi_d - m.psi);
            let (h_ref, f_ref) = textbook_qp(
                &vessel,
                x,
                psi_ref,
                out.telemetry.u_d,
                [tau_prev.tau_x, tau_prev.tau_z],
                nominal,
                *c.disturbance(),
            );
            let mut h = [[0.0; NC]; NC];
            c.hessian_into(&mut h);
            let f = c.linear_term();
            let hs = h_ref.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
            // f is near 0 on the straight leg (1e-10 at tick 1): its rounding is relative to
            // what it is made of, H's scale times the errors, not to itself.
            let fs = f_ref.iter().fold(1e-6 * hs, |m, v| m.max(v.abs()));
            let he = h
                .iter()
                .flatten()
                .zip(h_ref.iter().flatten())
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            let fe = f
                .iter()
                .zip(f_ref.iter())
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(he <= 1e-10 * hs, "tick {k}: H differs by {he:e} (scale {hs:e})");
            assert!(fe <= 1e-9 * fs, "tick {k}: f differs by {fe:e} (scale {fs:e})");
            checked += 1;
        }
        let vessel_h = 0.1 / RK4_SUBSTEPS as f64;
        for _ in 0..RK4_SUBSTEPS {
            state = vessel.rk4_step(
                &state,
                out.command.tau_x,
                out.command.tau_z,
                Vector3::zeros(),
                vessel_h,
            );
        }
    }
    assert_eq!(checked, 6);
    // The run reached the first turn (the way-point at 15 m north, the next leg 45 deg to
    // starboard) and is turning into it.
    assert!(state.x > 12.0 && state.psi > 0.3, "{state:?}");
}
