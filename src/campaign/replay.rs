//! `campaign replay`: one run of a finished or merged campaign output,
//! re-created from the output's stored `campaign.toml`, seed and run count
//! (as `summary.json` and `manifest.json` give them) and recorded in full.
//!
//! The run is the campaign's lane, not an approximation of it: the same
//! draws ([`draw_run`]), the same lane inputs (the batch configuration of
//! [`batch_config`]), `PlatoonSim<f32>` under the kernel's flush-to-zero
//! mode (bit for bit what the SIMD kernel computes), and the fault-free
//! reference from the CPU backend's own scalar lane. Its `runs.csv` row is
//! built by the code that built the stored one ([`run_metrics`],
//! [`runs_record`]) and compared with it field by field.
//!
//! A `[rare]` campaign's final run is redrawn from the folder's exact
//! adaptation (`rare_adapted.json`: the proposal it was drawn from) and
//! its `rare_runs.csv` row rebuilt and compared; a worst-case search's
//! found run from the words `search.csv` stored for it.

use super::merge::{holds_rare, rare_output_info, shard_info, ShardInfo};
use super::metrics::{run_metrics, RunMetrics};
use super::rows::Format;
use super::rows::{
    rare_record, runs_record, stored_point_row, stored_rare_row, RareRow, RARE_RUNS_COLUMNS,
    RUNS_COLUMNS, RUNS_WIDTH,
};
use super::runner::batch_config;
use super::sampling::{draw_plant, draw_run};
use super::search::{faults_of_words, parse_words, SEARCH_COLUMNS, SEARCH_FILE};
use super::spec::CampaignSpec;
use crate::engine::{cpu, simd::FlushDenormals, Lane, RunDraw};
use crate::faults::Fault;
use crate::reconfig::{Policy, ReconfigurationPolicy};
use crate::sim::scenario::{record, MAX_TIMESERIES_BYTES};
use crate::sim::{ScenarioName, ScenarioResult, ScenarioSpec};
use crate::store::manifest::{self, MANIFEST};
use crate::{Error, Names, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A checked replay request: the campaign as it ran, the run and the policy.
#[derive(Debug, Clone)]
pub struct ReplayPlan {
    pub dir: PathBuf,
    pub info: ShardInfo,
    /// The campaign as it ran (of a sweep: the point's campaign).
    pub spec: CampaignSpec,
    pub run: u64,
    pub policy: Policy,
    /// The sweep point (`None`: a plain campaign).
    pub point: Option<usize>,
    /// The run's faults where the folder is a worst-case search's
    /// (`campaign search`): rebuilt from the words `search.csv` stored for
    /// it; `None`: the campaign's own draw of the run.
    pub faults: Option<Vec<Fault>>,
    /// Of a `[rare]` campaign's folder: the final run's likelihood ratio
    /// and the event (its `rare_runs.csv` row is the one compared).
    pub rare: Option<(f64, super::spec::RareEvent)>,
}

/// A replayed run.
#[derive(Debug, Clone)]
pub struct Replayed {
    /// The recorded run (its outcome and mission record those of the row).
    pub result: ScenarioResult,
    /// The replayed run's row, and its `runs.csv` fields.
    pub row: RunMetrics,
    pub record: [String; RUNS_WIDTH],
    /// The stored row's fields.
    pub stored: Vec<String>,
    /// `(column, stored, replayed)` for every field that differs.
    pub mismatches: Vec<(&'static str, String, String)>,
    /// The compared file's columns and the replayed run's record in them
    /// (`runs.csv`'s, or a `[rare]` campaign's `rare_runs.csv`).
    pub columns: &'static [&'static str],
    pub replayed: Vec<String>,
}

/// The command that replays `run` under `policy` from the output `dir`
/// (of a sweep's `point`).
pub fn replay_command(dir: &Path, run: u64, policy: Policy, point: Option<usize>) -> String {
    let d = dir.display().to_string();
    let quoted = if d
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || "/._-+".contains(c))
    {
        d
    } else {
        format!("'{}'", d.replace('\'', r"'\''"))
    };
    format!(
        "platoon campaign replay {quoted} --run {run} --policy {}{}",
        policy.name(),
        point.map(|p| format!(" --point {p}")).unwrap_or_default()
    )
}

/// Whether `dir`'s manifest says it holds a worst-case search's result
/// (read, not verified: [`search_info`] verifies it).
fn is_search_output(dir: &Path) -> bool {
    std::fs::read(dir.join(MANIFEST))
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        .is_some_and(|v| v.get("search").is_some())
}

