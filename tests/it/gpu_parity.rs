//! The WGSL campaign kernel against the Rust `f32` model it mirrors: single
//! functions (vehicle derivatives, the transcendental functions, sensor
//! noise, fault severities) through `shaders/parity_kernel.wgsl`; whole
//! campaigns (`campaigns/coverage.toml` at 256 runs, `campaigns/noise.toml`,
//! short horizons) through `GpuBackend` and `CpuBackend`; the GPU backend's
//! independence of its chunk size and dispatch length; and its refusal of a
//! kernel the driver cut short.
//!
//! Tests that need an adapter fail when the environment variable `CI` is set
//! (CI installs lavapipe, the software Vulkan driver) and print a notice and
//! pass when it is not.
#![cfg(feature = "gpu")]

use std::path::Path;

use platoon::campaign::metrics::run_metrics;
use platoon::campaign::runner::batch_config;
use platoon::campaign::sampling::draw_run;
use platoon::campaign::CampaignSpec;
use platoon::engine::cpu::CpuBackend;
use platoon::engine::gpu::Gpu;
use platoon::engine::gpu_backend::{GpuBackend, GpuOptions, KernelSource};
use platoon::engine::layout;
use platoon::engine::{Backend, BatchConfig, RunDraw};
use platoon::faults::{Component, Fault, Profile, SensorMode};
use platoon::model::vehicle::{vehicle_derivatives, wheel_tyre, VehicleConsts, VehicleInputs, NS};
use platoon::model::wheel::WheelDrive;
use platoon::reconfig::ReconfigurationPolicy;
use platoon::rng::{streams, RunRng};
use platoon::sim::platoon_sim::{noise_block, noise_normals};

use crate::common::{self, *};

fn backend_or_skip(test: &str) -> Option<GpuBackend> {
    let b = common::adapter_or_skip(test, || GpuBackend::new(false))?;
    eprintln!("{test}: adapter {}", b.adapter());
    Some(b)
}

pub(crate) fn coverage() -> CampaignSpec {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns/coverage.toml");
    CampaignSpec::load(&path).expect("campaigns/coverage.toml")
}

/// Runs `entry` of the parity kernel over `n` cases (step `dt`, vehicle
/// constants of `cfg`) and returns `out_words` words per case.
fn run_parity(
    gpu: &Gpu,
    cfg: &BatchConfig,
    entry: &str,
    input: &[u32],
    n: usize,
    out_words: usize,
) -> Vec<u32> {
    let src = KernelSource::parity().unwrap();
    let program = gpu.compile("parity", &src.files()).unwrap();
    let kernel = gpu.kernel(&program, entry).unwrap();
    let params = [n as u32, (cfg.template.dt as f32).to_bits(), 0, 0];
    let vc = layout::encode_vehicle_consts(&VehicleConsts::<f32>::from_params(
        &cfg.template.params.vehicle,
    ));
    let pb = gpu.uniform_buffer("parity params", &params).unwrap();
    let inb = gpu.storage_buffer("parity in", input).unwrap();
    let outb = gpu
        .storage_buffer_zeroed("parity out", 4 * (n * out_words) as u64)
        .unwrap();
    let vcb = gpu.storage_buffer("parity vc", &vc).unwrap();
    let grid = gpu.dispatch_size_1d(&kernel, n as u64).unwrap();
    gpu.dispatch(&kernel, &[&pb, &inb, &outb, &vcb], grid)
        .unwrap();
    gpu.read_buffer(&outb, n * out_words).unwrap()
}

