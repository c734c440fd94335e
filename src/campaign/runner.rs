//! Runs a campaign in chunks of runs: draws, lanes, backend, rows, totals.
//! Rows are streamed to the staged `runs.csv`/`faults.csv`; memory is bounded
//! by the chunk size plus one progress ratio and delay per run for the exact
//! quantiles.

use super::metrics::{run_metrics, RunMetrics};
use super::roc::{
    level_rows, parse_roc_runs, roc_record, RocAggregator, RocRow, ROC_RUNS_COLUMNS, ROC_RUNS_FILE,
};
use super::rows::{self, fault_records, point_record, runs_record};
use super::sampling::draw_run;
use super::spec::CampaignSpec;
use super::summary::{Aggregator, PolicySummary};
use crate::engine::{run_lanes_watched, Backend, BatchConfig, Lane, LaneSettings, RunDraw};
use crate::reconfig::{Policy, ReconfigurationPolicy};
use crate::store::OutputDir;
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
    /// The statistics per policy (of a sweep: of its point 0).
    pub policies: Vec<(Policy, PolicySummary)>,
    /// A sweep's statistics per point (each as `policies`); empty for a
    /// plain campaign.
    pub points: Vec<Vec<(Policy, PolicySummary)>>,
    pub backend_kind: &'static str,
    pub adapter: String,
    pub seconds: f64,
    /// Runs read back from an interrupted run's complete chunks.
    pub resumed_runs: u64,
    /// The threshold ROC (`[fdi] roc`), if asked for.
    pub roc: Option<super::roc::Roc>,
    /// What the campaign's profile and thresholds can reveal of each
    /// injected component ([`super::detectability`]; `None` without faults).
    pub detectability: Option<super::detectability::Detectability>,
    /// A sweep's figures per point (each as `detectability`); empty for a
    /// plain campaign.
    pub points_detectability: Vec<Option<super::detectability::Detectability>>,
}

impl CampaignResult {
    /// The warnings of this result (`summary.json`'s `warnings`, the
    /// report's box, the CLI's stderr): a campaign (or sweep point, named)
    /// whose fault-free twins fail more than
    /// [`super::summary::TWIN_FAILURE_SHARE`] of the time, with the cause
    /// and what to change ([`super::summary::TwinSummary::warning`]).
    pub fn warnings(&self, spec: &CampaignSpec) -> Vec<String> {
        let of = |s: &CampaignSpec, pol: &[(Policy, PolicySummary)]| {
            pol.first().and_then(|(_, p)| {
                p.twins
                    .warning(s.lateral.is_some(), s.spread != Default::default())
            })
        };
        match &spec.sweep {
            None => of(spec, &self.policies).into_iter().collect(),
            Some(sw) => self
                .points
                .iter()
                .zip(&sw.points)
                .enumerate()
                .filter_map(|(k, (pol, pt))| {
                    of(&pt.spec, pol).map(|w| format!("sweep point {k}: {w}"))
                })
                .collect(),
        }
    }

