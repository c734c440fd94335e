//! Campaign files (TOML). Every field is documented in `docs/campaigns.md`;
//! unknown keys are errors; every error names the file, line and column.

use crate::faults::{Component, SensorMode};
use crate::fdi::Thresholds;
use crate::mission::MissionCriteria;
use crate::model::{Params, PlatoonParams, VehicleParams};
use crate::reconfig::{Policy, ReconfigurationPolicy};
use crate::{Error, Result};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};
use toml::Spanned;

/// The file as written (raw, with spans for validation messages).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCampaign {
    campaign: RawHeader,
    #[serde(default)]
    vehicle: Option<toml::Value>,
    #[serde(default)]
    platoon: Option<toml::Value>,
    #[serde(default)]
    spread: RawSpread,
    #[serde(default)]
    lead: Option<RawLead>,
    #[serde(default)]
    faults: Option<RawFaults>,
    #[serde(default)]
    noise: RawNoise,
    #[serde(default)]
    fdi: Option<RawFdi>,
    #[serde(default)]
    mission: Option<RawMission>,
    #[serde(default)]
    control: Option<RawControl>,
    #[serde(default)]
    sweep: Option<Spanned<super::sweep::RawSweep>>,
    #[serde(default)]
    rare: Option<Spanned<RawRare>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRare {
    event: Spanned<String>,
    #[serde(default)]
    method: Option<Spanned<String>>,
    #[serde(default)]
    relative_error: Option<Spanned<f64>>,
    #[serde(default)]
    max_runs: Option<Spanned<i64>>,
    #[serde(default)]
    stage_runs: Option<Spanned<i64>>,
    #[serde(default)]
    max_stages: Option<Spanned<i64>>,
    #[serde(default)]
    elite: Option<Spanned<f64>>,
    #[serde(default)]
    smoothing: Option<Spanned<f64>>,
    #[serde(default)]
    defensive: Option<Spanned<f64>>,
    #[serde(default)]
    policy: Option<Spanned<String>>,
}

/// The failure a `[rare]` campaign estimates the probability of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RareEvent {
    Collision,
    LaneDeparture,
    /// The outcome class `failed` (a collision, a lane departure or too
    /// little progress).
    Failed,
}

impl RareEvent {
    pub const ALL: [RareEvent; 3] = [
        RareEvent::Collision,
        RareEvent::LaneDeparture,
        RareEvent::Failed,
    ];

    pub fn name(self) -> &'static str {
        match self {
            RareEvent::Collision => "collision",
            RareEvent::LaneDeparture => "lane_departure",
            RareEvent::Failed => "failed",
        }
    }
}

/// A rare-failure campaign (`[rare]`, docs/campaigns.md): the event, the
/// method, when to stop, and the cross-entropy settings.
#[derive(Debug, Clone, PartialEq)]
pub struct RareSpec {
    pub event: RareEvent,
    /// The relative error (standard error over estimate) to stop at, for
    /// every policy.
    pub relative_error: f64,
    /// The final stage's runs at most.
    pub max_runs: u64,
    /// The policy whose event the adaptation drives toward (its index in
    /// `policies`); `None`: the lowest score over every policy.
    pub adapt_for: Option<usize>,
    pub ce: CeSettings,
}

impl RareSpec {
    /// Runs per chunk of the final stage (its unit of durability).
    pub fn chunk_runs(&self) -> u64 {
        self.ce.stage_runs.min(self.max_runs)
    }
}

/// How the cross-entropy method adapts a proposal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CeSettings {
    /// Runs per adaptation stage.
    pub stage_runs: u64,
    /// The elite fraction: each stage's level is this quantile of its scores.
    pub rho: f64,
    /// Adaptation stages at most.
    pub max_stages: u32,
    /// How far each update moves (1: all the way to the elite's).
    pub alpha: f64,
    /// The nominal share of the defensive mixture.
    pub lambda: f64,
}

impl Default for CeSettings {
    fn default() -> Self {
        CeSettings {
            stage_runs: 1000,
            rho: 0.1,
            max_stages: 10,
            alpha: 0.7,
            lambda: 0.1,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFdi {
    #[serde(default)]
    r1: Option<Spanned<f64>>,
    #[serde(default)]
    r2: Option<Spanned<f64>>,
    #[serde(default)]
    debounce: Option<Spanned<i64>>,
    #[serde(default)]
    roc: Option<Spanned<RawRoc>>,
}

#[derive(Debug, Deserialize)]
#[serde(
    deny_unknown_fields,
    expecting = "a table { levels = N, from = LO, to = HI } (threshold scales)"
)]
struct RawRoc {
    #[serde(default)]
    levels: Option<Spanned<i64>>,
    #[serde(default)]
    from: Option<Spanned<f64>>,
    #[serde(default)]
    to: Option<Spanned<f64>>,
}

/// A threshold ROC (`[fdi] roc = { levels, from, to }`): shadow diagnosers
/// at `scales` times the `r1` and `r2` thresholds.
#[derive(Debug, Clone, PartialEq)]
pub struct RocSpec {
    pub levels: usize,
    pub from: f64,
    pub to: f64,
    /// `levels` scales log-spaced from `from` to `to`, each rounded to the
    /// nearest `f32`, with 1 inserted where the grid misses it (so
    /// `levels` or `levels + 1` of them), ascending.
    pub scales: Vec<f64>,
}

/// Most levels `[fdi] roc` takes (32: the scale 1 may add one more, up to
/// the shadow diagnosers' [`crate::sim::platoon_sim::MAX_ROC_LEVELS`]).
pub const MAX_ROC_LEVELS: usize = crate::sim::platoon_sim::MAX_ROC_LEVELS - 1;

impl RocSpec {
    /// The grid of `levels` (2 to [`MAX_ROC_LEVELS`]) scales from `from` to
    /// `to` (`0 < from < to`, finite); an error says what is wrong.
    pub fn new(levels: usize, from: f64, to: f64) -> std::result::Result<RocSpec, crate::Invalid> {
        if !(2..=MAX_ROC_LEVELS).contains(&levels) {
            return Err(crate::Invalid::new(
                "fdi.roc.levels",
                format!("fdi.roc.levels must be 2 to {MAX_ROC_LEVELS}, got {levels}"),
            ));
        }
        if !(from.is_finite() && from > 0.0) {
            return Err(crate::Invalid::new(
                "fdi.roc.from",
                format!("fdi.roc.from must be a positive finite scale, got {from}"),
            ));
        }
        if !(to.is_finite() && to > from) {
            return Err(crate::Invalid::new(
                "fdi.roc.to",
                format!("fdi.roc.to must be a finite scale above fdi.roc.from ({from}), got {to}"),
            ));
        }
        let ratio = to / from;
        let mut scales: Vec<f64> = (0..levels)
            .map(|k| {
                let s = if k == 0 {
                    from
                } else if k == levels - 1 {
                    to
                } else {
                    from * ratio.powf(k as f64 / (levels - 1) as f64)
                };
                f64::from(s as f32)
            })
            .collect();
        if !scales.contains(&1.0) {
            scales.push(1.0);
            scales.sort_by(f64::total_cmp);
        }
        if scales.windows(2).any(|w| w[0] >= w[1])
            || scales.iter().any(|s| !(s.is_finite() && *s > 0.0))
        {
            return Err(crate::Invalid::new(
                "fdi.roc",
                format!(
                "fdi.roc: from {from} and to {to} are too close for {levels} distinct levels in f32"
            ),
            ));
        }
        Ok(RocSpec {
            levels,
            from,
            to,
            scales,
        })
    }

