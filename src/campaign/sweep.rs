//! `[sweep]`: one campaign over several points, each a setting of the
//! file's numeric keys (docs/campaigns.md, "Sweeps").
//!
//! Each point is the campaign file with the point's values written into
//! its tables, validated by the very parser of a plain file
//! (`CampaignSpec::parse`); an error of a point is located at the
//! `[sweep]` value list that produced it. Every point runs the same run
//! indices with the campaign's seed ([`super::sampling::draw_run`] of the
//! point's spec), so differences between points are paired.

use crate::error::line_col;
use crate::faults::Component;
use crate::{Error, Result};
use std::collections::BTreeMap;
use std::path::Path;
use toml::Spanned;

/// Most points one sweep may have.
pub const MAX_SWEEP_POINTS: usize = 4096;

/// How the value lists combine into points.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SweepMode {
    /// The cartesian product, the first key varying slowest.
    Grid,
    /// The k-th point takes every list's k-th value.
    Zip,
}

impl SweepMode {
    pub fn name(self) -> &'static str {
        match self {
            SweepMode::Grid => "grid",
            SweepMode::Zip => "zip",
        }
    }
}

/// What a swept key's values are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KeyKind {
    Float,
    Int,
    /// `[lo, hi]` of numbers.
    FloatPair,
    /// `[lo, hi]` of integers.
    IntPair,
}

impl KeyKind {
    pub fn is_pair(self) -> bool {
        matches!(self, KeyKind::FloatPair | KeyKind::IntPair)
    }
}

/// One swept key: its dotted path and kind.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepKey {
    pub name: String,
    pub kind: KeyKind,
}

/// One point: a value per key (in key order) and the campaign it makes.
#[derive(Debug, Clone)]
pub struct SweepPoint<S> {
    pub values: Vec<toml::Value>,
    /// The point's campaign (a `CampaignSpec`); its identity (name, file,
    /// SHA-256, runs, seed) is the sweep file's: use
    /// `CampaignSpec::point_specs`.
    pub spec: S,
}

/// A validated `[sweep]` whose points are campaigns of type `S` (a
/// `CampaignSpec`: [`super::spec::CampaignSweep`]; generic so that this
/// file does not depend on the parser that calls it).
#[derive(Debug, Clone)]
pub struct Sweep<S> {
    pub mode: SweepMode,
    pub keys: Vec<SweepKey>,
    /// How many values each key's list has.
    pub lengths: Vec<usize>,
    pub points: Vec<SweepPoint<S>>,
}

/// A value as text: a number as `csv_number` writes it, a pair as `[lo, hi]`.
pub fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::Integer(i) => i.to_string(),
        toml::Value::Float(x) => crate::store::csv_number(*x),
        toml::Value::Array(a) => format!(
            "[{}]",
            a.iter().map(value_text).collect::<Vec<_>>().join(", ")
        ),
        other => other.to_string(),
    }
}

/// A value as a JSON number or `[lo, hi]`.
pub fn value_json(v: &toml::Value) -> serde_json::Value {
    match v {
        toml::Value::Integer(i) => serde_json::json!(i),
        toml::Value::Float(x) => serde_json::json!(x),
        toml::Value::Array(a) => serde_json::Value::Array(a.iter().map(value_json).collect()),
        other => serde_json::json!(other.to_string()),
    }
}

impl<S> Sweep<S> {
    /// `points.csv`'s header: `point`, then a column per key (a pair key
    /// as two, `key.lo` and `key.hi`).
    pub fn columns(&self) -> Vec<String> {
        let mut h = vec!["point".to_string()];
        for k in &self.keys {
            if k.kind.is_pair() {
                h.push(format!("{}.lo", k.name));
                h.push(format!("{}.hi", k.name));
            } else {
                h.push(k.name.clone());
            }
        }
        h
    }

    /// `points.csv`'s record of point `p`.
    pub fn record(&self, p: usize) -> Vec<String> {
        let mut r = vec![p.to_string()];
        for v in &self.points[p].values {
            match v {
                toml::Value::Array(a) => r.extend(a.iter().map(value_text)),
                v => r.push(value_text(v)),
            }
        }
        r
    }

