//! Runs a campaign in chunks of runs: draws, lanes, backend, rows, totals.
//! Rows are streamed to the staged `runs.csv`/`faults.csv`; memory is bounded
//! by the chunk size plus one progress ratio and delay per run for the exact
//! quantiles.

use super::metrics::{run_metrics, RunMetrics};
use super::roc::{
    level_rows, parse_roc_runs, roc_record, RocAggregator, RocRow, ROC_RUNS_COLUMNS, ROC_RUNS_FILE,
};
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
    /// The threshold ROC (`[fdi] roc`), if asked for.
    pub roc: Option<super::roc::Roc>,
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
        roc_scales: spec.roc_scales(),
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
    let mut agg = Aggregator::new(spec);
    let mut roc_agg = spec.roc.as_ref().map(|r| RocAggregator::new(spec, r));
    let levels = spec.roc.as_ref().map_or(0, |r| r.scales.len());
    let mut roc_parts = Vec::new();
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
        let roc_name = format!("chunks/{start:012}.roc.csv");
        let (rp, fp) = (out.path(&runs_name), out.path(&faults_name));
        let rocp = out.path(&roc_name);
        if opts.resume && rp.exists() && fp.exists() && (roc_agg.is_none() || rocp.exists()) {
            // the runs file is written last: its presence marks a complete chunk
            let parsed = rows::parse_runs(&rp, &fp, (start, end), &spec.policies)?;
            if let Some(ra) = roc_agg.as_mut() {
                let nf: Vec<usize> = parsed.iter().map(|(d, _)| d.faults.len()).collect();
                let roc_rows = parse_roc_runs(&rocp, (start, end), &spec.policies, levels, &nf)?;
                for ((draw, rows), rr) in parsed.iter().zip(&roc_rows) {
                    ra.add_run(draw, rows, rr);
                }
            }
            for (draw, rows) in parsed {
                agg.add_run(&draw, &rows);
            }
            resumed += end - start;
        } else {
            let draws: Vec<RunDraw> = (start..end).map(|r| draw_run(spec, r)).collect();
            let lanes = Lane::of_runs(&draws, &spec.policies);
            let metrics = backend.run_lanes(&cfg, &lanes)?;
            let mut all_rows = Vec::with_capacity(draws.len() * spec.policies.len());
            let mut all_roc = Vec::with_capacity(draws.len() * spec.policies.len() * levels);
            for (k, d) in draws.iter().enumerate() {
                let lane = &metrics[k * per_run..(k + 1) * per_run];
                let rows: Vec<RunMetrics> = spec
                    .policies
                    .iter()
                    .enumerate()
                    .map(|(p, &pol)| run_metrics(d, pol, &lane[p + 1], &lane[0], &spec.criteria))
                    .collect();
                if let Some(ra) = roc_agg.as_mut() {
                    let rr: Vec<RocRow> = spec
                        .policies
                        .iter()
                        .enumerate()
                        .flat_map(|(p, &pol)| {
                            level_rows(d, pol, &lane[p + 1], &lane[0], &spec.criteria)
                        })
                        .collect();
                    ra.add_run(d, &rows, &rr);
                    all_roc.extend(rr);
                }
                agg.add_run(d, &rows);
                all_rows.extend(rows);
            }
            out.write_durable(
                &faults_name,
                &csv_bytes(FAULTS_COLUMNS, draws.iter().flat_map(fault_records))?,
            )?;
            if roc_agg.is_some() {
                out.write_durable(
                    &roc_name,
                    &csv_bytes(ROC_RUNS_COLUMNS, all_roc.iter().map(roc_record))?,
                )?;
            }
            out.write_durable(
                &runs_name,
                &csv_bytes(RUNS_COLUMNS, all_rows.iter().map(runs_record))?,
            )?;
        }
        run_parts.push(rp);
        fault_parts.push(fp);
        roc_parts.push(rocp);
        start = end;
        progress(start - range.start, total, resumed);
    }
    rows::concatenate(out, "runs.csv", &RUNS_COLUMNS, &run_parts)?;
    rows::concatenate(out, "faults.csv", &FAULTS_COLUMNS, &fault_parts)?;
    if roc_agg.is_some() {
        rows::concatenate(out, ROC_RUNS_FILE, &ROC_RUNS_COLUMNS, &roc_parts)?;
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
        roc: roc_agg.map(RocAggregator::finish),
    })
}
