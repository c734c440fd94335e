//! The `runs.csv` and `faults.csv` formats, both ways: their columns, the
//! records written for a run's rows and draws, and the parser that reads a
//! pair of them back (a chunk's, to resume, or a shard's, to merge) with
//! order and completeness checked. Nothing else knows a column's position.

use super::columns::{col, names};
pub use super::columns::{ColType, Column};
use super::metrics::{case_labels, parse_twin_failure, twin_failure_labels, RunMetrics};
use crate::engine::RunDraw;
use crate::faults::{Component, Fault, Profile, SensorMode};
use crate::mission::{Margins, Outcome, StringMetrics};
use crate::reconfig::{Policy, ReconfigurationPolicy};
use crate::store::{csv_number, OutputDir};
use crate::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

fn bad(msg: String) -> Error {
    Error::Usage(msg)
}

/// The columns of `runs.csv` and `runs.parquet`: one row per (run, policy).
/// A new column is one line here (and its cell in [`runs_record`]).
pub const RUNS_SCHEMA: [Column; RUNS_WIDTH] = {
    use ColType::*;
    [
        col("run", U64, "index"),
        col("policy", Str, "name"),
        col("outcome", Str, "class"),
        col("collision", Bool, "1/0"),
        col("lane_departure", Bool, "1/0"),
        col("progress_ratio", F64, "-"),
        col("vehicles_removed", U32, "count"),
        col("faults_injected", U32, "count"),
        col("faults_detected", U32, "count"),
        col("first_detection_delay_s", F64, "s"),
        col("false_alarm", Bool, "1/0"),
        col("wheels_freed", U32, "count"),
        col("cases", Str, "labels"),
        col("min_gap_m", F64, "m"),
        col("max_abs_y_m", F64, "m"),
        col(
            "fault_delays_s",
            F64List {
                len: "faults_injected",
            },
            "s",
        ),
        col("twin_outcome", Str, "class"),
        col("twin_failure", Str, "labels"),
        col("collision_margin_m", F64, "m"),
        col("lane_margin_m", F64, "m"),
        col("progress_margin", F64, "-"),
        col("vehicles", U32, "count"),
        col("max_spacing_error_m", F64, "m"),
        col("spacing_amplification", F64, "-"),
        col("min_ttc_s", F64, "s"),
        col("speed_undershoot_m_s", F64, "m/s"),
        col("speed_overshoot_m_s", F64, "m/s"),
        col("spacing_errors_m", F64List { len: "vehicles" }, "m"),
    ]
};

/// The number of columns of `runs.csv` (without a sweep's `point`).
pub const RUNS_WIDTH: usize = 28;

/// The columns of `faults.csv` and `faults.parquet`: one row per injected
/// fault. A new column is one line here (and its cell in [`fault_records`]).
pub const FAULTS_SCHEMA: [Column; 11] = {
    use ColType::*;
    [
        col("run", U64, "index"),
        col("vehicle", U32, "number"),
        col("wheel", U32, "number"),
        col("component", Str, "name"),
        col("profile", Str, "name"),
        col("magnitude", F64, "see docs/interface.md"),
        col("onset_s", F64, "s"),
        col("sensor_mode", Str, "name"),
        col("ramp_s", F64, "s"),
        col("period_s", F64, "s"),
        col("duty", F64, "-"),
    ]
};

/// The column names of `runs.csv`, from [`RUNS_SCHEMA`].
pub const RUNS_COLUMNS: [&str; RUNS_WIDTH] = names(RUNS_SCHEMA);

/// The column names of `faults.csv`, from [`FAULTS_SCHEMA`].
pub const FAULTS_COLUMNS: [&str; 11] = names(FAULTS_SCHEMA);

/// Which row files a campaign output holds: `runs.csv` and `faults.csv`,
/// `runs.parquet` and `faults.parquet`, or both pairs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Format {
    #[default]
    Csv,
    Parquet,
    Both,
}

impl Format {
    pub const ALL: [Format; 3] = [Format::Csv, Format::Parquet, Format::Both];

