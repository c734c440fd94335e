//! The threshold ROC of a campaign (`[fdi] roc`): the shadow diagnosers'
//! declaration times (`LaneMetrics::roc_declared_t`) turned into per-level
//! rows (`roc.runs.csv`, which merge and resume read back) and reduced,
//! per policy, level and FSM component, to `roc.csv` and `summary.json`'s
//! `roc` block.
//!
//! A level's figures are the acting diagnoser's, computed by the same code
//! ([`run_metrics`], [`Aggregator`]) with the level's declaration times in
//! place of the acting ones: at scale 1 (whose shadow declarations are the
//! acting ones, bit for bit) they are the figures of `summary.json`.

use super::metrics::{run_metrics, RunMetrics};
use super::rows::read_csv;
use super::spec::RocSpec;
use super::stats::Proportion;
use super::summary::{Aggregator, Detection, PolicySummary};
use crate::engine::{LaneMetrics, RunDraw};
use crate::fdi::Thresholds;
use crate::mission::{Geometry, MissionCriteria};
use crate::reconfig::{Policy, ReconfigurationPolicy};
use crate::store::csv_number;
use crate::{Error, Result};
use serde::Serialize;
use std::path::Path;

/// The per-level rows' file.
pub const ROC_RUNS_FILE: &str = "roc.runs.csv";

/// The columns of `roc.runs.csv`: one row per (run, policy, level), the
/// detection fields of `runs.csv` at that level.
pub const ROC_RUNS_COLUMNS: [&str; 7] = [
    "run",
    "policy",
    "level",
    "faults_detected",
    "first_detection_delay_s",
    "false_alarm",
    "fault_delays_s",
];

/// The columns of `roc.csv`: one row per (policy, level, component), the
/// component `all` first.
pub const ROC_COLUMNS: [&str; 19] = [
    "policy",
    "level",
    "scale",
    "r1_threshold",
    "r2_threshold",
    "component",
    "runs",
    "faults",
    "detected",
    "detection_rate",
    "detection_ci_low",
    "detection_ci_high",
    "false_alarm_runs",
    "false_alarm_rate",
    "false_alarm_ci_low",
    "false_alarm_ci_high",
    "mean_delay_s",
    "p50_delay_s",
    "p95_delay_s",
];

/// The detection fields of one (run, policy) row at one level.
#[derive(Debug, Clone, PartialEq)]
pub struct RocRow {
    pub run: u64,
    pub policy: Policy,
    pub level: usize,
    pub faults_detected: u32,
    pub first_detection_delay_s: Option<f64>,
    pub false_alarm: bool,
    pub fault_delays: Vec<Option<f64>>,
}

impl RocRow {
    fn of(level: usize, m: &RunMetrics) -> RocRow {
        RocRow {
            run: m.run,
            policy: m.policy,
            level,
            faults_detected: m.faults_detected,
            first_detection_delay_s: m.first_detection_delay_s,
            false_alarm: m.false_alarm,
            fault_delays: m.fault_delays.clone(),
        }
    }

    /// The acting row `acting` with this level's detection fields.
    pub fn substitute(&self, acting: &RunMetrics) -> RunMetrics {
        RunMetrics {
            faults_detected: self.faults_detected,
            first_detection_delay_s: self.first_detection_delay_s,
            false_alarm: self.false_alarm,
            fault_delays: self.fault_delays.clone(),
            ..acting.clone()
        }
    }
}

/// The rows of one lane at every level: [`run_metrics`] of the lane with
/// each level's declaration times as its own.
pub fn level_rows(
    draw: &RunDraw,
    policy: Policy,
    lane: &LaneMetrics,
    reference: &LaneMetrics,
    criteria: &MissionCriteria,
    geometry: &Geometry,
) -> Vec<RocRow> {
    let mut shadow = LaneMetrics {
        roc_declared_t: Vec::new(),
        ..lane.clone()
    };
    lane.roc_declared_t
        .iter()
        .enumerate()
        .map(|(i, declared)| {
            shadow.declared_t.clone_from(declared);
            RocRow::of(
                i,
                &run_metrics(draw, policy, &shadow, reference, criteria, geometry),
            )
        })
        .collect()
}