/// A state and inputs drawn over (and beyond) what a campaign visits:
/// currents, wheel speeds up to saturated slip, any heading, freed wheels,
/// faults on the drive parameters, removed-vehicle steering.
fn random_case(rng: &mut RunRng, nominal: WheelDrive<f32>) -> (VehicleInputs<f32>, [f32; NS]) {
    let mut u = |lo: f32, hi: f32| rng.uniform_range_f32(lo, hi);
    let mut inp = VehicleInputs {
        drive: [nominal; 4],
        u: [0.0; 4],
        tau_f: [0.0; 4],
        alpha: [0.0; 4],
        cos_alpha: [1.0; 4],
        sin_alpha: [0.0; 4],
        inv_l_m: [0.0; 4],
        inv_j_a: [0.0; 4],
    };
    let steer = u(0.0, 1.0);
    for j in 0..4 {
        let d = &mut inp.drive[j];
        d.r_m *= u(0.5, 3.0);
        d.l_m *= u(0.5, 3.0);
        d.k *= if u(0.0, 1.0) < 0.15 { 0.0 } else { u(0.3, 1.2) };
        d.r_a *= u(0.5, 6.0);
        d.j_a *= u(0.5, 3.0);
        inp.u[j] = u(-72.0, 72.0);
        inp.tau_f[j] = if u(0.0, 1.0) < 0.3 { u(0.0, 4.0) } else { 0.0 };
        let a = if steer < 0.6 {
            0.0
        } else if steer < 0.8 {
            if j < 2 {
                0.1
            } else {
                0.0
            }
        } else {
            u(-0.5, 0.5)
        };
        inp.alpha[j] = a;
        inp.cos_alpha[j] = a.cos();
        inp.sin_alpha[j] = a.sin();
    }
    inp.update_reciprocals();
    let mut s = [0f32; NS];
    let big = u(0.0, 1.0) < 0.05;
    for j in 0..4 {
        s[j] = u(-60.0, 60.0);
        s[4 + j] = if big {
            u(-2000.0, 2000.0)
        } else {
            u(-5.0, 45.0)
        };
    }
    s[8] = u(-3.0, 14.0);
    s[9] = u(-1.5, 1.5);
    s[10] = u(-2.0, 2.0);
    s[11] = u(-60.0, 600.0);
    s[12] = u(-4.0, 4.0);
    s[13] = u(-3.2, 3.2);
    (inp, s)
}

/// Per derivative, the sum of the magnitudes of the terms it adds up
/// (docs/model.md), in f64.
fn term_magnitudes(vc: &VehicleConsts<f32>, inp: &VehicleInputs<f32>, s: &[f32; NS]) -> [f64; NS] {
    let f = |x: f32| f64::from(x).abs();
    let mut t = [0f64; NS];
    let (mut fx, mut fy, mut mz) = (0.0, 0.0, 0.0);
    for j in 0..4 {
        let (f_l, f_c, _, _) = wheel_tyre(vc, inp, s, j);
        let d = &inp.drive[j];
        let (i, w) = (s[j], s[4 + j]);
        t[j] = (f(inp.u[j]) + f(d.r_m * i) + f(d.k * w)) / f(d.l_m);
        t[4 + j] = (f(d.k * i) + f(d.r_a * w) + f(vc.rad * f_l) + f(inp.tau_f[j])) / f(d.j_a);
        let (ca, sa) = (f(inp.cos_alpha[j]), f(inp.sin_alpha[j]));
        let (fxj, fyj) = (f(f_l) * ca + f(f_c) * sa, f(f_l) * sa + f(f_c) * ca);
        fx += fxj;
        fy += fyj;
        mz += f(vc.px[j]) * fyj + f(vc.py[j]) * fxj;
    }
    let (vx, vy, r) = (f(s[8]), f(s[9]), f(s[10]));
    let res = f(vc.f_roll) + f(vc.c_aero) * vx * vx;
    t[8] = (fx + res) / f(vc.mass) + vy * r;
    t[9] = fy / f(vc.mass) + vx * r;
    t[10] = mz / f(vc.yaw_inertia);
    t[11] = vx + vy;
    t[12] = vx + vy;
    t[13] = r;
    t
}

