//! `--format csv|parquet|both`: runs.parquet and faults.parquet hold the
//! CSVs' rows with typed columns and the campaign's identity; merge and
//! resume work over Parquet shards and give what the CSVs give; bad
//! `--format` values and a resume under another format exit 2 and write
//! nothing; pandas, polars and pyarrow read the files back
//! (python/tests/test_parquet.py, run from here).

use crate::common::{ci, kill_after_chunks, platoon, tree};
use platoon::campaign::parquet::{key_values, read_records};
use platoon::campaign::rows::{FAULTS_SCHEMA, RUNS_SCHEMA};
use std::path::{Path, PathBuf};

const FILE: &str = "tests/data/columnar.toml";

fn ok(o: &std::process::Output) {
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

fn run_args<'a>(out: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec![
        "campaign",
        "run",
        FILE,
        "--backend",
        "cpu",
        "-q",
        "--out",
        out.to_str().unwrap(),
    ];
    a.extend_from_slice(extra);
    a
}

fn run(out: &Path, extra: &[&str]) {
    ok(&platoon(&run_args(out, extra)));
}

fn merge(dirs: &[PathBuf], out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args: Vec<String> = vec!["campaign".into(), "merge".into()];
    args.extend(dirs.iter().map(|d| d.to_str().unwrap().to_string()));
    args.extend(["--out".into(), out.to_str().unwrap().to_string()]);
    args.extend(extra.iter().map(|s| s.to_string()));
    platoon(&args)
}

fn csv_records(p: &Path) -> Vec<Vec<String>> {
    csv::Reader::from_path(p)
        .unwrap()
        .records()
        .map(|r| r.unwrap().iter().map(String::from).collect())
        .collect()
}

fn pq_records(p: &Path, runs: bool) -> Vec<Vec<String>> {
    let cols: &[_] = if runs { &RUNS_SCHEMA } else { &FAULTS_SCHEMA };
    read_records(p, cols)
        .unwrap()
        .iter()
        .map(|r| r.iter().map(String::from).collect())
        .collect()
}

fn row_files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| {
            (n.starts_with("runs.") || n.starts_with("faults."))
                && (n.ends_with(".csv") || n.ends_with(".parquet"))
        })
        .collect();
    v.sort();
    v
}

fn manifest_files(dir: &Path) -> Vec<String> {
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
    m["files"].as_object().unwrap().keys().cloned().collect()
}

/// Asserts that nothing under a folder changed, naming what did.
fn same_tree(before: &std::collections::BTreeMap<PathBuf, Vec<u8>>, dir: &Path, what: &str) {
    let after = tree(dir);
    let changed: Vec<_> = before
        .keys()
        .chain(after.keys())
        .filter(|k| before.get(*k) != after.get(*k))
        .collect();
    assert!(changed.is_empty(), "{what}: changed {changed:?}");
}

/// summary.json without the wall time and the adapter (not figures).
fn figures(p: &Path) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(p.join("summary.json")).unwrap()).unwrap();
    for k in ["seconds", "backend"] {
        v.as_object_mut().unwrap().remove(k);
    }
    v
}