/// A `roc.runs.csv` record.
pub fn roc_record(r: &RocRow) -> [String; 7] {
    [
        r.run.to_string(),
        r.policy.name().to_string(),
        r.level.to_string(),
        r.faults_detected.to_string(),
        r.first_detection_delay_s
            .map(csv_number)
            .unwrap_or_default(),
        if r.false_alarm { "1" } else { "0" }.to_string(),
        r.fault_delays
            .iter()
            .map(|d| d.map(csv_number).unwrap_or_default())
            .collect::<Vec<_>>()
            .join(";"),
    ]
}

/// Parses the `roc.runs.csv` rows of runs `range` (a chunk's or a shard's
/// file): per run, its rows policy by policy, level by level, checked
/// against `rows` (the same runs' `runs.csv` rows, for the fault counts).
pub(crate) fn parse_roc_runs(
    path: &Path,
    range: (u64, u64),
    policies: &[Policy],
    levels: usize,
    faults_per_run: &[usize],
) -> Result<Vec<Vec<RocRow>>> {
    let recs = read_csv(path, &ROC_RUNS_COLUMNS)?;
    let per_run = policies.len() * levels;
    let runs = (range.1 - range.0) as usize;
    if recs.len() != runs * per_run {
        return Err(Error::Usage(format!(
            "{}: {} rows, expected {} ({runs} runs x {} policies x {levels} levels): incomplete",
            path.display(),
            recs.len(),
            runs * per_run,
            policies.len()
        )));
    }
    let mut out = Vec::with_capacity(runs);
    for (k, chunk) in recs.chunks(per_run).enumerate() {
        let run = range.0 + k as u64;
        let mut rows = Vec::with_capacity(per_run);
        for (i, r) in chunk.iter().enumerate() {
            let line = 2 + k * per_run + i;
            let err = |what: &str| Error::Input {
                path: path.to_path_buf(),
                line,
                column: 1 + ROC_RUNS_COLUMNS
                    .iter()
                    .position(|c| *c == what)
                    .unwrap_or(0),
                message: format!("bad {what}"),
            };
            let (p, level) = (policies[i / levels], i % levels);
            if r[0].parse::<u64>().ok() != Some(run)
                || Policy::from_name(&r[1]) != Some(p)
                || r[2].parse::<usize>().ok() != Some(level)
            {
                return Err(Error::Usage(format!(
                    "{}:{line}: rows out of order: expected run {run}, policy {}, level {level}",
                    path.display(),
                    p.name()
                )));
            }
            let delay = if r[4].is_empty() {
                None
            } else {
                Some(
                    r[4].parse::<f64>()
                        .map_err(|_| err("first_detection_delay_s"))?,
                )
            };
            let nf = faults_per_run[k];
            let fault_delays =
                super::rows::parse_fault_delays(&r[6], nf).ok_or_else(|| err("fault_delays_s"))?;
            if fault_delays.len() != nf {
                return Err(err("fault_delays_s"));
            }
            rows.push(RocRow {
                run,
                policy: p,
                level,
                faults_detected: r[3].parse().map_err(|_| err("faults_detected"))?,
                first_detection_delay_s: delay,
                false_alarm: match &r[5] {
                    "1" => true,
                    "0" => false,
                    _ => return Err(err("false_alarm")),
                },
                fault_delays,
            });
        }
        out.push(rows);
    }
    Ok(out)
}

/// Collects the per-level rows, run by run: one [`Aggregator`] per level.
#[derive(Debug, Clone)]
pub struct RocAggregator {
    roc: RocSpec,
    thresholds: Thresholds,
    levels: Vec<Aggregator>,
}

impl RocAggregator {
    pub fn new(spec: &super::CampaignSpec, roc: &RocSpec) -> Self {
        RocAggregator {
            roc: roc.clone(),
            thresholds: spec.thresholds,
            levels: vec![Aggregator::new(spec); roc.scales.len()],
        }
    }

    /// Adds one run: `acting[k]` is the row of the campaign's `k`-th
    /// policy, `rows` that run's [`RocRow`]s, policy by policy, level by level.
    pub fn add_run(&mut self, draw: &RunDraw, acting: &[RunMetrics], rows: &[RocRow]) {
        let levels = self.levels.len();
        for (i, agg) in self.levels.iter_mut().enumerate() {
            let at_level: Vec<RunMetrics> = acting
                .iter()
                .enumerate()
                .map(|(k, a)| rows[k * levels + i].substitute(a))
                .collect();
            agg.add_run(draw, &at_level);
        }
    }

