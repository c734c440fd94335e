//! What a command does from end to end, written once for every front end
//! (the CLI, the Python package): a campaign run into a folder, shards
//! merged into one. A front end parses its arguments, calls these, and
//! prints; the messages name its arguments through [`Names`].

use crate::bondgraph::FaultSignatureMatrix;
use crate::campaign::merge;
use crate::campaign::rows::{require_format, Format};
use crate::campaign::runner::{check_resumable, check_resume_format, open_chunked_state};
use crate::campaign::{run_campaign, CampaignResult, CampaignSpec, RunOptions};
use crate::engine::Backend;
pub use crate::error::Names;
use crate::report::campaign::write_campaign_reports;
use crate::store::{check_out_dir_named, OutputDir};
use crate::{Error, Result};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// `runs` and `seed` (a front end's overrides) applied to `spec`, and its
/// work checked for the runs of `shard` (`CampaignSpec::check_work`), as
/// `campaign run` and `campaign validate` do: the shard's run range. An
/// override's error names it as `names` spells it (`--runs 5`, `runs=5`);
/// the file's own `runs` is located in `source`.
pub fn apply_overrides(
    spec: &mut CampaignSpec,
    source: &Path,
    runs: Option<u64>,
    seed: Option<u64>,
    shard: Option<(u64, u64)>,
    allow_huge: bool,
    names: Names,
) -> Result<std::ops::Range<u64>> {
    if let Some((k, n)) = shard {
        if n == 0 || k == 0 || k > n {
            return Err(Error::usage(format!(
                "{}: expected K/N with 1 <= K <= N",
                names.arg("shard", format!("{k}/{n}"))
            )));
        }
    }
    if let Some(r) = runs {
        spec.runs = r;
    }
    if let Some(s) = seed {
        spec.seed = s;
    }
    let range = crate::campaign::shard_range(spec.runs, shard);
    spec.check_work(range.end - range.start, allow_huge)
        .map_err(|m| match runs {
            Some(r) => Error::usage(format!("{}: {m}", names.arg("runs", r))),
            None => Error::Input {
                path: source.to_path_buf(),
                line: spec.runs_location.0,
                column: spec.runs_location.1,
                message: format!("runs = {}: {m}", spec.runs),
            },
        })?;
    Ok(range)
}

/// A campaign to run into a folder.
#[derive(Clone, Copy)]
pub struct CampaignJob<'a> {
    /// The campaign, with the front end's overrides (runs, seed) applied and
    /// its work checked (`CampaignSpec::check_work`).
    pub spec: &'a CampaignSpec,
    /// The bytes the campaign was read from, stored as `campaign.toml`.
    pub campaign_toml: &'a [u8],
    /// The output folder: must not exist, unless `resume`.
    pub out: &'a Path,
    /// Continue an interrupted run in the folder's staging folder, or
    /// accept the folder when it is this campaign's finished result.
    pub resume: bool,
    /// `(k, n)`: this process runs shard k of n.
    pub shard: Option<(u64, u64)>,
    /// Runs per chunk (the unit of durability and of the cancel check).
    pub chunk_runs: usize,
    pub format: Format,
    pub names: Names,
}

/// How a campaign job ended.
pub enum CampaignDone {
    /// The folder held this campaign's finished result already (`resume`);
    /// nothing was run or written.
    Complete(PathBuf),
    /// A `[rare]` campaign ran; its result is committed in `dir`.
    Rare {
        dir: PathBuf,
        result: Box<crate::campaign::rare::RareResult>,
    },
    /// The campaign ran; its result is committed in `dir`.
    Ran {
        dir: PathBuf,
        result: Box<CampaignResult>,
        /// Seconds spent writing the reports (the run's are in `result`).
        report_seconds: f64,
    },
}

