//! The derived model coefficients against the independent reference values of
//! docs/model.md, section Vessel model (Iz = 1.76), to 1e-5.

use controller::model::{ParamSet, Vessel, VesselParams};

fn cs2() -> Vessel<f64> {
    Vessel::new(VesselParams::named(ParamSet::Cs2)).unwrap()
}

fn close(name: &str, got: f64, want: f64, tol: f64) {
    assert!(
        (got - want).abs() <= tol,
        "{name}: got {got}, want {want} (tol {tol})"
    );
}

#[test]
fn surge_coefficients_match_reference() {
    let v = cs2();
    let c = v.surge_coefficients();
    close("M11", v.mass_matrix()[(0, 0)], 25.8, 1e-12);
    close("a1", c.a1, -0.028005, 1e-5);
    close("a2", c.a2, -0.051450, 1e-5);
    close("a3", c.a3, -0.227381, 1e-5);
    close("a4", c.a4, 1.310078, 1e-5);
    close("a5", c.a5, 0.042434, 1e-5);
    close("a6", c.a6, 0.0, 0.0);
    close("a7", c.a7, 0.077519, 1e-5);
    // The Jacobian at 0.8 m/s: -0.547 1/s (time constant 1.83 s).
    close("a(0.8)", c.jacobian(0.8), -0.547, 5e-4);
}

#[test]
fn sway_yaw_linearization_matches_reference() {
    let (ac, bc) = cs2().sway_yaw_linearization(0.8);
    close("Ac11", ac[(0, 0)], 0.04905, 1e-5);
    close("Ac12", ac[(0, 1)], -0.80289, 1e-5);
    close("Ac21", ac[(1, 0)], -2.32696, 1e-5);
    close("Ac22", ac[(1, 1)], -0.68726, 1e-5);
    close("Bc1", bc[0], 0.072995, 1e-5);
    close("Bc2", bc[1], -0.426781, 1e-5);
    // psi' = r, and nothing feeds back from psi.
    assert_eq!(
        [ac[(2, 0)], ac[(2, 1)], ac[(2, 2)], ac[(0, 2)], ac[(1, 2)]],
        [0.0, 1.0, 0.0, 0.0, 0.0]
    );
    assert_eq!(bc[2], 0.0);
    // Eigenvalues of the 2x2 sway-yaw block: +1.0965 and -1.7347 (open-loop unstable).
    let (a, b, c, d) = (ac[(0, 0)], ac[(0, 1)], ac[(1, 0)], ac[(1, 1)]);
    let tr = a + d;
    let det = a * d - b * c;
    let disc = (tr * tr / 4.0 - det).sqrt();
    close("lambda+", tr / 2.0 + disc, 1.0965, 1e-4);
    close("lambda-", tr / 2.0 - disc, -1.7347, 1e-4);
}

#[test]
fn literal_table_differs_only_in_yaw_inertia() {
    let lit = Vessel::new(VesselParams::<f64>::named(ParamSet::Cs2TableLiteral)).unwrap();
    close("M33 literal", lit.mass_matrix()[(2, 2)], 18.6, 1e-12);
    close("M33 cs2", cs2().mass_matrix()[(2, 2)], 2.76, 1e-12);
    // Surge is decoupled from Iz.
    assert_eq!(lit.surge_coefficients(), cs2().surge_coefficients());
}

#[test]
fn f32_derivation_agrees_with_f64() {
    let v = Vessel::new(VesselParams::<f32>::named(ParamSet::Cs2)).unwrap();
    let c = v.surge_coefficients();
    close("a4 f32", c.a4 as f64, 1.310078, 1e-4);
    let (ac, _) = v.sway_yaw_linearization(0.8);
    close("Ac12 f32", ac[(0, 1)] as f64, -0.80289, 1e-3);
}
