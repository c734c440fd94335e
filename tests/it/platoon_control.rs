//! The platoon's control logic off the defaults (issue 14, items 3, 4, 6):
//! followers track what their range sensor sees (a member ahead in the
//! lane, or a vehicle in their path), the feed-forward is the predecessor's
//! effective drive, and the optional lane keeping.

use crate::common::*;
use platoon::engine::cpu::run_lane;
use platoon::engine::simd::{run_batch, SimdLevel};
use platoon::engine::{Lane, LaneMetrics, RunDraw};
use platoon::faults::Component;
use platoon::model::platoon::LateralControl;
use platoon::reconfig::{Policy, ReconfigurationPolicy};
use platoon::sim::{run_scenario, PlatoonSim, ScenarioName, ScenarioResult, ScenarioSpec};
use std::path::Path;

fn scenario(name: ScenarioName, lateral: bool) -> ScenarioResult {
    let mut s = ScenarioSpec::seed(name);
    if lateral {
        s.run.lateral = Some(LateralControl::default());
    }
    run_scenario::<f64>(&s).expect("scenario runs")
}

fn with_faults(
    faults: Vec<platoon::faults::Fault>,
    policy: Policy,
    duration: f64,
) -> ScenarioResult {
    let mut s = ScenarioSpec::seed(ScenarioName::Reconfigured);
    s.run.faults = faults;
    s.run.policy = policy;
    s.run.duration = duration;
    run_scenario::<f64>(&s).expect("scenario runs")
}

/// Row by row, for every vehicle: `in_lane` is the some-of-the-footprint-
/// on-the-lane test on `Y`, `predecessor` is what its range sensor sees
/// (docs/model.md, "The platoon": the nearest vehicle ahead within `range`
/// that is, as itself, a member in the lane, or is in its path; 0: none),
/// `gap{v}` is the gap to it, and the traffic values are those of the
/// members in the lane, along the road.
fn check_the_relations(r: &ScenarioResult) {
    let p = &r.spec.run.params;
    let (hw, hlw) = (0.5 * p.vehicle.width, 0.5 * p.platoon.lane_width);
    let (range, width) = (p.platoon.range, p.vehicle.width);
    let n = p.platoon.vehicles;
    let col = |q: &str| column(r, q);
    let (xs, ys, lane, member, pred): (Vec<_>, Vec<_>, Vec<_>, Vec<_>, Vec<_>) = (
        (1..=n).map(|v| col(&format!("veh{v}.X"))).collect(),
        (1..=n).map(|v| col(&format!("veh{v}.Y"))).collect(),
        (1..=n).map(|v| col(&format!("veh{v}.in_lane"))).collect(),
        (1..=n)
            .map(|v| col(&format!("veh{v}.in_platoon")))
            .collect(),
        (1..=n)
            .map(|v| col(&format!("veh{v}.predecessor")))
            .collect(),
    );
    let gaps: Vec<Vec<f64>> = (1..n).map(|v| col(&format!("gap{v}"))).collect();
    let density = col("traffic.density");
    for k in 0..xs[0].len() {
        let in_lane: Vec<bool> = (0..n).map(|v| ys[v][k].abs() - hw < hlw).collect();
        let on: Vec<bool> = (0..n).map(|v| member[v][k] == 1.0 && in_lane[v]).collect();
        let mut on_road = Vec::new();
        for v in 0..n {
            assert_eq!(
                lane[v][k],
                in_lane[v] as u8 as f64,
                "row {k}, vehicle {}",
                v + 1
            );
            if member[v][k] == 0.0 {
                assert!(pred[v][k].is_nan(), "row {k}: removed vehicle {}", v + 1);
                continue;
            }
            let mut expect: Option<(usize, f64)> = None;
            for u in (0..n).filter(|&u| u != v) {
                let g = xs[u][k] - xs[v][k];
                let seen = g > 0.0
                    && g <= range
                    && ((on[u] && on[v]) || (ys[u][k] - ys[v][k]).abs() < width);
                if seen && expect.is_none_or(|(_, best)| g < best) {
                    expect = Some((u, g));
                }
            }
            let want = expect.map_or(0.0, |(u, _)| (u + 1) as f64);
            assert_eq!(pred[v][k], want, "row {k}, predecessor of {}", v + 1);
            if v > 0 {
                let g = gaps[v - 1][k];
                match expect {
                    Some((u, _)) => assert_eq!(g, xs[u][k] - xs[v][k], "row {k}, gap{v}"),
                    None => assert!(g.is_nan(), "row {k}: gap{v} {g} without predecessor"),
                }
            }
            if in_lane[v] {
                on_road.push(xs[v][k]);
            }
        }
        if on_road.len() >= 2 {
            let (lo, hi) = on_road
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                    (a.min(x), b.max(x))
                });
            let want = 1000.0 * (on_road.len() - 1) as f64 / (hi - lo);
            assert!(
                (density[k] - want).abs() <= 1e-9 * want.abs(),
                "row {k}: density {} for {want}",
                density[k]
            );
        } else {
            assert!(density[k].is_nan(), "row {k}: density of one vehicle");
        }
    }
}

