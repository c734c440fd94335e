//! `platoon campaign run FILE`.

use super::{BackendChoice, CpuKernelChoice, GpuMappingChoice};
use platoon::campaign::rows::Format;
use platoon::campaign::{merge, CampaignSpec};
use platoon::engine::cpu::{CpuBackend, CpuKernel};
use platoon::engine::Backend;
use platoon::jobs::{self, CampaignDone, CampaignJob, Names};
use platoon::reconfig::ReconfigurationPolicy;
use platoon::report;
use platoon::store;
use platoon::Error;
use std::io::{IsTerminal, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(clap::Subcommand, Debug)]
pub enum CampaignCommand {
    /// Runs a Monte Carlo fault campaign described by a TOML file.
    Run(RunArgs),
    /// Checks a campaign file as `run` does and estimates its time; writes nothing.
    Validate(ValidateArgs),
    /// Merges shard outputs into the result a single run would have given.
    Merge(MergeArgs),
    /// Re-creates one run of a finished or merged campaign output and
    /// records it in full (timeseries.csv, summary.json, plots), as `scenario` does.
    Replay(ReplayArgs),
    /// Finds the smallest thresholds (r1, r2) whose false-alarm rate's upper
    /// confidence bound meets a target, from fault-free runs under the
    /// file's noise and spread, then runs the file's campaign with them (in
    /// memory, on the CPU backend) and prints its detection figures. Prints
    /// an [fdi] TOML snippet (figures as # comments) or, with --json, a
    /// JSON object; writes no file.
    Calibrate(CalibrateArgs),
    /// Searches the campaign's fault draws for its most severe runs toward
    /// an event (the cross-entropy method as an optimiser), beside random
    /// search on the same budget; writes the found runs (replayable with
    /// `campaign replay`), summary.json, search.svg and report.html.
    Search(SearchArgs),
}

#[derive(clap::Args, Debug)]
pub struct SearchArgs {
    /// The campaign file (as for `campaign run`; `-` reads stdin); it needs
    /// [faults]. Its [rare] table, if any, gives the defaults of --event and
    /// --policy and the cross-entropy settings.
    file: PathBuf,
    /// The event to drive toward: collision, lane_departure or failed
    /// (default: the file's [rare] event, else failed).
    #[arg(long)]
    event: Option<String>,
    /// The policy whose margin is minimised (default: the file's [rare]
    /// policy, else the lowest over the campaign's policies).
    #[arg(long)]
    policy: Option<String>,
    /// Runs per method, 1 to 10,000,000.
    #[arg(long, default_value_t = 10_000, allow_hyphen_values = true, value_parser = super::positive_u64)]
    budget: u64,
    /// Most severe runs kept per method, 1 to 1000.
    #[arg(long, default_value_t = 10, allow_hyphen_values = true, value_parser = super::positive_u64)]
    top: u64,
    /// Overrides the file's seed.
    #[arg(long, allow_hyphen_values = true, value_parser = super::non_negative_u64)]
    seed: Option<u64>,
    /// Output folder (default: a new folder under results/).
    #[arg(short, long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    engine: EngineArgs,
    /// Writes summary.json's content to stdout instead of the table.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args, Debug)]
pub struct CalibrateArgs {
    /// The campaign file (as for `campaign run`; `-` reads stdin). Its
    /// [fdi] r1 and r2 give the thresholds' ratio, its debounce (at most
    /// 64 here) is kept.
    file: PathBuf,
    /// The false-alarm rate (runs with a false alarm) to meet, in (0, 1).
    #[arg(long, allow_hyphen_values = true, value_parser = open_unit)]
    false_alarm_rate: f64,
    /// Confidence of the one-sided upper Wilson bound that must meet the
    /// rate, in (0.5, 1); the stated interval is two-sided at this level.
    #[arg(long, default_value_t = 0.95, allow_hyphen_values = true, value_parser = confidence)]
    confidence: f64,
    /// Runs (fault-free for the calibration, then of the campaign);
    /// default: the file's.
    #[arg(long, allow_hyphen_values = true, value_parser = super::positive_u64)]
    runs: Option<u64>,
    /// Overrides the file's seed (both passes).
    #[arg(long, allow_hyphen_values = true, value_parser = super::non_negative_u64)]
    seed: Option<u64>,
    /// CPU threads, 1 to 1024 (default: all). Calibration runs on the CPU backend.
    #[arg(short = 'j', long, allow_hyphen_values = true, value_parser = super::thread_count)]
    threads: Option<usize>,
    /// Prints a JSON object instead of the TOML snippet.
    #[arg(long)]
    json: bool,
}

fn open_unit(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(x) if x > 0.0 && x < 1.0 => Ok(x),
        Ok(x) => Err(format!("expected a rate strictly between 0 and 1, got {x}")),
        Err(_) => Err("expected a rate strictly between 0 and 1".into()),
    }
}

fn confidence(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(x) if x > 0.5 && x < 1.0 => Ok(x),
        Ok(x) => Err(format!(
            "expected a confidence level strictly between 0.5 and 1, got {x}"
        )),
        Err(_) => Err("expected a confidence level strictly between 0.5 and 1".into()),
    }
}

#[derive(clap::Args, Debug)]
pub struct ReplayArgs {
    /// A finished or merged campaign output folder (its manifest is verified).
    dir: PathBuf,
    /// The run index (0-based, as in runs.csv).
    #[arg(long, allow_hyphen_values = true, value_parser = super::non_negative_u64)]
    run: u64,
    /// The policy (default: the campaign's first).
    #[arg(long)]
    policy: Option<String>,
    /// The sweep point (0-based, as in points.csv): required of a campaign
    /// with a [sweep], refused otherwise.
    #[arg(long, allow_hyphen_values = true, value_parser = super::non_negative_u64)]
    point: Option<u64>,
    /// Output folder (default: a new folder under results/).
    #[arg(short, long)]
    out: Option<PathBuf>,
    /// Skip the SVG plots.
    #[arg(long)]
    no_plots: bool,
}

#[derive(clap::Args, Debug)]
pub struct MergeArgs {
    /// Shard output folders (any order).
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Output folder.
    #[arg(short, long)]
    out: PathBuf,
    /// Row files to write: runs.csv and faults.csv, runs.parquet and
    /// faults.parquet, or both (default: the shards' own; their union when
    /// they differ).
    #[arg(long, value_enum)]
    format: Option<FormatChoice>,
}

/// `--format`: which row files a campaign output holds.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum FormatChoice {
    Csv,
    Parquet,
    Both,
}

impl From<FormatChoice> for Format {
    fn from(f: FormatChoice) -> Format {
        match f {
            FormatChoice::Csv => Format::Csv,
            FormatChoice::Parquet => Format::Parquet,
            FormatChoice::Both => Format::Both,
        }
    }
}

