//! report.md of a sweep: for each parameter set and each controller other than SMPC, where
//! its speed dip and overshoot are smaller than SMPC's and by how much, and where either
//! loses the path. Everything is computed from cases.csv's rows ([`Record`]), so a merged
//! sweep has the report of the unsharded one.

use super::cases::{Record, Status};
use super::spec::{Points, Spec};
use super::REFERENCE;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// A reference value below this (m/s) has no relative figure: a dip of a tenth of a mm/s
/// is no dip, and a ratio to it is noise.
pub const REL_FLOOR: f64 = 1e-4;

/// Bins of a random spec's axes (a grid's cells are its own values).
pub const RANDOM_BINS: usize = 6;

/// The cells of the angle x speed map: a grid's values, or equal bins of a random spec's
/// ranges.
#[derive(Clone, Debug)]
pub struct Axes {
    /// Cell labels: the value (grid) or the bin's centre (random).
    pub angles: Vec<f64>,
    pub speeds: Vec<f64>,
    /// Random: [min, max] of each axis.
    ranges: Option<([f64; 2], [f64; 2])>,
}

impl Axes {
    pub fn of(spec: &Spec) -> Self {
        match &spec.points {
            Points::Grid { angles, speeds } => Axes {
                angles: angles.clone(),
                speeds: speeds.clone(),
                ranges: None,
            },
            Points::Random(p) => {
                let range = |f: fn(&(f64, f64)) -> f64| {
                    let lo = p.iter().map(f).fold(f64::INFINITY, f64::min);
                    let hi = p.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
                    [lo, hi]
                };
                let (a, s) = (range(|x| x.0), range(|x| x.1));
                let centres = |[lo, hi]: [f64; 2]| {
                    (0..RANDOM_BINS)
                        .map(|i| lo + (i as f64 + 0.5) * (hi - lo) / RANDOM_BINS as f64)
                        .collect()
                };
                Axes {
                    angles: centres(a),
                    speeds: centres(s),
                    ranges: Some((a, s)),
                }
            }
        }
    }

    /// The cell (angle index, speed index) of a case.
    pub fn cell(&self, angle: f64, speed: f64) -> (usize, usize) {
        match self.ranges {
            None => (
                self.angles.iter().position(|a| *a == angle).unwrap_or(0),
                self.speeds.iter().position(|s| *s == speed).unwrap_or(0),
            ),
            Some((a, s)) => {
                let bin = |v: f64, [lo, hi]: [f64; 2]| {
                    if hi > lo {
                        (((v - lo) / (hi - lo) * RANDOM_BINS as f64) as usize).min(RANDOM_BINS - 1)
                    } else {
                        0
                    }
                };
                (bin(angle, a), bin(speed, s))
            }
        }
    }

    pub fn binned(&self) -> bool {
        self.ranges.is_some()
    }
}

/// One case run by the reference controller and by another.
#[derive(Clone, Debug)]
pub struct Pair<'a> {
    pub reference: &'a Record,
    pub other: &'a Record,
}

impl Pair<'_> {
    /// Both ran their duration and kept the path: their dips and overshoots compare.
    pub fn comparable(&self) -> bool {
        self.reference.kept() && self.other.kept()
    }

    /// 100 (other - reference) / reference of a metric, where both kept the path and the
    /// reference value is at least [`REL_FLOOR`].
    pub fn relative(&self, metric: Metric) -> Option<f64> {
        if !self.comparable() {
            return None;
        }
        let (r, o) = (metric.of(self.reference)?, metric.of(self.other)?);
        (r >= REL_FLOOR).then(|| 100.0 * (o - r) / r)
    }
}

/// The metrics the relative figures compare.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Metric {
    Dip,
    Overshoot,
}

impl Metric {
    pub const ALL: [Metric; 2] = [Metric::Dip, Metric::Overshoot];

    pub fn of(self, r: &Record) -> Option<f64> {
        match self {
            Metric::Dip => r.speed_dip_max,
            Metric::Overshoot => r.speed_overshoot_max,
        }
    }

    pub fn label(self) -> &'static str {
        match self {
            Metric::Dip => "speed dip",
            Metric::Overshoot => "speed overshoot",
        }
    }
}

/// The records of a sweep, organized for the report and the figures.
pub struct Study<'a> {
    pub spec: &'a Spec,
    pub axes: Axes,
    /// Controller names in the spec's order.
    pub controllers: Vec<&'static str>,
    pub records: &'a [Record],
}