#[test]
fn faulty_the_followers_lose_the_departed_leader_and_keep_their_lane() {
    let r = scenario(ScenarioName::Faulty, false);
    check_the_relations(&r);
    let t = column(&r, "t");
    let lane1 = column(&r, "veh1.in_lane");
    let k_out = lane1
        .iter()
        .position(|&x| x == 0.0)
        .expect("the leader leaves the lane");
    eprintln!("leader out of the lane from t = {} s", t[k_out]);
    assert!(t[k_out] > 10.0 && t[k_out] < 20.0, "{}", t[k_out]);
    assert_eq!(column(&r, "veh1.in_platoon")[k_out], 1.0, "still a member");
    // it never comes back within the horizon: vehicle 2 drives on the profile
    let pred2 = column(&r, "veh2.predecessor");
    assert!(pred2[k_out..].iter().all(|&p| p == 0.0));
    assert!(column(&r, "gap1")[k_out..].iter().all(|g| g.is_nan()));
    // nobody drives backwards, the followers stay in the lane at safe gaps
    let s_ref = r.spec.run.params.platoon.s_ref;
    for v in 2..=4 {
        let vx = column(&r, &format!("veh{v}.vx"));
        let lo = vx.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(lo > -1e-3, "vehicle {v} drives backwards ({lo} m/s)");
        assert!(column(&r, &format!("veh{v}.in_lane"))
            .iter()
            .all(|&x| x == 1.0));
    }
    for g in 2..=3 {
        let gap = column(&r, &format!("gap{g}"));
        let lo = gap.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(lo > 2.0, "gap{g} down to {lo}");
        assert!(
            (last(&gap) - s_ref).abs() < 0.05 * s_ref,
            "gap{g} ends at {}",
            last(&gap)
        );
    }
    // traffic: three vehicles on the road, 5 m apart, at cruise speed
    let density = last(&column(&r, "traffic.density"));
    let flow = column(&r, "traffic.flow");
    assert!((density - 200.0).abs() < 10.0, "density {density}");
    assert!(flow.iter().filter(|f| !f.is_nan()).all(|&f| f >= 0.0));
    let x1 = column(&r, "veh1.X");
    let x2 = column(&r, "veh2.X");
    let y1 = column(&r, "veh1.Y");
    if let Some(k) = (0..x1.len()).find(|&k| x1[k] < x2[k]) {
        eprintln!(
            "X1 < X2 from t = {} s (Y1 = {:.2} m); at 60 s X1 - X2 = {:.2} m, Y1 = {:.2} m",
            t[k],
            y1[k],
            last(&x1) - last(&x2),
            last(&y1)
        );
    }
    // how close the departed leader comes to a follower, centre to centre
    let (mut closest, mut at) = (f64::INFINITY, 0.0);
    for v in 2..=4 {
        let (xv, yv) = (
            column(&r, &format!("veh{v}.X")),
            column(&r, &format!("veh{v}.Y")),
        );
        for k in k_out..x1.len() {
            let d = (x1[k] - xv[k]).hypot(y1[k] - yv[k]);
            if d < closest {
                (closest, at) = (d, t[k]);
            }
        }
    }
    eprintln!("closest approach of the departed leader to a follower after it left: {closest:.2} m at {at} s");
    eprintln!(
        "final X {:?}, collision {:?}, departure {:?}, min_gap {}",
        r.final_x, r.monitor.collision, r.monitor.lane_departure, r.monitor.min_gap
    );
    assert!(r.monitor.collision.is_none(), "{:?}", r.monitor.collision);
    assert!(r.monitor.min_gap > 2.0, "min gap {}", r.monitor.min_gap);
    assert_eq!(r.outcome, platoon::mission::Outcome::Failed);
}

