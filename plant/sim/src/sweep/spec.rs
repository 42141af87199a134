//! The spec of a sweep: the axes (turn angle, commanded speed, parameter set, disturbance
//! and its seeds) and the controllers, from a built-in (`quick`, `default`) or a TOML file
//! (docs/formats.md, section "Sweep spec file"; docs/sweep-example.toml). Every value is
//! checked here, so that a bad spec is refused (exit 2) before any case runs.

use super::Controller;
use crate::error::PlantError;
use crate::names::Named;
use crate::scenario::{file_text, parse_toml, Disturbance, MAX_NAME_LEN};
use controller::ParamSet;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The turn angles a case may have, deg: above 0, at most 175 (a 180 deg turn sends the
/// next leg back along the last one, and the loop count of docs/metrics.md cannot tell the
/// way round).
pub const ANGLE_RANGE_DEG: (f64, f64) = (1.0, 175.0);
/// The commanded speeds a case may have, m/s: CyberShip II with |tau_x| <= 5 N holds about
/// 1.09 m/s at most (docs/model.md, eq (4) with the input gain 2 of eq (5)); 2 m/s leaves room
/// to see the saturation, beyond is no ship of this model.
pub const SPEED_RANGE: (f64, f64) = (0.05, 2.0);
/// Turns per generated path: 1 to 8 (a path of `turns + 1` legs; the controller holds 32
/// way-points).
pub const MAX_TURNS: usize = 8;
/// The most values one axis may list or step through.
pub const MAX_AXIS_VALUES: usize = 1000;
/// The most cases a sweep may have (a case is a few hundred ms of one core at most).
pub const MAX_CASES: usize = 100_000;

/// The names of the built-in specs, in listing order.
pub const BUILTIN_SPECS: [&str; 3] = ["quick", "default", "coupled"];

/// A disturbance of a case: none, or section 4's disturbance 1 or 2 with a seed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum DisturbanceKind {
    /// No external force.
    None,
    /// Noise of power 0.0025 on surge and sway plus 0.3 N on surge (`-dist1` built-ins).
    Dist1,
    /// The noise of disturbance 1 only (`-dist2` built-ins).
    Dist2,
}

impl DisturbanceKind {
    /// Every kind, in documentation order.
    pub const ALL: [DisturbanceKind; 3] = [
        DisturbanceKind::None,
        DisturbanceKind::Dist1,
        DisturbanceKind::Dist2,
    ];

    /// The name in spec files and cases.csv.
    pub fn name(self) -> &'static str {
        match self {
            DisturbanceKind::None => "none",
            DisturbanceKind::Dist1 => "dist1",
            DisturbanceKind::Dist2 => "dist2",
        }
    }

    /// The scenario's disturbance with noise seed `seed`.
    pub fn disturbance(self, seed: u64) -> Option<Disturbance> {
        let d = match self {
            DisturbanceKind::None => return None,
            DisturbanceKind::Dist1 => Disturbance::paper_1(),
            DisturbanceKind::Dist2 => Disturbance::paper_2(),
        };
        Some(Disturbance { seed, ..d })
    }
}

impl Named for DisturbanceKind {
    const ALL: &'static [Self] = &DisturbanceKind::ALL;
    fn name(self) -> &'static str {
        DisturbanceKind::name(self)
    }
}

/// One axis as written: a list of values, or `{ from, to, step }` (both ends included).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum Axis {
    List(Vec<f64>),
    Range { from: f64, to: f64, step: f64 },
}

impl Axis {
    /// The values, in order; `field` names the axis in the errors.
    fn values(&self, field: &str) -> Result<Vec<f64>, String> {
        match self {
            Axis::List(v) => {
                if v.is_empty() {
                    return Err(format!("`{field}` is an empty list"));
                }
                if v.len() > MAX_AXIS_VALUES {
                    return Err(format!(
                        "`{field}` lists {} values, more than {MAX_AXIS_VALUES}",
                        v.len()
                    ));
                }
                Ok(v.clone())
            }
            Axis::Range { from, to, step } => {
                if !(from.is_finite() && to.is_finite() && step.is_finite()) {
                    return Err(format!("`{field}`: from, to and step must be finite"));
                }
                if *step <= 0.0 {
                    return Err(format!("`{field}.step` must be positive, got {step}"));
                }
                if to < from {
                    return Err(format!("`{field}`: `to` ({to}) is below `from` ({from})"));
                }
                let n = ((to - from) / step + 1e-9).floor() + 1.0;
                if n > MAX_AXIS_VALUES as f64 {
                    return Err(format!(
                        "`{field}` steps through {n} values, more than {MAX_AXIS_VALUES}"
                    ));
                }
                // Each value from its index (no accumulated rounding), to the micro-unit.
                Ok((0..n as usize).map(|i| round6(from + i as f64 * step)).collect())
            }
        }
    }
}

