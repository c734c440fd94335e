//! Rare-failure campaigns (`[rare]`): what the folder holds, the estimate
//! recomputed from its rows, and what such a campaign refuses.

use crate::common::*;
use platoon::campaign::rows::RARE_RUNS_COLUMNS;
use std::collections::BTreeMap;

fn json(path: &std::path::Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

#[test]
fn a_rare_campaign_writes_an_estimate_its_rows_reproduce() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let o = platoon(&run_args("tests/data/rare.toml", &out, &[]));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("P(failed) by importance sampling"),
        "{stdout}"
    );
    for f in ["campaign.toml", "rare.svg", "report.html", "manifest.json"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let s = json(&out.join("summary.json"));
    let r = &s["rare"];
    assert_eq!(r["event"], "failed");
    let final_runs = r["final_runs"].as_u64().unwrap();
    let stages = r["stages"].as_array().unwrap();
    assert!(!stages.is_empty() && stages.len() <= 3, "{stages:?}");
    let adapted: u64 = stages.iter().map(|x| x["runs"].as_u64().unwrap()).sum();
    assert_eq!(r["simulations"].as_u64().unwrap(), adapted + final_runs);
    assert!(final_runs > 0 && final_runs <= 300 && final_runs.is_multiple_of(60));
    let defensive = r["settings"]["defensive"].as_f64().unwrap();

    // the rows: every final run under every policy, in order
    let mut rd = csv::Reader::from_path(out.join("rare_runs.csv")).unwrap();
    let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
    assert_eq!(header, RARE_RUNS_COLUMNS);
    let mut sums: BTreeMap<String, (u64, f64, f64, u64)> = BTreeMap::new();
    let mut weights: BTreeMap<u64, f64> = BTreeMap::new();
    for rec in rd.records() {
        let rec = rec.unwrap();
        let run: u64 = rec[0].parse().unwrap();
        let hit = &rec[2] == "1";
        let w: f64 = rec[3].parse().unwrap();
        // one weight per run, shared by its policies (common draws),
        // positive and bounded by the defensive mixture
        assert_eq!(*weights.entry(run).or_insert(w), w, "run {run}");
        assert!(
            w > 0.0 && w <= 1.0 / defensive * (1.0 + 1e-12),
            "run {run}: weight {w}"
        );
        // the event is the outcome class `failed`
        assert_eq!(hit, &rec[4] == "failed", "run {run}: {rec:?}");
        // ... and a failure is a margin below 0 (the collision's at or below)
        let m = |k: usize| -> f64 { rec[k].parse().unwrap_or(f64::NAN) };
        let by_margins = m(5) <= 0.0 || m(6) < 0.0 || m(7) < 0.0 || m(7).is_nan();
        if &rec[4] != "diverged" {
            assert_eq!(hit, by_margins, "run {run}: {rec:?}");
        }
        assert!(!rec[8].is_empty(), "run {run}: every run has a fault");
        let e = sums.entry(rec[1].to_string()).or_default();
        e.0 += 1;
        let y = if hit { w } else { 0.0 };
        e.1 += y;
        e.2 += y * y;
        e.3 += hit as u64;
    }
    assert_eq!(weights.len() as u64, final_runs);
    assert_eq!(
        r["order"].as_array().unwrap(),
        &[serde_json::json!("paper"), serde_json::json!("none")]
    );
    for (policy, (n, s1, s2, hits)) in sums {
        let p = &r["policies"][&policy];
        assert_eq!(n, final_runs, "{policy}");
        assert_eq!(p["hits"].as_u64().unwrap(), hits, "{policy}");
        let nf = n as f64;
        let mean = s1 / nf;
        let se = (((s2 - nf * mean * mean) / (nf - 1.0)).max(0.0) / nf).sqrt();
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1e-300);
        assert!(
            close(p["estimate"].as_f64().unwrap(), mean),
            "{policy}: {p}"
        );
        assert!(close(p["std_error"].as_f64().unwrap(), se), "{policy}: {p}");
        let (lo, hi) = (
            p["ci_low"].as_f64().unwrap(),
            p["ci_high"].as_f64().unwrap(),
        );
        assert!(lo <= mean && mean <= hi && lo >= 0.0, "{policy}: {p}");
        // a policy not trusted says why
        assert_eq!(
            p["trusted"].as_bool().unwrap(),
            p["warning"].is_null(),
            "{p}"
        );
        let conv = p["convergence"].as_array().unwrap();
        assert_eq!(conv.len() as u64, final_runs / 60, "{policy}");
    }
    assert_eq!(r["paired"].as_array().unwrap().len(), 1);

    // replay and merge refuse its folder, saying why
    let (merged, replayed) = (dir.path().join("m"), dir.path().join("p"));
    for args in [
        vec![
            "campaign",
            "replay",
            out.to_str().unwrap(),
            "--run",
            "0",
            "--out",
            replayed.to_str().unwrap(),
        ],
        vec![
            "campaign",
            "merge",
            out.to_str().unwrap(),
            "--out",
            merged.to_str().unwrap(),
        ],
    ] {
        let o = platoon(&args);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(
            stderr.contains("holds a [rare] campaign's result"),
            "{args:?}: {stderr}"
        );
        assert!(!merged.exists() && !replayed.exists(), "{args:?}");
    }
}

