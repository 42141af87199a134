//! Scenarios: the built-in ones (docs/model.md, section Scenarios) and TOML files with the
//! same fields (docs/formats.md, docs/scenario-example.toml). Every field but `name`,
//! `duration`, `waypoints` and `speed` has a default; an unknown field or a bad value is an
//! error that names the field, and so is a value the chosen float type cannot hold.

use crate::error::PlantError;
use crate::names::{serde_named, serde_named_opt};
use crate::precision::Precision;
use controller::controller::{
    MAX_HEADING, MAX_POSITION, MAX_SPEED, MAX_YAW_RATE, PAPER_NP, PAPER_NPU, PAPER_NU, PAPER_NUU,
};
use controller::guidance::MAX_WAYPOINTS;
use controller::{
    BetaMode, ConfigError, ControllerConfig, ControllerKind, GuidanceConfig, GuidanceError, MpcTuning,
    PaperController, ParamSet, QpSettings, Real, SurgeModelForm, VesselParams, VesselState,
};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A scenario: path, speed schedule, initial state, tuning, disturbance.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    /// One line for `plant scenarios`.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// Simulated time, s.
    pub duration: f64,
    /// Controller sample time, s.
    #[serde(default = "default_ts")]
    pub ts: f64,
    /// Vessel parameter set: "cs2" (Iz = 1.76) or "cs2-table-literal" (Iz = 17.6).
    #[serde(default = "default_params", with = "serde_named")]
    pub params: ParamSet,
    /// The budget of each QP solve, working-set changes (`QpSettings::max_iter`); the
    /// default, [`MAX_QP_BUDGET`], is the solver's safety net. A solve that uses it up is a
    /// budget exit.
    #[serde(default = "default_qp_budget")]
    pub qp_budget: u16,
    /// Way-points [x, y], NED, m.
    #[serde(deserialize_with = "exact_rows::<_, 2>")]
    pub waypoints: Vec<[f64; 2]>,
    /// Commanded speed steps [t, u_d].
    #[serde(deserialize_with = "exact_rows::<_, 2>")]
    pub speed: Vec<[f64; 2]>,
    #[serde(default)]
    pub initial: Initial,
    #[serde(default)]
    pub guidance: GuidanceSection,
    #[serde(default)]
    #[serde(deserialize_with = "heading_section")]
    pub heading: MpcSection,
    #[serde(default = "MpcSection::surge_default", deserialize_with = "surge_section")]
    pub surge: MpcSection,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disturbance: Option<Disturbance>,
    /// The controllers `plant test` runs this file with when none are given on its command
    /// line (default: every controller).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub controllers: Vec<String>,
    /// The fault schedule (`[[fault]]`), applied by the plant: [`crate::faults`].
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fault: Vec<crate::faults::FaultSpec>,
    /// The expectations (`[[expect]]`), judged by the plant: [`crate::expect`].
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub expect: Vec<crate::expect::ExpectSpec>,
    /// A plant of the user's, an FMI 3.0 co-simulation FMU, in place of the built-in one:
    /// [`crate::fmu_plant`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant: Option<crate::fmu_plant::PlantSection>,
}

/// The most `[[fault]]` entries of a scenario (trajectory.csv marks them in a 64-bit set).
pub const MAX_FAULTS: usize = 64;

/// An array of exactly N numbers (serde's fixed-size arrays would drop extra entries of a
/// TOML array without a word: `[0.0, 0.8, 3.0]` for a speed step read as `[0.0, 0.8]`).
fn exact<'de, D: serde::Deserializer<'de>, const N: usize>(d: D) -> Result<[f64; N], D::Error> {
    let v = Vec::<f64>::deserialize(d)?;
    <[f64; N]>::try_from(v.as_slice())
        .map_err(|_| serde::de::Error::custom(format!("needs exactly {N} numbers, got {}", v.len())))
}

/// A list of arrays of exactly N numbers each; the error names the entry.
fn exact_rows<'de, D: serde::Deserializer<'de>, const N: usize>(d: D) -> Result<Vec<[f64; N]>, D::Error> {
    let v = Vec::<Vec<f64>>::deserialize(d)?;
    v.iter()
        .enumerate()
        .map(|(i, row)| {
            <[f64; N]>::try_from(row.as_slice()).map_err(|_| {
                serde::de::Error::custom(format!("entry {i} needs exactly {N} numbers, got {}", row.len()))
            })
        })
        .collect()
}