/// The `[grid]` section: every angle with every speed.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Grid {
    pub angle_deg: Axis,
    pub speed: Axis,
}

/// The `[random]` section: `draws` (angle, speed) pairs, each uniform in its [min, max],
/// from a ChaCha8 generator seeded with `seed`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RandomDraws {
    pub draws: usize,
    pub seed: u64,
    pub angle_deg: [f64; 2],
    pub speed: [f64; 2],
}

/// A spec as written in a file (and as `canonical` writes it back).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SpecFile {
    pub name: String,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// Controller names (`plant simulate --controller`).
    pub controllers: Vec<String>,
    /// Parameter set names.
    pub params: Vec<String>,
    /// "none", "dist1", "dist2".
    pub disturbances: Vec<String>,
    /// The noise seeds of every disturbance but "none" (which has no noise: one case).
    #[serde(default = "default_seeds")]
    pub seeds: Vec<u64>,
    /// Turns per path.
    #[serde(default = "default_turns")]
    pub turns: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid: Option<Grid>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub random: Option<RandomDraws>,
}

fn default_seeds() -> Vec<u64> {
    vec![1]
}
fn default_turns() -> usize {
    3
}

/// The (angle, speed) points of a spec: a grid or random draws.
#[derive(Clone, Debug, PartialEq)]
pub enum Points {
    Grid { angles: Vec<f64>, speeds: Vec<f64> },
    Random(Vec<(f64, f64)>),
}

/// A checked spec.
#[derive(Clone, Debug, PartialEq)]
pub struct Spec {
    pub name: String,
    pub description: String,
    pub controllers: Vec<Controller>,
    pub params: Vec<ParamSet>,
    pub disturbances: Vec<DisturbanceKind>,
    pub seeds: Vec<u64>,
    pub turns: usize,
    pub points: Points,
    /// The spec as TOML, every default written out: what the manifest records and hashes.
    pub canonical: String,
}

/// One case: a generated path and its conditions (run with every controller of the spec).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Case {
    /// The case's index in the spec's order (cases.csv's `case`).
    pub id: usize,
    pub angle_deg: f64,
    pub speed: f64,
    pub params: ParamSet,
    pub disturbance: DisturbanceKind,
    /// The noise seed; `None` without a disturbance.
    pub seed: Option<u64>,
}

fn round6(v: f64) -> f64 {
    (v * 1e6).round() / 1e6
}

/// Names read through [`Named`]: each known, none twice, at least one.
fn named_list<E: Named + PartialEq>(field: &str, names: &[String]) -> Result<Vec<E>, String> {
    if names.is_empty() {
        return Err(format!(
            "`{field}` is an empty list (one of {})",
            E::names().join(", ")
        ));
    }
    let mut out = Vec::new();
    for (i, n) in names.iter().enumerate() {
        let v = E::parse(n).map_err(|e| format!("`{field}[{i}]` {e}"))?;
        if out.contains(&v) {
            return Err(format!("`{field}` names \"{n}\" twice"));
        }
        out.push(v);
    }
    Ok(out)
}

fn in_range(field: &str, v: f64, (lo, hi): (f64, f64), unit: &str) -> Result<(), String> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(format!("`{field}` = {v} is outside [{lo}, {hi}] {unit}"))
    }
}

