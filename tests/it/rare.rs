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

    // a final run replays to its rare_runs.csv row (redrawn from the kept
    // adaptation): the first run, and under each policy a run at the event
    let rows = csv_records(&out.join("rare_runs.csv"));
    let mut picks = vec![("0".to_string(), "paper".to_string())];
    for policy in ["paper", "none"] {
        if let Some(r) = rows
            .iter()
            .find(|r| r["policy"] == policy && r["event"] == "1")
        {
            picks.push((r["run"].clone(), policy.to_string()));
        }
    }
    assert!(picks.len() >= 2, "no run at the event");
    for (k, (run, policy)) in picks.iter().enumerate() {
        let rec = dir.path().join(format!("p{k}"));
        let o = platoon(&[
            "campaign",
            "replay",
            out.to_str().unwrap(),
            "--run",
            run,
            "--policy",
            policy,
            "--out",
            rec.to_str().unwrap(),
            "--no-plots",
        ]);
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{run} {policy}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(
            stdout.contains("equals the stored row of rare_runs.csv"),
            "{stdout}"
        );
        let want = rows
            .iter()
            .find(|r| &r["run"] == run && &r["policy"] == policy)
            .unwrap();
        let got = &json(&rec.join("summary.json"))["replay"]["replayed_row"];
        for (c, v) in want {
            assert_eq!(got[c.as_str()], v.as_str(), "{run} {policy} {c}");
        }
    }
    // a run the final stage did not reach is refused, naming the range
    let o = platoon(&[
        "campaign",
        "replay",
        out.to_str().unwrap(),
        "--run",
        &final_runs.to_string(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains(&format!("holds runs 0 to {}", final_runs - 1))
    );
    // a whole run's folder is not a shard: nothing to merge
    let merged = dir.path().join("m");
    let o = platoon(&[
        "campaign",
        "merge",
        out.to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("holds a [rare] campaign's result that is not a shard"),
        "{stderr}"
    );
    assert!(!merged.exists());
}

/// The `rare` block of a summary.json without what differs between one
/// process and shards that each repeat the adaptation (wall time, the
/// adaptation's repeats).
fn rare_figures(dir: &std::path::Path) -> serde_json::Value {
    let mut r = rare_block(dir);
    for k in ["simulations_spent", "adaptations"] {
        r.as_object_mut().unwrap().remove(k);
    }
    r
}

/// A [rare] campaign in shards: each shard repeats the adaptation and runs
/// its slice of the final stage (slices that do not fall on chunk ends);
/// their merge gives the rows and the estimates of the unsharded run whose
/// early stop does not fire (a target no 300 runs meet), says how many
/// simulations the shards spent, and refuses what is not exactly the
/// shards of one adaptation; a requeued finished shard is complete.
#[test]
fn rare_shards_merge_to_the_unsharded_run() {
    let dir = tempfile::tempdir().unwrap();
    let file = "tests/data/rare_sharded.toml";
    let whole = dir.path().join("whole");
    let o = platoon(&run_args(file, &whole, &["-q"]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let w = json(&whole.join("summary.json"));
    assert_eq!(w["rare"]["final_runs"], 300, "the early stop fired");
    assert!(whole.join("rare_adapted.json").is_file());

    let shards: Vec<std::path::PathBuf> =
        (1..=3).map(|k| dir.path().join(format!("s{k}"))).collect();
    for (k, s) in shards.iter().enumerate() {
        let shard = format!("{}/3", k + 1);
        let o = platoon(&run_args(file, s, &["--shard", &shard]));
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(
            stdout.contains(&format!("of shard {shard} (final runs")),
            "{stdout}"
        );
        let (lo, hi) = (100 * k as u64, 100 * (k as u64 + 1));
        // the start line says what the shard runs, as validate does
        let slice = format!("final runs {lo}..{hi} of 300 (shard {shard}: all of them");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains(&slice),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let o = platoon(&["campaign", "validate", file, "--shard", &shard]);
        assert!(String::from_utf8_lossy(&o.stdout).contains(&slice));
        let v = json(&s.join("summary.json"));
        assert_eq!(v["shard"], serde_json::json!({"k": k + 1, "n": 3}));
        assert_eq!(v["run_range"], serde_json::json!([lo, hi]));
        assert_eq!(v["rare"]["final_runs"], 100);
        // its rows are the unsharded run's of its slice
        let rows = csv_records(&s.join("rare_runs.csv"));
        assert_eq!(rows.len(), 200);
        assert_eq!(rows[0]["run"], lo.to_string());
        assert!(s.join("rare_adapted.json").is_file());
    }
    // a requeued shard that finished is complete, and left alone
    let before = tree(&shards[1]);
    let o = platoon(&run_args(file, &shards[1], &["--shard", "2/3", "--resume"]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("already complete"));
    assert_eq!(tree(&shards[1]), before);
    // ... but not under another shard's name
    let o = platoon(&run_args(file, &shards[1], &["--shard", "3/3", "--resume"]));
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("another campaign, seed, run count or shard")
    );

    let merged = dir.path().join("m");
    let mut args = vec!["campaign".to_string(), "merge".into()];
    args.extend(shards.iter().rev().map(|s| s.to_str().unwrap().to_string()));
    args.extend(["--out".into(), merged.to_str().unwrap().into()]);
    let o = platoon(&args);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        stdout.contains("merged 3 shards of [rare] campaign"),
        "{stdout}"
    );
    assert_eq!(
        std::fs::read(merged.join("rare_runs.csv")).unwrap(),
        std::fs::read(whole.join("rare_runs.csv")).unwrap()
    );
    assert_eq!(rare_figures(&merged), rare_figures(&whole));
    let m = json(&merged.join("summary.json"));
    assert!(m["shard"].is_null());
    assert_eq!(m["run_range"], serde_json::json!([0, 300]));
    let adapted: u64 = m["rare"]["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["runs"].as_u64().unwrap())
        .sum();
    assert_eq!(m["rare"]["adaptations"], 3);
    assert_eq!(
        m["rare"]["simulations_spent"].as_u64().unwrap(),
        w["rare"]["simulations"].as_u64().unwrap() + 2 * adapted
    );
    assert!(merged.join("report.html").is_file() && merged.join("rare.svg").is_file());
    // the merged folder's runs replay, from any shard's slice
    for run in ["5", "250"] {
        let o = platoon(&[
            "campaign",
            "replay",
            merged.to_str().unwrap(),
            "--run",
            run,
            "--out",
            dir.path().join(format!("r{run}")).to_str().unwrap(),
            "--no-plots",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(
            String::from_utf8_lossy(&o.stdout).contains("equals the stored row of rare_runs.csv")
        );
    }

    // any shard count: one shard, and shards smaller than a chunk
    for n in [1u64, 7] {
        let dirs: Vec<std::path::PathBuf> = (1..=n)
            .map(|k| dir.path().join(format!("n{n}-{k}")))
            .collect();
        for (k, d) in dirs.iter().enumerate() {
            let shard = format!("{}/{n}", k + 1);
            let o = platoon(&run_args(file, d, &["--shard", &shard, "-q"]));
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        }
        let m = dir.path().join(format!("m{n}"));
        let mut args = vec!["campaign".to_string(), "merge".into(), "-q".into()];
        args.extend(dirs.iter().map(|s| s.to_str().unwrap().to_string()));
        args.extend(["--out".into(), m.to_str().unwrap().into()]);
        let o = platoon(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(
            std::fs::read(m.join("rare_runs.csv")).unwrap(),
            std::fs::read(whole.join("rare_runs.csv")).unwrap(),
            "{n} shards"
        );
        assert_eq!(rare_figures(&m), rare_figures(&whole), "{n} shards");
    }

    // refused, located, nothing written: a missing shard, a merged folder,
    // a plain campaign's shard, and shards of two adaptations
    let refused = |dirs: &[&std::path::Path], what: &str| {
        let out = dir.path().join("refused");
        let mut args = vec!["campaign".to_string(), "merge".into()];
        args.extend(dirs.iter().map(|s| s.to_str().unwrap().to_string()));
        args.extend(["--out".into(), out.to_str().unwrap().into()]);
        let o = platoon(&args);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{what}: {stderr}");
        assert!(stderr.contains(what), "{what}: {stderr}");
        assert!(!out.exists(), "{what}");
    };
    refused(&[&shards[0], &shards[1]], "missing shard(s): 3/3");
    refused(&[&merged, &shards[1]], "is not a shard");
    refused(&[&whole], "is not a shard");
    let plain = dir.path().join("plain");
    let o = platoon(&run_args(
        "campaigns/quick.toml",
        &plain,
        &["--runs", "4", "--shard", "1/2", "-q"],
    ));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    refused(&[&shards[0], &plain], "not a shard of a [rare] campaign");
    refused(
        &[&shards[0], &shards[1], &shards[2], &shards[2]],
        "duplicate shard 3/3",
    );
    // a shard whose adaptation differs by one bit of one stage's level
    // (its manifest kept consistent, as a shard adapted elsewhere would be)
    let odd = dir.path().join("odd");
    std::fs::create_dir(&odd).unwrap();
    for (p, b) in tree(&shards[2]) {
        std::fs::write(odd.join(p), b).unwrap();
    }
    let mut a = json(&odd.join("rare_adapted.json"));
    let bits = a["stages"][0]["level_bits"].as_u64().unwrap();
    a["stages"][0]["level_bits"] = serde_json::json!(bits ^ 1);
    let bytes = a.to_string().into_bytes();
    std::fs::write(odd.join("rare_adapted.json"), &bytes).unwrap();
    let mut man = json(&odd.join("manifest.json"));
    man["files"]["rare_adapted.json"] = serde_json::json!({
        "bytes": bytes.len(),
        "sha256": platoon::campaign::spec::sha256_hex(&bytes),
    });
    std::fs::write(odd.join("manifest.json"), man.to_string()).unwrap();
    refused(
        &[&shards[0], &shards[1], &odd],
        "adapted to different proposals",
    );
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
    // the staging files are gone from the result; the adaptation it read
    // back stays, the uninterrupted run's
    for f in ["chunks", "progress.json"] {
        assert!(!out.join(f).exists(), "{f}");
    }
    assert_eq!(
        std::fs::read(out.join("rare_adapted.json")).unwrap(),
        std::fs::read(whole.join("rare_adapted.json")).unwrap()
    );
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