fn default_ts() -> f64 {
    0.1
}
fn default_qp_budget() -> u16 {
    MAX_QP_BUDGET
}
fn default_params() -> ParamSet {
    ParamSet::Cs2
}

/// The most controller ticks a run may have: 10^7 (11.6 days at Ts = 0.1 s). A run keeps
/// about 130 bytes per tick for its metrics and figures (1.3 GB at the limit) and writes
/// about 200 bytes per tick to trajectory.csv.
pub const MAX_TICKS: usize = 10_000_000;

/// The range of the LOS lookahead distance, m: a centimetre to 100 km (a lookahead far below
/// the hull's length turns the guidance into a bang-bang law; 1e-200 made every tick NaN).
pub const MIN_DELTA: f64 = 0.01;
/// See [`MIN_DELTA`].
pub const MAX_DELTA: f64 = 1.0e5;

/// The largest `qp_budget`: the MPCs' budget (`QpSettings::mpc`, a safety net the
/// controller's problems do not reach), above which a budget bounds nothing it does not.
pub const MAX_QP_BUDGET: u16 = controller::qp::MPC_MAX_ITER;

/// The largest scenario file, bytes (a full file with 32 way-points is about 2 KiB).
pub const MAX_FILE_BYTES: u64 = 1 << 20;

/// The longest scenario name: it names output directories.
pub const MAX_NAME_LEN: usize = 64;

/// The text of a small input file (a scenario, a sweep spec), read bounded at
/// [`MAX_FILE_BYTES`] (`/dev/zero` must not fill the memory); `what` names it in the errors.
pub fn read_bounded(path: &Path, what: &str) -> Result<String, PlantError> {
    let bad =
        |e: &dyn std::fmt::Display| PlantError::usage(format!("cannot read {what} {}: {e}", path.display()));
    let file = std::fs::File::open(path).map_err(|e| bad(&e))?;
    let mut bytes = Vec::new();
    std::io::Read::read_to_end(&mut std::io::Read::take(file, MAX_FILE_BYTES + 1), &mut bytes)
        .map_err(|e| bad(&e))?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(bad(&format!("larger than {} KiB", MAX_FILE_BYTES / 1024)));
    }
    String::from_utf8(bytes).map_err(|_| bad(&"not UTF-8 text"))
}

/// The text of the file `name_or_file` of a `what` (a scenario, a sweep spec) that is not
/// one of the built-ins `builtins`: a name that is neither a built-in nor a .toml path nor an
/// existing file is an error listing the built-ins. Read with [`read_bounded`].
pub fn file_text(name_or_file: &str, what: &str, builtins: &[&str]) -> Result<String, PlantError> {
    let path = Path::new(name_or_file);
    if !name_or_file.ends_with(".toml") && !path.exists() {
        return Err(PlantError::usage(format!(
            "unknown {what} '{name_or_file}': not a built-in ({}) and not a .toml file",
            builtins.join(", ")
        )));
    }
    read_bounded(path, &format!("{what} file"))
}

/// TOML text read into `T`; `what` names the file in the errors. toml's message shows the
/// line; the path names the field, also for errors the message alone would not place (a bad
/// name in `[surge] model` says only `model`).
pub fn parse_toml<T: serde::de::DeserializeOwned>(text: &str, what: &str) -> Result<T, PlantError> {
    let bad = |e: &dyn std::fmt::Display| PlantError::usage(format!("{what}: {e}"));
    let de = toml::Deserializer::parse(text).map_err(|e| bad(&e))?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        if path == "." || path.is_empty() {
            bad(e.inner())
        } else {
            bad(&format!("`{path}`: {}", e.inner()))
        }
    })
}

/// Initial state; omitted fields are zero.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Initial {
    pub x: f64,
    pub y: f64,
    pub psi: f64,
    pub u: f64,
    pub v: f64,
    pub r: f64,
}

