//! Campaigns end to end on the CPU backend: determinism, statistics,
//! agreement with the scenario runner, and bad campaign files.

use crate::common::*;
use std::path::Path;

fn run_ok(args: &[&str]) -> String {
    let o = platoon(args);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&read(p)).unwrap()
}

#[test]
fn runs_csv_does_not_depend_on_threads_or_chunk_size() {
    let dir = tempfile::tempdir().unwrap();
    let mut outs = Vec::new();
    for (threads, chunk) in [("1", "3"), ("2", "7"), ("2", "1")] {
        let out = dir.path().join(format!("t{threads}c{chunk}"));
        run_ok(&[
            "campaign",
            "run",
            "tests/data/small.toml",
            "--backend",
            "cpu",
            "--threads",
            threads,
            "--chunk",
            chunk,
            "--out",
            out.to_str().unwrap(),
        ]);
        outs.push(out);
    }
    let base = read(&outs[0].join("runs.csv"));
    assert_eq!(base.lines().count(), 1 + 10 * 3);
    for o in &outs[1..] {
        assert_eq!(read(&o.join("runs.csv")), base, "{}", o.display());
        assert_eq!(
            read(&o.join("faults.csv")),
            read(&outs[0].join("faults.csv"))
        );
    }
    let s = json(&outs[0].join("summary.json"));
    assert_eq!(s["schema_version"], 1);
    assert_eq!(s["runs"], 10);
    assert_eq!(s["backend"]["kind"], "cpu");
    assert_eq!(s["campaign_sha256"].as_str().unwrap().len(), 64);
    for p in ["paper", "none", "remove-vehicle"] {
        let pol = &s["policies"][p];
        assert_eq!(pol["runs"], 10);
        let succ = &pol["success"];
        let (k, n) = (succ["k"].as_u64().unwrap(), succ["n"].as_u64().unwrap());
        assert!(succ["ci_low"].as_f64().unwrap() <= k as f64 / n as f64);
        assert!(succ["ci_high"].as_f64().unwrap() >= k as f64 / n as f64);
        let o = &pol["outcomes"];
        let total: u64 = ["nominal", "degraded", "failed", "diverged"]
            .iter()
            .map(|k| o[k].as_u64().unwrap())
            .sum();
        assert_eq!(total, 10);
    }
    assert!(s["policies"]["none"]["paired_vs_paper"]["mcnemar_p"]
        .as_f64()
        .is_some());
    for f in [
        "summary.csv",
        "report.html",
        "success.svg",
        "progress.svg",
        "margins.svg",
        "spacing.svg",
        "delays.svg",
    ] {
        assert!(outs[0].join(f).is_file(), "{f}");
    }
}

#[test]
fn a_campaign_without_faults_is_all_nominal_without_false_alarms() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("nf");
    run_ok(&[
        "campaign",
        "run",
        "tests/data/nofault.toml",
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
    ]);
    let s = json(&out.join("summary.json"));
    for p in ["paper", "none", "free-faulty-only", "remove-vehicle"] {
        let pol = &s["policies"][p];
        assert_eq!(pol["outcomes"]["nominal"], 6, "{p}: {}", pol["outcomes"]);
        assert_eq!(pol["false_alarm_runs"], 0, "{p}");
        assert_eq!(pol["success"]["rate"], 1.0);
    }
    let mut rdr = csv::Reader::from_path(out.join("runs.csv")).unwrap();
    for r in rdr.records() {
        let r = r.unwrap();
        assert_eq!(&r[2], "nominal");
        assert_eq!(
            &r[5], "1",
            "progress ratio of a fault-free run against its reference"
        );
    }
}

#[test]
fn the_campaign_form_of_the_seed_scenario_matches_the_scenario_run() {
    use platoon::sim::{run_scenario, ScenarioName, ScenarioSpec};
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("seed");
    run_ok(&[
        "campaign",
        "run",
        "tests/data/seed_fault.toml",
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
    ]);
    let mut rdr = csv::Reader::from_path(out.join("runs.csv")).unwrap();
    let rows: Vec<csv::StringRecord> = rdr.records().map(|r| r.unwrap()).collect();
    for (row, name) in rows
        .iter()
        .zip([ScenarioName::Reconfigured, ScenarioName::Faulty])
    {
        let sc = run_scenario::<f64>(&ScenarioSpec::seed(name)).unwrap();
        assert_eq!(&row[2], sc.outcome.name(), "{}", name.name());
        let progress: f64 = row[5].parse().unwrap();
        assert!(
            (progress - sc.mission.progress_ratio).abs() < 1e-3,
            "{}: {progress} vs {}",
            name.name(),
            sc.mission.progress_ratio
        );
        let delay: f64 = row[9].parse().unwrap();
        let t_scenario = sc.declarations[0].t;
        assert!(
            (10.0 + delay - t_scenario).abs() <= 0.01 + 1e-9,
            "{}: {} vs {t_scenario}",
            name.name(),
            10.0 + delay
        );
    }
}

fn assert_bad_campaign(body: &str, line: usize, needle: &str) {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("bad.toml");
    std::fs::write(&file, body).unwrap();
    let out = dir.path().join("out");
    let o = platoon(&[
        "campaign",
        "run",
        file.to_str().unwrap(),
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    let loc = format!("bad.toml:{line}:");
    assert!(stderr.contains(&loc), "expected {loc} in: {stderr}");
    assert!(stderr.contains(needle), "expected '{needle}' in: {stderr}");
    assert!(!out.exists(), "an output folder was created");
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "something was written"
    );
}

const GOOD: &str = r#"[campaign]
name = "x"
runs = 4
seed = 1
duration_s = 5.0
policies = ["paper"]

[faults]
per_platoon = [1, 1]
onset_s = [1.0, 2.0]

[faults.components]
k = 1.0

[faults.magnitude]
k = [0.1, 0.5]
"#;

#[test]
fn bad_campaign_files_exit_2_name_the_line_and_write_nothing() {
    // the good file is good
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("good.toml");
    std::fs::write(&file, GOOD).unwrap();
    platoon::campaign::CampaignSpec::load(&file).expect("GOOD parses");

    assert_bad_campaign(
        &GOOD.replace("runs = 4", "runs = \"four\""),
        3,
        "invalid type",
    );
    assert_bad_campaign(
        &GOOD.replace("seed = 1\n", "seed = 1\nsped = 2\n"),
        5,
        "unknown field `sped`",
    );
    assert_bad_campaign(
        &GOOD.replace("runs = 4", "runs = -4"),
        3,
        "runs must be a positive integer",
    );
    assert_bad_campaign(
        &GOOD.replace("policies = [\"paper\"]", "policies = []"),
        6,
        "at least one policy",
    );
    assert_bad_campaign(
        &GOOD.replace("k = [0.1, 0.5]", "k = [0.5, 0.1]"),
        16,
        "upside down",
    );
    assert_bad_campaign(
        &GOOD.replace("policies = [\"paper\"]", "policies = [\"papr\"]"),
        6,
        "unknown policy 'papr'",
    );
    assert_bad_campaign(
        &GOOD.replace("k = 1.0", "kk = 1.0"),
        13,
        "unknown component 'kk'",
    );
    assert_bad_campaign(
        &GOOD.replace("onset_s = [1.0, 2.0]", "onset_s = [2.0, 1.0]"),
        10,
        "upside down",
    );
}
