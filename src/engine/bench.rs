//! Throughput of the batch engine (`platoon bench`): lanes of the seed's
//! reconfigured scenario (the paper's fault under the paper's policy) run on a
//! backend, timed end to end.

use super::{Backend, BatchConfig, Lane, RunDraw};
use crate::faults::Fault;
use serde::Serialize;

/// One measurement, in the `bench --json` form of docs/interface.md.
#[derive(Debug, Clone, Serialize)]
pub struct BenchResult {
    pub backend: String,
    pub adapter: String,
    pub threads: usize,
    pub platoons: u64,
    pub steps: u64,
    pub seconds: f64,
    pub vehicle_steps_per_s: f64,
    pub platoon_steps_per_s: f64,
    pub flops_per_vehicle_step: f64,
    pub peak_flops: f64,
    pub flop_fraction: f64,
    /// How `peak_flops` was measured (CPU: the FMA instruction set used).
    pub peak_method: String,
    /// Bytes moved per vehicle-step (`Backend::bytes_per_vehicle_step`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bytes_per_vehicle_step: Option<f64>,
    /// GPU: device time in the kernel from timestamp queries [s], where the
    /// adapter has them (`seconds` is end to end).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kernel_seconds: Option<f64>,
    /// GPU: invocations per workgroup asked for (the vehicle mapping
    /// rounds it down to whole platoons).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub workgroup_size: Option<u32>,
    /// GPU: what one invocation simulates (`lane`, `vehicle`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gpu_mapping: Option<String>,
    /// Shadow threshold levels of a threshold ROC run beside the acting
    /// diagnoser (`--roc-levels`; 0: none).
    pub roc_levels: usize,
}

/// The bench workload: `platoons` lanes of `duration` s.
pub fn workload(platoons: u64, duration: f64) -> (BatchConfig, Vec<RunDraw>) {
    let mut spec = crate::sim::ScenarioSpec::seed(crate::sim::ScenarioName::Reconfigured).run;
    spec.duration = duration;
    let n = spec.params.platoon.vehicles;
    let motor = spec.params.vehicle.motor;
    let draws = (0..platoons)
        .map(|run| RunDraw {
            run,
            plant: vec![[motor; 4]; n],
            faults: vec![Fault::paper()],
        })
        .collect();
    let cfg = BatchConfig {
        template: spec,
        seed: 0,
        noise_std: (0.0, 0.0),
        track_false_alarm_scale: false,
        roc_scales: Vec::new(),
    };
    (cfg, draws)
}

/// Peak single-precision FMA rate of this CPU with `threads` threads
/// [FLOP/s, an FMA counting 2], from independent FMA chains. Uses AVX-512F or
/// AVX2+FMA when the CPU has them (runtime detection; the shipped build
/// targets plain x86-64), else the baseline multiply-add.
pub fn cpu_peak_flops(threads: usize) -> f64 {
    use rayon::prelude::*;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build();
    let run = || {
        let t0 = std::time::Instant::now();
        let flops: f64 = (0..threads.max(1))
            .into_par_iter()
            .map(|k| fma_chains(k as f32))
            .sum();
        flops / t0.elapsed().as_secs_f64()
    };
    let best = |f: &dyn Fn() -> f64| (0..7).map(|_| f()).fold(0.0, f64::max);
    match pool {
        Ok(p) => p.install(|| best(&run)),
        Err(_) => best(&run),
    }
}

/// Which FMA path [`cpu_peak_flops`] and the kernel can use here.
pub fn cpu_simd_level() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return "avx512f";
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            return "avx2+fma";
        }
        "sse2"
    }
    #[cfg(not(target_arch = "x86_64"))]
    "scalar"
}

const FMA_ITERS: usize = 4_000_000;

/// Runs independent FMA chains for a while; returns the FLOPs done.
fn fma_chains(seed: f32) -> f64 {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the feature was detected at run time.
            return unsafe { fma_avx512(seed) };
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the features were detected at run time.
            return unsafe { fma_avx2(seed) };
        }
    }
    fma_portable(seed)
}