/// A search folder's identity (its manifest verified, listing every file
/// the replay reads) as the [`ShardInfo`] of its found runs alone, and each
/// found run's words from `search.csv`.
fn search_info(dir: &Path) -> Result<(ShardInfo, BTreeMap<u64, Vec<u32>>)> {
    let bad = |m: String| Error::usage(format!("{}: {m}", dir.display()));
    let manifest = manifest::verify(dir, |_, files| {
        for name in ["campaign.toml", "summary.json", "runs.csv", SEARCH_FILE] {
            if !files.contains_key(name) {
                return Err(bad(format!("{MANIFEST} does not list {name}")));
            }
        }
        Ok(())
    })?;
    let p = dir.join(SEARCH_FILE);
    let mut rdr = csv::Reader::from_path(&p).map_err(|e| bad(format!("{SEARCH_FILE}: {e}")))?;
    let header: Vec<String> = rdr
        .headers()
        .map_err(|e| bad(format!("{SEARCH_FILE}: {e}")))?
        .iter()
        .map(String::from)
        .collect();
    if header != SEARCH_COLUMNS {
        return Err(bad(format!("{SEARCH_FILE}: unexpected columns {header:?}")));
    }
    let (run_col, words_col) = (3, SEARCH_COLUMNS.len() - 1);
    let mut words = BTreeMap::new();
    for (i, r) in rdr.records().enumerate() {
        let at = |m: String| Error::Input {
            path: p.clone(),
            line: i + 2,
            column: 1,
            message: m,
        };
        let r = r.map_err(|e| at(e.to_string()))?;
        let run: u64 = r[run_col]
            .parse()
            .map_err(|_| at(format!("run {:?} is not a run index", &r[run_col])))?;
        words.insert(run, parse_words(&r[words_col]).map_err(at)?);
    }
    let seed = manifest["seed"]
        .as_u64()
        .ok_or_else(|| bad(format!("{MANIFEST} has no valid 'seed'")))?;
    let sha256 = manifest["campaign_sha256"]
        .as_str()
        .ok_or_else(|| bad(format!("{MANIFEST} has no valid 'campaign_sha256'")))?
        .to_string();
    let summary: serde_json::Value = std::fs::read(dir.join("summary.json"))
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .unwrap_or_default();
    let info = ShardInfo {
        dir: dir.to_path_buf(),
        sha256,
        seed,
        // a search is no slice of the campaign's runs: its found runs only
        campaign_runs: 0,
        k: 1,
        n: 1,
        range: (0, 0),
        backend: summary["backend"]["kind"]
            .as_str()
            .unwrap_or("")
            .to_string(),
        adapter: summary["backend"]["adapter"]
            .as_str()
            .unwrap_or("")
            .to_string(),
        seconds: summary["search"]["seconds"].as_f64().unwrap_or(0.0),
        format: Format::Csv,
    };
    Ok((info, words))
}

