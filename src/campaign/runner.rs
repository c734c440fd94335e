//! Runs a campaign in chunks of runs: draws, lanes, backend, rows, totals.
//! Rows are streamed to the staged `runs.csv`/`faults.csv`; memory is bounded
//! by the chunk size plus one progress ratio and delay per run for the exact
//! quantiles.

use super::metrics::{case_labels, run_metrics, RunMetrics};
use super::sampling::draw_run;
use super::spec::CampaignSpec;
use super::summary::{Aggregator, PolicySummary};
use crate::engine::{Backend, BatchConfig, Lane, RunDraw};
use crate::reconfig::{Policy, ReconfigurationPolicy};
use crate::report::{csv_number, OutputDir};
use crate::{Error, Result};
use std::ops::Range;
use std::sync::atomic::{AtomicBool, Ordering};

/// How to run.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// `(k, n)`, `k` in `1..=n`: run the `k`-th of `n` contiguous slices.
    pub shard: Option<(u64, u64)>,
    /// Runs per chunk (0: the backend's preference).
    pub chunk_runs: usize,
    /// Continue an interrupted run from its complete chunks.
    pub resume: bool,
}

/// What a finished campaign produced.
pub struct CampaignResult {
    pub runs: Range<u64>,
    pub policies: Vec<(Policy, PolicySummary)>,
    pub backend_kind: &'static str,
    pub adapter: String,
    pub seconds: f64,
    /// Runs read back from an interrupted run's complete chunks.
    pub resumed_runs: u64,
}

/// The run indices of shard `(k, n)` of `runs` runs: `[(k-1) R / n, k R / n)`.
pub fn shard_range(runs: u64, shard: Option<(u64, u64)>) -> Range<u64> {
    match shard {
        None => 0..runs,
        Some((k, n)) => {
            let lo = ((k - 1) as u128 * runs as u128 / n as u128) as u64;
            let hi = (k as u128 * runs as u128 / n as u128) as u64;
            lo..hi
        }
    }
}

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

pub fn fault_records(d: &RunDraw) -> impl Iterator<Item = [String; 11]> + '_ {
    use crate::faults::Profile;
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

