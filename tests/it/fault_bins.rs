//! Outcome against fault parameters: summary.json's binned counts (per
//! policy and component, against magnitude and onset) equal the counts
//! recomputed here from faults.csv and runs.csv.

use crate::common::{load, platoon};
use platoon::faults::Component;
use std::collections::BTreeMap;

#[test]
fn binned_success_and_detection_equal_the_counts_of_the_rows() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("c");
    let o = platoon(&[
        "campaign",
        "run",
        "tests/data/small.toml",
        "--backend",
        "cpu",
        "-q",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let spec = load("tests/data/small.toml");
    let model = spec.faults.as_ref().unwrap();
    // the faults of each run, in faults.csv order: (component, magnitude, onset)
    let mut faults: BTreeMap<u64, Vec<(String, f64, f64)>> = BTreeMap::new();
    let mut r = csv::Reader::from_path(out.join("faults.csv")).unwrap();
    for rec in r.records() {
        let rec = rec.unwrap();
        faults.entry(rec[0].parse().unwrap()).or_default().push((
            rec[3].to_string(),
            rec[5].parse().unwrap(),
            rec[6].parse().unwrap(),
        ));
    }
    // counts[(policy, component, axis, bin)] = (faults, detected, in a successful run)
    type Key = (String, String, usize, usize);
    let mut counts: BTreeMap<Key, (u64, u64, u64)> = BTreeMap::new();
    let mut r = csv::Reader::from_path(out.join("runs.csv")).unwrap();
    let mut rows = 0;
    for rec in r.records() {
        let rec = rec.unwrap();
        rows += 1;
        let outcome = &rec[2];
        if outcome == "diverged" {
            continue;
        }
        let ok = outcome == "nominal" || outcome == "degraded";
        let run: u64 = rec[0].parse().unwrap();
        let delays: Vec<&str> = rec[15].split(';').collect();
        let fs = faults.get(&run).cloned().unwrap_or_default();
        assert_eq!(delays.len(), fs.len().max(1));
        for ((comp, mag, onset), d) in fs.iter().zip(&delays) {
            let c = Component::ALL
                .iter()
                .position(|x| x.name() == comp)
                .unwrap();
            for (axis, (x, (lo, hi))) in [(*mag, model.magnitude[c]), (*onset, model.onset_s)]
                .into_iter()
                .enumerate()
            {
                // 8 equal bins over the drawn range, [lo, hi) with hi in the last
                let w = (hi - lo) / 8.0;
                let bin = (0..8).rev().find(|&k| x >= lo + w * k as f64).unwrap_or(0);
                let e = counts
                    .entry((rec[1].to_string(), comp.clone(), axis, bin))
                    .or_default();
                e.0 += 1;
                e.1 += !d.is_empty() as u64;
                e.2 += ok as u64;
            }
        }
    }
    assert_eq!(rows, 30);
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let mut seen = 0;
    let mut nonzero = 0;
    for (policy, ps) in s["policies"].as_object().unwrap() {
        for (comp, bins) in ps["by_fault"].as_object().unwrap() {
            for (axis, key) in ["magnitude", "onset_s"].iter().enumerate() {
                let bins = bins[key].as_array().unwrap();
                assert_eq!(bins.len(), 8, "{policy} {comp} {key}");
                let mut total = 0;
                for (k, b) in bins.iter().enumerate() {
                    let want = counts
                        .get(&(policy.clone(), comp.clone(), axis, k))
                        .copied()
                        .unwrap_or_default();
                    let got = (
                        b["faults"].as_u64().unwrap(),
                        b["detected"].as_u64().unwrap(),
                        b["success_runs"].as_u64().unwrap(),
                    );
                    assert_eq!(got, want, "{policy} {comp} {key} bin {k}");
                    assert_eq!(b["detection"]["k"], b["detected"]);
                    assert_eq!(b["detection"]["n"], b["faults"]);
                    assert_eq!(b["success"]["k"], b["success_runs"]);
                    total += got.0;
                    seen += 1;
                    nonzero += (got.0 > 0) as u32;
                }
                assert_eq!(
                    total,
                    ps["coverage"][comp]["injected"].as_u64().unwrap(),
                    "{policy} {comp} {key}: every injected fault in one bin"
                );
            }
        }
    }
    // every recomputed bin was found in the summary
    assert_eq!(counts.len(), nonzero as usize);
    assert!(seen >= 3 * 4 * 2 * 8, "{seen} bins");
}
