//! Fault detection against the paper's Table 1, and the reconfiguration cases.

use crate::common::*;
use platoon::faults::Component;
use platoon::reconfig::Policy;
use platoon::sim::{run_scenario, ScenarioName, ScenarioResult, ScenarioSpec};

/// The paper's Table 1: which of (r1, r2) each component's fault fires.
const TABLE_1: [(Component, [bool; 2]); 9] = [
    (Component::Um, [true, false]),
    (Component::Rm, [true, false]),
    (Component::SensorI, [true, true]),
    (Component::Lm, [true, false]),
    (Component::K, [true, true]),
    (Component::SensorW, [true, true]),
    (Component::Ra, [false, true]),
    (Component::Ja, [false, true]),
    (Component::Tau, [false, true]),
];

fn with_faults(
    faults: Vec<platoon::faults::Fault>,
    policy: Policy,
    duration: f64,
) -> ScenarioResult {
    let mut s = ScenarioSpec::seed(ScenarioName::Normal);
    s.run.faults = faults;
    s.run.policy = policy;
    s.run.duration = duration;
    run_scenario::<f64>(&s).expect("runs")
}

#[test]
fn each_component_fires_exactly_its_table_1_residuals_on_its_wheel_only() {
    for (component, expected) in TABLE_1 {
        // L_m and J_a only show while the current or speed changes: inject them
        // from the start, where the drive accelerates; the rest in cruise.
        let (magnitude, onset) = match component {
            Component::Um => (0.5, 5.0),
            Component::Rm => (1.0, 5.0),
            Component::SensorI => (1.0, 5.0),
            Component::Lm => (1.0, 0.0),
            Component::K => (0.3, 5.0),
            Component::SensorW => (1.0, 5.0),
            Component::Ra => (2.0, 5.0),
            Component::Ja => (1.0, 0.0),
            Component::Tau => (2.0, 5.0),
        };
        let r = with_faults(
            vec![fault(2, 3, component, magnitude, onset)],
            Policy::None,
            12.0,
        );
        let fired = |q: &str| {
            r.detections
                .iter()
                .any(|d| d.vehicle == 2 && d.wheel == 3 && d.residual == q)
        };
        assert_eq!(
            [fired("r1"), fired("r2")],
            expected,
            "{}: detections {:?}",
            component.name(),
            r.detections
        );
        let elsewhere: Vec<_> = r
            .detections
            .iter()
            .filter(|d| (d.vehicle, d.wheel) != (2, 3))
            .collect();
        assert!(
            elsewhere.is_empty(),
            "{}: fired elsewhere {:?}",
            component.name(),
            elsewhere
        );
        for d in &r.detections {
            assert!(
                d.t >= onset,
                "{}: fired before onset at {}",
                component.name(),
                d.t
            );
        }
    }
}

#[test]
fn case_ii_frees_both_wheels_of_one_axle() {
    let r = with_faults(
        vec![
            fault(2, 3, Component::K, 0.5, 10.0),
            fault(2, 4, Component::K, 0.5, 10.0),
        ],
        Policy::Paper,
        30.0,
    );
    assert_eq!(r.reconfigurations.len(), 1, "{:?}", r.reconfigurations);
    let c = &r.reconfigurations[0];
    assert_eq!(
        (c.vehicle, c.case, c.wheels_freed.clone(), c.removed),
        (2, "II", vec![3, 4], false)
    );
    assert!(column(&r, "veh2.in_platoon").iter().all(|&x| x == 1.0));
}

fn assert_removed(r: &ScenarioResult, vehicle: usize) -> f64 {
    let c = r
        .reconfigurations
        .iter()
        .find(|c| c.vehicle == vehicle)
        .expect("a reconfiguration");
    assert_eq!(
        (c.case, c.removed),
        ("III", true),
        "{:?}",
        r.reconfigurations
    );
    let t = column(r, "t");
    let member = column(r, &format!("veh{vehicle}.in_platoon"));
    for (t, m) in t.iter().zip(&member) {
        assert_eq!(
            *m,
            if *t < c.t { 1.0 } else { 0.0 },
            "in_platoon at t = {t}"
        );
    }
    c.t
}

