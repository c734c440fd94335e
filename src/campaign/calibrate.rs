//! `campaign calibrate`: the smallest thresholds whose false-alarm rate
//! meets a target, from one pass of fault-free runs, and what they give on
//! the campaign's faults.
//!
//! Each fault-free run (the file's noise and spread, no faults, policy
//! `none`) yields its false-alarm scale `s_run`
//! (`sim::false_alarm::FalseAlarmScale`): with both
//! thresholds scaled by `s`, the run raises a false alarm iff `s_run > s`.
//! So one pass gives the false-alarm count at every scale, and
//! [`choose_scale`] picks the smallest scale whose one-sided upper Wilson
//! bound meets the target.

use super::metrics::{run_metrics, RunMetrics};
use super::sampling::draw_run;
use super::spec::CampaignSpec;
use super::stats::{normal_quantile, wilson, Proportion};
use super::summary::{Aggregator, PolicySummary};
use crate::engine::{Backend, Lane, RunDraw};
use crate::reconfig::Policy;
use crate::Result;
use serde::Serialize;
use std::ops::Range;

/// One-sided upper Wilson bound of `k` in `n` at `confidence` (`z` of the
/// one-sided level).
pub fn upper_bound(k: u64, n: u64, confidence: f64) -> f64 {
    wilson(k, n, normal_quantile(confidence)).ci_high
}

/// False alarms at scale `s`: runs with `s_run > s`.
pub fn false_alarms_at(scales: &[f64], s: f64) -> u64 {
    scales.iter().filter(|&&x| x > s || x.is_nan()).count() as u64
}

/// The smallest scale `s` (one of the `s_run` values, or 0) whose
/// false-alarm count's one-sided upper Wilson bound at `confidence` is at
/// most `target`, with that count; `None` where even no false alarm in
/// these runs would not meet it (too few runs). `sorted`: ascending.
pub fn choose_scale(sorted: &[f64], target: f64, confidence: f64) -> Option<(f64, u64)> {
    let n = sorted.len() as u64;
    // the bound grows with k: the largest k that meets the target
    let k = (0..=n)
        .take_while(|&k| upper_bound(k, n, confidence) <= target)
        .last()?;
    // at most k runs above s: s is the (n - k)-th smallest
    let s = if k >= n {
        0.0
    } else {
        sorted[(n - k - 1) as usize]
    };
    Some((s, false_alarms_at(sorted, s)))
}

/// The least number of runs for which no false alarm meets `target`.
pub fn runs_needed(target: f64, confidence: f64) -> u64 {
    let z = normal_quantile(confidence);
    // Wilson's upper bound at k = 0 is z^2 / (n + z^2)
    let mut n = ((z * z * (1.0 - target) / target).ceil() as u64).max(1);
    while upper_bound(0, n, confidence) > target {
        n += 1;
    }
    n
}

/// The fault-free run `r` of `spec`: its draws without the faults.
fn fault_free_draw(spec: &CampaignSpec, r: u64) -> RunDraw {
    RunDraw {
        faults: Vec::new(),
        ..draw_run(spec, r)
    }
}

/// The false-alarm scale of each run in `runs` (the file's noise and
/// spread, no faults, policy `none`), in run order, on `backend` (the CPU
/// backend: the only one that tracks it).
pub fn false_alarm_scales(
    spec: &CampaignSpec,
    backend: &dyn Backend,
    runs: Range<u64>,
) -> Result<Vec<f64>> {
    let mut cfg = super::runner::batch_config(spec);
    cfg.track_false_alarm_scale = true;
    let chunk = backend.preferred_batch().max(1) as u64;
    let mut out = Vec::with_capacity((runs.end - runs.start) as usize);
    let mut start = runs.start;
    while start < runs.end {
        let end = (start + chunk).min(runs.end);
        let draws: Vec<RunDraw> = (start..end).map(|r| fault_free_draw(spec, r)).collect();
        let lanes: Vec<Lane> = draws
            .iter()
            .map(|d| Lane::new(d, Some(Policy::None)))
            .collect();
        out.extend(
            backend
                .run_lanes(&cfg, &lanes)?
                .iter()
                .map(|m| m.false_alarm_scale),
        );
        start = end;
    }
    Ok(out)
}