fn csv_bytes<const N: usize>(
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

/// The shared batch configuration of a campaign.
pub fn batch_config(spec: &CampaignSpec) -> BatchConfig {
    BatchConfig {
        template: spec.run_template(Policy::None),
        seed: spec.seed,
        noise_std: (spec.noise.current_std_a, spec.noise.speed_std_rad_s),
    }
}

/// For `--resume`: checks that `out`'s staging folder is empty or a partial
/// result of this campaign file (a `campaign.toml` with the same SHA-256),
/// before anything is written into it; anything else is refused.
pub fn check_resumable(spec: &CampaignSpec, out: &OutputDir) -> Result<()> {
    let staging = out.staging();
    let mut names = Vec::new();
    for e in std::fs::read_dir(staging)
        .map_err(|e| Error::io(format!("reading {}", staging.display()), e))?
    {
        let e = e.map_err(|e| Error::io(format!("reading {}", staging.display()), e))?;
        if e.file_name() != crate::report::LOCK_FILE {
            names.push(e.file_name());
        }
    }
    if names.is_empty() {
        return Ok(());
    }
    match std::fs::read(out.path("campaign.toml")) {
        Ok(b) if super::spec::sha256_hex(&b) == spec.sha256 => Ok(()),
        _ => Err(Error::Usage(format!(
            "--resume: {} is not a partial result of this campaign file (no campaign.toml with its SHA-256 {}); nothing was written",
            staging.display(),
            spec.sha256
        ))),
    }
}

/// Runs the campaign's runs (or its shard) on `backend` into `out`.
///
/// Each chunk of runs is written durably to `chunks/` in the staging folder
/// (temporary name, fsync, rename); with `opts.resume`, complete chunks left
/// by an interrupted run are read back instead of recomputed. At the end the
/// chunks are concatenated into `runs.csv` and `faults.csv`.
/// `progress(done, total, resumed)` is called after each chunk (`resumed`:
/// how many of the `done` runs were read back rather than computed by this
/// process); `cancel` stops between chunks with [`Error::Interrupted`].
pub fn run_campaign(
    spec: &CampaignSpec,
    backend: &dyn Backend,
    opts: &RunOptions,
    out: &OutputDir,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(u64, u64, u64),
) -> Result<CampaignResult> {
    let started = std::time::Instant::now();
    let range = shard_range(spec.runs, opts.shard);
    let total = range.end - range.start;
    let cfg = batch_config(spec);
    let chunk = if opts.chunk_runs > 0 {
        opts.chunk_runs
    } else {
        (backend.preferred_batch() / (spec.policies.len() + 1)).max(1)
    } as u64;
    let state = serde_json::json!({
        "campaign_sha256": spec.sha256,
        "seed": spec.seed,
        "runs": spec.runs,
        "shard": opts.shard.map(|(k, n)| vec![k, n]),
        "chunk_runs": chunk,
        "policies": spec.policies.iter().map(|p| p.name()).collect::<Vec<_>>(),
    });
    let state_path = out.path("progress.json");
    if opts.resume && state_path.exists() {
        let old: serde_json::Value = std::fs::read(&state_path)
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .unwrap_or_default();
        if old != state {
            return Err(Error::Usage(format!(
                "cannot resume from {}: it was started with another campaign, seed, run count, shard, chunk size or policy list ({old} vs {state})",
                out.staging().display()
            )));
        }
    } else {
        let chunks = out.path("chunks");
        if chunks.exists() {
            std::fs::remove_dir_all(&chunks).map_err(|e| Error::io("clearing chunks", e))?;
        }
        out.write_durable("progress.json", state.to_string().as_bytes())?;
    }
    std::fs::create_dir_all(out.path("chunks")).map_err(|e| Error::io("creating chunks", e))?;
    let mut agg = Aggregator::new(&spec.policies);
    let per_run = spec.policies.len() + 1;
    let (mut run_parts, mut fault_parts) = (Vec::new(), Vec::new());
    let mut start = range.start;
    let mut resumed = 0;
    progress(0, total, 0);
    while start < range.end {
        if cancel.load(Ordering::SeqCst) {
            return Err(Error::Interrupted(format!(
                "interrupted: complete chunks kept in {}; run again with --resume to continue",
                out.staging().display()
            )));
        }
        let end = (start + chunk).min(range.end);
        let runs_name = format!("chunks/{start:012}.runs.csv");
        let faults_name = format!("chunks/{start:012}.faults.csv");
        let (rp, fp) = (out.path(&runs_name), out.path(&faults_name));
        if opts.resume && rp.exists() && fp.exists() {
            // the runs file is written last: its presence marks a complete chunk
            for (draw, rows) in super::merge::parse_runs(&rp, &fp, (start, end), &spec.policies)? {
                agg.add_run(&draw, &rows);
            }
            resumed += end - start;
        } else {
            let draws: Vec<RunDraw> = (start..end).map(|r| draw_run(spec, r)).collect();
            let lanes = Lane::of_runs(&draws, &spec.policies);
            let metrics = backend.run_lanes(&cfg, &lanes)?;
            let mut all_rows = Vec::with_capacity(draws.len() * spec.policies.len());
            for (k, d) in draws.iter().enumerate() {
                let lane = &metrics[k * per_run..(k + 1) * per_run];
                let rows: Vec<RunMetrics> = spec
                    .policies
                    .iter()
                    .enumerate()
                    .map(|(p, &pol)| run_metrics(d, pol, &lane[p + 1], &lane[0], &spec.criteria))
                    .collect();
                agg.add_run(d, &rows);
                all_rows.extend(rows);
            }
            out.write_durable(
                &faults_name,
                &csv_bytes(FAULTS_COLUMNS, draws.iter().flat_map(fault_records))?,
            )?;
            out.write_durable(
                &runs_name,
                &csv_bytes(RUNS_COLUMNS, all_rows.iter().map(runs_record))?,
            )?;
        }
        run_parts.push(rp);
        fault_parts.push(fp);
        start = end;
        progress(start - range.start, total, resumed);
    }
    super::merge::concatenate(out, "runs.csv", &RUNS_COLUMNS, &run_parts)?;
    super::merge::concatenate(out, "faults.csv", &FAULTS_COLUMNS, &fault_parts)?;
    std::fs::remove_dir_all(out.path("chunks")).map_err(|e| Error::io("removing chunks", e))?;
    std::fs::remove_file(&state_path).map_err(|e| Error::io("removing progress.json", e))?;
    Ok(CampaignResult {
        runs: range,
        policies: agg.finish(),
        backend_kind: backend.kind(),
        adapter: backend.adapter(),
        seconds: started.elapsed().as_secs_f64(),
        resumed_runs: resumed,
    })
}