    /// `csv`, `parquet` or `both`, as `--format` takes it.
    pub fn name(self) -> &'static str {
        match self {
            Format::Csv => "csv",
            Format::Parquet => "parquet",
            Format::Both => "both",
        }
    }

    pub fn from_name(s: &str) -> Option<Format> {
        Format::ALL.into_iter().find(|f| f.name() == s)
    }

    /// Writes (or holds) `runs.csv` and `faults.csv`.
    pub fn csv(self) -> bool {
        matches!(self, Format::Csv | Format::Both)
    }

    /// Writes (or holds) `runs.parquet` and `faults.parquet`.
    pub fn parquet(self) -> bool {
        matches!(self, Format::Parquet | Format::Both)
    }

    /// The format of a folder that holds the CSV pair (`csv`) and/or the
    /// Parquet pair (`parquet`); `None` when it holds neither.
    pub fn of(csv: bool, parquet: bool) -> Option<Format> {
        match (csv, parquet) {
            (true, true) => Some(Format::Both),
            (true, false) => Some(Format::Csv),
            (false, true) => Some(Format::Parquet),
            (false, false) => None,
        }
    }

    /// The union of two formats.
    pub fn union(self, o: Format) -> Format {
        Format::of(self.csv() || o.csv(), self.parquet() || o.parquet()).unwrap_or_default()
    }

    /// The file names of this format's runs table and faults table that a
    /// reader takes: the CSVs when present.
    pub fn sources(self) -> (&'static str, &'static str) {
        if self.csv() {
            ("runs.csv", "faults.csv")
        } else {
            ("runs.parquet", "faults.parquet")
        }
    }
}

/// Whether this build writes and reads Parquet (the `parquet` feature).
pub const PARQUET_BUILT: bool = cfg!(feature = "parquet");

/// `--format parquet|both` in a build without the `parquet` feature.
pub fn require_format(f: Format) -> Result<()> {
    if f.parquet() && !PARQUET_BUILT {
        return Err(bad(format!(
            "--format {}: this platoon was built without the `parquet` feature",
            f.name()
        )));
    }
    Ok(())
}

/// A `runs.csv` record of one row.
pub fn runs_record(r: &RunMetrics) -> [String; RUNS_WIDTH] {
    let b = |x: bool| if x { "1".to_string() } else { "0".to_string() };
    [
        r.run.to_string(),
        r.policy.name().to_string(),
        r.outcome.name().to_string(),
        b(r.collision),
        b(r.lane_departure),
        csv_number(r.progress_ratio),
        r.vehicles_removed.to_string(),
        r.faults_injected.to_string(),
        r.faults_detected.to_string(),
        r.first_detection_delay_s
            .map(csv_number)
            .unwrap_or_default(),
        b(r.false_alarm),
        r.wheels_freed.to_string(),
        case_labels(r.cases),
        csv_number(r.min_gap_m),
        csv_number(r.max_abs_y_m),
        r.fault_delays
            .iter()
            .map(|d| d.map(csv_number).unwrap_or_default())
            .collect::<Vec<_>>()
            .join(";"),
        r.twin_outcome.name().to_string(),
        twin_failure_labels(r.twin_failure),
        csv_number(r.margins.collision_m),
        csv_number(r.margins.lane_m),
        csv_number(r.margins.progress),
        r.spacing_errors_m.len().to_string(),
        csv_number(r.string.max_spacing_error_m),
        csv_number(r.string.amplification),
        csv_number(r.string.min_ttc_s),
        csv_number(r.string.undershoot_m_s),
        csv_number(r.string.overshoot_m_s),
        r.spacing_errors_m
            .iter()
            .map(|&e| csv_number(e))
            .collect::<Vec<_>>()
            .join(";"),
    ]
}

/// One final-stage row of a `[rare]` campaign (`rare_runs.csv`).
#[derive(Debug, Clone, PartialEq)]
pub struct RareRow {
    pub run: u64,
    pub policy: Policy,
    pub hit: bool,
    pub weight: f64,
    pub outcome: Outcome,
    pub margins: Margins,
}

/// The file of a `[rare]` campaign's final-stage rows.
pub const RARE_RUNS_FILE: &str = "rare_runs.csv";

/// The columns of `rare_runs.csv`: one row per final-stage run and policy
/// (docs/interface.md).
pub const RARE_RUNS_COLUMNS: [&str; 9] = [
    "run",
    "policy",
    "event",
    "weight",
    "outcome",
    "collision_margin_m",
    "lane_margin_m",
    "progress_margin",
    "faults",
];

