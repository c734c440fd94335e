//! `campaign merge`: shard outputs into the result one unsharded run gives.
//!
//! Shards are checked (one campaign file, seed, run count and shard count; no
//! duplicate, no missing shard; contiguous run ranges), their `runs.csv` and
//! `faults.csv` (or their Parquet files) are concatenated in shard order, and every statistic is
//! recomputed from the rows in run order, exactly as the unsharded run
//! computes it: integer counts, sums in the same order, quantiles from all
//! the values. The rows carry every figure the summary needs (shortest
//! round-trip decimal floats), so nothing is approximated.

use super::roc::{parse_roc_runs, RocAggregator, ROC_RUNS_COLUMNS, ROC_RUNS_FILE};
use super::rows::{concatenate, faults_columns, parse_point_runs, runs_columns, Format};
use super::runner::{shard_range, CampaignResult};
use super::spec::CampaignSpec;
use super::summary::Aggregator;
use crate::store::manifest::{self, MANIFEST};
use crate::store::OutputDir;
use crate::{Error, Result};
use std::path::{Path, PathBuf};

/// What a shard's `summary.json` says about it.
#[derive(Debug, Clone)]
pub struct ShardInfo {
    pub dir: PathBuf,
    pub sha256: String,
    pub seed: u64,
    pub campaign_runs: u64,
    pub k: u64,
    pub n: u64,
    pub range: (u64, u64),
    pub backend: String,
    pub adapter: String,
    pub seconds: f64,
    /// The row files it holds (from its manifest).
    pub format: Format,
}

fn bad(msg: String) -> Error {
    Error::Usage(msg)
}

/// The files of a campaign output that a merge reads: each must be listed
/// in its manifest, and one of the [`ROW_FILES`] pairs too.
pub const MERGED_INPUTS: [&str; 2] = ["campaign.toml", "summary.json"];

/// The row files' pairs: the CSVs and the Parquet files; a campaign output
/// holds one pair or both (`--format`).
pub const ROW_FILES: [[&str; 2]; 2] = [
    ["runs.csv", "faults.csv"],
    ["runs.parquet", "faults.parquet"],
];

/// The format of a verified manifest's row files.
pub fn manifest_format(manifest: &serde_json::Value) -> Option<Format> {
    let files = manifest["files"].as_object()?;
    let has = |pair: [&str; 2]| pair.iter().all(|n| files.contains_key(*n));
    Format::of(has(ROW_FILES[0]), has(ROW_FILES[1]))
}

/// Verifies a campaign output folder against its `manifest.json`: every
/// file listed there exists with its size and SHA-256, and the files a merge
/// reads are listed. Returns the manifest. A missing manifest, a missing or
/// changed file is a usage error naming the folder and the file.
pub fn verify_manifest(dir: &Path) -> Result<serde_json::Value> {
    manifest::verify(dir, |v, files| {
        if let Some(event) = v.get("rare").and_then(|e| e.as_str()) {
            return Err(bad(format!(
                "{}: holds a [rare] campaign's result (P({event})), whose runs are weighted \
                 draws of its own proposal: a merge takes only the shards of one [rare] \
                 campaign, all of them",
                dir.display()
            )));
        }
        if let Some(event) = v.get("search").and_then(|e| e.as_str()) {
            return Err(bad(format!(
                "{}: holds a worst-case search's result (toward {event}): its runs are the \
                 search's own draws, not a campaign's slice, so a merge does not apply (each \
                 found run replays with campaign replay)",
                dir.display()
            )));
        }
        for name in MERGED_INPUTS {
            if !files.contains_key(name) {
                return Err(bad(format!(
                    "{}: {MANIFEST} does not list {name}",
                    dir.display()
                )));
            }
        }
        if manifest_format(v).is_none() {
            return Err(bad(format!(
                "{}: {MANIFEST} lists neither runs.csv and faults.csv nor runs.parquet and faults.parquet",
                dir.display()
            )));
        }
        Ok(())
    })
}

