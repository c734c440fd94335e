//! Campaign files (TOML). Every field is documented in `docs/campaigns.md`;
//! unknown keys are errors; every error names the file, line and column.

use crate::faults::Component;
use crate::fdi::Thresholds;
use crate::mission::MissionCriteria;
use crate::model::{Params, PlatoonParams, VehicleParams};
use crate::reconfig::Policy;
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
    fdi: Option<Thresholds>,
    #[serde(default)]
    mission: Option<MissionCriteria>,
    #[serde(default)]
    control: Option<RawControl>,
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
    name: String,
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
    profile: Spanned<Vec<(f64, f64)>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFaults {
    per_platoon: Spanned<(i64, i64)>,
    #[serde(default)]
    vehicles: Option<Spanned<Vec<i64>>>,
    #[serde(default)]
    wheels: Option<Spanned<Vec<i64>>>,
    onset_s: Spanned<(f64, f64)>,
    #[serde(default)]
    distinct_wheels: bool,
    #[serde(default)]
    same_vehicle: bool,
    #[serde(default)]
    simultaneous: bool,
    components: Spanned<BTreeMap<String, Spanned<f64>>>,
    magnitude: BTreeMap<String, Spanned<(f64, f64)>>,
    #[serde(default)]
    profiles: Option<Spanned<BTreeMap<String, f64>>>,
    #[serde(default)]
    incipient_ramp_s: Option<Spanned<(f64, f64)>>,
    #[serde(default)]
    intermittent_period_s: Option<Spanned<(f64, f64)>>,
    #[serde(default)]
    intermittent_duty: Option<Spanned<(f64, f64)>>,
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
    pub criteria: MissionCriteria,
    /// Lane keeping (`[control] lateral = true`); `None`: open-loop steering.
    pub lateral: Option<crate::model::platoon::LateralControl>,
}

/// 1-based (line, column) of byte offset `at` in `text`.
pub fn line_col(text: &str, at: usize) -> (usize, usize) {
    let at = at.min(text.len());
    let before = &text[..at];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map(|p| at - p).unwrap_or(at + 1);
    (line, col)
}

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
    let mut b = toml::Value::try_from(base).map_err(|e| Error::Other(e.to_string()))?;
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

fn range_ok(ctx: &Ctx, r: &Spanned<(f64, f64)>, what: &str) -> Result<(f64, f64)> {
    let (lo, hi) = *r.get_ref();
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
    /// Reads and validates a campaign file.
    pub fn load(path: &Path) -> Result<CampaignSpec> {
        let bytes = std::fs::read(path).map_err(|e| Error::Input {
            path: path.to_path_buf(),
            line: 1,
            column: 1,
            message: format!("cannot read: {e}"),
        })?;
        let text = String::from_utf8(bytes.clone()).map_err(|e| Error::Input {
            path: path.to_path_buf(),
            line: 1,
            column: 1,
            message: format!("not UTF-8: {e}"),
        })?;
        let mut spec = Self::parse(path, &text)?;
        spec.sha256 = sha256_hex(&bytes);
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
        let diag = *h.diag_period_s.get_ref();
        if !(diag.is_finite() && diag >= dt) {
            return Err(ctx.err(
                h.diag_period_s.span(),
                format!("diag_period_s must be at least dt_s, got {diag}"),
            ));
        }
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
        if let Err(m) = params.validate() {
            let key = m
                .split(' ')
                .next()
                .unwrap_or("")
                .rsplit('.')
                .next()
                .unwrap_or("");
            let at = text
                .find(&format!("\n{key}"))
                .map(|p| p + 1)
                .or_else(|| text.find("[platoon"))
                .unwrap_or(0);
            return Err(ctx.err(at..at, m));
        }
        if dt > params.rk4_stability_limit() {
            return Err(ctx.err(
                h.dt_s.span(),
                format!(
                    "dt_s {dt} is above the RK4 stability limit {:.4} s of this parameter set",
                    params.rk4_stability_limit()
                ),
            ));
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
            Some(l) => crate::model::platoon::LeadProfile::steps(l.profile.get_ref())
                .map_err(|m| ctx.err(l.profile.span(), format!("lead.profile: {m}")))?,
        };

        let faults = match &raw.faults {
            None => None,
            Some(f) => Some(fault_model(&ctx, f, &params)?),
        };
        let noise = Noise {
            current_std_a: non_negative(&ctx, &raw.noise.current_std_a, "noise.current_std_a")?,
            speed_std_rad_s: non_negative(
                &ctx,
                &raw.noise.speed_std_rad_s,
                "noise.speed_std_rad_s",
            )?,
        };
        let thresholds = raw.fdi.unwrap_or_default();
        if !(thresholds.r1 > 0.0 && thresholds.r2 > 0.0) {
            let at = text.find("[fdi]").unwrap_or(0);
            return Err(ctx.err(at..at, "fdi.r1 and fdi.r2 must be positive"));
        }
        let criteria = raw.mission.unwrap_or_default();
        if criteria.min_progress.is_nan()
            || criteria.nominal_progress.is_nan()
            || criteria.min_progress > criteria.nominal_progress
        {
            let at = text.find("[mission]").unwrap_or(0);
            return Err(ctx.err(
                at..at,
                "mission.min_progress must not exceed mission.nominal_progress",
            ));
        }
        let lateral = match &raw.control {
            None => None,
            Some(c) => control(&ctx, c)?,
        };
        Ok(CampaignSpec {
            path: path.to_path_buf(),
            name: h.name.clone(),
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
            criteria,
            lateral,
        })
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
        }
    }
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