#[test]
fn wgsl_vehicle_derivatives_match_rust_f32() {
    let Some(b) = backend_or_skip("wgsl_vehicle_derivatives_match_rust_f32") else {
        return;
    };
    let spec = coverage();
    let cfg = batch_config(&spec);
    let vc = VehicleConsts::<f32>::from_params(&spec.params.vehicle);
    let nominal = WheelDrive::<f32>::from_params(&spec.params.vehicle.motor);
    let mut rng = RunRng::new(2024, 0, streams::USER);
    let n = 8192;
    let cases: Vec<_> = (0..n).map(|_| random_case(&mut rng, nominal)).collect();
    let mut input = Vec::with_capacity(54 * n);
    for (inp, s) in &cases {
        for d in &inp.drive {
            input.extend([d.r_m, d.l_m, d.k, d.r_a, d.j_a].map(f32::to_bits));
        }
        for a in [inp.u, inp.tau_f, inp.alpha, inp.cos_alpha, inp.sin_alpha] {
            input.extend(a.map(f32::to_bits));
        }
        input.extend(s.map(f32::to_bits));
    }
    let out = run_parity(b.gpu(), &cfg, "derivative_cases", &input, n, 14);
    let want: Vec<[f32; NS]> = cases
        .iter()
        .map(|(inp, s)| vehicle_derivatives(&vc, inp, s))
        .collect();
    // f32 rounding errors are relative to the terms a derivative sums, not
    // to the sum: where they cancel (the yaw moment of four tyre forces of
    // 700 N, say) one ulp of a term is 6e-8 of the terms, so 1e-5 is
    // measured against the value or 5 % of the terms' magnitude, whichever
    // is larger (8 ulps of the terms at most).
    let terms: Vec<[f64; NS]> = cases
        .iter()
        .map(|(inp, s)| term_magnitudes(&vc, inp, s))
        .collect();
    let mut worst = (0f64, 0usize, 0usize);
    let mut bad = Vec::new();
    for (i, w) in want.iter().enumerate() {
        for c in 0..NS {
            let g = f64::from(f32::from_bits(out[14 * i + c]));
            let r = f64::from(w[c]);
            let rel = (g - r).abs() / r.abs().max(5e-2 * terms[i][c]);
            if rel.is_nan() || rel > 1e-5 {
                bad.push(format!(
                    "case {i} component {c}: GPU {g:e} Rust {r:e} (rel {rel:e})"
                ));
            }
            if rel > worst.0 {
                worst = (rel, i, c);
            }
        }
    }
    let (wi, wc) = (worst.1, worst.2);
    eprintln!(
        "worst relative difference {:e} (case {wi}, component {wc}: GPU {:e} Rust {:e}, terms {:e})",
        worst.0,
        f32::from_bits(out[14 * wi + wc]),
        want[wi][wc],
        terms[wi][wc]
    );
    let strict = (0..n * NS)
        .filter(|&k| {
            let (i, c) = (k / NS, k % NS);
            let g = f64::from(f32::from_bits(out[14 * i + c]));
            let r = f64::from(want[i][c]);
            (g - r).abs() > 1e-5 * r.abs()
        })
        .count();
    eprintln!(
        "{strict} of {} derivatives differ by more than 1e-5 of their own value",
        n * NS
    );
    assert!(
        bad.is_empty(),
        "{} of {} derivatives differ by more than 1e-5 relative; first:\n{}",
        bad.len(),
        n * NS,
        bad[..bad.len().min(8)].join("\n")
    );
}

/// |a - b| in f32 ulps of `scale` (`2^-23 scale`).
fn ulps(a: f32, b: f64, scale: f64) -> f64 {
    let ulp = f64::from(f32::EPSILON) * scale.abs().max(f64::from(f32::MIN_POSITIVE));
    (f64::from(a) - b).abs() / ulp
}