#[test]
fn parquet_rows_are_the_csv_rows_typed_with_the_campaign_identity() {
    let d = tempfile::tempdir().unwrap();
    let (plain, csv, both, pq) = (
        d.path().join("plain"),
        d.path().join("csv"),
        d.path().join("both"),
        d.path().join("pq"),
    );
    run(&plain, &["--chunk", "5"]);
    run(&csv, &["--chunk", "5", "--format", "csv"]);
    run(&both, &["--chunk", "5", "--format", "both"]);
    run(&pq, &["--chunk", "5", "--format", "parquet"]);
    // the default is csv, and csv writes what it always wrote
    assert_eq!(row_files(&plain), ["faults.csv", "runs.csv"]);
    assert_eq!(
        tree(&plain).keys().collect::<Vec<_>>(),
        tree(&csv).keys().collect::<Vec<_>>()
    );
    for f in ["runs.csv", "faults.csv", "summary.csv"] {
        let a = std::fs::read(plain.join(f)).unwrap();
        assert_eq!(a, std::fs::read(csv.join(f)).unwrap(), "{f}");
        assert_eq!(a, std::fs::read(both.join(f)).unwrap(), "{f}");
    }
    assert_eq!(figures(&plain), figures(&both));
    assert_eq!(figures(&plain), figures(&pq));
    assert_eq!(
        row_files(&both),
        ["faults.csv", "faults.parquet", "runs.csv", "runs.parquet"]
    );
    assert_eq!(row_files(&pq), ["faults.parquet", "runs.parquet"]);
    for dir in [&plain, &both, &pq] {
        for f in row_files(dir) {
            assert!(manifest_files(dir).contains(&f), "{}: {f}", dir.display());
        }
    }
    // the Parquet files read back as the CSVs' records, cell for cell
    let runs = csv_records(&plain.join("runs.csv"));
    let faults = csv_records(&plain.join("faults.csv"));
    assert_eq!(runs.len(), 24);
    for dir in [&both, &pq] {
        assert_eq!(pq_records(&dir.join("runs.parquet"), true), runs);
        assert_eq!(pq_records(&dir.join("faults.parquet"), false), faults);
    }
    // the same bytes whether or not the CSVs are written beside them
    for f in ["runs.parquet", "faults.parquet"] {
        assert_eq!(
            std::fs::read(both.join(f)).unwrap(),
            std::fs::read(pq.join(f)).unwrap(),
            "{f}"
        );
    }
    // the data exercise every kind of cell: no fault, undetected faults
    // (empty list entries), several faults, sensor and other faults, every profile
    let col = |name: &str| RUNS_SCHEMA.iter().position(|c| c.name == name).unwrap();
    let (fi, fd) = (col("faults_injected"), col("fault_delays_s"));
    assert!(runs.iter().any(|r| r[fi] == "0"), "a run without faults");
    assert!(runs.iter().any(|r| r[fi].parse::<u32>().unwrap() >= 2));
    assert!(
        runs.iter()
            .any(|r| r[fi] != "0" && r[fd].split(';').any(str::is_empty)),
        "an undetected fault"
    );
    assert!(runs
        .iter()
        .any(|r| r[col("first_detection_delay_s")].is_empty()));
    for k in [7, 8, 9, 10] {
        assert!(faults.iter().any(|r| r[k].is_empty()), "empty {k}");
        assert!(faults.iter().any(|r| !r[k].is_empty()), "filled {k}");
    }
    // identity and units in the metadata
    let sha = platoon::campaign::spec::sha256_hex(&std::fs::read(FILE).unwrap());
    for (f, table) in [("runs.parquet", "runs"), ("faults.parquet", "faults")] {
        let kv: std::collections::BTreeMap<String, String> =
            key_values(&pq.join(f)).unwrap().into_iter().collect();
        assert_eq!(kv["platoon.campaign"], "columnar");
        assert_eq!(kv["platoon.campaign_sha256"], sha);
        assert_eq!(kv["platoon.seed"], "12");
        assert_eq!(kv["platoon.campaign_runs"], "12");
        assert_eq!(kv["platoon.shard"], "1/1");
        assert_eq!(kv["platoon.run_range"], "[0, 12]");
        assert_eq!(kv["platoon.table"], table);
        assert_eq!(kv["platoon.version"], env!("CARGO_PKG_VERSION"));
        let units: serde_json::Value = serde_json::from_str(&kv["platoon.units"]).unwrap();
        let schema: &[_] = if table == "runs" {
            &RUNS_SCHEMA
        } else {
            &FAULTS_SCHEMA
        };
        for c in schema {
            assert_eq!(units[c.name], c.unit, "{f}: {}", c.name);
        }
    }
    // replay reads runs.parquet when there is no runs.csv
    for run in [0, 7] {
        let o = platoon(&[
            "campaign",
            "replay",
            pq.to_str().unwrap(),
            "--run",
            &run.to_string(),
            "--policy",
            "none",
            "--no-plots",
            "--out",
            d.path().join(format!("replay{run}")).to_str().unwrap(),
        ]);
        ok(&o);
        assert!(String::from_utf8_lossy(&o.stdout).contains("equals the stored row"));
    }
}