fn fault_model(ctx: &Ctx, f: &RawFaults, params: &Params) -> Result<FaultModel> {
    let (lo, hi) = *f.per_platoon.get_ref();
    if lo < 0 || hi < lo || hi > 16 {
        return Err(ctx.err(
            f.per_platoon.span(),
            format!("faults.per_platoon [{lo}, {hi}]: expected 0 <= min <= max <= 16"),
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
                l.get_ref()
                    .iter()
                    .map(|&x| {
                        if x >= 1 && x <= max {
                            Ok((x - 1) as usize)
                        } else {
                            Err(ctx.err(
                                l.span(),
                                format!("faults.{what}: {x} is not between 1 and {max}"),
                            ))
                        }
                    })
                    .collect()
            }
        }
    };
    let vehicles = pick(&f.vehicles, n, "vehicles")?;
    let wheels = pick(&f.wheels, 4, "wheels")?;
    let onset_s = range_ok(ctx, &f.onset_s, "faults.onset_s")?;
    let mut weights = [0.0; 9];
    for (name, w) in f.components.get_ref() {
        let c = Component::from_name(name).ok_or_else(|| {
            ctx.err(w.span(), format!("unknown component '{name}': expected one of U_m, R_m, D_f:i, L_m, k, D_f:w, R_a, J_a, tau"))
        })?;
        let v = non_negative(ctx, w, &format!("faults.components.{name}"))?;
        weights[Component::ALL.iter().position(|&x| x == c).unwrap()] = v;
    }
    if weights.iter().sum::<f64>() <= 0.0 {
        return Err(ctx.err(
            f.components.span(),
            "faults.components: at least one weight must be positive",
        ));
    }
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
            magnitude[k] = range_ok(ctx, r, &format!("faults.magnitude.\"{}\"", c.name()))?;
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
    let profile_weights = weights3(
        &f.profiles,
        ["abrupt", "incipient", "intermittent"],
        [1.0, 0.0, 0.0],
        "profiles",
    )?;
    let opt_range = |r: &Option<Spanned<(f64, f64)>>, default: (f64, f64), what: &str| match r {
        None => Ok(default),
        Some(r) => range_ok(ctx, r, what),
    };
    let positive_range = |r: &Option<Spanned<(f64, f64)>>,
                          what: &str,
                          lo_ok: &dyn Fn(f64) -> bool,
                          hi_ok: &dyn Fn(f64) -> bool,
                          rule: &str|
     -> Result<()> {
        if let Some(r) = r {
            let (lo, hi) = *r.get_ref();
            if !lo_ok(lo) || !hi_ok(hi) {
                return Err(ctx.err(r.span(), format!("{what}: [{lo}, {hi}]: {rule}")));
            }
        }
        Ok(())
    };
    positive_range(
        &f.incipient_ramp_s,
        "faults.incipient_ramp_s",
        &|x| x >= 0.0,
        &|x| x >= 0.0,
        "ramp durations must not be negative",
    )?;
    positive_range(
        &f.intermittent_period_s,
        "faults.intermittent_period_s",
        &|x| x > 0.0,
        &|x| x > 0.0,
        "periods must be positive",
    )?;
    positive_range(
        &f.intermittent_duty,
        "faults.intermittent_duty",
        &|x| (0.0..=1.0).contains(&x),
        &|x| (0.0..=1.0).contains(&x),
        "duties lie between 0 and 1",
    )?;
    let profiles = ProfileModel {
        weights: profile_weights,
        incipient_ramp_s: opt_range(&f.incipient_ramp_s, (1.0, 10.0), "faults.incipient_ramp_s")?,
        intermittent_period_s: opt_range(
            &f.intermittent_period_s,
            (1.0, 5.0),
            "faults.intermittent_period_s",
        )?,
        intermittent_duty: opt_range(&f.intermittent_duty, (0.2, 0.5), "faults.intermittent_duty")?,
    };
    let sensor_modes = weights3(
        &f.sensor_modes,
        ["bias", "gain", "stuck"],
        [1.0, 0.0, 0.0],
        "sensor_modes",
    )?;
    Ok(FaultModel {
        per_platoon: (lo as u32, hi as u32),
        vehicles,
        wheels,
        onset_s,
        distinct_wheels: f.distinct_wheels,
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
