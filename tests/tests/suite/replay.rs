//! `plant replay` against an independent integration of the same equations, written here
//! from eqs (1b)-(5) and Table 1 without the controller crate's model: RK4 at two step
//! sizes (0.005 s and 0.0025 s) per zero-order-hold interval, Richardson-extrapolated.
//! The replay (RK4 at 0.01 s) must agree to 1e-6.

use tests::{plant_bin, scratch};

/// Table 1 with Iz = 1.76, and B of eq (5) with the yaw arm |lxR1| + |lxR2| = 1.098.
fn rhs(s: &[f64; 6], tx: f64, tz: f64) -> [f64; 6] {
    let (m, iz, xg) = (23.8, 1.76, 0.046);
    let (xud, yvd, yrd, nvd, nrd) = (-2.0, -10.0, 0.0, 0.0, -1.0);
    let [_, _, psi, u, v, r] = *s;
    // M nu' = B tau - C(nu) nu - D(nu) nu, written out.
    let m11 = m - xud;
    let m22 = m - yvd;
    let m23 = m * xg - yrd;
    let m32 = m * xg - nvd;
    let m33 = iz - nrd;
    let c13 = -m * (xg * r + v) + yvd * v + 0.5 * (yrd + nvd) * r;
    let c23 = (m - xud) * u;
    let d11 = 0.72253 + 1.32742 * u.abs() + 5.86643 * u * u;
    let d22 = 0.88965 + 36.47287 * v.abs() + 0.805 * r.abs();
    let d23 = 7.250 + 0.845 * v.abs() + 3.450 * r.abs();
    let d32 = -0.03130 - 3.95645 * v.abs() - 0.130 * r.abs();
    let d33 = 1.900 - 0.080 * v.abs() + 0.750 * r.abs();
    let f1 = 2.0 * tx - c13 * r - d11 * u;
    let f2 = 2.0 * tz - c23 * r - (d22 * v + d23 * r);
    let f3 = -1.098 * tz + c13 * u + c23 * v - (d32 * v + d33 * r);
    let det = m22 * m33 - m23 * m32;
    let ud = f1 / m11;
    let vd = (m33 * f2 - m23 * f3) / det;
    let rd = (-m32 * f2 + m22 * f3) / det;
    [
        u * psi.cos() - v * psi.sin(),
        u * psi.sin() + v * psi.cos(),
        r,
        ud,
        vd,
        rd,
    ]
}

fn rk4(s: [f64; 6], tx: f64, tz: f64, h: f64, n: usize) -> [f64; 6] {
    let mut s = s;
    let add = |a: &[f64; 6], k: &[f64; 6], c: f64| std::array::from_fn::<f64, 6, _>(|i| a[i] + c * k[i]);
    for _ in 0..n {
        let k1 = rhs(&s, tx, tz);
        let k2 = rhs(&add(&s, &k1, h / 2.0), tx, tz);
        let k3 = rhs(&add(&s, &k2, h / 2.0), tx, tz);
        let k4 = rhs(&add(&s, &k3, h), tx, tz);
        s = std::array::from_fn(|i| s[i] + h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]));
    }
    s
}

/// One interval of length dt: Richardson extrapolation of RK4 (order 4) at dt/20 and dt/40.
fn interval(s: [f64; 6], tx: f64, tz: f64, dt: f64) -> [f64; 6] {
    let coarse = rk4(s, tx, tz, dt / 20.0, 20);
    let fine = rk4(s, tx, tz, dt / 40.0, 40);
    std::array::from_fn(|i| fine[i] + (fine[i] - coarse[i]) / 15.0)
}

#[test]
fn replay_matches_an_independent_integration() {
    let dir = scratch("replay");
    // 60 s of inputs at 10 Hz: a surge-force staircase and a steering sine that turns
    // the hull both ways (v and r change sign, exercising the |.| terms).
    let mut csv = String::from("t,tau_x,tau_z\n");
    let mut inputs = Vec::new();
    for k in 0..600 {
        let t = k as f64 * 0.1;
        let tx = if t < 20.0 {
            2.0
        } else if t < 40.0 {
            4.0
        } else {
            -1.0
        };
        let tz = 0.6 * (0.25 * t).sin();
        csv += &format!("{t},{tx},{tz}\n");
        inputs.push((t, tx, tz));
    }
    let inp = dir.join("inputs.csv");
    std::fs::write(&inp, csv).unwrap();
    let out = dir.join("states.csv");
    let st = std::process::Command::new(plant_bin())
        .args(["replay", "--inputs"])
        .arg(&inp)
        .arg("--out")
        .arg(&out)
        .args(["--x0", "1,2,0.3,0.5,0,0"])
        .status()
        .unwrap();
    assert!(st.success());

    let mut rdr = csv::Reader::from_path(&out).unwrap();
    assert_eq!(
        rdr.headers().unwrap().iter().collect::<Vec<_>>(),
        ["t", "x", "y", "psi", "u", "v", "r"]
    );
    let got: Vec<Vec<f64>> = rdr
        .records()
        .map(|r| r.unwrap().iter().map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(
        got.len(),
        inputs.len() + 1,
        "one row per input plus the final state"
    );

    let mut s = [1.0, 2.0, 0.3, 0.5, 0.0, 0.0];
    let mut max_err = 0.0f64;
    let mut max_v = 0.0f64;
    for (k, (t, tx, tz)) in inputs.iter().enumerate() {
        assert!((got[k][0] - t).abs() < 1e-12);
        for i in 0..6 {
            max_err = max_err.max((got[k][i + 1] - s[i]).abs());
        }
        max_v = max_v.max(s[4].abs());
        s = interval(s, *tx, *tz, 0.1);
    }
    let last = &got[inputs.len()];
    assert!(
        (last[0] - 60.0).abs() < 1e-9,
        "the final row is one interval after the last input"
    );
    for i in 0..6 {
        max_err = max_err.max((last[i + 1] - s[i]).abs());
    }
    eprintln!("replay: max |difference| {max_err:.3e}, max |v| {max_v:.3}");
    assert!(max_v > 0.05, "the input sequence should excite sway");
    assert!(
        max_err < 1e-6,
        "replay differs from the independent integration by {max_err:e}"
    );
}

#[test]
fn replay_names_the_bad_row() {
    let dir = scratch("replay-bad");
    let inp = dir.join("bad.csv");
    std::fs::write(&inp, "t,tau_x,tau_z\n0,1,0\n0.1,abc,0\n").unwrap();
    let o = std::process::Command::new(plant_bin())
        .args(["replay", "--inputs"])
        .arg(&inp)
        .arg("--out")
        .arg(dir.join("o.csv"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("row 3") && err.contains("tau_x"),
        "error names row and column: {err}"
    );
}