    /// The index of scale 1 among [`RocSpec::scales`].
    pub fn unit_level(&self) -> usize {
        self.scales
            .iter()
            .position(|&s| s == 1.0)
            .expect("scale 1 is a level")
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMission {
    #[serde(default)]
    min_progress: Option<Spanned<f64>>,
    #[serde(default)]
    nominal_progress: Option<Spanned<f64>>,
    #[serde(default)]
    string_from_s: Option<Spanned<f64>>,
}

/// `[control]`: the optional lane keeping (`model::platoon::LateralControl`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawControl {
    #[serde(default)]
    lateral: Option<Spanned<bool>>,
    #[serde(default)]
    k_y: Option<Spanned<f64>>,
    #[serde(default)]
    k_theta: Option<Spanned<f64>>,
    #[serde(default)]
    max_steer: Option<Spanned<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHeader {
    name: Spanned<String>,
    #[serde(default)]
    description: String,
    runs: Spanned<i64>,
    seed: u64,
    duration_s: Spanned<f64>,
    #[serde(default = "default_dt")]
    dt_s: Spanned<f64>,
    #[serde(default = "default_diag")]
    diag_period_s: Spanned<f64>,
    policies: Spanned<Vec<Spanned<String>>>,
}

fn zero() -> Spanned<f64> {
    Spanned::new(0..0, 0.0)
}

fn default_dt() -> Spanned<f64> {
    Spanned::new(0..0, crate::sim::scenario::DEFAULT_DT)
}
fn default_diag() -> Spanned<f64> {
    Spanned::new(0..0, crate::sim::scenario::DEFAULT_DIAG_PERIOD)
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpread {
    #[serde(default = "zero")]
    r_m: Spanned<f64>,
    #[serde(default = "zero")]
    l_m: Spanned<f64>,
    #[serde(default = "zero")]
    k: Spanned<f64>,
    #[serde(default = "zero")]
    r_a: Spanned<f64>,
    #[serde(default = "zero")]
    j_a: Spanned<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLead {
    /// `[[t_s, U_V], ...]`, piecewise constant.
    profile: Spanned<Vec<Spanned<Vec<f64>>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFaults {
    per_platoon: Spanned<Vec<i64>>,
    #[serde(default)]
    vehicles: Option<Spanned<Vec<i64>>>,
    #[serde(default)]
    wheels: Option<Spanned<Vec<i64>>>,
    onset_s: Spanned<Vec<f64>>,
    #[serde(default)]
    distinct_wheels: Option<Spanned<bool>>,
    #[serde(default)]
    same_vehicle: bool,
    #[serde(default)]
    simultaneous: bool,
    components: Spanned<BTreeMap<String, Spanned<f64>>>,
    magnitude: BTreeMap<String, Spanned<Vec<f64>>>,
    #[serde(default)]
    profiles: Option<Spanned<BTreeMap<String, f64>>>,
    #[serde(default)]
    incipient_ramp_s: Option<Spanned<Vec<f64>>>,
    #[serde(default)]
    intermittent_period_s: Option<Spanned<Vec<f64>>>,
    #[serde(default)]
    intermittent_duty: Option<Spanned<Vec<f64>>>,
    #[serde(default)]
    sensor_modes: Option<Spanned<BTreeMap<String, f64>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawNoise {
    #[serde(default = "zero")]
    current_std_a: Spanned<f64>,
    #[serde(default = "zero")]
    speed_std_rad_s: Spanned<f64>,
}

/// Relative standard deviation of each drive parameter across wheels
/// (normal, truncated at 3 sigma): manufacturing spread.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Spread {
    pub r_m: f64,
    pub l_m: f64,
    pub k: f64,
    pub r_a: f64,
    pub j_a: f64,
}

/// Profile weights and ranges.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileModel {
    /// Weights of (abrupt, incipient, intermittent).
    pub weights: [f64; 3],
    pub incipient_ramp_s: (f64, f64),
    pub intermittent_period_s: (f64, f64),
    pub intermittent_duty: (f64, f64),
}

/// The random fault model.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultModel {
    /// Faults per platoon, uniform in `[min, max]`.
    pub per_platoon: (u32, u32),
    /// Candidate vehicles (0-based).
    pub vehicles: Vec<usize>,
    /// Candidate wheels (0-based).
    pub wheels: Vec<usize>,
    pub onset_s: (f64, f64),
    /// Faults of one platoon on distinct wheels.
    pub distinct_wheels: bool,
    /// All faults of one platoon on one vehicle.
    pub same_vehicle: bool,
    /// All faults of one platoon share the first fault's onset.
    pub simultaneous: bool,
    /// Component weights, in `Component::ALL` order.
    pub weights: [f64; 9],
    /// Magnitude range per component, in `Component::ALL` order.
    pub magnitude: [(f64, f64); 9],
    pub profiles: ProfileModel,
    /// Weights of (bias, gain, stuck) for sensor faults.
    pub sensor_modes: [f64; 3],
}

/// Sensor noise (white, Gaussian, per sample).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Noise {
    pub current_std_a: f64,
    pub speed_std_rad_s: f64,
}

/// A validated campaign.
#[derive(Debug, Clone)]
pub struct CampaignSpec {
    pub path: PathBuf,
    pub name: String,
    pub description: String,
    /// SHA-256 of the file's bytes.
    pub sha256: String,
    pub runs: u64,
    pub seed: u64,
    pub duration: f64,
    pub dt: f64,
    pub diag_period: f64,
    pub policies: Vec<Policy>,
    pub params: Params,
    pub spread: Spread,
    pub lead: crate::model::platoon::LeadProfile,
    pub faults: Option<FaultModel>,
    pub noise: Noise,
    pub thresholds: Thresholds,
    /// The threshold ROC's shadow diagnosers (`[fdi] roc`), if asked for.
    pub roc: Option<RocSpec>,
    pub criteria: MissionCriteria,
    /// `[mission] string_from_s`: the time from which the string monitors
    /// watch [s] (`sim::RunSpec::string_from`; 0 by default).
    pub string_from: f64,
    /// 1-based (line, column) of `runs` in the file, for messages about the
    /// run count ((1, 1) when built in code).
    pub runs_location: (usize, usize),
    /// 1-based (line, column) of `[fdi] debounce` in the file ((1, 1) where
    /// the file does not set it or the spec is built in code).
    pub debounce_location: (usize, usize),
    /// Lane keeping (`[control] lateral = true`); `None`: open-loop steering.
    pub lateral: Option<crate::model::platoon::LateralControl>,
    /// `[sweep]`: the points; `None` for a plain campaign (the fields
    /// above are then the file's without its `[sweep]`).
    pub sweep: Option<CampaignSweep>,
    /// `[rare]`: estimate the probability of a rare failure instead of
    /// running `runs` plain runs.
    pub rare: Option<RareSpec>,
}

/// Most runs one process (one shard, or an unsharded campaign) takes on
/// without `--allow-huge`; beyond it, shard the campaign.
pub const MAX_RUNS_PER_PROCESS: u64 = 10_000_000;

/// The throughput the work estimate of [`CampaignSpec::check_work`] assumes
/// [platoon-steps/s]: the CPU backend on a small two-core machine
/// (BENCHMARKS.md), so a rough figure, not a promise.
pub const ASSUMED_PLATOON_STEPS_PER_S: f64 = 1e7;

pub use crate::error::line_col;

/// A campaign's `[sweep]`: its keys and points, each point a campaign.
pub type CampaignSweep = super::sweep::Sweep<CampaignSpec>;

struct Ctx<'a> {
    path: &'a Path,
    text: &'a str,
}

impl Ctx<'_> {
    fn err(&self, span: Range<usize>, msg: impl Into<String>) -> Error {
        let (line, column) = line_col(self.text, span.start);
        Error::Input {
            path: self.path.to_path_buf(),
            line,
            column,
            message: msg.into(),
        }
    }

