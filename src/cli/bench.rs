//! `platoon bench`.

use platoon::engine::bench::{cpu_peak_flops, run_bench_roc, BenchResult};
use platoon::engine::cpu::CpuBackend;
use platoon::Error;

/// `bench --backend`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchBackend {
    /// Every backend present (a missing GPU is noted and skipped).
    All,
    /// The CPU only.
    Cpu,
    /// The GPU only (an error without one).
    Gpu,
}

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Backends to measure.
    #[arg(long, value_enum, default_value_t = BenchBackend::All)]
    backend: BenchBackend,
    /// Platoons (lanes) per measurement (1024: 32 SIMD batches, enough for
    /// every CPU thread and for a GPU's occupancy to show).
    /// At most 1,048,576 (all lanes are in memory at once).
    #[arg(long, default_value_t = 1024, allow_hyphen_values = true,
          value_parser = clap::builder::RangedU64ValueParser::<u64>::new().range(1..=MAX_PLATOONS))]
    platoons: u64,
    /// Simulated seconds per platoon (a whole number of 1 ms steps, at most
    /// 10,000,000 steps).
    #[arg(long, default_value_t = 10.0, allow_hyphen_values = true, value_parser = super::positive_f64)]
    duration: f64,
    /// CPU threads, 1 to 1024 (default: all).
    #[arg(short = 'j', long, allow_hyphen_values = true, value_parser = super::thread_count)]
    threads: Option<usize>,
    /// CPU kernel.
    #[arg(long, value_enum, default_value_t = super::CpuKernelChoice::Auto)]
    cpu_kernel: super::CpuKernelChoice,
    /// Repetitions, 1 to 1000; the median is reported.
    #[arg(long, default_value_t = 3, allow_hyphen_values = true,
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=1000))]
    repeat: usize,
    /// GPU: invocations per workgroup, 1 to 1024; a comma-separated list
    /// measures each size in turn.
    #[arg(long, default_value = "64", value_delimiter = ',', allow_hyphen_values = true,
          value_parser = clap::value_parser!(u32).range(1..=1024))]
    workgroup_size: Vec<u32>,
    /// GPU: one invocation per platoon (lane) or per vehicle; a
    /// comma-separated list measures each mapping in turn (at each
    /// workgroup size).
    #[arg(long, value_enum, default_value = "lane", value_delimiter = ',')]
    gpu_mapping: Vec<super::GpuMappingChoice>,
    /// Also run the shadow diagnosers of a threshold ROC at this many
    /// levels (`[fdi] roc = { levels = N, from = 0.1, to = 10 }`, scale 1
    /// added where the grid misses it), 2 to 32; 0 (default): none.
    #[arg(long, default_value_t = 0, allow_hyphen_values = true,
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(0..=32))]
    roc_levels: usize,
    /// One JSON object per backend instead of the table.
    #[arg(long)]
    json: bool,
}

/// Most platoons of one `platoon bench` measurement.
const MAX_PLATOONS: u64 = 1 << 20;

fn median(mut v: Vec<BenchResult>) -> BenchResult {
    v.sort_by(|a, b| a.seconds.total_cmp(&b.seconds));
    v.swap_remove(v.len() / 2)
}