#[test]
fn wgsl_math_functions_are_accurate() {
    let Some(b) = backend_or_skip("wgsl_math_functions_are_accurate") else {
        return;
    };
    let cfg = batch_config(&coverage());
    let mut rng = RunRng::new(7, 7, streams::USER);
    let mut xs: Vec<f32> = vec![0.0, -0.0, 0.1, 0.625, -0.625, 9.0, 10.0, 20.0, 1e4, -1e6];
    while xs.len() < 20_000 {
        let k = xs.len() % 4;
        let x = match k {
            0 => rng.uniform_range_f32(-1.0, 1.0),
            1 => rng.uniform_range_f32(-12.0, 12.0),
            2 => rng.uniform_range_f32(-1.0, 1.0) * 1e-3,
            _ => rng.uniform_range_f32(-80.0, 80.0),
        };
        xs.push(x);
    }
    let input: Vec<u32> = xs.iter().map(|x| x.to_bits()).collect();
    let out = run_parity(b.gpu(), &cfg, "math_cases", &input, xs.len(), 4);
    let mut worst = [0f64; 4];
    let mut same_as_rust = [0usize; 4];
    for (i, &x) in xs.iter().enumerate() {
        let got: Vec<f32> = out[4 * i..4 * i + 4]
            .iter()
            .map(|&w| f32::from_bits(w))
            .collect();
        let x64 = f64::from(x);
        let reference = [x64.tanh(), x64.sin(), x64.cos(), x64.exp()];
        let rust = [x.tanh(), x.sin(), x.cos(), x.exp()];
        for f in 0..4 {
            // sin and cos beyond the lossless reduction (|x| < 8192) and exp
            // outside |x| <= 87 are not used by the kernel
            if (f == 1 || f == 2) && x.abs() > 8192.0 || f == 3 && x.abs() > 87.0 {
                continue;
            }
            assert!(got[f].is_finite(), "function {f} of {x}: {}", got[f]);
            // relative error, but near the zeros of sin and cos away from
            // x = 0 (where the argument reduction leaves an absolute error)
            // in ulps of 0.5
            let scale = if (f == 1 || f == 2) && x.abs() > 1.0 {
                reference[f].abs().max(0.5)
            } else {
                reference[f]
            };
            let e = ulps(got[f], reference[f], scale);
            worst[f] = worst[f].max(e);
            if got[f].to_bits() == rust[f].to_bits() {
                same_as_rust[f] += 1;
            }
        }
    }
    eprintln!(
        "worst error in f32 ulps (tanh, sin, cos, exp): {worst:?}; \
         bit-identical to Rust's libm: {same_as_rust:?} of {}",
        xs.len()
    );
    for (f, name) in ["tanh", "sin", "cos", "exp"].iter().enumerate() {
        assert!(worst[f] <= 4.0, "{name}: {} ulps", worst[f]);
    }
}

#[test]
fn wgsl_noise_normals_match_rust() {
    let Some(b) = backend_or_skip("wgsl_noise_normals_match_rust") else {
        return;
    };
    let cfg = batch_config(&coverage());
    let mut rng = RunRng::new(11, 3, streams::USER);
    let n = 8192;
    let mut input = Vec::with_capacity(8 * n);
    let mut cases = Vec::with_capacity(n);
    for c in 0..n {
        let seed = u64::from(rng.next_u32()) << 32 | u64::from(rng.next_u32());
        // runs straddle 2^32; blocks as the kernel numbers them
        let run = (1u64 << 32) - 100 + c as u64;
        let block = noise_block(
            rng.below(30_000) as u64 + 1,
            4,
            rng.below(4) as usize,
            c % 4,
        );
        cases.push((seed, run, block));
        input.extend([
            seed as u32,
            (seed >> 32) as u32,
            run as u32,
            (run >> 32) as u32,
            block,
            0,
            0,
            0,
        ]);
    }
    let out = run_parity(b.gpu(), &cfg, "noise_cases", &input, n, 2);
    let mut worst = 0f32;
    for (c, &(seed, run, block)) in cases.iter().enumerate() {
        let (ni, nw) = noise_normals::<f32>(seed, run, block);
        for (k, want) in [ni, nw].into_iter().enumerate() {
            let got = f32::from_bits(out[2 * c + k]);
            // the bound of tests/it/philox.rs: WGSL bounds cos on [-pi, pi] to
            // 2^-11 absolute, times |sqrt(-2 ln u1)| <= 5.8
            let err = (got - want).abs();
            worst = worst.max(err);
            assert!(
                err <= 3e-3,
                "seed {seed:#x} run {run} block {block}: GPU {got} Rust {want}"
            );
        }
    }
    eprintln!("worst |GPU - Rust| noise normal: {worst:e}");
}