    /// The fault-free twins of this result's runs (of a sweep: of point 0).
    pub fn twins(&self) -> super::summary::TwinSummary {
        self.policies
            .first()
            .map(|(_, s)| s.twins)
            .unwrap_or_default()
    }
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

/// The sweep points that share one backend launch: groups of point
/// indices (in point order) whose batch configurations differ at most in
/// what `backend` takes per lane ([`Backend::per_lane_settings`]: the
/// thresholds and the sensor noise on the CPU). A plain campaign: `[[0]]`.
pub fn launch_groups(cfgs: &[BatchConfig], per_lane_settings: bool) -> Vec<Vec<usize>> {
    let key = |c: &BatchConfig| {
        let mut c = c.clone();
        if per_lane_settings {
            c.template.thresholds = Default::default();
            c.noise_std = (0.0, 0.0);
        }
        format!("{c:?}")
    };
    let keys: Vec<String> = cfgs.iter().map(key).collect();
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for (p, k) in keys.iter().enumerate() {
        match groups.iter_mut().find(|g| &keys[g[0]] == k) {
            Some(g) => g.push(p),
            None => groups.push(vec![p]),
        }
    }
    groups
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
        if e.file_name() != crate::store::LOCK_FILE {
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

/// What a plain campaign's kept chunks depend on, as a refusal names it.
const STATE_WORDS: &str = "campaign, seed, run count, shard, chunk size, policy list or format";

/// Opens the chunked run whose kept chunks depend on `state`. With `resume`
/// and a `progress.json` in the staging folder, `check` runs first (a
/// refusal of its own), then the kept state must equal `state`, else the
/// resume is refused (`what` lists what the state holds) and nothing kept is
/// touched. Otherwise kept chunks are cleared and `state` is written
/// durably. Either way `chunks/` exists afterwards.
pub fn open_chunked_state(
    out: &OutputDir,
    state: &serde_json::Value,
    resume: bool,
    what: &str,
    check: impl FnOnce() -> Result<()>,
) -> Result<()> {
    let state_path = out.path("progress.json");
    if resume && state_path.exists() {
        let old: serde_json::Value = std::fs::read(&state_path)
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .unwrap_or_default();
        check()?;
        if old != *state {
            return Err(Error::usage(format!(
                "cannot resume from {}: it was started with another {what} ({old} vs {state})",
                out.staging().display()
            )));
        }
    } else {
        if out.path("chunks").exists() {
            out.remove_dir("chunks", "clearing chunks")?;
        }
        out.write_durable("progress.json", state.to_string().as_bytes())?;
    }
    out.make_dir("chunks", "chunks")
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
/// `progress(done, total, resumed, chunk_end)` is called after each chunk
/// with `chunk_end` true (`resumed`: how many of the `done` runs were read
/// back rather than computed by this process), and while a chunk runs with
/// `chunk_end` false as its runs finish (`done` counts the runs whose lanes
/// are all finished, in lane order's proportion: finer than a chunk, never
/// durable); `cancel` stops between chunks with [`Error::Interrupted`].
pub fn run_campaign(
    spec: &CampaignSpec,
    backend: &dyn Backend,
    opts: &RunOptions,
    out: &OutputDir,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(u64, u64, u64, bool),
) -> Result<CampaignResult> {
    let started = std::time::Instant::now();
    let range = shard_range(spec.runs, opts.shard);
    let total = range.end - range.start;
    let specs = spec.point_specs();
    let sweep = spec.sweep.is_some();
    let np = specs.len();
    let cfgs: Vec<BatchConfig> = specs.iter().map(batch_config).collect();
    let per_lane = backend.per_lane_settings();
    let groups = launch_groups(&cfgs, per_lane);
    let chunk = if opts.chunk_runs > 0 {
        opts.chunk_runs
    } else {
        (backend.preferred_batch() / ((spec.policies.len() + 1) * np)).max(1)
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
    if sweep {
        state["points"] = np.into();
    }
    // only when not the default, so that a CSV run's state is as before
    if opts.format != rows::Format::Csv {
        state["format"] = opts.format.name().into();
    }
    open_chunked_state(out, &state, opts.resume, STATE_WORDS, || {
        check_resume_format(out.staging(), opts.format)
    })?;
    let mut aggs: Vec<Aggregator> = specs.iter().map(Aggregator::new).collect();
    // the threshold ROC (a plain campaign's: the spec refuses it with a sweep)
    let mut roc_agg = spec.roc.as_ref().map(|r| RocAggregator::new(spec, r));
    let levels = spec.roc.as_ref().map_or(0, |r| r.scales.len());
    let mut roc_parts = Vec::new();
    let per_run = spec.policies.len() + 1;
    let runs_cols = rows::runs_columns(sweep);
    let faults_cols = rows::faults_columns(sweep);
    let (mut run_parts, mut fault_parts) = (Vec::new(), Vec::new());
    let mut start = range.start;
    let mut resumed = 0;
    progress(0, total, 0, true);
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
            let parsed = rows::parse_point_runs(
                &rp,
                &fp,
                (start, end),
                &spec.policies,
                sweep.then_some(np),
            )?;
            if let Some(ra) = roc_agg.as_mut() {
                let nf: Vec<usize> = parsed.iter().map(|(_, d, _)| d.faults.len()).collect();
                let roc_rows = parse_roc_runs(&rocp, (start, end), &spec.policies, levels, &nf)?;
                for ((_, draw, rows), rr) in parsed.iter().zip(&roc_rows) {
                    ra.add_run(draw, rows, rr);
                }
            }
            for (p, draw, rows) in parsed {
                aggs[p].add_run(&draw, &rows);
            }
            resumed += end - start;
        } else {
            let n = (end - start) as usize;
            // draws[p][k]: run start + k of point p
            let draws: Vec<Vec<RunDraw>> = specs
                .iter()
                .map(|s| (start..end).map(|r| draw_run(s, r)).collect())
                .collect();
            // metrics[p]: the lanes of point p, run by run
            let mut metrics: Vec<Vec<crate::engine::LaneMetrics>> = vec![Vec::new(); np];
            // the chunk's lanes finished so far, over its launch groups
            let (chunk_lanes, mut lanes_before, mut told) = (n * per_run * np, 0, 0);
            for g in &groups {
                let shared = g.len() > 1;
                let lanes: Vec<Lane> = g
                    .iter()
                    .flat_map(|&p| {
                        let settings = shared.then_some(LaneSettings {
                            thresholds: cfgs[p].template.thresholds,
                            noise_std: cfgs[p].noise_std,
                        });
                        Lane::of_runs_with(&draws[p], &spec.policies, settings)
                    })
                    .collect();
                let mut tick = |d: usize| {
                    // strictly inside the chunk: its ends are told as chunk ends
                    let runs = (lanes_before + d) * n / chunk_lanes;
                    if runs > told && runs < n {
                        told = runs;
                        progress(start - range.start + runs as u64, total, resumed, false);
                    }
                };
                let m = run_lanes_watched(backend, &cfgs[g[0]], &lanes, &mut tick)?;
                lanes_before += lanes.len();
                let mut m = m.into_iter();
                for &p in g {
                    metrics[p] = m.by_ref().take(n * per_run).collect();
                }
            }
            let mut run_records = Vec::with_capacity(n * np * spec.policies.len());
            let mut fault_recs = Vec::new();
            let mut all_roc = Vec::new();
            for k in 0..n {
                for p in 0..np {
                    let d = &draws[p][k];
                    let lane = &metrics[p][k * per_run..(k + 1) * per_run];
                    let rows: Vec<RunMetrics> = spec
                        .policies
                        .iter()
                        .enumerate()
                        .map(|(i, &pol)| {
                            run_metrics(
                                d,
                                pol,
                                &lane[i + 1],
                                &lane[0],
                                &specs[p].criteria,
                                &specs[p].params.geometry(),
                            )
                        })
                        .collect();
                    if let Some(ra) = roc_agg.as_mut() {
                        let rr: Vec<RocRow> = spec
                            .policies
                            .iter()
                            .enumerate()
                            .flat_map(|(i, &pol)| {
                                level_rows(
                                    d,
                                    pol,
                                    &lane[i + 1],
                                    &lane[0],
                                    &spec.criteria,
                                    &spec.params.geometry(),
                                )
                            })
                            .collect();
                        ra.add_run(d, &rows, &rr);
                        all_roc.extend(rr);
                    }
                    aggs[p].add_run(d, &rows);
                    let pt = sweep.then_some(p);
                    run_records.extend(rows.iter().map(|r| point_record(pt, runs_record(r))));
                    fault_recs.extend(fault_records(d).map(|r| point_record(pt, r)));
                }
            }
            out.write_durable(
                &faults_name,
                &rows::csv_records(&faults_cols, fault_recs.into_iter())?,
            )?;
            if roc_agg.is_some() {
                out.write_durable(
                    &roc_name,
                    &rows::csv_bytes(ROC_RUNS_COLUMNS, all_roc.iter().map(roc_record))?,
                )?;
            }
            out.write_durable(
                &runs_name,
                &rows::csv_records(&runs_cols, run_records.into_iter())?,
            )?;
        }
        run_parts.push(rp);
        fault_parts.push(fp);
        roc_parts.push(rocp);
        start = end;
        progress(start - range.start, total, resumed, true);
    }
    if opts.format.csv() {
        rows::concatenate(out, "runs.csv", &runs_cols, &run_parts)?;
        rows::concatenate(out, "faults.csv", &faults_cols, &fault_parts)?;
    }
    if opts.format.parquet() {
        let shard = opts.shard.unwrap_or((1, 1));
        let ident = rows::identity(spec, shard, (range.start, range.end));
        rows::write_parquet_pair(out, sweep, &ident, &run_parts, &fault_parts)?;
    }
    if roc_agg.is_some() {
        rows::concatenate(out, ROC_RUNS_FILE, &ROC_RUNS_COLUMNS, &roc_parts)?;
    }
    out.remove_dir("chunks", "removing chunks")?;
    out.remove_file("progress.json", "removing progress.json")?;
    let mut points: Vec<Vec<(Policy, PolicySummary)>> =
        aggs.into_iter().map(Aggregator::finish).collect();
    let policies = points[0].clone();
    if !sweep {
        points.clear();
    }
    let seconds = started.elapsed().as_secs_f64();
    let (detectability, points_detectability) = super::detectability::of_campaign(spec);
    Ok(CampaignResult {
        runs: range,
        policies,
        points,
        backend_kind: backend.kind(),
        adapter: backend.adapter(),
        seconds,
        resumed_runs: resumed,
        roc: roc_agg.map(RocAggregator::finish),
        detectability,
        points_detectability,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfgs(sweep: &str) -> Vec<BatchConfig> {
        let text = format!(
            "[campaign]\nname = \"g\"\nruns = 1\nseed = 1\nduration_s = 1.0\npolicies = [\"paper\"]\n[sweep]\n{sweep}"
        );
        let spec = CampaignSpec::parse(std::path::Path::new("g.toml"), &text).unwrap();
        spec.point_specs().iter().map(batch_config).collect()
    }

    #[test]
    fn thresholds_and_noise_share_a_launch_where_lanes_take_them() {
        let c = cfgs("\"fdi.r1\" = [0.5, 1.0]\n\"noise.current_std_a\" = [0.0, 0.01]\n");
        assert_eq!(launch_groups(&c, true), [vec![0, 1, 2, 3]]);
        assert_eq!(launch_groups(&c, false), [[0], [1], [2], [3]]);
        // mission criteria and fault ranges change no lane input: one launch
        let c = cfgs("\"mission.min_progress\" = [0.5, 0.6]\n");
        assert_eq!(launch_groups(&c, false), [vec![0, 1]]);
    }

    #[test]
    fn model_and_horizon_points_launch_apart() {
        let c = cfgs("\"vehicle.mass\" = [300.0, 300.0, 400.0]\n\"fdi.r1\" = [0.5, 1.0]\n");
        // the equal masses share, each mass apart
        assert_eq!(launch_groups(&c, true), [vec![0, 1, 2, 3], vec![4, 5]]);
        let c = cfgs("\"campaign.duration_s\" = [1.0, 0.5]\n");
        assert_eq!(launch_groups(&c, true), [[0], [1]]);
    }
}
