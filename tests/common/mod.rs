//! Helpers shared by the integration tests.
#![allow(dead_code)]

use platoon::faults::{Component, Fault, Profile, SensorMode};
use platoon::sim::{run_scenario, ScenarioName, ScenarioResult, ScenarioSpec};

pub fn run(name: ScenarioName) -> ScenarioResult {
    run_scenario::<f64>(&ScenarioSpec::seed(name)).expect("scenario runs")
}

/// An abrupt fault on (vehicle, wheel), both 1-based.
pub fn fault(
    vehicle: usize,
    wheel: usize,
    component: Component,
    magnitude: f64,
    onset_s: f64,
) -> Fault {
    Fault {
        vehicle: vehicle - 1,
        wheel: wheel - 1,
        component,
        sensor_mode: SensorMode::Bias,
        profile: Profile::Abrupt,
        magnitude,
        onset_s,
    }
}

pub fn column(r: &ScenarioResult, name: &str) -> Vec<f64> {
    r.timeseries
        .column(name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

pub fn last(v: &[f64]) -> f64 {
    *v.last().expect("non-empty")
}
