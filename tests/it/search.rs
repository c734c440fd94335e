//! `campaign search`: what the folder holds, that every found run replays
//! to its stored row, that random search is the campaign's own runs, and
//! what a search refuses.

use crate::common::*;
use platoon::campaign::sampling::draw_run;
use platoon::campaign::search::{faults_of_words, nominal_draw, parse_words, SEARCH_COLUMNS};
use std::collections::BTreeMap;
use std::path::Path;

fn search_args(file: &str, out: &Path, extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = ["campaign", "search", file, "--backend", "cpu", "--out"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    v.push(out.to_str().unwrap().to_string());
    v.extend(extra.iter().map(|s| s.to_string()));
    v
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

#[test]
fn a_search_writes_its_found_runs_and_each_replays_to_its_row() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    let o = platoon(&search_args(
        "tests/data/rare.toml",
        &out,
        &["--budget", "120", "--top", "3"],
    ));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("worst-case search toward failed"),
        "{stdout}"
    );
    for f in [
        "campaign.toml",
        "runs.csv",
        "search.csv",
        "search.svg",
        "report.html",
        "summary.json",
        "manifest.json",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let s = json(&out.join("summary.json"));
    let search = &s["search"];
    assert_eq!(search["event"], "failed");
    assert_eq!(search["budget"], 120);
    let found = csv_records(&out.join("search.csv"));
    let header: Vec<String> = csv::Reader::from_path(out.join("search.csv"))
        .unwrap()
        .headers()
        .unwrap()
        .iter()
        .map(String::from)
        .collect();
    assert_eq!(header, SEARCH_COLUMNS);
    let rows = csv_records(&out.join("runs.csv"));
    assert_eq!(found.len(), rows.len());
    assert_eq!(found.len(), 6, "3 per method");
    let spec = load("tests/data/rare.toml");
    for method in ["cross_entropy", "random"] {
        let m = &search["methods"][method];
        assert_eq!(m["simulations"], 120, "{method}");
        let mine: Vec<_> = found.iter().filter(|f| f["method"] == method).collect();
        assert_eq!(mine.len(), 3);
        // most severe first, and the summary's best is the first row's
        let scores: Vec<f64> = mine
            .iter()
            .map(|f| f["score"].parse::<f64>().unwrap_or(f64::NEG_INFINITY))
            .collect();
        assert!(scores.windows(2).all(|w| w[0] <= w[1]), "{scores:?}");
        let failures = m["failures"].as_u64().unwrap();
        assert_eq!(m["first_failure"].is_null(), failures == 0, "{m}");
        if let Some(first) = m["first_failure"].as_u64() {
            assert!((1..=120).contains(&first));
        }
        for (i, f) in mine.iter().enumerate() {
            assert_eq!(f["rank"], (i + 1).to_string());
            let run: u64 = f["run"].parse().unwrap();
            let words = parse_words(&f["words"]).unwrap();
            let faults = faults_of_words(&spec, &words).unwrap();
            assert_eq!(
                platoon::campaign::rows::faults_cell(&faults),
                f["faults"],
                "{method} rank {}",
                i + 1
            );
            if method == "random" {
                // random search is the campaign's own run of this index
                assert!(run < 120);
                assert_eq!(faults, draw_run(&spec, run).faults, "run {run}");
            } else {
                assert!(run >= 1 << 62, "{run}");
            }
        }
    }
    // every found run replays to its stored row
    for (i, f) in found.iter().enumerate() {
        let row = rows
            .iter()
            .find(|r| r["run"] == f["run"] && r["policy"] == f["policy"])
            .unwrap_or_else(|| panic!("no runs.csv row for {f:?}"));
        assert_eq!(row["outcome"], f["outcome"]);
        let replay = dir.path().join(format!("replay{i}"));
        let o = platoon(&[
            "campaign",
            "replay",
            out.to_str().unwrap(),
            "--run",
            &f["run"],
            "--policy",
            &f["policy"],
            "--no-plots",
            "--out",
            replay.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let r = json(&replay.join("summary.json"));
        assert_eq!(r["replay"]["matches_stored_row"], true, "{r}");
        let got: BTreeMap<String, String> = r["replay"]["runs_csv_row"]
            .as_object()
            .unwrap()
            .iter()
            .map(|(k, v)| (k.clone(), v.as_str().unwrap().to_string()))
            .collect();
        assert_eq!(&got, row, "replay of {f:?}");
    }
    // the summary's replay commands name the folder, the run and the policy
    let cmd = search["methods"]["cross_entropy"]["top"][0]["replay"]
        .as_str()
        .unwrap()
        .to_string();
    assert!(
        cmd.contains(out.to_str().unwrap()) && cmd.contains("--run"),
        "{cmd}"
    );
}

#[test]
fn random_search_draws_the_campaigns_own_faults() {
    for file in ["tests/data/rare.toml", "campaigns/coverage.toml"] {
        let spec = load(file);
        for run in 0..200 {
            let d = nominal_draw(&spec, run);
            assert_eq!(d.faults, draw_run(&spec, run).faults, "{file} run {run}");
            let words: Vec<u32> = d.words.iter().map(|w| w.1).collect();
            assert_eq!(faults_of_words(&spec, &words).unwrap(), d.faults);
            // too few or too many words are refused
            assert!(faults_of_words(&spec, &words[..words.len() - 1]).is_err());
            let mut more = words.clone();
            more.push(7);
            assert!(faults_of_words(&spec, &more).is_err());
        }
    }
}

#[test]
fn bad_searches_exit_2_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    for (file, extra, says) in [
        (
            "tests/data/nofault.toml",
            &[][..],
            "the campaign has no [faults]",
        ),
        (
            "tests/data/rare.toml",
            &["--event", "crash"][..],
            "--event crash: expected collision, lane_departure or failed",
        ),
        (
            "tests/data/rare.toml",
            &["--policy", "remove-vehicle"][..],
            "--policy remove-vehicle: not one of the campaign's policies (paper, none)",
        ),
        ("tests/data/rare.toml", &["--budget", "0"][..], "--budget"),
        (
            "tests/data/rare.toml",
            &["--top", "1001"][..],
            "--top 1001: expected 1 to 1000",
        ),
    ] {
        let o = platoon(&search_args(file, &out, extra));
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{file} {extra:?}: {stderr}");
        assert!(stderr.contains(says), "{file} {extra:?}: {stderr}");
        assert!(!out.exists(), "{file} {extra:?}");
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            0,
            "{extra:?}"
        );
    }
    // an existing folder is refused and left alone
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("keep"), b"x").unwrap();
    let o = platoon(&search_args(
        "tests/data/rare.toml",
        &out,
        &["--budget", "10"],
    ));
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("exists already"));
    assert_eq!(std::fs::read(out.join("keep")).unwrap(), b"x");
}

