//! The GPU kernel's two mappings (`--gpu-mapping lane|vehicle`): one
//! invocation per lane (`run_lanes`) and one per vehicle with the platoon in
//! a workgroup (`run_vehicles`). Both against the CPU backend (bit for bit
//! on short horizons, as `gpu_parity` does for the lane mapping; the
//! campaign comparison of `gpu_parity` on a noisy campaign), and against
//! each other bit for bit over workgroups that hold one, several or a part
//! of a platoon's lanes, chunk tails and dispatch lengths.
//!
//! Tests that need an adapter fail when `CI` is set and pass with a notice
//! when it is not (`common::adapter_or_skip`).
#![cfg(feature = "gpu")]

use std::path::Path;

use platoon::campaign::runner::batch_config;
use platoon::campaign::sampling::draw_run;
use platoon::campaign::CampaignSpec;
use platoon::engine::gpu_backend::{GpuBackend, GpuMapping, GpuOptions};
use platoon::engine::{Backend, RunDraw};
use platoon::model::platoon::LateralControl;

use crate::common::{self, *};
use crate::gpu_parity::{compare_with_the_cpu_backend, coverage};

fn backend_or_skip(test: &str, options: GpuOptions) -> Option<GpuBackend> {
    let b = common::adapter_or_skip(test, || GpuBackend::new(false))?;
    eprintln!("{test}: adapter {}", b.adapter());
    Some(b.with_options(options))
}

fn vehicle() -> GpuOptions {
    GpuOptions {
        mapping: GpuMapping::Vehicle,
        ..GpuOptions::default()
    }
}

#[test]
fn the_vehicle_mapping_agrees_with_the_cpu_on_short_horizons() {
    let Some(gpu) = backend_or_skip(
        "the_vehicle_mapping_agrees_with_the_cpu_on_short_horizons",
        vehicle(),
    ) else {
        return;
    };
    crate::gpu_parity::short_horizons_agree(&gpu);
}

#[test]
fn the_vehicle_mapping_agrees_with_the_cpu_on_a_noisy_campaign() {
    let Some(gpu) = backend_or_skip(
        "the_vehicle_mapping_agrees_with_the_cpu_on_a_noisy_campaign",
        vehicle(),
    ) else {
        return;
    };
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns/noise.toml");
    let spec = CampaignSpec::load(&path).expect("campaigns/noise.toml");
    compare_with_the_cpu_backend(&gpu, &spec, 16);
}

#[test]
fn both_mappings_give_the_same_bits() {
    let Some(base) = backend_or_skip("both_mappings_give_the_same_bits", GpuOptions::default())
    else {
        return;
    };
    drop(base);
    // noise, faults early enough to be declared and acted on, a removal
    // policy among them: every per-vehicle path and the mission monitors
    let mut spec = coverage();
    spec.duration = 6.0;
    spec.noise.current_std_a = 0.05;
    spec.noise.speed_std_rad_s = 0.002;
    if let Some(f) = spec.faults.as_mut() {
        f.onset_s = (0.3, 4.0);
    }
    let cfg = batch_config(&spec);
    let draws: Vec<RunDraw> = (0..9).map(|r| draw_run(&spec, r)).collect();
    let lanes = lanes_of(&spec, &draws);
    let n = spec.params.platoon.vehicles;
    let run_metrics = |options: GpuOptions| {
        let b = GpuBackend::new(false)
            .expect("a device")
            .with_options(options);
        let m = b.run_lanes(&cfg, &lanes).expect("GPU lanes");
        eprintln!("{options:?}: {:?}", b.last_run());
        m
    };
    let run =
        |options: GpuOptions| -> Vec<String> { run_metrics(options).iter().map(bits).collect() };
    let metrics = run_metrics(GpuOptions::default());
    // the comparison covers declarations, freed wheels and removed vehicles
    let declared = metrics
        .iter()
        .filter(|m| m.declared_t.iter().flatten().any(|t| t.is_finite()))
        .count();
    let freed: u32 = metrics.iter().map(|m| m.wheels_freed).sum();
    let removed: u32 = metrics.iter().map(|m| m.vehicles_removed).sum();
    eprintln!(
        "{declared} lanes with a declaration, {freed} wheels freed, {removed} vehicles removed"
    );
    assert!(declared > 0 && freed > 0 && removed > 0);
    let lane: Vec<String> = metrics.iter().map(bits).collect();
    // one platoon per workgroup, several with a chunk tail past the lanes
    // (7 lanes in workgroups of 2 or 3 platoons), a workgroup size that is
    // no multiple of the platoon, one smaller than the platoon; dispatches
    // of a few steps (not a multiple of the diagnosis period) and of many
    for (wg, chunk, steps) in [
        (n as u32, None, None),
        (2 * n as u32 + 1, Some(7), Some(7)),
        (3 * n as u32, Some(7), None),
        (1, None, Some(23)),
    ] {
        let got = run(GpuOptions {
            mapping: GpuMapping::Vehicle,
            workgroup_size: wg,
            chunk_lanes: chunk,
            steps_per_dispatch: steps,
            ..GpuOptions::default()
        });
        for (i, (a, b)) in lane.iter().zip(&got).enumerate() {
            assert_eq!(
                a, b,
                "lane {i}, workgroup {wg}, chunk {chunk:?}, steps {steps:?}"
            );
        }
    }
}