#[test]
fn merging_parquet_shards_gives_what_merging_csv_shards_gives() {
    let d = tempfile::tempdir().unwrap();
    let whole = d.path().join("whole");
    run(&whole, &["--format", "both"]);
    let mut pq_shards = Vec::new();
    let mut csv_shards = Vec::new();
    for k in 1..=3 {
        let shard = format!("{k}/3");
        let p = d.path().join(format!("pq{k}"));
        run(&p, &["--shard", &shard, "--format", "parquet"]);
        pq_shards.push(p);
        let c = d.path().join(format!("csv{k}"));
        run(&c, &["--shard", &shard]);
        csv_shards.push(c);
    }
    let from_csv = d.path().join("from_csv");
    ok(&merge(&csv_shards, &from_csv, &[]));
    // the shards' format by default: Parquet in, Parquet out
    let from_pq = d.path().join("from_pq");
    ok(&merge(&pq_shards, &from_pq, &[]));
    assert_eq!(row_files(&from_pq), ["faults.parquet", "runs.parquet"]);
    assert_eq!(row_files(&from_csv), ["faults.csv", "runs.csv"]);
    // the same statistics, byte for byte
    assert_eq!(
        std::fs::read(from_csv.join("summary.csv")).unwrap(),
        std::fs::read(from_pq.join("summary.csv")).unwrap()
    );
    assert_eq!(figures(&from_csv), figures(&from_pq));
    assert_eq!(figures(&whole), figures(&from_pq));
    let runs = csv_records(&whole.join("runs.csv"));
    let faults = csv_records(&whole.join("faults.csv"));
    assert_eq!(pq_records(&from_pq.join("runs.parquet"), true), runs);
    assert_eq!(pq_records(&from_pq.join("faults.parquet"), false), faults);
    let kv: std::collections::BTreeMap<String, String> = key_values(&from_pq.join("runs.parquet"))
        .unwrap()
        .into_iter()
        .collect();
    assert_eq!(kv["platoon.shard"], "1/1");
    assert_eq!(kv["platoon.run_range"], "[0, 12]");
    // --format csv from Parquet shards: the unsharded run's CSV bytes
    let pq_to_csv = d.path().join("pq_to_csv");
    ok(&merge(&pq_shards, &pq_to_csv, &["--format", "csv"]));
    for f in ["runs.csv", "faults.csv", "summary.csv"] {
        assert_eq!(
            std::fs::read(whole.join(f)).unwrap(),
            std::fs::read(pq_to_csv.join(f)).unwrap(),
            "{f}"
        );
    }
    // mixed shards: read each as it is, write both by default
    let mixed = d.path().join("mixed");
    let shards = vec![
        pq_shards[0].clone(),
        csv_shards[1].clone(),
        pq_shards[2].clone(),
    ];
    ok(&merge(&shards, &mixed, &[]));
    assert_eq!(
        row_files(&mixed),
        ["faults.csv", "faults.parquet", "runs.csv", "runs.parquet"]
    );
    assert_eq!(
        std::fs::read(whole.join("runs.csv")).unwrap(),
        std::fs::read(mixed.join("runs.csv")).unwrap()
    );
    assert_eq!(pq_records(&mixed.join("runs.parquet"), true), runs);
    assert_eq!(pq_records(&mixed.join("faults.parquet"), false), faults);
    // the unsharded run's Parquet bytes, however the rows were sharded and read
    for f in ["runs.parquet", "faults.parquet"] {
        let want = std::fs::read(whole.join(f)).unwrap();
        assert_eq!(want, std::fs::read(from_pq.join(f)).unwrap(), "{f}");
        assert_eq!(want, std::fs::read(mixed.join(f)).unwrap(), "{f}");
    }
    // a shard's Parquet file is verified against its manifest
    for f in ["runs.parquet", "faults.parquet"] {
        let p = pq_shards[1].join(f);
        let good = std::fs::read(&p).unwrap();
        let mut bytes = good.clone();
        let mid = bytes.len() / 2;
        bytes[mid] ^= 1;
        std::fs::write(&p, &bytes).unwrap();
        let out = d.path().join(format!("tampered-{f}"));
        let o = merge(&pq_shards, &out, &[]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(f) && err.contains("manifest"), "{err}");
        assert!(!out.exists());
        std::fs::write(&p, &good).unwrap();
    }
}