/// LOS guidance, eq (12), and leg switching.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct GuidanceSection {
    /// Lookahead distance Delta, m.
    pub delta: f64,
    /// Leg switch when the along-track distance left is below this, m.
    pub switch_distance: f64,
    /// "measured" | "filtered" | "zero" | "adaptive".
    #[serde(with = "serde_named")]
    pub beta: BetaMode,
    /// Time constant of the "filtered" beta, s.
    pub beta_time_constant: f64,
    /// Gain of the "adaptive" beta.
    pub adaptive_gain: f64,
    /// Preview the next leg in the heading MPC's reference (not in the paper).
    pub preview: bool,
}

impl Default for GuidanceSection {
    fn default() -> Self {
        GuidanceSection {
            delta: 8.0,
            switch_distance: 4.0,
            // The default by measurement (see the README): "measured" makes the loop spin
            // on 90 deg turns, "filtered" is underdamped at 2 s and loses SMPC's path on
            // `sharp` at 5 s, "zero" leaves an offset under a steady sway force; the
            // adaptive LOS converges on every built-in scenario and removes that offset.
            beta: BetaMode::Adaptive,
            beta_time_constant: 5.0,
            adaptive_gain: 0.005,
            preview: false,
        }
    }
}

/// One MPC: horizons (which must equal the compiled sizes), weights, limits. A section in a
/// file may give any subset of the fields; the rest are that MPC's defaults (the heading's
/// and the surge's differ, so each section is read through `PartialMpc`).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct MpcSection {
    pub np: usize,
    pub nu: usize,
    pub q: f64,
    pub r: f64,
    pub tau_max: f64,
    pub dtau_max: f64,
    /// Surge only: "jacobian" or "literal" (A1 = exp(a1 Ts)).
    #[serde(default, skip_serializing_if = "Option::is_none", with = "serde_named_opt")]
    pub model: Option<SurgeModelForm>,
}

impl Default for MpcSection {
    /// The heading MPC of section 4: Np 70, Nu 30, Q = R = I, |tau_z| <= 1, |dtau_z| <= 0.5.
    fn default() -> Self {
        MpcSection {
            np: PAPER_NP,
            nu: PAPER_NU,
            q: 1.0,
            r: 1.0,
            tau_max: 1.0,
            dtau_max: 0.5,
            model: None,
        }
    }
}

/// A `[heading]` or `[surge]` section as written: every field optional.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PartialMpc {
    np: Option<usize>,
    nu: Option<usize>,
    q: Option<f64>,
    r: Option<f64>,
    tau_max: Option<f64>,
    dtau_max: Option<f64>,
    #[serde(default, with = "serde_named_opt")]
    model: Option<SurgeModelForm>,
}

impl PartialMpc {
    fn over(self, d: MpcSection) -> MpcSection {
        MpcSection {
            np: self.np.unwrap_or(d.np),
            nu: self.nu.unwrap_or(d.nu),
            q: self.q.unwrap_or(d.q),
            r: self.r.unwrap_or(d.r),
            tau_max: self.tau_max.unwrap_or(d.tau_max),
            dtau_max: self.dtau_max.unwrap_or(d.dtau_max),
            model: self.model.or(d.model),
        }
    }
}

fn heading_section<'de, D: serde::Deserializer<'de>>(d: D) -> Result<MpcSection, D::Error> {
    Ok(PartialMpc::deserialize(d)?.over(MpcSection::default()))
}

fn surge_section<'de, D: serde::Deserializer<'de>>(d: D) -> Result<MpcSection, D::Error> {
    Ok(PartialMpc::deserialize(d)?.over(MpcSection::surge_default()))
}

impl MpcSection {
    /// The surge MPC of section 4: Npu 30, Nuu 5, Q = R = I, |tau_x| <= 5, no printed rate bound (+-5).
    pub fn surge_default() -> Self {
        MpcSection {
            np: PAPER_NPU,
            nu: PAPER_NUU,
            q: 1.0,
            r: 1.0,
            tau_max: 5.0,
            dtau_max: 5.0,
            model: Some(SurgeModelForm::Jacobian),
        }
    }
}

/// Band-limited white noise plus a constant force (section 4's disturbances 1 and 2).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Disturbance {
    /// Noise power P: samples N(0, P / Ts) held for one controller tick.
    pub noise_power: f64,
    /// Weights of the noise on surge, sway, yaw.
    #[serde(deserialize_with = "exact::<_, 3>")]
    pub noise_channels: [f64; 3],
    /// Constant force: surge N, sway N, yaw N m.
    #[serde(deserialize_with = "exact::<_, 3>")]
    pub constant: [f64; 3],
    pub seed: u64,
}

