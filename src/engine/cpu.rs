//! The CPU backend: batches of `SimdLevel::lanes()` lanes stepped together by the
//! SIMD kernel ([`super::simd`]), one batch per rayon task; or, for reference
//! and comparison, the scalar `f32` model of `sim::PlatoonSim`, one lane per
//! task. Both give bit-identical metrics.

use super::simd::{self, SimdLevel};
use super::{Backend, BatchConfig, Lane, LaneMetrics};
use crate::sim::PlatoonSim;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Which CPU kernel runs the lanes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CpuKernel {
    /// The SIMD kernel at this instruction-set level.
    Simd(SimdLevel),
    /// `PlatoonSim<f32>`, one lane at a time.
    Scalar,
}

impl CpuKernel {
    /// The SIMD kernel at the widest level this CPU has.
    pub fn detect() -> CpuKernel {
        CpuKernel::Simd(SimdLevel::detect())
    }

    /// `auto`, `avx512`, `avx2`, `baseline` or `scalar`; an error for a
    /// level this CPU does not have.
    pub fn parse(s: &str) -> Result<CpuKernel, crate::Invalid> {
        let invalid = |m: String| crate::Invalid::new("cpu_kernel", m);
        match s {
            "auto" => Ok(CpuKernel::detect()),
            "scalar" => Ok(CpuKernel::Scalar),
            _ => match SimdLevel::from_name(s) {
                Some(l) if l.available() => Ok(CpuKernel::Simd(l)),
                Some(l) => Err(invalid(format!(
                    "this CPU cannot run the {} kernel (it has {})",
                    l.name(),
                    SimdLevel::detect().name()
                ))),
                None => Err(invalid(format!(
                    "unknown CPU kernel {s:?}: expected auto, avx512, avx2, baseline or scalar"
                ))),
            },
        }
    }

    pub fn name(self) -> String {
        match self {
            CpuKernel::Simd(l) => format!("simd {} x{}", l.name(), l.lanes()),
            CpuKernel::Scalar => "scalar".into(),
        }
    }
}

/// Runs one lane to the horizon (or until it diverges) on the scalar model,
/// under [`simd::FlushDenormals`] as the SIMD kernel.
pub fn run_lane(cfg: &BatchConfig, lane: &Lane) -> LaneMetrics {
    let _ftz = simd::FlushDenormals::new();
    #[cfg(target_arch = "x86_64")]
    if SimdLevel::Avx2.available() {
        // SAFETY: AVX2 and FMA were detected at run time.
        return unsafe { run_lane_fma(cfg, lane) };
    }
    run_lane_generic(cfg, lane)
}

/// [`run_lane_generic`] compiled for FMA hardware (same results: `mul_add`
/// rounds once either way).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn run_lane_fma(cfg: &BatchConfig, lane: &Lane) -> LaneMetrics {
    run_lane_generic(cfg, lane)
}

#[inline(always)]
fn run_lane_generic(cfg: &BatchConfig, lane: &Lane) -> LaneMetrics {
    let mut sim = PlatoonSim::<f32>::with_lane(&cfg.template, cfg.lane_inputs(lane));
    if cfg.track_false_alarm_scale {
        sim.track_false_alarm_scale()
            .expect("a debounce the false-alarm scale tracks");
    }
    if !cfg.roc_scales.is_empty() {
        sim.track_roc(&cfg.roc_scales)
            .expect("ROC scales the shadow diagnosers take");
    }
    for _ in 0..cfg.template.total_steps() {
        sim.step();
        if sim.diverged() {
            break;
        }
    }
    lane_metrics(&sim)
}

/// The metrics of a finished simulation.
pub fn lane_metrics(sim: &PlatoonSim<f32>) -> LaneMetrics {
    let distances = (0..sim.vehicles())
        .map(|v| sim.x(v) - sim.x_start(v))
        .collect();
    LaneMetrics {
        false_alarm_scale: sim.false_alarm_scale(),
        roc_declared_t: sim.roc_declared_t(),
        ..LaneMetrics::from_supervisor(
            sim.supervisor(),
            sim.vehicles(),
            distances,
            sim.diverged(),
            sim.string(),
        )
    }
}

/// Stack of each worker thread of the CPU backend [bytes].
pub const KERNEL_STACK_BYTES: usize = 64 << 20;

/// Most CPU threads a backend may be asked for (`--threads`, Python's
/// `threads=`).
pub const MAX_THREADS: usize = 1024;