/// What a job tells its front end while it runs.
pub trait Progress {
    /// The backend is open and the staging folder holds `campaign.toml`.
    fn started(&mut self, _backend: &dyn Backend, _staging: &Path) {}
    /// After each chunk: `done` of `total` runs, `resumed` of them from an
    /// earlier process.
    fn chunk(&mut self, _done: u64, _total: u64, _resumed: u64) {}
    /// While a chunk runs, as its runs finish: `done` of `total` runs
    /// finished (not yet durable; the next [`Progress::chunk`] makes them so).
    fn running(&mut self, _done: u64, _total: u64) {}
}

/// No progress reported.
impl Progress for () {}

/// The checks of a campaign job that need no backend, in the order a user
/// meets them: the output folder's name, the format built in, and, where the
/// folder exists, whether it is this campaign's finished result (with
/// `resume`: then the job is [`CampaignDone::Complete`]) or refused.
/// Returns the finished folder, or `None` when the campaign is to run.
pub fn check_campaign(job: &CampaignJob) -> Result<Option<PathBuf>> {
    let (n, dir, spec) = (job.names, job.out, job.spec);
    check_out_dir_named(dir, n)?;
    if spec.rare.is_some() {
        return check_rare(job);
    }
    require_format(job.format)?;
    if job.resume && dir.exists() {
        // a requeued task whose shard finished already: check it is this one
        // (its manifest verified); any other existing folder is refused
        let want = job.shard.unwrap_or((1, 1));
        let info = finished_result(job, merge::shard_info(dir), want, spec.runs)?;
        if info.format != job.format {
            return Err(Error::usage(format!(
                "{}{}: {} holds a finished result written with {}{}; nothing was written",
                n.format,
                job.format.name(),
                dir.display(),
                n.format,
                info.format.name()
            )));
        }
        return Ok(Some(dir.to_path_buf()));
    }
    if dir.exists() {
        return Err(Error::usage(format!(
            "{}{}: the folder exists already",
            n.out,
            dir.display()
        )));
    }
    if job.resume {
        check_resume_format(&OutputDir::staging_of(dir)?, job.format)?;
    }
    Ok(None)
}

/// Runs a campaign into its folder: [`check_campaign`], the staging folder
/// (locked; resumed from its complete chunks with `resume`), `campaign.toml`,
/// the run on the backend that `open_backend` opens (only once the checks
/// pass), the reports, and the commit. `cancel` stops the run at the next
/// chunk boundary ([`Error::Interrupted`]; a resumable staging folder is
/// kept).
pub fn run_campaign_into(
    job: &CampaignJob,
    open_backend: impl FnOnce() -> Result<Box<dyn Backend>>,
    cancel: &AtomicBool,
    progress: &mut dyn Progress,
) -> Result<CampaignDone> {
    if job.spec.rare.is_some() {
        return run_rare_into(job, open_backend, cancel, progress);
    }
    if let Some(dir) = check_campaign(job)? {
        return Ok(CampaignDone::Complete(dir));
    }
    let spec = job.spec;
    let backend = open_backend()?;
    // the report's structural prediction, from the shipped wheel model
    let fsm = crate::bondgraph::wheel_fsm()?;
    let out = OutputDir::resumable_named(job.out, job.resume, job.names)?;
    if job.resume {
        check_resumable(spec, &out)?;
    }
    // the bytes that were checked, not the file read again: the stored copy
    // is the campaign that ran (and the only copy of one read from stdin)
    out.write("campaign.toml", job.campaign_toml)?;
    progress.started(backend.as_ref(), out.staging());
    let opts = RunOptions {
        shard: job.shard,
        chunk_runs: job.chunk_runs,
        resume: job.resume,
        format: job.format,
    };
    let result = run_campaign(
        spec,
        backend.as_ref(),
        &opts,
        &out,
        cancel,
        &mut |d, t, r, chunk_end| {
            if chunk_end {
                progress.chunk(d, t, r)
            } else {
                progress.running(d, t)
            }
        },
    )?;
    let t_reports = std::time::Instant::now();
    write_campaign_reports(spec, &result, job.shard.unwrap_or((1, 1)), &fsm, &out)?;
    let dir = out.commit()?;
    Ok(CampaignDone::Ran {
        dir,
        result: Box::new(result),
        report_seconds: t_reports.elapsed().as_secs_f64(),
    })
}

