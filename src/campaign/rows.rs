//! The `runs.csv` and `faults.csv` formats, both ways: their columns, the
//! records written for a run's rows and draws, and the parser that reads a
//! pair of them back (a chunk's, to resume, or a shard's, to merge) with
//! order and completeness checked. Nothing else knows a column's position.

use super::metrics::{case_labels, RunMetrics};
use crate::engine::RunDraw;
use crate::faults::{Component, Fault, Profile, SensorMode};
use crate::mission::Outcome;
use crate::reconfig::{Policy, ReconfigurationPolicy};
use crate::report::{csv_number, OutputDir};
use crate::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

fn bad(msg: String) -> Error {
    Error::Usage(msg)
}

/// The columns of `runs.csv`: one row per (run, policy).
pub const RUNS_COLUMNS: [&str; 16] = [
    "run",
    "policy",
    "outcome",
    "collision",
    "lane_departure",
    "progress_ratio",
    "vehicles_removed",
    "faults_injected",
    "faults_detected",
    "first_detection_delay_s",
    "false_alarm",
    "wheels_freed",
    "cases",
    "min_gap_m",
    "max_abs_y_m",
    "fault_delays_s",
];

/// The columns of `faults.csv`: one row per injected fault.
pub const FAULTS_COLUMNS: [&str; 11] = [
    "run",
    "vehicle",
    "wheel",
    "component",
    "profile",
    "magnitude",
    "onset_s",
    "sensor_mode",
    "ramp_s",
    "period_s",
    "duty",
];

/// A `runs.csv` record of one row.
pub fn runs_record(r: &RunMetrics) -> [String; 16] {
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
    ]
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
    Error::Other(format!("writing CSV: {e}"))
}

/// A CSV file's bytes: `header`, then `records`.
pub(crate) fn csv_bytes<const N: usize>(
    header: [&str; N],
    records: impl Iterator<Item = [String; N]>,
) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header).map_err(csv_err)?;
    for r in records {
        w.write_record(r).map_err(csv_err)?;
    }
    w.into_inner()
        .map_err(|e| Error::Other(format!("CSV: {e}")))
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
    let outcome = match &r[2] {
        "nominal" => Outcome::Nominal,
        "degraded" => Outcome::Degraded,
        "failed" => Outcome::Failed,
        "diverged" => Outcome::Diverged,
        _ => return Err(err("outcome")),
    };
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
        fault_delays: if r[15].is_empty() && u(7, "faults_injected")? == 0 {
            Vec::new()
        } else {
            r[15]
                .split(';')
                .map(|s| {
                    if s.is_empty() {
                        Ok(None)
                    } else {
                        s.parse().map(Some).map_err(|_| err("fault_delays_s"))
                    }
                })
                .collect::<Result<_>>()?
        },
    })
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

/// Parses the rows of runs `range` from a `runs.csv` / `faults.csv` pair
/// (a shard's files or a chunk's), checking order and completeness.
pub(crate) fn parse_runs(
    rp: &Path,
    fp: &Path,
    range: (u64, u64),
    policies: &[Policy],
) -> Result<Vec<(RunDraw, Vec<RunMetrics>)>> {
    let rows = read_csv(rp, &RUNS_COLUMNS)?;
    let faults = read_csv(fp, &FAULTS_COLUMNS)?;
    let per_run = policies.len();
    let expected = (range.1 - range.0) as usize * per_run;
    if rows.len() != expected {
        return Err(bad(format!(
            "{}: {} rows, expected {expected}: incomplete",
            rp.display(),
            rows.len()
        )));
    }
    let mut out = Vec::with_capacity((range.1 - range.0) as usize);
    let mut fk = 0;
    for (chunk_idx, chunk) in rows.chunks(per_run).enumerate() {
        let run = range.0 + chunk_idx as u64;
        let metrics: Vec<RunMetrics> = chunk
            .iter()
            .enumerate()
            .map(|(i, r)| parse_row(rp, 2 + chunk_idx * per_run + i, r))
            .collect::<Result<_>>()?;
        for (m, p) in metrics.iter().zip(policies) {
            if m.run != run || m.policy != *p {
                return Err(bad(format!(
                    "{}: rows out of order at run {run}",
                    rp.display()
                )));
            }
        }
        let mut draw = RunDraw {
            run,
            plant: Vec::new(),
            faults: Vec::new(),
        };
        while fk < faults.len() {
            let (r, f) = parse_fault(fp, fk + 2, &faults[fk])?;
            if r != run {
                break;
            }
            draw.faults.push(f);
            fk += 1;
        }
        out.push((draw, metrics));
    }
    if fk != faults.len() {
        return Err(bad(format!(
            "{}: faults of runs outside its range",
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
    let p = out.path(name);
    let f =
        std::fs::File::create(&p).map_err(|e| Error::io(format!("creating {}", p.display()), e))?;
    let mut w = std::io::BufWriter::with_capacity(1 << 20, f);
    let mut h = csv::Writer::from_writer(Vec::new());
    h.write_record(header)
        .map_err(|e| Error::Other(e.to_string()))?;
    w.write_all(&h.into_inner().map_err(|e| Error::Other(e.to_string()))?)
        .map_err(|e| Error::io(name, e))?;
    for part in parts {
        append_body(&mut w, part)?;
    }
    let f = w
        .into_inner()
        .map_err(|e| Error::Other(format!("{name}: {e}")))?;
    f.sync_all().map_err(|e| Error::io(name, e))
}

/// The `runs.csv` record of (`run`, `policy`) in `path`, as written (the
/// fields' text), or `None` when the file has no such row. Streams the file.
pub fn stored_row(path: &Path, run: u64, policy: Policy) -> Result<Option<Vec<String>>> {
    let mut rdr =
        csv::Reader::from_path(path).map_err(|e| bad(format!("{}: {e}", path.display())))?;
    let h: Vec<String> = rdr
        .headers()
        .map_err(|e| bad(format!("{}: {e}", path.display())))?
        .iter()
        .map(String::from)
        .collect();
    if h != RUNS_COLUMNS {
        return Err(bad(format!("{}: unexpected columns {h:?}", path.display())));
    }
    let (run_s, pol) = (run.to_string(), policy.name());
    for r in rdr.records() {
        let r = r.map_err(|e| Error::Input {
            path: path.to_path_buf(),
            line: e.position().map(|p| p.line() as usize).unwrap_or(0),
            column: 1,
            message: e.to_string(),
        })?;
        if &r[0] == run_s.as_str() && &r[1] == pol {
            return Ok(Some(r.iter().map(String::from).collect()));
        }
    }
    Ok(None)
}