/// The campaign and the flags that change which runs are taken on: shared
/// by `run` and `validate`, so that both check the same way.
#[derive(clap::Args, Debug)]
pub struct CampaignInput {
    /// The campaign file: TOML with a [campaign] table (name, runs, seed,
    /// duration_s, policies) and optional [vehicle], [vehicle.motor],
    /// [platoon], [spread], [lead], [faults], [noise], [fdi] (with an
    /// optional `roc` threshold ROC), [mission], [control] and [sweep] (a
    /// grid or zip of settings on paired draws) tables; unknown keys are errors (every key:
    /// docs/campaigns.md in the source repository). `-` reads it from
    /// stdin (a file named `-` is `./-`).
    file: PathBuf,
    /// Overrides the file's run count.
    #[arg(long, allow_hyphen_values = true, value_parser = super::positive_u64)]
    runs: Option<u64>,
    /// Overrides the file's seed.
    #[arg(long, allow_hyphen_values = true, value_parser = super::non_negative_u64)]
    seed: Option<u64>,
    /// Runs only the K-th of N contiguous slices of run indices (K from 1 to N).
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Takes K/N from the environment: SLURM_ARRAY_TASK_ID with SLURM_ARRAY_TASK_COUNT
    /// (or SLURM_ARRAY_TASK_MIN/MAX), or JOB_COMPLETION_INDEX (0-based) with --shard-count.
    #[arg(long, conflicts_with = "shard")]
    shard_from_env: bool,
    /// N for --shard-from-env when the environment does not give it (Kubernetes Indexed Jobs).
    #[arg(long, value_name = "N", allow_hyphen_values = true, value_parser = super::positive_u64)]
    shard_count: Option<u64>,
    /// Takes on more than 10,000,000 runs in this one process (splitting
    /// the campaign with --shard K/N and merging is the better way).
    #[arg(long)]
    allow_huge: bool,
}

/// The backend flags, shared by `run` and `validate`.
#[derive(clap::Args, Debug, Clone)]
pub struct EngineArgs {
    /// The compute backend.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    backend: BackendChoice,
    /// CPU threads, 1 to 1024 (default: all).
    #[arg(short = 'j', long, allow_hyphen_values = true, value_parser = super::thread_count)]
    threads: Option<usize>,
    /// CPU kernel; all give bit-identical results.
    #[arg(long, value_enum, default_value_t = CpuKernelChoice::Auto)]
    cpu_kernel: CpuKernelChoice,
    /// GPU: one invocation per platoon or per vehicle; both give the same results.
    #[arg(long, value_enum, default_value_t = GpuMappingChoice::Lane)]
    gpu_mapping: GpuMappingChoice,
}

#[derive(clap::Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    input: CampaignInput,
    /// Output folder (default: a new folder under results/).
    #[arg(short, long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    engine: EngineArgs,
    /// Continues an interrupted run into the same --out folder from its complete chunks.
    #[arg(long, requires = "out")]
    resume: bool,
    /// Runs per chunk, 1 to 1,000,000 (default or 0: the backend's choice).
    #[arg(long, default_value_t = 0, allow_hyphen_values = true,
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(0..=MAX_CHUNK))]
    chunk: usize,
    /// Writes summary.json's content to stdout instead of the table (progress
    /// and the results folder on stderr).
    #[arg(long)]
    json: bool,
    /// Row files: runs.csv and faults.csv, runs.parquet and faults.parquet
    /// (typed columns), or both.
    #[arg(long, value_enum, default_value_t = FormatChoice::Csv)]
    format: FormatChoice,
}

#[derive(clap::Args, Debug)]
pub struct ValidateArgs {
    #[command(flatten)]
    input: CampaignInput,
    #[command(flatten)]
    engine: EngineArgs,
    /// Seconds the calibration's measured batch should at least take
    /// (more: a steadier estimate), from 0.01 to 60.
    #[arg(long, default_value_t = 0.3, allow_hyphen_values = true,
          value_parser = calibration_seconds)]
    calibrate_s: f64,
}

fn calibration_seconds(s: &str) -> Result<f64, String> {
    let x = super::positive_f64(s)?;
    if !(0.01..=60.0).contains(&x) {
        return Err(format!(
            "expected a number of seconds from 0.01 to 60, got {x}"
        ));
    }
    Ok(x)
}

/// A campaign read and checked, with the runs this process takes on.
struct Prepared {
    spec: CampaignSpec,
    /// What names the source in messages: the path, or `<stdin>`.
    source: PathBuf,
    /// The bytes read (stored as the output's campaign.toml).
    bytes: Vec<u8>,
    shard: Option<(u64, u64)>,
    range: std::ops::Range<u64>,
}

/// Reads the campaign (a file, or stdin for `-`) once and validates it.
fn load(file: &Path) -> Result<(CampaignSpec, PathBuf, Vec<u8>), Error> {
    let (source, read) = if file.as_os_str() == "-" {
        let mut b = Vec::new();
        let r = std::io::stdin().lock().read_to_end(&mut b).map(|_| b);
        (PathBuf::from("<stdin>"), r)
    } else {
        (file.to_path_buf(), std::fs::read(file))
    };
    let bytes = read.map_err(|e| Error::Input {
        path: source.clone(),
        line: 1,
        column: 1,
        message: format!("cannot read: {e}"),
    })?;
    let spec = CampaignSpec::from_bytes(&source, &bytes)?;
    Ok((spec, source, bytes))
}

/// The overrides, the shard and the work limit, applied as `run` applies them.
fn prepare(
    input: &CampaignInput,
    (mut spec, source, bytes): (CampaignSpec, PathBuf, Vec<u8>),
) -> Result<Prepared, Error> {
    let shard = if input.shard_from_env {
        Some(shard_from_env(
            |k| std::env::var(k).ok(),
            input.shard_count,
        )?)
    } else {
        input.shard.as_deref().map(parse_shard).transpose()?
    };
    let range = jobs::apply_overrides(
        &mut spec,
        &source,
        input.runs,
        input.seed,
        shard,
        input.allow_huge,
        Names::CLI,
    )?;
    Ok(Prepared {
        spec,
        source,
        bytes,
        shard,
        range,
    })
}

/// Most runs per chunk (`--chunk`): a chunk's draws and rows are in memory.
const MAX_CHUNK: u64 = 1_000_000;