fn fma_portable(seed: f32) -> f64 {
    const LANES: usize = 64;
    let mut acc = [1.0f32 + seed * 1e-3; LANES];
    let (a, b) = (
        std::hint::black_box(0.999_999f32),
        std::hint::black_box(1e-7f32),
    );
    for _ in 0..FMA_ITERS / 4 {
        for x in acc.iter_mut() {
            *x = *x * a + b;
        }
    }
    std::hint::black_box(acc);
    (2 * LANES * (FMA_ITERS / 4)) as f64
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn fma_avx2(seed: f32) -> f64 {
    use std::arch::x86_64::*;
    // 10 independent chains hide the FMA latency (4-5 cycles, 2 ports)
    let a = _mm256_set1_ps(std::hint::black_box(0.999_999));
    let b = _mm256_set1_ps(std::hint::black_box(1e-7));
    let mut r = [_mm256_set1_ps(1.0 + seed * 1e-3); 10];
    for _ in 0..FMA_ITERS {
        for x in r.iter_mut() {
            *x = _mm256_fmadd_ps(*x, a, b);
        }
    }
    std::hint::black_box(r);
    (2 * 8 * 10 * FMA_ITERS) as f64
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn fma_avx512(seed: f32) -> f64 {
    use std::arch::x86_64::*;
    let a = _mm512_set1_ps(std::hint::black_box(0.999_999));
    let b = _mm512_set1_ps(std::hint::black_box(1e-7));
    let mut r = [_mm512_set1_ps(1.0 + seed * 1e-3); 10];
    for _ in 0..FMA_ITERS {
        for x in r.iter_mut() {
            *x = _mm512_fmadd_ps(*x, a, b);
        }
    }
    std::hint::black_box(r);
    (2 * 16 * 10 * FMA_ITERS) as f64
}

impl BenchResult {
    /// Sets the peak and the fraction of it reached.
    pub fn set_peak(&mut self, peak_flops: f64) {
        self.peak_flops = peak_flops;
        self.flop_fraction = if peak_flops > 0.0 {
            self.vehicle_steps_per_s * self.flops_per_vehicle_step / peak_flops
        } else {
            f64::NAN
        };
    }
}

/// Runs the workload once on `backend`.
pub fn run_bench(
    backend: &dyn Backend,
    threads: usize,
    platoons: u64,
    duration: f64,
    peak_flops: f64,
) -> crate::Result<BenchResult> {
    run_bench_roc(backend, threads, platoons, duration, peak_flops, &[])
}

/// [`run_bench`] with the shadow diagnosers of a threshold ROC at
/// `roc_scales` (`BatchConfig::roc_scales`; empty: none).
pub fn run_bench_roc(
    backend: &dyn Backend,
    threads: usize,
    platoons: u64,
    duration: f64,
    peak_flops: f64,
    roc_scales: &[f64],
) -> crate::Result<BenchResult> {
    let (mut cfg, draws) = workload(platoons, duration);
    cfg.roc_scales = roc_scales.to_vec();
    let lanes: Vec<Lane> = draws
        .iter()
        .map(|d| Lane::new(d, Some(cfg.template.policy)))
        .collect();
    let steps = cfg.template.total_steps();
    let flops = super::flops::flops_per_vehicle_step(
        &cfg.template,
        cfg.lane_inputs(&lanes[0]),
        steps.min(20_000),
    );
    let t0 = std::time::Instant::now();
    let metrics = backend.run_lanes(&cfg, &lanes)?;
    let seconds = t0.elapsed().as_secs_f64();
    std::hint::black_box(metrics);
    let n = cfg.template.params.platoon.vehicles as f64;
    let platoon_steps = platoons as f64 * steps as f64;
    let vps = platoon_steps * n / seconds;
    Ok(BenchResult {
        backend: backend.kind().to_string(),
        adapter: backend.adapter(),
        threads,
        platoons,
        steps,
        seconds,
        vehicle_steps_per_s: vps,
        platoon_steps_per_s: platoon_steps / seconds,
        flops_per_vehicle_step: flops,
        peak_flops,
        flop_fraction: if peak_flops > 0.0 {
            vps * flops / peak_flops
        } else {
            f64::NAN
        },
        peak_method: if backend.kind() == "cpu" {
            format!("{} FMA chains, {threads} threads", cpu_simd_level())
        } else {
            "not measured".into()
        },
        bytes_per_vehicle_step: backend.bytes_per_vehicle_step(n as usize),
        kernel_seconds: None,
        workgroup_size: None,
        gpu_mapping: None,
        roc_levels: roc_scales.len(),
    })
}