/// The median of `v` (the mean of the middle two for an even count); `None` if empty.
pub fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    })
}

impl<'a> Study<'a> {
    pub fn new(spec: &'a Spec, records: &'a [Record]) -> Self {
        Study {
            spec,
            axes: Axes::of(spec),
            controllers: spec.controllers.iter().map(|c| c.name()).collect(),
            records,
        }
    }

    /// The controllers compared against the reference (every one but it), if the spec has
    /// the reference.
    pub fn others(&self) -> Vec<&'static str> {
        if !self.controllers.contains(&REFERENCE) {
            return Vec::new();
        }
        self.controllers
            .iter()
            .copied()
            .filter(|c| *c != REFERENCE)
            .collect()
    }

    /// The records of one controller on one parameter set.
    pub fn of(&self, controller: &str, params: &str) -> impl Iterator<Item = &'a Record> + '_ {
        let (c, p) = (controller.to_string(), params.to_string());
        self.records
            .iter()
            .filter(move |r| r.controller == c && r.params == p)
    }

    /// The pairs (reference, `other`) of the cases of parameter set `params`.
    pub fn pairs(&self, other: &str, params: &str) -> Vec<Pair<'a>> {
        let refs: BTreeMap<usize, &Record> = self.of(REFERENCE, params).map(|r| (r.case, r)).collect();
        self.of(other, params)
            .filter_map(|o| {
                refs.get(&o.case).map(|r| Pair {
                    reference: r,
                    other: o,
                })
            })
            .collect()
    }

    /// Median of the relative `metric` of `other` per map cell, over the pairs `keep`
    /// selects (disturbances and seeds): `[angle][speed]`.
    pub fn relative_map(
        &self,
        other: &str,
        params: &str,
        metric: Metric,
        keep: impl Fn(&Record) -> bool,
    ) -> Vec<Vec<Cell>> {
        let (na, ns) = (self.axes.angles.len(), self.axes.speeds.len());
        let mut values = vec![vec![Vec::new(); ns]; na];
        let mut lost = vec![vec![0usize; ns]; na];
        let mut total = vec![vec![0usize; ns]; na];
        let mut only = vec![vec![(0usize, 0usize); ns]; na];
        for p in self.pairs(other, params).iter().filter(|p| keep(p.reference)) {
            let (a, s) = self.axes.cell(p.reference.angle_deg, p.reference.speed);
            total[a][s] += 1;
            if !p.comparable() {
                lost[a][s] += 1;
            }
            match (p.reference.kept(), p.other.kept()) {
                (false, true) => only[a][s].0 += 1,
                (true, false) => only[a][s].1 += 1,
                _ => {}
            }
            if let Some(v) = p.relative(metric) {
                values[a][s].push(v);
            }
        }
        (0..na)
            .map(|a| {
                (0..ns)
                    .map(|s| Cell {
                        median: median(values[a][s].clone()),
                        compared: values[a][s].len(),
                        lost: lost[a][s],
                        reference_only: only[a][s].0,
                        other_only: only[a][s].1,
                        total: total[a][s],
                    })
                    .collect()
            })
            .collect()
    }

    /// Per map cell, (runs of `controller` that lost the path or did not end ok, runs).
    pub fn lost_map(&self, controller: &str, params: &str) -> Vec<Vec<(usize, usize)>> {
        let (na, ns) = (self.axes.angles.len(), self.axes.speeds.len());
        let mut m = vec![vec![(0usize, 0usize); ns]; na];
        for r in self.of(controller, params) {
            let (a, s) = self.axes.cell(r.angle_deg, r.speed);
            m[a][s].1 += 1;
            if !r.kept() {
                m[a][s].0 += 1;
            }
        }
        m
    }
}

/// One cell of a relative map.
#[derive(Clone, Copy, Debug, Default)]
pub struct Cell {
    /// Median relative value, %.
    pub median: Option<f64>,
    /// Pairs with a relative value.
    pub compared: usize,
    /// Pairs where either lost the path (or did not end ok).
    pub lost: usize,
    /// Pairs where only the reference lost it, and where only the other one did.
    pub reference_only: usize,
    pub other_only: usize,
    pub total: usize,
}

/// What a cell without a relative value shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NoValue {
    /// No case in the cell.
    Empty,
    /// Every pair lost the path, in the reference only.
    ReferenceLost,
    /// Every pair lost the path, in the other controller only.
    OtherLost,
    /// Every pair lost the path, in both or mixed.
    Lost,
    /// The reference's value is below [`REL_FLOOR`] where both kept the path.
    Floor,
}