    /// An optional key's value (`default` where it is not set), refused at
    /// the key as "`key` must be `what`, got .." where `ok` does not hold:
    /// the one range check of the file's scalar settings.
    fn checked<T: Copy + std::fmt::Display>(
        &self,
        x: &Option<Spanned<T>>,
        default: T,
        key: &str,
        ok: impl Fn(T) -> bool,
        what: &str,
    ) -> Result<T> {
        match x {
            None => Ok(default),
            Some(v) if ok(*v.get_ref()) => Ok(*v.get_ref()),
            Some(v) => Err(self.err(
                v.span(),
                format!("{key} must be {what}, got {}", v.get_ref()),
            )),
        }
    }
}

fn merge_table<T: serde::de::DeserializeOwned + serde::Serialize>(
    ctx: &Ctx,
    base: &T,
    over: &Option<toml::Value>,
    section: &str,
) -> Result<T> {
    let Some(over) = over else {
        return Ok(serde_json::from_value(serde_json::to_value(base).expect("ser")).expect("de"));
    };
    let mut b = toml::Value::try_from(base).map_err(|e| Error::toml("the default campaign", e))?;
    fn merge(dst: &mut toml::Value, src: &toml::Value) {
        match (dst, src) {
            (toml::Value::Table(d), toml::Value::Table(s)) => {
                for (k, v) in s {
                    match d.get_mut(k) {
                        Some(dv) if dv.is_table() && v.is_table() => merge(dv, v),
                        _ => {
                            d.insert(k.clone(), v.clone());
                        }
                    }
                }
            }
            (d, s) => *d = s.clone(),
        }
    }
    merge(&mut b, over);
    T::deserialize(b).map_err(|e| {
        // find the section header for the location
        let at = ctx.text.find(&format!("[{section}")).unwrap_or(0);
        ctx.err(at..at, format!("[{section}]: {}", e.message()))
    })
}

/// The two elements of a `[a, b]` pair (exactly two).
fn pair<T: Copy + std::fmt::Debug>(ctx: &Ctx, r: &Spanned<Vec<T>>, what: &str) -> Result<(T, T)> {
    match r.get_ref().as_slice() {
        [a, b] => Ok((*a, *b)),
        v => Err(ctx.err(
            r.span(),
            format!(
                "{what}: expected a pair [lo, hi] of exactly two numbers, got {} ({v:?})",
                v.len()
            ),
        )),
    }
}

fn range_ok(ctx: &Ctx, r: &Spanned<Vec<f64>>, what: &str) -> Result<(f64, f64)> {
    let (lo, hi) = pair(ctx, r, what)?;
    if !(lo.is_finite() && hi.is_finite()) {
        return Err(ctx.err(r.span(), format!("{what}: bounds must be finite numbers")));
    }
    if lo > hi {
        return Err(ctx.err(r.span(), format!("{what}: range upside down ([{lo}, {hi}]: the first bound must not exceed the second)")));
    }
    Ok((lo, hi))
}

fn non_negative(ctx: &Ctx, x: &Spanned<f64>, what: &str) -> Result<f64> {
    let v = *x.get_ref();
    if !(v.is_finite() && v >= 0.0) {
        return Err(ctx.err(
            x.span(),
            format!("{what} must be a non-negative number, got {v}"),
        ));
    }
    Ok(v)
}

impl CampaignSpec {
    /// The index of the policy named `name` among the campaign's.
    pub fn policy_index(&self, name: &str) -> Option<usize> {
        self.policies.iter().position(|p| p.name() == name)
    }