/// A run's faults in one cell: `vehicle.wheel:component:magnitude:onset_s`
/// (1-based), joined by `;`.
pub fn faults_cell(faults: &[Fault]) -> String {
    faults
        .iter()
        .map(|f| {
            format!(
                "{}.{}:{}:{}:{}",
                f.vehicle + 1,
                f.wheel + 1,
                f.component.name(),
                csv_number(f.magnitude),
                csv_number(f.onset_s)
            )
        })
        .collect::<Vec<_>>()
        .join(";")
}

/// A `rare_runs.csv` record: the row, and its run's faults
/// ([`faults_cell`]).
pub fn rare_record(r: &RareRow, faults: &[Fault]) -> [String; 9] {
    let faults = faults_cell(faults);
    [
        r.run.to_string(),
        r.policy.name().to_string(),
        if r.hit { "1" } else { "0" }.to_string(),
        csv_number(r.weight),
        r.outcome.name().to_string(),
        csv_number(r.margins.collision_m),
        csv_number(r.margins.lane_m),
        csv_number(r.margins.progress),
        faults,
    ]
}

/// The rows of a `[rare]` chunk file (`rare_runs.csv`'s records, no
/// header) of the runs `start..start + n`, run by run in `policies`' order;
/// anything else (a short or reordered chunk, a bad field) is an error at
/// its line.
pub fn parse_rare_chunk(
    path: &Path,
    start: u64,
    n: u64,
    policies: &[Policy],
) -> Result<Vec<RareRow>> {
    parse_rare_records(path, false, start, n, policies)
}

/// The rows of a `rare_runs.csv` (its header checked) of the runs
/// `start..start + n`, as [`parse_rare_chunk`] reads a chunk.
pub fn parse_rare_runs(
    path: &Path,
    start: u64,
    n: u64,
    policies: &[Policy],
) -> Result<Vec<RareRow>> {
    parse_rare_records(path, true, start, n, policies)
}

fn parse_rare_records(
    path: &Path,
    header: bool,
    start: u64,
    n: u64,
    policies: &[Policy],
) -> Result<Vec<RareRow>> {
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(header)
        .from_path(path)
        .map_err(|e| bad(format!("{}: {e}", path.display())))?;
    if header {
        let h = rdr
            .headers()
            .map_err(|e| bad(format!("{}: {e}", path.display())))?;
        if h.iter().ne(RARE_RUNS_COLUMNS) {
            return Err(Error::Input {
                path: path.to_path_buf(),
                line: 1,
                column: 1,
                message: format!("expected the header {}", RARE_RUNS_COLUMNS.join(",")),
            });
        }
    }
    let mut out = Vec::new();
    for (i, r) in rdr.records().enumerate() {
        let line = i + 1 + usize::from(header);
        let err = |what: String| Error::Input {
            path: path.to_path_buf(),
            line,
            column: 1,
            message: what,
        };
        let r = r.map_err(|e| err(e.to_string()))?;
        if r.len() != RARE_RUNS_COLUMNS.len() {
            return Err(err(format!(
                "{} fields, expected {}",
                r.len(),
                RARE_RUNS_COLUMNS.len()
            )));
        }
        let f = |k: usize| -> Result<f64> {
            match &r[k] {
                "" => Ok(f64::NAN),
                s => s
                    .parse()
                    .map_err(|_| err(format!("bad {}", RARE_RUNS_COLUMNS[k]))),
            }
        };
        let (run, policy) = (
            start + (i / policies.len()) as u64,
            policies[i % policies.len()],
        );
        if r[0] != *run.to_string() || r[1] != *policy.name() {
            return Err(err(format!(
                "expected run {run} under {}: not this campaign's chunk",
                policy.name()
            )));
        }
        let outcome = [
            Outcome::Nominal,
            Outcome::Degraded,
            Outcome::Failed,
            Outcome::Diverged,
        ]
        .into_iter()
        .find(|o| o.name() == &r[4])
        .ok_or_else(|| err("bad outcome".into()))?;
        out.push(RareRow {
            run,
            policy,
            hit: match &r[2] {
                "1" => true,
                "0" => false,
                _ => return Err(err("bad event".into())),
            },
            weight: f(3)?,
            outcome,
            margins: Margins {
                collision_m: f(5)?,
                lane_m: f(6)?,
                progress: f(7)?,
            },
        });
    }
    if out.len() as u64 != n * policies.len() as u64 {
        return Err(bad(format!(
            "{}: {} rows, expected {}: incomplete",
            path.display(),
            out.len(),
            n * policies.len() as u64
        )));
    }
    Ok(out)
}