/// `threads` (None: rayon's default) within 1 to [`MAX_THREADS`], else a
/// usage error in the words of the argument `threads=N`.
pub fn check_threads(threads: Option<usize>) -> crate::Result<()> {
    match threads {
        Some(t) if t == 0 || t > MAX_THREADS => Err(crate::Error::usage(format!(
            "threads={t}: expected a thread count from 1 to {MAX_THREADS}"
        ))),
        _ => Ok(()),
    }
}

/// rayon over batches of lanes, on a pool of its own.
pub struct CpuBackend {
    pool: rayon::ThreadPool,
    kernel: CpuKernel,
}

impl CpuBackend {
    /// The SIMD kernel at the widest level this CPU has.
    pub fn new(threads: Option<usize>) -> crate::Result<Self> {
        Self::with_kernel(threads, CpuKernel::detect())
    }

    /// `threads` from 1 to [`MAX_THREADS`] (None: rayon's default count).
    pub fn with_kernel(threads: Option<usize>, kernel: CpuKernel) -> crate::Result<Self> {
        check_threads(threads)?;
        // an own pool in every case, for its stack: an unoptimised build
        // keeps every temporary of the written-out step in its frame, more
        // than rayon's default 2 MiB (0 threads: rayon's default count,
        // `RAYON_NUM_THREADS` or one per CPU)
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.unwrap_or(0))
            .stack_size(KERNEL_STACK_BYTES)
            .build()
            .map_err(crate::Error::ThreadPool)?;
        Ok(CpuBackend { pool, kernel })
    }

    pub fn kernel(&self) -> CpuKernel {
        self.kernel
    }

    pub fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }
}

impl Backend for CpuBackend {
    fn kind(&self) -> &'static str {
        "cpu"
    }
    fn adapter(&self) -> String {
        format!(
            "cpu ({} threads, rayon, f32, {})",
            self.threads(),
            self.kernel.name()
        )
    }
    fn run_lanes(&self, cfg: &BatchConfig, lanes: &[Lane]) -> crate::Result<Vec<LaneMetrics>> {
        self.run_lanes_counted(cfg, lanes, &AtomicUsize::new(0))
    }
    fn run_lanes_counted(
        &self,
        cfg: &BatchConfig,
        lanes: &[Lane],
        done: &AtomicUsize,
    ) -> crate::Result<Vec<LaneMetrics>> {
        use rayon::prelude::*;
        let max = crate::sim::platoon_sim::MAX_TRACKED_DEBOUNCE;
        if cfg.track_false_alarm_scale && cfg.template.thresholds.debounce > max {
            return Err(crate::Error::usage(format!(
                "debounce {} is more than the {max} samples the false-alarm scale tracks",
                cfg.template.thresholds.debounce
            )));
        }
        let counted = |n: usize| done.fetch_add(n, Ordering::Relaxed);
        let work = || match self.kernel {
            CpuKernel::Scalar => lanes
                .par_iter()
                .map(|l| {
                    let m = run_lane(cfg, l);
                    counted(1);
                    m
                })
                .collect(),
            CpuKernel::Simd(level) => lanes
                .par_chunks(level.lanes())
                .flat_map_iter(|group| {
                    let m = simd::run_batch(cfg, group, level);
                    counted(group.len());
                    m
                })
                .collect(),
        };
        Ok(self.pool.install(work))
    }
    fn per_lane_settings(&self) -> bool {
        true
    }
    fn bytes_per_vehicle_step(&self, _vehicles: usize) -> Option<f64> {
        match self.kernel {
            CpuKernel::Simd(l) => Some(l.bytes_per_vehicle_step() as f64),
            CpuKernel::Scalar => None,
        }
    }
    fn preferred_batch(&self) -> usize {
        match self.kernel {
            CpuKernel::Scalar => 64 * self.threads(),
            // four batches per thread: balance without long tails
            CpuKernel::Simd(l) => 4 * l.lanes() * self.threads(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_thread_count_outside_one_to_max_is_a_usage_error_naming_it() {
        for t in [None, Some(1), Some(2), Some(MAX_THREADS)] {
            assert!(check_threads(t).is_ok(), "{t:?}");
        }
        for t in [0, MAX_THREADS + 1, 5000, usize::MAX] {
            let e = check_threads(Some(t)).unwrap_err();
            assert_eq!(e.exit_code(), 2, "{t}");
            assert!(e.to_string().contains(&format!("threads={t}:")), "{e}");
            // and the backend refuses it before it builds a pool
            let e = CpuBackend::with_kernel(Some(t), CpuKernel::Scalar).err();
            assert_eq!(e.map(|e| e.exit_code()), Some(2), "{t}");
        }
    }
}
