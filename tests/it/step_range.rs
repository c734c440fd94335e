//! Every integration step the tool accepts gives a working diagnoser: over the
//! accepted range, a fault-free platoon declares nothing and the paper's
//! fault is still detected; steps beyond it are refused, with the reason.

use platoon::model::stability::{rk4_amplification, step_limit};
use platoon::model::Params;
use platoon::sim::step_check::{
    check_step, fault_free_residuals, largest_diagnosable_step, StepRefusal, DIAGNOSIS_MARGIN,
};
use platoon::sim::{run_scenario, ScenarioName, ScenarioSpec};

/// A seed scenario at step `dt` over about `duration` (a whole number of steps).
fn spec(name: ScenarioName, dt: f64, duration: f64) -> ScenarioSpec {
    let mut s = ScenarioSpec::seed(name);
    s.run.dt = dt;
    s.run.duration = (duration / dt).round() * dt;
    s
}

/// Log-spaced steps from 0.2 ms to `top`, `top` itself included.
fn steps_up_to(top: f64, n: usize) -> Vec<f64> {
    let lo: f64 = 2e-4;
    (0..n)
        .map(|k| lo * (top / lo).powf(k as f64 / (n - 1) as f64))
        .collect()
}

#[test]
fn every_accepted_step_diagnoses_right() {
    let top = largest_diagnosable_step(&ScenarioSpec::seed(ScenarioName::Normal).run);
    assert!(top > 1e-3, "the default step must be accepted: {top}");
    for dt in steps_up_to(top, 6) {
        // fault-free: nothing declared, in both precisions (the start-up
        // transient, where the discretisation error is largest, and beyond)
        let normal = spec(ScenarioName::Normal, dt, 4.0);
        normal.validate().expect("accepted");
        let f64_run = run_scenario::<f64>(&normal).unwrap();
        let f32_run = run_scenario::<f32>(&normal).unwrap();
        for r in [&f64_run, &f32_run] {
            assert!(
                r.declarations.is_empty() && r.reconfigurations.is_empty(),
                "dt {dt} ({}): fault-free run declared {:?}",
                r.precision,
                r.declarations
            );
            assert!(
                (r.reference_distance - (r.final_x[0] - 0.0)).abs() < 1e-9,
                "dt {dt}: the fault-free reference is the run itself"
            );
        }
        // the paper's fault (leader, front-left wheel, 10 s) is detected at once
        let faulty = spec(ScenarioName::Faulty, dt, 10.2);
        let r = run_scenario::<f32>(&faulty).unwrap();
        let first = r.declarations.first().expect("the fault is detected");
        assert_eq!((first.vehicle, first.wheel), (1, 1), "dt {dt}");
        assert!(
            first.t >= 10.0 && first.t <= 10.0 + 2.0 * faulty.run.diag_period + dt,
            "dt {dt}: declared at {}",
            first.t
        );
    }
}

#[test]
fn steps_above_the_diagnosable_one_are_refused_with_the_residual() {
    let base = ScenarioSpec::seed(ScenarioName::Normal);
    let top = largest_diagnosable_step(&base.run);
    let stable = step_limit(&base.run.params).dt_max;
    // the windows across a command jump are not judged: 2 ms passes
    assert!(top >= 2e-3, "{top}");
    assert!(top < stable, "{top} {stable}");
    for dt in [top * 1.05, 0.5 * (top + stable), stable * 0.999] {
        let s = spec(ScenarioName::Normal, dt, 60.0);
        match check_step(&s.run) {
            Err(StepRefusal::Diagnosis { worst, largest }) => {
                assert!(worst.ratio > DIAGNOSIS_MARGIN, "dt {dt}: {worst:?}");
                // the same figure whatever the step asked for
                assert_eq!(largest, top, "dt {dt}");
            }
            other => panic!("dt {dt}: {other:?}"),
        }
        let e = s.validate().unwrap_err().to_string();
        assert!(e.starts_with("--dt ") && e.contains("false alarms"), "{e}");
    }
    for dt in [stable * 1.001, 0.006, 0.009] {
        let s = spec(ScenarioName::Normal, dt, 60.0);
        assert!(
            matches!(check_step(&s.run), Err(StepRefusal::Unstable(_))),
            "dt {dt}"
        );
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("RK4 stability limit"), "{e}");
    }
}

#[test]
fn overridden_parameters_get_their_own_limits() {
    // a stiffer tyre and a faster winding: the limits move, and what is
    // accepted still diagnoses right
    for (name, set) in [
        (
            "c_x x 4",
            (|p: &mut Params| p.vehicle.c_x *= 4.0) as fn(&mut Params),
        ),
        ("l_m / 4", |p: &mut Params| p.vehicle.motor.l_m /= 4.0),
        ("mass x 2", |p: &mut Params| p.vehicle.mass *= 2.0),
    ] {
        let mut s = spec(ScenarioName::Normal, 1e-3, 6.0);
        set(&mut s.run.params);
        let l = step_limit(&s.run.params);
        // the limit is the edge of RK4's region for the limiting eigenvalue
        assert!(rk4_amplification(l.eigenvalue * l.dt_max * 0.999).norm() <= 1.0);
        assert!(rk4_amplification(l.eigenvalue * l.dt_max * 1.01).norm() > 1.0);
        let top = largest_diagnosable_step(&s.run);
        assert!(top > 0.0 && top <= l.dt_max, "{name}: {top} {l:?}");
        for dt in [top, top * 0.3] {
            s = spec(ScenarioName::Normal, dt, 6.0);
            set(&mut s.run.params);
            assert!(fault_free_residuals(&s.run).ratio <= DIAGNOSIS_MARGIN);
            s.validate().expect("accepted");
            let r = run_scenario::<f32>(&s).unwrap();
            assert!(
                r.declarations.is_empty(),
                "{name}, dt {dt}: {:?}",
                r.declarations
            );
        }
    }
}

#[test]
fn largest_unmasked_residual_includes_the_sample_that_frees_a_wheel() {
    use platoon::sim::PlatoonSim;
    // every seed scenario: the figure is the largest |r| over the wheels that
    // were unmasked when each sample was computed, freed there or not, in
    // the windows that are judged (not across a command jump)
    for name in [
        ScenarioName::Reconfigured,
        ScenarioName::Faulty,
        ScenarioName::Normal,
    ] {
        let s = spec(name, 1e-3, 12.0);
        let r = run_scenario::<f64>(&s).unwrap();
        let mut sim = PlatoonSim::<f64>::new(&s.run);
        let mut want = [0.0f64; 2];
        for _ in 0..s.run.total_steps() {
            let before: Vec<_> = (0..sim.vehicles()).map(|v| sim.config(v)).collect();
            sim.step();
            if sim.is_diagnosis_sample() {
                // a window across a command jump is not judged
                for (v, c) in before
                    .iter()
                    .enumerate()
                    .filter(|&(v, _)| !sim.window_masked(v))
                {
                    for j in (0..4).filter(|&j| !c.removed && !c.freed.contains(j)) {
                        let (r1, r2) = sim.residual(v, j);
                        want = [want[0].max(r1.abs()), want[1].max(r2.abs())];
                    }
                }
            }
        }
        assert_eq!(r.max_residual, want, "{name:?}");
        if name == ScenarioName::Reconfigured {
            // the detection sample's r1 of the faulty wheel (about 35 V)
            assert!(r.max_residual[0] > 30.0, "{:?}", r.max_residual);
        }
    }
}