/// The `faults.csv` records of one run's draws.
pub fn fault_records(d: &RunDraw) -> impl Iterator<Item = [String; 11]> + '_ {
    d.faults.iter().map(move |f| {
        let (ramp, period, duty) = match f.profile {
            Profile::Abrupt => (f64::NAN, f64::NAN, f64::NAN),
            Profile::Incipient { ramp_s } => (ramp_s, f64::NAN, f64::NAN),
            Profile::Intermittent { period_s, duty } => (f64::NAN, period_s, duty),
        };
        [
            d.run.to_string(),
            (f.vehicle + 1).to_string(),
            (f.wheel + 1).to_string(),
            f.component.name().to_string(),
            f.profile.name().to_string(),
            csv_number(f.magnitude),
            csv_number(f.onset_s),
            if f.component.is_sensor() {
                format!("{:?}", f.sensor_mode).to_lowercase()
            } else {
                String::new()
            },
            csv_number(ramp),
            csv_number(period),
            csv_number(duty),
        ]
    })
}

fn csv_err(e: csv::Error) -> Error {
    Error::csv("writing CSV", e)
}

/// A CSV file's bytes: `header`, then `records` of its width.
pub(crate) fn csv_bytes<const N: usize>(
    header: [&str; N],
    records: impl Iterator<Item = [String; N]>,
) -> Result<Vec<u8>> {
    csv_records(&header, records.map(Vec::from))
}

/// The records of a table file of `cols`: a CSV, or a Parquet file (by its
/// `.parquet` extension) read back as the CSV's text.
pub(crate) fn read_table(path: &Path, cols: &[Column]) -> Result<Vec<csv::StringRecord>> {
    if path.extension().is_some_and(|e| e == "parquet") {
        #[cfg(feature = "parquet")]
        return super::parquet::read_records(path, cols);
        #[cfg(not(feature = "parquet"))]
        return Err(bad(format!(
            "{}: this platoon was built without the `parquet` feature",
            path.display()
        )));
    }
    let header: Vec<&str> = cols.iter().map(|c| c.name).collect();
    read_csv(path, &header)
}

pub(crate) fn read_csv(path: &Path, header: &[&str]) -> Result<Vec<csv::StringRecord>> {
    let mut rdr =
        csv::Reader::from_path(path).map_err(|e| bad(format!("{}: {e}", path.display())))?;
    let h: Vec<String> = rdr
        .headers()
        .map_err(|e| bad(format!("{}: {e}", path.display())))?
        .iter()
        .map(String::from)
        .collect();
    if h != header {
        return Err(bad(format!("{}: unexpected columns {h:?}", path.display())));
    }
    rdr.records()
        .map(|r| {
            r.map_err(|e| {
                let line = e.position().map(|p| p.line() as usize).unwrap_or(0);
                Error::Input {
                    path: path.to_path_buf(),
                    line,
                    column: 1,
                    message: e.to_string(),
                }
            })
        })
        .collect()
}