    /// The value of key `k` at point `p` as one number (a pair: its midpoint).
    pub fn x(&self, p: usize, k: usize) -> f64 {
        let num = |v: &toml::Value| match v {
            toml::Value::Integer(i) => *i as f64,
            toml::Value::Float(x) => *x,
            _ => f64::NAN,
        };
        match &self.points[p].values[k] {
            toml::Value::Array(a) if a.len() == 2 => 0.5 * (num(&a[0]) + num(&a[1])),
            v => num(v),
        }
    }

    /// `key = value, ...` of point `p`.
    pub fn describe(&self, p: usize) -> String {
        self.keys
            .iter()
            .zip(&self.points[p].values)
            .map(|(k, v)| format!("{} = {}", k.name, value_text(v)))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// `{key: value}` of point `p` (summary.json).
    pub fn values_json(&self, p: usize) -> serde_json::Value {
        let mut m = serde_json::Map::new();
        for (k, v) in self.keys.iter().zip(&self.points[p].values) {
            m.insert(k.name.clone(), value_json(v));
        }
        serde_json::Value::Object(m)
    }
}

/// What kind of value `name` takes, or why it cannot be swept.
pub fn key_kind(name: &str) -> std::result::Result<KeyKind, crate::Invalid> {
    kind_of(name).map_err(|m| crate::Invalid::new(name, m))
}

/// [`key_kind`]'s decision, the message without its key.
fn kind_of(name: &str) -> std::result::Result<KeyKind, String> {
    use KeyKind::*;
    let parts: Vec<&str> = name.split('.').collect();
    let fixed = |what: &str| Err(format!("'{name}' cannot be swept: {what}"));
    match parts.as_slice() {
        ["campaign", "duration_s" | "dt_s" | "diag_period_s"] => Ok(Float),
        ["campaign", "runs" | "seed" | "name" | "policies" | "description"] => fixed(
            "every point keeps the campaign's identity (name, runs, seed, policies); \
             sweep numeric settings",
        ),
        ["fdi", "r1" | "r2"] => Ok(Float),
        ["fdi", "debounce"] => Ok(Int),
        ["noise", "current_std_a" | "speed_std_rad_s"] => Ok(Float),
        ["spread", "r_m" | "l_m" | "k" | "r_a" | "j_a"] => Ok(Float),
        ["mission", "min_progress" | "nominal_progress"] => Ok(Float),
        ["control", "k_y" | "k_theta" | "max_steer"] => Ok(Float),
        ["faults", "per_platoon"] => Ok(IntPair),
        [
            "faults",
            "onset_s" | "incipient_ramp_s" | "intermittent_period_s" | "intermittent_duty",
        ] => Ok(FloatPair),
        ["faults", "magnitude" | "components", c] if Component::from_name(c).is_none() => {
            Err(format!(
                "'{name}': unknown component '{c}': expected one of U_m, R_m, D_f:i, L_m, k, D_f:w, R_a, J_a, tau"
            ))
        }
        ["faults", "magnitude", _] => Ok(FloatPair),
        ["faults", "components", _] => Ok(Float),
        [table @ ("vehicle" | "platoon"), rest @ ..] if !rest.is_empty() => {
            let d = crate::model::Params::default();
            let root = if *table == "vehicle" {
                toml::Value::try_from(d.vehicle)
            } else {
                toml::Value::try_from(d.platoon)
            }
            .map_err(|e| e.to_string())?;
            let mut at = &root;
            for p in rest {
                at = at.get(p).ok_or_else(|| {
                    format!("'{name}': [{table}] has no key '{p}' (docs/parameters.md lists them)")
                })?;
            }
            match at {
                toml::Value::Float(_) => Ok(Float),
                toml::Value::Integer(_) => Ok(Int),
                _ => fixed("only numbers can be swept"),
            }
        }
        ["lead", ..] => fixed("the leader's profile is a list of points, not a number"),
        [
            "faults",
            "vehicles" | "wheels" | "distinct_wheels" | "same_vehicle" | "simultaneous"
            | "profiles" | "sensor_modes",
        ] => fixed("only numbers and [lo, hi] ranges can be swept"),
        ["control", "lateral"] => fixed("only numbers can be swept"),
        _ => Err(format!(
            "unknown sweep key '{name}': expected a dotted path to a numeric setting of the file \
             (e.g. \"fdi.r1\", \"noise.current_std_a\", \"faults.magnitude.U_m\", \"vehicle.mass\", \
             \"platoon.k_s\"; docs/campaigns.md lists them)"
        )),
    }
}

/// `v` as a value of `kind` (an integer where a float is expected becomes
/// the float), or what was expected.
fn normalise(v: &toml::Value, kind: KeyKind) -> std::result::Result<toml::Value, String> {
    let float = |v: &toml::Value| match v {
        toml::Value::Float(x) if x.is_finite() => Ok(toml::Value::Float(*x)),
        toml::Value::Integer(i) => Ok(toml::Value::Float(*i as f64)),
        other => Err(format!("expected a finite number, got {other}")),
    };
    let int = |v: &toml::Value| match v {
        toml::Value::Integer(i) => Ok(toml::Value::Integer(*i)),
        other => Err(format!("expected an integer, got {other}")),
    };
    let pair =
        |v: &toml::Value, f: &dyn Fn(&toml::Value) -> std::result::Result<toml::Value, String>| {
            match v {
                toml::Value::Array(a) if a.len() == 2 => {
                    Ok(toml::Value::Array(vec![f(&a[0])?, f(&a[1])?]))
                }
                other => Err(format!("expected a pair [lo, hi], got {other}")),
            }
        };
    match kind {
        KeyKind::Float => float(v),
        KeyKind::Int => int(v),
        KeyKind::FloatPair => pair(v, &float),
        KeyKind::IntPair => pair(v, &int),
    }
}

/// Writes `value` at the dotted `name` of `doc`, making tables on the way.
fn set_path(doc: &mut toml::Table, name: &str, value: toml::Value) {
    let parts: Vec<&str> = name.split('.').collect();
    let mut t = doc;
    for p in &parts[..parts.len() - 1] {
        let e = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(Default::default()));
        if !e.is_table() {
            *e = toml::Value::Table(Default::default());
        }
        t = e.as_table_mut().expect("a table");
    }
    t.insert(parts[parts.len() - 1].to_string(), value);
}