    /// The campaign's policies by name, joined by ", " (for messages).
    pub fn policy_names(&self) -> String {
        self.policies
            .iter()
            .map(|p| p.name())
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// Reads and validates a campaign file.
    pub fn load(path: &Path) -> Result<CampaignSpec> {
        let bytes = std::fs::read(path).map_err(|e| Error::Input {
            path: path.to_path_buf(),
            line: 1,
            column: 1,
            message: format!("cannot read: {e}"),
        })?;
        Self::from_bytes(path, &bytes)
    }

    /// Validates a campaign file's bytes (read from a file or from stdin);
    /// `path` only names the source in messages (e.g. `<stdin>`).
    pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<CampaignSpec> {
        let text = std::str::from_utf8(bytes).map_err(|e| Error::Input {
            path: path.to_path_buf(),
            line: 1,
            column: 1,
            message: format!("not UTF-8: {e}"),
        })?;
        let mut spec = Self::parse(path, text)?;
        spec.sha256 = sha256_hex(bytes);
        Ok(spec)
    }

    /// Parses campaign text; `path` only names the file in messages.
    pub fn parse(path: &Path, text: &str) -> Result<CampaignSpec> {
        let ctx = Ctx { path, text };
        let raw: RawCampaign = toml::from_str(text).map_err(|e| {
            let span = e.span().unwrap_or(0..0);
            ctx.err(span, e.message().to_string())
        })?;
        let h = &raw.campaign;
        crate::store::check_output_name(h.name.get_ref())
            .map_err(|m| ctx.err(h.name.span(), format!("name: {m}")))?;
        if *h.runs.get_ref() <= 0 {
            return Err(ctx.err(
                h.runs.span(),
                format!("runs must be a positive integer, got {}", h.runs.get_ref()),
            ));
        }
        let dt = *h.dt_s.get_ref();
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ctx.err(h.dt_s.span(), format!("dt_s must be positive, got {dt}")));
        }
        let duration = *h.duration_s.get_ref();
        if !(duration.is_finite() && duration >= dt) {
            return Err(ctx.err(
                h.duration_s.span(),
                format!("duration_s must be at least one step, got {duration}"),
            ));
        }
        let steps = crate::sim::scenario::horizon_steps(duration, dt)
            .map_err(|m| ctx.err(h.duration_s.span(), format!("duration_s: {m}")))?;
        let diag = *h.diag_period_s.get_ref();
        if !(diag.is_finite() && diag >= dt) {
            return Err(ctx.err(
                h.diag_period_s.span(),
                format!("diag_period_s must be at least dt_s, got {diag}"),
            ));
        }
        if diag > duration {
            return Err(ctx.err(
                h.diag_period_s.span(),
                format!(
                    "diag_period_s {diag} s is longer than the horizon duration_s {duration} s: \
                     no residual window would ever close"
                ),
            ));
        }
        let per_sample = crate::sim::scenario::horizon_steps(diag, dt)
            .map_err(|m| ctx.err(h.diag_period_s.span(), format!("diag_period_s: {m}")))?;
        if h.policies.get_ref().is_empty() {
            return Err(ctx.err(h.policies.span(), "policies must name at least one policy (paper, none, free-faulty-only, remove-vehicle)"));
        }
        let mut policies = Vec::new();
        for p in h.policies.get_ref() {
            let pol = Policy::from_name(p.get_ref()).ok_or_else(|| {
                ctx.err(p.span(), format!("unknown policy '{}': expected paper, none, free-faulty-only or remove-vehicle", p.get_ref()))
            })?;
            if policies.contains(&pol) {
                return Err(ctx.err(p.span(), format!("policy '{}' listed twice", p.get_ref())));
            }
            policies.push(pol);
        }

        let defaults = Params::default();
        let vehicle: VehicleParams = merge_table(&ctx, &defaults.vehicle, &raw.vehicle, "vehicle")?;
        let mut platoon: PlatoonParams =
            merge_table(&ctx, &defaults.platoon, &raw.platoon, "platoon")?;
        // a platoon size change without explicit gaps: repeat the default pattern
        if platoon.initial_gaps.len() + 1 != platoon.vehicles
            && raw
                .platoon
                .as_ref()
                .and_then(|p| p.get("initial_gaps"))
                .is_none()
        {
            let pattern = defaults.platoon.initial_gaps.clone();
            platoon.initial_gaps = (0..platoon.vehicles.saturating_sub(1))
                .map(|k| pattern[k % pattern.len()])
                .collect();
        }
        let params = Params { vehicle, platoon };
        if let Err(e) = params.validate() {
            // the line that sets the key (`name = ...` in its table), else the platoon table
            let name = e.key.rsplit('.').next().unwrap_or("");
            let sets = |line: &str| {
                let rest = line.trim_start().strip_prefix(name);
                rest.is_some_and(|r| r.trim_start().starts_with('='))
            };
            let at = text
                .split_inclusive('\n')
                .scan(0, |start, line| {
                    let at = *start;
                    *start += line.len();
                    Some((at, line))
                })
                .find(|(_, line)| !name.is_empty() && sets(line))
                .map(|(at, _)| at)
                .or_else(|| text.find("[platoon"))
                .unwrap_or(0);
            return Err(ctx.err(at..at, e.message));
        }
        let s = &raw.spread;
        let spread = Spread {
            r_m: non_negative(&ctx, &s.r_m, "spread.r_m")?,
            l_m: non_negative(&ctx, &s.l_m, "spread.l_m")?,
            k: non_negative(&ctx, &s.k, "spread.k")?,
            r_a: non_negative(&ctx, &s.r_a, "spread.r_a")?,
            j_a: non_negative(&ctx, &s.j_a, "spread.j_a")?,
        };
        for (x, name) in [
            (&s.r_m, "r_m"),
            (&s.l_m, "l_m"),
            (&s.k, "k"),
            (&s.r_a, "r_a"),
            (&s.j_a, "j_a"),
        ] {
            if *x.get_ref() >= 0.3 {
                return Err(ctx.err(x.span(), format!("spread.{name}: a relative spread of {} (>= 0.3) can make parameters non-physical", x.get_ref())));
            }
        }

