//! Reduction of run rows to the campaign's statistics (`summary.json`).

use super::metrics::{
    RunMetrics, TWIN_COLLISION, TWIN_FAILURE_LABELS, TWIN_LANE_DEPARTURE, TWIN_PROGRESS,
};
use super::stats::{paired, wilson, Distribution, Paired, Proportion, Sample, Z95};
use crate::engine::RunDraw;
use crate::faults::Component;
use crate::mission::Outcome;
use crate::reconfig::{Policy, ReconfigurationPolicy};
use serde::Serialize;
use std::collections::BTreeMap;

/// Running totals of one policy.
#[derive(Debug, Clone, Default)]
struct PolicyAcc {
    runs: u64,
    outcomes: [u64; 4],
    progress: Sample,
    /// The severity margins: collision, lane, progress.
    margins: [MarginAcc; 3],
    string: StringAcc,
    injected: u64,
    detected: u64,
    delays: Sample,
    false_alarm_runs: u64,
    coverage: [ComponentAcc; 9],
    cases: [u64; 5],
    /// Against the paper's policy: (n, this only, paper only).
    vs_paper: (u64, u64, u64),
    /// Per component: the faults binned by magnitude and by onset.
    by_fault: Vec<[Vec<BinAcc>; 2]>,
    /// The first [`FAILED_LISTED`] runs that did not succeed, and how many did not.
    failed: Vec<FailedRun>,
    failed_runs: u64,
    /// Runs (not diverged) whose twin is nominal, and of them those that failed.
    twin_nominal: u64,
    attributable: u64,
    /// Failed runs whose twin failed too.
    failed_with_twin: u64,
    /// Against every policy `j` of the campaign, on the runs whose twin is
    /// nominal and neither diverged: (n, this one failed only, `j` failed only).
    attributable_vs: Vec<(u64, u64, u64)>,
}

/// Runs' twins: how many there were, and how many of them failed, by cause.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct TwinSummary {
    /// Runs (one twin each).
    pub runs: u64,
    pub nominal: u64,
    pub failed: u64,
    pub diverged: u64,
    /// Of the failed twins: those with a collision, a lane departure, a
    /// leader that travelled no distance (a twin may have several).
    pub collision: u64,
    pub lane_departure: u64,
    pub progress: u64,
    /// `(failed + diverged) / runs`.
    pub failed_share: f64,
    /// Above this share of failing twins a campaign is warned about
    /// ([`TWIN_FAILURE_SHARE`]).
    pub warn_above: f64,
}

/// The share of failing (failed or diverged) fault-free twins above which a
/// campaign is warned about: its failures are then largely not the faults'.
pub const TWIN_FAILURE_SHARE: f64 = 0.05;

impl TwinSummary {
    fn add(&mut self, row: &RunMetrics) {
        self.runs += 1;
        match row.twin_outcome {
            Outcome::Diverged => self.diverged += 1,
            Outcome::Failed => {
                self.failed += 1;
                self.collision += (row.twin_failure & TWIN_COLLISION != 0) as u64;
                self.lane_departure += (row.twin_failure & TWIN_LANE_DEPARTURE != 0) as u64;
                self.progress += (row.twin_failure & TWIN_PROGRESS != 0) as u64;
            }
            _ => self.nominal += 1,
        }
    }

    fn finish(mut self) -> Self {
        self.failed_share = if self.runs == 0 {
            0.0
        } else {
            (self.failed + self.diverged) as f64 / self.runs as f64
        };
        self.warn_above = TWIN_FAILURE_SHARE;
        self
    }