impl Cell {
    /// Why the cell has no median, if it has none.
    pub fn no_value(&self) -> Option<NoValue> {
        if self.median.is_some() {
            return None;
        }
        Some(if self.total == 0 {
            NoValue::Empty
        } else if self.lost < self.total {
            NoValue::Floor
        } else if self.reference_only == self.total {
            NoValue::ReferenceLost
        } else if self.other_only == self.total {
            NoValue::OtherLost
        } else {
            NoValue::Lost
        })
    }

    /// The cell's text in the tables and figures: the median in %, or why there is none.
    pub fn text(&self, other: &str, unit: &str) -> String {
        match self.no_value() {
            None => format!("{:+.0}{unit}", self.median.unwrap_or(0.0)),
            Some(NoValue::Empty) => String::new(),
            Some(NoValue::ReferenceLost) => format!("{REFERENCE} lost"),
            Some(NoValue::OtherLost) => format!("{other} lost"),
            Some(NoValue::Lost) => "lost".into(),
            Some(NoValue::Floor) => "n/a".into(),
        }
    }
}

fn pct(v: f64) -> String {
    format!("{v:+.0} %")
}

fn fmt_axis(v: f64) -> String {
    let s = format!("{v:.3}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// The report of a sweep (Markdown); `figures` are the files drawn beside it.
pub fn markdown(spec: &Spec, records: &[Record], figures: &[PathBuf]) -> String {
    let st = Study::new(spec, records);
    let axes = &st.axes;
    let n_cases = spec.cases().len();
    let mut md = format!(
        "# Sweep `{}`: {} over {n_cases} cases\n\n",
        spec.name,
        st.controllers.join(", ")
    );
    if !spec.description.is_empty() {
        md += &format!("{}.\n\n", spec.description.trim_end_matches('.'));
    }
    md += &format!(
        "Spec hash `{}`. Each case is a generated path of {} turns of one angle (a zig-zag from \
         the origin, legs of max(40 m, 60 s x u_d)), run at one constant commanded speed from \
         the first leg at that speed, with one parameter set and one disturbance; every \
         controller runs every case. Metrics as in docs/metrics.md: the dip and overshoot of a \
         case are the largest over its turns. Relative values are 100 (x - x_smpc) / x_smpc \
         where both runs kept the path and x_smpc >= {REL_FLOOR} m/s; negative is smaller than \
         SMPC's. Angles (deg): {}; speeds (m/s): {}{}; parameter sets: {}; disturbances: {}; \
         seeds: {}.\n\n",
        spec.hash(),
        spec.turns,
        axes.angles
            .iter()
            .map(|v| fmt_axis(*v))
            .collect::<Vec<_>>()
            .join(", "),
        axes.speeds
            .iter()
            .map(|v| fmt_axis(*v))
            .collect::<Vec<_>>()
            .join(", "),
        if axes.binned() {
            " (bin centres of the random draws)"
        } else {
            ""
        },
        spec.params
            .iter()
            .map(|p| p.name())
            .collect::<Vec<_>>()
            .join(", "),
        spec.disturbances
            .iter()
            .map(|d| d.name())
            .collect::<Vec<_>>()
            .join(", "),
        spec.seeds
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .join(", "),
    );

    md += "## The answer\n\n";
    let others = st.others();
    if others.is_empty() {
        md += &format!("The spec has no `{REFERENCE}` or no other controller: no relative figures.\n\n");
    }
    for params in spec.params.iter().map(|p| p.name()) {
        for c in &others {
            md += &answer(&st, c, params);
        }
        let lost: Vec<String> = st
            .controllers
            .iter()
            .map(|c| {
                let runs: Vec<&Record> = st.of(c, params).collect();
                let lost = runs.iter().filter(|r| !r.kept()).count();
                format!("{c} {lost} of {}", runs.len())
            })
            .collect();
        md += &format!(
            "- `{params}`: runs that lost the path or did not end ok: {}.\n",
            lost.join(", ")
        );
    }
    md += "\n";

    for params in spec.params.iter().map(|p| p.name()) {
        md += &format!("## `{params}`\n\n");
        for c in &others {
            for metric in Metric::ALL {
                md += &format!(
                    "{} of {c} relative to {REFERENCE}, median over disturbances and seeds (rows: turn angle, deg; columns: speed, m/s; `lost`: every run of the cell lost the path, `{REFERENCE} lost` or `{c} lost`: only that controller did; `n/a`: {REFERENCE}'s value below {REL_FLOOR} m/s):\n\n",
                    capitalize(metric.label())
                );
                let map = st.relative_map(c, params, metric, |_| true);
                md += &table(axes, |a, s| map[a][s].text(c, " %"));
                md += "\n";
            }
        }
        md += "Runs that lost the path or did not end ok, of the runs in the cell, per controller (";
        md += &st.controllers.join(" / ");
        md += "):\n\n";
        let maps: Vec<_> = st.controllers.iter().map(|c| st.lost_map(c, params)).collect();
        md += &table(axes, |a, s| {
            if maps.iter().all(|m| m[a][s].1 == 0) {
                return String::new();
            }
            maps.iter()
                .map(|m| format!("{}/{}", m[a][s].0, m[a][s].1))
                .collect::<Vec<_>>()
                .join(" · ")
        });
        md += "\n";
    }

    let bad: Vec<&Record> = records.iter().filter(|r| r.status != Status::Ok.name()).collect();
    md += "## Runs that did not end ok\n\n";
    if bad.is_empty() {
        md += "None: every run ran its duration.\n\n";
    } else {
        md += &format!("{} run(s) (cases.csv has every one):\n\n", bad.len());
        for r in bad.iter().take(40) {
            md += &format!(
                "- case {} {} ({} deg, {} m/s, {}, {}{}): {}: {}\n",
                r.case,
                r.controller,
                fmt_axis(r.angle_deg),
                fmt_axis(r.speed),
                r.params,
                r.disturbance,
                r.seed.map_or_else(String::new, |s| format!(" seed {s}")),
                r.status,
                r.failure
            );
        }
        if bad.len() > 40 {
            md += &format!("- ... and {} more\n", bad.len() - 40);
        }
        md += "\n";
    }

    if !figures.is_empty() {
        md += "## Figures\n\n";
        for f in figures {
            if let Some(name) = f.file_name().and_then(|n| n.to_str()) {
                md += &format!("![{name}]({name})\n\n");
            }
        }
    }
    md
}

fn capitalize(s: &str) -> String {
    let mut c = s.chars();
    c.next()
        .map(|f| f.to_uppercase().collect::<String>() + c.as_str())
        .unwrap_or_default()
}

/// One paragraph of the answer: `other` against the reference on `params`.
fn answer(st: &Study<'_>, other: &str, params: &str) -> String {
    let pairs = st.pairs(other, params);
    let both = pairs.iter().filter(|p| p.comparable()).count();
    let mut s = format!(
        "- `{params}`, {other} against {REFERENCE}: both keep the path in {both} of {} cases.",
        pairs.len()
    );
    for metric in Metric::ALL {
        let v: Vec<f64> = pairs.iter().filter_map(|p| p.relative(metric)).collect();
        if v.is_empty() {
            continue;
        }
        let smaller = v.iter().filter(|x| **x < 0.0).count();
        let (lo, hi) = (
            v.iter().copied().fold(f64::INFINITY, f64::min),
            v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        );
        s += &format!(
            " Its {} is smaller in {smaller} of {} (median {}, from {} to {}).",
            metric.label(),
            v.len(),
            pct(median(v.clone()).unwrap_or(0.0)),
            pct(lo),
            pct(hi)
        );
    }
    let only_ref = pairs
        .iter()
        .filter(|p| !p.reference.kept() && p.other.kept())
        .count();
    let only_other = pairs
        .iter()
        .filter(|p| p.reference.kept() && !p.other.kept())
        .count();
    let neither = pairs
        .iter()
        .filter(|p| !p.reference.kept() && !p.other.kept())
        .count();
    s += &format!(
        " Only {REFERENCE} loses the path in {only_ref}, only {other} in {only_other}, both in {neither}.\n"
    );
    s
}

/// A Markdown table over the map: a row per angle, a column per speed.
fn table(axes: &Axes, cell: impl Fn(usize, usize) -> String) -> String {
    let mut t = String::from("| angle \\ speed |");
    for s in &axes.speeds {
        t += &format!(" {} |", fmt_axis(*s));
    }
    t += "\n|---|";
    t += &"---|".repeat(axes.speeds.len());
    t += "\n";
    for (a, angle) in axes.angles.iter().enumerate() {
        t += &format!("| {} |", fmt_axis(*angle));
        for s in 0..axes.speeds.len() {
            t += &format!(" {} |", cell(a, s));
        }
        t += "\n";
    }
    t
}