        let lead = match &raw.lead {
            None => crate::model::platoon::LeadProfile::constant(params.platoon.u_lead),
            Some(l) => {
                let mut points = Vec::new();
                for p in l.profile.get_ref() {
                    let (t, u) = pair(&ctx, p, "lead.profile: a point [t_s, U_V]")?;
                    if !(t.is_finite() && u.is_finite() && u.abs() <= MAX_LEAD_VOLTAGE) {
                        return Err(ctx.err(
                            p.span(),
                            format!(
                                "lead.profile: the point [{t}, {u}] needs a finite time and a \
                                 voltage between -{MAX_LEAD_VOLTAGE} and {MAX_LEAD_VOLTAGE} V"
                            ),
                        ));
                    }
                    points.push((t, u));
                }
                crate::model::platoon::LeadProfile::steps(&points)
                    .map_err(|m| ctx.err(l.profile.span(), format!("lead.profile: {m}")))?
            }
        };

        let faults = match &raw.faults {
            None => None,
            Some(f) => Some(fault_model(&ctx, f, &params, duration)?),
        };
        let noise_std = |x: &Spanned<f64>, what: &str| -> Result<f64> {
            let v = non_negative(&ctx, x, what)?;
            if v > MAX_NOISE_STD {
                return Err(ctx.err(
                    x.span(),
                    format!("{what} {v} is above the largest sensor noise, {MAX_NOISE_STD}"),
                ));
            }
            Ok(v)
        };
        let noise = Noise {
            current_std_a: noise_std(&raw.noise.current_std_a, "noise.current_std_a")?,
            speed_std_rad_s: noise_std(&raw.noise.speed_std_rad_s, "noise.speed_std_rad_s")?,
        };
        let thresholds = fdi_thresholds(&ctx, raw.fdi.as_ref(), steps / per_sample)?;
        let roc = match raw.fdi.as_ref().and_then(|f| f.roc.as_ref()) {
            None => None,
            Some(r) => Some(roc_spec(&ctx, r)?),
        };
        let criteria = mission_criteria(&ctx, raw.mission.as_ref())?;
        let string_from = ctx.checked(
            &raw.mission.as_ref().and_then(|m| m.string_from_s.clone()),
            0.0,
            "mission.string_from_s",
            |t: f64| t.is_finite() && t >= 0.0 && t < duration,
            &format!("a time in [0, duration_s = {duration}) [s]"),
        )?;
        let lateral = match &raw.control {
            None => None,
            Some(c) => control(&ctx, c)?,
        };
        let spec = CampaignSpec {
            path: path.to_path_buf(),
            name: h.name.get_ref().clone(),
            description: h.description.clone(),
            sha256: sha256_hex(text.as_bytes()),
            runs: *h.runs.get_ref() as u64,
            seed: h.seed,
            duration,
            dt,
            diag_period: diag,
            policies,
            params,
            spread,
            lead,
            faults,
            noise,
            thresholds,
            roc,
            criteria,
            string_from,
            runs_location: line_col(text, h.runs.span().start),
            debounce_location: raw
                .fdi
                .as_ref()
                .and_then(|f| f.debounce.as_ref())
                .map_or((1, 1), |d| line_col(text, d.span().start)),
            lateral,
            sweep: None,
            rare: None,
        };
        crate::sim::step_check::check_step(&spec.run_template(Policy::None))
            .map_err(|e| ctx.err(h.dt_s.span(), format!("dt_s {}", e.explain(dt))))?;
        let mut spec = spec;
        if let Some(r) = &raw.rare {
            spec.rare = Some(rare_spec(&ctx, r, &spec)?);
            let refuse = |span: Range<usize>, what: &str| {
                ctx.err(
                    span,
                    format!("rare: a [rare] campaign with {what} is not supported yet"),
                )
            };
            if let Some(sw) = &raw.sweep {
                return Err(refuse(sw.span(), "a [sweep]"));
            }
            if let Some(roc) = raw.fdi.as_ref().and_then(|f| f.roc.as_ref()) {
                return Err(refuse(roc.span(), "a threshold ROC (fdi.roc)"));
            }
        }
        if let Some(sw) = &raw.sweep {
            if let Some(r) = raw.fdi.as_ref().and_then(|f| f.roc.as_ref()) {
                return Err(ctx.err(
                    r.span(),
                    "fdi.roc: a threshold ROC inside a [sweep] is not supported yet \
                     (run the ROC as a campaign of its own, or sweep fdi.r1/fdi.r2)",
                ));
            }
            spec.sweep = Some(super::sweep::expand(path, text, sw, CampaignSpec::parse)?);
        }
        Ok(spec)
    }

    /// The campaign of each point, in point order (one, `self`, for a plain
    /// campaign), with the identity of this file: name, description, file,
    /// SHA-256, run count and seed (flags may have set them).
    pub fn point_specs(&self) -> Vec<CampaignSpec> {
        match &self.sweep {
            None => vec![self.clone()],
            Some(sw) => sw
                .points
                .iter()
                .map(|p| CampaignSpec {
                    path: self.path.clone(),
                    name: self.name.clone(),
                    description: self.description.clone(),
                    sha256: self.sha256.clone(),
                    runs: self.runs,
                    seed: self.seed,
                    runs_location: self.runs_location,
                    sweep: None,
                    ..p.spec.clone()
                })
                .collect(),
        }
    }

    /// Points of the campaign: 1 without a `[sweep]`.
    pub fn point_count(&self) -> usize {
        self.sweep.as_ref().map_or(1, |s| s.points.len())
    }

    /// Refuses work that one process should not take on: more than
    /// [`MAX_RUNS_PER_PROCESS`] runs (`runs_here`, this process's slice)
    /// unless `allow_huge`. The message says what the work would take.
    pub fn check_work(
        &self,
        runs_here: u64,
        allow_huge: bool,
    ) -> std::result::Result<(), crate::Invalid> {
        // a sweep's points each run every run: the limit is on run-points
        let points = self.point_count() as u64;
        if allow_huge || runs_here.saturating_mul(points) <= MAX_RUNS_PER_PROCESS {
            return Ok(());
        }
        let lanes = (self.policies.len() as f64 + 1.0) * points as f64;
        let steps = crate::sim::platoon_sim::steps_of(self.duration, self.dt);
        let work = runs_here as f64 * lanes * steps;
        let hours = work / ASSUMED_PLATOON_STEPS_PER_S / 3600.0;
        // shards of the whole campaign that each stay within the limit
        let shards = self
            .runs
            .max(runs_here)
            .saturating_mul(points)
            .div_ceil(MAX_RUNS_PER_PROCESS);
        let (what, per) = if points > 1 {
            (
                format!("{runs_here} runs x {points} sweep points"),
                " per point".to_string(),
            )
        } else {
            (format!("{runs_here} runs"), String::new())
        };
        let message = format!(
            "{what} in one process is above the limit of {MAX_RUNS_PER_PROCESS} runs: \
             {runs_here} runs x {lanes} lanes ({} policies and the fault-free reference{per}) x \
             {steps} steps = {work:.3e} platoon-steps, about {} at {:.0e} platoon-steps/s; \
             split it over machines with --shard K/N (N >= {shards}), or pass --allow-huge",
            self.policies.len(),
            if hours >= 48.0 {
                format!("{:.3e} days", hours / 24.0)
            } else {
                format!("{hours:.1} hours")
            },
            ASSUMED_PLATOON_STEPS_PER_S
        );
        Err(crate::Invalid::new("runs", message))
    }