#[test]
fn every_seed_scenario_keeps_the_relations() {
    for name in [
        ScenarioName::Normal,
        ScenarioName::Reconfigured,
        ScenarioName::Stop,
    ] {
        check_the_relations(&scenario(name, false));
    }
    // a removal (Case III) re-links the platoon
    let faults = (1..=3)
        .map(|j| fault(2, j, Component::K, 0.5, 10.0))
        .collect();
    let r = with_faults(faults, Policy::Paper, 30.0);
    assert!(r.reconfigurations.iter().any(|c| c.removed));
    check_the_relations(&r);
}

/// The steady gaps after a predecessor's wheels are freed: 1
/// (free-faulty-only) or 2 (Case I), on the leader or on vehicle 2; the
/// feed-forward is the predecessor's effective drive. Every gap behind a
/// vehicle with freed wheels returns to `s_ref` (before: 4.13 m after Case I).
#[test]
fn the_steady_gap_returns_to_the_reference_after_freeing_wheels() {
    let s_ref = 5.0;
    // (vehicle with the fault, policy, wheels freed, lane keeping)
    for (vehicle, policy, freed, lateral) in [
        (1, Policy::Paper, 2usize, false),
        (1, Policy::Paper, 2, true),
        (1, Policy::FreeFaultyOnly, 1, true),
        (2, Policy::Paper, 2, true),
        (2, Policy::FreeFaultyOnly, 1, true),
    ] {
        let mut s = ScenarioSpec::seed(ScenarioName::Reconfigured);
        s.run.faults = vec![fault(vehicle, 1, Component::Um, 35.0 / 60.0, 10.0)];
        s.run.policy = policy;
        // lane keeping holds a vehicle on three wheels in the lane
        s.run.lateral = lateral.then(LateralControl::default);
        let r = run_scenario::<f64>(&s).unwrap();
        let c = &r.reconfigurations[0];
        assert_eq!((c.vehicle, c.wheels_freed.len()), (vehicle, freed), "{c:?}");
        for g in 1..=3 {
            let gap = column(&r, &format!("gap{g}"));
            let what = format!(
                "fault on vehicle {vehicle}, {}, lane keeping {lateral}: gap{g} ends at {:.4} m",
                policy.name(),
                last(&gap)
            );
            eprintln!("{what}");
            // the gaps behind the vehicle with freed wheels (its own gap is
            // left to the feedback: the law knows nothing of a follower's
            // own freed wheels)
            if g >= vehicle {
                assert!((last(&gap) - s_ref).abs() < 0.02, "{what}");
            }
        }
    }
}

#[test]
fn lane_keeping_holds_the_reconfigured_leader_in_its_lane() {
    // 1000 s at dt 1 ms, f32 (what the campaigns run): open loop, the
    // reconfigured leader leaves the lane; with lane keeping it stays in it
    let mut out = Vec::new();
    for lateral in [false, true] {
        let mut s = ScenarioSpec::seed(ScenarioName::Reconfigured);
        s.run.duration = 1000.0;
        if lateral {
            s.run.lateral = Some(LateralControl::default());
        }
        let mut sim = PlatoonSim::<f32>::new(&s.run);
        let mut max_y = 0f64;
        for _ in 0..s.run.total_steps() {
            sim.step();
            if sim.is_diagnosis_sample() {
                max_y = max_y.max(sim.y(0).abs());
            }
        }
        let m = sim.supervisor().monitor;
        let left = m.lane_departure.map(|(t, _)| t);
        eprintln!(
            "lateral {lateral}: lane departure at {left:?}, leader's max |Y| {max_y:.2e} m, \
             X {:.1} m, collision {:?}, in the lane for its follower at the end: {}",
            sim.x(0),
            m.collision,
            sim.in_lane(0)
        );
        out.push((left, max_y, sim.supervisor().monitor));
    }
    assert!(
        out[0].0.is_some(),
        "open loop: the leader should leave the lane"
    );
    assert_eq!(out[1].0, None, "lane keeping: the leader left the lane");
    assert!(out[1].1 < 0.05, "lane keeping: max |Y| {}", out[1].1);
    assert!(out[1].2.lane_departure.is_none() && out[1].2.collision.is_none());
}