#[test]
fn wgsl_fault_severity_matches_rust_f64() {
    let Some(b) = backend_or_skip("wgsl_fault_severity_matches_rust_f64") else {
        return;
    };
    let cfg = batch_config(&coverage());
    let dt = cfg.template.dt;
    let mut rng = RunRng::new(5, 5, streams::USER);
    let mut faults = Vec::new();
    for i in 0..400 {
        let profile = match i % 4 {
            0 => Profile::Abrupt,
            1 => Profile::Incipient {
                ramp_s: rng.uniform_range(0.5, 10.0),
            },
            _ => Profile::Intermittent {
                period_s: rng.uniform_range(0.05, 5.0),
                duty: rng.uniform_range(0.05, 0.95),
            },
        };
        faults.push(Fault {
            vehicle: 0,
            wheel: 0,
            component: Component::Rm,
            sensor_mode: SensorMode::Bias,
            profile,
            magnitude: 1.0,
            onset_s: rng.uniform_range(0.0, 20.0),
        });
    }
    // every step of the first 3 s after onset, then sparse steps to 30 s
    let mut cases = Vec::new();
    for (fi, f) in faults.iter().enumerate() {
        let k_on = layout::first_step_at(f.onset_s, dt);
        for k in k_on.saturating_sub(3)..k_on + 3000 {
            cases.push((fi, k));
        }
        for _ in 0..500 {
            cases.push((fi, rng.below(30_000)));
        }
    }
    let mut input = Vec::with_capacity(20 * cases.len());
    for &(fi, k) in &cases {
        input.extend(layout::encode_fault(&faults[fi], dt).unwrap());
        input.extend([k, 0, 0, 0]);
    }
    let out = run_parity(b.gpu(), &cfg, "severity_cases", &input, cases.len(), 1);
    let mut switches_differ = Vec::new();
    let mut worst_ramp = 0f64;
    for (c, &(fi, k)) in cases.iter().enumerate() {
        let f = &faults[fi];
        let want = f.severity(f64::from(k) * dt);
        let got = f64::from(f32::from_bits(out[c]));
        match f.profile {
            Profile::Incipient { .. } if want > 0.0 && want < 1.0 => {
                worst_ramp = worst_ramp.max((got - want).abs());
            }
            _ => {
                if got != want {
                    switches_differ
                        .push(format!("fault {fi} {f:?} step {k}: GPU {got} Rust {want}"));
                }
            }
        }
    }
    eprintln!(
        "{} severities; worst ramp difference {worst_ramp:e}",
        cases.len()
    );
    assert!(
        switches_differ.is_empty(),
        "{} on/off severities differ; first:\n{}",
        switches_differ.len(),
        switches_differ[..switches_differ.len().min(5)].join("\n")
    );
    assert!(worst_ramp < 1e-5, "ramp severity off by {worst_ramp}");
}

/// Runs `runs` runs of `spec` on both backends and compares the `runs.csv`
/// rows: the outcome class must agree on at least 99 % of the (run, policy)
/// rows, and the progress ratio within 1e-3 on at least 99 %.
/// How far the GPU's collision and lane margins may be from the CPU's in a
/// row of a long campaign [m].
const MARGIN_TOL_M: f64 = 0.01;