/// Reads a shard folder's `summary.json`, after verifying the folder
/// against its manifest ([`verify_manifest`]).
pub fn shard_info(dir: &Path) -> Result<ShardInfo> {
    let manifest = verify_manifest(dir)?;
    let p = dir.join("summary.json");
    let text = std::fs::read_to_string(&p)
        .map_err(|e| bad(format!("{}: not a campaign output ({e})", dir.display())))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| Error::Input {
        path: p.clone(),
        line: e.line(),
        column: e.column(),
        message: e.to_string(),
    })?;
    let field = |k: &str| {
        bad(format!(
            "{}: summary.json has no valid '{k}'",
            dir.display()
        ))
    };
    let u = |x: &serde_json::Value, k: &str| x.as_u64().ok_or_else(|| field(k));
    for (a, b, k) in [
        (
            &v["campaign_sha256"],
            &manifest["campaign_sha256"],
            "campaign_sha256",
        ),
        (&v["seed"], &manifest["seed"], "seed"),
        (
            &v["campaign_runs"],
            &manifest["campaign_runs"],
            "campaign_runs",
        ),
        (&v["shard"], &manifest["shard"], "shard"),
        (&v["run_range"], &manifest["run_range"], "run_range"),
    ] {
        if a != b {
            return Err(bad(format!(
                "{}: summary.json and manifest.json disagree on '{k}' ({a} vs {b})",
                dir.display()
            )));
        }
    }
    Ok(ShardInfo {
        dir: dir.to_path_buf(),
        sha256: v["campaign_sha256"]
            .as_str()
            .ok_or_else(|| field("campaign_sha256"))?
            .to_string(),
        seed: u(&v["seed"], "seed")?,
        campaign_runs: u(&v["campaign_runs"], "campaign_runs")?,
        k: u(&v["shard"]["k"], "shard.k")?,
        n: u(&v["shard"]["n"], "shard.n")?,
        range: (
            u(&v["run_range"][0], "run_range")?,
            u(&v["run_range"][1], "run_range")?,
        ),
        backend: v["backend"]["kind"].as_str().unwrap_or("").to_string(),
        adapter: v["backend"]["adapter"].as_str().unwrap_or("").to_string(),
        seconds: v["seconds"].as_f64().unwrap_or(0.0),
        format: manifest_format(&manifest).unwrap_or_default(),
    })
}

/// Checks that `shards` are exactly the `n` shards of one campaign; returns
/// them in shard order.
pub fn check_shards(mut shards: Vec<ShardInfo>) -> Result<Vec<ShardInfo>> {
    let Some(first) = shards.first().cloned() else {
        return Err(bad("campaign merge: no shard folders given".into()));
    };
    for s in &shards {
        let name = s.dir.display();
        if s.sha256 != first.sha256 {
            return Err(bad(format!(
                "{name}: another campaign file (sha256 {} vs {} in {})",
                s.sha256,
                first.sha256,
                first.dir.display()
            )));
        }
        if s.seed != first.seed {
            return Err(bad(format!(
                "{name}: seed {} differs from {} in {}",
                s.seed,
                first.seed,
                first.dir.display()
            )));
        }
        if s.n != first.n || s.campaign_runs != first.campaign_runs {
            return Err(bad(format!(
                "{name}: shard {}/{} of {} runs does not match {}/{} of {} runs in {}",
                s.k,
                s.n,
                s.campaign_runs,
                first.k,
                first.n,
                first.campaign_runs,
                first.dir.display()
            )));
        }
    }
    shards.sort_by_key(|s| s.k);
    for w in shards.windows(2) {
        if w[0].k == w[1].k {
            return Err(bad(format!(
                "duplicate shard {}/{}: {} and {}",
                w[0].k,
                w[0].n,
                w[0].dir.display(),
                w[1].dir.display()
            )));
        }
    }
    let present: Vec<u64> = shards.iter().map(|s| s.k).collect();
    let missing: Vec<String> = (1..=first.n)
        .filter(|k| !present.contains(k))
        .map(|k| format!("{k}/{}", first.n))
        .collect();
    if !missing.is_empty() {
        return Err(bad(format!("missing shard(s): {}", missing.join(", "))));
    }
    for s in &shards {
        let r = shard_range(s.campaign_runs, Some((s.k, s.n)));
        if (r.start, r.end) != s.range {
            return Err(bad(format!(
                "{}: run range {:?} is not that of shard {}/{} ({:?})",
                s.dir.display(),
                s.range,
                s.k,
                s.n,
                r
            )));
        }
    }
    Ok(shards)
}

