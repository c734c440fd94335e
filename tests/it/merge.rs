//! Sharded campaigns and their exact merge.

use crate::common::*;
use std::path::{Path, PathBuf};
use std::process::Command;

fn run(file: &str, out: &Path, extra: &[&str]) {
    let mut args = vec![
        "campaign",
        "run",
        file,
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    let o = platoon(&args);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn merge(dirs: &[PathBuf], out: &Path) -> std::process::Output {
    let mut args: Vec<String> = vec!["campaign".into(), "merge".into()];
    args.extend(dirs.iter().map(|d| d.to_str().unwrap().to_string()));
    args.extend(["--out".into(), out.to_str().unwrap().to_string()]);
    Command::new(env!("CARGO_BIN_EXE_platoon"))
        .args(&args)
        .output()
        .unwrap()
}

fn figures(p: &Path) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(p.join("summary.json")).unwrap()).unwrap();
    // wall time and adapter are not figures
    for k in ["seconds", "backend"] {
        v.as_object_mut().unwrap().remove(k);
    }
    v
}

#[test]
fn merging_1_3_and_7_shards_reproduces_the_unsharded_run() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    run("tests/data/small.toml", &whole, &[]);
    let runs = std::fs::read(whole.join("runs.csv")).unwrap();
    let faults = std::fs::read(whole.join("faults.csv")).unwrap();
    // the excitation figures are in the compared summary (a function of
    // the campaign file: every shard and the merge recompute them)
    assert!(
        figures(&whole)["detectability"]["components"]["U_m"]["peak_ratio"]
            .as_f64()
            .unwrap()
            > 1.0
    );
    for n in [1, 3, 7] {
        let mut shards = Vec::new();
        // out of order on purpose: merge sorts by shard index
        for k in (1..=n).rev() {
            let d = dir.path().join(format!("n{n}k{k}"));
            run(
                "tests/data/small.toml",
                &d,
                &["--shard", &format!("{k}/{n}")],
            );
            shards.push(d);
        }
        let merged = dir.path().join(format!("merged{n}"));
        let o = merge(&shards, &merged);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert_eq!(
            std::fs::read(merged.join("runs.csv")).unwrap(),
            runs,
            "runs.csv of {n} shards"
        );
        assert_eq!(
            std::fs::read(merged.join("faults.csv")).unwrap(),
            faults,
            "faults.csv of {n} shards"
        );
        assert_eq!(
            figures(&merged),
            figures(&whole),
            "summary.json of {n} shards"
        );
    }
}

#[test]
fn merge_refuses_missing_duplicate_and_foreign_shards() {
    let dir = tempfile::tempdir().unwrap();
    let d = |name: &str| dir.path().join(name);
    run("tests/data/small.toml", &d("a1"), &["--shard", "1/3"]);
    run("tests/data/small.toml", &d("a2"), &["--shard", "2/3"]);
    run("tests/data/small.toml", &d("a3"), &["--shard", "3/3"]);
    run(
        "tests/data/small.toml",
        &d("seed"),
        &["--shard", "3/3", "--seed", "99"],
    );
    run("tests/data/nofault.toml", &d("other"), &["--shard", "3/3"]);
    let cases: Vec<(Vec<PathBuf>, &str)> = vec![
        (vec![d("a1"), d("a2")], "missing shard(s): 3/3"),
        (
            vec![d("a1"), d("a2"), d("a2"), d("a3")],
            "duplicate shard 2/3",
        ),
        (vec![d("a1"), d("a2"), d("seed")], "seed 99 differs"),
        (vec![d("a1"), d("a2"), d("other")], "another campaign file"),
    ];
    for (dirs, needle) in cases {
        let out = d("merged");
        let o = merge(&dirs, &out);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{needle}: {stderr}");
        assert!(stderr.contains(needle), "expected '{needle}' in {stderr}");
        assert!(!out.exists(), "{needle}: wrote an output");
    }
}
