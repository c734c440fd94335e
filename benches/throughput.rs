//! `cargo bench`: the CPU backend's throughput (the SIMD kernel at the widest
//! level this CPU has) and the machine's f32 multiply-add peak (the same
//! measurement as `platoon bench --backend cpu`).
//! Results are recorded by hand in BENCHMARKS.md with the machine and date.

use platoon::engine::bench::{cpu_peak_flops, run_bench};
use platoon::engine::cpu::CpuBackend;

fn main() {
    // `cargo test --benches` runs this too: keep that quick
    let quick = std::env::args().any(|a| a == "--test" || a == "--list");
    // 1024 platoons: 32 batches of 32 lanes, enough to keep both threads busy
    let (platoons, duration, repeat) = if quick { (4, 0.5, 1) } else { (1024, 10.0, 5) };
    for threads in [1, rayon::current_num_threads()] {
        let cpu = CpuBackend::new(Some(threads)).expect("thread pool");
        let peak = cpu_peak_flops(threads);
        let mut runs: Vec<_> = (0..repeat)
            .map(|_| run_bench(&cpu, threads, platoons, duration, peak).expect("bench runs"))
            .collect();
        runs.sort_by(|a, b| a.seconds.total_cmp(&b.seconds));
        let (lo, med, hi) = (&runs[0], &runs[runs.len() / 2], &runs[runs.len() - 1]);
        println!(
            "cpu {threads} threads: median {:.3e} vehicle-steps/s (min {:.3e}, max {:.3e}), {:.0} FLOP/vehicle-step, peak {:.3e} FLOP/s, {:.1} % of peak",
            med.vehicle_steps_per_s,
            hi.vehicle_steps_per_s,
            lo.vehicle_steps_per_s,
            med.flops_per_vehicle_step,
            peak,
            100.0 * med.flop_fraction
        );
    }
}