pub(crate) fn compare_with_the_cpu_backend(gpu: &GpuBackend, spec: &CampaignSpec, runs: u64) {
    let cfg = batch_config(spec);
    let draws: Vec<RunDraw> = (0..runs).map(|r| draw_run(spec, r)).collect();
    let lanes = lanes_of(spec, &draws);

    let t = std::time::Instant::now();
    let g = gpu.run_lanes(&cfg, &lanes).expect("GPU lanes");
    let gpu_s = t.elapsed().as_secs_f64();
    let stats = gpu.last_run();
    let t = std::time::Instant::now();
    let cpu = CpuBackend::new(None).unwrap();
    let c = cpu.run_lanes(&cfg, &lanes).expect("CPU lanes");
    let cpu_s = t.elapsed().as_secs_f64();
    let vehicle_steps =
        (lanes.len() as f64) * spec.params.platoon.vehicles as f64 * stats.steps as f64;
    eprintln!(
        "{}: {} lanes x {} steps x {} vehicles: GPU ({}) {gpu_s:.1} s = {:.3e} vehicle-steps/s \
         ({} dispatches, {:.1} s in dispatches = {:.3e} vehicle-steps/s, longest {:.3} s); \
         CPU ({}) {cpu_s:.1} s = {:.3e} vehicle-steps/s",
        spec.name,
        lanes.len(),
        stats.steps,
        spec.params.platoon.vehicles,
        gpu.adapter(),
        vehicle_steps / gpu_s,
        stats.dispatches,
        stats.dispatch_s,
        vehicle_steps / stats.dispatch_s,
        stats.longest_dispatch_s,
        cpu.adapter(),
        vehicle_steps / cpu_s,
    );

    let per_run = spec.policies.len() + 1;
    let mut rows = 0usize;
    let mut class_differs = Vec::new();
    let mut progress_off = Vec::new();
    let mut worst_progress = (0f64, String::new());
    let mut margin_off = Vec::new();
    let mut worst_margin = (0f64, String::new());
    let mut reference_worst = 0f64;
    for (r, d) in draws.iter().enumerate() {
        let lc = &c[r * per_run..(r + 1) * per_run];
        let lg = &g[r * per_run..(r + 1) * per_run];
        reference_worst =
            reference_worst.max((lc[0].leader_distance - lg[0].leader_distance).abs());
        for (p, &policy) in spec.policies.iter().enumerate() {
            rows += 1;
            let g = spec.params.geometry();
            let mc = run_metrics(d, policy, &lc[p + 1], &lc[0], &spec.criteria, &g);
            let mg = run_metrics(d, policy, &lg[p + 1], &lg[0], &spec.criteria, &g);
            let what = format!(
                "run {} {}: CPU {} {:.6} GPU {} {:.6} (faults {:?})",
                d.run,
                policy.name(),
                mc.outcome.name(),
                mc.progress_ratio,
                mg.outcome.name(),
                mg.progress_ratio,
                d.faults
            );
            if mc.outcome != mg.outcome {
                class_differs.push(what.clone());
            }
            let dp = (mc.progress_ratio - mg.progress_ratio).abs();
            if dp.is_nan() || dp > 1e-3 {
                progress_off.push(what.clone());
            }
            // the severity margins (m): differences of positions, which
            // the f32 kernel and the f64 CPU path compute apart
            // (and the largest spacing error, a difference of positions too)
            let dm = (mc.margins.collision_m - mg.margins.collision_m)
                .abs()
                .max((mc.margins.lane_m - mg.margins.lane_m).abs())
                .max((mc.string.max_spacing_error_m - mg.string.max_spacing_error_m).abs());
            if dm.is_nan() || dm > MARGIN_TOL_M {
                margin_off.push(what.clone());
            }
            if dm.is_nan() || dm > worst_margin.0 {
                worst_margin = (dm, what.clone());
            }
            if dp.is_nan() || dp > worst_progress.0 {
                worst_progress = (dp, what);
            }
        }
    }
    eprintln!(
        "{rows} rows: outcome class differs in {}, progress off by more than 1e-3 in {}; \
         worst progress difference {:e} ({}); fault-free reference distances within \
         {reference_worst:e} m",
        class_differs.len(),
        progress_off.len(),
        worst_progress.0,
        worst_progress.1
    );
    eprintln!(
        "margins off by more than {MARGIN_TOL_M} m in {} rows; worst {:e} m ({})",
        margin_off.len(),
        worst_margin.0,
        worst_margin.1
    );
    let allowed = rows / 100;
    assert!(
        margin_off.len() <= allowed,
        "a severity margin differs by more than {MARGIN_TOL_M} m in {} of {rows} rows (at \
         most {allowed}); worst {:e}:\n{}",
        margin_off.len(),
        worst_margin.0,
        margin_off.join("\n")
    );
    assert!(
        class_differs.len() <= allowed,
        "outcome class differs in {} of {rows} rows (at most {allowed} allowed):\n{}",
        class_differs.len(),
        class_differs.join("\n")
    );
    assert!(
        progress_off.len() <= allowed,
        "progress ratio differs by more than 1e-3 in {} of {rows} rows (at most {allowed}); \
         worst {:e}:\n{}",
        progress_off.len(),
        worst_progress.0,
        progress_off.join("\n")
    );
    assert!(
        reference_worst < 1e-3,
        "fault-free reference distances differ by {reference_worst} m"
    );
}

