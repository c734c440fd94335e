//! The physical invariants of every sample (docs/model.md, "Physical invariants"),
//! over random long campaigns: spread, sensor noise, one to three faults per
//! platoon on any vehicle, a lead profile that slows down and speeds up,
//! every policy, lane keeping off and on, horizons of 300 and 600 s. The
//! scalar path is checked at every diagnosis sample; the SIMD kernel must
//! give the scalar metrics bit for bit; the WGSL kernel (when an adapter is
//! there: lavapipe under CI) must keep the invariants of the metrics.

use crate::common::*;

use platoon::campaign::runner::batch_config;
use platoon::campaign::sampling::draw_run;
use platoon::campaign::CampaignSpec;
use platoon::engine::cpu::{lane_metrics, run_lane};
use platoon::engine::simd::{run_batch, SimdLevel};
use platoon::engine::{Lane, LaneMetrics, RunDraw};
use platoon::mission::{StringMetrics, VehicleString};
use platoon::model::platoon::LateralControl;
use platoon::model::traffic::Traffic;
use platoon::sim::PlatoonSim;

/// Slowest longitudinal speed `vx` a vehicle may have [m/s]: no vehicle
/// drives backwards unless its command does (the lead profiles here never
/// go below 0 V); what a braking vehicle overshoots past standstill within
/// one step is far below it.
const REVERSE_TOL: f64 = 0.05;

/// tests/data/invariants.toml with `runs` runs from `seed` over `duration`
/// seconds, lane keeping on or off.
fn campaign(runs: u64, seed: u64, duration: f64, lateral: bool) -> CampaignSpec {
    let mut spec = load("tests/data/invariants.toml");
    spec.runs = runs;
    spec.seed = seed;
    spec.duration = duration;
    spec.lateral = lateral.then(LateralControl::default);
    spec
}

/// Steps lane `lane` on the scalar `f32` path and checks every diagnosis
/// sample; returns its metrics and what it saw (for the non-vacuity checks).
fn scalar_lane(spec: &CampaignSpec, lane: &Lane, seen: &mut Seen) -> LaneMetrics {
    let cfg = batch_config(spec);
    let range = spec.params.platoon.range;
    let width = spec.params.vehicle.width;
    let mut sim = PlatoonSim::<f32>::with_lane(&cfg.template, cfg.lane_inputs(lane));
    let n = sim.vehicles();
    let what = |sim: &PlatoonSim<f32>| {
        format!(
            "run {} policy {:?} at t = {:.2} s",
            lane.draw.run,
            lane.policy,
            sim.time()
        )
    };
    // the string monitors recomputed here, in f64 from the sampled state
    let length = spec.params.vehicle.length;
    let mut watch = vec![VehicleString::default(); n];
    for _ in 0..cfg.template.total_steps() {
        sim.step();
        if sim.diverged() {
            break;
        }
        if !sim.is_diagnosis_sample() {
            continue;
        }
        if sim.time() >= spec.string_from {
            for (v, w) in watch.iter_mut().enumerate() {
                if !sim.in_platoon(v) {
                    continue;
                }
                let xd = sim.xdot(v);
                w.min_speed = w.min_speed.min(xd);
                w.max_speed = w.max_speed.max(xd);
                if let Some(p) = sim.predecessor(v) {
                    let gap = sim.x(p) - sim.x(v);
                    w.peak_error = w.peak_error.max((gap - spec.params.platoon.s_ref).abs());
                    let closing = xd - sim.xdot(p);
                    if closing > 0.0 {
                        w.min_ttc = w.min_ttc.min((gap - length).max(0.0) / closing);
                    }
                }
            }
        }
        let mut all_forward = true;
        for v in 0..n {
            // nobody drives backwards (along its own heading: a vehicle that
            // curved off the road may well head back along the road)
            let vx = sim.body(v).0;
            assert!(
                vx >= -REVERSE_TOL,
                "{}: vehicle {} at {vx} m/s",
                what(&sim),
                v + 1
            );
            seen.min_speed = seen.min_speed.min(vx);
            all_forward &= sim.xdot(v) >= 0.0;
            // a follower follows a vehicle ahead of it that its range sensor
            // sees: a member in the lane, or one in its path
            if let Some(p) = sim.predecessor(v) {
                let gap = sim.x(p) - sim.x(v);
                assert!(
                    gap > 0.0 && gap <= range * (1.0 + 1e-6),
                    "{}: vehicle {} follows {} at gap {gap}",
                    what(&sim),
                    v + 1,
                    p + 1
                );
                let member = sim.in_platoon(p) && sim.in_lane(p) && sim.in_lane(v);
                let in_path = (sim.y(p) - sim.y(v)).abs() < width * (1.0 + 1e-6);
                assert!(
                    member || in_path,
                    "{}: {} follows {}",
                    what(&sim),
                    v + 1,
                    p + 1
                );
                if !member {
                    seen.obstacle_followed = true;
                }
                if p > v {
                    seen.follows_one_behind_in_order = true;
                }
            } else if sim.in_platoon(v) && Some(v) != sim.leader() {
                seen.follower_on_profile = true;
            }
            if !sim.in_platoon(v) {
                seen.removed = true;
            }
        }
        // the traffic over the members in the lane is never negative
        let t = Traffic::from_members(
            (0..n)
                .filter(|&v| sim.in_platoon(v) && sim.in_lane(v))
                .map(|v| (sim.x(v), sim.xdot(v))),
        );
        if let Some(d) = t.density {
            assert!(d > 0.0, "{}: density {d}", what(&sim));
        }
        if let (Some(q), true) = (t.flow, all_forward) {
            assert!(q >= 0.0, "{}: flow {q}", what(&sim));
        }
    }
    let m = lane_metrics(&sim);
    if !m.diverged {
        // what the kernel's string monitors saw is what was there, within
        // the f32 gap's rounding against the f64 positions
        for (v, (a, b)) in m.string.iter().zip(&watch).enumerate() {
            let near = |x: f64, y: f64, tol: f64| x == y || (x - y).abs() <= tol * (1.0 + y.abs());
            let w = format!("{} vehicle {}: kernel {a:?}, here {b:?}", what(&sim), v + 1);
            assert!(near(a.peak_error, b.peak_error, 1e-4), "{w}");
            assert!(near(a.min_speed, b.min_speed, 1e-9), "{w}");
            assert!(near(a.max_speed, b.max_speed, 1e-9), "{w}");
            // a time to collision from a gap of centimetres may move a lot
            // with a rounding of the gap: compared where it is not tiny
            if b.min_ttc > 0.1 || a.min_ttc > 0.1 {
                assert!(near(a.min_ttc, b.min_ttc, 1e-2), "{w}");
            }
        }
        seen.string_followers += watch.iter().filter(|w| w.peak_error > 0.0).count();
        seen.closing += watch.iter().filter(|w| w.min_ttc.is_finite()).count();
    }
    m
}