/// The `[sweep]` table as read (values with their spans).
pub(crate) type RawSweep = BTreeMap<String, Spanned<toml::Value>>;

/// Validates `raw` (the `[sweep]` table of `text`) and builds its points,
/// each the file's text with the point's values written in, read by
/// `parse` (the plain campaign parser).
pub(crate) fn expand<S>(
    path: &Path,
    text: &str,
    raw: &Spanned<RawSweep>,
    parse: impl Fn(&Path, &str) -> Result<S>,
) -> Result<Sweep<S>> {
    let err = |at: usize, message: String| {
        let (line, column) = line_col(text, at);
        Error::Input {
            path: path.to_path_buf(),
            line,
            column,
            message,
        }
    };
    // where the table is (its header, or an inline table's braces)
    let header = raw.span().start;
    let raw = raw.get_ref();
    let mut mode = SweepMode::Grid;
    let mut entries: Vec<(&String, &Spanned<toml::Value>)> = Vec::new();
    for (k, v) in raw {
        if k == "mode" {
            mode = match v.get_ref().as_str() {
                Some("grid") => SweepMode::Grid,
                Some("zip") => SweepMode::Zip,
                _ => {
                    return Err(err(
                        v.span().start,
                        format!(
                            "sweep.mode: expected \"grid\" or \"zip\", got {}",
                            v.get_ref()
                        ),
                    ))
                }
            };
        } else {
            entries.push((k, v));
        }
    }
    // the keys in the order written
    entries.sort_by_key(|(_, v)| v.span().start);
    if entries.is_empty() {
        return Err(err(
            header,
            "[sweep] names no key: give at least one, e.g. \"fdi.r1\" = [0.5, 1.0]".into(),
        ));
    }
    let mut keys = Vec::new();
    let mut lists: Vec<Vec<toml::Value>> = Vec::new();
    for (name, v) in &entries {
        let at = v.span().start;
        let kind = key_kind(name).map_err(|m| {
            // `fdi.r1 = [...]` unquoted is the table `fdi` holding `r1`
            let hint = if v.get_ref().is_table() && !name.contains('.') {
                format!(
                    " (an unquoted dotted key is a table: write the path in quotes, \
                     \"{name}.KEY\" = [...])"
                )
            } else {
                String::new()
            };
            err(at, format!("sweep: {m}{hint}"))
        })?;
        let Some(list) = v.get_ref().as_array() else {
            return Err(err(
                at,
                format!(
                    "sweep.\"{name}\": expected a list of values{}, got {}",
                    if kind.is_pair() {
                        " (one [lo, hi] per point)"
                    } else {
                        ""
                    },
                    v.get_ref()
                ),
            ));
        };
        if list.is_empty() {
            return Err(err(
                at,
                format!("sweep.\"{name}\": the list of values is empty"),
            ));
        }
        let values = list
            .iter()
            .enumerate()
            .map(|(i, x)| {
                normalise(x, kind)
                    .map_err(|m| err(at, format!("sweep.\"{name}\": value {}: {m}", i + 1)))
            })
            .collect::<Result<Vec<_>>>()?;
        keys.push(SweepKey {
            name: name.to_string(),
            kind,
        });
        lists.push(values);
    }
    let combos: Vec<Vec<usize>> = match mode {
        SweepMode::Zip => {
            let n = lists[0].len();
            if let Some((k, l)) = lists.iter().enumerate().find(|(_, l)| l.len() != n) {
                return Err(err(
                    entries[k].1.span().start,
                    format!(
                        "sweep.\"{}\": {} values, but \"{}\" has {n}: mode = \"zip\" takes lists of one length",
                        keys[k].name,
                        l.len(),
                        keys[0].name
                    ),
                ));
            }
            (0..n).map(|i| vec![i; lists.len()]).collect()
        }
        SweepMode::Grid => {
            let total = lists
                .iter()
                .try_fold(1usize, |acc, l| acc.checked_mul(l.len()))
                .unwrap_or(usize::MAX);
            if total > MAX_SWEEP_POINTS {
                return Err(err(
                    header,
                    format!("[sweep]: the grid has {total} points, more than {MAX_SWEEP_POINTS}"),
                ));
            }
            let mut out = vec![vec![]];
            for l in &lists {
                out = out
                    .into_iter()
                    .flat_map(|c| {
                        (0..l.len()).map(move |i| {
                            let mut c = c.clone();
                            c.push(i);
                            c
                        })
                    })
                    .collect();
            }
            out
        }
    };
    if combos.len() > MAX_SWEEP_POINTS {
        return Err(err(
            header,
            format!(
                "[sweep]: {} points, more than {MAX_SWEEP_POINTS}",
                combos.len()
            ),
        ));
    }
    let mut doc: toml::Table = toml::from_str(text).map_err(|e| err(0, e.to_string()))?;
    doc.remove("sweep");
    let build = |values: &[(usize, &toml::Value)]| -> Result<S> {
        let mut d = doc.clone();
        for (k, v) in values {
            set_path(&mut d, &keys[*k].name, (*v).clone());
        }
        let t = toml::to_string(&d).map_err(|e| Error::toml("sweep point", e))?;
        parse(path, &t)
    };
    let mut points = Vec::with_capacity(combos.len());
    for (p, c) in combos.iter().enumerate() {
        let values: Vec<toml::Value> = c.iter().zip(&lists).map(|(&i, l)| l[i].clone()).collect();
        let indexed: Vec<(usize, &toml::Value)> = values.iter().enumerate().collect();
        match build(&indexed) {
            Ok(spec) => points.push(SweepPoint { values, spec }),
            Err(Error::Input { message, .. }) => {
                // locate at the first key that fails alone; else at the first
                let k = (0..keys.len())
                    .find(|&k| build(&[(k, &values[k])]).is_err())
                    .unwrap_or(0);
                let desc = keys
                    .iter()
                    .zip(&values)
                    .map(|(k, v)| format!("{} = {}", k.name, value_text(v)))
                    .collect::<Vec<_>>()
                    .join(", ");
                return Err(err(
                    entries[k].1.span().start,
                    format!("sweep point {p} ({desc}): {message}"),
                ));
            }
            Err(e) => return Err(e),
        }
    }
    let lengths = lists.iter().map(Vec::len).collect();
    Ok(Sweep {
        mode,
        keys,
        lengths,
        points,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::campaign::spec::CampaignSpec;

    const BASE: &str = r#"
[campaign]
name = "s"
runs = 4
seed = 7
duration_s = 2.0
policies = ["paper", "none"]
"#;

    fn parse(sweep: &str) -> Result<CampaignSpec> {
        CampaignSpec::parse(Path::new("s.toml"), &format!("{BASE}\n[sweep]\n{sweep}"))
    }

    #[test]
    fn grid_is_the_product_first_key_slowest() {
        let s = parse("\"fdi.r1\" = [0.5, 1, 2]\n\"fdi.debounce\" = [1, 3]\n").unwrap();
        let sw = s.sweep.as_ref().unwrap();
        assert_eq!(sw.mode, SweepMode::Grid);
        assert_eq!(sw.points.len(), 6);
        let got: Vec<(f64, u32)> = sw
            .points
            .iter()
            .map(|p| (p.spec.thresholds.r1, p.spec.thresholds.debounce))
            .collect();
        assert_eq!(
            got,
            [(0.5, 1), (0.5, 3), (1.0, 1), (1.0, 3), (2.0, 1), (2.0, 3)]
        );
        assert_eq!(sw.columns(), ["point", "fdi.r1", "fdi.debounce"]);
        assert_eq!(sw.record(3), ["3", "1", "3"]);
    }

    #[test]
    fn keys_keep_the_written_order() {
        let s = parse(
            "\"fdi.r2\" = [0.5, 1]\n\"fdi.debounce\" = [1, 2]\n\"campaign.duration_s\" = [2, 3]\n",
        )
        .unwrap();
        let names: Vec<&str> = s
            .sweep
            .as_ref()
            .unwrap()
            .keys
            .iter()
            .map(|k| k.name.as_str())
            .collect();
        assert_eq!(names, ["fdi.r2", "fdi.debounce", "campaign.duration_s"]);
        assert_eq!(s.sweep.as_ref().unwrap().points.len(), 8);
    }

    #[test]
    fn zip_pairs_the_lists() {
        let s = parse(
            "mode = \"zip\"\n\"fdi.r1\" = [0.5, 1]\n\"noise.current_std_a\" = [0.01, 0.02]\n",
        )
        .unwrap();
        let sw = s.sweep.as_ref().unwrap();
        assert_eq!(sw.points.len(), 2);
        assert_eq!(sw.points[1].spec.thresholds.r1, 1.0);
        assert_eq!(sw.points[1].spec.noise.current_std_a, 0.02);
        assert!(parse("mode = \"zip\"\n\"fdi.r1\" = [0.5, 1]\n\"fdi.r2\" = [1]\n").is_err());
    }

    #[test]
    fn pairs_and_model_keys() {
        let s = parse("\"vehicle.mass\" = [300, 400]\n\"platoon.k_s\" = [1.5]\n").unwrap();
        let sw = s.sweep.as_ref().unwrap();
        assert_eq!(sw.points[1].spec.params.vehicle.mass, 400.0);
        assert_eq!(sw.keys[0].kind, KeyKind::Float);
        assert_eq!(key_kind("platoon.vehicles"), Ok(KeyKind::Int));
        assert_eq!(key_kind("faults.magnitude.U_m"), Ok(KeyKind::FloatPair));
        for bad in [
            "campaign.runs",
            "campaign.seed",
            "campaign.policies",
            "campaign.name",
            "fdi.r3",
            "vehicle.nope",
            "faults.magnitude.X",
            "lead.profile",
            "nothing",
        ] {
            assert!(key_kind(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_point_that_does_not_validate_is_located_at_its_list() {
        let e = parse("\"fdi.r2\" = [1.0]\n\"fdi.r1\" = [0.5, -1.0]\n").unwrap_err();
        let Error::Input {
            line,
            column,
            message,
            ..
        } = e
        else {
            panic!("{e:?}")
        };
        assert_eq!((line, column), (11, 12), "{message}");
        assert!(
            message.starts_with("sweep point 1 (fdi.r2 = 1, fdi.r1 = -1)"),
            "{message}"
        );
        assert!(message.contains("fdi.r1 must be a positive"), "{message}");
    }

    #[test]
    fn points_share_the_identity_of_the_file() {
        let mut s = parse("\"fdi.r1\" = [0.5, 1]\n").unwrap();
        s.runs = 9;
        s.seed = 3;
        for p in s.point_specs() {
            assert_eq!(
                (p.runs, p.seed, &p.name, &p.sha256),
                (9, 3, &s.name, &s.sha256)
            );
            assert!(p.sweep.is_none());
        }
    }

    const FAULTS: &str = r#"
[faults]
per_platoon = [1, 2]
onset_s = [1.0, 1.5]

[faults.components]
U_m = 1.0
k = 1.0

[faults.magnitude]
U_m = [0.3, 0.8]
k = [0.2, 0.6]
"#;

    fn draws(sweep: &str) -> Vec<Vec<crate::engine::RunDraw>> {
        let s = CampaignSpec::parse(
            Path::new("s.toml"),
            &format!("{BASE}{FAULTS}\n[sweep]\n{sweep}"),
        )
        .unwrap();
        s.point_specs()
            .iter()
            .map(|p| {
                (0..64)
                    .map(|r| super::super::sampling::draw_run(p, r))
                    .collect()
            })
            .collect()
    }

    /// Where the fault lands and what it is, without the swept parameter.
    fn shape(d: &crate::engine::RunDraw) -> Vec<(usize, usize, Component, String)> {
        d.faults
            .iter()
            .map(|f| (f.vehicle, f.wheel, f.component, format!("{:?}", f.profile)))
            .collect()
    }

    #[test]
    fn threshold_points_draw_the_same_runs() {
        let d = draws("\"fdi.r1\" = [0.5, 2.0]\n\"mission.min_progress\" = [0.5, 0.7]\n");
        for p in 1..d.len() {
            assert_eq!(d[p], d[0], "point {p}");
        }
    }

    #[test]
    fn magnitude_and_onset_points_map_the_same_uniforms() {
        let d = draws("\"faults.magnitude.U_m\" = [[0.3, 0.8], [0.1, 0.2]]\n");
        let mut u_m = 0;
        for (a, b) in d[0].iter().zip(&d[1]) {
            assert_eq!(shape(a), shape(b));
            assert_eq!(a.plant, b.plant);
            for (f, g) in a.faults.iter().zip(&b.faults) {
                assert_eq!(f.onset_s, g.onset_s);
                if f.component == Component::Um {
                    u_m += 1;
                    let (ua, ub) = ((f.magnitude - 0.3) / 0.5, (g.magnitude - 0.1) / 0.1);
                    assert!((ua - ub).abs() < 1e-9, "{ua} vs {ub}");
                } else {
                    assert_eq!(f.magnitude, g.magnitude);
                }
            }
        }
        assert!(u_m > 10, "{u_m} U_m faults");
        let d = draws("\"faults.onset_s\" = [[1.0, 1.5], [0.5, 0.6]]\n");
        for (a, b) in d[0].iter().zip(&d[1]) {
            assert_eq!(shape(a), shape(b));
            for (f, g) in a.faults.iter().zip(&b.faults) {
                assert_eq!(f.magnitude, g.magnitude);
                let (ua, ub) = ((f.onset_s - 1.0) / 0.5, (g.onset_s - 0.5) / 0.1);
                assert!((ua - ub).abs() < 1e-9, "{ua} vs {ub}");
            }
        }
    }
}