fn parse_row(path: &Path, line: usize, r: &csv::StringRecord) -> Result<RunMetrics> {
    let err = |what: &str| Error::Input {
        path: path.to_path_buf(),
        line,
        column: 1,
        message: format!("bad {what}"),
    };
    let f = |k: usize, what: &str| -> Result<f64> {
        let s = &r[k];
        if s.is_empty() {
            Ok(f64::NAN)
        } else {
            s.parse().map_err(|_| err(what))
        }
    };
    let u = |k: usize, what: &str| -> Result<u64> { r[k].parse().map_err(|_| err(what)) };
    let class = |k: usize, what: &str| match &r[k] {
        "nominal" => Ok(Outcome::Nominal),
        "degraded" => Ok(Outcome::Degraded),
        "failed" => Ok(Outcome::Failed),
        "diverged" => Ok(Outcome::Diverged),
        _ => Err(err(what)),
    };
    let outcome = class(2, "outcome")?;
    let twin_outcome = class(16, "twin_outcome")?;
    if twin_outcome == Outcome::Degraded {
        return Err(err("twin_outcome"));
    }
    let twin_failure = parse_twin_failure(&r[17]).ok_or_else(|| err("twin_failure"))?;
    let cases = r[12]
        .split('+')
        .filter(|s| !s.is_empty())
        .fold(0, |acc, l| acc | crate::engine::LaneMetrics::case_bit(l));
    let delay = f(9, "first_detection_delay_s")?;
    Ok(RunMetrics {
        run: u(0, "run")?,
        policy: Policy::from_name(&r[1]).ok_or_else(|| err("policy"))?,
        outcome,
        collision: &r[3] == "1",
        lane_departure: &r[4] == "1",
        progress_ratio: f(5, "progress_ratio")?,
        vehicles_removed: u(6, "vehicles_removed")? as u32,
        faults_injected: u(7, "faults_injected")? as u32,
        faults_detected: u(8, "faults_detected")? as u32,
        first_detection_delay_s: (!delay.is_nan()).then_some(delay),
        false_alarm: &r[10] == "1",
        wheels_freed: u(11, "wheels_freed")? as u32,
        cases,
        min_gap_m: f(13, "min_gap_m")?,
        max_abs_y_m: f(14, "max_abs_y_m")?,
        fault_delays: parse_fault_delays(&r[15], u(7, "faults_injected")? as usize)
            .ok_or_else(|| err("fault_delays_s"))?,
        twin_outcome,
        twin_failure,
        margins: Margins {
            collision_m: f(18, "collision_margin_m")?,
            lane_m: f(19, "lane_margin_m")?,
            progress: f(20, "progress_margin")?,
        },
        string: StringMetrics {
            max_spacing_error_m: f(22, "max_spacing_error_m")?,
            amplification: f(23, "spacing_amplification")?,
            min_ttc_s: f(24, "min_ttc_s")?,
            undershoot_m_s: f(25, "speed_undershoot_m_s")?,
            overshoot_m_s: f(26, "speed_overshoot_m_s")?,
        },
        spacing_errors_m: parse_f64_list(&r[27], u(21, "vehicles")? as usize)
            .ok_or_else(|| err("spacing_errors_m"))?,
    })
}

/// A `;`-joined list of `n` numbers (an empty cell: none).
fn parse_f64_list(cell: &str, n: usize) -> Option<Vec<f64>> {
    let v: Vec<f64> = if cell.is_empty() {
        Vec::new()
    } else {
        cell.split(';')
            .map(|s| s.parse().ok())
            .collect::<Option<_>>()?
    };
    (v.len() == n).then_some(v)
}

/// A `fault_delays_s` cell of a run with `faults` injected faults: its
/// `;`-joined delays, an empty entry an undetected fault (an empty cell, no
/// fault); `None` where an entry is not a number.
pub(crate) fn parse_fault_delays(cell: &str, faults: usize) -> Option<Vec<Option<f64>>> {
    if cell.is_empty() && faults == 0 {
        return Some(Vec::new());
    }
    cell.split(';')
        .map(|s| {
            if s.is_empty() {
                Some(None)
            } else {
                s.parse().ok().map(Some)
            }
        })
        .collect()
}

fn parse_fault(path: &Path, line: usize, r: &csv::StringRecord) -> Result<(u64, Fault)> {
    let err = |what: &str| Error::Input {
        path: path.to_path_buf(),
        line,
        column: 1,
        message: format!("bad {what}"),
    };
    let num = |k: usize| r[k].parse::<f64>().unwrap_or(f64::NAN);
    let profile = match &r[4] {
        "abrupt" => Profile::Abrupt,
        "incipient" => Profile::Incipient { ramp_s: num(8) },
        "intermittent" => Profile::Intermittent {
            period_s: num(9),
            duty: num(10),
        },
        _ => return Err(err("profile")),
    };
    let sensor_mode = match &r[7] {
        "gain" => SensorMode::Gain,
        "stuck" => SensorMode::Stuck,
        _ => SensorMode::Bias,
    };
    let idx = |k: usize, what: &str| {
        r[k].parse::<usize>()
            .map_err(|_| err(what))
            .map(|x| x.saturating_sub(1))
    };
    Ok((
        r[0].parse().map_err(|_| err("run"))?,
        Fault {
            vehicle: idx(1, "vehicle")?,
            wheel: idx(2, "wheel")?,
            component: Component::from_name(&r[3]).ok_or_else(|| err("component"))?,
            sensor_mode,
            profile,
            magnitude: num(5),
            onset_s: num(6),
        },
    ))
}