/// The finished result `info` (a shard's, read from `job.out` and verified
/// against its manifest) checked to be this campaign's, seed's, shard
/// `want`'s and run count `runs`'s, for a `resume` that finds it in place;
/// any other folder is refused.
fn finished_result(
    job: &CampaignJob,
    info: Result<merge::ShardInfo>,
    want: (u64, u64),
    runs: u64,
) -> Result<merge::ShardInfo> {
    let (n, dir, spec) = (job.names, job.out, job.spec);
    let info = info.map_err(|e| {
        Error::usage(format!(
            "{}: {}{} exists and is not a finished result of this campaign ({e}); nothing was written",
            n.resume,
            n.out,
            dir.display()
        ))
    })?;
    if info.sha256 != spec.sha256
        || info.seed != spec.seed
        || (info.k, info.n) != want
        || info.campaign_runs != runs
    {
        return Err(Error::usage(format!(
            "{}: {} holds a finished result of another campaign, seed, run count or shard",
            n.resume,
            dir.display()
        )));
    }
    Ok(info)
}

/// [`check_campaign`] of a `[rare]` campaign: a new folder (with
/// `resume`, its staging folder may hold an interrupted run's), or with
/// `resume` a shard's finished folder of this campaign, seed and shard (a
/// requeued task whose shard finished already: returned, nothing to run).
fn check_rare(job: &CampaignJob) -> Result<Option<PathBuf>> {
    let (n, dir, spec) = (job.names, job.out, job.spec);
    check_out_dir_named(dir, n)?;
    if let (true, Some(want), Some(runs), true) = (
        job.resume,
        job.shard,
        spec.rare.as_ref().map(|r| r.max_runs),
        dir.exists(),
    ) {
        let info = merge::rare_shard_info(dir).map(|(info, _)| info);
        finished_result(job, info, want, runs)?;
        return Ok(Some(dir.to_path_buf()));
    }
    check_new_out(dir, n).map(|()| None)
}

/// An output folder's name checked, and refused where it exists: a run
/// that cannot resume writes a new folder.
fn check_new_out(out: &Path, n: Names) -> Result<()> {
    check_out_dir_named(out, n)?;
    if out.exists() {
        return Err(Error::usage(format!(
            "{}{}: the folder exists already",
            n.out,
            out.display()
        )));
    }
    Ok(())
}

/// Where a `[rare]` run keeps its adaptation (`rare_adapted.json`, exact
/// bit patterns) and its final stage's chunks (`chunks/START.rare_runs.csv`,
/// records without a header), durably, in the output's staging folder.
struct StagedRare<'a> {
    out: &'a OutputDir,
    spec: &'a CampaignSpec,
    resume: bool,
    /// How the front end spells the resume switch.
    resume_name: &'static str,
}

use crate::campaign::rare::ADAPTED_FILE as RARE_ADAPTED;

fn rare_chunk_name(start: u64) -> String {
    format!("chunks/{start:012}.rare_runs.csv")
}