/// Checks `dir` (a complete campaign output: its manifest verified), the
/// run (one of the folder's runs) and the policy (one the campaign ran;
/// default: its first) and the point (required of a sweep, refused
/// otherwise) before anything is simulated or written. The messages name
/// the arguments as the front end spells them (`names`).
pub fn plan(
    dir: &Path,
    run: u64,
    policy: Option<&str>,
    point: Option<u64>,
    names: Names,
) -> Result<ReplayPlan> {
    if !dir.is_dir() {
        return Err(Error::usage(format!(
            "{}: not a folder (expected a campaign output folder)",
            dir.display()
        )));
    }
    let (info, found, adapted) = if is_search_output(dir) {
        let (info, words) = search_info(dir)?;
        (info, Some(words), None)
    } else if holds_rare(dir) {
        let (info, adapted, _) = rare_output_info(dir)?;
        (info, None, Some(adapted))
    } else {
        (shard_info(dir)?, None, None)
    };
    let toml_path = dir.join("campaign.toml");
    let text = std::fs::read_to_string(&toml_path)
        .map_err(|e| Error::usage(format!("{}: {e}", toml_path.display())))?;
    let mut spec = CampaignSpec::parse(&toml_path, &text)?;
    if spec.sha256 != info.sha256 {
        return Err(Error::usage(format!(
            "{}: does not match the output's campaign_sha256 {}",
            toml_path.display(),
            info.sha256
        )));
    }
    // the run count and seed the campaign ran with (flags may have overridden the file's)
    if found.is_none() && adapted.is_none() {
        spec.runs = info.campaign_runs;
    }
    spec.seed = info.seed;
    let point = match (point, spec.point_count()) {
        (None, 1) if spec.sweep.is_none() => None,
        (None, n) => {
            return Err(Error::usage(format!(
                "{}: campaign {} is a sweep of {n} points; name one with {} (0 to {}; points.csv lists them)",
                names.flag("point"),
                spec.name,
                names.arg("point", "K"),
                n - 1
            )))
        }
        (Some(k), _) if spec.sweep.is_none() => {
            return Err(Error::usage(format!(
                "{}: campaign {} has no [sweep]; leave {} out",
                names.arg("point", k),
                spec.name,
                names.flag("point")
            )))
        }
        (Some(k), n) if k >= n as u64 => {
            return Err(Error::usage(format!(
                "{}: campaign {} has {n} points (0 to {})",
                names.arg("point", k),
                spec.name,
                n - 1
            )))
        }
        (Some(k), _) => Some(k as usize),
    };
    if let Some(k) = point {
        spec = spec.point_specs().swap_remove(k);
    }
    let policy = match policy {
        None => spec.policies[0],
        Some(name) => match Policy::from_name(name) {
            Some(p) if spec.policies.contains(&p) => p,
            Some(_) => {
                return Err(Error::usage(format!(
                    "{}: campaign {} did not run it (its policies: {})",
                    names.arg("policy", name),
                    spec.name,
                    spec.policy_names()
                )))
            }
            None => {
                return Err(Error::usage(format!(
                    "{}: unknown policy; expected one the campaign ran: {}",
                    names.arg("policy", name),
                    spec.policy_names()
                )))
            }
        },
    };
    let mut rare = None;
    let faults = match (&found, &adapted) {
        (None, Some(adapted)) => {
            // the final run as the campaign drew it: the proposal's words
            // of its own stream, the defensive mixture's weight
            let (Some(r), Some(m)) = (spec.rare.as_ref(), spec.faults.as_ref()) else {
                return Err(Error::usage(format!(
                    "{}: not a [rare] campaign with [faults]",
                    toml_path.display()
                )));
            };
            let (q, _) = super::rare::adapted_from_json(m, adapted).ok_or_else(|| {
                Error::usage(format!(
                    "{}: {} is not an adaptation of its campaign",
                    dir.display(),
                    super::rare::ADAPTED_FILE
                ))
            })?;
            let d = super::rare::draw_runs(m, &q, r.ce.lambda, spec.seed, &[run]).swap_remove(0);
            rare = Some((d.weight, r.event));
            Some(d.faults)
        }
        (None, None) => None,
        (Some(words), _) => {
            let Some(w) = words.get(&run) else {
                return Err(Error::usage(format!(
                    "{}: not one of the runs the search in {} found ({} lists them)",
                    names.arg("run", run),
                    dir.display(),
                    SEARCH_FILE
                )));
            };
            Some(faults_of_words(&spec, w).map_err(|m| {
                Error::usage(format!("{}: {SEARCH_FILE}, run {run}: {m}", dir.display()))
            })?)
        }
    };
    let (lo, hi) = info.range;
    if found.is_none() && !(lo..hi).contains(&run) {
        return Err(Error::usage(format!(
            "{}: {} holds runs {lo} to {} of the campaign's {} (a shard holds its slice; replay from the shard or the merged output)",
            names.arg("run", run),
            dir.display(),
            hi.saturating_sub(1),
            info.campaign_runs
        )));
    }
    let plan = ReplayPlan {
        dir: dir.to_path_buf(),
        info,
        spec,
        run,
        policy,
        point,
        faults,
        rare,
    };
    let bytes = plan.scenario_spec().timeseries_bytes();
    if bytes > MAX_TIMESERIES_BYTES as f64 {
        return Err(Error::usage(format!(
            "{}: the campaign's horizon ({} s at a diagnosis period of {} s) would take {bytes:.3e} bytes of time series, above the limit of {MAX_TIMESERIES_BYTES}",
            names.arg("run", run),
            plan.spec.duration, plan.spec.diag_period
        )));
    }
    Ok(plan)
}

impl ReplayPlan {
    /// Whether the stored rows may come from the GPU kernel: it agrees
    /// with the CPU kernel (the outcome class on at least 99 % of the rows,
    /// the progress ratio within 1e-3) but not bit for bit, so its row and
    /// the replayed one may differ in their last digits. A merge of shards
    /// from several backends lists each adapter.
    pub fn rows_from_gpu(&self) -> bool {
        self.info.backend == "gpu"
            || self
                .info
                .adapter
                .split(" | ")
                .any(|a| !a.is_empty() && !a.starts_with("cpu"))
    }

    /// The file whose row the replay compares: `runs.csv` (or
    /// `runs.parquet`), or a `[rare]` campaign's `rare_runs.csv`.
    pub fn stored_file(&self) -> &'static str {
        if self.rare.is_some() {
            super::rows::RARE_RUNS_FILE
        } else {
            self.info.format.sources().0
        }
    }

    /// The recorded run: the lane's `RunSpec`, the campaign's mission
    /// criteria, one output row per diagnosis sample.
    /// The run's draws: the campaign's, or a search's found faults on the
    /// run's own plant.
    fn draw(&self) -> RunDraw {
        match &self.faults {
            None => draw_run(&self.spec, self.run),
            Some(f) => RunDraw {
                run: self.run,
                plant: draw_plant(&self.spec, self.run),
                faults: f.clone(),
            },
        }
    }

    fn scenario_spec(&self) -> ScenarioSpec {
        let draw = self.draw();
        let cfg = batch_config(&self.spec);
        let run = cfg.lane_run_spec(&Lane::new(&draw, Some(self.policy)));
        ScenarioSpec {
            // the recording's shape is a scenario's; its name is not used
            name: ScenarioName::Normal,
            run,
            criteria: self.spec.criteria,
            output_period: self.spec.diag_period,
        }
    }
}

