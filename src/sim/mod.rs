//! The integrator, one platoon through time (the model and the acting
//! diagnoser, with the observers that ride on its diagnosis: the ROC's
//! shadow diagnosers and the false-alarm scale), and the seed's scenarios.

pub mod energy;
pub mod excitation;
pub mod false_alarm;
pub mod integrator;
pub mod observer;
pub mod platoon_sim;
pub mod riders;
pub mod roc_shadows;
pub mod scenario;
pub mod step_check;
pub mod supervisor;

pub use platoon_sim::{LaneInputs, PlatoonSim, Platoons, RunSpec, SensorNoise};
pub use scenario::{run_scenario, ScenarioName, ScenarioResult, ScenarioSpec};
pub use supervisor::{Detection, Monitor, Reconfiguration};