/// `path` made absolute, symbolic links resolved as far as it exists.
fn resolved(path: &Path) -> PathBuf {
    if let Ok(p) = path.canonicalize() {
        return p;
    }
    match (path.parent(), path.file_name()) {
        (Some(parent), Some(name)) => {
            let parent = if parent.as_os_str().is_empty() {
                Path::new(".")
            } else {
                parent
            };
            resolved(parent).join(name)
        }
        _ => std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf()),
    }
}

/// Checks a merge's `--out` before anything is written: not one of the
/// shard folders, not inside one nor containing one, and not an existing
/// folder with files in it.
pub fn check_out(dirs: &[PathBuf], out: &Path, names: crate::Names) -> Result<()> {
    let o = resolved(out);
    for d in dirs {
        let r = resolved(d);
        let why = if r == o {
            "is"
        } else if o.starts_with(&r) {
            "is inside"
        } else if r.starts_with(&o) {
            "contains"
        } else {
            continue;
        };
        return Err(bad(format!(
            "{}{}: {why} the input shard {}; merge into a new folder",
            names.out,
            out.display(),
            d.display()
        )));
    }
    crate::store::check_out_free_named(out, names)
}

/// The format a merge writes by default: that of its shards (the union of
/// their formats when they differ).
pub fn default_format(shards: &[ShardInfo]) -> Format {
    let mut it = shards.iter().map(|s| s.format);
    let first = it.next().unwrap_or_default();
    it.fold(first, Format::union)
}

