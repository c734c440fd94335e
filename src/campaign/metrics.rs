//! Per-run results (one row of `runs.csv` per run and policy), derived from a
//! lane's metrics, its fault-free reference and the run's faults. Identical
//! for every backend: backends report only declaration times and monitors.

use crate::engine::{LaneMetrics, RunDraw};
use crate::faults::Fault;
use crate::mission::{Geometry, Margins, MissionCriteria, MissionRecord, Outcome, StringMetrics};
use crate::reconfig::Policy;

/// Tolerance when comparing a declaration time with a fault's onset [s].
const T_EPS: f64 = 1e-6;

/// One row of `runs.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct RunMetrics {
    pub run: u64,
    pub policy: Policy,
    pub outcome: Outcome,
    pub collision: bool,
    pub lane_departure: bool,
    pub progress_ratio: f64,
    pub vehicles_removed: u32,
    pub wheels_freed: u32,
    pub faults_injected: u32,
    pub faults_detected: u32,
    /// First declaration of a truly faulty wheel minus the earliest onset.
    pub first_detection_delay_s: Option<f64>,
    /// A wheel was declared faulty while no fault acted on it.
    pub false_alarm: bool,
    /// Case bits (see `LaneMetrics::case_bit`).
    pub cases: u32,
    pub min_gap_m: f64,
    pub max_abs_y_m: f64,
    /// Per injected fault: the detection delay, if detected.
    pub fault_delays: Vec<Option<f64>>,
    /// The outcome class of the run's fault-free, noise-free, policy-free
    /// twin (the progress ratio's reference, on the same draws): `Nominal`,
    /// `Failed` or `Diverged` (it has no policy, so it is never degraded).
    pub twin_outcome: Outcome,
    /// Why the twin failed: [`TWIN_COLLISION`], [`TWIN_LANE_DEPARTURE`],
    /// [`TWIN_PROGRESS`] bits (0 when it did not).
    pub twin_failure: u32,
    /// How close the run came to each failure (docs/interface.md): a
    /// failure of that kind is its margin below 0 (the collision margin:
    /// at or below 0).
    pub margins: Margins,
    /// The string-stability and safety figures (docs/interface.md).
    pub string: StringMetrics,
    /// Each vehicle's peak spacing error [m] (0: it followed nobody), in
    /// platoon order: what the report plots against the vehicle index.
    pub spacing_errors_m: Vec<f64>,
}

/// [`RunMetrics::twin_failure`] bit: two footprints of the twin overlapped.
pub const TWIN_COLLISION: u32 = 1;
/// [`RunMetrics::twin_failure`] bit: a vehicle of the twin left the lane.
pub const TWIN_LANE_DEPARTURE: u32 = 2;
/// [`RunMetrics::twin_failure`] bit: the twin's leader travelled no
/// distance (zero or not finite), so no progress ratio is defined.
pub const TWIN_PROGRESS: u32 = 4;
/// The labels of the [`RunMetrics::twin_failure`] bits, in bit order.
pub const TWIN_FAILURE_LABELS: [&str; 3] = ["collision", "lane_departure", "progress"];

/// The twin's outcome class and failure bits from its metrics: `Diverged`
/// when it diverged, `Failed` on a collision, a lane departure or a leader
/// that travelled no (finite) distance, else `Nominal`.
pub fn classify_twin(reference: &LaneMetrics) -> (Outcome, u32) {
    let d = reference.leader_distance;
    let bits = (reference.collision as u32 * TWIN_COLLISION)
        | (reference.lane_departure as u32 * TWIN_LANE_DEPARTURE)
        | (!(d.is_finite() && d != 0.0) as u32 * TWIN_PROGRESS);
    if reference.diverged {
        (Outcome::Diverged, bits)
    } else if bits != 0 {
        (Outcome::Failed, bits)
    } else {
        (Outcome::Nominal, 0)
    }
}

/// Labels of [`RunMetrics::twin_failure`] bits, joined by `+` (empty when none).
pub fn twin_failure_labels(bits: u32) -> String {
    bit_labels(bits, &TWIN_FAILURE_LABELS)
}

