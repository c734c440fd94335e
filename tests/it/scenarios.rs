//! The seed paper's scenarios (docs/model.md, "The seed's scenarios"), as asserted facts.

use crate::common::*;
use platoon::sim::ScenarioName;

#[test]
fn normal_no_residual_fires_and_followers_reach_the_reference_gap() {
    let r = run(ScenarioName::Normal);
    let th = r.spec.run.thresholds;
    assert!(
        r.detections.is_empty(),
        "healthy run fired: {:?}",
        r.detections
    );
    assert!(
        r.max_residual[0] < th.r1 && r.max_residual[1] < th.r2,
        "max residuals {:?}",
        r.max_residual
    );
    // and in every row of the time series
    for v in 1..=4 {
        for j in 1..=4 {
            for (q, t) in [("r1", th.r1), ("r2", th.r2)] {
                let c = column(&r, &format!("veh{v}.wheel{j}.{q}"));
                assert!(
                    c.iter().all(|x| x.abs() <= t),
                    "veh{v}.wheel{j}.{q} exceeds {t}"
                );
            }
        }
    }
    let s_ref = r.spec.run.params.platoon.s_ref;
    for g in 1..=3 {
        let gap = column(&r, &format!("gap{g}"));
        assert!(
            (gap[0] - s_ref).abs() > 1.0,
            "gap{g} starts at the reference: {}",
            gap[0]
        );
        assert!(
            (last(&gap) - s_ref).abs() < 0.05 * s_ref,
            "gap{g} ends at {}",
            last(&gap)
        );
    }
    for q in ["traffic.density", "traffic.flow", "traffic.mean_speed"] {
        let c = column(&r, q);
        assert!(c.iter().all(|x| x.is_finite()), "{q} not finite");
        // settled: the last 10 s vary by less than 0.5 %
        let tail = &c[c.len() - 1000..];
        let (lo, hi) = tail
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        assert!((hi - lo) / hi.abs() < 5e-3, "{q} not settled: {lo}..{hi}");
    }
    // density of four vehicles 5 m apart: 200 veh/km
    assert!((last(&column(&r, "traffic.density")) - 200.0).abs() < 10.0);
    assert_eq!(r.outcome, platoon::mission::Outcome::Nominal);
}

#[test]
fn normal_leader_reaches_the_papers_375_m() {
    let r = run(ScenarioName::Normal);
    assert!(
        (r.final_x[0] - 375.0).abs() < 1.0,
        "final X {}",
        r.final_x[0]
    );
}

#[test]
fn faulty_r1_fires_at_once_leader_leaves_lane_and_is_overtaken_off_the_road() {
    let r = run(ScenarioName::Faulty);
    let first = r.detections.first().expect("a detection");
    assert_eq!((first.vehicle, first.wheel, first.residual), (1, 1, "r1"));
    assert!(
        first.t >= 10.0 && first.t <= 10.05,
        "detected at {}",
        first.t
    );
    assert_eq!(
        r.detections.len(),
        1,
        "other residuals crossed: {:?}",
        r.detections
    );
    let half_lane = 0.5 * r.spec.run.params.platoon.lane_width;
    let y = column(&r, "veh1.Y");
    assert!(
        y.iter().any(|y| y.abs() > half_lane),
        "leader stays in the lane"
    );
    // the paper's negative gap: vehicle 2, which lost the departed leader
    // and drives on the leader's profile, overtakes it while it is off the
    // road (see tests/it/platoon_control.rs for the details)
    let (x1, x2) = (column(&r, "veh1.X"), column(&r, "veh2.X"));
    let k = (0..x1.len())
        .find(|&k| x1[k] < x2[k])
        .expect("X1 - X2 never negative");
    assert!(y[k].abs() > half_lane, "overtaken in the lane");
    assert_eq!(column(&r, "veh2.predecessor")[k], 0.0);
    assert!(r.monitor.collision.is_none(), "{:?}", r.monitor.collision);
    assert_eq!(r.outcome, platoon::mission::Outcome::Failed);
}

#[test]
fn reconfigured_case_i_keeps_the_leader_straight_at_reduced_speed() {
    let r = run(ScenarioName::Reconfigured);
    let normal = run(ScenarioName::Normal);
    let det = r.detections.first().expect("a detection");
    assert_eq!(r.reconfigurations.len(), 1, "{:?}", r.reconfigurations);
    let c = &r.reconfigurations[0];
    assert_eq!(
        (c.vehicle, c.case, c.wheels_freed.clone(), c.removed),
        (1, "I", vec![1, 2], false)
    );
    assert_eq!(c.t, det.t, "Case I applied at the detection time");
    let y = column(&r, "veh1.Y");
    assert!(
        y.iter().all(|y| y.abs() < 0.5),
        "leader drifts {}",
        y.iter().cloned().fold(0.0, |a: f64, b| a.max(b.abs()))
    );
    let ratio = r.final_x[0] / normal.final_x[0];
    assert!((ratio - 0.904).abs() < 0.05, "ratio {ratio}");
    assert_eq!(r.outcome, platoon::mission::Outcome::Degraded);
}

#[test]
fn stop_every_vehicle_comes_to_rest_at_a_safe_gap() {
    let r = run(ScenarioName::Stop);
    assert!(r.monitor.collision.is_none(), "{:?}", r.monitor.collision);
    let s_ref = r.spec.run.params.platoon.s_ref;
    for v in 1..=4 {
        let vx = column(&r, &format!("veh{v}.vx"));
        assert!(
            last(&vx).abs() < 0.05,
            "vehicle {v} still moving at {}",
            last(&vx)
        );
        // it did cruise before the stop
        let t = column(&r, "t");
        let k55 = t.iter().position(|&t| t >= 54.9).unwrap();
        assert!(vx[k55] > 5.0);
    }
    for g in 1..=3 {
        let gap = column(&r, &format!("gap{g}"));
        assert!(gap.iter().all(|&x| x > 0.0), "gap{g} not positive");
        assert!(
            (last(&gap) - s_ref).abs() < 0.05 * s_ref,
            "gap{g} ends at {}",
            last(&gap)
        );
    }
    let u = column(&r, "veh1.wheel1.U");
    assert_eq!(last(&u), 0.0);
}
