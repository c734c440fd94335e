//! The integration tests, one binary (one link) with a module per concern;
//! `common` holds the helpers they share (spawning the CLI, loading campaign
//! files, lanes of runs, metrics by their bits).

mod common;

mod architecture;
mod bad_input;
mod bondgraph;
mod calibrate;
mod campaign;
mod campaign_robustness;
mod cli;
mod deploy;
mod detectability;
mod device_check;
mod fault_bins;
mod fdi_reconfig;
mod fmu;
mod gpu_infra;
mod gpu_mapping;
mod gpu_parity;
mod integrity;
mod invariants;
mod live;
mod merge;
#[cfg(feature = "parquet")]
mod parquet;
mod philox;
mod platoon_control;
mod precision_energy;
mod python_package;
mod rare;
mod replay;
mod report_browser;
mod roc;
mod scenarios;
mod search;
mod self_contained;
mod shell_conventions;
mod shipped_campaigns;
mod simd_parity;
mod step_range;
mod sweep;
mod twins;
mod wgsl_validate;
