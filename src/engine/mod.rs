//! Batch backends (placeholder: being written).
#[cfg(feature = "gpu")]
pub mod gpu;
#[cfg(feature = "gpu")]
pub mod wgsl;
