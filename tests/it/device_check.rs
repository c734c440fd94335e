//! `deploy/gpu/device_check.sh`, the one prepared call for a machine with a
//! hardware GPU, run end to end here at its lavapipe size (`SMALL=1`) with
//! the binary under test (`PLATOON_BIN`): every step passes, both mappings
//! are measured at each workgroup size, the parity campaigns agree, and
//! everything lands under `$OUT`. Needs an adapter (`CI` makes its absence
//! a failure, as in `gpu_parity`).
#![cfg(feature = "gpu")]

use std::path::Path;
use std::process::Command;

use crate::common;

#[test]
fn the_device_check_runs_end_to_end_on_a_small_size() {
    let Some(()) =
        common::adapter_or_skip("the_device_check_runs_end_to_end_on_a_small_size", || {
            platoon::engine::gpu::Gpu::new(false).map(drop)
        })
    else {
        return;
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = tempfile::tempdir().unwrap();
    let run = Command::new("bash")
        .arg(root.join("deploy/gpu/device_check.sh"))
        .current_dir(out.path())
        .env("OUT", out.path().join("out"))
        .env("SMALL", "1")
        .env("BUDGET_S", "400")
        .env("PLATOON_BIN", env!("CARGO_BIN_EXE_platoon"))
        .output()
        .expect("bash runs");
    let dir = out.path().join("out");
    let read = |f: &str| std::fs::read_to_string(dir.join(f)).unwrap_or_default();
    let status = read("status.txt");
    assert!(
        run.status.success(),
        "{status}\n{}\n{}",
        String::from_utf8_lossy(&run.stdout),
        read("check.log")
    );
    // adapters, parity, the study, one scale run per mapping, the CPU
    assert_eq!(status.lines().count(), 6, "{status}");
    assert!(status.lines().all(|l| l.starts_with("ok ")), "{status}");
    // both mappings at both workgroup sizes, each a bench JSON object
    let gpu = read("gpu.jsonl");
    for mapping in ["lane", "vehicle"] {
        for wg in [8, 64] {
            let want = format!("\"workgroup_size\":{wg},\"gpu_mapping\":\"{mapping}\"");
            assert_eq!(
                gpu.lines().filter(|l| l.contains(&want)).count(),
                1,
                "{want}:\n{gpu}"
            );
        }
    }
    for line in gpu.lines().chain(read("gpu_scale.jsonl").lines()) {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        assert!(v["vehicle_steps_per_s"].as_f64().unwrap() > 0.0, "{line}");
    }
    assert_eq!(read("gpu_scale.jsonl").lines().count(), 2);
    // the parity campaigns: the mappings' runs.csv are the same file
    let lane = read("parity/lane/runs.csv");
    assert!(lane.lines().count() > 1);
    assert_eq!(lane, read("parity/vehicle/runs.csv"));
    let summary = read("summary.txt");
    assert!(
        summary.contains("lane mapping: outcome class differs from the CPU in")
            && summary.contains("vehicle mapping: outcome class differs from the CPU in")
            && summary.contains("mapping vehicle wg 64"),
        "{summary}"
    );
    // nothing outside $OUT
    let names: Vec<_> = std::fs::read_dir(out.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("out")]);
}
