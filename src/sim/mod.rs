//! The integrator, one platoon through time, and the seed's scenarios.

pub mod energy;
pub mod excitation;
pub mod integrator;
pub mod platoon_sim;
pub mod scenario;
pub mod step_check;
pub mod supervisor;

pub use platoon_sim::{LaneInputs, PlatoonSim, Platoons, RunSpec, SensorNoise};
pub use scenario::{run_scenario, ScenarioName, ScenarioResult, ScenarioSpec};
pub use supervisor::{Detection, Monitor, Reconfiguration};
