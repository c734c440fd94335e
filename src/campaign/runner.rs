//! Runs a campaign in chunks of runs: draws, lanes, backend, rows, totals.
//! Rows are streamed to the staged `runs.csv`/`faults.csv`; memory is bounded
//! by the chunk size plus one progress ratio and delay per run for the exact
//! quantiles.

use super::metrics::{run_metrics, RunMetrics};
use super::rows::{self, csv_bytes, fault_records, runs_record, FAULTS_COLUMNS, RUNS_COLUMNS};
use super::sampling::draw_run;
use super::spec::CampaignSpec;
use super::summary::{Aggregator, PolicySummary};
use crate::engine::{Backend, BatchConfig, Lane, RunDraw};
use crate::reconfig::{Policy, ReconfigurationPolicy};
use crate::report::OutputDir;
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
    /// Which row files to write (CSV, Parquet or both).
    pub format: rows::Format,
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

/// The shared batch configuration of a campaign.
pub fn batch_config(spec: &CampaignSpec) -> BatchConfig {
    BatchConfig {
        template: spec.run_template(Policy::None),
        seed: spec.seed,
        noise_std: (spec.noise.current_std_a, spec.noise.speed_std_rad_s),
        track_false_alarm_scale: false,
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

/// For `--resume`, before the staging folder `staging` is opened (and its
/// lock written): an interrupted run whose `progress.json` names another
/// `--format` than `format` is refused, nothing written.
pub fn check_resume_format(staging: &std::path::Path, format: rows::Format) -> Result<()> {
    let Ok(bytes) = std::fs::read(staging.join("progress.json")) else {
        return Ok(());
    };
    let Ok(old) = serde_json::from_slice::<serde_json::Value>(&bytes) else {
        return Ok(());
    };
    let was = old["format"].as_str().unwrap_or("csv");
    if old.is_object() && was != format.name() {
        return Err(Error::Usage(format!(
            "--format {}: the interrupted run in {} was started with --format {was}; resume it with that format; nothing was written",
            format.name(),
            staging.display()
        )));
    }
    Ok(())
}

/// Runs the campaign's runs (or its shard) on `backend` into `out`.
///
/// Each chunk of runs is written durably to `chunks/` in the staging folder
/// (temporary name, fsync, rename); with `opts.resume`, complete chunks left
/// by an interrupted run are read back instead of recomputed. At the end the
/// chunks are concatenated into `runs.csv` and `faults.csv` and/or
/// converted into `runs.parquet` and `faults.parquet` (`opts.format`).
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
    rows::require_format(opts.format)?;
    let mut state = serde_json::json!({
        "campaign_sha256": spec.sha256,
        "seed": spec.seed,
        "runs": spec.runs,
        "shard": opts.shard.map(|(k, n)| vec![k, n]),
        "chunk_runs": chunk,
        "policies": spec.policies.iter().map(|p| p.name()).collect::<Vec<_>>(),
    });
    // only when not the default, so that a CSV run's state is as before
    if opts.format != rows::Format::Csv {
        state["format"] = opts.format.name().into();
    }
    let state_path = out.path("progress.json");
    if opts.resume && state_path.exists() {
        let old: serde_json::Value = std::fs::read(&state_path)
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .unwrap_or_default();
        check_resume_format(out.staging(), opts.format)?;
        if old != state {
            return Err(Error::Usage(format!(
                "cannot resume from {}: it was started with another campaign, seed, run count, shard, chunk size, policy list or format ({old} vs {state})",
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
    let mut agg = Aggregator::new(spec);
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
            for (draw, rows) in rows::parse_runs(&rp, &fp, (start, end), &spec.policies)? {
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
    if opts.format.csv() {
        rows::concatenate(out, "runs.csv", &RUNS_COLUMNS, &run_parts)?;
        rows::concatenate(out, "faults.csv", &FAULTS_COLUMNS, &fault_parts)?;
    }
    if opts.format.parquet() {
        let shard = opts.shard.unwrap_or((1, 1));
        let ident = rows::identity(spec, shard, (range.start, range.end));
        rows::write_parquet_pair(out, &ident, &run_parts, &fault_parts)?;
    }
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