/// `(K, N)` from the variables of a Slurm job array or a Kubernetes Indexed Job.
pub fn shard_from_env(
    var: impl Fn(&str) -> Option<String>,
    count: Option<u64>,
) -> Result<(u64, u64), Error> {
    let num = |k: &str| -> Result<Option<u64>, Error> {
        match var(k) {
            None => Ok(None),
            Some(v) => v.trim().parse().map(Some).map_err(|_| {
                Error::usage(format!(
                    "--shard-from-env: {k}={v} is not a non-negative integer"
                ))
            }),
        }
    };
    let (k, n) = if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
        let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let n = match (count, num("SLURM_ARRAY_TASK_COUNT")?, num("SLURM_ARRAY_TASK_MAX")?) {
            (Some(n), _, _) => n,
            (None, Some(c), _) => c,
            (None, None, Some(max)) => max + 1 - min,
            _ => {
                return Err(Error::usage(
                    "--shard-from-env: SLURM_ARRAY_TASK_ID is set but neither SLURM_ARRAY_TASK_COUNT nor SLURM_ARRAY_TASK_MAX (nor --shard-count)",
                ))
            }
        };
        let k = id.checked_sub(min).ok_or_else(|| {
            Error::usage(format!(
                "--shard-from-env: SLURM_ARRAY_TASK_ID={id} is below SLURM_ARRAY_TASK_MIN={min}"
            ))
        })? + 1;
        if n == 0 {
            return Err(Error::usage(
                "--shard-from-env: the array has no tasks (a shard count of 0)",
            ));
        }
        if k > n {
            return Err(Error::usage(format!(
                "--shard-from-env: SLURM_ARRAY_TASK_ID={id} is outside an array of {n} tasks \
                 starting at {min} (SLURM_ARRAY_TASK_MIN{}): expected a task id from {min} to {}",
                if var("SLURM_ARRAY_TASK_MIN").is_some() {
                    ""
                } else {
                    " unset, taken as 0"
                },
                min + n - 1
            )));
        }
        (k, n)
    } else if let Some(idx) = num("JOB_COMPLETION_INDEX")? {
        let n = count.ok_or_else(|| {
            Error::usage("--shard-from-env: JOB_COMPLETION_INDEX needs --shard-count N")
        })?;
        if idx >= n {
            return Err(Error::usage(format!(
                "--shard-from-env: JOB_COMPLETION_INDEX={idx} (0-based) is not below --shard-count {n}: \
                 expected an index from 0 to {}",
                n.saturating_sub(1)
            )));
        }
        (idx + 1, n)
    } else {
        return Err(Error::usage(
            "--shard-from-env: neither SLURM_ARRAY_TASK_ID nor JOB_COMPLETION_INDEX is set",
        ));
    };
    if n == 0 || k == 0 || k > n {
        return Err(Error::usage(format!(
            "--shard-from-env: shard {k}/{n} is out of range"
        )));
    }
    Ok((k, n))
}

