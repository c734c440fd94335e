//! f32 against the f64 reference, and the bond graph's power balance.

use platoon::sim::{run_scenario, ScenarioName, ScenarioSpec};

#[test]
fn f32_matches_f64_to_a_centimetre_and_one_diagnosis_sample() {
    for name in ScenarioName::ALL {
        let spec = ScenarioSpec::seed(name);
        let a = run_scenario::<f64>(&spec).unwrap();
        let b = run_scenario::<f32>(&spec).unwrap();
        for (v, (xa, xb)) in a.final_x.iter().zip(&b.final_x).enumerate() {
            assert!(
                (xa - xb).abs() < 0.01,
                "{}: vehicle {} final X {xa} vs {xb}",
                name.name(),
                v + 1
            );
        }
        assert_eq!(a.detections.len(), b.detections.len(), "{}", name.name());
        let sample = spec.run.diag_period;
        for (da, db) in a.detections.iter().zip(&b.detections) {
            assert_eq!(
                (da.vehicle, da.wheel, da.residual),
                (db.vehicle, db.wheel, db.residual)
            );
            assert!(
                (da.t - db.t).abs() <= sample + 1e-9,
                "{}: {} vs {}",
                name.name(),
                da.t,
                db.t
            );
        }
        assert_eq!(a.outcome, b.outcome, "{}", name.name());
    }
}

#[test]
fn power_balance_closes_over_the_normal_run() {
    let r = run_scenario::<f64>(&ScenarioSpec::seed(ScenarioName::Normal)).unwrap();
    let e = r.energy.expect("audit");
    // every loss is a loss, and the run did real work
    for (name, x) in [
        ("winding", e.energy.winding),
        ("axle", e.energy.axle),
        ("slip", e.energy.slip),
        ("road", e.energy.road),
    ] {
        assert!(x > 0.0, "{name} loss {x}");
    }
    assert!(e.energy.supplied > 1e5, "supplied {}", e.energy.supplied);
    assert!(e.kinetic_end > e.kinetic_start);
    assert!(
        e.relative_imbalance().abs() < 5e-3,
        "imbalance {}",
        e.relative_imbalance()
    );
}

#[test]
fn power_balance_closes_with_a_fault_and_a_reconfiguration() {
    for name in [
        ScenarioName::Faulty,
        ScenarioName::Reconfigured,
        ScenarioName::Stop,
    ] {
        let r = run_scenario::<f64>(&ScenarioSpec::seed(name)).unwrap();
        let e = r.energy.unwrap();
        assert!(
            e.relative_imbalance().abs() < 5e-3,
            "{}: imbalance {}",
            name.name(),
            e.relative_imbalance()
        );
    }
}