#[test]
fn coverage_campaign_agrees_with_the_cpu_backend() {
    let Some(gpu) = backend_or_skip("coverage_campaign_agrees_with_the_cpu_backend") else {
        return;
    };
    let mut spec = coverage();
    spec.runs = 256;
    compare_with_the_cpu_backend(&gpu, &spec, spec.runs);
}

#[test]
fn noisy_campaign_agrees_with_the_cpu_backend() {
    let Some(gpu) = backend_or_skip("noisy_campaign_agrees_with_the_cpu_backend") else {
        return;
    };
    // sensor noise drawn on the device (Philox) and on the host must give
    // the same detections
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns/noise.toml");
    let spec = CampaignSpec::load(&path).expect("campaigns/noise.toml");
    compare_with_the_cpu_backend(&gpu, &spec, 32);
}

#[test]
fn a_kernel_cut_short_is_an_error() {
    let Some(b) = backend_or_skip("a_kernel_cut_short_is_an_error") else {
        return;
    };
    if b.info().hardware {
        eprintln!("skipped: {} has no loop budget to exceed", b.adapter());
        return;
    }
    // one dispatch for the whole horizon, past the software adapter's loop
    // budget: the lanes stop early, which the backend must report
    let b = b.with_options(GpuOptions {
        steps_per_dispatch: Some(20_000),
        loop_budget: Some(u64::MAX),
        ..Default::default()
    });
    let mut spec = coverage();
    spec.duration = 20.0;
    let cfg = batch_config(&spec);
    let draws: Vec<RunDraw> = (0..2).map(|r| draw_run(&spec, r)).collect();
    let err = b.run_lanes(&cfg, &lanes_of(&spec, &draws)).unwrap_err();
    assert!(err.to_string().contains("cut the kernel short"), "{err}");
}