fn parse_shard(s: &str) -> Result<(u64, u64), Error> {
    let bad = || {
        Error::usage(format!(
            "--shard {s}: expected K/N with 1 <= K <= N, e.g. 2/8"
        ))
    };
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let (k, n): (u64, u64) = (
        k.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if n == 0 || k == 0 || k > n {
        return Err(bad());
    }
    Ok((k, n))
}

/// Chooses the backend for `--backend`.
pub fn select_backend(
    kind: BackendChoice,
    threads: Option<usize>,
    cpu_kernel: CpuKernel,
    mapping: GpuMappingChoice,
) -> Result<Box<dyn Backend>, Error> {
    match kind {
        BackendChoice::Cpu => Ok(Box::new(CpuBackend::with_kernel(threads, cpu_kernel)?)),
        BackendChoice::Gpu => {
            let b = gpu_backend(false, mapping)?;
            if let Some(w) = software_warning(b.as_ref()) {
                eprintln!("{w}");
            }
            Ok(b)
        }
        // hardware only: auto never takes a software adapter over the CPU
        BackendChoice::Auto => match gpu_backend(true, mapping) {
            Ok(b) => Ok(b),
            Err(e) => {
                detail!("--backend auto: no hardware GPU ({e}); using the CPU");
                Ok(Box::new(CpuBackend::with_kernel(threads, cpu_kernel)?))
            }
        },
    }
}

/// The backend of `engine`, with its choice and set-up time under `-v`.
fn open_backend(engine: &EngineArgs) -> Result<Box<dyn Backend>, Error> {
    let cpu_kernel = engine.cpu_kernel.kernel()?;
    let t = std::time::Instant::now();
    let backend = select_backend(
        engine.backend,
        engine.threads,
        cpu_kernel,
        engine.gpu_mapping,
    )?;
    detail!(
        "backend: {} ({}{}), preferred batch {} lanes, opened in {:.3} s",
        backend.kind(),
        backend.adapter(),
        if backend.software() { ", software" } else { "" },
        backend.preferred_batch(),
        t.elapsed().as_secs_f64()
    );
    Ok(backend)
}

/// The warning `--backend gpu` prints when its choice is a software adapter
/// (chosen only when there is no hardware one).
fn software_warning(b: &dyn Backend) -> Option<String> {
    platoon::engine::software_adapter_note(b, Names::CLI).map(|m| format!("warning: {m}"))
}

#[cfg(feature = "gpu")]
fn gpu_backend(
    require_hardware: bool,
    mapping: GpuMappingChoice,
) -> Result<Box<dyn Backend>, Error> {
    use platoon::engine::gpu_backend::{GpuBackend, GpuOptions};
    Ok(Box::new(GpuBackend::new(require_hardware)?.with_options(
        GpuOptions {
            mapping: mapping.mapping(),
            ..GpuOptions::default()
        },
    )))
}

#[cfg(not(feature = "gpu"))]
fn gpu_backend(
    _require_hardware: bool,
    _mapping: GpuMappingChoice,
) -> Result<Box<dyn Backend>, Error> {
    Err(Error::Other(
        "this build has no GPU backend (built without the `gpu` feature)".into(),
    ))
}

pub fn run(cmd: CampaignCommand) -> Result<(), Error> {
    match cmd {
        CampaignCommand::Run(a) => run_cmd(a),
        CampaignCommand::Validate(a) => validate_cmd(a),
        CampaignCommand::Merge(a) => merge_cmd(a),
        CampaignCommand::Replay(a) => replay_cmd(a),
        CampaignCommand::Calibrate(a) => calibrate_cmd(a),
        CampaignCommand::Search(a) => search_cmd(a),
    }
}

/// `campaign calibrate`: thresholds for a false-alarm rate, then their
/// detection figures on the file's faults; stdout only.
fn calibrate_cmd(a: CalibrateArgs) -> Result<(), Error> {
    use platoon::campaign::calibrate::calibrate_file;
    let (mut spec, source, _) = load(&a.file)?;
    if spec.sweep.is_some() {
        return Err(Error::usage(format!(
            "{}: calibrate takes a campaign without [sweep] (sweep over fdi.r1 and fdi.r2 in a campaign run instead, or calibrate each point's file)",
            source.display()
        )));
    }
    if let Some(r) = a.runs {
        spec.runs = r;
    }
    if let Some(s) = a.seed {
        spec.seed = s;
    }
    let backend = CpuBackend::new(a.threads)?;
    detail!(
        "calibrating {} from {}: {} fault-free runs on {}",
        spec.name,
        source.display(),
        spec.runs,
        backend.adapter()
    );
    let run = calibrate_file(
        &spec,
        &source,
        a.runs.map(|_| "--runs"),
        &backend,
        a.false_alarm_rate,
        a.confidence,
    )?;
    let (cal, tuned, policies) = (&run.calibration, &run.tuned, &run.policies);
    let text = if a.json {
        format!(
            "{}\n",
            serde_json::to_string_pretty(&run.to_json()?)
                .map_err(|e| Error::Other(e.to_string()))?
        )
    } else {
        let pct = a.confidence * 100.0;
        let mut t = format!(
            "# campaign calibrate {}: {} fault-free runs (seed {}, the file's noise and spread, policy none)\n\
             # scale {:?} of the file's thresholds (r1 {:?}, r2 {:?})\n\
             # false alarms {}/{} = {:?}, {pct} % Wilson interval [{:?}, {:?}], one-sided {pct} % upper bound {:?} <= {:?}\n\
             [fdi]\nr1 = {:?}\nr2 = {:?}\ndebounce = {}\n",
            source.display(),
            cal.runs,
            cal.seed,
            cal.scale,
            spec.thresholds.r1,
            spec.thresholds.r2,
            cal.false_alarms,
            cal.runs,
            cal.rate,
            cal.ci_low,
            cal.ci_high,
            cal.upper_bound,
            cal.target,
            cal.r1,
            cal.r2,
            cal.debounce,
        );
        t += &format!(
            "# with these thresholds, the file's campaign ({} runs, seed {}):\n",
            tuned.runs, tuned.seed
        );
        for (p, s) in policies {
            let d = &s.detection;
            t += &format!(
                "# {}: detected {}/{} faults = {:.4} [{:.4}, {:.4}], delay mean {:.4} s, p50 {:.4} s, p95 {:.4} s; false-alarm runs {}/{}; success {:.4}\n",
                p.name(),
                d.detected,
                d.injected,
                d.rate,
                d.ci_low,
                d.ci_high,
                d.mean_delay_s,
                d.p50_delay_s,
                d.p95_delay_s,
                s.false_alarm.k,
                s.false_alarm.n,
                s.success.rate,
            );
        }
        t
    };
    let mut so = std::io::stdout().lock();
    so.write_all(text.as_bytes())
        .and_then(|_| so.flush())
        .map_err(|e| Error::io("writing to stdout", e))
}

fn replay_cmd(a: ReplayArgs) -> Result<(), Error> {
    use platoon::campaign::replay;
    if let Some(out) = &a.out {
        store::check_out_dir(out)?;
    }
    let plan = replay::plan(&a.dir, a.run, a.policy.as_deref(), a.point, Names::CLI)?;
    if let Some(out) = &a.out {
        merge::check_out(std::slice::from_ref(&a.dir), out, Names::CLI)?;
    }
    info!(
        "campaign {}: replaying run {} under {} ({} s, dt {} s, f32)",
        plan.spec.name,
        plan.run,
        plan.policy.name(),
        plan.spec.duration,
        plan.spec.dt
    );
    let r = replay::replay(&plan)?;
    let dir = a.out.clone().unwrap_or_else(|| {
        store::default_out_dir(&format!(
            "{}-{}run{}-{}",
            plan.spec.name,
            plan.point.map(|p| format!("point{p}-")).unwrap_or_default(),
            plan.run,
            plan.policy.name()
        ))
    });
    let mut extra = serde_json::Map::new();
    extra.insert("scenario".into(), "replay".into());
    extra.insert("replay".into(), replay::replay_json(&plan, &r));
    let dir = report::scenario::write_scenario_with(&r.result, &dir, !a.no_plots, extra)?;
    println!(
        "campaign {}{} run {} policy {}: outcome {}, progress ratio {}",
        plan.spec.name,
        plan.point
            .map(|p| format!(" point {p}"))
            .unwrap_or_default(),
        plan.run,
        plan.policy.name(),
        r.row.outcome.name(),
        r.record[5]
    );
    println!("  {}", r.columns.join(","));
    println!("  {}", r.replayed.join(","));
    if !r.mismatches.is_empty() {
        let what: Vec<String> = r
            .mismatches
            .iter()
            .map(|(c, s, p)| format!("{c}: stored '{s}', replayed '{p}'"))
            .collect();
        if plan.rows_from_gpu() {
            // the replay is the CPU kernel's arithmetic, which the GPU's
            // matches within its parity, not bit for bit: not an error
            eprintln!(
                "warning: the campaign ran on the GPU ({}), whose rows agree with the CPU kernel's within the parity criteria, not bit for bit; this replay (the CPU kernel) differs in: {}",
                plan.info.adapter,
                what.join("; ")
            );
            println!("  results in {}", dir.display());
            return Ok(());
        }
        return Err(Error::Other(format!(
            "the replayed row differs from the stored row of {} ({}); the recording is in {}",
            plan.stored_file(),
            what.join("; "),
            dir.display()
        )));
    }
    println!("  equals the stored row of {}", plan.stored_file());
    println!("  results in {}", dir.display());
    Ok(())
}

fn merge_cmd(a: MergeArgs) -> Result<(), Error> {
    let jobs::Merged {
        spec,
        result,
        dir,
        shards: n_shards,
    } = match jobs::merge_into(&a.dirs, &a.out, a.format.map(Format::from), Names::CLI)? {
        jobs::MergeDone::Campaign(m) => *m,
        jobs::MergeDone::Rare {
            spec,
            result,
            dir,
            shards,
        } => {
            println!(
                "merged {shards} shards of [rare] campaign {} ({} final runs) into {}",
                spec.name,
                result.final_runs,
                dir.display()
            );
            return print_rare(&spec, &result, &dir, false);
        }
    };
    print_warnings(&spec, &result);
    println!(
        "merged {} shards of campaign {} ({} runs x {} policies{}) into {}",
        n_shards,
        spec.name,
        spec.runs,
        spec.policies.len(),
        spec.sweep
            .as_ref()
            .map(|s| format!(" x {} points", s.points.len()))
            .unwrap_or_default(),
        dir.display()
    );
    let line = |indent: &str,
                p: &platoon::reconfig::Policy,
                s: &platoon::campaign::summary::PolicySummary| {
        println!(
            "{indent}{:<18} success {:.3} [{:.3}, {:.3}]",
            p.name(),
            s.success.rate,
            s.success.ci_low,
            s.success.ci_high
        )
    };
    match &spec.sweep {
        None => {
            result.policies.iter().for_each(|(p, s)| line("  ", p, s));
            print_attributable(&result.policies, result.twins());
        }
        Some(sw) => {
            for (k, pol) in result.points.iter().enumerate() {
                println!("  point {k}: {}", sw.describe(k));
                pol.iter().for_each(|(p, s)| line("    ", p, s));
            }
        }
    }
    Ok(())
}

/// The campaign's warnings on stderr (twins that fail: see
/// `CampaignResult::warnings`), whatever the verbosity.
fn print_warnings(
    spec: &platoon::campaign::CampaignSpec,
    result: &platoon::campaign::CampaignResult,
) {
    for w in result.warnings(spec) {
        eprintln!("warning: {w}");
    }
}

/// The failures caused by the faults, per policy: among the runs whose
/// fault-free twin is nominal, and against each other policy on the same runs.
fn print_attributable(
    policies: &[(
        platoon::reconfig::Policy,
        platoon::campaign::summary::PolicySummary,
    )],
    twins: platoon::campaign::summary::TwinSummary,
) {
    println!(
        "  fault-free twins: {} of {} nominal, {} failed (lane departure {}, collision {}, progress {}), {} diverged",
        twins.nominal,
        twins.runs,
        twins.failed,
        twins.lane_departure,
        twins.collision,
        twins.progress,
        twins.diverged
    );
    println!(
        "  {:<18} {:>26} {:>9}  difference to each other policy [95% CI]",
        "policy", "attributable failure", "with twin"
    );
    for (p, s) in policies {
        let af = &s.attributable_failure;
        let vs: Vec<String> = s
            .attributable_vs
            .iter()
            .map(|(o, d)| {
                format!(
                    "{o} {:+.3} [{:+.3}, {:+.3}]",
                    d.difference, d.ci_low, d.ci_high
                )
            })
            .collect();
        println!(
            "  {:<18} {:>4}/{:<4} {:.3} [{:.3}, {:.3}] {:>9}  {}",
            p.name(),
            af.k,
            af.n,
            af.rate,
            af.ci_low,
            af.ci_high,
            s.failed_with_twin,
            vs.join(", ")
        );
    }
}

fn run_cmd(a: RunArgs) -> Result<(), Error> {
    let started = std::time::Instant::now();
    let loaded = load(&a.input.file)?;
    if let Some(out) = &a.out {
        store::check_out_dir(out)?;
    }
    let format = Format::from(a.format);
    platoon::campaign::rows::require_format(format)?;
    let Prepared {
        spec,
        source,
        bytes,
        shard,
        range,
    } = prepare(&a.input, loaded)?;
    detail!(
        "campaign {} from {}: SHA-256 {}, {} lanes x {} steps, checked in {:.3} s",
        spec.name,
        source.display(),
        spec.sha256,
        platoon::campaign::estimate::lanes(&spec, &range),
        platoon::campaign::estimate::steps_per_lane(&spec),
        started.elapsed().as_secs_f64()
    );
    let dir = a
        .out
        .clone()
        .unwrap_or_else(|| store::default_out_dir(&spec.name));
    let job = CampaignJob {
        spec: &spec,
        campaign_toml: &bytes,
        out: &dir,
        resume: a.resume,
        shard,
        chunk_runs: a.chunk,
        format,
        names: Names::CLI,
    };
    // every check that needs no backend, before the adapter is probed
    if let Some(dir) = jobs::check_campaign(&job)? {
        return already_complete(&spec, &dir, a.json);
    }
    let cancel = cancel_on_ctrl_c(
        "interrupt: stopping after the current chunk; no result file will be written",
    );
    let total = range.end - range.start;
    let mut progress = RunProgress {
        spec: &spec,
        range: range.clone(),
        shard: job.shard,
        bar: None,
        total,
    };
    let done = jobs::run_campaign_into(&job, || open_backend(&a.engine), &cancel, &mut progress)?;
    let (dir, result, report_seconds) = match done {
        CampaignDone::Complete(dir) => return already_complete(&spec, &dir, a.json),
        CampaignDone::Rare { dir, result } => {
            if let Some(p) = progress.bar.as_mut() {
                p.finish();
            }
            return print_rare(&spec, &result, &dir, a.json);
        }
        CampaignDone::Ran {
            dir,
            result,
            report_seconds,
        } => (dir, result, report_seconds),
    };
    if let Some(p) = progress.bar.as_mut() {
        p.finish();
    }
    let fsm = platoon::bondgraph::wheel_fsm()?;
    print_warnings(&spec, &result);
    detail!(
        "timing: {:.3} s running, {:.3} s for the reports, {:.3} s in all",
        result.seconds,
        report_seconds,
        started.elapsed().as_secs_f64()
    );
    if a.json {
        info!("campaign {}: results in {}", spec.name, dir.display());
        return print_summary_json(&dir);
    }
    // the rate counts the runs this process computed, not those resumed
    let computed = total - result.resumed_runs;
    println!(
        "campaign {}: {} runs x {} policies{} in {:.1} s ({:.1} runs/s) on {} ({})",
        spec.name,
        total,
        spec.policies.len(),
        spec.sweep
            .as_ref()
            .map(|s| format!(" x {} points", s.points.len()))
            .unwrap_or_default(),
        result.seconds,
        computed as f64 / result.seconds.max(1e-9),
        result.backend_kind,
        result.adapter
    );
    println!(
        "  {:<18} {:>22} {:>9} {:>9} {:>8} {:>10} {:>11}",
        "policy", "success [95% CI]", "nominal", "degraded", "failed", "progress", "detection"
    );
    for (p, s) in &result.policies {
        println!(
            "  {:<18} {:>6.3} [{:.3}, {:.3}] {:>9} {:>9} {:>8} {:>10.4} {:>11.3}",
            p.name(),
            s.success.rate,
            s.success.ci_low,
            s.success.ci_high,
            s.outcomes["nominal"],
            s.outcomes["degraded"],
            s.outcomes["failed"],
            s.progress_ratio.mean,
            s.detection.rate
        );
    }
    print_attributable(&result.policies, result.twins());
    if let Some(sw) = &spec.sweep {
        println!(
            "  (the tables above: point 0; every point below, as in points.csv and summary.csv)"
        );
        for (k, pol) in result.points.iter().enumerate() {
            println!("  point {k}: {}", sw.describe(k));
            for (p, s) in pol {
                println!(
                    "    {:<16} success {:.3} [{:.3}, {:.3}], detection {:.3}, false alarms {:.3}, progress {:.4}",
                    p.name(),
                    s.success.rate,
                    s.success.ci_low,
                    s.success.ci_high,
                    s.detection.rate,
                    s.false_alarm.rate,
                    s.progress_ratio.mean
                );
            }
        }
    }
    if let Some((p, s)) = result.policies.first() {
        println!(
            "  fault coverage ({}): structural prediction beside the measured detection",
            p.name()
        );
        println!(
            "  {:<8} {:>11} {:>8} {:>9} {:>9} {:>8} {:>15}  revealed here (noise-free, largest magnitude)",
            "component",
            "monitorable",
            "isolable",
            "injected",
            "detected",
            "rate",
            "mean delay [s]"
        );
        for c in platoon::faults::Component::ALL.map(|c| c.name()) {
            let Some(d) = s.coverage.get(c).filter(|d| d.injected > 0) else {
                continue;
            };
            let (m, i) = fsm.structure(c).unwrap_or((false, false));
            let here = result
                .detectability
                .as_ref()
                .and_then(|x| x.get(c))
                .map(platoon::campaign::detectability::describe)
                .unwrap_or_default();
            println!(
                "  {:<8} {:>11} {:>8} {:>9} {:>9} {:>8.3} {:>15.4}  {}",
                c,
                if m { "yes" } else { "no" },
                if i { "yes" } else { "no" },
                d.injected,
                d.detected,
                d.rate,
                d.mean_delay_s,
                here
            );
        }
    }
    if result.resumed_runs > 0 {
        println!(
            "  resumed {} runs from the interrupted run's complete chunks",
            result.resumed_runs
        );
    }
    println!("  results in {}", dir.display());
    Ok(())
}

/// A `--resume` whose folder holds this campaign's finished result.
fn already_complete(spec: &CampaignSpec, dir: &Path, json: bool) -> Result<(), Error> {
    let done = format!(
        "campaign {}: {} is already complete; nothing to resume",
        spec.name,
        dir.display()
    );
    if json {
        info!("{done}");
        return print_summary_json(dir);
    }
    println!("{done}");
    Ok(())
}

/// What `campaign run` shows while the job runs: the start banner once the
/// backend is open, then the progress bar or lines.
struct RunProgress<'a> {
    spec: &'a CampaignSpec,
    range: std::ops::Range<u64>,
    shard: Option<(u64, u64)>,
    bar: Option<Progress>,
    total: u64,
}