impl Default for Disturbance {
    fn default() -> Self {
        Disturbance {
            noise_power: 0.0025,
            noise_channels: [1.0, 1.0, 0.0],
            constant: [0.0, 0.0, 0.0],
            seed: 1,
        }
    }
}

impl Disturbance {
    /// Section 4's disturbance 1 (the `-dist1` built-ins): noise of power 0.0025 on surge
    /// and sway plus a constant 0.3 N on surge, seed 1.
    pub fn paper_1() -> Self {
        Disturbance {
            constant: [0.3, 0.0, 0.0],
            ..Disturbance::default()
        }
    }

    /// Section 4's disturbance 2 (the `-dist2` built-ins): the noise of disturbance 1 only.
    pub fn paper_2() -> Self {
        Disturbance::default()
    }
}

const PAPER_PATH: [[f64; 2]; 5] = [
    [0.0, 0.0],
    [15.0, 0.0],
    [75.0, 60.0],
    [75.0, 145.0],
    [45.0, 175.0],
];
const SHARP_PATH: [[f64; 2]; 5] = [
    [0.0, 0.0],
    [15.0, 0.0],
    [15.0, 105.0],
    [100.0, 105.0],
    [100.0, 85.0],
];

/// The names of the built-in scenarios, in listing order.
pub const BUILTIN: [&str; 8] = [
    "paper",
    "paper-dist1",
    "paper-dist2",
    "sharp",
    "sharp-dist1",
    "sharp-dist2",
    "paper-table1",
    "sharp-table1",
];

impl Scenario {
    fn base(name: &str, description: &str, path: &[[f64; 2]]) -> Self {
        Scenario {
            name: name.into(),
            description: description.into(),
            duration: 400.0,
            ts: default_ts(),
            params: default_params(),
            qp_budget: default_qp_budget(),
            waypoints: path.to_vec(),
            speed: vec![[0.0, 0.8], [200.0, 0.6]],
            initial: Initial {
                u: 0.5,
                ..Initial::default()
            },
            guidance: GuidanceSection::default(),
            heading: MpcSection::default(),
            surge: MpcSection::surge_default(),
            disturbance: None,
            controllers: Vec::new(),
            fault: Vec::new(),
            expect: Vec::new(),
            plant: None,
        }
    }

    /// A built-in scenario by name.
    pub fn builtin(name: &str) -> Option<Self> {
        let dist1 = Disturbance::paper_1();
        let dist2 = Disturbance::paper_2();
        let s = match name {
            "paper" => Self::base(name, "section 4: three 45 deg turns, no disturbance", &PAPER_PATH),
            "paper-dist1" => Scenario {
                disturbance: Some(dist1),
                ..Self::base(
                    name,
                    "paper path, disturbance 1: noise power 0.0025 + 0.3 N on surge",
                    &PAPER_PATH,
                )
            },
            "paper-dist2" => Scenario {
                disturbance: Some(dist2),
                ..Self::base(
                    name,
                    "paper path, disturbance 2: noise power 0.0025 only",
                    &PAPER_PATH,
                )
            },
            "sharp" => Self::base(name, "three 90 deg turns, no disturbance", &SHARP_PATH),
            "sharp-dist1" => Scenario {
                disturbance: Some(dist1),
                ..Self::base(
                    name,
                    "sharp path, disturbance 1: noise + 0.3 N on surge",
                    &SHARP_PATH,
                )
            },
            "sharp-dist2" => Scenario {
                disturbance: Some(dist2),
                ..Self::base(name, "sharp path, disturbance 2: noise only", &SHARP_PATH)
            },
            // Table 1 as printed (Iz = 17.6 kg m^2, ten times CyberShip II's inertia).
            "paper-table1" => Scenario {
                params: ParamSet::Cs2TableLiteral,
                ..Self::base(
                    name,
                    "paper path with Table 1 as printed (Iz = 17.6 kg m^2)",
                    &PAPER_PATH,
                )
            },
            "sharp-table1" => Scenario {
                params: ParamSet::Cs2TableLiteral,
                ..Self::base(
                    name,
                    "sharp path with Table 1 as printed (Iz = 17.6 kg m^2)",
                    &SHARP_PATH,
                )
            },
            _ => return None,
        };
        Some(s)
    }