/// The campaign's runs `0..spec.runs` on `backend`, aggregated in memory as
/// `campaign run` aggregates them (no output folder).
pub fn run_in_memory(
    spec: &CampaignSpec,
    backend: &dyn Backend,
) -> Result<Vec<(Policy, PolicySummary)>> {
    let cfg = super::runner::batch_config(spec);
    let per_run = spec.policies.len() + 1;
    let chunk = (backend.preferred_batch() / per_run).max(1) as u64;
    let mut agg = Aggregator::new(spec);
    let mut start = 0;
    while start < spec.runs {
        let end = (start + chunk).min(spec.runs);
        let draws: Vec<RunDraw> = (start..end).map(|r| draw_run(spec, r)).collect();
        let lanes = Lane::of_runs(&draws, &spec.policies);
        let metrics = backend.run_lanes(&cfg, &lanes)?;
        for (k, d) in draws.iter().enumerate() {
            let lane = &metrics[k * per_run..(k + 1) * per_run];
            let rows: Vec<RunMetrics> = spec
                .policies
                .iter()
                .enumerate()
                .map(|(p, &pol)| {
                    run_metrics(
                        d,
                        pol,
                        &lane[p + 1],
                        &lane[0],
                        &spec.criteria,
                        &spec.params.geometry(),
                    )
                })
                .collect();
            agg.add_run(d, &rows);
        }
        start = end;
    }
    Ok(agg.finish())
}

/// What calibration found.
#[derive(Debug, Clone, Serialize)]
pub struct Calibration {
    pub r1: f64,
    pub r2: f64,
    pub debounce: u32,
    /// The factor applied to the file's thresholds.
    pub scale: f64,
    /// Fault-free runs and their seed.
    pub runs: u64,
    pub seed: u64,
    pub false_alarms: u64,
    pub rate: f64,
    /// The two-sided Wilson interval of the rate at `confidence`.
    pub ci_low: f64,
    pub ci_high: f64,
    /// The one-sided upper Wilson bound at `confidence` (at most `target`).
    pub upper_bound: f64,
    pub confidence: f64,
    pub target: f64,
}

/// The thresholds of `spec` scaled by `s`, each rounded up to the next
/// `f64`: a residual `|r| > t` there has `|r| / t_file > s` (the ratio the
/// scale is computed from), whatever the rounding of the product.
pub fn scaled_thresholds(spec: &CampaignSpec, s: f64) -> (f64, f64) {
    let th = spec.thresholds;
    ((s * th.r1).next_up(), (s * th.r2).next_up())
}

/// What `campaign calibrate` found for a campaign file: the thresholds,
/// the campaign with them, and its figures by policy.
pub struct CalibrationRun {
    pub calibration: Calibration,
    /// The file's campaign with the calibrated thresholds.
    pub tuned: CampaignSpec,
    pub policies: Vec<(Policy, PolicySummary)>,
}

impl CalibrationRun {
    /// The `--json` object of `campaign calibrate`: the calibration's
    /// fields, and `detection` (runs, seed, and by policy the detection,
    /// false-alarm and success figures with these thresholds).
    pub fn to_json(&self) -> Result<serde_json::Value> {
        use crate::reconfig::ReconfigurationPolicy;
        let detection: serde_json::Map<String, serde_json::Value> = self
            .policies
            .iter()
            .map(|(p, s)| {
                (
                    p.name().to_string(),
                    serde_json::json!({
                        "runs": s.runs,
                        "detection": s.detection,
                        "false_alarm": s.false_alarm,
                        "success": s.success,
                    }),
                )
            })
            .collect();
        let mut v = serde_json::to_value(&self.calibration)
            .map_err(|e| crate::Error::json("calibration.json", e))?;
        v["detection"] = serde_json::json!({
            "runs": self.tuned.runs,
            "seed": self.tuned.seed,
            "policies": detection,
        });
        Ok(v)
    }
}

/// `campaign calibrate` on a campaign read from `source` (its overrides
/// applied): the work limit and the debounce checked (errors name `runs`
/// as `runs_flag` when it overrode the file's, else the file's line and
/// column), the thresholds calibrated on `backend`, then the campaign run
/// in memory with them.
pub fn calibrate_file(
    spec: &CampaignSpec,
    source: &std::path::Path,
    runs_flag: Option<&str>,
    backend: &dyn Backend,
    target: f64,
    confidence: f64,
) -> Result<CalibrationRun> {
    use crate::sim::platoon_sim::MAX_TRACKED_DEBOUNCE;
    use crate::Error;
    let runs_error = |m: crate::Invalid| match runs_flag {
        Some(flag) => Error::usage(format!("{flag} {}: {m}", spec.runs)),
        None => Error::Input {
            path: source.to_path_buf(),
            line: spec.runs_location.0,
            column: spec.runs_location.1,
            message: format!("runs = {}: {m}", spec.runs),
        },
    };
    spec.check_work(spec.runs, false).map_err(runs_error)?;
    let d = spec.thresholds.debounce;
    if d > MAX_TRACKED_DEBOUNCE {
        return Err(Error::Input {
            path: source.to_path_buf(),
            line: spec.debounce_location.0,
            column: spec.debounce_location.1,
            message: format!(
                "fdi.debounce = {d}: campaign calibrate takes a debounce of at most {MAX_TRACKED_DEBOUNCE} samples"
            ),
        });
    }
    let cal = match calibrate(spec, backend, target, confidence)? {
        Ok(c) => c,
        Err(needed) => {
            return Err(runs_error(crate::Invalid::new(
                "runs",
                format!(
                    "too few runs: even no false alarm in {} runs has a {} % upper bound above {}; at least {needed} runs are needed",
                    spec.runs,
                    confidence * 100.0,
                    target
                ),
            )))
        }
    };
    if !cal.scale.is_finite() {
        return Err(Error::Other(format!(
            "no finite thresholds meet the rate: too many of the {} fault-free runs have non-finite residuals",
            cal.runs
        )));
    }
    let mut tuned = spec.clone();
    tuned.thresholds.r1 = cal.r1;
    tuned.thresholds.r2 = cal.r2;
    let policies = run_in_memory(&tuned, backend)?;
    Ok(CalibrationRun {
        calibration: cal,
        tuned,
        policies,
    })
}

