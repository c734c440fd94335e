//! Diverged runs and interruption.

use crate::common::{kill_after_chunks, run_args, sigint, spawn_platoon, wait_exit};
use std::process::Command;

#[test]
fn diverged_runs_are_marked_and_kept_out_of_every_figure() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d");
    let o = Command::new(env!("CARGO_BIN_EXE_platoon"))
        .args([
            "campaign",
            "run",
            "tests/data/diverge.toml",
            "--backend",
            "cpu",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let mut rdr = csv::Reader::from_path(out.join("runs.csv")).unwrap();
    let outcomes: Vec<String> = rdr.records().map(|r| r.unwrap()[2].to_string()).collect();
    assert_eq!(outcomes, vec!["diverged"; 4]);
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let p = &s["policies"]["none"];
    assert_eq!(p["outcomes"]["diverged"], 4);
    assert_eq!(p["success"]["n"], 0, "diverged runs are not trials");
    assert_eq!(p["progress_ratio"]["n"], 0);
    assert!(
        p["progress_ratio"]["mean"].is_null(),
        "no mean over diverged runs: {}",
        p["progress_ratio"]
    );
}

#[cfg(unix)]
#[test]
fn ctrl_c_stops_cleanly_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("interrupted");
    let mut child = spawn_platoon(&run_args(
        "campaigns/coverage.toml",
        &out,
        &["--chunk", "2"],
    ));
    // let it start and write its first chunks, then interrupt
    std::thread::sleep(std::time::Duration::from_millis(2500));
    sigint(&child);
    let (code, stderr) = wait_exit(&mut child);
    assert_eq!(code, Some(130), "{stderr}");
    assert!(
        stderr.contains("interrupted") && stderr.contains("--resume"),
        "{stderr}"
    );
    assert!(
        !out.exists(),
        "a result folder was left under its final name"
    );
    // only the hidden partial folder, kept for --resume, with no result file in it
    let left: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(left, vec![".interrupted.partial".to_string()]);
    let partial = dir.path().join(".interrupted.partial");
    for f in ["runs.csv", "faults.csv", "summary.json", "report.html"] {
        assert!(
            !partial.join(f).exists(),
            "{f} written by an interrupted run"
        );
    }
}

#[cfg(unix)]
#[test]
fn a_campaign_killed_mid_way_resumes_to_the_uninterrupted_result() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    let o = Command::new(env!("CARGO_BIN_EXE_platoon"))
        .args([
            "campaign",
            "run",
            "tests/data/small.toml",
            "--backend",
            "cpu",
            "--chunk",
            "1",
            "--out",
            whole.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0));
    let out = dir.path().join("killed");
    let done = kill_after_chunks(
        &[
            "campaign",
            "run",
            "tests/data/small.toml",
            "--backend",
            "cpu",
            "--chunk",
            "1",
            "--out",
            out.to_str().unwrap(),
        ],
        &out,
        3,
    );
    assert!((3..10).contains(&done), "{done} chunks");
    assert!(!out.exists(), "a killed run left its result folder");
    let o = Command::new(env!("CARGO_BIN_EXE_platoon"))
        .args([
            "campaign",
            "run",
            "tests/data/small.toml",
            "--backend",
            "cpu",
            "--chunk",
            "1",
            "--resume",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains(&format!("resumed {done} runs")), "{stdout}");
    for f in ["runs.csv", "faults.csv"] {
        assert_eq!(
            std::fs::read(out.join(f)).unwrap(),
            std::fs::read(whole.join(f)).unwrap(),
            "{f}"
        );
    }
    let figures = |p: &std::path::Path| {
        let mut v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(p.join("summary.json")).unwrap()).unwrap();
        v.as_object_mut().unwrap().remove("seconds");
        v
    };
    assert_eq!(figures(&out), figures(&whole));
    assert!(
        !dir.path().join(".killed.partial").exists(),
        "partial folder left after the resumed run"
    );
}