    /// The most frequent cause among the failing twins: `collision`,
    /// `lane_departure`, `progress` or `diverged` (ties in that order);
    /// `None` when no twin failed.
    pub fn dominant_cause(&self) -> Option<&'static str> {
        let counts = [
            (TWIN_FAILURE_LABELS[1], self.lane_departure),
            (TWIN_FAILURE_LABELS[0], self.collision),
            (TWIN_FAILURE_LABELS[2], self.progress),
            ("diverged", self.diverged),
        ];
        counts
            .iter()
            .filter(|(_, c)| *c > 0)
            .fold(
                None,
                |best: Option<(&'static str, u64)>, &(l, c)| match best {
                    Some((_, b)) if b >= c => best,
                    _ => Some((l, c)),
                },
            )
            .map(|(l, _)| l)
    }

    /// The warning of a campaign whose twins fail (more than
    /// [`TWIN_FAILURE_SHARE`] of them): how many, by cause, the dominant
    /// cause and what to change. `lateral`: the campaign has `[control]`
    /// lane keeping; `spread`: it has a manufacturing spread. `None` at or
    /// below the share.
    pub fn warning(&self, lateral: bool, spread: bool) -> Option<String> {
        if self.runs == 0 || self.failed_share <= TWIN_FAILURE_SHARE {
            return None;
        }
        let cause = self.dominant_cause()?;
        let spread_hint = if spread { " or reduce `[spread]`" } else { "" };
        let advice = match cause {
            "lane_departure" if !lateral => format!(
                "with open-loop steering (the paper's) the drive asymmetry of the wheels{} turns into a heading error nothing corrects: enable `[control] lateral = true` (lane keeping){spread_hint}",
                if spread { " (the manufacturing spread)" } else { "" }
            ),
            "lane_departure" => format!(
                "the lane keeping does not hold the lane: raise `[control]` `k_y`, `k_theta` or `max_steer`{spread_hint}"
            ),
            "collision" => format!(
                "the platoon collides without faults: widen `[platoon] initial_gaps`, retune the interdistance law (`[platoon] k_s`, `b_s`){spread_hint}"
            ),
            "progress" => "the leader does not move without faults: give `[lead] profile` a voltage that drives it".to_string(),
            _ => "the fault-free model diverges: check `[vehicle]`, `[platoon]` and `dt_s`".to_string(),
        };
        let cause_text = match cause {
            "lane_departure" => "lane departure",
            c => c,
        };
        Some(format!(
            "{} of {} fault-free twins ({:.1} %, above the {:.0} % tolerated) failed (lane departure {}, collision {}, progress {}, diverged {}): their runs fail without any fault, so success does not measure the policies; cause: {cause_text}; {advice}",
            self.failed + self.diverged,
            self.runs,
            100.0 * self.failed_share,
            100.0 * TWIN_FAILURE_SHARE,
            self.lane_departure,
            self.collision,
            self.progress,
            self.diverged,
        ))
    }
}

/// Counts of one bin: faults, of them detected, of them in a successful run.
#[derive(Debug, Clone, Copy, Default)]
struct BinAcc {
    faults: u64,
    detected: u64,
    success: u64,
}

/// One severity margin over a policy's valid runs: its sample and its
/// smallest value.
#[derive(Debug, Clone)]
struct MarginAcc {
    sample: Sample,
    min: f64,
}

impl Default for MarginAcc {
    fn default() -> Self {
        MarginAcc {
            sample: Sample::default(),
            min: f64::INFINITY,
        }
    }
}

impl MarginAcc {
    fn push(&mut self, x: f64) {
        self.sample.push(x);
        self.min = self.min.min(x);
    }

    fn stats(&self) -> MarginStats {
        MarginStats {
            distribution: self.sample.distribution(),
            min: self.min,
        }
    }
}

/// The string figures of a policy's valid runs (`mission::StringMetrics`):
/// each figure's sample (NaN and infinite values left out: undefined, or
/// no follower closed in), the sum of each vehicle's peak spacing error.
#[derive(Debug, Clone)]
struct StringAcc {
    /// Max spacing error, amplification, min TTC, undershoot, overshoot.
    samples: [Sample; 5],
    /// Their extremes: the largest, the time to collision's the smallest.
    extremes: [f64; 5],
    /// Runs whose amplification was defined and above 1.
    amplified: u64,
    by_vehicle: Vec<f64>,
    runs: u64,
}

/// The time to collision's place in [`StringAcc::samples`]: its extreme
/// is the smallest.
const TTC: usize = 2;

impl Default for StringAcc {
    fn default() -> Self {
        StringAcc {
            samples: Default::default(),
            extremes: [f64::NAN, f64::NAN, f64::INFINITY, f64::NAN, f64::NAN],
            amplified: 0,
            by_vehicle: Vec::new(),
            runs: 0,
        }
    }
}

impl StringAcc {
    fn push(&mut self, row: &RunMetrics) {
        let m = &row.string;
        let figures = [
            m.max_spacing_error_m,
            m.amplification,
            m.min_ttc_s,
            m.undershoot_m_s,
            m.overshoot_m_s,
        ];
        for (k, x) in figures.into_iter().enumerate() {
            if x.is_finite() {
                self.samples[k].push(x);
                let e = &mut self.extremes[k];
                *e = if k == TTC { e.min(x) } else { e.max(x) };
            }
        }
        self.amplified += (m.amplification > 1.0) as u64;
        if self.by_vehicle.len() < row.spacing_errors_m.len() {
            self.by_vehicle.resize(row.spacing_errors_m.len(), 0.0);
        }
        for (acc, e) in self.by_vehicle.iter_mut().zip(&row.spacing_errors_m) {
            *acc += e;
        }
        self.runs += 1;
    }