#[test]
fn both_mappings_give_the_same_bits_with_and_without_lane_keeping() {
    // the policies campaign: removed vehicles steer out of the lane, open
    // loop vehicles leave it, lane keeping steers every step; the followers'
    // in-lane predecessors and the departure monitor change with it
    let Some(base) = backend_or_skip(
        "both_mappings_give_the_same_bits_with_and_without_lane_keeping",
        GpuOptions::default(),
    ) else {
        return;
    };
    let vehicle = GpuBackend::new(false)
        .expect("a device")
        .with_options(vehicle());
    let mut departures = 0;
    for lateral in [false, true] {
        let mut spec = load("campaigns/policies.toml");
        spec.duration = 12.0;
        spec.lateral = lateral.then(LateralControl::default);
        let cfg = batch_config(&spec);
        let draws: Vec<RunDraw> = (0..6).map(|r| draw_run(&spec, r)).collect();
        let lanes = lanes_of(&spec, &draws);
        let a = base.run_lanes(&cfg, &lanes).expect("lane mapping");
        let b = vehicle.run_lanes(&cfg, &lanes).expect("vehicle mapping");
        departures += a.iter().filter(|m| m.lane_departure).count();
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            assert_eq!(bits(x), bits(y), "lateral {lateral}, lane {i}");
        }
    }
    assert!(departures > 0, "no lane departure to compare");
}

#[test]
fn a_vehicle_workgroup_past_the_limits_is_refused() {
    let Some(b) = backend_or_skip(
        "a_vehicle_workgroup_past_the_limits_is_refused",
        GpuOptions {
            mapping: GpuMapping::Vehicle,
            workgroup_size: 1024,
            ..GpuOptions::default()
        },
    ) else {
        return;
    };
    let spec = coverage();
    let limit = b.gpu().limits().max_compute_workgroup_storage_size;
    if u64::from(limit) >= 1024 * platoon::engine::gpu_backend::WORKGROUP_BYTES_PER_VEHICLE {
        eprintln!(
            "skipped: {} has {limit} bytes of workgroup memory",
            b.adapter()
        );
        return;
    }
    let cfg = batch_config(&spec);
    let draws: Vec<RunDraw> = (0..1).map(|r| draw_run(&spec, r)).collect();
    let err = b
        .run_lanes(&cfg, &lanes_of(&spec, &draws))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("workgroup memory") && err.contains("--workgroup-size"),
        "{err}"
    );
}

#[test]
fn the_mapping_flag_takes_lane_or_vehicle() {
    // a bad value is a usage error (exit 2) naming the flag, on both commands
    for args in [
        vec![
            "campaign",
            "run",
            "campaigns/quick.toml",
            "--gpu-mapping",
            "warp",
        ],
        vec!["bench", "--backend", "gpu", "--gpu-mapping", "lane,warp"],
        vec!["bench", "--gpu-mapping", ""],
    ] {
        let out = platoon(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("--gpu-mapping"), "{args:?}: {err}");
    }
    let help = platoon(&["bench", "--help"]);
    let text = String::from_utf8_lossy(&help.stdout);
    assert!(
        text.contains("--gpu-mapping") && text.contains("vehicle"),
        "{text}"
    );
}
