//! The GPU backend (being written).

use super::{Backend, BatchConfig, Lane, LaneMetrics};

pub struct GpuBackend {
    _private: (),
}

impl GpuBackend {
    pub fn new(_require_hardware: bool) -> crate::Result<Self> {
        Err(crate::Error::Other("the GPU campaign kernel is not available yet".into()))
    }
}

impl Backend for GpuBackend {
    fn kind(&self) -> &'static str {
        "gpu"
    }
    fn adapter(&self) -> String {
        String::new()
    }
    fn run_lanes(&self, _cfg: &BatchConfig, _lanes: &[Lane]) -> crate::Result<Vec<LaneMetrics>> {
        Err(crate::Error::Other("the GPU campaign kernel is not available yet".into()))
    }
    fn preferred_batch(&self) -> usize {
        1
    }
}
