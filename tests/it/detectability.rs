//! Detectable in the structure, and detectable here: the excitation figure
//! beside the fault signature matrix's monitorability (issue 24, item 3).

use crate::common::*;
use platoon::campaign::detectability::detectability;
use platoon::campaign::CampaignSpec;
use std::path::Path;

fn quick_with(extra: &str) -> CampaignSpec {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns/quick.toml");
    let text = std::fs::read_to_string(&path).unwrap() + extra;
    CampaignSpec::parse(&path, &text).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn coverage_quick_lm_and_ja_are_not_revealed_at_cruise_but_are_by_a_lead_step() {
    let started = std::time::Instant::now();
    let d = detectability(&quick_with("")).expect("quick.toml injects faults");
    eprintln!(
        "quick.toml: detectability in {:.2} s",
        started.elapsed().as_secs_f64()
    );
    for (c, e) in &d.components {
        eprintln!("  {c}: {}", platoon::campaign::detectability::describe(e));
    }
    assert_eq!(d.components.len(), 9, "every weighted component");
    for c in ["L_m", "J_a"] {
        let e = d.get(c).unwrap();
        assert_eq!(e.cases.len(), 2, "{c}: the earliest and latest onset");
        // at the latest onset (20 s) the platoon cruises: far below the
        // threshold, if above the fault-free twin
        let cruise = e.by_onset.last().unwrap();
        assert_eq!(cruise.onset_s, 20.0);
        assert!(cruise.peak_ratio < 0.1, "{c} at cruise: {e:?}");
        assert!(cruise.peak_ratio > cruise.fault_free_ratio, "{c}: {e:?}");
        assert_ne!(e.verdict(), "yes", "{c}: {e:?}");
    }
    // L_m enters only through L di/dt: not even the start-up reveals it
    assert!(!d.get("L_m").unwrap().revealed);
    // the fault-free twin after the onsets: the discretisation alone
    for e in d.components.values() {
        assert!(e.fault_free_ratio < 1e-2, "{e:?}");
    }
    // a 60 -> 40 V step of the leader's voltage after the latest onset
    // (20 s) changes the currents and speeds: both are revealed at every onset
    let stepped = quick_with("\n[lead]\nprofile = [[0, 60], [25, 40]]\n");
    let d = detectability(&stepped).unwrap();
    for c in ["L_m", "J_a"] {
        let e = d.get(c).unwrap();
        assert_eq!(e.verdict(), "yes", "{c} with a step: {e:?}");
        let late = e.cases.last().unwrap();
        assert!(late.peak_ratio > 1.0 && late.at_s >= 25.0, "{c}: {late:?}");
    }
}

#[test]
fn coverage_excitation_is_beside_the_detection_in_summary_report_and_cli() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("q");
    let o = platoon(&[
        "campaign",
        "run",
        "campaigns/quick.toml",
        "--runs",
        "8",
        "--backend",
        "cpu",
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
    assert!(stdout.contains("revealed here"), "{stdout}");
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let block = &s["detectability"]["components"];
    assert_eq!(s["detectability"]["profile"], "abrupt");
    let mut detected_somewhere = 0;
    for (p, ps) in s["policies"].as_object().unwrap() {
        for (c, cov) in ps["coverage"].as_object().unwrap() {
            let e = &cov["excitation"];
            assert_eq!(e["peak_ratio"], block[c]["peak_ratio"], "{p} {c}");
            assert_eq!(e["revealed"], block[c]["revealed"], "{p} {c}");
            assert_eq!(e["verdict"], block[c]["verdict"], "{p} {c}");
            // a component the campaign detects is one its profile reveals
            if cov["detected"].as_u64().unwrap() > 0 {
                detected_somewhere += 1;
                assert!(
                    e["peak_ratio"].as_f64().unwrap() > 1.0 && e["revealed"] == true,
                    "{p} {c}: detected, yet {e}"
                );
            }
        }
    }
    assert!(detected_somewhere > 0);
    for c in ["L_m", "J_a"] {
        assert_ne!(block[c]["verdict"], "yes", "{c}");
        // the table lists the components this run injected
        if s["policies"]["paper"]["coverage"][c]["injected"] == 0 {
            continue;
        }
        let line = stdout
            .lines()
            .find(|l| l.trim_start().starts_with(&format!("{c} ")))
            .unwrap_or_else(|| panic!("no {c} row in {stdout}"));
        let v = block[c]["verdict"].as_str().unwrap();
        assert!(line.contains(&format!("{v} (peak/threshold")), "{line}");
    }
    assert_eq!(block["L_m"]["verdict"], "no");
    // 8 runs of quick.toml inject an L_m fault (run 0 to 7's draws)
    assert!(s["policies"]["paper"]["coverage"]["L_m"]["injected"].as_u64() > Some(0));
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("revealed here (peak / threshold)"));
    assert!(html.contains("<em>revealed here</em>"));
    assert!(
        html.contains("no (peak/threshold"),
        "an unrevealed component's cell"
    );
}