impl jobs::Progress for RunProgress<'_> {
    fn started(&mut self, backend: &dyn Backend, staging: &Path) {
        let spec = self.spec;
        if let Some(r) = &spec.rare {
            info!(
                "campaign {}: P({}) by importance sampling, up to {} stages of {} runs then {}, \
                 {} policies, {} s horizon; backend {} ({})",
                spec.name,
                r.event.name(),
                r.ce.max_stages,
                r.ce.stage_runs,
                rare_final_runs(r.max_runs, self.shard),
                spec.policies.len(),
                spec.duration,
                backend.kind(),
                backend.adapter()
            );
            self.bar = Some(Progress::new(r.max_runs, staging.join("chunks")));
            return;
        }
        info!(
            "campaign {}: runs {}..{} of {}, {} policies, {} s horizon, dt {} s; backend {} ({})",
            spec.name,
            self.range.start,
            self.range.end,
            spec.runs,
            spec.policies.len(),
            spec.duration,
            spec.dt,
            backend.kind(),
            backend.adapter()
        );
        detail!("staging in {}", staging.display());
        self.bar = Some(Progress::new(self.total, staging.join("chunks")));
    }

    fn chunk(&mut self, done: u64, total: u64, resumed: u64) {
        if let Some(p) = self.bar.as_mut() {
            p.update(done, total, resumed);
        }
    }

    fn running(&mut self, done: u64, total: u64) {
        if let Some(p) = self.bar.as_mut() {
            p.running(done, total);
        }
    }
}