impl crate::campaign::rare::RareStore for StagedRare<'_> {
    fn adapted(
        &mut self,
        m: &crate::campaign::spec::FaultModel,
    ) -> Result<
        Option<(
            crate::campaign::rare::Proposal,
            Vec<crate::campaign::rare::Stage>,
        )>,
    > {
        let p = self.out.path(RARE_ADAPTED);
        if !self.resume || !p.exists() {
            return Ok(None);
        }
        std::fs::read(&p)
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .and_then(|v| crate::campaign::rare::adapted_from_json(m, &v))
            .map(Some)
            .ok_or_else(|| {
                Error::usage(format!(
                    "{}: not an adaptation of this campaign",
                    p.display()
                ))
            })
    }

    fn keep_adapted(
        &mut self,
        q: &crate::campaign::rare::Proposal,
        stages: &[crate::campaign::rare::Stage],
    ) -> Result<()> {
        let v = crate::campaign::rare::adapted_json(q, stages);
        self.out
            .write_durable(RARE_ADAPTED, v.to_string().as_bytes())
    }

    fn chunk(&mut self, start: u64, n: u64) -> Result<Option<Vec<crate::campaign::rows::RareRow>>> {
        let p = self.out.path(&rare_chunk_name(start));
        if !self.resume || !p.exists() {
            return Ok(None);
        }
        crate::campaign::rows::parse_rare_chunk(&p, start, n, &self.spec.policies).map(Some)
    }

    fn keep_chunk(
        &mut self,
        start: u64,
        rows: &[(crate::campaign::rows::RareRow, &[crate::faults::Fault])],
    ) -> Result<()> {
        let name = rare_chunk_name(start);
        let mut w = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(Vec::new());
        let err = |e: csv::Error| Error::csv(format!("writing {name}"), e);
        for (r, f) in rows {
            w.write_record(crate::campaign::rows::rare_record(r, f))
                .map_err(err)?;
        }
        let bytes = w
            .into_inner()
            .map_err(|e| Error::io(format!("writing {name}"), e.into_error()))?;
        self.out.write_durable(&name, &bytes)
    }

    fn interrupted(&self) -> String {
        format!(
            "interrupted: the completed adaptation and chunks are kept in {}; run again with {} to continue",
            self.out.staging().display(),
            self.resume_name
        )
    }
}

/// [`run_campaign_into`] for a `[rare]` campaign (`campaign::rare`): the
/// adaptation and each chunk of the final stage kept durably in the
/// staging folder, so that `resume` continues an interrupted run with the
/// rows and estimate an uninterrupted one gives; at the end
/// `rare_runs.csv` (the chunks in order), `summary.json`, `rare.svg`,
/// `report.html` and the manifest, then the commit. A shard `K/N` repeats
/// the adaptation, runs its slice of all `max_runs` final runs (no early
/// stop). `rare_adapted.json` (the exact adaptation) stays in every
/// folder: `campaign merge` compares the shards', `campaign replay` draws a
/// final run from it. `progress` hears the final stage's runs as chunks.
fn run_rare_into(
    job: &CampaignJob,
    open_backend: impl FnOnce() -> Result<Box<dyn Backend>>,
    cancel: &AtomicBool,
    progress: &mut dyn Progress,
) -> Result<CampaignDone> {
    use crate::campaign::rows::{RARE_RUNS_COLUMNS, RARE_RUNS_FILE};
    let (n, spec) = (job.names, job.spec);
    if let Some(dir) = check_rare(job)? {
        return Ok(CampaignDone::Complete(dir));
    }
    let backend = open_backend()?;
    let out = OutputDir::resumable_named(job.out, job.resume, n)?;
    if job.resume {
        check_resumable(spec, &out)?;
    }
    // what the kept chunks depend on: a resumed run must be this one
    let state = serde_json::json!({
        "campaign_sha256": spec.sha256,
        "seed": spec.seed,
        "policies": spec.policies.iter().map(|p| crate::reconfig::ReconfigurationPolicy::name(p)).collect::<Vec<_>>(),
        "rare": true,
        "shard": job.shard.map(|(k, m)| [k, m]),
    });
    open_chunked_state(
        &out,
        &state,
        job.resume,
        "campaign, seed, shard or policy list",
        || Ok(()),
    )?;
    out.write("campaign.toml", job.campaign_toml)?;
    progress.started(backend.as_ref(), out.staging());
    let mut store = StagedRare {
        out: &out,
        spec,
        resume: job.resume,
        resume_name: n.resume,
    };
    let result = crate::campaign::rare::run_rare_shard(
        spec,
        job.shard,
        backend.as_ref(),
        cancel,
        &mut |done, total, resumed| progress.chunk(done, total, resumed),
        &mut store,
    )?;
    // rare_runs.csv: the header, then the final stage's chunks in order
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(RARE_RUNS_COLUMNS)
        .map_err(|e| Error::csv(format!("writing {RARE_RUNS_FILE}"), e))?;
    let mut bytes = w
        .into_inner()
        .map_err(|e| Error::io(format!("writing {RARE_RUNS_FILE}"), e.into_error()))?;
    let mut start = result.final_range.start;
    while start < result.final_range.end {
        let p = out.path(&rare_chunk_name(start));
        bytes.extend(
            std::fs::read(&p).map_err(|e| Error::io(format!("reading {}", p.display()), e))?,
        );
        start += spec.rare.as_ref().map_or(1, |r| r.chunk_runs());
    }
    out.write_durable(RARE_RUNS_FILE, &bytes)?;
    out.remove_dir("chunks", "removing chunks")?;
    out.remove_file("progress.json", "removing progress.json")?;
    // rare_adapted.json stays: a merge compares the shards', and a replay
    // draws a final run from its exact proposal
    crate::report::rare::write_rare_reports(spec, &result, &out)?;
    let dir = out.commit()?;
    Ok(CampaignDone::Rare {
        dir,
        result: Box::new(result),
    })
}

