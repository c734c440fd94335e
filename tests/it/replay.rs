//! `campaign replay`: one run re-created from a campaign output equals its
//! `runs.csv` row field for field (every outcome class; whole, sharded,
//! merged and resumed outputs), and bad requests exit 2 and write nothing.

use crate::common::{csv_records, kill_after_chunks, platoon, tree};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn ok(o: &std::process::Output) {
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

fn campaign(file: &str, out: &Path, extra: &[&str]) {
    let mut args = vec![
        "campaign",
        "run",
        file,
        "--backend",
        "cpu",
        "-q",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    ok(&platoon(&args));
}

/// runs.csv as records: header names to fields, in file order.
fn rows(dir: &Path) -> Vec<BTreeMap<String, String>> {
    csv_records(&dir.join("runs.csv"))
}

/// The outcome class of a row: success (nominal, degraded), failure by
/// collision, by lane departure or by progress alone, or diverged.
fn class(row: &BTreeMap<String, String>) -> &'static str {
    match (
        row["outcome"].as_str(),
        &*row["collision"],
        &*row["lane_departure"],
    ) {
        ("nominal", _, _) => "nominal",
        ("degraded", _, _) => "degraded",
        ("diverged", _, _) => "diverged",
        ("failed", "1", _) => "collision",
        ("failed", _, "1") => "lane departure",
        ("failed", _, _) => "too slow",
        (o, _, _) => panic!("outcome {o}"),
    }
}

/// The first row of each class, by class.
fn one_per_class(dir: &Path) -> BTreeMap<&'static str, BTreeMap<String, String>> {
    let mut out = BTreeMap::new();
    for r in rows(dir) {
        out.entry(class(&r)).or_insert(r);
    }
    out
}

/// Replays `row`'s run and policy from `dir`; the replayed row (summary.json's
/// `replay.runs_csv_row`) must equal `row` in every column.
fn replay_equals(dir: &Path, row: &BTreeMap<String, String>, out: &Path) {
    let o = platoon(&[
        "campaign",
        "replay",
        dir.to_str().unwrap(),
        "--run",
        &row["run"],
        "--policy",
        &row["policy"],
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ]);
    ok(&o);
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let got: BTreeMap<String, String> = s["replay"]["runs_csv_row"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, v)| (k.clone(), v.as_str().unwrap().to_string()))
        .collect();
    assert_eq!(
        &got,
        row,
        "replay of run {} from {}",
        row["run"],
        dir.display()
    );
    assert_eq!(s["scenario"], "replay");
    assert_eq!(s["outcome"], row["outcome"].as_str());
    assert!(out.join("timeseries.csv").exists());
}

#[test]
fn replay_reproduces_the_row_of_every_outcome_class_whole_sharded_merged() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let whole = d.join("whole");
    campaign("tests/data/small.toml", &whole, &[]);
    let shards: Vec<PathBuf> = (1..=2).map(|k| d.join(format!("s{k}"))).collect();
    for (k, s) in shards.iter().enumerate() {
        campaign(
            "tests/data/small.toml",
            s,
            &["--shard", &format!("{}/2", k + 1)],
        );
    }
    let merged = d.join("merged");
    let mut args = vec!["campaign", "merge"];
    args.extend(shards.iter().map(|s| s.to_str().unwrap()));
    args.extend(["--out", merged.to_str().unwrap()]);
    ok(&platoon(&args));
    let diverge = d.join("diverge");
    campaign("tests/data/diverge.toml", &diverge, &[]);

    let classes = one_per_class(&whole);
    for c in ["nominal", "degraded", "collision", "lane departure"] {
        assert!(
            classes.contains_key(c),
            "small.toml no longer gives a {c} row: {:?}",
            classes.keys()
        );
    }
    let mut k = 0;
    let mut next = || {
        k += 1;
        d.join(format!("replay{k}"))
    };
    for row in classes.values() {
        let run: u64 = row["run"].parse().unwrap();
        // the shard that holds the run: runs [0, 5) and [5, 10)
        let shard = &shards[(run >= 5) as usize];
        for src in [&whole, &merged, shard] {
            replay_equals(src, row, &next());
        }
    }
    let diverged = one_per_class(&diverge);
    let row = diverged
        .get("diverged")
        .expect("diverge.toml gives a diverged row");
    replay_equals(&diverge, row, &next());
    // the recording of a diverged run stops where it diverged
    let o = platoon(&[
        "campaign",
        "replay",
        whole.to_str().unwrap(),
        "--run",
        "0",
        "--out",
        next().to_str().unwrap(),
    ]);
    ok(&o);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("equals the stored row"), "{stdout}");
    // default policy: the campaign's first (paper), plots written
    assert!(stdout.contains("policy paper"), "{stdout}");
    assert!(d.join(format!("replay{k}")).join("residuals.svg").exists());
}

#[cfg(unix)]
#[test]
fn replay_from_a_resumed_campaign_equals_its_rows() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("killed");
    let args = [
        "campaign",
        "run",
        "tests/data/small.toml",
        "--backend",
        "cpu",
        "--chunk",
        "1",
        "-q",
        "--out",
        out.to_str().unwrap(),
    ];
    let done = kill_after_chunks(&args, &out, 2) as u64;
    let mut resume: Vec<&str> = args.to_vec();
    resume.push("--resume");
    let o = platoon(&resume);
    ok(&o);
    let all = rows(&out);
    // a run read back from a chunk and one computed after the resume, every policy
    for run in [0, (done + 1).min(9)] {
        for (k, row) in all
            .iter()
            .filter(|r| r["run"] == run.to_string())
            .enumerate()
        {
            replay_equals(&out, row, &dir.path().join(format!("r{run}-{k}")));
        }
    }
}