#[test]
fn a_rare_campaign_is_not_sharded_yet() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let o = platoon(&run_args("tests/data/rare.toml", &out, &["--shard", "1/2"]));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--shard 1/2: a [rare] campaign is not sharded yet"),
        "{stderr}"
    );
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

/// summary.json's `rare` block without its seconds (the one field a
/// resumed run may not share).
fn rare_block(dir: &std::path::Path) -> serde_json::Value {
    let mut r = json(&dir.join("summary.json"))["rare"].clone();
    r.as_object_mut().unwrap().remove("seconds");
    r
}

/// A `[rare]` campaign killed (SIGKILL) after some of its final chunks
/// resumes from its kept adaptation and chunks to the rows and the estimate
/// of an uninterrupted run; a resume with another seed is refused and
/// leaves the kept chunks alone.
#[test]
fn a_killed_rare_campaign_resumes_to_the_rows_and_estimate_of_a_whole_run() {
    let dir = tempfile::tempdir().unwrap();
    let file = "tests/data/rare_long.toml";
    let whole = dir.path().join("whole");
    let o = platoon(&run_args(file, &whole, &["-q"]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.path().join("int");
    let kept = kill_after_chunk_files(&run_args(file, &out, &[]), &out, 3, ".rare_runs.csv");
    assert!(kept >= 3, "{kept}");
    let staging = dir.path().join(".int.partial");
    assert!(staging.join("rare_adapted.json").is_file());
    assert!(!out.exists());
    // the PID file of the killed process aside (the next process takes it over)
    let kept_files = || {
        let mut t = tree(&staging);
        t.retain(|p, _| p.as_os_str() != ".lock");
        t
    };
    let before = kept_files();
    let o = platoon(&run_args(file, &out, &["--resume", "--seed", "5"]));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("cannot resume"), "{stderr}");
    assert_eq!(
        kept_files(),
        before,
        "a refused resume touched the kept run"
    );
    // the resume reads the kept chunks back: a copy with one row's event
    // flipped resumes to another estimate
    let copy = dir.path().join(".t.partial");
    std::fs::create_dir_all(copy.join("chunks")).unwrap();
    for (p, b) in &before {
        if b != b"/" {
            std::fs::write(copy.join(p), b).unwrap();
        }
    }
    let first = copy.join("chunks/000000000000.rare_runs.csv");
    let text = std::fs::read_to_string(&first).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let k = lines
        .iter()
        .position(|l| l.split(',').nth(2) == Some("0"))
        .expect("a row without the event");
    let mut f: Vec<String> = lines[k].split(',').map(String::from).collect();
    f[2] = "1".into();
    lines[k] = f.join(",");
    std::fs::write(&first, lines.join("\n") + "\n").unwrap();
    let tampered = dir.path().join("t");
    let o = platoon(&run_args(file, &tampered, &["--resume", "-q"]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_ne!(
        rare_block(&tampered)["policies"],
        rare_block(&whole)["policies"],
        "the resume did not read its kept chunk"
    );
    let o = platoon(&run_args(file, &out, &["--resume", "-q"]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read(out.join("rare_runs.csv")).unwrap(),
        std::fs::read(whole.join("rare_runs.csv")).unwrap(),
        "rare_runs.csv"
    );
    assert_eq!(rare_block(&out), rare_block(&whole));
    assert!(!staging.exists());
    // the staging files are gone from the result
    for f in ["chunks", "progress.json", "rare_adapted.json"] {
        assert!(!out.join(f).exists(), "{f}");
    }
}

/// Ctrl-C stops a `[rare]` campaign between stages or chunks with exit
/// code 130, keeping what it completed for `--resume`.
#[cfg(unix)]
#[test]
fn ctrl_c_stops_a_rare_campaign_and_keeps_it_for_resume() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let mut child = spawn_platoon(&run_args("campaigns/rare.toml", &out, &[]));
    std::thread::sleep(std::time::Duration::from_millis(2500));
    sigint(&child);
    let (code, stderr) = wait_exit(&mut child);
    assert_eq!(code, Some(130), "{stderr}");
    assert!(
        stderr.contains("interrupted") && stderr.contains("run again with --resume"),
        "{stderr}"
    );
    assert!(!out.exists());
    let staging = dir.path().join(".r.partial");
    assert!(staging.join("progress.json").is_file());
    assert!(
        !staging.join(".lock").exists(),
        "the PID file outlived the process"
    );
}