    /// A built-in name, or a path to a TOML file.
    pub fn load(name_or_file: &str) -> Result<Self, PlantError> {
        if let Some(s) = Self::builtin(name_or_file) {
            return Ok(s);
        }
        // Read bounded: a scenario is a page of TOML (`--scenario /dev/zero` must not fill
        // the memory).
        let text = file_text(name_or_file, "scenario", &BUILTIN)?;
        Self::load_str(&text, name_or_file)
    }

    /// Parses and checks scenario TOML; `file` names it in the errors.
    pub fn load_str(text: &str, file: &str) -> Result<Self, PlantError> {
        let mut s: Scenario = parse_toml(text, &format!("scenario file {file}"))?;
        // The FMU's path as the scenario file's directory reads it.
        if let Some(p) = &mut s.plant {
            let fmu = Path::new(&p.fmu);
            if fmu.is_relative() {
                if let Some(dir) = Path::new(file).parent() {
                    p.fmu = dir.join(fmu).display().to_string();
                }
            }
        }
        s.check(Precision::F64)
            .map_err(|e| PlantError::usage(format!("scenario file {file}: {e}")))?;
        Ok(s)
    }

    /// Every check of a scenario for a controller in `precision`: the values ([`validate`]),
    /// then the controllers built from them (both surge methods, every commanded speed), so
    /// that what the values alone do not show (a QP that cannot be set up, a value beyond
    /// f32) is an error of the scenario that names the field, not a run that falls back on
    /// every tick.
    ///
    /// [`validate`]: Scenario::validate
    pub fn check(&self, precision: Precision) -> Result<(), String> {
        self.validate()?;
        for method in ControllerKind::ALL {
            match precision {
                Precision::F64 => drop(self.build_controller::<f64>(method)?),
                Precision::F32 => drop(self.build_controller::<f32>(method)?),
            }
        }
        Ok(())
    }

    /// The controller of this scenario in float type T (boxed: it holds every buffer, 43 KB
    /// in f32 and 86 KB in f64). It is also built once at each later commanded speed, where
    /// the running controller re-linearizes, so that every operating point of the schedule
    /// is known to set up. Errors name the field.
    pub fn build_controller<T: Real>(
        &self,
        method: ControllerKind,
    ) -> Result<Box<PaperController<T>>, String> {
        let config = self.controller_config::<T>(method)?;
        let at_speed = |u: f64| {
            let mut c = config.clone();
            c.speed.clear();
            let _ = c.speed.push([T::zero(), T::of(u)]);
            PaperController::<T>::new(c).map(Box::new)
        };
        for (i, step) in self.speed.iter().enumerate().skip(1) {
            at_speed(step[1]).map_err(|e| self.describe::<T>(e, i, &at_speed))?;
        }
        PaperController::<T>::new(config.clone())
            .map(Box::new)
            .map_err(|e| self.describe::<T>(e, 0, &at_speed))
    }

    /// What a refused configuration means in the scenario's fields. `i` is the speed step the
    /// controller was linearized at; a QP that cannot be set up there but can at the paper's
    /// 0.8 m/s is the speed's fault, else the tuning's.
    fn describe<T: Real>(
        &self,
        e: ConfigError,
        i: usize,
        at_speed: &dyn Fn(f64) -> Result<Box<PaperController<T>>, ConfigError>,
    ) -> String {
        let in_t = if core::mem::size_of::<T>() == 4 {
            " (in f32)"
        } else {
            ""
        };
        let what = match e {
            ConfigError::Guidance(GuidanceError::Parameter(f)) => {
                format!("`guidance.{f}` is out of range")
            }
            ConfigError::Guidance(g) => format!("`waypoints`: {g:?}"),
            ConfigError::Model => format!("`params` \"{}\": singular mass matrix", self.params.name()),
            ConfigError::SampleTime => "`ts` is out of range".into(),
            ConfigError::Sizes => "the coupled MPC's horizons do not fit together".into(),
            ConfigError::SpeedSchedule => "`speed` is out of range".into(),
            ConfigError::Tuning(sec) => {
                format!("`{sec}.q`/`{sec}.r`/`{sec}.tau_max`/`{sec}.dtau_max` are out of range")
            }
            ConfigError::Qp(sec, status) => {
                let u = self.speed[i][1];
                if at_speed(0.8).is_ok() {
                    format!(
                        "`speed[{i}]`: the {sec} MPC cannot be set up at u_d = {u} m/s ({status:?}); the same settings set up at the paper's 0.8 m/s"
                    )
                } else {
                    format!(
                        "the {sec} QP cannot be set up ({status:?}) with these settings at any speed: check `ts` ({}) and `{sec}.q`, `{sec}.r`, `{sec}.tau_max`, `{sec}.dtau_max`",
                        self.ts
                    )
                }
            }
        };
        format!("{what}{in_t}")
    }