    fn summary(&self) -> StringSummary {
        let stats = |k: usize| ExtremeStats {
            distribution: self.samples[k].distribution(),
            extreme: self.extremes[k],
        };
        StringSummary {
            max_spacing_error_m: stats(0),
            amplification: stats(1),
            amplified_runs: self.amplified,
            min_ttc_s: stats(TTC),
            speed_undershoot_m_s: stats(3),
            speed_overshoot_m_s: stats(4),
            spacing_error_by_vehicle_m: self
                .by_vehicle
                .iter()
                .map(|s| s / self.runs.max(1) as f64)
                .collect(),
        }
    }
}

/// One string figure of a policy's valid runs: its distribution over the
/// runs where it is defined and finite, and its extreme (the largest; for
/// the time to collision the smallest) over them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ExtremeStats {
    #[serde(flatten)]
    pub distribution: Distribution,
    pub extreme: f64,
}

/// The string-stability and safety figures of a policy's valid runs
/// (docs/interface.md, `summary.json`'s `string`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StringSummary {
    pub max_spacing_error_m: ExtremeStats,
    pub amplification: ExtremeStats,
    /// Runs whose amplification is above 1 (the spacing error grew down
    /// the platoon).
    pub amplified_runs: u64,
    pub min_ttc_s: ExtremeStats,
    pub speed_undershoot_m_s: ExtremeStats,
    pub speed_overshoot_m_s: ExtremeStats,
    /// The mean peak spacing error of each vehicle (in platoon order) [m].
    pub spacing_error_by_vehicle_m: Vec<f64>,
}

/// One severity margin of a policy's valid runs: its distribution and its
/// smallest value (how close the closest run came; `min` ignores NaN).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MarginStats {
    #[serde(flatten)]
    pub distribution: Distribution,
    pub min: f64,
}

/// How close a policy's valid runs came to each failure
/// ([`crate::mission::Margins`]): collision [m], lane departure [m],
/// progress [-].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MarginSummary {
    pub collision_m: MarginStats,
    pub lane_m: MarginStats,
    pub progress: MarginStats,
}

/// Bins per fault parameter in the outcome-against-fault-parameter figures.
pub const FAULT_BINS: usize = 8;

/// Failed runs listed per policy (with their replay commands) in the report.
pub const FAILED_LISTED: usize = 50;

/// A run that did not succeed (outcome `failed` or `diverged`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FailedRun {
    pub run: u64,
    pub outcome: &'static str,
    pub collision: bool,
    pub lane_departure: bool,
    pub progress_ratio: f64,
}

/// One bin of a fault parameter: `[lo, hi)` (the last bin includes `hi`).
#[derive(Debug, Clone, Serialize)]
pub struct FaultBin {
    pub lo: f64,
    pub hi: f64,
    /// Faults of this component whose parameter lies in the bin (runs that
    /// diverged left out, as everywhere in the statistics).
    pub faults: u64,
    /// Of them, detected.
    pub detected: u64,
    /// Of them, injected in a run whose mission succeeded.
    pub success_runs: u64,
    pub detection: Proportion,
    pub success: Proportion,
}

/// A component's faults binned by magnitude and by onset time.
#[derive(Debug, Clone, Serialize)]
pub struct FaultBins {
    pub magnitude: Vec<FaultBin>,
    pub onset_s: Vec<FaultBin>,
}

/// The bin edges of a parameter drawn uniformly from `[lo, hi]`: [`FAULT_BINS`]
/// equal bins (one when the range is a point).
pub fn bin_edges((lo, hi): (f64, f64)) -> Vec<f64> {
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
        return vec![lo, hi];
    }
    (0..=FAULT_BINS)
        .map(|k| {
            if k == FAULT_BINS {
                hi
            } else {
                lo + (hi - lo) * k as f64 / FAULT_BINS as f64
            }
        })
        .collect()
}