/// What a search tells its user while it runs.
struct SearchProgress<'a> {
    spec: &'a CampaignSpec,
    settings: &'a platoon::campaign::search::SearchSettings,
    bar: Option<Progress>,
}

impl jobs::Progress for SearchProgress<'_> {
    fn started(&mut self, backend: &dyn Backend, staging: &Path) {
        let (spec, s) = (self.spec, self.settings);
        info!(
            "campaign {}: worst-case search toward {} under {}, {} runs by cross-entropy then {} \
             at random, stages of {}; backend {} ({})",
            spec.name,
            s.event.name(),
            s.policy.map_or("every policy", |k| spec.policies[k].name()),
            s.budget,
            s.budget,
            s.ce.stage_runs,
            backend.kind(),
            backend.adapter()
        );
        self.bar = Some(Progress::new(2 * s.budget, staging.join("chunks")));
    }

    fn chunk(&mut self, done: u64, total: u64, resumed: u64) {
        if let Some(p) = self.bar.as_mut() {
            p.update(done, total, resumed);
        }
    }
}

/// A flag the first Ctrl-C sets (saying `what` on stderr): the job stops
/// at its next check; a second Ctrl-C while it stops exits with 130 at once.
fn cancel_on_ctrl_c(what: &'static str) -> Arc<AtomicBool> {
    let cancel = Arc::new(AtomicBool::new(false));
    let c = cancel.clone();
    let _ = ctrlc::set_handler(move || {
        if c.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        info!("\n{what}");
    });
    cancel
}

fn search_cmd(a: SearchArgs) -> Result<(), Error> {
    use platoon::campaign::search::SearchSettings;
    let (mut spec, _source, bytes) = load(&a.file)?;
    if let Some(seed) = a.seed {
        spec.seed = seed;
    }
    let settings = SearchSettings::of(
        &spec,
        a.event.as_deref(),
        a.policy.as_deref(),
        a.budget,
        usize::try_from(a.top).unwrap_or(usize::MAX),
        Names::CLI,
    )?;
    let dir = a
        .out
        .clone()
        .unwrap_or_else(|| store::default_out_dir(&format!("{}-search", spec.name)));
    let job = jobs::SearchJob {
        spec: &spec,
        campaign_toml: &bytes,
        settings: &settings,
        out: &dir,
        names: Names::CLI,
    };
    jobs::check_search(&job)?;
    let cancel =
        cancel_on_ctrl_c("interrupt: stopping after the current stage; nothing will be kept");
    let mut progress = SearchProgress {
        spec: &spec,
        settings: &settings,
        bar: None,
    };
    let r = jobs::run_search_into(&job, || open_backend(&a.engine), &cancel, &mut progress)?;
    if let Some(p) = progress.bar.take() {
        p.finish();
    }
    if a.json {
        info!("campaign {}: results in {}", spec.name, dir.display());
        return print_summary_json(&dir);
    }
    println!(
        "campaign {}: worst-case search toward {} ({} runs per method, {:.1} s)",
        spec.name,
        settings.event.name(),
        settings.budget,
        r.seconds
    );
    println!(
        "  {:<14} {:>12} {:>16} {:>14}",
        "method", "failures", "first failure", "lowest score"
    );
    for m in &r.methods {
        println!(
            "  {:<14} {:>12} {:>16} {:>14}",
            m.method.name(),
            m.failures,
            m.first_failure
                .map_or("none".to_string(), |n| format!("after {n} runs")),
            m.top
                .first()
                .map_or("-".to_string(), |f| format!("{:.4}", f.score))
        );
    }
    for m in &r.methods {
        if let Some(f) = m.top.first() {
            println!(
                "  most severe by {}: score {:.4} ({}, {}): {}",
                m.method.name(),
                f.score,
                f.row.outcome.name(),
                platoon::campaign::rows::faults_cell(&f.faults),
                platoon::campaign::replay::replay_command(&dir, f.run, f.policy, None)
            );
        }
    }
    println!("results in {}", dir.display());
    Ok(())
}