/// Merges shards (from [`shard_info`], so verified against their manifests)
/// into `out`, writing the row files of `format`; returns the campaign and
/// the merged result. Each shard's rows are read from its CSVs when it has
/// them, else from its Parquet files.
pub fn merge(
    shards: Vec<ShardInfo>,
    out: &OutputDir,
    format: Format,
) -> Result<(CampaignSpec, CampaignResult)> {
    super::rows::require_format(format)?;
    let shards = check_shards(shards)?;
    let first = &shards[0];
    let (mut spec, text) = shards_campaign(first)?;
    spec.runs = first.campaign_runs;
    let specs = spec.point_specs();
    let sweep = spec.sweep.is_some();
    let mut aggs: Vec<Aggregator> = specs.iter().map(Aggregator::new).collect();
    // the threshold ROC (a plain campaign's: the spec refuses it with a sweep)
    let mut roc_agg = spec.roc.as_ref().map(|r| RocAggregator::new(&spec, r));
    let levels = spec.roc.as_ref().map_or(0, |r| r.scales.len());
    let mut seconds = 0.0;
    for s in &shards {
        seconds += s.seconds;
        let (rn, fname) = s.format.sources();
        let parsed = parse_point_runs(
            &s.dir.join(rn),
            &s.dir.join(fname),
            s.range,
            &spec.policies,
            sweep.then_some(specs.len()),
        )?;
        if let Some(ra) = roc_agg.as_mut() {
            let p = s.dir.join(ROC_RUNS_FILE);
            if !p.exists() {
                return Err(bad(format!(
                    "{}: no {ROC_RUNS_FILE}, but its campaign has [fdi] roc",
                    s.dir.display()
                )));
            }
            let nf: Vec<usize> = parsed.iter().map(|(_, d, _)| d.faults.len()).collect();
            for ((_, draw, rows), rr) in
                parsed
                    .iter()
                    .zip(parse_roc_runs(&p, s.range, &spec.policies, levels, &nf)?)
            {
                ra.add_run(draw, rows, &rr);
            }
        }
        for (p, draw, rows) in parsed {
            aggs[p].add_run(&draw, &rows);
        }
    }
    let mut points: Vec<_> = aggs.into_iter().map(Aggregator::finish).collect();
    let policies = points[0].clone();
    if !sweep {
        points.clear();
    }
    if roc_agg.is_some() {
        let parts: Vec<PathBuf> = shards.iter().map(|s| s.dir.join(ROC_RUNS_FILE)).collect();
        concatenate(out, ROC_RUNS_FILE, &ROC_RUNS_COLUMNS, &parts)?;
    }
    let runs: Vec<PathBuf> = shards
        .iter()
        .map(|s| s.dir.join(s.format.sources().0))
        .collect();
    let faults: Vec<PathBuf> = shards
        .iter()
        .map(|s| s.dir.join(s.format.sources().1))
        .collect();
    if format.csv() {
        concatenate(out, "runs.csv", &runs_columns(sweep), &runs)?;
        concatenate(out, "faults.csv", &faults_columns(sweep), &faults)?;
    }
    if format.parquet() {
        let ident = super::rows::identity(&spec, (1, 1), (0, spec.runs));
        super::rows::write_parquet_pair(out, sweep, &ident, &runs, &faults)?;
    }
    let (kind, adapter) = merged_backend(&shards);
    // a function of the campaign file alone: the unsharded run's figures
    let (detectability, points_detectability) = super::detectability::of_campaign(&spec);
    let result = CampaignResult {
        runs: 0..spec.runs,
        policies,
        points,
        backend_kind: if kind == "gpu" { "gpu" } else { "cpu" },
        adapter,
        seconds,
        resumed_runs: 0,
        roc: roc_agg.map(RocAggregator::finish),
        detectability,
        points_detectability,
    };
    out.write("campaign.toml", text.as_bytes())?;
    Ok((spec, result))
}

/// The campaign the shards ran, from the first shard's `campaign.toml`
/// (its SHA-256 that of the shards) with their seed, and the file's text.
fn shards_campaign(first: &ShardInfo) -> Result<(CampaignSpec, String)> {
    let toml_path = first.dir.join("campaign.toml");
    let text = std::fs::read_to_string(&toml_path)
        .map_err(|e| bad(format!("{}: {e}", toml_path.display())))?;
    let mut spec = CampaignSpec::parse(&toml_path, &text)?;
    if spec.sha256 != first.sha256 {
        return Err(bad(format!(
            "{}: does not match the shards' campaign_sha256",
            toml_path.display()
        )));
    }
    spec.seed = first.seed;
    Ok((spec, text))
}

/// The backend of merged shards: `gpu` where every shard ran on one, else
/// `cpu`, and each shard's adapter once, joined by ` | `.
fn merged_backend(shards: &[ShardInfo]) -> (String, String) {
    let kinds: std::collections::BTreeSet<&str> =
        shards.iter().map(|s| s.backend.as_str()).collect();
    let adapters: std::collections::BTreeSet<&str> =
        shards.iter().map(|s| s.adapter.as_str()).collect();
    let kind = if kinds.len() == 1 && kinds.contains("gpu") {
        "gpu"
    } else {
        "cpu"
    };
    (
        kind.to_string(),
        adapters.into_iter().collect::<Vec<_>>().join(" | "),
    )
}

/// Whether `dir`'s manifest says it holds a `[rare]` campaign's result
/// (read before verifying it, to choose the merge; [`rare_shard_info`]
/// verifies it).
pub fn holds_rare(dir: &Path) -> bool {
    std::fs::read(dir.join(MANIFEST))
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        .is_some_and(|v| v.get("rare").is_some_and(|e| e.is_string()))
}

