//! The SIMD CPU kernel against the scalar `PlatoonSim<f32>` it restates:
//! every lane's metrics must be bit-identical, at every instruction-set level
//! this CPU has, over the shipped campaigns' draws (all fault components and
//! profiles, sensor noise, every policy, the fault-free reference lanes),
//! padded batches and a diverging run.

use crate::common::*;

use platoon::campaign::runner::batch_config;
use platoon::campaign::sampling::draw_run;
use platoon::engine::cpu::{run_lane, CpuBackend, CpuKernel};
use platoon::engine::simd::{run_batch, SimdLevel};
use platoon::engine::{Backend, RunDraw};

fn levels() -> Vec<SimdLevel> {
    [SimdLevel::Avx512, SimdLevel::Avx2, SimdLevel::Baseline]
        .into_iter()
        .filter(|l| l.available())
        .collect()
}

/// Runs `runs` runs of `spec` (horizon `duration`) on the scalar model and on
/// the SIMD kernel at every level; every lane must agree bit for bit.
fn compare(spec_path: &str, runs: u64, duration: f64) -> usize {
    let mut spec = load(spec_path);
    spec.duration = duration;
    let cfg = batch_config(&spec);
    let draws: Vec<RunDraw> = (0..runs).map(|r| draw_run(&spec, r)).collect();
    let lanes = lanes_of(&spec, &draws);
    let scalar: Vec<String> = lanes.iter().map(|l| bits(&run_lane(&cfg, l))).collect();
    let mut events = 0;
    for level in levels() {
        let simd: Vec<String> = lanes
            .chunks(level.lanes())
            .flat_map(|g| run_batch(&cfg, g, level))
            .map(|m| {
                events += (m.cases != 0) as usize;
                bits(&m)
            })
            .collect();
        assert_eq!(simd.len(), scalar.len());
        for (i, (a, b)) in scalar.iter().zip(&simd).enumerate() {
            assert_eq!(
                a,
                b,
                "{spec_path}, {}, lane {i} (run {}, policy {:?})",
                level.name(),
                lanes[i].draw.run,
                lanes[i].policy
            );
        }
    }
    events
}

#[test]
fn coverage_campaign_is_bit_identical() {
    // 48 runs x 3 lanes: every component and profile; 10 s reaches the
    // onsets between 2 and 10 s, their detection and reconfiguration
    let events = compare("campaigns/coverage.toml", 48, 10.0);
    assert!(
        events > 0,
        "no reconfiguration happened: the test would be vacuous"
    );
}

#[test]
fn noisy_policies_are_bit_identical() {
    // sensor noise from each lane's own Philox stream, four policies,
    // an odd number of lanes (a padded last batch)
    compare("campaigns/noise.toml", 7, 4.0);
    compare("campaigns/policies.toml", 5, 12.0);
}

#[test]
fn a_diverging_run_stops_where_the_scalar_one_does() {
    compare("tests/data/diverge.toml", 3, 5.0);
    let mut spec = load("tests/data/diverge.toml");
    spec.duration = 5.0;
    let cfg = batch_config(&spec);
    let draws: Vec<RunDraw> = (0..3).map(|r| draw_run(&spec, r)).collect();
    let lanes = lanes_of(&spec, &draws);
    let level = SimdLevel::Baseline;
    let m = run_batch(&cfg, &lanes[..lanes.len().min(level.lanes())], level);
    assert!(
        m.iter().any(|m| m.diverged),
        "tests/data/diverge.toml must diverge"
    );
}

#[test]
fn the_backend_uses_the_kernel_it_names() {
    let spec = load("campaigns/quick.toml");
    let mut spec = spec;
    spec.duration = 1.0;
    let cfg = batch_config(&spec);
    let draws: Vec<RunDraw> = (0..20).map(|r| draw_run(&spec, r)).collect();
    let lanes = lanes_of(&spec, &draws);
    let a = CpuBackend::with_kernel(Some(2), CpuKernel::Scalar).unwrap();
    let b = CpuBackend::new(Some(2)).unwrap();
    assert!(b.adapter().contains("simd"), "{}", b.adapter());
    let ra: Vec<String> = a
        .run_lanes(&cfg, &lanes)
        .unwrap()
        .iter()
        .map(bits)
        .collect();
    let rb: Vec<String> = b
        .run_lanes(&cfg, &lanes)
        .unwrap()
        .iter()
        .map(bits)
        .collect();
    assert_eq!(ra, rb);
    assert!(CpuKernel::parse("avx9").is_err());
    assert_eq!(CpuKernel::parse("scalar"), Ok(CpuKernel::Scalar));
}