    pub fn finish(self) -> Roc {
        let (t1, t2) = (self.thresholds.r1, self.thresholds.r2);
        let scales = self.roc.scales.clone();
        let per_level: Vec<Vec<(Policy, PolicySummary)>> =
            self.levels.into_iter().map(Aggregator::finish).collect();
        let policies = per_level
            .first()
            .map(|l| l.iter().map(|(p, _)| *p).collect::<Vec<_>>())
            .unwrap_or_default();
        let policies = policies
            .iter()
            .enumerate()
            .map(|(k, &p)| RocPolicy {
                policy: p.name(),
                levels: per_level
                    .iter()
                    .zip(&scales)
                    .enumerate()
                    .map(|(i, (lv, &s))| {
                        let ps = &lv[k].1;
                        RocLevel {
                            level: i,
                            scale: s,
                            r1_threshold: t1 * s,
                            r2_threshold: t2 * s,
                            runs: ps.runs,
                            detection: ps.detection.clone(),
                            false_alarm: ps.false_alarm,
                            coverage: ps
                                .coverage
                                .iter()
                                .filter(|(_, d)| d.injected > 0)
                                .map(|(c, d)| (*c, d.clone()))
                                .collect(),
                        }
                    })
                    .collect(),
            })
            .collect();
        Roc {
            levels: self.roc.levels,
            from: self.roc.from,
            to: self.roc.to,
            unit_level: self.roc.unit_level(),
            policies,
        }
    }
}

/// `summary.json`'s `roc` block and the content of `roc.csv`.
#[derive(Debug, Clone, Serialize)]
pub struct Roc {
    /// As asked for (`[fdi] roc`); the scales are `levels` or `levels + 1`
    /// (scale 1 inserted).
    pub levels: usize,
    pub from: f64,
    pub to: f64,
    /// The level at scale 1 (the acting thresholds).
    pub unit_level: usize,
    pub policies: Vec<RocPolicy>,
}

#[derive(Debug, Clone, Serialize)]
pub struct RocPolicy {
    pub policy: &'static str,
    pub levels: Vec<RocLevel>,
}

#[derive(Debug, Clone, Serialize)]
pub struct RocLevel {
    pub level: usize,
    pub scale: f64,
    pub r1_threshold: f64,
    pub r2_threshold: f64,
    /// Runs of the policy (diverged ones included; the rates leave them out).
    pub runs: u64,
    /// Over every injected fault (as `summary.json`'s `detection`).
    pub detection: Detection,
    /// Runs with a declaration on a wheel no fault acted on, of the valid runs.
    pub false_alarm: Proportion,
    /// Per injected FSM component.
    pub coverage: std::collections::BTreeMap<&'static str, Detection>,
}

impl Roc {
    /// The `roc.csv` records: per policy and level, the `all` row, then one
    /// per injected component (false alarms are per run: the same in each).
    pub fn records(&self) -> Vec<[String; 19]> {
        let mut out = Vec::new();
        for p in &self.policies {
            for l in &p.levels {
                let comps = std::iter::once(("all", &l.detection))
                    .chain(l.coverage.iter().map(|(c, d)| (*c, d)));
                for (c, d) in comps {
                    let fa = &l.false_alarm;
                    out.push([
                        p.policy.to_string(),
                        l.level.to_string(),
                        csv_number(l.scale),
                        csv_number(l.r1_threshold),
                        csv_number(l.r2_threshold),
                        c.to_string(),
                        l.runs.to_string(),
                        d.injected.to_string(),
                        d.detected.to_string(),
                        csv_number(d.rate),
                        csv_number(d.ci_low),
                        csv_number(d.ci_high),
                        fa.k.to_string(),
                        csv_number(fa.rate),
                        csv_number(fa.ci_low),
                        csv_number(fa.ci_high),
                        csv_number(d.mean_delay_s),
                        csv_number(d.p50_delay_s),
                        csv_number(d.p95_delay_s),
                    ]);
                }
            }
        }
        out
    }
}
