//! The CPU backend: the `f32` model of `sim::PlatoonSim`, one lane per rayon task.

use super::{Backend, BatchConfig, Lane, LaneMetrics};
use crate::sim::PlatoonSim;

/// Runs one lane to the horizon (or until it diverges).
pub fn run_lane(cfg: &BatchConfig, lane: &Lane) -> LaneMetrics {
    let spec = cfg.lane_spec(lane);
    let mut sim = PlatoonSim::<f32>::new(&spec);
    for _ in 0..spec.total_steps() {
        sim.step();
        if sim.diverged() {
            break;
        }
    }
    lane_metrics(&sim)
}

/// The metrics of a finished simulation.
pub fn lane_metrics(sim: &PlatoonSim<f32>) -> LaneMetrics {
    let n = sim.vehicles();
    let leader_distance = sim
        .leader()
        .map(|l| sim.x(l) - sim.x_start(l))
        .unwrap_or(0.0);
    let m = &sim.monitor;
    LaneMetrics {
        leader_distance,
        collision: m.collision.is_some(),
        lane_departure: m.lane_departure.is_some(),
        diverged: sim.diverged(),
        vehicles_removed: (0..n).filter(|&v| sim.config(v).removed).count() as u32,
        wheels_freed: (0..n).map(|v| sim.config(v).freed.len()).sum(),
        cases: sim
            .reconfigurations
            .iter()
            .fold(0, |acc, r| acc | LaneMetrics::case_bit(r.case)),
        min_gap: m.min_gap,
        max_abs_y: m.max_abs_y,
        collision_t: m.collision.map(|c| c.0).unwrap_or(f64::NAN),
        departure_t: m.lane_departure.map(|d| d.0).unwrap_or(f64::NAN),
        declared_t: (0..n)
            .map(|v| std::array::from_fn(|j| sim.declared_at(v, j).unwrap_or(f64::NAN)))
            .collect(),
    }
}

/// rayon over lanes; `threads = None` uses rayon's global pool.
pub struct CpuBackend {
    pool: Option<rayon::ThreadPool>,
}

impl CpuBackend {
    pub fn new(threads: Option<usize>) -> crate::Result<Self> {
        let pool = match threads {
            None => None,
            Some(t) => Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(t.max(1))
                    .build()
                    .map_err(|e| crate::Error::Other(format!("thread pool: {e}")))?,
            ),
        };
        Ok(CpuBackend { pool })
    }

    pub fn threads(&self) -> usize {
        self.pool
            .as_ref()
            .map(|p| p.current_num_threads())
            .unwrap_or_else(rayon::current_num_threads)
    }
}

impl Backend for CpuBackend {
    fn kind(&self) -> &'static str {
        "cpu"
    }
    fn adapter(&self) -> String {
        format!("cpu ({} threads, rayon, f32)", self.threads())
    }
    fn run_lanes(&self, cfg: &BatchConfig, lanes: &[Lane]) -> crate::Result<Vec<LaneMetrics>> {
        use rayon::prelude::*;
        let work = || lanes.par_iter().map(|l| run_lane(cfg, l)).collect();
        Ok(match &self.pool {
            Some(p) => p.install(work),
            None => work(),
        })
    }
    fn preferred_batch(&self) -> usize {
        64 * self.threads()
    }
}