    /// The shadow diagnosers' threshold scales (empty without `[fdi] roc`).
    pub fn roc_scales(&self) -> Vec<f64> {
        self.roc
            .as_ref()
            .map_or_else(Vec::new, |r| r.scales.clone())
    }

    /// Nominal run template (no faults, nominal plant) for `policy`.
    pub fn run_template(&self, policy: Policy) -> crate::sim::RunSpec {
        crate::sim::RunSpec {
            params: self.params.clone(),
            plant: None,
            dt: self.dt,
            diag_period: self.diag_period,
            duration: self.duration,
            thresholds: self.thresholds,
            policy,
            lead: self.lead,
            faults: Vec::new(),
            noise: None,
            lateral: self.lateral,
            string_from: self.string_from,
        }
    }
}

/// Largest standard deviation of sensor noise [A, rad/s] (as large as the
/// largest sensor bias, `faults::MAX_SENSOR_BIAS`).
pub const MAX_NOISE_STD: f64 = crate::faults::MAX_SENSOR_BIAS;

/// Largest magnitude of a leader voltage in `[lead] profile` [V].
pub const MAX_LEAD_VOLTAGE: f64 = 1000.0;

fn fdi_thresholds(ctx: &Ctx, raw: Option<&RawFdi>, samples: u64) -> Result<Thresholds> {
    let mut th = Thresholds::default();
    let Some(raw) = raw else { return Ok(th) };
    for (x, dst, name) in [(&raw.r1, &mut th.r1, "r1"), (&raw.r2, &mut th.r2, "r2")] {
        *dst = ctx.checked(
            x,
            *dst,
            &format!("fdi.{name}"),
            |v: f64| v.is_finite() && v > 0.0,
            "a positive finite threshold",
        )?;
    }
    if let Some(d) = &raw.debounce {
        let v = ctx.checked(
            &raw.debounce,
            1,
            "fdi.debounce",
            |v| v >= 1,
            "at least 1 sample",
        )?;
        if v as u64 > samples {
            return Err(ctx.err(
                d.span(),
                format!(
                    "fdi.debounce {v} is more than the {samples} diagnosis samples of the horizon: \
                     no wheel could ever be declared faulty"
                ),
            ));
        }
        th.debounce = v as u32;
    }
    Ok(th)
}

fn roc_spec(ctx: &Ctx, raw: &Spanned<RawRoc>) -> Result<RocSpec> {
    let r = raw.get_ref();
    let levels = r.levels.as_ref().map_or(16, |l| *l.get_ref());
    let from = r.from.as_ref().map_or(0.1, |x| *x.get_ref());
    let to = r.to.as_ref().map_or(10.0, |x| *x.get_ref());
    // the span of the key a message is about (the table where it is not set)
    let span = |x: Option<std::ops::Range<usize>>| x.unwrap_or_else(|| raw.span());
    if !(2..=MAX_ROC_LEVELS as i64).contains(&levels) {
        return Err(ctx.err(
            span(r.levels.as_ref().map(|l| l.span())),
            format!("fdi.roc.levels must be 2 to {MAX_ROC_LEVELS}, got {levels}"),
        ));
    }
    RocSpec::new(levels as usize, from, to).map_err(|m| {
        let at = match m.key.as_str() {
            "fdi.roc.from" => r.from.as_ref().map(|x| x.span()),
            _ => r.to.as_ref().map(|x| x.span()),
        };
        ctx.err(span(at), m.message)
    })
}

fn rare_spec(ctx: &Ctx, raw: &Spanned<RawRare>, spec: &CampaignSpec) -> Result<RareSpec> {
    let r = raw.get_ref();
    let event = RareEvent::ALL
        .into_iter()
        .find(|e| e.name() == r.event.get_ref())
        .ok_or_else(|| {
            ctx.err(
                r.event.span(),
                format!(
                    "rare.event: expected \"collision\", \"lane_departure\" or \"failed\", got {:?}",
                    r.event.get_ref()
                ),
            )
        })?;
    if let Some(m) = &r.method {
        match m.get_ref().as_str() {
            "importance" => {}
            "splitting" => {
                return Err(ctx.err(
                    m.span(),
                    "rare.method: \"splitting\" (adaptive multilevel splitting) is not \
                     implemented yet; use \"importance\"",
                ))
            }
            other => {
                return Err(ctx.err(
                    m.span(),
                    format!("rare.method: expected \"importance\", got {other:?}"),
                ))
            }
        }
    }
    if spec.faults.is_none() {
        return Err(ctx.err(
            raw.span(),
            "rare: importance sampling adapts the fault draws; the campaign has no [faults]",
        ));
    }
    let d = CeSettings::default();
    let float = |x: &Option<Spanned<f64>>, default, key: &str, ok: &dyn Fn(f64) -> bool, what| {
        ctx.checked(x, default, &format!("rare.{key}"), ok, what)
    };
    let int = |x: &Option<Spanned<i64>>, default: u64, key: &str, lo: i64, hi: i64| {
        let what = format!("a whole number from {lo} to {hi}");
        let default = i64::try_from(default).unwrap_or(i64::MAX);
        ctx.checked(
            x,
            default,
            &format!("rare.{key}"),
            |v| (lo..=hi).contains(&v),
            &what,
        )
        .map(|v| v as u64)
    };
    let open01 = |x: f64| x > 0.0 && x < 1.0;
    let relative_error = float(
        &r.relative_error,
        0.1,
        "relative_error",
        &open01,
        "between 0 and 1 (exclusive)",
    )?;
    let max_runs = int(
        &r.max_runs,
        1_000_000,
        "max_runs",
        1,
        MAX_RUNS_PER_PROCESS as i64,
    )?;
    let stage_runs = int(&r.stage_runs, d.stage_runs, "stage_runs", 10, 10_000_000)?;
    let max_stages = int(&r.max_stages, u64::from(d.max_stages), "max_stages", 1, 50)? as u32;
    let rho = float(
        &r.elite,
        d.rho,
        "elite",
        &|x| x > 0.0 && x <= 0.5,
        "in (0, 0.5] (the elite fraction of a stage)",
    )?;
    let alpha = float(
        &r.smoothing,
        d.alpha,
        "smoothing",
        &|x| x > 0.0 && x <= 1.0,
        "in (0, 1]",
    )?;
    let lambda = float(
        &r.defensive,
        d.lambda,
        "defensive",
        &open01,
        "between 0 and 1 (exclusive): the nominal share of the proposal",
    )?;
    let adapt_for = match &r.policy {
        None => None,
        Some(p) => Some(spec.policy_index(p.get_ref()).ok_or_else(|| {
            ctx.err(
                p.span(),
                format!(
                    "rare.policy: {:?} is not one of the campaign's policies ({})",
                    p.get_ref(),
                    spec.policy_names()
                ),
            )
        })?),
    };
    Ok(RareSpec {
        event,
        relative_error,
        max_runs,
        adapt_for,
        ce: CeSettings {
            stage_runs,
            rho,
            max_stages,
            alpha,
            lambda,
        },
    })
}