/// Simulates the planned run (and its fault-free reference) and compares
/// its row with the stored one.
/// The `replay` block of a replayed run's `summary.json` (and of Python's
/// `replay()`): the campaign, seed, run, policy (and point), the rebuilt
/// `runs.csv` row by column, whether it matches the stored one, and the
/// fields that differ.
pub fn replay_json(plan: &ReplayPlan, r: &Replayed) -> serde_json::Value {
    let row: serde_json::Map<String, serde_json::Value> = RUNS_COLUMNS
        .iter()
        .zip(&r.record)
        .map(|(c, v)| (c.to_string(), serde_json::Value::from(v.as_str())))
        .collect();
    let mismatches: Vec<serde_json::Value> = r
        .mismatches
        .iter()
        .map(|(c, s, p)| serde_json::json!({"column": c, "stored": s, "replayed": p}))
        .collect();
    let mut v = serde_json::json!({
        "campaign": plan.spec.name,
        "campaign_sha256": plan.spec.sha256,
        "source": plan.dir.display().to_string(),
        "seed": plan.spec.seed,
        "run": plan.run,
        "policy": plan.policy.name(),
        "runs_csv_row": row,
        "matches_stored_row": r.mismatches.is_empty(),
        "stored_file": plan.stored_file(),
        "replayed_row": r.columns.iter().zip(&r.replayed)
            .map(|(c, v)| (c.to_string(), serde_json::Value::from(v.as_str())))
            .collect::<serde_json::Map<_, _>>(),
        "stored_rows_from_gpu": plan.rows_from_gpu(),
        "mismatches": mismatches,
        "adapter": plan.info.adapter,
    });
    if let Some(p) = plan.point {
        v["point"] = p.into();
    }
    v
}

pub fn replay(plan: &ReplayPlan) -> Result<Replayed> {
    let spec = &plan.spec;
    let draw = plan.draw();
    let cfg = batch_config(spec);
    let reference = cpu::run_lane(&cfg, &Lane::new(&draw, None));
    let scenario = plan.scenario_spec();
    let (mut result, lane) = {
        let _ftz = FlushDenormals::new();
        let (result, sim) = record::<f32>(&scenario, Some(&reference.distances), false);
        (result, cpu::lane_metrics(&sim))
    };
    let row = run_metrics(
        &draw,
        plan.policy,
        &lane,
        &reference,
        &spec.criteria,
        &spec.params.geometry(),
    );
    // a diverged reference makes the run diverged, as in the campaign
    result.mission.diverged = lane.diverged || reference.diverged;
    result.outcome = row.outcome;
    let record = runs_record(&row);
    // runs.csv, or runs.parquet in an output written with --format
    // parquet, or a [rare] campaign's rare_runs.csv
    let file = plan.dir.join(plan.stored_file());
    let (columns, replayed, stored): (&'static [&'static str], Vec<String>, _) = match plan.rare {
        None => (
            &RUNS_COLUMNS,
            record.to_vec(),
            stored_point_row(&file, plan.point, plan.run, plan.policy)?,
        ),
        Some((weight, event)) => {
            let r = RareRow {
                run: plan.run,
                policy: plan.policy,
                hit: super::rare::hit(event, &row),
                weight,
                outcome: row.outcome,
                margins: row.margins,
            };
            (
                &RARE_RUNS_COLUMNS,
                rare_record(&r, &draw.faults).to_vec(),
                stored_rare_row(&file, plan.run, plan.policy)?,
            )
        }
    };
    let stored = stored.ok_or_else(|| {
        Error::usage(format!(
            "{}: no row for run {} and policy {}{}",
            file.display(),
            plan.run,
            plan.policy.name(),
            plan.point
                .map(|p| format!(" at point {p}"))
                .unwrap_or_default()
        ))
    })?;
    let mismatches = columns
        .iter()
        .zip(replayed.iter().zip(&stored))
        .filter(|(_, (a, b))| a != b)
        .map(|(c, (a, b))| (*c, b.clone(), a.clone()))
        .collect();
    Ok(Replayed {
        result,
        row,
        record,
        stored,
        mismatches,
        columns,
        replayed,
    })
}
