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
/// [FLOP/s, an FMA counting 2]: one OS thread per thread asked for, each
/// pinned to a CPU of its own where the OS allows it (Linux: one per
/// physical core first, `pin_order`), each running independent FMA chains
/// (enough to keep two FMA units busy through their latency), released
/// together and timed from their release to the end of the last one; the
/// best of 7. Uses AVX-512F or AVX2+FMA when the CPU has them (runtime
/// detection; the shipped build targets plain x86-64), else the baseline
/// multiply-add.
///
/// (Until 2026-12-20 the chain sets went to a rayon pool as one task per
/// thread, which need not give each worker one, nor each worker a core of
/// its own: on a shared 2-core EPYC it reported the 1-thread figure for 2
/// threads, half the machine's peak; BENCHMARKS.md, 2026-12-20.)
pub fn cpu_peak_flops(threads: usize) -> f64 {
    (0..7)
        .map(|_| peak_run(threads).flops_per_s())
        .fold(0.0, f64::max)
}

/// One timed run of [`cpu_peak_flops`].
#[derive(Debug, Clone)]
struct PeakRun {
    /// What each thread did.
    workers: Vec<PeakWorker>,
    seconds: f64,
}

/// One thread of a [`PeakRun`]; where it ran is what the tests check.
#[derive(Debug, Clone)]
struct PeakWorker {
    #[cfg_attr(not(test), allow(dead_code, reason = "read by the tests"))]
    thread: std::thread::ThreadId,
    /// The CPU it was pinned to (`None`: not pinned).
    #[cfg_attr(not(test), allow(dead_code, reason = "read by the tests"))]
    cpu: Option<usize>,
    flops: f64,
}

impl PeakRun {
    fn flops_per_s(&self) -> f64 {
        self.workers.iter().map(|w| w.flops).sum::<f64>() / self.seconds
    }
}

/// A start gate: the timer starts when every worker spawned is ready, and
/// they all start then (a worker that could not be spawned is not waited for).
#[derive(Default)]
struct Gate {
    state: std::sync::Mutex<(usize, bool)>,
    changed: std::sync::Condvar,
}

impl Gate {
    fn worker_ready_then_wait(&self) {
        let mut st = self.state.lock().unwrap_or_else(|e| e.into_inner());
        st.0 += 1;
        self.changed.notify_all();
        while !st.1 {
            st = self.changed.wait(st).unwrap_or_else(|e| e.into_inner());
        }
    }

    /// Opens the gate once `workers` are ready; returns when it opened,
    /// taken before any worker can start (a clock read after opening could
    /// come late on a busy host, and count less time than the work took).
    fn open_when_ready(&self, workers: usize) -> std::time::Instant {
        let mut st = self.state.lock().unwrap_or_else(|e| e.into_inner());
        while st.0 < workers {
            st = self.changed.wait(st).unwrap_or_else(|e| e.into_inner());
        }
        let t0 = std::time::Instant::now();
        st.1 = true;
        self.changed.notify_all();
        t0
    }
}

fn peak_run(threads: usize) -> PeakRun {
    let n = threads.max(1);
    let order = pin_order(&allowed_cpus(), &|c| thread_siblings(c));
    let gate = Gate::default();
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..n)
            .filter_map(|k| {
                let cpu = (!order.is_empty()).then(|| order[k % order.len()]);
                let gate = &gate;
                std::thread::Builder::new()
                    .name(format!("fma-peak-{k}"))
                    .spawn_scoped(s, move || {
                        let cpu = cpu.filter(|&c| pin_to_cpu(c));
                        gate.worker_ready_then_wait();
                        let flops = fma_chains(k as f32);
                        PeakWorker {
                            thread: std::thread::current().id(),
                            cpu,
                            flops,
                        }
                    })
                    .ok()
            })
            .collect();
        let t0 = gate.open_when_ready(handles.len());
        let workers: Vec<PeakWorker> = handles.into_iter().filter_map(|h| h.join().ok()).collect();
        PeakRun {
            workers,
            seconds: t0.elapsed().as_secs_f64(),
        }
    })
}

/// The order in which the peak's threads take CPUs among `allowed`: the
/// first CPU of each physical core (the lowest of its `siblings`, its
/// hardware threads) first, in increasing order, then the cores' other
/// hardware threads; thread `k` takes entry `k` modulo the length. So up to
/// one thread per core, no two threads share a core's FMA units.
fn pin_order(allowed: &[usize], siblings: &dyn Fn(usize) -> Vec<usize>) -> Vec<usize> {
    let mut keyed: Vec<(usize, usize)> = allowed
        .iter()
        .map(|&c| {
            // rank among the allowed hardware threads of its core
            let rank = siblings(c)
                .iter()
                .filter(|&&o| o < c && allowed.contains(&o))
                .count();
            (rank, c)
        })
        .collect();
    keyed.sort_unstable();
    keyed.dedup();
    keyed.into_iter().map(|(_, c)| c).collect()
}

/// The CPUs this process may run on (empty where that is not known).
fn allowed_cpus() -> Vec<usize> {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: a zeroed cpu_set_t is a valid empty set; the call writes at
        // most its size.
        unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) == 0 {
                return (0..libc::CPU_SETSIZE as usize)
                    .filter(|&c| libc::CPU_ISSET(c, &set))
                    .collect();
            }
        }
    }
    Vec::new()
}