pub fn run(a: BenchArgs) -> Result<(), Error> {
    // the parsers refuse zero and negative values; the horizon must be whole steps
    platoon::sim::scenario::horizon_steps(a.duration, platoon::sim::scenario::DEFAULT_DT)
        .map_err(|m| Error::usage(format!("--duration {}: {m}", a.duration)))?;
    let roc_scales = match a.roc_levels {
        0 => Vec::new(),
        n => {
            platoon::campaign::spec::RocSpec::new(n, 0.1, 10.0)
                .map_err(|m| Error::usage(format!("--roc-levels {n}: {m}")))?
                .scales
        }
    };
    let mut results = Vec::new();
    if a.backend != BenchBackend::Gpu {
        let kernel = a.cpu_kernel.kernel()?;
        let cpu = CpuBackend::with_kernel(a.threads, kernel)?;
        let threads = cpu.threads();
        info!("bench: measuring the CPU's f32 multiply-add peak ({threads} threads)...");
        let peak = cpu_peak_flops(threads);
        info!(
            "bench: cpu, {} platoons x {} s, {} repetitions...",
            a.platoons, a.duration, a.repeat
        );
        let runs = (0..a.repeat)
            .map(|_| run_bench_roc(&cpu, threads, a.platoons, a.duration, peak, &roc_scales))
            .collect::<Result<Vec<_>, _>>()?;
        // the peak once more after the kernel, the better of the two: on a
        // shared host a single measurement can fall far below the machine's
        info!("bench: measuring the peak again...");
        let mut r = median(runs);
        r.set_peak(peak.max(cpu_peak_flops(threads)));
        results.push(r);
    }
    if a.backend != BenchBackend::Cpu {
        match gpu(&a, &roc_scales) {
            Ok(r) => results.extend(r),
            Err(e) if a.backend == BenchBackend::All => {
                info!("bench: no GPU backend measured: {e}")
            }
            Err(e) => return Err(e),
        }
    }
    for r in &results {
        if a.json {
            println!(
                "{}",
                serde_json::to_string(r).map_err(|e| Error::Other(e.to_string()))?
            );
        } else {
            println!(
                "{:<4} {:<40} {:>3} threads  {:>6} platoons x {:>6} steps in {:>7.3} s: {:>10.3e} vehicle-steps/s, {:>10.3e} platoon-steps/s, {:.0} FLOP/vehicle-step, {:.1} % of {:.3e} FLOP/s",
                r.backend,
                r.adapter,
                r.threads,
                r.platoons,
                r.steps,
                r.seconds,
                r.vehicle_steps_per_s,
                r.platoon_steps_per_s,
                r.flops_per_vehicle_step,
                100.0 * r.flop_fraction,
                r.peak_flops
            );
            if r.roc_levels > 0 {
                println!("     with {} shadow ROC levels", r.roc_levels);
            }
            if let Some(b) = r.bytes_per_vehicle_step {
                println!("     {b:.0} bytes moved per vehicle-step");
            }
            if let (Some(wg), Some(m)) = (r.workgroup_size, &r.gpu_mapping) {
                match r.kernel_seconds {
                    Some(k) => println!(
                        "     {m} mapping, workgroup {wg}: {k:.3} s in the kernel (timestamp queries), {:.3e} vehicle-steps/s of kernel time",
                        r.vehicle_steps_per_s * r.seconds / k
                    ),
                    None => println!("     {m} mapping, workgroup {wg}: no timestamp queries"),
                }
            }
        }
    }
    Ok(())
}

#[cfg(feature = "gpu")]
fn gpu(a: &BenchArgs, roc_scales: &[f64]) -> Result<Vec<BenchResult>, Error> {
    use platoon::engine::gpu_backend::{GpuBackend, GpuOptions};
    if a.workgroup_size.iter().any(|&w| w == 0 || w > 1024) {
        return Err(Error::usage("--workgroup-size: 1 to 1024 invocations"));
    }
    let mut g = GpuBackend::new(false)?;
    let mut out = Vec::new();
    for &mapping in &a.gpu_mapping {
        for &wg in &a.workgroup_size {
            g = g.with_options(GpuOptions {
                workgroup_size: wg,
                mapping: mapping.mapping(),
                ..GpuOptions::default()
            });
            let name = mapping.mapping().name();
            info!(
                "bench: gpu, {name} mapping, workgroup {wg}, {} platoons x {} s...",
                a.platoons, a.duration
            );
            let runs = (0..a.repeat)
                .map(|_| {
                    let mut r = run_bench_roc(&g, 0, a.platoons, a.duration, f64::NAN, roc_scales)?;
                    r.kernel_seconds = g.last_run().kernel_s;
                    r.workgroup_size = Some(wg);
                    r.gpu_mapping = Some(name.to_string());
                    Ok(r)
                })
                .collect::<Result<Vec<_>, Error>>()?;
            out.push(median(runs));
        }
    }
    Ok(out)
}

#[cfg(not(feature = "gpu"))]
fn gpu(_a: &BenchArgs, _roc_scales: &[f64]) -> Result<Vec<BenchResult>, Error> {
    Err(Error::Other("built without the `gpu` feature".into()))
}