/// A worst-case search to run into a new folder (`campaign search`).
#[derive(Clone, Copy)]
pub struct SearchJob<'a> {
    pub spec: &'a CampaignSpec,
    /// The bytes the campaign was read from, stored as `campaign.toml`.
    pub campaign_toml: &'a [u8],
    pub settings: &'a crate::campaign::search::SearchSettings,
    /// The output folder: must not exist.
    pub out: &'a Path,
    pub names: Names,
}

/// The checks of a search job that need no backend: the output folder's
/// name, and that it does not exist.
pub fn check_search(job: &SearchJob) -> Result<()> {
    check_new_out(job.out, job.names)
}

/// Runs a worst-case search (`campaign::search`) into `job.out`: both
/// methods on the budget, then `runs.csv` (the found runs' rows, which
/// `campaign replay` compares), `search.csv`, `summary.json`,
/// `search.svg`, `report.html` and the manifest, committed at the end (an
/// interrupted or failed search leaves nothing). `progress` hears the runs
/// done of both methods as chunks.
pub fn run_search_into(
    job: &SearchJob,
    open_backend: impl FnOnce() -> Result<Box<dyn Backend>>,
    cancel: &AtomicBool,
    progress: &mut dyn Progress,
) -> Result<crate::campaign::search::SearchResult> {
    use crate::campaign::rows::{runs_record, RUNS_COLUMNS};
    use crate::campaign::search::{run_search, search_record, SEARCH_COLUMNS, SEARCH_FILE};
    check_search(job)?;
    let backend = open_backend()?;
    let out = OutputDir::create_named(job.out, job.names)?;
    out.write("campaign.toml", job.campaign_toml)?;
    progress.started(backend.as_ref(), out.staging());
    let result = run_search(
        job.spec,
        job.settings,
        backend.as_ref(),
        cancel,
        &mut |done, total| progress.chunk(done, total, 0),
    )?;
    let csv_of = |name: &str, header: &[&str], rows: Vec<Vec<String>>| -> Result<()> {
        let mut w = csv::Writer::from_writer(Vec::new());
        let err = |e: csv::Error| Error::csv(format!("writing {name}"), e);
        w.write_record(header).map_err(err)?;
        for r in rows {
            w.write_record(r).map_err(err)?;
        }
        let bytes = w
            .into_inner()
            .map_err(|e| Error::io(format!("writing {name}"), e.into_error()))?;
        out.write(name, &bytes)
    };
    let found = || {
        result.methods.iter().flat_map(|m| {
            m.top
                .iter()
                .enumerate()
                .map(move |(i, f)| (m.method, i + 1, f))
        })
    };
    csv_of(
        "runs.csv",
        &RUNS_COLUMNS,
        found()
            .map(|(_, _, f)| runs_record(&f.row).to_vec())
            .collect(),
    )?;
    csv_of(
        SEARCH_FILE,
        &SEARCH_COLUMNS,
        found()
            .map(|(m, rank, f)| search_record(m, rank, f).to_vec())
            .collect(),
    )?;
    crate::report::search::write_search_reports(job.spec, &result, &out)?;
    out.commit()?;
    Ok(result)
}

