//! `platoon`: multilevel bond-graph model of a platoon of four-wheel-drive
//! autonomous vehicles, with fault detection by analytical redundancy
//! relations and reconfiguration, after the seed paper
//! (`S_o = f(S_m, S_c, S_r)`).
//!
//! - [`model`]: `S_m`, the three levels (wheel L1, body L1/L2, interdistance L2, traffic L3);
//! - [`fdi`]: `S_c`, residuals (ARRs), thresholds and coherence vectors;
//! - [`reconfig`]: `S_r`, reconfiguration policies;
//! - [`faults`]: fault components and profiles;
//! - [`mission`]: the outcome of a run (collision, lane departure, progress);
//! - [`sim`]: the integrator and the single-platoon scenarios;
//! - [`bondgraph`]: structural analysis (causality, ARRs, fault signature matrix);
//! - [`report`]: every file the engine writes (CSV, JSON, SVG).

pub mod bondgraph;
pub mod campaign;
pub mod engine;
pub mod error;
pub mod faults;
pub mod fdi;
pub mod fmu;
pub mod jobs;
pub mod lane;
pub mod mathf;
pub mod mission;
pub mod model;
pub mod real;
pub mod reconfig;
pub mod report;
pub mod rng;
pub mod sim;
pub mod store;

pub use error::{Error, GpuFailure, Invalid, Names, Result};