/// The SIMD kernel with lane keeping on is the scalar `PlatoonSim<f32>`, bit
/// for bit, at every instruction-set level (lane departures and
/// re-linking included: the coverage campaign's faults make vehicles leave).
#[test]
fn lane_keeping_simd_is_bit_identical() {
    let mut departures = 0;
    for (path, runs, duration) in [
        ("campaigns/policies.toml", 8, 25.0),
        ("campaigns/coverage.toml", 16, 12.0),
    ] {
        for lateral in [false, true] {
            let mut spec = load(path);
            spec.duration = duration;
            spec.lateral = lateral.then(LateralControl::default);
            let cfg = platoon::campaign::runner::batch_config(&spec);
            let draws: Vec<RunDraw> = (0..runs)
                .map(|r| platoon::campaign::sampling::draw_run(&spec, r))
                .collect();
            let lanes = Lane::of_runs(&draws, &spec.policies);
            let scalar: Vec<String> = lanes.iter().map(|l| bits(&run_lane(&cfg, l))).collect();
            for level in [SimdLevel::Avx512, SimdLevel::Avx2, SimdLevel::Baseline] {
                if !level.available() {
                    continue;
                }
                let simd: Vec<LaneMetrics> = lanes
                    .chunks(level.lanes())
                    .flat_map(|g| run_batch(&cfg, g, level))
                    .collect();
                departures += simd.iter().filter(|m| m.lane_departure).count();
                for (i, (a, b)) in scalar.iter().zip(simd.iter().map(bits)).enumerate() {
                    assert_eq!(
                        a,
                        &b,
                        "{path}, lateral {lateral}, {}, lane {i}",
                        level.name()
                    );
                }
            }
        }
    }
    assert!(
        departures > 0,
        "no lane departure: the predicate went untested"
    );
}

const CAMPAIGN: &str = r#"[campaign]
name = "control"
runs = 2
seed = 1
duration_s = 1.0
policies = ["paper"]
"#;

