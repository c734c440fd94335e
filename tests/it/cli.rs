//! The binary's contract: outputs, exit codes, nothing written on bad input.

use crate::common::*;
use std::path::Path;

fn assert_bad_usage(args: &[&str], needle: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("out");
    let mut full: Vec<&str> = args.to_vec();
    let out_s = out_dir.to_str().unwrap().to_string();
    full.extend(["--out", &out_s]);
    let o = platoon(&full);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: stderr {stderr}");
    assert!(stderr.contains(needle), "{args:?}: stderr {stderr}");
    assert!(!out_dir.exists(), "{args:?} wrote {out_dir:?}");
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "{args:?} left files"
    );
}

#[test]
fn bad_scenario_input_exits_2_and_writes_nothing() {
    assert_bad_usage(&["scenario", "normal", "--dt", "0"], "--dt");
    assert_bad_usage(&["scenario", "normal", "--dt", "-0.001"], "--dt");
    assert_bad_usage(&["scenario", "normal", "--dt", "0.006"], "stability");
    assert_bad_usage(&["scenario", "normal", "--duration", "-5"], "--duration");
    assert_bad_usage(&["scenario", "normal", "--duration", "abc"], "duration");
    assert_bad_usage(&["scenario", "highway"], "unknown scenario 'highway'");
}

#[test]
fn scenario_writes_the_interface_files() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("faulty");
    let o = platoon(&[
        "scenario",
        "faulty",
        "--duration",
        "20",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("outcome failed"), "{stdout}");
    for f in [
        "timeseries.csv",
        "summary.json",
        "voltages.svg",
        "residuals.svg",
        "positions.svg",
        "speeds.svg",
        "traffic.svg",
        "trajectory.svg",
    ] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    // no staging folder left behind
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");
    check_timeseries(&out.join("timeseries.csv"), 4);
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["final_X"].as_array().unwrap().len(), 4);
    assert_eq!(s["outcome"], "failed");
    let d = &s["detections"][0];
    assert_eq!(
        (
            d["vehicle"].as_u64(),
            d["wheel"].as_u64(),
            d["residual"].as_str()
        ),
        (Some(1), Some(1), Some("r1"))
    );
    assert!(s["reconfigurations"].as_array().unwrap().is_empty());
    assert!(s["thresholds"]["r1"].as_f64().unwrap() > 0.0);
    assert!(s["parameters"]["vehicle"]["mass"].as_f64().unwrap() > 0.0);
    assert!(s["parameters"]["vehicle"]["motor"]["k"].as_f64().unwrap() > 0.0);
    // the string figures: the leader follows nobody, its followers start
    // away from s_ref (the initial gaps 7, 3.5, 6.5 m against 5 m)
    let e: Vec<f64> = s["string"]["spacing_errors_m"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!(e.len(), 4);
    assert_eq!(e[0], 0.0);
    for (v, g) in [(1, 7.0), (2, 3.5), (3, 6.5)] {
        assert!(
            e[v] >= (g - 5.0f64).abs() - 1e-3,
            "vehicle {}: {e:?}",
            v + 1
        );
    }
    assert_eq!(
        s["string"]["max_spacing_error_m"].as_f64(),
        e.iter().copied().reduce(f64::max)
    );
}

fn check_timeseries(path: &Path, n: usize) {
    let mut rdr = csv::Reader::from_path(path).unwrap();
    let header: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
    let mut expected = vec!["t".to_string()];
    for v in 1..=n {
        for q in [
            "X",
            "Y",
            "theta",
            "vx",
            "vy",
            "yaw_rate",
            "in_platoon",
            "in_lane",
            "predecessor",
        ] {
            expected.push(format!("veh{v}.{q}"));
        }
        for j in 1..=4 {
            for q in ["U", "i", "w", "r1", "r2"] {
                expected.push(format!("veh{v}.wheel{j}.{q}"));
            }
        }
    }
    for v in 1..n {
        expected.push(format!("gap{v}"));
    }
    expected.extend(["traffic.density", "traffic.mean_speed", "traffic.flow"].map(String::from));
    assert_eq!(header, expected);
    let rows = rdr.records().count();
    assert_eq!(rows, 2001, "20 s at 10 ms plus the t = 0 row");
}

#[test]
fn reconfigured_summary_records_case_i() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let o = platoon(&[
        "scenario",
        "reconfigured",
        "--duration",
        "12",
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0));
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let c = &s["reconfigurations"][0];
    assert_eq!(c["case"], "I");
    assert_eq!(c["vehicle"], 1);
    assert_eq!(c["t"], s["detections"][0]["t"]);
}

#[test]
fn bench_json_has_the_interface_fields() {
    let o = platoon(&[
        "bench",
        "--backend",
        "cpu",
        "--platoons",
        "40",
        "--duration",
        "0.05",
        "--repeat",
        "1",
        "--json",
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).expect("one JSON object");
    for key in [
        "backend",
        "adapter",
        "threads",
        "platoons",
        "steps",
        "seconds",
        "vehicle_steps_per_s",
        "flops_per_vehicle_step",
        "peak_flops",
        "flop_fraction",
        "bytes_per_vehicle_step",
    ] {
        assert!(v.get(key).is_some(), "no {key} in {stdout}");
    }
    assert_eq!(v["backend"], "cpu");
    assert_eq!(v["platoons"], 40);
    assert_eq!(v["steps"], 50);
    let f = v["flop_fraction"].as_f64().unwrap();
    assert!(f > 0.0 && f < 1.0, "{f}");
    // an unknown kernel is bad usage
    let o = platoon(&["bench", "--backend", "cpu", "--cpu-kernel", "avx9"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("avx9"));
}
