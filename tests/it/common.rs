//! Helpers shared by the integration tests.
#![allow(dead_code)]

use platoon::campaign::CampaignSpec;
use platoon::engine::{Lane, LaneMetrics, RunDraw};
use platoon::faults::{Component, Fault, Profile, SensorMode};
use platoon::sim::{run_scenario, ScenarioName, ScenarioResult, ScenarioSpec};
use std::path::Path;
use std::process::{Command, Output};

/// Runs the `platoon` binary with `args`; its exit status and output.
pub fn platoon<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_platoon"))
        .args(args)
        .output()
        .expect("the binary runs")
}

/// A campaign file of the repository (path relative to its root).
pub fn load(path: &str) -> CampaignSpec {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(path);
    CampaignSpec::load(&p).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The lanes of `draws` under `spec`'s policies, as a campaign runs them.
pub fn lanes_of<'a>(spec: &CampaignSpec, draws: &'a [RunDraw]) -> Vec<Lane<'a>> {
    Lane::of_runs(draws, &spec.policies)
}

/// Every field of a lane's metrics, floats by their bits (NaN marks "never"),
/// so that two metrics compare equal exactly when they are the same bits.
pub fn bits(m: &LaneMetrics) -> String {
    let f = |x: f64| format!("{:016x}", x.to_bits());
    format!(
        "d={} c={} l={} div={} rm={} fr={} cases={} gap={} y={} tc={} td={} decl={:?}",
        f(m.leader_distance),
        m.collision,
        m.lane_departure,
        m.diverged,
        m.vehicles_removed,
        m.wheels_freed,
        m.cases,
        f(m.min_gap),
        f(m.max_abs_y),
        f(m.collision_t),
        f(m.departure_t),
        m.declared_t
            .iter()
            .map(|w| w.map(f).join(","))
            .collect::<Vec<_>>()
    )
}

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