/// The columns of `runs.csv` (`points`: the campaign has a `[sweep]`, and
/// the file a leading `point` column).
pub fn runs_columns(sweep: bool) -> Vec<&'static str> {
    with_point(sweep, &RUNS_COLUMNS)
}

/// The columns of `faults.csv` (as [`runs_columns`]).
pub fn faults_columns(sweep: bool) -> Vec<&'static str> {
    with_point(sweep, &FAULTS_COLUMNS)
}

/// The `point` column that leads a sweep's tables.
pub const POINT_COLUMN: Column = col("point", ColType::U32, "index");

/// The columns of `runs.csv` / `runs.parquet` with their types: a sweep's
/// (`sweep`) lead with [`POINT_COLUMN`].
pub fn runs_schema(sweep: bool) -> Vec<Column> {
    sweep
        .then_some(POINT_COLUMN)
        .into_iter()
        .chain(RUNS_SCHEMA)
        .collect()
}

/// The columns of `faults.csv` / `faults.parquet` (as [`runs_schema`]).
pub fn faults_schema(sweep: bool) -> Vec<Column> {
    sweep
        .then_some(POINT_COLUMN)
        .into_iter()
        .chain(FAULTS_SCHEMA)
        .collect()
}

fn with_point(sweep: bool, cols: &[&'static str]) -> Vec<&'static str> {
    sweep
        .then_some("point")
        .into_iter()
        .chain(cols.iter().copied())
        .collect()
}

/// `record` with the point first (`point`: `None` for a plain campaign).
pub fn point_record<const N: usize>(point: Option<usize>, record: [String; N]) -> Vec<String> {
    point
        .map(|p| p.to_string())
        .into_iter()
        .chain(record)
        .collect()
}

/// A CSV file's bytes from records of any length.
pub(crate) fn csv_records(
    header: &[&str],
    records: impl Iterator<Item = Vec<String>>,
) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header).map_err(csv_err)?;
    for r in records {
        w.write_record(r).map_err(csv_err)?;
    }
    w.into_inner().map_err(|e| Error::io("CSV", e.into_error()))
}

/// Parses the rows of runs `range` from a `runs.csv` / `faults.csv` pair
/// (a shard's files or a chunk's), checking order and completeness, for a
/// campaign of `points` sweep points (`None`: a plain
/// campaign, without the `point` column): the rows in (run, point) order,
/// each with its point (0 for a plain campaign).
pub(crate) fn parse_point_runs(
    rp: &Path,
    fp: &Path,
    range: (u64, u64),
    policies: &[Policy],
    points: Option<usize>,
) -> Result<Vec<(usize, RunDraw, Vec<RunMetrics>)>> {
    let sweep = points.is_some();
    let np = points.unwrap_or(1);
    // the point column checked and taken off
    let strip =
        |path: &Path, rows: Vec<csv::StringRecord>| -> Result<Vec<(usize, csv::StringRecord)>> {
            if !sweep {
                return Ok(rows.into_iter().map(|r| (0, r)).collect());
            }
            rows.into_iter()
                .enumerate()
                .map(|(i, r)| {
                    let p = r[0]
                        .parse::<usize>()
                        .ok()
                        .filter(|&p| p < np)
                        .ok_or_else(|| Error::Input {
                            path: path.to_path_buf(),
                            line: i + 2,
                            column: 1,
                            message: format!("bad point (expected 0 to {})", np - 1),
                        })?;
                    Ok((p, r.iter().skip(1).collect()))
                })
                .collect()
        };
    let rows = strip(rp, read_table(rp, &runs_schema(sweep))?)?;
    let faults = strip(fp, read_table(fp, &faults_schema(sweep))?)?;
    let per_run = policies.len();
    let expected = (range.1 - range.0) as usize * per_run * np;
    if rows.len() != expected {
        return Err(bad(format!(
            "{}: {} rows, expected {expected}: incomplete",
            rp.display(),
            rows.len()
        )));
    }
    let mut out = Vec::with_capacity((range.1 - range.0) as usize * np);
    let mut fk = 0;
    for (chunk_idx, chunk) in rows.chunks(per_run).enumerate() {
        let run = range.0 + (chunk_idx / np) as u64;
        let point = chunk_idx % np;
        let metrics: Vec<RunMetrics> = chunk
            .iter()
            .enumerate()
            .map(|(i, (_, r))| parse_row(rp, 2 + chunk_idx * per_run + i, r))
            .collect::<Result<_>>()?;
        for ((m, p), (pt, _)) in metrics.iter().zip(policies).zip(chunk) {
            if m.run != run || m.policy != *p || *pt != point {
                return Err(bad(format!(
                    "{}: rows out of order at run {run}{}",
                    rp.display(),
                    if sweep {
                        format!(", point {point}")
                    } else {
                        String::new()
                    }
                )));
            }
        }
        let mut draw = RunDraw {
            run,
            plant: Vec::new(),
            faults: Vec::new(),
        };
        while fk < faults.len() {
            let (pt, rec) = &faults[fk];
            let (r, f) = parse_fault(fp, fk + 2, rec)?;
            if r != run || *pt != point {
                break;
            }
            draw.faults.push(f);
            fk += 1;
        }
        out.push((point, draw, metrics));
    }
    if fk != faults.len() {
        return Err(bad(format!(
            "{}: faults of runs outside its range, or out of order",
            fp.display()
        )));
    }
    Ok(out)
}