/// A `[rare]` campaign's estimates, one line per policy, its warnings on
/// stderr; `--json`: its summary.json.
fn print_rare(
    spec: &platoon::campaign::CampaignSpec,
    r: &platoon::campaign::rare::RareResult,
    dir: &Path,
    json: bool,
) -> Result<(), Error> {
    if let Some(w) = &r.adaptation_warning {
        eprintln!("warning: P({}): {w}", r.event.name());
    }
    for p in &r.policies {
        if let Some(w) = &p.warning {
            eprintln!(
                "warning: {}: P({}) not to be trusted: {w}",
                p.policy.name(),
                r.event.name()
            );
        }
    }
    if json {
        info!("campaign {}: results in {}", spec.name, dir.display());
        return print_summary_json(dir);
    }
    println!(
        "campaign {}: P({}) by importance sampling ({} adaptation stages, {} final runs{}, {} \
         simulations in {:.1} s)",
        spec.name,
        r.event.name(),
        r.stages.len(),
        r.final_runs,
        r.scope(),
        r.simulations,
        r.seconds
    );
    println!(
        "  {:<18} {:>36} {:>9} {:>7} {:>8}  trust",
        "policy", "estimate [95% CI]", "rel.err", "hits", "ESS"
    );
    for p in &r.policies {
        let e = &p.estimate;
        println!(
            "  {:<18} {:>10.3e} [{:>10.3e}, {:>10.3e}] {:>9.3} {:>7} {:>8.1}  {}",
            p.policy.name(),
            e.estimate,
            e.ci_low,
            e.ci_high,
            e.relative_error,
            e.hits,
            e.ess,
            if p.warning.is_none() {
                "yes"
            } else {
                "no (see warning)"
            }
        );
    }
    for d in &r.paired {
        let e = &d.difference;
        println!(
            "  {} - {}: {:.3e} [{:.3e}, {:.3e}] on common draws",
            d.a.name(),
            d.b.name(),
            e.estimate,
            e.ci_low,
            e.ci_high
        );
    }
    println!("results in {}", dir.display());
    Ok(())
}

/// `--json`: the committed folder's summary.json, byte for byte, on stdout.
fn print_summary_json(dir: &Path) -> Result<(), Error> {
    let p = dir.join("summary.json");
    let mut text =
        std::fs::read(&p).map_err(|e| Error::io(format!("reading {}", p.display()), e))?;
    if text.last() != Some(&b'\n') {
        text.push(b'\n');
    }
    let mut so = std::io::stdout().lock();
    so.write_all(&text)
        .and_then(|_| so.flush())
        .map_err(|e| Error::io("writing to stdout", e))
}

/// A `[rare]` campaign's final stage in words: up to `max_runs` runs, or a
/// shard's slice of them (all of it: a shard has no early stop).
fn rare_final_runs(max_runs: u64, shard: Option<(u64, u64)>) -> String {
    match shard {
        None => format!("up to {max_runs} final runs"),
        Some((k, n)) => {
            let r = platoon::campaign::runner::shard_range(max_runs, shard);
            format!(
                "final runs {}..{} of {max_runs} (shard {k}/{n}: all of them, no early stop)",
                r.start, r.end
            )
        }
    }
}