#[derive(Default, Debug)]
struct Seen {
    min_speed: f64,
    obstacle_followed: bool,
    follows_one_behind_in_order: bool,
    follower_on_profile: bool,
    removed: bool,
    /// Lanes that collided, and that left the lane (the margins' checks
    /// are not vacuous).
    collisions: usize,
    departures: usize,
    /// Vehicles with a spacing error, and that closed in on the vehicle
    /// they followed (the string checks are not vacuous).
    string_followers: usize,
    closing: usize,
}

/// The invariants of a lane's metrics, whichever path computed them.
/// `boundary`: how far from 0 a lane margin may be on the wrong side of
/// the departure flag (0 on the CPU, which computes both from the same
/// `f64`; the GPU flags a departure in `f32`).
fn check_metrics(m: &LaneMetrics, spec: &CampaignSpec, boundary: f64, what: &str) {
    if m.diverged {
        return;
    }
    let range = spec.params.platoon.range;
    // the severity margins say what the failure flags say: a collision
    // exactly when two footprints came to a separation of 0 or less, a
    // lane departure exactly when the lane margin went below 0
    assert!(m.min_separation.is_finite(), "{what}: {}", m.min_separation);
    assert_eq!(
        m.collision,
        m.min_separation <= 0.0,
        "{what}: separation {}",
        m.min_separation
    );
    let lane_margin = spec.params.geometry().lane_margin(m.max_abs_y);
    assert!(
        m.lane_departure == (lane_margin < 0.0) || lane_margin.abs() <= boundary,
        "{what}: departure {} with lane margin {lane_margin}",
        m.lane_departure
    );
    // a gap is only ever taken to a vehicle ahead, within range
    assert!(
        m.min_gap > 0.0 && (m.min_gap <= range * (1.0 + 1e-6) || m.min_gap.is_infinite()),
        "{what}: min gap {}",
        m.min_gap
    );
    assert!(m.max_abs_y.is_finite(), "{what}: {}", m.max_abs_y);
    // (the leader's distance may be negative: a platoon with wheels freed on
    // one side drives in circles, forwards all the while)
    assert!(
        m.leader_distance.is_finite(),
        "{what}: {}",
        m.leader_distance
    );
    assert_eq!(m.collision, m.collision_t.is_finite(), "{what}");
    assert_eq!(m.lane_departure, m.departure_t.is_finite(), "{what}");
    // the string figures are what they say
    assert_eq!(m.string.len(), spec.params.platoon.vehicles, "{what}");
    let f = StringMetrics::of(&m.string);
    for w in &m.string {
        assert!(
            w.peak_error >= 0.0 && w.peak_error <= f.max_spacing_error_m,
            "{what}: {w:?}"
        );
        assert!(w.min_ttc >= 0.0, "{what}: {w:?}");
        assert!(
            w.min_speed.is_infinite() || w.min_speed <= w.max_speed,
            "{what}: {w:?}"
        );
    }
    assert!(f.max_spacing_error_m.is_finite(), "{what}: {f:?}");
    assert!(
        f.amplification.is_nan() || f.amplification >= 0.0,
        "{what}: {f:?}"
    );
    for x in [f.undershoot_m_s, f.overshoot_m_s] {
        assert!(x.is_nan() || x >= 0.0, "{what}: {f:?}");
    }
}