/// The hardware threads of `cpu`'s core, from sysfs (`[cpu]` where unknown).
fn thread_siblings(cpu: usize) -> Vec<usize> {
    std::fs::read_to_string(format!(
        "/sys/devices/system/cpu/cpu{cpu}/topology/thread_siblings_list"
    ))
    .ok()
    .and_then(|s| parse_cpu_list(s.trim()))
    .unwrap_or_else(|| vec![cpu])
}

/// A Linux CPU list (`0-3,8,10-11`).
fn parse_cpu_list(s: &str) -> Option<Vec<usize>> {
    let mut out = Vec::new();
    for part in s.split(',').filter(|p| !p.is_empty()) {
        match part.split_once('-') {
            Some((a, b)) => out.extend(a.trim().parse::<usize>().ok()?..=b.trim().parse().ok()?),
            None => out.push(part.trim().parse().ok()?),
        }
    }
    Some(out)
}

/// Pins the calling thread to `cpu`; false where that failed or is not
/// supported.
fn pin_to_cpu(cpu: usize) -> bool {
    #[cfg(target_os = "linux")]
    {
        if cpu >= libc::CPU_SETSIZE as usize {
            return false;
        }
        // SAFETY: as in `allowed_cpus`; pid 0 is the calling thread.
        unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = cpu;
        false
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
const AVX2_CHAINS: usize = 12;
const AVX512_CHAINS: usize = 20;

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
    // 12 independent chains hide the FMA latency (4-5 cycles) on 2 FMA
    // units, and with `a` and `b` fit in the 16 ymm registers
    let a = _mm256_set1_ps(std::hint::black_box(0.999_999));
    let b = _mm256_set1_ps(std::hint::black_box(1e-7));
    let mut r = [_mm256_set1_ps(1.0 + seed * 1e-3); AVX2_CHAINS];
    for _ in 0..FMA_ITERS {
        for x in r.iter_mut() {
            *x = _mm256_fmadd_ps(*x, a, b);
        }
    }
    std::hint::black_box(r);
    (2 * 8 * AVX2_CHAINS * FMA_ITERS) as f64
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn fma_avx512(seed: f32) -> f64 {
    use std::arch::x86_64::*;
    let a = _mm512_set1_ps(std::hint::black_box(0.999_999));
    let b = _mm512_set1_ps(std::hint::black_box(1e-7));
    // 20 chains: twice what 2 FMA units of latency 4-5 need (32 zmm registers)
    let mut r = [_mm512_set1_ps(1.0 + seed * 1e-3); AVX512_CHAINS];
    for _ in 0..FMA_ITERS {
        for x in r.iter_mut() {
            *x = _mm512_fmadd_ps(*x, a, b);
        }
    }
    std::hint::black_box(r);
    (2 * 16 * AVX512_CHAINS * FMA_ITERS) as f64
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_peak_thread_runs_its_own_chains_on_its_own_cpu() {
        // the rayon version could run both chain sets on one worker
        let run = peak_run(2);
        assert_eq!(run.workers.len(), 2, "{run:?}");
        assert_ne!(run.workers[0].thread, run.workers[1].thread, "{run:?}");
        let one = fma_chains(0.0);
        assert!(run.workers.iter().all(|w| w.flops == one), "{run:?}");
        assert!(run.seconds > 0.0 && run.flops_per_s().is_finite());
        if cfg!(target_os = "linux") && allowed_cpus().len() >= 2 {
            let cpus: Vec<_> = run.workers.iter().map(|w| w.cpu).collect();
            assert!(cpus.iter().all(Option::is_some), "{run:?}");
            assert_ne!(cpus[0], cpus[1], "{run:?}");
        }
    }

    #[test]
    fn peak_threads_take_one_cpu_per_core_first() {
        // 4 cores with 2 hardware threads each, numbered core-major (0,1 on
        // core 0) and numbered thread-major (0,4 on core 0)
        let core_major = |c: usize| vec![c & !1, c | 1];
        let thread_major = |c: usize| vec![c % 4, c % 4 + 4];
        let all: Vec<usize> = (0..8).collect();
        assert_eq!(pin_order(&all, &core_major), [0, 2, 4, 6, 1, 3, 5, 7]);
        assert_eq!(pin_order(&all, &thread_major), [0, 1, 2, 3, 4, 5, 6, 7]);
        // a sibling outside the affinity mask leaves its core's other thread first
        assert_eq!(pin_order(&[1, 2, 3], &core_major), [1, 2, 3]);
        // no SMT: every CPU its own core
        assert_eq!(pin_order(&[3, 0, 1], &|c| vec![c]), [0, 1, 3]);
        assert_eq!(pin_order(&[], &|c| vec![c]), Vec::<usize>::new());
    }

    #[test]
    fn cpu_lists_parse_as_sysfs_writes_them() {
        assert_eq!(parse_cpu_list("0-1"), Some(vec![0, 1]));
        assert_eq!(parse_cpu_list("0,64"), Some(vec![0, 64]));
        assert_eq!(parse_cpu_list("2-3,8"), Some(vec![2, 3, 8]));
        assert_eq!(parse_cpu_list("x"), None);
    }
}