fn mission_criteria(ctx: &Ctx, raw: Option<&RawMission>) -> Result<MissionCriteria> {
    let mut c = MissionCriteria::default();
    let Some(raw) = raw else { return Ok(c) };
    for (x, dst, name) in [
        (&raw.min_progress, &mut c.min_progress, "min_progress"),
        (
            &raw.nominal_progress,
            &mut c.nominal_progress,
            "nominal_progress",
        ),
    ] {
        *dst = ctx.checked(
            x,
            *dst,
            &format!("mission.{name}"),
            |v: f64| v.is_finite() && v >= 0.0,
            "a non-negative progress ratio",
        )?;
    }
    if c.min_progress > c.nominal_progress {
        let at = raw
            .min_progress
            .as_ref()
            .or(raw.nominal_progress.as_ref())
            .map(|x| x.span())
            .unwrap_or(0..0);
        return Err(ctx.err(
            at,
            format!(
                "mission.min_progress {} must not exceed mission.nominal_progress {}",
                c.min_progress, c.nominal_progress
            ),
        ));
    }
    Ok(c)
}

/// `[control]`: lane keeping when `lateral = true`, with the gains given
/// (each checked where it is written) or the documented defaults.
fn control(ctx: &Ctx, c: &RawControl) -> Result<Option<crate::model::platoon::LateralControl>> {
    let on = c.lateral.as_ref().is_some_and(|l| *l.get_ref());
    let gains = [
        ("k_y", &c.k_y),
        ("k_theta", &c.k_theta),
        ("max_steer", &c.max_steer),
    ];
    if !on {
        if let Some((name, Some(x))) = gains.iter().find(|(_, x)| x.is_some()) {
            return Err(ctx.err(
                x.span(),
                format!("control.{name} has no effect unless control.lateral = true"),
            ));
        }
        return Ok(None);
    }
    let mut lat = crate::model::platoon::LateralControl::default();
    for (name, x) in gains {
        let Some(x) = x else { continue };
        let v = *x.get_ref();
        match name {
            "k_y" => lat.k_y = v,
            "k_theta" => lat.k_theta = v,
            _ => lat.max_steer = v,
        }
        // each gain checked alone, so that the message points at it
        let mut one = crate::model::platoon::LateralControl::default();
        match name {
            "k_y" => one.k_y = v,
            "k_theta" => one.k_theta = v,
            _ => one.max_steer = v,
        }
        one.validate()
            .map_err(|m| ctx.err(x.span(), format!("control.{m}")))?;
    }
    Ok(Some(lat))
}