impl SpecFile {
    /// A built-in spec by name.
    pub fn builtin(name: &str) -> Option<Self> {
        let all = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let controllers = all(&["smpc", "mbd"]);
        let params = all(&["cs2", "cs2-table-literal"]);
        match name {
            // 3 angles x 2 speeds x 2 parameter sets x (none, dist1 seed 1) = 24 cases.
            "quick" => Some(SpecFile {
                name: name.into(),
                description: "24 cases for the tests: 30/90/150 deg, 0.4/1.0 m/s, both parameter sets, no disturbance and disturbance 1".into(),
                controllers,
                params,
                disturbances: all(&["none", "dist1"]),
                seeds: vec![1],
                turns: 3,
                grid: Some(Grid {
                    angle_deg: Axis::List(vec![30.0, 90.0, 150.0]),
                    speed: Axis::List(vec![0.4, 1.0]),
                }),
                random: None,
            }),
            // 10 angles x 7 speeds x 2 parameter sets x (none + 2 disturbances x 3 seeds)
            // = 980 cases.
            "default" => Some(SpecFile {
                name: name.into(),
                description: "the map: 15-150 deg, 0.3-1.2 m/s, both parameter sets, no disturbance and disturbances 1 and 2 with 3 seeds each".into(),
                controllers,
                params,
                disturbances: all(&["none", "dist1", "dist2"]),
                seeds: vec![1, 2, 3],
                turns: 3,
                grid: Some(Grid {
                    angle_deg: Axis::Range {
                        from: 15.0,
                        to: 150.0,
                        step: 15.0,
                    },
                    speed: Axis::Range {
                        from: 0.3,
                        to: 1.2,
                        step: 0.15,
                    },
                }),
                random: None,
            }),
            // The undisturbed cases of `default` (10 angles x 7 speeds x 2 parameter sets =
            // 140) with the coupled MPC beside SMPC and MBD: the coupled MPC re-linearizes
            // every tick, about 90 times a decoupled tick's work, so it has a spec of its own
            // rather than making `default` last half an hour.
            "coupled" => {
                let mut spec = Self::builtin("default")?;
                spec.name = name.into();
                spec.description = "the undisturbed cases of default (15-150 deg, 0.3-1.2 m/s, both parameter sets) with smpc, mbd and the coupled MPC".into();
                spec.controllers = all(&["smpc", "mbd", "coupled"]);
                spec.disturbances = all(&["none"]);
                spec.seeds = vec![1];
                Some(spec)
            }
            _ => None,
        }
    }

    /// Checks every value; the error names the field.
    pub fn resolve(&self) -> Result<Spec, String> {
        let plain = !self.name.is_empty()
            && self.name.len() <= MAX_NAME_LEN
            && self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
        if !plain {
            return Err(format!(
                "`name`: 1 to {MAX_NAME_LEN} of A-Z a-z 0-9 - _ ., got \"{}\"",
                self.name.escape_default()
            ));
        }
        let controllers = named_list::<Controller>("controllers", &self.controllers)?;
        let params = named_list::<ParamSet>("params", &self.params)?;
        let disturbances = named_list::<DisturbanceKind>("disturbances", &self.disturbances)?;
        let noisy = disturbances.iter().any(|d| *d != DisturbanceKind::None);
        if noisy && self.seeds.is_empty() {
            return Err("`seeds` is an empty list, and a disturbance other than \"none\" needs one".into());
        }
        for (i, s) in self.seeds.iter().enumerate() {
            if self.seeds[..i].contains(s) {
                return Err(format!("`seeds` lists {s} twice"));
            }
        }
        if !(1..=MAX_TURNS).contains(&self.turns) {
            return Err(format!("`turns` must be 1 to {MAX_TURNS}, got {}", self.turns));
        }
        let points = match (&self.grid, &self.random) {
            (Some(g), None) => {
                let angles = g.angle_deg.values("grid.angle_deg")?;
                let speeds = g.speed.values("grid.speed")?;
                for (i, a) in angles.iter().enumerate() {
                    in_range(&format!("grid.angle_deg[{i}]"), *a, ANGLE_RANGE_DEG, "deg")?;
                    if angles[..i].contains(a) {
                        return Err(format!("`grid.angle_deg` lists {a} twice"));
                    }
                }
                for (i, u) in speeds.iter().enumerate() {
                    in_range(&format!("grid.speed[{i}]"), *u, SPEED_RANGE, "m/s")?;
                    if speeds[..i].contains(u) {
                        return Err(format!("`grid.speed` lists {u} twice"));
                    }
                }
                Points::Grid { angles, speeds }
            }
            (None, Some(r)) => {
                if !(1..=MAX_CASES).contains(&r.draws) {
                    return Err(format!(
                        "`random.draws` must be 1 to {MAX_CASES}, got {}",
                        r.draws
                    ));
                }
                for (field, [lo, hi], range, unit) in [
                    ("random.angle_deg", r.angle_deg, ANGLE_RANGE_DEG, "deg"),
                    ("random.speed", r.speed, SPEED_RANGE, "m/s"),
                ] {
                    in_range(&format!("{field}[0]"), lo, range, unit)?;
                    in_range(&format!("{field}[1]"), hi, range, unit)?;
                    if hi < lo {
                        return Err(format!(
                            "`{field}` = [{lo}, {hi}]: the maximum is below the minimum"
                        ));
                    }
                }
                let mut rng = ChaCha8Rng::seed_from_u64(r.seed);
                let mut draw = |[lo, hi]: [f64; 2]| {
                    let v = if hi > lo { rng.random_range(lo..=hi) } else { lo };
                    round6(v)
                };
                Points::Random((0..r.draws).map(|_| (draw(r.angle_deg), draw(r.speed))).collect())
            }
            (Some(_), Some(_)) => return Err("a spec has `[grid]` or `[random]`, not both".into()),
            (None, None) => return Err("a spec needs `[grid]` or `[random]` (the angles and speeds)".into()),
        };
        let variants = disturbances
            .iter()
            .map(|d| {
                if *d == DisturbanceKind::None {
                    1
                } else {
                    self.seeds.len()
                }
            })
            .sum::<usize>();
        let n_points = match &points {
            Points::Grid { angles, speeds } => angles.len() * speeds.len(),
            Points::Random(p) => p.len(),
        };
        let cases = n_points.saturating_mul(variants).saturating_mul(params.len());
        if cases > MAX_CASES {
            return Err(format!("the spec has {cases} cases, more than {MAX_CASES}"));
        }
        let canonical = toml::to_string(self).map_err(|e| format!("cannot write the spec back: {e}"))?;
        Ok(Spec {
            name: self.name.clone(),
            description: self.description.clone(),
            controllers,
            params,
            disturbances,
            seeds: self.seeds.clone(),
            turns: self.turns,
            points,
            canonical,
        })
    }
}

