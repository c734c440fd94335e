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

/// True when the environment variable `CI` is set (non-empty, not `0`/`false`).
pub fn ci() -> bool {
    std::env::var("CI").is_ok_and(|v| !v.is_empty() && v != "0" && v != "false")
}

/// Opens a GPU resource for `test`. Without one, the test fails under CI
/// (which installs lavapipe) and prints a notice and passes otherwise.
pub fn adapter_or_skip<T, E: std::fmt::Display>(
    test: &str,
    open: impl FnOnce() -> Result<T, E>,
) -> Option<T> {
    match open() {
        Ok(x) => Some(x),
        Err(e) if ci() => panic!("{test}: CI is set but no adapter could be opened: {e}"),
        Err(e) => {
            eprintln!("{test}: skipped (no adapter; set CI to make this a failure): {e}");
            None
        }
    }
}