/// Shards merged into one result.
pub struct Merged {
    pub spec: CampaignSpec,
    pub result: CampaignResult,
    pub dir: PathBuf,
    pub shards: usize,
}

/// What a merge wrote: a plain campaign's shards, or a `[rare]`
/// campaign's.
pub enum MergeDone {
    Campaign(Box<Merged>),
    Rare {
        spec: Box<CampaignSpec>,
        result: Box<crate::campaign::rare::RareResult>,
        dir: PathBuf,
        shards: usize,
    },
}

impl MergeDone {
    /// The merged folder.
    pub fn dir(&self) -> &Path {
        match self {
            MergeDone::Campaign(m) => &m.dir,
            MergeDone::Rare { dir, .. } => dir,
        }
    }
}

/// Merges the shard folders `dirs` into `out`: every check first (the
/// output folder, each shard's manifest, that they are exactly the shards of
/// one campaign, the format: `format` or the shards' own), then the rows,
/// recomputed statistics, the reports and the commit; the result is
/// byte-identical to the unsharded run's. The shards of a `[rare]`
/// campaign (its first folder says so) merge by [`merge::merge_rare`]
/// (its rows are CSV only).
pub fn merge_into(
    dirs: &[PathBuf],
    out: &Path,
    format: Option<Format>,
    names: Names,
) -> Result<MergeDone> {
    check_out_dir_named(out, names)?;
    merge::check_out(dirs, out, names)?;
    if dirs.first().is_some_and(|d| merge::holds_rare(d)) {
        if let Some(f) = format.filter(|f| *f != Format::Csv) {
            return Err(Error::usage(format!(
                "{}{}: a [rare] campaign's rows (rare_runs.csv) are CSV only",
                names.format,
                f.name()
            )));
        }
        let shards = dirs
            .iter()
            .map(|d| merge::rare_shard_info(d))
            .collect::<Result<Vec<_>>>()?;
        let n = shards.len();
        let staged = OutputDir::create_named(out, names)?;
        let (spec, result) = merge::merge_rare(shards, &staged)?;
        crate::report::rare::write_rare_reports(&spec, &result, &staged)?;
        let dir = staged.commit()?;
        return Ok(MergeDone::Rare {
            spec: Box::new(spec),
            result: Box::new(result),
            dir,
            shards: n,
        });
    }
    let shards = dirs
        .iter()
        .map(|d| merge::shard_info(d))
        .collect::<Result<Vec<_>>>()?;
    let shards = merge::check_shards(shards)?;
    let format = format.unwrap_or_else(|| merge::default_format(&shards));
    require_format(format)?;
    let n = shards.len();
    let fsm: FaultSignatureMatrix = crate::bondgraph::wheel_fsm()?;
    let staged = OutputDir::create_named(out, names)?;
    let (spec, result) = merge::merge(shards, &staged, format)?;
    write_campaign_reports(&spec, &result, (1, 1), &fsm, &staged)?;
    let dir = staged.commit()?;
    Ok(MergeDone::Campaign(Box::new(Merged {
        spec,
        result,
        dir,
        shards: n,
    })))
}
