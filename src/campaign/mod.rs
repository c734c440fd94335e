//! Monte Carlo fault campaigns: the campaign file ([`spec`]), the random
//! draws of each run ([`sampling`]), the per-run rows ([`metrics`]; their
//! CSV formats, written and read, in [`rows`], and their Parquet form), the
//! statistics ([`stats`], [`summary`]) and the chunked driver ([`runner`]).

pub mod calibrate;
pub mod columns;
pub mod detectability;
pub mod estimate;
pub mod merge;
pub mod metrics;
#[cfg(feature = "parquet")]
pub mod parquet;
pub mod rare;
pub mod replay;
pub mod roc;
pub mod rows;
pub mod runner;
pub mod sampling;
pub mod search;
pub mod spec;
pub mod stats;
pub mod summary;
pub mod sweep;

pub use runner::{run_campaign, shard_range, CampaignResult, RunOptions};
pub use spec::CampaignSpec;
