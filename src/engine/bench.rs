//! Throughput of the batch engine (`platoon bench`): lanes of the seed's
//! reconfigured scenario (the paper's fault under the paper's policy) run on a
//! backend, timed end to end.

use super::{Backend, BatchConfig, Lane, RunDraw};
use crate::faults::Fault;
use serde::Serialize;

/// One measurement, in the INTERFACE.md `bench --json` form.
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
    };
    (cfg, draws)
}

/// Peak single-precision multiply-add rate of this CPU with all threads of
/// the global rayon pool [FLOP/s], from independent multiply-add chains that
/// the compiler vectorises for the baseline target (no `target-cpu=native`).
pub fn cpu_peak_flops(threads: usize) -> f64 {
    use rayon::prelude::*;
    const LANES: usize = 64;
    const ITERS: usize = 2_000_000;
    let run = || {
        let t0 = std::time::Instant::now();
        let total: f32 = (0..threads)
            .into_par_iter()
            .map(|k| {
                let mut acc = [1.0f32 + k as f32 * 1e-3; LANES];
                let (a, b) = (
                    std::hint::black_box(0.999_999f32),
                    std::hint::black_box(1e-7f32),
                );
                for _ in 0..ITERS {
                    for x in acc.iter_mut() {
                        *x = *x * a + b;
                    }
                }
                acc.iter().sum::<f32>()
            })
            .sum();
        std::hint::black_box(total);
        (2 * LANES * ITERS * threads) as f64 / t0.elapsed().as_secs_f64()
    };
    (0..3).map(|_| run()).fold(0.0, f64::max)
}

/// Runs the workload once on `backend`.
pub fn run_bench(
    backend: &dyn Backend,
    threads: usize,
    platoons: u64,
    duration: f64,
    peak_flops: f64,
) -> crate::Result<BenchResult> {
    let (cfg, draws) = workload(platoons, duration);
    let lanes: Vec<Lane> = draws
        .iter()
        .map(|d| Lane {
            draw: d,
            policy: Some(cfg.template.policy),
        })
        .collect();
    let steps = cfg.template.total_steps();
    let flops = super::flops::flops_per_vehicle_step(&cfg.lane_spec(&lanes[0]), steps.min(20_000));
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
    })
}