/// `campaign validate`: everything `run` checks, then the work and a
/// calibrated time estimate; nothing is written.
fn validate_cmd(a: ValidateArgs) -> Result<(), Error> {
    use platoon::campaign::estimate;
    let Prepared {
        spec,
        source,
        shard,
        range,
        ..
    } = prepare(&a.input, load(&a.input.file)?)?;
    let runs_here = range.end - range.start;
    let lanes = estimate::lanes(&spec, &range);
    let steps = estimate::steps_per_lane(&spec);
    let work = estimate::platoon_steps(&spec, &range);
    println!(
        "campaign {} ({}): valid, SHA-256 {}",
        spec.name,
        source.display(),
        spec.sha256
    );
    match shard {
        Some((k, n)) => println!(
            "  runs     {runs_here} (shard {k}/{n}: runs {}..{} of {}), seed {}",
            range.start, range.end, spec.runs, spec.seed
        ),
        None => println!("  runs     {runs_here}, seed {}", spec.seed),
    }
    let names: Vec<&str> = spec.policies.iter().map(|p| p.name()).collect();
    println!("  policies {} ({})", names.len(), names.join(", "));
    match &spec.sweep {
        Some(sw) => {
            println!(
                "  points   {} ({} over {})",
                sw.points.len(),
                sw.mode.name(),
                sw.keys
                    .iter()
                    .map(|k| k.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            println!(
                "  lanes    {lanes} ({runs_here} runs x ({} policies + the fault-free reference) x {} points)",
                names.len(),
                sw.points.len()
            );
        }
        None => println!(
            "  lanes    {lanes} ({runs_here} runs x ({} policies + the fault-free reference))",
            names.len()
        ),
    }
    if let Some(r) = &spec.rare {
        println!(
            "  rare     P({}) by importance sampling: up to {} adaptation stages of {} runs, then \
             {} (the lanes and the estimate above are of `runs` plain runs)",
            r.event.name(),
            r.ce.max_stages,
            r.ce.stage_runs,
            rare_final_runs(r.max_runs, shard)
        );
    }
    if let Some(r) = &spec.roc {
        println!(
            "  roc      {} threshold scales from {} to {} (shadow diagnosers; not in the estimate)",
            r.scales.len(),
            r.from,
            r.to
        );
    }
    if spec.sweep.is_some() {
        println!("  steps    {work:.3e} platoon-steps in all, over the points' horizons");
    } else {
        println!(
            "  steps    {steps} per lane ({} s at dt {} s), {work:.3e} platoon-steps in all",
            spec.duration, spec.dt
        );
    }
    if runs_here == 0 {
        println!("  estimate 0 s: no runs to take on");
        return Ok(());
    }
    let backend = open_backend(&a.engine)?;
    info!(
        "validate: calibrating on {} ({})...",
        backend.kind(),
        backend.adapter()
    );
    let c = estimate::calibrate(&spec, backend.as_ref(), &range, a.calibrate_s)?;
    detail!(
        "calibration: {} lanes x {} steps in {:.3} s ({:.3} s with warm-up)",
        c.lanes,
        c.steps,
        c.seconds,
        c.total_seconds
    );
    let secs = work / c.platoon_steps_per_s;
    println!(
        "  estimate {} on {} ({}): {work:.3e} platoon-steps at {:.3e} platoon-steps/s, \
         measured on this machine by running the first {} lanes of this campaign for {} steps \
         ({:.2} s); writing the CSVs and reports is not included",
        human_seconds(secs),
        backend.kind(),
        backend.adapter(),
        c.platoon_steps_per_s,
        c.lanes,
        c.steps,
        c.seconds
    );
    Ok(())
}

/// `12.3 s`, `4.5 min`, `2.1 h` or `3.4 days`.
fn human_seconds(s: f64) -> String {
    if s < 120.0 {
        format!("{s:.1} s")
    } else if s < 7200.0 {
        format!("{:.1} min", s / 60.0)
    } else if s < 48.0 * 3600.0 {
        format!("{:.1} h", s / 3600.0)
    } else {
        format!("{:.3e} days", s / 86400.0)
    }
}

/// A bar on a terminal, plain lines every few seconds otherwise; nothing
/// under `-q`; a line per chunk under `-v`.
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    last: std::time::Instant,
    start: std::time::Instant,
    resumed: u64,
    /// For `-v`: the chunk folder, the runs done and the time at the last chunk.
    chunks: PathBuf,
    done: u64,
    chunk_start: std::time::Instant,
}

impl Progress {
    fn new(total: u64, chunks: PathBuf) -> Self {
        let bar = (!super::quiet() && std::io::stderr().is_terminal()).then(|| {
            let b = indicatif::ProgressBar::new(total);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:40} {pos}/{len} runs  {rate}  ETA {eta}",
                )
                .map(|s| {
                    // indicatif's {per_sec} prints every digit (83.5577/s)
                    s.with_key(
                        "rate",
                        |st: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
                            let _ = w.write_fmt(format_args!("{:.1} runs/s", st.per_sec()));
                        },
                    )
                })
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b
        });
        Progress {
            bar,
            last: std::time::Instant::now(),
            start: std::time::Instant::now(),
            resumed: 0,
            chunks,
            done: 0,
            chunk_start: std::time::Instant::now(),
        }
    }

    /// `resumed` of the `done` runs were read back, not computed: they count
    /// in the position but not in the rate.
    fn update(&mut self, done: u64, total: u64, resumed: u64) {
        if super::verbose() && done > self.done {
            let line = format!(
                "chunk: {} runs ({}/{total}) {} {} in {:.3} s",
                done - self.done,
                done,
                if resumed > self.resumed {
                    "read back from"
                } else {
                    "written to"
                },
                self.chunks.display(),
                self.chunk_start.elapsed().as_secs_f64()
            );
            match &self.bar {
                Some(b) => b.println(line),
                None => eprintln!("{line}"),
            }
        }
        self.done = done;
        self.chunk_start = std::time::Instant::now();
        if let Some(b) = &self.bar {
            b.set_position(done);
            if self.resumed != resumed {
                // the bar's rate counts position steps: restart it after
                // the jump over the resumed runs
                self.resumed = resumed;
                b.reset_eta();
            }
            return;
        }
        self.resumed = resumed;
        self.plain_line(done, total);
    }

    /// Inside a chunk: `done` runs finished, not yet durable.
    fn running(&mut self, done: u64, total: u64) {
        match &self.bar {
            Some(b) => b.set_position(done),
            None => self.plain_line(done, total),
        }
    }

    /// Without a terminal: a line every 5 s and at the end (none under -q).
    fn plain_line(&mut self, done: u64, total: u64) {
        if super::quiet() {
            return;
        }
        if self.last.elapsed().as_secs_f64() >= 5.0 || (done == total && done > 0) {
            self.last = std::time::Instant::now();
            let el = self.start.elapsed().as_secs_f64();
            let rate = done.saturating_sub(self.resumed) as f64 / el.max(1e-9);
            let eta = if rate > 0.0 {
                (total - done) as f64 / rate
            } else {
                f64::NAN
            };
            eprintln!("progress: {done}/{total} runs, {rate:.1} runs/s, ETA {eta:.0} s");
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(pairs: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| {
            pairs
                .iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    }

    struct Fake(bool);
    impl Backend for Fake {
        fn kind(&self) -> &'static str {
            "gpu"
        }
        fn adapter(&self) -> String {
            "llvmpipe (gl)".into()
        }
        fn software(&self) -> bool {
            self.0
        }
        fn run_lanes(
            &self,
            _: &platoon::engine::BatchConfig,
            _: &[platoon::engine::Lane<'_>],
        ) -> Result<Vec<platoon::engine::LaneMetrics>, Error> {
            Err(Error::Other("fake".into()))
        }
        fn preferred_batch(&self) -> usize {
            1
        }
    }

    #[test]
    fn a_software_adapter_gets_a_warning_naming_it() {
        let w = software_warning(&Fake(true)).expect("a warning");
        assert!(
            w.starts_with("warning: --backend gpu") && w.contains("llvmpipe (gl)"),
            "{w}"
        );
        assert_eq!(software_warning(&Fake(false)), None);
        // the CPU backend is never software
        let cpu = CpuBackend::with_kernel(Some(1), CpuKernel::Scalar).unwrap();
        assert_eq!(software_warning(&cpu), None);
    }

    #[test]
    fn shards_from_slurm_and_kubernetes() {
        let s = |p: &[(&str, &str)], c| shard_from_env(env(p), c);
        assert_eq!(
            s(
                &[
                    ("SLURM_ARRAY_TASK_ID", "3"),
                    ("SLURM_ARRAY_TASK_COUNT", "4"),
                    ("SLURM_ARRAY_TASK_MIN", "1")
                ],
                None
            )
            .unwrap(),
            (3, 4)
        );
        assert_eq!(
            s(
                &[
                    ("SLURM_ARRAY_TASK_ID", "0"),
                    ("SLURM_ARRAY_TASK_MIN", "0"),
                    ("SLURM_ARRAY_TASK_MAX", "7")
                ],
                None
            )
            .unwrap(),
            (1, 8)
        );
        assert_eq!(
            s(&[("JOB_COMPLETION_INDEX", "4")], Some(5)).unwrap(),
            (5, 5)
        );
        assert!(s(&[("JOB_COMPLETION_INDEX", "5")], Some(5)).is_err());
        assert!(s(&[("JOB_COMPLETION_INDEX", "1")], None).is_err());
        assert!(s(&[], Some(3)).is_err());
        // the last task of an array is accepted, one beyond is named by its variables
        let slurm = |id: &'static str, min: Option<&'static str>| {
            let mut p = vec![("SLURM_ARRAY_TASK_ID", id), ("SLURM_ARRAY_TASK_COUNT", "3")];
            p.extend(min.map(|m| ("SLURM_ARRAY_TASK_MIN", m)));
            shard_from_env(env(&p), None)
        };
        assert_eq!(slurm("2", None).unwrap(), (3, 3));
        assert_eq!(slurm("3", Some("1")).unwrap(), (3, 3));
        for (id, min, range) in [("3", None, "from 0 to 2"), ("4", Some("1"), "from 1 to 3")] {
            let m = slurm(id, min).unwrap_err().to_string();
            assert!(
                m.contains(&format!("SLURM_ARRAY_TASK_ID={id}")) && m.contains(range),
                "{m}"
            );
            assert!(!m.contains("/3"), "{m}");
        }
        assert!(slurm("0", Some("1")).is_err());
        let m = s(&[("JOB_COMPLETION_INDEX", "5")], Some(5))
            .unwrap_err()
            .to_string();
        assert!(
            m.contains("JOB_COMPLETION_INDEX=5") && m.contains("from 0 to 4"),
            "{m}"
        );
        assert_eq!(parse_shard("2/8").unwrap(), (2, 8));
        assert!(
            parse_shard("0/8").is_err() && parse_shard("9/8").is_err() && parse_shard("x").is_err()
        );
    }
}