#[test]
fn a_search_folder_refuses_a_merge_and_an_unknown_run() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    let o = platoon(&search_args(
        "tests/data/rare.toml",
        &out,
        &["--budget", "20", "--top", "1", "-q"],
    ));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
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
        stderr.contains("worst-case search") && stderr.contains("merge does not apply"),
        "{stderr}"
    );
    assert!(!merged.exists());
    let replay = dir.path().join("r");
    let o = platoon(&[
        "campaign",
        "replay",
        out.to_str().unwrap(),
        "--run",
        "5",
        "--out",
        replay.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--run 5: not one of the runs the search"),
        "{stderr}"
    );
    assert!(!replay.exists());
    // a changed search.csv is refused by the manifest
    let p = out.join("search.csv");
    let mut b = std::fs::read(&p).unwrap();
    b.push(b'\n');
    std::fs::write(&p, b).unwrap();
    let found = csv_records(&p);
    let o = platoon(&[
        "campaign",
        "replay",
        out.to_str().unwrap(),
        "--run",
        &found[0]["run"],
        "--out",
        replay.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(!replay.exists());
}

/// Ctrl-C stops a search between stages with exit code 130 and keeps
/// nothing (a search is not resumable).
#[cfg(unix)]
#[test]
fn ctrl_c_stops_a_search_and_keeps_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    let mut child = spawn_platoon(&search_args(
        "campaigns/rare.toml",
        &out,
        &["--budget", "100000"],
    ));
    std::thread::sleep(std::time::Duration::from_millis(2500));
    sigint(&child);
    let (code, stderr) = wait_exit(&mut child);
    assert_eq!(code, Some(130), "{stderr}");
    assert!(
        stderr.contains("a search is not resumable; nothing was kept"),
        "{stderr}"
    );
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}
