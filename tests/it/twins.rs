//! The fault-free twin of every run (docs/model.md, "Outcome"): its outcome
//! class in runs.csv, the failures attributed to the faults (a run failed,
//! its twin did not) with their intervals and paired differences, the
//! warning of a campaign whose twins fail, and the like-for-like progress
//! ratio (the final leader against the same vehicle of the twin).

use crate::common::*;
use platoon::campaign::metrics::{TWIN_COLLISION, TWIN_LANE_DEPARTURE};
use platoon::campaign::summary::TWIN_FAILURE_SHARE;
use platoon::mission::Outcome;
use platoon::reconfig::{Policy, ReconfigurationPolicy};
use std::path::{Path, PathBuf};

fn run(file: &str, out: &Path, extra: &[&str]) -> std::process::Output {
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
    o
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
}

/// runs.csv's cells of `column`, row by row.
fn cells(dir: &Path, column: &str) -> Vec<String> {
    let mut r = csv::Reader::from_path(dir.join("runs.csv")).unwrap();
    let k = r
        .headers()
        .unwrap()
        .iter()
        .position(|h| h == column)
        .unwrap();
    r.records().map(|x| x.unwrap()[k].to_string()).collect()
}

#[test]
fn every_row_has_its_twins_outcome_and_every_policy_its_attributable_failures() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("small");
    let o = run("tests/data/small.toml", &out, &[]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!stderr.contains("warning:"), "{stderr}");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("fault-free twins: 10 of 10 nominal"),
        "{stdout}"
    );
    assert!(stdout.contains("attributable failure"), "{stdout}");
    // no spread: every twin is the nominal platoon, which keeps its lane
    assert!(cells(&out, "twin_outcome").iter().all(|c| c == "nominal"));
    assert!(cells(&out, "twin_failure").iter().all(|c| c.is_empty()));
    let s = json(&out.join("summary.json"));
    assert_eq!(s["warnings"], serde_json::json!([]));
    assert_eq!(s["twins"]["runs"], 10);
    assert_eq!(s["twins"]["nominal"], 10);
    assert_eq!(s["twins"]["warn_above"], TWIN_FAILURE_SHARE);
    let outcomes = cells(&out, "outcome");
    let policies = cells(&out, "policy");
    for p in ["paper", "none", "remove-vehicle"] {
        let pol = &s["policies"][p];
        let failed = outcomes
            .iter()
            .zip(&policies)
            .filter(|(o, q)| *q == p && *o == "failed")
            .count();
        // every twin nominal: the attributable failures are the failures
        let af = &pol["attributable_failure"];
        assert_eq!(af["k"], failed as u64, "{p}");
        assert_eq!(af["n"], pol["success"]["n"], "{p}");
        assert_eq!(pol["failed_with_twin"], 0);
        let vs = pol["attributable_vs"].as_object().unwrap();
        let others: Vec<&str> = ["none", "paper", "remove-vehicle"]
            .into_iter()
            .filter(|o| *o != p)
            .collect();
        assert_eq!(vs.keys().map(String::as_str).collect::<Vec<_>>(), others);
        for (o, d) in vs {
            // the difference is antisymmetric: this minus that
            let back = &s["policies"][o.as_str()]["attributable_vs"][p];
            assert_eq!(d["a_only"], back["b_only"], "{p} vs {o}");
            let diff = d["difference"].as_f64().unwrap();
            assert!((diff + back["difference"].as_f64().unwrap()).abs() < 1e-15);
            let rate = |q: &str| {
                s["policies"][q]["attributable_failure"]["rate"]
                    .as_f64()
                    .unwrap()
            };
            assert!((diff - (rate(p) - rate(o))).abs() < 1e-12, "{p} vs {o}");
        }
    }
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    for m in [
        "paper,attributable_failure,",
        "none,twin.failed,0,",
        "none,attributable_vs.paper.difference,",
        "paper,attributable_vs.remove-vehicle.mcnemar_p,",
    ] {
        assert!(csv.contains(m), "{m} in\n{csv}");
    }
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("<h2>Failures caused by the faults</h2>"));
    assert!(!html.contains("class=\"warning\""));
}