/// The bin of `x` among `edges`: the last bin whose lower edge is at most
/// `x` (values below the first edge in the first bin).
pub fn bin_of(edges: &[f64], x: f64) -> usize {
    let bins = edges.len() - 1;
    (1..bins).take_while(|&k| x >= edges[k]).count()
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
    /// Per component: the magnitude's and the onset's bin edges.
    edges: Vec<[Vec<f64>; 2]>,
    twins: TwinSummary,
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
    /// The severity margins of the valid runs.
    pub margins: MarginSummary,
    /// The string-stability and safety figures of the valid runs.
    pub string: StringSummary,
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
    /// The severity margins of the valid runs (collision [m], lane [m],
    /// progress), for the plots (not serialised).
    #[serde(skip)]
    pub margin_samples: [Sample; 3],
    /// Per injected component: success and detection against the fault's
    /// magnitude and onset, binned.
    pub by_fault: BTreeMap<&'static str, FaultBins>,
    /// Runs whose mission did not succeed (failed or diverged).
    pub failed_runs: u64,
    /// The first [`FAILED_LISTED`] of them, in run order.
    pub failed_listed: Vec<FailedRun>,
    /// Failures caused by the faults: among the runs (not diverged) whose
    /// fault-free twin is nominal, those that failed.
    pub attributable_failure: Proportion,
    /// Failed runs whose twin failed too (not attributable to the faults).
    pub failed_with_twin: u64,
    /// Per other policy of the campaign: this policy's attributable failure
    /// rate minus the other's, on the runs whose twin is nominal and
    /// neither diverged (`a_only`: this one failed where the other did not;
    /// `b_only`: the reverse).
    pub attributable_vs: BTreeMap<&'static str, Paired>,
    /// The campaign's twins (the same for every policy; serialised once,
    /// at the top of `summary.json`).
    #[serde(skip)]
    pub twins: TwinSummary,
}

impl PolicySummary {
    /// The share of the runs with outcome `o` (a key of `outcomes`), with
    /// its 95 % Wilson interval.
    pub fn outcome_share(&self, o: &str) -> Proportion {
        wilson(self.outcomes.get(o).copied().unwrap_or(0), self.runs, Z95)
    }

    /// The share of the fault-free twins that failed or diverged, with its
    /// 95 % Wilson interval.
    pub fn twin_failure(&self) -> Proportion {
        wilson(
            self.twins.failed + self.twins.diverged,
            self.twins.runs,
            Z95,
        )
    }

    /// The mean progress ratio of the valid runs and its 95 % normal
    /// interval: `(low, mean, high)` (the mean alone below two runs).
    pub fn progress_mean_ci(&self) -> (f64, f64, f64) {
        let w = self.progress_sample.weighted();
        let n: u64 = w
            .iter()
            .filter(|(x, _)| x.is_finite())
            .map(|(_, c)| c)
            .sum();
        let mean = self.progress_ratio.mean;
        if n < 2 {
            return (mean, mean, mean);
        }
        let ss: f64 = w
            .iter()
            .filter(|(x, _)| x.is_finite())
            .map(|(x, c)| (x - mean).powi(2) * *c as f64)
            .sum();
        let half = Z95 * (ss / (n - 1) as f64).sqrt() / (n as f64).sqrt();
        (mean - half, mean, mean + half)
    }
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
    /// An aggregator for `spec`'s policies, binning faults over the ranges
    /// of its fault model (the same bins for every shard and every merge).
    pub fn new(spec: &super::CampaignSpec) -> Self {
        let edges: Vec<[Vec<f64>; 2]> = (0..Component::ALL.len())
            .map(|c| match &spec.faults {
                Some(m) => [bin_edges(m.magnitude[c]), bin_edges(m.onset_s)],
                None => [vec![0.0, 0.0], vec![0.0, 0.0]],
            })
            .collect();
        let bins = |e: &[Vec<f64>; 2]| {
            [
                vec![BinAcc::default(); e[0].len() - 1],
                vec![BinAcc::default(); e[1].len() - 1],
            ]
        };
        let acc = PolicyAcc {
            by_fault: edges.iter().map(bins).collect(),
            attributable_vs: vec![(0, 0, 0); spec.policies.len()],
            ..PolicyAcc::default()
        };
        Aggregator {
            policies: spec.policies.clone(),
            acc: vec![acc; spec.policies.len()],
            edges,
            twins: TwinSummary::default(),
        }
    }