#[test]
fn case_iii_three_faulty_wheels_remove_the_vehicle_and_relink() {
    let faults = (1..=3)
        .map(|j| fault(2, j, Component::K, 0.5, 10.0))
        .collect();
    let r = with_faults(faults, Policy::Paper, 60.0);
    assert_removed(&r, 2);
    // vehicle 3 now follows vehicle 1 and settles at the reference gap to it
    let s_ref = r.spec.run.params.platoon.s_ref;
    let (x1, x3) = (last(&column(&r, "veh1.X")), last(&column(&r, "veh3.X")));
    assert!(
        ((x1 - x3) - s_ref).abs() < 0.05 * s_ref,
        "X1 - X3 = {}",
        x1 - x3
    );
    // the removed vehicle left the lane and stopped
    assert!(last(&column(&r, "veh2.Y")).abs() > 0.5 * r.spec.run.params.platoon.lane_width);
    assert!(last(&column(&r, "veh2.vx")).abs() < 0.1);
    assert!(r.monitor.collision.is_none(), "{:?}", r.monitor.collision);
    assert!(
        r.monitor.lane_departure.is_none(),
        "{:?}",
        r.monitor.lane_departure
    );
}

#[test]
fn case_iii_two_wheels_on_different_axles_remove_the_vehicle() {
    let r = with_faults(
        vec![
            fault(3, 1, Component::Rm, 1.0, 10.0),
            fault(3, 4, Component::Rm, 1.0, 10.0),
        ],
        Policy::Paper,
        40.0,
    );
    assert_removed(&r, 3);
    let s_ref = r.spec.run.params.platoon.s_ref;
    let (x2, x4) = (last(&column(&r, "veh2.X")), last(&column(&r, "veh4.X")));
    assert!(
        ((x2 - x4) - s_ref).abs() < 0.05 * s_ref,
        "X2 - X4 = {}",
        x2 - x4
    );
}

#[test]
fn case_iii_on_the_leader_hands_the_lead_profile_to_vehicle_2_once_it_is_out_of_its_path() {
    let r = with_faults(
        vec![
            fault(1, 1, Component::K, 0.5, 10.0),
            fault(1, 4, Component::K, 0.5, 10.0),
        ],
        Policy::Paper,
        40.0,
    );
    let t_removed = assert_removed(&r, 1);
    let t = column(&r, "t");
    let u_lead = r.spec.run.params.platoon.u_lead;
    // vehicle 2 follows the removed leader while it is in its path (its
    // range sensor sees it: it brakes with it), then, seeing nobody, drives
    // on the leader's profile
    let pred2 = column(&r, "veh2.predecessor");
    let clear = t
        .iter()
        .zip(&pred2)
        .find(|&(&t, &p)| t > t_removed + 1e-9 && p == 0.0)
        .map(|(&t, _)| t)
        .expect("vehicle 2 loses the removed leader");
    assert!(
        clear - t_removed < 3.0,
        "the removed leader leaves vehicle 2's path within 3 s: {t_removed} -> {clear}"
    );
    for (t, p) in t.iter().zip(&pred2) {
        if *t > t_removed + 1e-9 {
            let want = if *t < clear { 1.0 } else { 0.0 };
            assert_eq!(*p, want, "vehicle 2 follows at t = {t}");
        }
    }
    for j in 1..=4 {
        let u = column(&r, &format!("veh2.wheel{j}.U"));
        for (t, u) in t.iter().zip(&u) {
            if *t > clear + 0.011 {
                assert_eq!(*u, u_lead, "vehicle 2 wheel {j} at t = {t}");
            }
        }
        let u1 = column(&r, &format!("veh1.wheel{j}.U"));
        assert_eq!(last(&u1), 0.0, "removed leader still driven");
    }
    // vehicle 3 keeps following vehicle 2, the new leader
    let s_ref = r.spec.run.params.platoon.s_ref;
    let g2 = last(&column(&r, "gap2"));
    assert!((g2 - s_ref).abs() < 0.05 * s_ref, "gap2 {g2}");
    assert!(r.monitor.collision.is_none(), "{:?}", r.monitor.collision);
}

#[test]
fn freed_wheels_stop_re_triggering_and_other_policies_act_as_named() {
    let paper_fault = || vec![platoon::faults::Fault::paper()];
    let free_only = with_faults(paper_fault(), Policy::FreeFaultyOnly, 30.0);
    assert_eq!(free_only.reconfigurations.len(), 1);
    assert_eq!(free_only.reconfigurations[0].wheels_freed, vec![1]);
    let remove = with_faults(paper_fault(), Policy::RemoveVehicle, 30.0);
    assert!(remove.reconfigurations[0].removed);
    let none = with_faults(paper_fault(), Policy::None, 30.0);
    assert!(none.reconfigurations.is_empty());
    // with Case I the freed wheel 1 is masked: a single detection in the whole run
    let paper = run(ScenarioName::Reconfigured);
    assert_eq!(paper.detections.len(), 1);
}