/// Calibrates on the fault-free runs `0..spec.runs` of `spec` (its seed).
/// `Ok(Err(needed))`: too few runs, `needed` would do.
pub fn calibrate(
    spec: &CampaignSpec,
    backend: &dyn Backend,
    target: f64,
    confidence: f64,
) -> Result<std::result::Result<Calibration, u64>> {
    let mut scales = false_alarm_scales(spec, backend, 0..spec.runs)?;
    scales.sort_by(f64::total_cmp);
    let Some((s, k)) = choose_scale(&scales, target, confidence) else {
        return Ok(Err(runs_needed(target, confidence)));
    };
    let n = spec.runs;
    let two_sided: Proportion = wilson(k, n, normal_quantile(0.5 * (1.0 + confidence)));
    let (r1, r2) = scaled_thresholds(spec, s);
    Ok(Ok(Calibration {
        r1,
        r2,
        debounce: spec.thresholds.debounce,
        scale: s,
        runs: n,
        seed: spec.seed,
        false_alarms: k,
        rate: two_sided.rate,
        ci_low: two_sided.ci_low,
        ci_high: two_sided.ci_high,
        upper_bound: upper_bound(k, n, confidence),
        confidence,
        target,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The smallest candidate scale (0 or a value of the list) meeting the
    /// bound, by trying every candidate.
    fn brute_force(scales: &[f64], target: f64, c: f64) -> Option<(f64, u64)> {
        let n = scales.len() as u64;
        let mut cands: Vec<f64> = scales.to_vec();
        cands.push(0.0);
        cands.sort_by(f64::total_cmp);
        cands
            .into_iter()
            .map(|s| (s, false_alarms_at(scales, s)))
            .find(|&(_, k)| upper_bound(k, n, c) <= target)
    }

    #[test]
    fn choose_scale_is_the_smallest_meeting_the_bound() {
        let mut rng = 0x9e3779b97f4a7c15u64;
        let mut next = move || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            rng
        };
        let mut found = 0;
        for case in 0..400 {
            let n = 1 + (next() % 600) as usize;
            // few distinct values in some cases: ties
            let distinct = 1 + next() % if case % 3 == 0 { 5 } else { 1000 };
            let mut scales: Vec<f64> = (0..n)
                .map(|_| {
                    let v = (next() % distinct) as f64 * 0.01;
                    if next() % 50 == 0 {
                        f64::INFINITY
                    } else {
                        v
                    }
                })
                .collect();
            let target = [0.001, 0.01, 0.05, 0.2, 0.5][case % 5];
            let c = [0.8, 0.9, 0.95, 0.99][case % 4];
            let expected = brute_force(&scales, target, c);
            scales.sort_by(f64::total_cmp);
            let got = choose_scale(&scales, target, c);
            assert_eq!(got, expected, "n {n} target {target} confidence {c}");
            if let Some((s, k)) = got {
                found += 1;
                assert!(upper_bound(k, n as u64, c) <= target);
                assert_eq!(k, false_alarms_at(&scales, s));
            } else {
                assert!(upper_bound(0, n as u64, c) > target);
                assert!((n as u64) < runs_needed(target, c));
            }
        }
        assert!(found > 100, "the cases should mostly be feasible: {found}");
    }

    #[test]
    fn runs_needed_is_the_least() {
        for target in [0.001, 0.01, 0.05, 0.3] {
            for c in [0.6, 0.95, 0.99] {
                let n = runs_needed(target, c);
                assert!(upper_bound(0, n, c) <= target);
                assert!(n == 1 || upper_bound(0, n - 1, c) > target);
            }
        }
    }
}
