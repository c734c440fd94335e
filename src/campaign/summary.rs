//! Reduction of run rows to the campaign's statistics (`summary.json`).

use super::metrics::RunMetrics;
use super::stats::{paired, wilson, Distribution, Paired, Proportion, Sample, Z95};
use crate::engine::RunDraw;
use crate::faults::Component;
use crate::mission::Outcome;
use crate::reconfig::Policy;
use serde::Serialize;
use std::collections::BTreeMap;

/// Running totals of one policy.
#[derive(Debug, Clone, Default)]
struct PolicyAcc {
    runs: u64,
    outcomes: [u64; 4],
    progress: Sample,
    injected: u64,
    detected: u64,
    delays: Sample,
    false_alarm_runs: u64,
    coverage: [ComponentAcc; 9],
    cases: [u64; 5],
    /// Against the paper's policy: (n, this only, paper only).
    vs_paper: (u64, u64, u64),
}

#[derive(Debug, Clone, Default)]
struct ComponentAcc {
    injected: u64,
    detected: u64,
    delays: Sample,
}

/// Collects rows, run by run.
#[derive(Debug, Clone)]
pub struct Aggregator {
    policies: Vec<Policy>,
    acc: Vec<PolicyAcc>,
}

/// Detection figures.
#[derive(Debug, Clone, Serialize)]
pub struct Detection {
    pub injected: u64,
    pub detected: u64,
    pub rate: f64,
    pub ci_low: f64,
    pub ci_high: f64,
    pub mean_delay_s: f64,
    pub p50_delay_s: f64,
    pub p95_delay_s: f64,
}

/// The statistics of one policy.
#[derive(Debug, Clone, Serialize)]
pub struct PolicySummary {
    pub runs: u64,
    pub success: Proportion,
    pub outcomes: BTreeMap<&'static str, u64>,
    pub progress_ratio: Distribution,
    pub detection: Detection,
    pub false_alarm_runs: u64,
    pub false_alarm: Proportion,
    /// One row per FSM component.
    pub coverage: BTreeMap<&'static str, Detection>,
    /// Runs in which each reconfiguration case occurred.
    pub cases: BTreeMap<&'static str, u64>,
    /// This policy's success minus the paper's, on the same draws.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub paired_vs_paper: Option<Paired>,
    /// Delays of every detected fault, for the plots (not serialised).
    #[serde(skip)]
    pub delays_by_component: Vec<(Component, Sample)>,
    /// Progress ratios of the valid runs, for the plots (not serialised).
    #[serde(skip)]
    pub progress_sample: Sample,
}

fn detection(injected: u64, detected: u64, delays: &Sample) -> Detection {
    let p = wilson(detected, injected, Z95);
    let d = delays.distribution();
    Detection {
        injected,
        detected,
        rate: p.rate,
        ci_low: p.ci_low,
        ci_high: p.ci_high,
        mean_delay_s: d.mean,
        p50_delay_s: d.p50,
        p95_delay_s: d.p95,
    }
}

fn outcome_index(o: Outcome) -> usize {
    match o {
        Outcome::Nominal => 0,
        Outcome::Degraded => 1,
        Outcome::Failed => 2,
        Outcome::Diverged => 3,
    }
}

fn success(o: Outcome) -> bool {
    matches!(o, Outcome::Nominal | Outcome::Degraded)
}

impl Aggregator {
    pub fn new(policies: &[Policy]) -> Self {
        Aggregator {
            policies: policies.to_vec(),
            acc: vec![PolicyAcc::default(); policies.len()],
        }
    }

    /// Adds one run: `rows[k]` is the row of `policies[k]`.
    pub fn add_run(&mut self, draw: &RunDraw, rows: &[RunMetrics]) {
        let paper = self
            .policies
            .iter()
            .position(|&p| p == Policy::Paper)
            .map(|k| &rows[k]);
        for (k, row) in rows.iter().enumerate() {
            let a = &mut self.acc[k];
            a.runs += 1;
            a.outcomes[outcome_index(row.outcome)] += 1;
            if row.outcome == Outcome::Diverged {
                continue;
            }
            a.progress.push(row.progress_ratio);
            a.injected += row.faults_injected as u64;
            a.detected += row.faults_detected as u64;
            a.false_alarm_runs += row.false_alarm as u64;
            for (f, d) in draw.faults.iter().zip(&row.fault_delays) {
                let c = &mut a.coverage[Component::ALL
                    .iter()
                    .position(|&x| x == f.component)
                    .unwrap()];
                c.injected += 1;
                if let Some(d) = d {
                    c.detected += 1;
                    c.delays.push(*d);
                    a.delays.push(*d);
                }
            }
            for bit in 0..5 {
                if row.cases & (1 << bit) != 0 {
                    a.cases[bit] += 1;
                }
            }
            if let Some(p) = paper {
                if p.outcome != Outcome::Diverged {
                    a.vs_paper.0 += 1;
                    let (me, them) = (success(row.outcome), success(p.outcome));
                    if me && !them {
                        a.vs_paper.1 += 1;
                    }
                    if them && !me {
                        a.vs_paper.2 += 1;
                    }
                }
            }
        }
    }

    /// The statistics, by policy name, in the campaign's policy order.
    pub fn finish(self) -> Vec<(Policy, PolicySummary)> {
        let has_paper = self.policies.contains(&Policy::Paper);
        self.policies
            .iter()
            .zip(self.acc)
            .map(|(&p, a)| {
                let valid = a.runs - a.outcomes[3];
                let ok = a.outcomes[0] + a.outcomes[1];
                let names = ["nominal", "degraded", "failed", "diverged"];
                let outcomes = names.iter().zip(a.outcomes).map(|(n, c)| (*n, c)).collect();
                let mut delays_by_component = Vec::new();
                let coverage = Component::ALL
                    .iter()
                    .zip(a.coverage)
                    .map(|(c, acc)| {
                        let d = detection(acc.injected, acc.detected, &acc.delays);
                        delays_by_component.push((*c, acc.delays));
                        (c.name(), d)
                    })
                    .collect();
                let case_names = ["I", "II", "III", "free", "remove"];
                let summary = PolicySummary {
                    runs: a.runs,
                    success: wilson(ok, valid, Z95),
                    outcomes,
                    progress_ratio: a.progress.distribution(),
                    detection: detection(a.injected, a.detected, &a.delays),
                    false_alarm_runs: a.false_alarm_runs,
                    false_alarm: wilson(a.false_alarm_runs, valid, Z95),
                    coverage,
                    cases: case_names
                        .iter()
                        .zip(a.cases)
                        .map(|(n, c)| (*n, c))
                        .collect(),
                    paired_vs_paper: (has_paper && p != Policy::Paper && a.vs_paper.0 > 0)
                        .then(|| paired(a.vs_paper.0, a.vs_paper.1, a.vs_paper.2)),
                    delays_by_component,
                    progress_sample: a.progress,
                };
                (p, summary)
            })
            .collect()
    }
}