    /// Adds one run: `rows[k]` is the row of `policies[k]`.
    pub fn add_run(&mut self, draw: &RunDraw, rows: &[RunMetrics]) {
        let paper = self
            .policies
            .iter()
            .position(|&p| p == Policy::Paper)
            .map(|k| &rows[k]);
        if let Some(first) = rows.first() {
            self.twins.add(first);
        }
        // the runs whose twin is nominal: their failures are the faults'
        let counted =
            |r: &RunMetrics| r.twin_outcome == Outcome::Nominal && r.outcome != Outcome::Diverged;
        let failed = |r: &RunMetrics| r.outcome == Outcome::Failed;
        for (k, row) in rows.iter().enumerate() {
            let a = &mut self.acc[k];
            if counted(row) {
                a.twin_nominal += 1;
                a.attributable += failed(row) as u64;
                for (j, other) in rows.iter().enumerate() {
                    if j != k && counted(other) {
                        let c = &mut a.attributable_vs[j];
                        c.0 += 1;
                        c.1 += (failed(row) && !failed(other)) as u64;
                        c.2 += (failed(other) && !failed(row)) as u64;
                    }
                }
            } else if failed(row) && row.twin_outcome != Outcome::Nominal {
                a.failed_with_twin += 1;
            }
        }
        for (k, row) in rows.iter().enumerate() {
            let a = &mut self.acc[k];
            a.runs += 1;
            a.outcomes[outcome_index(row.outcome)] += 1;
            if !success(row.outcome) {
                a.failed_runs += 1;
                if a.failed.len() < FAILED_LISTED {
                    a.failed.push(FailedRun {
                        run: row.run,
                        outcome: row.outcome.name(),
                        collision: row.collision,
                        lane_departure: row.lane_departure,
                        progress_ratio: row.progress_ratio,
                    });
                }
            }
            if row.outcome == Outcome::Diverged {
                continue;
            }
            a.progress.push(row.progress_ratio);
            let m = &row.margins;
            for (acc, x) in a
                .margins
                .iter_mut()
                .zip([m.collision_m, m.lane_m, m.progress])
            {
                acc.push(x);
            }
            a.string.push(row);
            a.injected += row.faults_injected as u64;
            a.detected += row.faults_detected as u64;
            a.false_alarm_runs += row.false_alarm as u64;
            for (f, d) in draw.faults.iter().zip(&row.fault_delays) {
                let ci = Component::ALL
                    .iter()
                    .position(|&x| x == f.component)
                    .unwrap();
                for (axis, x) in [f.magnitude, f.onset_s].into_iter().enumerate() {
                    let b = &mut a.by_fault[ci][axis][bin_of(&self.edges[ci][axis], x)];
                    b.faults += 1;
                    b.detected += d.is_some() as u64;
                    b.success += success(row.outcome) as u64;
                }
                let c = &mut a.coverage[ci];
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
        let edges = self.edges;
        let twins = self.twins.finish();
        let policies = &self.policies;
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
                let binned = |e: &[f64], acc: &[BinAcc]| -> Vec<FaultBin> {
                    acc.iter()
                        .enumerate()
                        .map(|(k, b)| FaultBin {
                            lo: e[k],
                            hi: e[k + 1],
                            faults: b.faults,
                            detected: b.detected,
                            success_runs: b.success,
                            detection: wilson(b.detected, b.faults, Z95),
                            success: wilson(b.success, b.faults, Z95),
                        })
                        .collect()
                };
                let by_fault = Component::ALL
                    .iter()
                    .enumerate()
                    .filter(|(c, _)| a.by_fault[*c][0].iter().any(|b| b.faults > 0))
                    .map(|(c, comp)| {
                        (
                            comp.name(),
                            FaultBins {
                                magnitude: binned(&edges[c][0], &a.by_fault[c][0]),
                                onset_s: binned(&edges[c][1], &a.by_fault[c][1]),
                            },
                        )
                    })
                    .collect();
                let case_names = ["I", "II", "III", "free", "remove"];
                let summary = PolicySummary {
                    runs: a.runs,
                    success: wilson(ok, valid, Z95),
                    outcomes,
                    progress_ratio: a.progress.distribution(),
                    margins: MarginSummary {
                        collision_m: a.margins[0].stats(),
                        lane_m: a.margins[1].stats(),
                        progress: a.margins[2].stats(),
                    },
                    string: a.string.summary(),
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
                    margin_samples: a.margins.map(|m| m.sample),
                    by_fault,
                    failed_runs: a.failed_runs,
                    failed_listed: a.failed,
                    attributable_failure: wilson(a.attributable, a.twin_nominal, Z95),
                    failed_with_twin: a.failed_with_twin,
                    attributable_vs: policies
                        .iter()
                        .zip(&a.attributable_vs)
                        .filter(|(o, c)| **o != p && c.0 > 0)
                        .map(|(o, c)| (o.name(), paired(c.0, c.1, c.2)))
                        .collect(),
                    twins,
                };
                (p, summary)
            })
            .collect()
    }
}