/// Every bad `[control]` table: exit code 2, the message names the file,
/// the line of the offending key and the key, and nothing is written.
#[test]
fn bad_control_tables_exit_2_name_the_key_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    // (the [control] table, 1-based line within it of the culprit, needle)
    let cases: &[(&str, usize, &str)] = &[
        ("lateral = \"yes\"", 1, "bool"),
        (
            "lateral = true\nk_y = -0.1",
            2,
            "control.k_y must be a non-negative number",
        ),
        ("lateral = true\nk_y = nan", 2, "control.k_y"),
        ("lateral = true\nk_theta = -1", 2, "control.k_theta"),
        ("lateral = true\nk_theta = inf", 2, "control.k_theta"),
        ("lateral = true\nmax_steer = 0.0", 2, "control.max_steer"),
        ("lateral = true\nmax_steer = 1.6", 2, "control.max_steer"),
        ("lateral = true\nmax_steer = -0.1", 2, "control.max_steer"),
        (
            "k_y = 0.1",
            1,
            "control.k_y has no effect unless control.lateral = true",
        ),
        (
            "lateral = false\nmax_steer = 0.2",
            2,
            "control.max_steer has no effect",
        ),
        ("lateral = true\ngain = 1.0", 2, "unknown field `gain`"),
    ];
    let header_lines = CAMPAIGN.lines().count() + 1;
    for (i, (table, line, needle)) in cases.iter().enumerate() {
        let path = dir.path().join(format!("bad{i}.toml"));
        std::fs::write(&path, format!("{CAMPAIGN}[control]\n{table}\n")).unwrap();
        let out = dir.path().join(format!("out{i}"));
        let o = platoon(&[
            "campaign",
            "run",
            path.to_str().unwrap(),
            "--backend",
            "cpu",
            "--out",
            out.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{table}: {stderr}");
        let at = format!("{}:{}:", path.display(), header_lines + line);
        assert!(stderr.contains(&at), "{table}: expected {at} in {stderr}");
        assert!(
            stderr.contains(needle),
            "{table}: expected {needle:?} in {stderr}"
        );
        assert!(!out.exists(), "{table}: {} was written", out.display());
    }
}

#[test]
fn control_tables_and_the_scenario_flag_turn_lane_keeping_on() {
    let parse = |extra: &str| {
        platoon::campaign::CampaignSpec::parse(Path::new("c.toml"), &format!("{CAMPAIGN}{extra}"))
            .unwrap()
            .lateral
    };
    assert_eq!(parse(""), None);
    assert_eq!(parse("[control]\n"), None);
    assert_eq!(parse("[control]\nlateral = false\n"), None);
    assert_eq!(
        parse("[control]\nlateral = true\n"),
        Some(LateralControl::default())
    );
    assert_eq!(
        parse("[control]\nlateral = true\nk_y = 0.1\nmax_steer = 0.2\n"),
        Some(LateralControl {
            k_y: 0.1,
            max_steer: 0.2,
            ..LateralControl::default()
        })
    );
    let dir = tempfile::tempdir().unwrap();
    for flag in [false, true] {
        let out = dir.path().join(format!("s{flag}"));
        let mut args = vec![
            "scenario",
            "reconfigured",
            "--duration",
            "0.5",
            "--no-plots",
            "--out",
            out.to_str().unwrap(),
        ];
        if flag {
            args.push("--lane-keeping");
        }
        let o = platoon(&args);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let s: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
        let lc = &s["lateral_control"];
        if flag {
            assert_eq!(lc["k_y"], 0.05, "{lc}");
            assert_eq!(lc["max_steer"], 0.1, "{lc}");
        } else {
            assert!(lc.is_null(), "{lc}");
        }
    }
}

/// The WGSL kernel with lane keeping on (and with in-lane tracking and the
/// feed-forward, always on) against the CPU backend: the policies campaign,
/// whose faults make open-loop vehicles leave the lane and lane keeping
/// steer every step. Outcome class and progress ratio (within 1e-3) agree
/// on every row; the GPU's `fma` and `m_sin_cos` need not round as the
/// CPU's do, so the comparison is that of `tests/it/gpu_parity.rs`.
#[cfg(feature = "gpu")]
#[test]
fn lane_keeping_gpu_agrees_with_the_cpu_backend() {
    use platoon::campaign::metrics::run_metrics;
    use platoon::engine::cpu::CpuBackend;
    use platoon::engine::gpu_backend::GpuBackend;
    use platoon::engine::Backend;
    let Some(gpu) = adapter_or_skip("lane_keeping_gpu_agrees_with_the_cpu_backend", || {
        GpuBackend::new(false)
    }) else {
        return;
    };
    eprintln!("adapter {}", gpu.adapter());
    let cpu = CpuBackend::new(None).unwrap();
    let mut departures = [0usize; 2];
    for (i, lateral) in [false, true].into_iter().enumerate() {
        let mut spec = load("campaigns/policies.toml");
        spec.duration = 25.0;
        spec.lateral = lateral.then(LateralControl::default);
        let cfg = platoon::campaign::runner::batch_config(&spec);
        let draws: Vec<RunDraw> = (0..12)
            .map(|r| platoon::campaign::sampling::draw_run(&spec, r))
            .collect();
        let lanes = Lane::of_runs(&draws, &spec.policies);
        let g = gpu.run_lanes(&cfg, &lanes).expect("GPU lanes");
        let c = cpu.run_lanes(&cfg, &lanes).expect("CPU lanes");
        let per_run = spec.policies.len() + 1;
        for (r, d) in draws.iter().enumerate() {
            let (lc, lg) = (&c[r * per_run..][..per_run], &g[r * per_run..][..per_run]);
            for (p, &policy) in spec.policies.iter().enumerate() {
                let g = spec.params.geometry();
                let mc = run_metrics(d, policy, &lc[p + 1], &lc[0], &spec.criteria, &g);
                let mg = run_metrics(d, policy, &lg[p + 1], &lg[0], &spec.criteria, &g);
                let what = format!(
                    "lateral {lateral}, run {r} {}: CPU {:?} {} GPU {:?} {}",
                    policy.name(),
                    mc.outcome,
                    mc.progress_ratio,
                    mg.outcome,
                    mg.progress_ratio
                );
                assert_eq!(mc.outcome, mg.outcome, "{what}");
                assert!(
                    (mc.progress_ratio - mg.progress_ratio).abs() < 1e-3,
                    "{what}"
                );
                assert_eq!(lc[p + 1].lane_departure, lg[p + 1].lane_departure, "{what}");
                departures[i] += lc[p + 1].lane_departure as usize;
            }
        }
    }
    eprintln!("lane departures (open loop, lane keeping): {departures:?}");
    assert!(
        departures[0] > 0,
        "open loop: no lane departure, the test is vacuous"
    );
}