#[test]
fn bad_format_values_exit_2_name_the_flag_and_write_nothing() {
    let d = tempfile::tempdir().unwrap();
    let shard = d.path().join("s");
    run(&shard, &["--runs", "2"]);
    let before = tree(d.path());
    for bad in [
        "",
        "CSV",
        "Parquet",
        "parquett",
        "json",
        "csv,parquet",
        " both",
        "arrow",
    ] {
        let out = d.path().join("out");
        let o = platoon(&run_args(&out, &["--runs", "2", "--format", bad]));
        let m = merge(std::slice::from_ref(&shard), &out, &["--format", bad]);
        for o in [o, m] {
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{bad:?}: {err}");
            assert!(err.contains("--format"), "{bad:?}: {err}");
            for v in ["csv", "parquet", "both"] {
                assert!(err.contains(v), "{bad:?}: {err}");
            }
        }
        same_tree(&before, d.path(), &format!("{bad:?}"));
    }
}

#[cfg(unix)]
#[test]
fn resume_refuses_another_format_and_continues_in_its_own() {
    use platoon::campaign::rows::Format;
    let d = tempfile::tempdir().unwrap();
    let whole = d.path().join("whole");
    run(&whole, &["--chunk", "1", "--format", "both"]);
    for started in Format::ALL {
        let out = d.path().join(format!("killed-{}", started.name()));
        let args = run_args(&out, &["--chunk", "1", "--format", started.name()]);
        kill_after_chunks(&args, &out, 2);
        let parent = d.path().to_path_buf();
        let before = tree(&parent);
        for other in Format::ALL.into_iter().filter(|f| *f != started) {
            let mut a = run_args(&out, &["--chunk", "1", "--format", other.name()]);
            a.push("--resume");
            let o = platoon(&a);
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{started:?} -> {other:?}: {err}");
            assert!(
                err.contains(&format!("--format {}", other.name()))
                    && err.contains(&format!("--format {}", started.name())),
                "{err}"
            );
            same_tree(&before, &parent, &format!("{started:?} -> {other:?}"));
        }
        let mut a = args.clone();
        a.push("--resume");
        ok(&platoon(&a));
        let mut want: Vec<&str> = Vec::new();
        if started.csv() {
            want.extend(["faults.csv", "runs.csv"]);
        }
        if started.parquet() {
            want.extend(["faults.parquet", "runs.parquet"]);
        }
        want.sort();
        assert_eq!(row_files(&out), want);
        for f in &want {
            assert_eq!(
                std::fs::read(out.join(f)).unwrap(),
                std::fs::read(whole.join(f)).unwrap(),
                "{started:?}: {f}"
            );
        }
        // a finished folder: only its own format is "already complete"
        let before = tree(&parent);
        for other in Format::ALL.into_iter().filter(|f| *f != started) {
            let mut a = run_args(&out, &["--chunk", "1", "--format", other.name()]);
            a.push("--resume");
            let o = platoon(&a);
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(
                o.status.code(),
                Some(2),
                "finished {started:?} -> {other:?}: {err}"
            );
            assert!(err.contains("--format"), "{err}");
            same_tree(
                &before,
                &parent,
                &format!("finished {started:?} -> {other:?}"),
            );
        }
    }
}

/// pandas, polars and pyarrow read the files back (python/tests/test_parquet.py)
/// with the interpreter named by PLATOON_PYTHON (which has pytest, pandas,
/// polars and pyarrow: .ci/run makes such a venv). Without PLATOON_PYTHON the
/// test is skipped with a note, except under CI, where it fails.
#[test]
fn pandas_polars_and_pyarrow_read_the_parquet_files() {
    let Some(python) = std::env::var_os("PLATOON_PYTHON").filter(|p| !p.is_empty()) else {
        assert!(
            !ci(),
            "CI is set but PLATOON_PYTHON is not: .ci/run makes a venv with pytest, pandas, polars and pyarrow"
        );
        eprintln!(
            "pandas_polars_and_pyarrow_read_the_parquet_files: skipped (set PLATOON_PYTHON to a python with pytest, pandas, polars and pyarrow)"
        );
        return;
    };
    let o = std::process::Command::new(python)
        .args([
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "python/tests/test_parquet.py",
        ])
        .env("PLATOON_BIN", env!("CARGO_BIN_EXE_platoon"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("PLATOON_PYTHON runs");
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}
