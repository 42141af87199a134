// The KKT oracle of the hostile and fuzz tests, included (`include!`) by dense-qp/tests/hostile.rs
// and dense-qp/tests/fuzz.rs: a problem with its H (not the solver's factor), its solve,
// and the KKT conditions checked with tolerances relative to the data.

/// The oracle's relative tolerance (the solver's own is tighter; this one only has to tell a
/// right answer from a wrong one, and the wrong ones of the issue miss by far more).
const REL: f64 = 1e-7;

struct Problem<const N: usize, const M: usize> {
    h: [[f64; N]; N],
    a: [[f64; N]; M],
    f: [f64; N],
    lb: [f64; N],
    ub: [f64; N],
    lba: [f64; M],
    uba: [f64; M],
}

impl<const N: usize, const M: usize> Problem<N, M> {
    /// The data of a solve of this problem.
    fn data(&self) -> QpData<'_, f64, N, M> {
        QpData { f: &self.f, lb: &self.lb, ub: &self.ub, lba: &self.lba, uba: &self.uba }
    }

    fn solve(&self, settings: QpSettings<f64>) -> (Result<(), SetupError>, QpInfo, ActiveSetQp<f64, N, M>) {
        let mut qp = ActiveSetQp::<f64, N, M>::new(settings);
        let setup = qp.setup(&self.h, &self.a, RowStructure::Dense);
        let info = qp.solve(&self.data(), Start::Cold);
        (setup, info, qp)
    }

    /// The KKT conditions at (x, mu) with relative tolerances; `Err` says which fails.
    fn kkt(&self, qp: &ActiveSetQp<f64, N, M>) -> Result<(), String> {
        self.kkt_within(qp, REL)
    }

    /// [`kkt`](Self::kkt) to the relative tolerance `rel`.
    fn kkt_within(&self, qp: &ActiveSetQp<f64, N, M>, rel: f64) -> Result<(), String> {
        let x = qp.solution();
        let (mb, ma) = qp.multipliers();
        let xs = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        // A multiplier counts as zero below rel times the largest (its sign and its side's
        // activity are then not judged: stationarity is).
        let mu_max = mb.iter().chain(ma.iter()).fold(0.0f64, |m, v| m.max(v.abs()));
        let mu_zero = rel * mu_max;
        // Primal feasibility and complementarity, bound by bound and row by row.
        let side = |name: &str, v: f64, lo: f64, hi: f64, size: f64, mu: f64| -> Result<(), String> {
            let tol = rel * size;
            if v > hi + tol || v < lo - tol || !v.is_finite() {
                return Err(format!(
                    "{name}: value {v:e} outside [{lo:e}, {hi:e}] (tol {tol:e})"
                ));
            }
            if mu > mu_zero && (hi - v).abs() > tol {
                return Err(format!(
                    "{name}: mu {mu:e} > 0 but upper {hi:e} inactive at {v:e}"
                ));
            }
            if mu < -mu_zero && (v - lo).abs() > tol {
                return Err(format!(
                    "{name}: mu {mu:e} < 0 but lower {lo:e} inactive at {v:e}"
                ));
            }
            Ok(())
        };
        let finite_abs = |b: f64| if b.is_finite() { b.abs() } else { 0.0 };
        for i in 0..N {
            let size = finite_abs(self.lb[i]).max(finite_abs(self.ub[i])).max(x[i].abs());
            side(&format!("bound {i}"), x[i], self.lb[i], self.ub[i], size, mb[i])?;
        }
        for j in 0..M {
            let v: f64 = (0..N).map(|k| self.a[j][k] * x[k]).sum();
            let ax: f64 = (0..N).map(|k| (self.a[j][k] * x[k]).abs()).sum();
            let size = finite_abs(self.lba[j]).max(finite_abs(self.uba[j])).max(ax);
            side(&format!("row {j}"), v, self.lba[j], self.uba[j], size, ma[j])?;
        }
        // Stationarity: H x + f + mu_b + A' mu_a = 0.
        let mut scale = 0.0f64;
        let mut worst = 0.0f64;
        for i in 0..N {
            let mut r = self.f[i] + mb[i];
            let mut s = self.f[i].abs().max(mb[i].abs());
            for k in 0..N {
                r += self.h[i][k] * x[k];
                s = s.max((self.h[i][k] * x[k]).abs());
            }
            for j in 0..M {
                r += self.a[j][i] * ma[j];
                s = s.max((self.a[j][i] * ma[j]).abs());
            }
            worst = worst.max(r.abs());
            scale = scale.max(s);
        }
        let hs = self.h.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        scale = scale.max(hs * xs);
        if !(worst <= rel * scale) {
            return Err(format!("stationarity residual {worst:e} against scale {scale:e}"));
        }
        Ok(())
    }

    /// The problem with H and f scaled by s (the same minimizer, multipliers times s).
    fn scaled(&self, s: f64) -> Self {
        Problem {
            h: self.h.map(|r| r.map(|v| v * s)),
            f: self.f.map(|v| v * s),
            ..self.clone_data()
        }
    }

    fn clone_data(&self) -> Self {
        Problem {
            h: self.h,
            a: self.a,
            f: self.f,
            lb: self.lb,
            ub: self.ub,
            lba: self.lba,
            uba: self.uba,
        }
    }
}