/// The labels of the set bits of `bits` (bit `k`: `labels[k]`), joined by
/// `+` (empty when none).
fn bit_labels(bits: u32, labels: &[&str]) -> String {
    labels
        .iter()
        .enumerate()
        .filter(|(k, _)| bits & (1 << k) != 0)
        .map(|(_, l)| *l)
        .collect::<Vec<_>>()
        .join("+")
}

/// The bits of `+`-joined [`TWIN_FAILURE_LABELS`]; `None` for another label.
pub fn parse_twin_failure(cell: &str) -> Option<u32> {
    cell.split('+')
        .filter(|s| !s.is_empty())
        .try_fold(0, |acc, l| {
            TWIN_FAILURE_LABELS
                .iter()
                .position(|x| *x == l)
                .map(|k| acc | (1 << k))
        })
}

fn has_active_fault(faults: &[Fault], v: usize, j: usize, t: f64) -> bool {
    faults
        .iter()
        .any(|f| f.vehicle == v && f.wheel == j && f.onset_s <= t + T_EPS)
}

/// Builds the row of one lane.
pub fn run_metrics(
    draw: &RunDraw,
    policy: Policy,
    lane: &LaneMetrics,
    reference: &LaneMetrics,
    criteria: &MissionCriteria,
    geometry: &Geometry,
) -> RunMetrics {
    // like for like: the final leader against the same vehicle of the twin
    // (a follower that became leader is not credited with the gap it
    // closed on the vehicles removed ahead of it)
    let reference_distance = lane
        .leader
        .and_then(|l| reference.distances.get(l).copied())
        .unwrap_or(reference.leader_distance);
    let progress_ratio = lane.leader_distance / reference_distance;
    let (twin_outcome, twin_failure) = classify_twin(reference);
    let rec = MissionRecord {
        collision: lane.collision,
        lane_departure: lane.lane_departure,
        progress_ratio,
        vehicles_removed: lane.vehicles_removed,
        wheels_freed: lane.wheels_freed,
        diverged: lane.diverged || reference.diverged,
    };
    let faults = &draw.faults;
    let fault_delays: Vec<Option<f64>> = faults
        .iter()
        .map(|f| {
            let t = lane
                .declared_t
                .get(f.vehicle)
                .map(|w| w[f.wheel])
                .unwrap_or(f64::NAN);
            (t.is_finite() && t + T_EPS >= f.onset_s).then(|| (t - f.onset_s).max(0.0))
        })
        .collect();
    let mut first_true: Option<f64> = None;
    let mut false_alarm = false;
    for (v, wheels) in lane.declared_t.iter().enumerate() {
        for (j, &t) in wheels.iter().enumerate() {
            if !t.is_finite() {
                continue;
            }
            if has_active_fault(faults, v, j, t) {
                first_true = Some(first_true.map_or(t, |x: f64| x.min(t)));
            } else {
                false_alarm = true;
            }
        }
    }
    let earliest_onset = faults
        .iter()
        .map(|f| f.onset_s)
        .fold(f64::INFINITY, f64::min);
    RunMetrics {
        run: draw.run,
        policy,
        outcome: rec.classify(criteria),
        collision: lane.collision,
        lane_departure: lane.lane_departure,
        progress_ratio,
        vehicles_removed: lane.vehicles_removed,
        wheels_freed: lane.wheels_freed,
        faults_injected: faults.len() as u32,
        faults_detected: fault_delays.iter().filter(|d| d.is_some()).count() as u32,
        first_detection_delay_s: first_true.map(|t| (t - earliest_onset).max(0.0)),
        false_alarm,
        cases: lane.cases,
        min_gap_m: lane.min_gap,
        max_abs_y_m: lane.max_abs_y,
        fault_delays,
        twin_outcome,
        twin_failure,
        margins: Margins::new(
            lane.min_separation,
            lane.max_abs_y,
            progress_ratio,
            geometry,
            criteria,
        ),
        string: StringMetrics::of(&lane.string),
        spacing_errors_m: lane.string.iter().map(|w| w.peak_error).collect(),
    }
}

/// Case labels of a bit set, joined by `+` (empty when none).
pub fn case_labels(bits: u32) -> String {
    bit_labels(bits, &["I", "II", "III", "free", "remove"])
}