impl Spec {
    /// A built-in spec name, or a TOML spec file.
    pub fn load(name_or_file: &str) -> Result<Self, PlantError> {
        if let Some(s) = SpecFile::builtin(name_or_file) {
            return s
                .resolve()
                .map_err(|e| PlantError::run(format!("built-in spec {name_or_file}: {e}")));
        }
        let text = file_text(name_or_file, "spec", &BUILTIN_SPECS)?;
        Self::load_str(&text, name_or_file)
    }

    /// Parses and checks spec TOML; `file` names it in the errors.
    pub fn load_str(text: &str, file: &str) -> Result<Self, PlantError> {
        let raw: SpecFile = parse_toml(text, &format!("spec file {file}"))?;
        raw.resolve()
            .map_err(|e| PlantError::usage(format!("spec file {file}: {e}")))
    }

    /// Every case, in the spec's order: parameter set, disturbance, seed, then the points
    /// (angle, then speed, for a grid). The order is cases.csv's.
    pub fn cases(&self) -> Vec<Case> {
        let points: Vec<(f64, f64)> = match &self.points {
            Points::Grid { angles, speeds } => angles
                .iter()
                .flat_map(|a| speeds.iter().map(move |u| (*a, *u)))
                .collect(),
            Points::Random(p) => p.clone(),
        };
        let mut out = Vec::new();
        for &params in &self.params {
            for &disturbance in &self.disturbances {
                let seeds: Vec<Option<u64>> = if disturbance == DisturbanceKind::None {
                    vec![None]
                } else {
                    self.seeds.iter().map(|s| Some(*s)).collect()
                };
                for seed in seeds {
                    for &(angle_deg, speed) in &points {
                        out.push(Case {
                            id: out.len(),
                            angle_deg,
                            speed,
                            params,
                            disturbance,
                            seed,
                        });
                    }
                }
            }
        }
        out
    }

    /// The spec's hash: 64-bit FNV-1a of its canonical TOML, in hex (the manifest's
    /// `spec_hash`; shards of one spec have the same).
    pub fn hash(&self) -> String {
        format!("{:016x}", fnv1a(self.canonical.as_bytes()))
    }
}

/// 64-bit FNV-1a: a short, stable fingerprint (not a cryptographic one: it tells shards of
/// different specs and builds apart, it does not defend against a forger).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}
