//! How long a campaign would take on a backend, from a short calibration:
//! the campaign's own first runs, one backend batch of their lanes, over a
//! shortened horizon that grows until the measurement takes long enough.

use super::runner::batch_config;
use super::sampling::draw_run;
use super::spec::CampaignSpec;
use crate::engine::{Backend, Lane, RunDraw};
use crate::Result;
use std::ops::Range;

/// What the calibration measured.
#[derive(Debug, Clone, Copy)]
pub struct Calibration {
    /// Lanes (platoons) of the measured batch: whole runs, each with its
    /// policies and the fault-free reference.
    pub lanes: usize,
    /// Steps per lane of the measured batch.
    pub steps: u64,
    /// Wall time of the measured batch [s].
    pub seconds: f64,
    /// Lane-steps per second of the measured batch.
    pub platoon_steps_per_s: f64,
    /// Wall time of the whole calibration, warm-up included [s].
    pub total_seconds: f64,
}

/// Steps per lane of the campaign's horizon.
pub fn steps_per_lane(spec: &CampaignSpec) -> u64 {
    crate::sim::platoon_sim::steps_of(spec.duration, spec.dt) as u64
}

/// Lanes of runs `range`: runs x (policies + the fault-free reference) x
/// sweep points.
pub fn lanes(spec: &CampaignSpec, range: &Range<u64>) -> u128 {
    (range.end - range.start) as u128
        * (spec.policies.len() as u128 + 1)
        * spec.point_count() as u128
}

/// Platoon-steps of runs `range`: each point's lanes times its steps.
pub fn platoon_steps(spec: &CampaignSpec, range: &Range<u64>) -> f64 {
    let per_point = (range.end - range.start) as f64 * (spec.policies.len() as f64 + 1.0);
    spec.point_specs()
        .iter()
        .map(|p| per_point * steps_per_lane(p) as f64)
        .sum()
}

/// Runs the draws of the campaign's first runs from `range.start` (one
/// backend batch of lanes, or fewer when `range` has fewer), after a
/// warm-up of 50 steps, over a horizon of 500 steps, then 4 times more,
/// until one measurement takes at least `min_seconds` or covers the whole
/// horizon; returns the last measurement. Nothing is written.
pub fn calibrate(
    spec: &CampaignSpec,
    backend: &dyn Backend,
    range: &Range<u64>,
    min_seconds: f64,
) -> Result<Calibration> {
    let started = std::time::Instant::now();
    let per_run = spec.policies.len() + 1;
    // one chunk as the run would take it: a backend batch, or all the runs
    let runs = (backend.preferred_batch().div_ceil(per_run).max(1) as u64)
        .min(range.end - range.start)
        .max(1);
    let draws: Vec<RunDraw> = (range.start..range.start + runs)
        .map(|r| draw_run(spec, r))
        .collect();
    let lanes = Lane::of_runs(&draws, &spec.policies);
    let total_steps = steps_per_lane(spec).max(1);
    let mut cfg = batch_config(spec);
    // warm-up, not measured: thread pool start, shader compilation, buffers
    cfg.template.duration = total_steps.min(50) as f64 * spec.dt;
    backend.run_lanes(&cfg, &lanes)?;
    let mut steps = total_steps.min(500);
    loop {
        cfg.template.duration = steps as f64 * spec.dt;
        let t = std::time::Instant::now();
        backend.run_lanes(&cfg, &lanes)?;
        let seconds = t.elapsed().as_secs_f64();
        if seconds >= min_seconds || steps == total_steps {
            let work = (lanes.len() as u64 * steps) as f64;
            return Ok(Calibration {
                lanes: lanes.len(),
                steps,
                seconds,
                platoon_steps_per_s: work / seconds.max(1e-9),
                total_seconds: started.elapsed().as_secs_f64(),
            });
        }
        steps = (steps * 4).min(total_steps);
    }
}