#[test]
fn a_campaign_whose_twins_fail_is_warned_about_and_its_figures_survive_a_merge() {
    let dir = tempfile::tempdir().unwrap();
    let file = "tests/data/twins_fail.toml";
    let whole = dir.path().join("whole");
    let o = run(file, &whole, &[]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    let warning = stderr
        .lines()
        .find(|l| l.starts_with("warning: "))
        .unwrap_or_else(|| panic!("no warning in {stderr}"));
    for needle in [
        "fault-free twins",
        "cause: lane departure",
        "[control] lateral = true",
        "[spread]",
    ] {
        assert!(warning.contains(needle), "{needle} in {warning}");
    }
    let s = json(&whole.join("summary.json"));
    let t = &s["twins"];
    let failing = t["failed"].as_u64().unwrap() + t["diverged"].as_u64().unwrap();
    assert!(failing as f64 > TWIN_FAILURE_SHARE * 8.0, "{t}");
    assert_eq!(t["lane_departure"], t["failed"]);
    let warnings = s["warnings"].as_array().unwrap();
    assert_eq!(warnings.len(), 1);
    assert_eq!(
        format!("warning: {}", warnings[0].as_str().unwrap()),
        warning
    );
    let html = std::fs::read_to_string(whole.join("report.html")).unwrap();
    assert!(html.contains("class=\"warning\""));
    assert!(html.contains("cause: lane departure"));
    // the rows: a failed twin names its cause, the same on every row of a run
    let (twin, why) = (cells(&whole, "twin_outcome"), cells(&whole, "twin_failure"));
    assert_eq!(
        twin.iter().filter(|c| *c == "failed").count() as u64,
        2 * failing
    );
    for (k, (c, w)) in twin.iter().zip(&why).enumerate() {
        assert_eq!(c == "failed", w.contains("lane_departure"), "row {k}");
        assert_eq!((c, w), (&twin[k & !1], &why[k & !1]), "row {k}");
    }
    // the attributable figures count only the runs whose twin is nominal
    let nominal = t["nominal"].as_u64().unwrap();
    for p in ["paper", "none"] {
        assert_eq!(s["policies"][p]["attributable_failure"]["n"], nominal);
        let fw = s["policies"][p]["failed_with_twin"].as_u64().unwrap();
        let failed = s["policies"][p]["outcomes"]["failed"].as_u64().unwrap();
        let k = s["policies"][p]["attributable_failure"]["k"]
            .as_u64()
            .unwrap();
        assert_eq!(failed, fw + k, "{p}");
    }
    // two shards merged: the same twins, warnings and attributable figures
    let shards: Vec<PathBuf> = (1..=2)
        .map(|k| {
            let d = dir.path().join(format!("k{k}"));
            run(file, &d, &["--shard", &format!("{k}/2")]);
            d
        })
        .collect();
    let merged = dir.path().join("merged");
    let mut args = vec!["campaign".to_string(), "merge".to_string()];
    args.extend(shards.iter().map(|d| d.to_str().unwrap().to_string()));
    args.extend(["--out".into(), merged.to_str().unwrap().to_string()]);
    let o = platoon(&args);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains(warning));
    let m = json(&merged.join("summary.json"));
    assert_eq!(m["twins"], s["twins"]);
    assert_eq!(m["warnings"], s["warnings"]);
    for p in ["paper", "none"] {
        for k in [
            "attributable_failure",
            "failed_with_twin",
            "attributable_vs",
        ] {
            assert_eq!(m["policies"][p][k], s["policies"][p][k], "{p} {k}");
        }
    }
    assert_eq!(
        std::fs::read(merged.join("runs.csv")).unwrap(),
        std::fs::read(whole.join("runs.csv")).unwrap()
    );
}

#[test]
fn the_twins_outcome_follows_from_its_metrics() {
    let e = evaluate({
        let mut s = load("tests/data/twins_fail.toml");
        s.runs = 4;
        s
    });
    for (lanes, rows) in e.lanes.iter().zip(&e.rows) {
        let twin = &lanes[0];
        for r in rows {
            let bits = (twin.collision as u32 * TWIN_COLLISION)
                | (twin.lane_departure as u32 * TWIN_LANE_DEPARTURE);
            assert_eq!(r.twin_failure, bits);
            let want = if twin.diverged {
                Outcome::Diverged
            } else if bits != 0 {
                Outcome::Failed
            } else {
                Outcome::Nominal
            };
            assert_eq!(r.twin_outcome, want);
        }
    }
}

/// The progress ratio compares the final leader with the same vehicle of
/// the twin. Under `remove-vehicle` in `paper.toml` the leader is removed
/// and its follower leads: against the twin's leader it was credited with
/// the gap it had closed on it. Without the spread every vehicle has the
/// same drive, and the ratio never exceeds 1; with it, the new leader may
/// be a faster vehicle than the one it followed (drive parameters 1 to 5 %
/// apart), which it then shows by at most a few per mille.
#[test]
fn the_progress_ratio_compares_the_final_leader_with_the_same_vehicle_of_the_twin() {
    let remove = |spread: bool| {
        let mut spec = load("campaigns/paper.toml");
        spec.runs = if spread { 24 } else { 1 };
        if !spread {
            spec.spread = Default::default();
        }
        spec.policies = vec![Policy::RemoveVehicle];
        evaluate(spec)
    };
    let (mut worst, mut worst_old) = (0.0f64, 0.0f64);
    for (spread, bound) in [(false, 1e-12), (true, 0.02)] {
        let e = remove(spread);
        for (lanes, rows) in e.lanes.iter().zip(&e.rows) {
            let (twin, lane, row) = (&lanes[0], &lanes[1], &rows[0]);
            assert_eq!(row.policy.name(), "remove-vehicle");
            let l = lane.leader.expect("a leader");
            assert!(l > 0, "the faulty leader is removed");
            assert_eq!(row.progress_ratio, lane.leader_distance / twin.distances[l]);
            assert!(
                row.progress_ratio <= 1.0 + bound,
                "spread {spread}: {}",
                row.progress_ratio
            );
            if !spread {
                worst = worst.max(row.progress_ratio);
                worst_old = worst_old.max(lane.leader_distance / twin.leader_distance);
            }
        }
    }
    eprintln!("no spread: like for like {worst}, against the twin's leader {worst_old}");
    // against the twin's leader the new leader was credited with closing up
    // on it: 1.0043 here before the range-sensor predecessor rule (the
    // follower now keeps a larger gap: 0.9955 since, 2026-12-20), which the
    // bound above no longer depends on
}