/// Appends `src` without its header line to `dst`.
pub(crate) fn append_body(dst: &mut impl Write, src: &Path) -> Result<()> {
    let bytes =
        std::fs::read(src).map_err(|e| Error::io(format!("reading {}", src.display()), e))?;
    let body = match bytes.iter().position(|&b| b == b'\n') {
        Some(p) => &bytes[p + 1..],
        None => &[][..],
    };
    dst.write_all(body)
        .map_err(|e| Error::io(format!("copying {}", src.display()), e))
}

/// Writes `header` and then the bodies of `parts` into `out`'s `name`, durably.
pub(crate) fn concatenate(
    out: &OutputDir,
    name: &str,
    header: &[&str],
    parts: &[PathBuf],
) -> Result<()> {
    let f = out.create_file(name)?;
    let mut w = std::io::BufWriter::with_capacity(1 << 20, f);
    let mut h = csv::Writer::from_writer(Vec::new());
    h.write_record(header).map_err(|e| Error::csv(name, e))?;
    w.write_all(
        &h.into_inner()
            .map_err(|e| Error::io(name, e.into_error()))?,
    )
    .map_err(|e| Error::io(name, e))?;
    for part in parts {
        if part.extension().is_some_and(|e| e == "parquet") {
            // a Parquet shard's rows, written as the CSV writes them
            let sweep = header.first() == Some(&POINT_COLUMN.name);
            let cols = if header[sweep as usize..] == RUNS_COLUMNS {
                runs_schema(sweep)
            } else {
                faults_schema(sweep)
            };
            let mut cw = csv::Writer::from_writer(&mut w);
            for r in read_table(part, &cols)? {
                cw.write_record(&r).map_err(csv_err)?;
            }
            cw.flush().map_err(|e| Error::io(name, e))?;
        } else {
            append_body(&mut w, part)?;
        }
    }
    let f = w
        .into_inner()
        .map_err(|e| Error::io(name, e.into_error()))?;
    f.sync_all().map_err(|e| Error::io(name, e))
}

/// The `runs.csv` record of (`run`, `policy`) in `path`, as written (the
/// fields' text), or `None` when the file has no such row. Streams the file.
pub fn stored_row(path: &Path, run: u64, policy: Policy) -> Result<Option<Vec<String>>> {
    stored_point_row(path, None, run, policy)
}