fn fault_model(ctx: &Ctx, f: &RawFaults, params: &Params, duration: f64) -> Result<FaultModel> {
    let (lo, hi) = pair(ctx, &f.per_platoon, "faults.per_platoon")?;
    let cap = crate::faults::MAX_FAULTS as i64;
    if lo < 0 || hi < lo || hi > cap {
        return Err(ctx.err(
            f.per_platoon.span(),
            format!("faults.per_platoon [{lo}, {hi}]: expected 0 <= min <= max <= {cap}"),
        ));
    }
    let n = params.platoon.vehicles as i64;
    let pick = |list: &Option<Spanned<Vec<i64>>>, max: i64, what: &str| -> Result<Vec<usize>> {
        match list {
            None => Ok((0..max as usize).collect()),
            Some(l) => {
                if l.get_ref().is_empty() {
                    return Err(ctx.err(l.span(), format!("faults.{what} must not be empty")));
                }
                let mut out: Vec<usize> = Vec::new();
                for &x in l.get_ref() {
                    if !(x >= 1 && x <= max) {
                        return Err(ctx.err(
                            l.span(),
                            format!("faults.{what}: {x} is not between 1 and {max}"),
                        ));
                    }
                    if out.contains(&((x - 1) as usize)) {
                        return Err(
                            ctx.err(l.span(), format!("faults.{what}: {x} is listed twice"))
                        );
                    }
                    out.push((x - 1) as usize);
                }
                Ok(out)
            }
        }
    };
    let vehicles = pick(&f.vehicles, n, "vehicles")?;
    let wheels = pick(&f.wheels, 4, "wheels")?;
    if let Some(d) = f.distinct_wheels.as_ref().filter(|d| *d.get_ref()) {
        // all faults of a run may land on one vehicle (same_vehicle, or by draw)
        if hi as usize > wheels.len() {
            return Err(ctx.err(
                d.span(),
                format!(
                    "faults.distinct_wheels cannot be honoured: up to {hi} faults per run \
                     (faults.per_platoon) but only {} candidate wheels on a vehicle",
                    wheels.len()
                ),
            ));
        }
    }
    let onset_s = range_ok(ctx, &f.onset_s, "faults.onset_s")?;
    if onset_s.0 < 0.0 || onset_s.1 > duration {
        return Err(ctx.err(
            f.onset_s.span(),
            format!(
                "faults.onset_s [{}, {}]: onsets lie between 0 and the horizon duration_s {duration} s",
                onset_s.0, onset_s.1
            ),
        ));
    }
    let mut weights = [0.0; Component::ALL.len()];
    for (name, w) in f.components.get_ref() {
        let c = Component::from_name(name).ok_or_else(|| {
            ctx.err(w.span(), format!("unknown component '{name}': expected one of U_m, R_m, D_f:i, L_m, k, D_f:w, R_a, J_a, tau"))
        })?;
        let v = non_negative(ctx, w, &format!("faults.components.{name}"))?;
        weights[c.id() as usize] = v;
    }
    if weights.iter().sum::<f64>() <= 0.0 {
        return Err(ctx.err(
            f.components.span(),
            "faults.components: at least one weight must be positive",
        ));
    }
    let weights3 = |m: &Option<Spanned<BTreeMap<String, f64>>>,
                    names: [&str; 3],
                    default: [f64; 3],
                    what: &str|
     -> Result<[f64; 3]> {
        let Some(m) = m else { return Ok(default) };
        let mut out = [0.0; 3];
        for (k, v) in m.get_ref() {
            let i = names.iter().position(|n| n == k).ok_or_else(|| {
                ctx.err(
                    m.span(),
                    format!(
                        "faults.{what}: unknown key '{k}', expected {}",
                        names.join(", ")
                    ),
                )
            })?;
            if !(v.is_finite() && *v >= 0.0) {
                return Err(ctx.err(
                    m.span(),
                    format!("faults.{what}.{k} must be a non-negative weight"),
                ));
            }
            out[i] = *v;
        }
        if out.iter().sum::<f64>() <= 0.0 {
            return Err(ctx.err(
                m.span(),
                format!("faults.{what}: at least one weight must be positive"),
            ));
        }
        Ok(out)
    };
    let sensor_modes = weights3(
        &f.sensor_modes,
        ["bias", "gain", "stuck"],
        [1.0, 0.0, 0.0],
        "sensor_modes",
    )?;
    let mut magnitude = [(0.0, 0.0); 9];
    for (k, c) in Component::ALL.iter().enumerate() {
        if weights[k] > 0.0 {
            let r = f.magnitude.get(c.name()).ok_or_else(|| {
                let at = ctx.text.find("[faults.magnitude").unwrap_or(0);
                ctx.err(
                    at..at,
                    format!(
                        "faults.magnitude: component '{}' has a weight but no magnitude range",
                        c.name()
                    ),
                )
            })?;
            let what = format!("faults.magnitude.\"{}\"", c.name());
            let (lo, hi) = range_ok(ctx, r, &what)?;
            // the whole range must be physical, in every sensor mode drawn
            let modes: &[SensorMode] = if c.is_sensor() {
                &[SensorMode::Bias, SensorMode::Gain, SensorMode::Stuck]
            } else {
                &[SensorMode::Bias]
            };
            for (m, &mode) in modes.iter().enumerate() {
                if c.is_sensor() && sensor_modes[m] <= 0.0 {
                    continue;
                }
                let ok = c.magnitude_range(mode);
                if !(ok.contains(lo) && ok.contains(hi)) {
                    let as_mode = if c.is_sensor() {
                        format!(" (sensor mode {mode:?})").to_lowercase()
                    } else {
                        String::new()
                    };
                    return Err(ctx.err(
                        r.span(),
                        format!(
                            "{what} [{lo}, {hi}]: magnitudes{as_mode} must lie in {ok} ({})",
                            ok.why
                        ),
                    ));
                }
            }
            magnitude[k] = (lo, hi);
        }
    }
    for (name, r) in &f.magnitude {
        if Component::from_name(name).is_none() {
            return Err(ctx.err(
                r.span(),
                format!("faults.magnitude: unknown component '{name}'"),
            ));
        }
    }
    let profile_weights = weights3(
        &f.profiles,
        ["abrupt", "incipient", "intermittent"],
        [1.0, 0.0, 0.0],
        "profiles",
    )?;
    let opt_range = |r: &Option<Spanned<Vec<f64>>>,
                     default: (f64, f64),
                     what: &str,
                     ok: &dyn Fn(f64) -> bool,
                     rule: &str|
     -> Result<(f64, f64)> {
        let Some(r) = r else { return Ok(default) };
        let (lo, hi) = range_ok(ctx, r, what)?;
        if !ok(lo) || !ok(hi) {
            return Err(ctx.err(r.span(), format!("{what}: [{lo}, {hi}]: {rule}")));
        }
        Ok((lo, hi))
    };
    let profiles = ProfileModel {
        weights: profile_weights,
        incipient_ramp_s: opt_range(
            &f.incipient_ramp_s,
            (1.0, 10.0),
            "faults.incipient_ramp_s",
            &|x| x >= 0.0,
            "ramp durations must not be negative",
        )?,
        intermittent_period_s: opt_range(
            &f.intermittent_period_s,
            (1.0, 5.0),
            "faults.intermittent_period_s",
            &|x| x > 0.0,
            "periods must be positive",
        )?,
        intermittent_duty: opt_range(
            &f.intermittent_duty,
            (0.2, 0.5),
            "faults.intermittent_duty",
            &|x| (0.0..=1.0).contains(&x),
            "duties lie between 0 and 1",
        )?,
    };
    Ok(FaultModel {
        per_platoon: (lo as u32, hi as u32),
        vehicles,
        wheels,
        onset_s,
        distinct_wheels: f.distinct_wheels.as_ref().is_some_and(|d| *d.get_ref()),
        same_vehicle: f.same_vehicle,
        simultaneous: f.simultaneous,
        weights,
        magnitude,
        profiles,
        sensor_modes,
    })
}

/// SHA-256 of `data` as lowercase hex.
pub fn sha256_hex(data: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(data)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

impl Default for RawSpread {
    fn default() -> Self {
        RawSpread {
            r_m: zero(),
            l_m: zero(),
            k: zero(),
            r_a: zero(),
            j_a: zero(),
        }
    }
}

impl Default for RawNoise {
    fn default() -> Self {
        RawNoise {
            current_std_a: zero(),
            speed_std_rad_s: zero(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sha256_known_answers() {
        assert_eq!(
            sha256_hex(b""),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
        );
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }

    #[test]
    fn line_and_column() {
        assert_eq!(line_col("ab\ncd\nef", 4), (2, 2));
        assert_eq!(line_col("ab", 0), (1, 1));
    }
}