fn simd_level() -> SimdLevel {
    [SimdLevel::Avx512, SimdLevel::Avx2, SimdLevel::Baseline]
        .into_iter()
        .find(|l| l.available())
        .unwrap()
}

/// Every lane of `spec` on the scalar path (checked at every sample) and on
/// the SIMD kernel (the same bits).
fn scalar_and_simd(spec: &CampaignSpec, seen: &mut Seen) -> usize {
    let cfg = batch_config(spec);
    let draws: Vec<RunDraw> = (0..spec.runs).map(|r| draw_run(spec, r)).collect();
    let lanes = lanes_of(spec, &draws);
    let scalar: Vec<LaneMetrics> = lanes.iter().map(|l| scalar_lane(spec, l, seen)).collect();
    for (l, m) in lanes.iter().zip(&scalar) {
        check_metrics(
            m,
            spec,
            0.0,
            &format!("scalar run {} {:?}", l.draw.run, l.policy),
        );
        // the batch path's scalar lane is this one
        assert_eq!(bits(m), bits(&run_lane(&cfg, l)));
    }
    let level = simd_level();
    let simd: Vec<LaneMetrics> = lanes
        .chunks(level.lanes())
        .flat_map(|g| run_batch(&cfg, g, level))
        .collect();
    for (i, (a, b)) in scalar.iter().zip(&simd).enumerate() {
        assert_eq!(bits(a), bits(b), "lane {i}, {}", level.name());
    }
    seen.collisions += scalar.iter().filter(|m| m.collision).count();
    seen.departures += scalar.iter().filter(|m| m.lane_departure).count();
    scalar.iter().filter(|m| m.collision).count()
}

#[test]
fn every_sample_is_physical_over_300_s_without_lane_keeping() {
    let mut seen = Seen::default();
    scalar_and_simd(&campaign(6, 11, 300.0, false), &mut seen);
    assert!(seen.removed, "no vehicle was removed: {seen:?}");
    assert!(
        seen.string_followers > 0 && seen.closing > 0,
        "the string monitors saw nothing: {seen:?}"
    );
    eprintln!("{seen:?}");
}

#[test]
fn every_sample_is_physical_over_300_s_with_lane_keeping() {
    let mut seen = Seen::default();
    scalar_and_simd(&campaign(6, 12, 300.0, true), &mut seen);
    assert!(seen.removed, "no vehicle was removed: {seen:?}");
    eprintln!("{seen:?}");
}

#[test]
fn every_sample_is_physical_over_600_s() {
    let mut seen = Seen::default();
    scalar_and_simd(&campaign(3, 13, 600.0, false), &mut seen);
    eprintln!(
        "slowest vx {:.4} m/s; followed a vehicle out of the platoon or the lane: {}; \
         followed one behind it in platoon order: {}",
        seen.min_speed, seen.obstacle_followed, seen.follows_one_behind_in_order
    );
}

#[test]
fn the_wgsl_kernel_keeps_the_invariants() {
    use platoon::engine::gpu_backend::GpuBackend;
    use platoon::engine::Backend;
    let spec = campaign(4, 14, 300.0, false);
    let Some(gpu) = adapter_or_skip("invariants", || GpuBackend::new(false)) else {
        return;
    };
    let cfg = batch_config(&spec);
    let draws: Vec<RunDraw> = (0..spec.runs).map(|r| draw_run(&spec, r)).collect();
    let lanes = lanes_of(&spec, &draws);
    let metrics = gpu.run_lanes(&cfg, &lanes).unwrap();
    for (l, m) in lanes.iter().zip(&metrics) {
        check_metrics(
            m,
            &spec,
            1e-6,
            &format!("wgsl run {} {:?}", l.draw.run, l.policy),
        );
    }
}