/// A `[rare]` shard's output ([`rare_output_info`]); a whole run's or a
/// merge's folder is refused.
pub fn rare_shard_info(dir: &Path) -> Result<(ShardInfo, serde_json::Value)> {
    let (info, adapted, shard) = rare_output_info(dir)?;
    if !shard {
        return Err(bad(format!(
            "{}: holds a [rare] campaign's result that is not a shard (run with --shard K/N \
             to split one): nothing to merge",
            dir.display()
        )));
    }
    Ok((info, adapted))
}

/// A `[rare]` campaign's output (a whole run, a shard or a merge), verified
/// against its manifest: what [`check_shards`] compares (its run range:
/// the final runs it holds, of the final stage's `max_runs`; a whole run is
/// shard 1/1), its kept adaptation (`rare_adapted.json`), and whether it
/// is a shard.
pub fn rare_output_info(dir: &Path) -> Result<(ShardInfo, serde_json::Value, bool)> {
    use super::rare::ADAPTED_FILE;
    use super::rows::RARE_RUNS_FILE;
    let manifest = manifest::verify(dir, |v, files| {
        if v.get("rare").and_then(|e| e.as_str()).is_none() {
            return Err(bad(format!(
                "{}: a plain campaign's output, not a shard of a [rare] campaign: merge the \
                 shards of one campaign",
                dir.display()
            )));
        }
        for name in [
            "campaign.toml",
            "summary.json",
            RARE_RUNS_FILE,
            ADAPTED_FILE,
        ] {
            if !files.contains_key(name) {
                return Err(bad(format!(
                    "{}: {MANIFEST} does not list {name}",
                    dir.display()
                )));
            }
        }
        Ok(())
    })?;
    let read = |name: &str| -> Result<serde_json::Value> {
        let p = dir.join(name);
        let text = std::fs::read_to_string(&p).map_err(|e| bad(format!("{}: {e}", p.display())))?;
        serde_json::from_str(&text).map_err(|e| Error::Input {
            path: p.clone(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })
    };
    let v = read("summary.json")?;
    let field = |k: &str| {
        bad(format!(
            "{}: summary.json has no valid '{k}'",
            dir.display()
        ))
    };
    let u = |x: &serde_json::Value, k: &str| x.as_u64().ok_or_else(|| field(k));
    for k in ["campaign_sha256", "seed", "run_range"] {
        if v[k] != manifest[k] {
            return Err(bad(format!(
                "{}: summary.json and manifest.json disagree on '{k}' ({} vs {})",
                dir.display(),
                v[k],
                manifest[k]
            )));
        }
    }
    let shard = !v["shard"].is_null();
    let (k, n) = if shard {
        (
            u(&v["shard"]["k"], "shard.k")?,
            u(&v["shard"]["n"], "shard.n")?,
        )
    } else {
        (1, 1)
    };
    let listed = if shard {
        serde_json::json!([k, n])
    } else {
        serde_json::Value::Null
    };
    if manifest["shard"] != listed {
        return Err(bad(format!(
            "{}: summary.json and manifest.json disagree on 'shard'",
            dir.display()
        )));
    }
    let info = ShardInfo {
        dir: dir.to_path_buf(),
        sha256: v["campaign_sha256"]
            .as_str()
            .ok_or_else(|| field("campaign_sha256"))?
            .to_string(),
        seed: u(&v["seed"], "seed")?,
        campaign_runs: u(&v["rare"]["settings"]["max_runs"], "rare.settings.max_runs")?,
        k,
        n,
        range: (
            u(&v["run_range"][0], "run_range")?,
            u(&v["run_range"][1], "run_range")?,
        ),
        backend: v["backend"]["kind"].as_str().unwrap_or("").to_string(),
        adapter: v["backend"]["adapter"].as_str().unwrap_or("").to_string(),
        seconds: v["rare"]["seconds"].as_f64().unwrap_or(0.0),
        format: Format::Csv,
    };
    Ok((info, read(ADAPTED_FILE)?, shard))
}

/// Merges the shards of a `[rare]` campaign (from [`rare_shard_info`]) into
/// `out`: they must be exactly the shards of one campaign (as
/// [`check_shards`] checks a plain campaign's) and share one adaptation bit
/// for bit (every shard repeats it; a CPU and a GPU adaptation may differ
/// in the last digits of their margins, and then in their proposals);
/// `rare_runs.csv` is their rows concatenated in shard order, and the
/// estimates are recomputed from those rows as the unsharded run computes
/// them ([`super::rare::reduce_rows`]): the result is an unsharded run's
/// whose early stop did not fire (a sharded run has none). Writes
/// `campaign.toml`, `rare_runs.csv` and `rare_adapted.json`; the caller
/// writes the reports.
pub fn merge_rare(
    shards: Vec<(ShardInfo, serde_json::Value)>,
    out: &OutputDir,
) -> Result<(CampaignSpec, super::rare::RareResult)> {
    use super::rows::{parse_rare_runs, RARE_RUNS_COLUMNS, RARE_RUNS_FILE};
    let adapted: std::collections::HashMap<PathBuf, serde_json::Value> = shards
        .iter()
        .map(|(s, a)| (s.dir.clone(), a.clone()))
        .collect();
    let shards = check_shards(shards.into_iter().map(|(s, _)| s).collect())?;
    let first = &shards[0];
    let (spec, text) = shards_campaign(first)?;
    let (Some(rare), Some(m)) = (spec.rare.as_ref(), spec.faults.as_ref()) else {
        return Err(bad(format!(
            "{}: not a [rare] campaign with [faults]",
            first.dir.join("campaign.toml").display()
        )));
    };
    if rare.max_runs != first.campaign_runs {
        return Err(bad(format!(
            "{}: max_runs {} in its campaign.toml, {} in its summary.json",
            first.dir.display(),
            rare.max_runs,
            first.campaign_runs
        )));
    }
    let first_adapted = &adapted[&first.dir];
    for s in &shards[1..] {
        if adapted[&s.dir] != *first_adapted {
            return Err(bad(format!(
                "{}: its adaptation (rare_adapted.json) differs from that of {}: the shards \
                 adapted to different proposals (run every shard on one backend kind, CPU or \
                 GPU, whose margins agree bit for bit)",
                s.dir.display(),
                first.dir.display()
            )));
        }
    }
    let (proposal, stages) = super::rare::adapted_from_json(m, first_adapted).ok_or_else(|| {
        bad(format!(
            "{}: rare_adapted.json is not an adaptation of its campaign",
            first.dir.display()
        ))
    })?;
    let mut rows = Vec::new();
    let mut seconds = 0.0;
    for s in &shards {
        seconds += s.seconds;
        rows.extend(parse_rare_runs(
            &s.dir.join(RARE_RUNS_FILE),
            s.range.0,
            s.range.1 - s.range.0,
            &spec.policies,
        )?);
    }
    let result = super::rare::reduce_rows(
        &spec,
        stages,
        proposal,
        &rows,
        shards.len() as u64,
        merged_backend(&shards),
        seconds,
    )?;
    let parts: Vec<PathBuf> = shards.iter().map(|s| s.dir.join(RARE_RUNS_FILE)).collect();
    concatenate(out, RARE_RUNS_FILE, &RARE_RUNS_COLUMNS, &parts)?;
    out.write("campaign.toml", text.as_bytes())?;
    // the common adaptation, for a replay of the merged folder
    out.write(
        super::rare::ADAPTED_FILE,
        first_adapted.to_string().as_bytes(),
    )?;
    Ok((spec, result))
}