#[test]
fn the_loop_bound_holds_on_a_software_adapter() {
    // one dispatch past the loop budget: where the lanes stop measures the
    // loop iterations a step really takes, which the bound must cover
    let Some(b) = backend_or_skip("the_loop_bound_holds_on_a_software_adapter") else {
        return;
    };
    if b.info().hardware {
        eprintln!("skipped: {} has no loop budget", b.adapter());
        return;
    }
    let b = b.with_options(GpuOptions {
        steps_per_dispatch: Some(20_000),
        loop_budget: Some(u64::MAX),
        ..Default::default()
    });
    let mut spec = coverage();
    spec.duration = 20.0;
    spec.noise.current_std_a = 0.05;
    spec.noise.speed_std_rad_s = 0.002;
    let cfg = batch_config(&spec);
    let draws: Vec<RunDraw> = (0..2).map(|r| draw_run(&spec, r)).collect();
    let faults = draws.iter().map(|d| d.faults.len()).max().unwrap();
    let err = b
        .run_lanes(&cfg, &lanes_of(&spec, &draws))
        .unwrap_err()
        .to_string();
    let reached: u64 = err
        .split("stopped at step ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|r| r.parse().ok())
        .unwrap_or_else(|| panic!("{err}"));
    let measured = layout_budget() as f64 / reached as f64;
    let bound = platoon::engine::gpu_backend::loop_iterations_per_step(
        spec.params.platoon.vehicles,
        faults,
        true,
        0,
    );
    eprintln!("stopped at step {reached}: {measured:.1} loop iterations a step, bound {bound}");
    assert!(bound as f64 >= measured, "{bound} < {measured}: {err}");
}

fn layout_budget() -> u64 {
    platoon::engine::gpu_backend::SOFTWARE_LOOP_BUDGET
}

#[test]
fn short_horizons_agree_with_the_cpu_backend() {
    let Some(gpu) = backend_or_skip("short_horizons_agree_with_the_cpu_backend") else {
        return;
    };
    short_horizons_agree(&gpu);
}

/// Horizons of no step, part of a diagnosis window, one sample and a few:
/// `gpu` gives the CPU backend's metrics, bit for bit (the leader distance
/// within 1e-9 m, the collision margin, `f32` on the GPU and `f64` on the
/// CPU, within 1e-5 m).
pub(crate) fn short_horizons_agree(gpu: &GpuBackend) {
    let mut spec = coverage();
    if let Some(f) = spec.faults.as_mut() {
        f.onset_s = (0.0, 0.004);
    }
    let draws: Vec<RunDraw> = (0..4).map(|r| draw_run(&spec, r)).collect();
    let cpu = CpuBackend::new(Some(1)).unwrap();
    // no step, part of a diagnosis window, one sample, a few
    for duration in [0.0, 0.004, 0.01, 0.05] {
        spec.duration = duration;
        let cfg = batch_config(&spec);
        let lanes = lanes_of(&spec, &draws);
        let g = gpu.run_lanes(&cfg, &lanes).expect("GPU lanes");
        let c = cpu.run_lanes(&cfg, &lanes).unwrap();
        for (i, (a, b)) in c.iter().zip(&g).enumerate() {
            let what = format!("{duration} s, lane {i}:\nCPU {a:?}\nGPU {b:?}");
            assert_short_horizon_agrees(a, b, &what);
        }
    }
}

#[test]
fn chunk_size_and_dispatch_length_do_not_change_the_metrics() {
    // nor does the workgroup size; and dispatches are timed where they can be
    let Some(base) = backend_or_skip("chunk_size_and_dispatch_length_do_not_change_the_metrics")
    else {
        return;
    };
    // a short noisy campaign with faults early enough to matter
    let mut spec = coverage();
    spec.duration = 8.0;
    spec.noise.current_std_a = 0.05;
    spec.noise.speed_std_rad_s = 0.002;
    if let Some(f) = spec.faults.as_mut() {
        f.onset_s = (0.5, 6.0);
    }
    let cfg = batch_config(&spec);
    let draws: Vec<RunDraw> = (0..20).map(|r| draw_run(&spec, r)).collect();
    let lanes = lanes_of(&spec, &draws);
    drop(base);
    let run = |options: GpuOptions| -> Vec<String> {
        let b = GpuBackend::new(false)
            .expect("a second device")
            .with_options(options);
        let m = b.run_lanes(&cfg, &lanes).expect("GPU lanes");
        let st = b.last_run();
        eprintln!("{options:?}: {st:?}");
        if b.gpu().has_timestamps() {
            // device time is part of the wall time (10 %: clock domains)
            let k = st.kernel_s.expect("timed dispatches");
            assert!(k > 0.0 && k <= 1.1 * st.total_s, "{st:?}");
        }
        m.iter().map(bits).collect()
    };
    // dispatch lengths below a software adapter's loop-budget cap (~70
    // steps here), so that they differ there too
    let whole = run(GpuOptions::default());
    let small = run(GpuOptions {
        chunk_lanes: Some(7),
        steps_per_dispatch: Some(29),
        ..Default::default()
    });
    let odd = run(GpuOptions {
        chunk_lanes: Some(64),
        steps_per_dispatch: Some(13),
        workgroup_size: 32,
        ..Default::default()
    });
    for (i, lane) in lanes.iter().enumerate() {
        assert_eq!(
            whole[i], small[i],
            "lane {i} (run {}, {:?}): chunks of 7 lanes, 29 steps a dispatch differ",
            lane.draw.run, lane.policy
        );
        assert_eq!(
            whole[i], odd[i],
            "lane {i} (run {}, {:?}): chunks of 64 lanes, 13 steps a dispatch, workgroups of 32 differ",
            lane.draw.run, lane.policy
        );
    }
    // and the lanes are not all alike (the comparison can fail)
    assert!(whole.iter().any(|m| m != &whole[0]));
}