/// [`stored_row`] of a sweep's point `point` (`None`: a plain campaign); the
/// fields returned are those of [`RUNS_COLUMNS`], without the point.
pub fn stored_point_row(
    path: &Path,
    point: Option<usize>,
    run: u64,
    policy: Policy,
) -> Result<Option<Vec<String>>> {
    let (run_s, pol) = (run.to_string(), policy.name());
    let (point_s, skip) = (point.map(|p| p.to_string()), point.is_some() as usize);
    let matches = |r: &csv::StringRecord| {
        point_s.as_deref().is_none_or(|p| &r[0] == p)
            && &r[skip] == run_s.as_str()
            && &r[skip + 1] == pol
    };
    if path.extension().is_some_and(|e| e == "parquet") {
        return Ok(read_table(path, &runs_schema(point.is_some()))?
            .into_iter()
            .find(|r| matches(r))
            .map(|r| r.iter().skip(skip).map(String::from).collect()));
    }
    Ok(find_record(path, &runs_columns(point.is_some()), matches)?
        .map(|r| r.iter().skip(skip).map(String::from).collect()))
}

/// The `rare_runs.csv` record of (`run`, `policy`) in `path`, as written,
/// or `None` when the file has no such row (its header checked).
pub fn stored_rare_row(path: &Path, run: u64, policy: Policy) -> Result<Option<Vec<String>>> {
    let (run_s, pol) = (run.to_string(), policy.name());
    let matches = |r: &csv::StringRecord| &r[0] == run_s.as_str() && &r[1] == pol;
    Ok(find_record(path, &RARE_RUNS_COLUMNS, matches)?
        .map(|r| r.iter().map(String::from).collect()))
}

/// The first record of the CSV file `path` that `matches`, streamed, after
/// checking that its header is `columns`.
fn find_record(
    path: &Path,
    columns: &[&str],
    matches: impl Fn(&csv::StringRecord) -> bool,
) -> Result<Option<csv::StringRecord>> {
    let mut rdr =
        csv::Reader::from_path(path).map_err(|e| bad(format!("{}: {e}", path.display())))?;
    let h = rdr
        .headers()
        .map_err(|e| bad(format!("{}: {e}", path.display())))?;
    if h.iter().ne(columns.iter().copied()) {
        let h: Vec<&str> = h.iter().collect();
        return Err(bad(format!("{}: unexpected columns {h:?}", path.display())));
    }
    for r in rdr.records() {
        let r = r.map_err(|e| Error::Input {
            path: path.to_path_buf(),
            line: e.position().map(|p| p.line() as usize).unwrap_or(0),
            column: 1,
            message: e.to_string(),
        })?;
        if matches(&r) {
            return Ok(Some(r));
        }
    }
    Ok(None)
}

/// The campaign's identity as Parquet file metadata (`platoon.KEY`):
/// campaign name, campaign file SHA-256, seed, the campaign's run count,
/// the shard `k/n` and the run range `[start, end)` of the rows.
pub(crate) fn identity(
    spec: &super::CampaignSpec,
    shard: (u64, u64),
    range: (u64, u64),
) -> Vec<(&'static str, String)> {
    vec![
        ("campaign", spec.name.clone()),
        ("campaign_sha256", spec.sha256.clone()),
        ("seed", spec.seed.to_string()),
        ("campaign_runs", spec.runs.to_string()),
        ("shard", format!("{}/{}", shard.0, shard.1)),
        ("run_range", format!("[{}, {}]", range.0, range.1)),
    ]
}

/// Writes `runs.parquet` and `faults.parquet` into `out` from the parts of
/// each table (CSV or Parquet files), streaming, in row groups of 65,536
/// rows, `identity` in each file's metadata; a sweep's (`sweep`) with the
/// point column.
pub(crate) fn write_parquet_pair(
    out: &OutputDir,
    sweep: bool,
    identity: &[(&str, String)],
    run_parts: &[PathBuf],
    fault_parts: &[PathBuf],
) -> Result<()> {
    #[cfg(feature = "parquet")]
    {
        let with_table = |t: &'static str| {
            let mut v = identity.to_vec();
            v.push(("table", t.to_string()));
            v
        };
        super::parquet::write(
            out,
            "runs.parquet",
            &runs_schema(sweep),
            &with_table("runs"),
            run_parts,
        )?;
        super::parquet::write(
            out,
            "faults.parquet",
            &faults_schema(sweep),
            &with_table("faults"),
            fault_parts,
        )
    }
    #[cfg(not(feature = "parquet"))]
    {
        let _ = (out, sweep, identity, run_parts, fault_parts);
        require_format(Format::Parquet)
    }
}