    /// The scenario as TOML (what `plant scenarios --show` prints).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# cannot serialize: {e}\n"))
    }

    /// Checks every value and the range it is accepted in (docs/formats.md lists them); the
    /// error names the field.
    pub fn validate(&self) -> Result<(), String> {
        let pos = |name: &str, v: f64| -> Result<(), String> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("`{name}` must be positive and finite, got {v:?}"))
            }
        };
        let plain = !self.name.is_empty()
            && self.name.len() <= MAX_NAME_LEN
            && !self.name.starts_with('.')
            && self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
        if !plain {
            return Err(format!(
                "`name` names the output directory: 1 to {MAX_NAME_LEN} of A-Z a-z 0-9 - _ . (not first), got \"{}\"",
                self.name.escape_default()
            ));
        }
        pos("duration", self.duration)?;
        pos("ts", self.ts)?;
        if self.duration < self.ts {
            return Err(format!(
                "`duration` ({}) is shorter than `ts` ({})",
                self.duration, self.ts
            ));
        }
        if self.duration / self.ts > MAX_TICKS as f64 {
            return Err(format!(
                "`duration` / `ts` = {:.3e} ticks, more than the limit of {MAX_TICKS}",
                self.duration / self.ts
            ));
        }
        if self.waypoints.len() < 2 {
            return Err(format!(
                "`waypoints` needs at least 2 points, got {}",
                self.waypoints.len()
            ));
        }
        if self.waypoints.len() > MAX_WAYPOINTS {
            return Err(format!(
                "`waypoints` holds {} points, more than the capacity of {MAX_WAYPOINTS}",
                self.waypoints.len()
            ));
        }
        for (i, w) in self.waypoints.iter().enumerate() {
            if !(w[0].abs() <= MAX_POSITION && w[1].abs() <= MAX_POSITION) {
                return Err(format!(
                    "`waypoints[{i}]` = [{}, {}] is not within +-{MAX_POSITION:e} m",
                    w[0], w[1]
                ));
            }
            if i > 0 && *w == self.waypoints[i - 1] {
                return Err(format!(
                    "`waypoints[{i}]` repeats waypoints[{}] (a zero-length leg)",
                    i - 1
                ));
            }
        }
        if self.speed.is_empty() {
            return Err("`speed` needs at least one [t, u_d] step".into());
        }
        if self.speed.len() > controller::controller::MAX_SPEED_STEPS {
            return Err(format!(
                "`speed` holds {} steps, more than the capacity of {}",
                self.speed.len(),
                controller::controller::MAX_SPEED_STEPS
            ));
        }
        for (i, s) in self.speed.iter().enumerate() {
            if !(s[0].is_finite() && s[1].is_finite()) {
                return Err(format!("`speed[{i}]` is not finite"));
            }
            if i > 0 && s[0] <= self.speed[i - 1][0] {
                return Err(format!("`speed[{i}]`: times must be strictly ascending"));
            }
            if !(s[1] > 0.0 && s[1] <= MAX_SPEED) {
                return Err(format!(
                    "`speed[{i}]`: the commanded speed u_d must be in (0, {MAX_SPEED}] m/s, got {}",
                    s[1]
                ));
            }
        }
        // The initial state must be one the controller accepts as a measurement, with room
        // to move: at the plausibility limits themselves (psi = 1e6 rad) the first tick's
        // motion carries it beyond, and every later tick gets the safe command, a run that
        // looks perfect and controls nothing. So a tenth of each limit for the pose (which
        // drifts), the limit itself for the velocities (which the run shows, or blows up on).
        let i = &self.initial;
        for (n, v, limit, unit) in [
            ("x", i.x, MAX_POSITION / 10.0, "m"),
            ("y", i.y, MAX_POSITION / 10.0, "m"),
            ("psi", i.psi, MAX_HEADING / 10.0, "rad"),
            ("u", i.u, MAX_SPEED, "m/s"),
            ("v", i.v, MAX_SPEED, "m/s"),
            ("r", i.r, MAX_YAW_RATE, "rad/s"),
        ] {
            if !(v.is_finite() && v.abs() <= limit) {
                return Err(format!(
                    "`initial.{n}` = {v:?} is beyond +-{limit:e} {unit} (the controller refuses measurements past +-{:e})",
                    if n == "x" || n == "y" { MAX_POSITION } else if n == "psi" { MAX_HEADING } else { limit }
                ));
            }
        }
        let g = &self.guidance;
        pos("guidance.delta", g.delta)?;
        if !(MIN_DELTA..=MAX_DELTA).contains(&g.delta) {
            return Err(format!(
                "`guidance.delta` must be in [{MIN_DELTA}, {MAX_DELTA}] m, got {:?}",
                g.delta
            ));
        }
        pos("guidance.switch_distance", g.switch_distance)?;
        pos("guidance.beta_time_constant", g.beta_time_constant)?;
        if !(g.adaptive_gain.is_finite() && g.adaptive_gain >= 0.0) {
            return Err(format!(
                "`guidance.adaptive_gain` must be >= 0, got {}",
                g.adaptive_gain
            ));
        }
        // A leg no longer than the switch distance is switched past at once, never sailed.
        for (k, w) in self.waypoints.windows(2).enumerate() {
            let length = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
            if g.switch_distance >= length {
                return Err(format!(
                    "`guidance.switch_distance` = {} m is not shorter than leg {k} (waypoints[{k}] to waypoints[{}], {length:.3} m): the leg would be skipped",
                    g.switch_distance,
                    k + 1
                ));
            }
        }
        for (sec, m, np, nu) in [
            ("heading", &self.heading, PAPER_NP, PAPER_NU),
            ("surge", &self.surge, PAPER_NPU, PAPER_NUU),
        ] {
            if m.np != np || m.nu != nu {
                return Err(format!(
                    "`{sec}.np`/`{sec}.nu` = {}/{} do not match the compiled sizes {np}/{nu}",
                    m.np, m.nu
                ));
            }
            pos(&format!("{sec}.q"), m.q)?;
            pos(&format!("{sec}.r"), m.r)?;
            pos(&format!("{sec}.tau_max"), m.tau_max)?;
            pos(&format!("{sec}.dtau_max"), m.dtau_max)?;
        }
        if !(1..=MAX_QP_BUDGET).contains(&self.qp_budget) {
            return Err(format!(
                "`qp_budget` must be 1 to {MAX_QP_BUDGET} working-set changes, got {}",
                self.qp_budget
            ));
        }
        if self.heading.model.is_some() {
            return Err("`heading.model` is not a field (only `surge.model` is)".into());
        }
        if let Some(d) = &self.disturbance {
            if !(d.noise_power.is_finite() && d.noise_power >= 0.0) {
                return Err(format!(
                    "`disturbance.noise_power` must be >= 0, got {}",
                    d.noise_power
                ));
            }
            if d.noise_channels
                .iter()
                .chain(d.constant.iter())
                .any(|v| !v.is_finite())
            {
                return Err("`disturbance.noise_channels`/`constant` must be finite".into());
            }
        }
        if self.fault.len() > MAX_FAULTS {
            return Err(format!(
                "`fault` holds {} entries, more than {MAX_FAULTS}",
                self.fault.len()
            ));
        }
        crate::faults::check(&self.fault, self.ts, self.ticks())?;
        crate::expect::check(&self.expect, self.fault.len(), self.duration)?;
        let kinds = self.controller_kinds()?;
        if let Some(k) = (1..kinds.len()).find(|&k| kinds[..k].contains(&kinds[k])) {
            return Err(format!("`controllers[{k}]` repeats \"{}\"", self.controllers[k]));
        }
        Ok(())
    }

    /// Number of controller ticks in the run.
    pub fn ticks(&self) -> usize {
        (self.duration / self.ts).round() as usize
    }

    /// The commanded speed u_d at time t, m/s: the last step of `speed` at or before t, the
    /// first step's before any (as the controller reads its schedule).
    pub fn commanded_speed(&self, t: f64) -> f64 {
        let mut u_d = self.speed.first().map_or(0.0, |s| s[1]);
        for s in &self.speed {
            if s[0] <= t {
                u_d = s[1];
            }
        }
        u_d
    }

    /// The fault schedule, checked (the scenario's check passed it).
    pub fn fault_schedule(&self) -> Result<crate::faults::Schedule, PlantError> {
        let faults = crate::faults::check(&self.fault, self.ts, self.ticks())
            .map_err(|e| PlantError::usage(format!("scenario {}: {e}", self.name)))?;
        Ok(crate::faults::Schedule::new(
            faults,
            self.ts,
            (self.surge.tau_max, self.heading.tau_max),
        ))
    }

    /// The controllers the file names (`controllers`), in its order.
    pub fn controller_kinds(&self) -> Result<Vec<ControllerKind>, String> {
        use crate::names::Named;
        self.controllers
            .iter()
            .enumerate()
            .map(|(i, c)| ControllerKind::parse(c).map_err(|e| format!("`controllers[{i}]` {e}")))
            .collect()
    }

    /// The parameter set.
    pub fn param_set(&self) -> ParamSet {
        self.params
    }

    /// The initial vessel state.
    pub fn initial_state(&self) -> VesselState<f64> {
        let i = &self.initial;
        VesselState {
            x: i.x,
            y: i.y,
            psi: i.psi,
            u: i.u,
            v: i.v,
            r: i.r,
        }
    }

    /// The controller configuration of this scenario in float type T. A value that T cannot
    /// hold (1e300 in f32 is infinite) is an error naming the field.
    pub fn controller_config<T: Real>(&self, method: ControllerKind) -> Result<ControllerConfig<T>, String> {
        self.validate()?;
        let c = |field: &str, v: f64| -> Result<T, String> {
            let t = T::of(v);
            if t.is_finite() {
                Ok(t)
            } else {
                Err(format!(
                    "`{field}` = {v:?} is beyond the range of {}",
                    std::any::type_name::<T>()
                ))
            }
        };
        let mut waypoints = heapless::Vec::new();
        for (i, w) in self.waypoints.iter().enumerate() {
            let f = format!("waypoints[{i}]");
            waypoints
                .push([c(&f, w[0])?, c(&f, w[1])?])
                .map_err(|_| "`waypoints`: too many".to_string())?;
        }
        let mut speed = heapless::Vec::new();
        for (i, s) in self.speed.iter().enumerate() {
            let f = format!("speed[{i}]");
            speed
                .push([c(&f, s[0])?, c(&f, s[1])?])
                .map_err(|_| "`speed`: too many steps".to_string())?;
        }
        let tuning = |sec: &str, m: &MpcSection| -> Result<MpcTuning<T>, String> {
            Ok(MpcTuning {
                q: c(&format!("{sec}.q"), m.q)?,
                r: c(&format!("{sec}.r"), m.r)?,
                tau_max: c(&format!("{sec}.tau_max"), m.tau_max)?,
                dtau_max: c(&format!("{sec}.dtau_max"), m.dtau_max)?,
            })
        };
        let g = &self.guidance;
        Ok(ControllerConfig {
            params: VesselParams::<f64>::named(self.params).cast(),
            ts: c("ts", self.ts)?,
            method,
            waypoints,
            speed,
            guidance: GuidanceConfig {
                delta: c("guidance.delta", g.delta)?,
                switch_distance: c("guidance.switch_distance", g.switch_distance)?,
                beta_mode: g.beta,
                beta_time_constant: c("guidance.beta_time_constant", g.beta_time_constant)?,
                adaptive_gain: c("guidance.adaptive_gain", g.adaptive_gain)?,
                preview: g.preview,
            },
            heading: tuning("heading", &self.heading)?,
            surge: tuning("surge", &self.surge)?,
            surge_model: self.surge.model.unwrap_or(SurgeModelForm::Jacobian),
            qp: QpSettings {
                max_iter: self.qp_budget,
                ..QpSettings::mpc()
            },
        })
    }
}