#[test]
fn bad_replay_requests_exit_2_name_the_culprit_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let c = d.join("c");
    campaign("tests/data/diverge.toml", &c, &[]);
    let s2 = d.join("s2");
    campaign("tests/data/diverge.toml", &s2, &["--shard", "2/2"]);
    let tampered = d.join("tampered");
    std::fs::create_dir(&tampered).unwrap();
    for e in std::fs::read_dir(&c).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, tampered.join(p.file_name().unwrap())).unwrap();
    }
    let runs = tampered.join("runs.csv");
    let text = std::fs::read_to_string(&runs).unwrap();
    std::fs::write(&runs, text.replacen("diverged", "nominal", 1)).unwrap();
    let file = d.join("a-file");
    std::fs::write(&file, "x").unwrap();
    let busy = d.join("busy");
    std::fs::create_dir(&busy).unwrap();
    std::fs::write(busy.join("keep"), "x").unwrap();
    let p = |x: &Path| x.to_str().unwrap().to_string();
    let fresh = p(&d.join("fresh"));
    let cases: Vec<(Vec<String>, String)> = vec![
        (
            vec![p(&d.join("missing")), "--run".into(), "0".into()],
            p(&d.join("missing")),
        ),
        (vec![p(&file), "--run".into(), "0".into()], p(&file)),
        (
            vec!["tests/data".into(), "--run".into(), "0".into()],
            "manifest.json".into(),
        ),
        (
            vec![p(&tampered), "--run".into(), "0".into()],
            "runs.csv does not match".into(),
        ),
        // runs out of range: the campaign's 4 runs, the shard's slice [2, 4)
        (vec![p(&c), "--run".into(), "4".into()], "--run 4".into()),
        (
            vec![p(&c), "--run".into(), "18446744073709551615".into()],
            "--run".into(),
        ),
        (vec![p(&s2), "--run".into(), "1".into()], "--run 1".into()),
        (vec![p(&c), "--run".into(), "-1".into()], "--run".into()),
        (vec![p(&c), "--run".into(), "x".into()], "--run".into()),
        (vec![p(&c)], "--run".into()),
        (
            vec![
                p(&c),
                "--run".into(),
                "0".into(),
                "--policy".into(),
                "bogus".into(),
            ],
            "--policy bogus".into(),
        ),
        (
            vec![
                p(&c),
                "--run".into(),
                "0".into(),
                "--policy".into(),
                "paper".into(),
            ],
            "--policy paper".into(),
        ),
        (
            vec![p(&c), "--run".into(), "0".into(), "--out".into(), p(&busy)],
            "--out".into(),
        ),
        (
            vec![
                p(&c),
                "--run".into(),
                "0".into(),
                "--out".into(),
                p(&c.join("inside")),
            ],
            "--out".into(),
        ),
        (
            vec![
                p(&c),
                "--run".into(),
                "0".into(),
                "--out".into(),
                p(&file.join("below")),
            ],
            "--out".into(),
        ),
    ];
    let before = tree(d);
    for (args, culprit) in cases {
        let mut a = vec!["campaign".to_string(), "replay".into()];
        a.extend(args.clone());
        if !args.contains(&"--out".to_string()) {
            a.extend(["--out".into(), fresh.clone()]);
        }
        let o = platoon(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(&culprit),
            "{args:?}: expected {culprit:?} in: {err}"
        );
        assert_eq!(tree(d), before, "{args:?} wrote something");
    }
}

/// A campaign the GPU kernel computed (lavapipe here): every row replays
/// with exit code 0, as the CPU kernel's arithmetic, which the GPU's
/// matches within its parity criteria and not always bit for bit; a
/// difference is a warning naming the fields, and the recording says where
/// the rows came from.
#[cfg(feature = "gpu")]
#[test]
fn replay_of_a_gpu_campaign_warns_instead_of_failing_on_last_digits() {
    if crate::common::adapter_or_skip(
        "replay_of_a_gpu_campaign_warns_instead_of_failing_on_last_digits",
        || platoon::engine::gpu::Gpu::new(false).map(drop),
    )
    .is_none()
    {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("gpu");
    ok(&platoon(&[
        "campaign",
        "run",
        "tests/data/small.toml",
        "--backend",
        "gpu",
        "-q",
        "--out",
        out.to_str().unwrap(),
    ]));
    let stored = rows(&out);
    let (mut same, mut warned) = (0, 0);
    for (i, row) in stored.iter().enumerate() {
        let rep = dir.path().join(format!("replay{i}"));
        let o = platoon(&[
            "campaign",
            "replay",
            out.to_str().unwrap(),
            "--run",
            &row["run"],
            "--policy",
            &row["policy"],
            "--no-plots",
            "--out",
            rep.to_str().unwrap(),
        ]);
        ok(&o);
        let stdout = String::from_utf8_lossy(&o.stdout);
        let stderr = String::from_utf8_lossy(&o.stderr);
        let summary: serde_json::Value =
            serde_json::from_slice(&std::fs::read(rep.join("summary.json")).unwrap()).unwrap();
        assert_eq!(summary["replay"]["stored_rows_from_gpu"], true);
        if summary["replay"]["matches_stored_row"] == true {
            assert!(stdout.contains("equals the stored row"), "{stdout}");
            same += 1;
        } else {
            assert!(
                stderr.contains("warning: the campaign ran on the GPU"),
                "{stderr}"
            );
            warned += 1;
        }
    }
    eprintln!("GPU campaign replay: {same} rows equal bit for bit, {warned} within parity only");
    assert_eq!(same + warned, stored.len());
}
