//! Threshold ROC (`[fdi] roc`): the shadow diagnosers against a brute-force
//! recomputation from a recorded residual series, the scale-1 level against
//! the acting diagnoser (declarations, and summary.json's figures exactly),
//! the SIMD kernel against the scalar loop, false alarms non-increasing in
//! the scale, runs.csv untouched, bad tables, merge and resume.

use crate::common::{bits, kill_after_chunks, platoon, tree};
use platoon::campaign::runner::batch_config;
use platoon::campaign::sampling::draw_run;
use platoon::campaign::CampaignSpec;
use platoon::engine::cpu::CpuBackend;
use platoon::engine::{Backend, Lane, LaneMetrics, RunDraw};
use platoon::reconfig::Policy;
use platoon::sim::PlatoonSim;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// `campaigns/noise.toml` on a short horizon (`duration` s, faults from 1 to
/// 3 s), `runs` runs, with `roc` appended to `[fdi]` (its last table).
fn short_noise(runs: u32, duration: f64, debounce: u32, roc: &str) -> String {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns/noise.toml"))
            .unwrap();
    let text = text
        .replace("runs = 200", &format!("runs = {runs}"))
        .replace("duration_s = 30.0", &format!("duration_s = {duration:?}"))
        .replace("onset_s = [5.0, 20.0]", "onset_s = [1.0, 3.0]")
        .replace("debounce = 2", &format!("debounce = {debounce}"));
    assert!(text.trim_end().ends_with(&format!("debounce = {debounce}")));
    format!("{text}{roc}\n")
}

const ROC: &str = "roc = { levels = 12, from = 0.2, to = 5 }";

fn spec_of(text: &str) -> CampaignSpec {
    CampaignSpec::parse(Path::new("short_noise.toml"), text).unwrap()
}

/// `(t, residuals [vehicle][wheel])` of one diagnosis sample.
/// A diagnosis sample: its time, every wheel's residuals, and per vehicle
/// whether its window was across a command jump (not judged).
type Sample = (f64, Vec<[(f64, f64); 4]>, Vec<bool>);

/// Steps `sim` to the horizon; `(t, residuals [vehicle][wheel])` of every
/// diagnosis sample.
fn record(sim: &mut PlatoonSim<f32>, steps: u64) -> Vec<Sample> {
    let mut out = Vec::new();
    for _ in 0..steps {
        sim.step();
        if sim.is_diagnosis_sample() && !sim.diverged() {
            out.push((
                sim.time(),
                (0..sim.vehicles())
                    .map(|v| std::array::from_fn(|j| sim.residual(v, j)))
                    .collect(),
                (0..sim.vehicles()).map(|v| sim.window_masked(v)).collect(),
            ));
        }
    }
    out
}

/// The shadow declaration times by their definition, per level, vehicle
/// and wheel: the acting comparison in `f64` with both thresholds times the
/// scale, `d` consecutive incoherent samples, latched (every wheel
/// diagnosed: policy `none`); a window across a command jump is not
/// judged (the count holds).
fn brute_force(series: &[Sample], scales: &[f64], th: (f64, f64), d: u32) -> Vec<Vec<[f64; 4]>> {
    let n = series[0].1.len();
    let incoherent = |r: f64, t: f64| r.is_nan() || r.abs() > t;
    scales
        .iter()
        .map(|&s| {
            (0..n)
                .map(|v| {
                    std::array::from_fn(|j| {
                        let mut count = 0;
                        for (t, res, masked) in series {
                            if masked[v] {
                                continue;
                            }
                            let (r1, r2) = res[v][j];
                            if incoherent(r1, th.0 * s) || incoherent(r2, th.1 * s) {
                                count += 1;
                            } else {
                                count = 0;
                            }
                            if count >= d {
                                return *t;
                            }
                        }
                        f64::NAN
                    })
                })
                .collect()
        })
        .collect()
}

fn time_bits(x: &[Vec<[f64; 4]>]) -> Vec<Vec<[u64; 4]>> {
    x.iter()
        .map(|l| l.iter().map(|w| w.map(f64::to_bits)).collect())
        .collect()
}

#[test]
fn shadows_are_the_brute_force_counters_and_scale_one_is_the_acting_diagnoser() {
    for debounce in [1, 3] {
        let spec = spec_of(&short_noise(6, 5.0, debounce, ROC));
        let scales = spec.roc_scales();
        let unit = spec.roc.as_ref().unwrap().unit_level();
        assert_eq!(scales.len(), 13, "12 levels and the inserted scale 1");
        assert_eq!(scales[unit], 1.0);
        assert!(scales.iter().all(|&s| f64::from(s as f32) == s));
        let th = (spec.thresholds.r1, spec.thresholds.r2);
        let cfg = batch_config(&spec);
        let steps = cfg.template.total_steps();
        let mut declared_somewhere = [0usize; 2];
        for r in 0..6 {
            let draw = draw_run(&spec, r);
            let lane = Lane::new(&draw, Some(Policy::None));
            let mut sim = PlatoonSim::<f32>::new(&cfg.lane_run_spec(&lane));
            sim.track_roc(&scales).unwrap();
            let series = record(&mut sim, steps);
            assert!(series.len() > 400);
            let got = sim.roc_declared_t();
            let want = brute_force(&series, &scales, th, debounce);
            assert_eq!(
                time_bits(&got),
                time_bits(&want),
                "run {r}, debounce {debounce}"
            );
            // scale 1 is the acting diagnoser, bit for bit
            #[allow(clippy::needless_range_loop)]
            for v in 0..sim.vehicles() {
                for j in 0..4 {
                    let acting = sim.declared_at(v, j).unwrap_or(f64::NAN);
                    assert_eq!(
                        got[unit][v][j].to_bits(),
                        acting.to_bits(),
                        "run {r} {v} {j}"
                    );
                    // declared at a level: declared at every lower one, no later
                    for i in 1..scales.len() {
                        let (lo, hi) = (got[i - 1][v][j], got[i][v][j]);
                        assert!(hi.is_nan() || lo <= hi, "run {r} {v} {j} level {i}");
                    }
                    declared_somewhere[0] += got[0][v][j].is_finite() as usize;
                    declared_somewhere[1] += got[scales.len() - 1][v][j].is_finite() as usize;
                }
            }
        }
        // the grid spans alarms everywhere to almost none: not a vacuous test
        assert!(
            declared_somewhere[0] > declared_somewhere[1],
            "{declared_somewhere:?}"
        );
        assert!(declared_somewhere[1] > 0, "{declared_somewhere:?}");
    }
}

#[test]
fn the_simd_kernel_gives_the_scalar_shadows_and_tracking_changes_nothing_else() {
    let spec = spec_of(&short_noise(12, 4.0, 2, ROC));
    let draws: Vec<RunDraw> = (0..12).map(|r| draw_run(&spec, r)).collect();
    let lanes = Lane::of_runs(&draws, &spec.policies);
    let backend = CpuBackend::new(Some(1)).unwrap();
    let cfg = batch_config(&spec);
    assert!(!cfg.roc_scales.is_empty());
    let with = backend.run_lanes(&cfg, &lanes).unwrap();
    let mut off = cfg.clone();
    off.roc_scales.clear();
    let without = backend.run_lanes(&off, &lanes).unwrap();
    for (k, (a, b)) in with.iter().zip(&without).enumerate() {
        assert!(b.roc_declared_t.is_empty());
        assert_eq!(a.roc_declared_t.len(), cfg.roc_scales.len());
        let stripped = LaneMetrics {
            roc_declared_t: Vec::new(),
            ..a.clone()
        };
        assert_eq!(bits(&stripped), bits(b), "lane {k}");
        // the scalar loop (`PlatoonSim<f32>`) gives the same shadows
        let mut sim = PlatoonSim::<f32>::new(&cfg.lane_run_spec(&lanes[k]));
        sim.track_roc(&cfg.roc_scales).unwrap();
        for _ in 0..cfg.template.total_steps() {
            sim.step();
        }
        assert_eq!(
            time_bits(&sim.roc_declared_t()),
            time_bits(&a.roc_declared_t),
            "lane {k}"
        );
    }
}

fn run_campaign(dir: &Path, name: &str, text: &str, extra: &[&str]) -> PathBuf {
    run_campaign_on("cpu", dir, name, text, extra)
}

fn run_campaign_on(backend: &str, dir: &Path, name: &str, text: &str, extra: &[&str]) -> PathBuf {
    let file = dir.join(format!("{name}.toml"));
    std::fs::write(&file, text).unwrap();
    let out = dir.join(name);
    let mut args = vec![
        "campaign",
        "run",
        file.to_str().unwrap(),
        "--backend",
        backend,
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let o = platoon(&args);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    out
}

fn json(p: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
}

#[test]
fn the_campaign_outputs_agree_with_the_acting_figures_and_leave_runs_csv_alone() {
    let dir = tempfile::tempdir().unwrap();
    let roc = run_campaign(dir.path(), "roc", &short_noise(16, 5.0, 2, ROC), &[]);
    let plain = run_campaign(dir.path(), "plain", &short_noise(16, 5.0, 2, ""), &[]);
    check_outputs(&roc, &plain);
}

/// A roc campaign's outputs `roc` against the same campaign without `[fdi]
/// roc` (`plain`): runs.csv and faults.csv unchanged, the scale-1 level
/// exactly the acting figures, false alarms non-increasing in the scale.
fn check_outputs(roc: &Path, plain: &Path) {
    for f in ["runs.csv", "faults.csv"] {
        assert_eq!(
            std::fs::read(roc.join(f)).unwrap(),
            std::fs::read(plain.join(f)).unwrap(),
            "{f}"
        );
    }
    for f in ["roc.csv", "roc.svg", "roc.runs.csv"] {
        assert!(roc.join(f).exists(), "{f}");
        assert!(!plain.join(f).exists(), "{f}");
    }
    let s = json(&roc.join("summary.json"));
    assert!(json(&plain.join("summary.json")).get("roc").is_none());
    let r = &s["roc"];
    let unit = r["unit_level"].as_u64().unwrap() as usize;
    let mut false_alarms_seen = 0;
    for p in r["policies"].as_array().unwrap() {
        let name = p["policy"].as_str().unwrap();
        let acting = &s["policies"][name];
        let levels = p["levels"].as_array().unwrap();
        assert_eq!(levels.len(), 13);
        let u = &levels[unit];
        assert_eq!(u["scale"], 1.0);
        // exactly the acting figures: counts, rates, intervals, delays
        assert_eq!(u["detection"], acting["detection"], "{name}");
        assert_eq!(u["false_alarm"], acting["false_alarm"], "{name}");
        for (c, d) in u["coverage"].as_object().unwrap() {
            assert_eq!(d, &acting["coverage"][c], "{name} {c}");
        }
        assert!(!u["coverage"].as_object().unwrap().is_empty());
        // false alarms never grow with the threshold
        let fa: Vec<u64> = levels
            .iter()
            .map(|l| l["false_alarm"]["k"].as_u64().unwrap())
            .collect();
        assert!(fa.windows(2).all(|w| w[0] >= w[1]), "{name}: {fa:?}");
        assert!(fa[0] > fa[fa.len() - 1], "{name}: {fa:?}");
        false_alarms_seen += fa[0];
    }
    assert!(false_alarms_seen > 0);
    // roc.csv: the `all` row at scale 1 carries the acting numbers
    let mut rdr = csv::Reader::from_path(roc.join("roc.csv")).unwrap();
    let h = rdr.headers().unwrap().clone();
    let col = |n: &str| h.iter().position(|x| x == n).unwrap();
    let mut unit_rows = 0;
    for rec in rdr.records() {
        let rec = rec.unwrap();
        if &rec[col("level")] != unit.to_string().as_str() || &rec[col("component")] != "all" {
            continue;
        }
        unit_rows += 1;
        let acting = &s["policies"][&rec[col("policy")]];
        let num = |n: &str| rec[col(n)].parse::<f64>().unwrap();
        assert_eq!(num("scale"), 1.0);
        assert_eq!(
            num("detection_rate"),
            acting["detection"]["rate"].as_f64().unwrap()
        );
        assert_eq!(
            num("false_alarm_rate"),
            acting["false_alarm"]["rate"].as_f64().unwrap()
        );
        assert_eq!(
            num("detected"),
            acting["detection"]["detected"].as_f64().unwrap()
        );
        assert_eq!(
            num("mean_delay_s"),
            acting["detection"]["mean_delay_s"].as_f64().unwrap()
        );
    }
    assert_eq!(unit_rows, 2);
    let html = std::fs::read_to_string(roc.join("report.html")).unwrap();
    assert!(html.contains("<h2>Threshold ROC</h2>"));
    let manifest = std::fs::read_to_string(roc.join("manifest.json")).unwrap();
    for f in ["roc.csv", "roc.svg", "roc.runs.csv"] {
        assert!(
            manifest.contains(&format!("\"{f}\"")),
            "{f} not in the manifest"
        );
    }
}

fn figures(p: &Path) -> Value {
    let mut v = json(&p.join("summary.json"));
    let o = v.as_object_mut().unwrap();
    for k in ["seconds", "shard", "backend"] {
        o.remove(k);
    }
    v
}

#[test]
fn merge_and_resume_rebuild_roc_csv_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let text = short_noise(12, 4.0, 2, ROC);
    let whole = run_campaign(dir.path(), "whole", &text, &["--chunk", "1"]);
    let a = run_campaign(dir.path(), "a", &text, &["--shard", "1/2"]);
    let b = run_campaign(dir.path(), "b", &text, &["--shard", "2/2"]);
    let merged = dir.path().join("merged");
    let o = platoon(&[
        "campaign",
        "merge",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for f in ["roc.csv", "roc.runs.csv", "runs.csv"] {
        assert_eq!(
            std::fs::read(merged.join(f)).unwrap(),
            std::fs::read(whole.join(f)).unwrap(),
            "merged {f}"
        );
    }
    assert_eq!(figures(&merged)["roc"], figures(&whole)["roc"]);
    // a shard whose roc.runs.csv is gone is refused (its manifest lists it)
    std::fs::remove_file(b.join("roc.runs.csv")).unwrap();
    let o = platoon(&[
        "campaign",
        "merge",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--out",
        dir.path().join("merged2").to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(!dir.path().join("merged2").exists());
    // resume after a kill
    let file = dir.path().join("whole.toml");
    let out = dir.path().join("killed");
    let args = [
        "campaign",
        "run",
        file.to_str().unwrap(),
        "--backend",
        "cpu",
        "--threads",
        "1",
        "--chunk",
        "1",
        "--out",
        out.to_str().unwrap(),
    ];
    let done = kill_after_chunks(&args, &out, 3);
    assert!((3..12).contains(&done), "{done} chunks");
    let mut resume = args.to_vec();
    resume.push("--resume");
    let o = platoon(&resume);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains(&format!("resumed {done} runs")),
        "{done}: {stdout}"
    );
    for f in ["roc.csv", "roc.runs.csv", "runs.csv"] {
        assert_eq!(
            std::fs::read(out.join(f)).unwrap(),
            std::fs::read(whole.join(f)).unwrap(),
            "resumed {f}"
        );
    }
    assert_eq!(figures(&out)["roc"], figures(&whole)["roc"]);
}

#[test]
fn bad_roc_tables_exit_2_located_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let mut cases: Vec<(String, &str)> = Vec::new();
    for levels in [-1i64, 0, 1, 33, 100] {
        cases.push((format!("roc = {{ levels = {levels} }}"), "fdi.roc.levels"));
    }
    for from in ["0.0", "-1.0", "nan", "inf", "-inf"] {
        cases.push((format!("roc = {{ from = {from} }}"), "fdi.roc.from"));
    }
    for to in ["0.1", "0.05", "nan", "inf", "-3.0"] {
        cases.push((format!("roc = {{ from = 0.1, to = {to} }}"), "fdi.roc.to"));
    }
    cases.push((
        "roc = { levels = 32, from = 1.0, to = 1.0000001 }".into(),
        "too close",
    ));
    cases.push(("roc = { levles = 8 }".into(), "levles"));
    cases.push(("roc = { levels = \"8\" }".into(), "invalid type"));
    cases.push(("roc = 3".into(), "invalid type"));
    for (k, (line, what)) in cases.iter().enumerate() {
        let text = short_noise(4, 4.0, 2, line);
        let file = dir.path().join(format!("bad{k}.toml"));
        std::fs::write(&file, &text).unwrap();
        let before = tree(dir.path());
        let out = dir.path().join(format!("out{k}"));
        let o = platoon(&[
            "campaign",
            "run",
            file.to_str().unwrap(),
            "--backend",
            "cpu",
            "--out",
            out.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{line}: {err}");
        let last_line = text.trim_end().lines().count();
        assert!(
            err.contains(&format!("bad{k}.toml:{last_line}:")),
            "{line}: not located: {err}"
        );
        assert!(err.contains(what), "{line}: {err}");
        assert_eq!(tree(dir.path()), before, "{line}: something was written");
    }
}

/// The shadow diagnosers of the WGSL kernel (`--backend gpu`, both
/// mappings) against the CPU's: bit for bit on short horizons (as
/// `gpu_parity::short_horizons_agree` for the acting figures), the two
/// mappings bit for bit with each other on a noisy campaign, the CPU and the
/// GPU there per declaration within the parity tests' 1 %, the other
/// metrics unchanged by tracking, and roc.csv from a `--backend gpu`
/// campaign. Tests that need an adapter fail when `CI` is set and pass with
/// a notice when it is not (`common::adapter_or_skip`).
#[cfg(feature = "gpu")]
mod gpu {
    use super::*;
    use crate::common;
    use platoon::campaign::spec::RocSpec;
    use platoon::engine::gpu_backend::{GpuBackend, GpuMapping, GpuOptions};

    fn backend_or_skip(test: &str) -> Option<GpuBackend> {
        let b = common::adapter_or_skip(test, || GpuBackend::new(false))?;
        eprintln!("{test}: adapter {}", b.adapter());
        Some(b)
    }

    fn scales() -> Vec<f64> {
        let s = RocSpec::new(12, 0.2, 5.0).unwrap().scales;
        assert!(s.contains(&1.0) && s.windows(2).all(|w| w[0] < w[1]));
        s
    }

    /// Every metric of a lane by its bits, the shadow declarations included.
    fn all_bits(m: &LaneMetrics) -> String {
        format!("{} roc={:?}", bits(m), time_bits(&m.roc_declared_t))
    }

    fn shadows_declared(m: &[LaneMetrics]) -> usize {
        m.iter()
            .flat_map(|m| m.roc_declared_t.iter().flatten().flatten())
            .filter(|t| t.is_finite())
            .count()
    }

    fn vehicle(options: GpuOptions) -> GpuOptions {
        GpuOptions {
            mapping: GpuMapping::Vehicle,
            ..options
        }
    }

    #[test]
    fn gpu_shadows_are_the_cpu_shadows_on_short_horizons_in_both_mappings() {
        let Some(base) =
            backend_or_skip("gpu_shadows_are_the_cpu_shadows_on_short_horizons_in_both_mappings")
        else {
            return;
        };
        let lane_gpu = base.with_options(GpuOptions::default());
        let vehicle_gpu = GpuBackend::new(false)
            .unwrap()
            .with_options(vehicle(GpuOptions::default()));
        let mut spec = crate::gpu_parity::coverage();
        if let Some(f) = spec.faults.as_mut() {
            f.onset_s = (0.0, 0.004);
        }
        let draws: Vec<RunDraw> = (0..4).map(|r| draw_run(&spec, r)).collect();
        let cpu = CpuBackend::new(Some(1)).unwrap();
        let mut declared = 0;
        // no step, part of a diagnosis window, one sample, a few
        for duration in [0.0, 0.004, 0.01, 0.05] {
            spec.duration = duration;
            let mut cfg = batch_config(&spec);
            cfg.roc_scales = scales();
            let lanes = Lane::of_runs(&draws, &spec.policies);
            let c = cpu.run_lanes(&cfg, &lanes).unwrap();
            declared += shadows_declared(&c);
            for gpu in [&lane_gpu, &vehicle_gpu] {
                let g = gpu.run_lanes(&cfg, &lanes).expect("GPU lanes");
                for (i, (a, b)) in c.iter().zip(&g).enumerate() {
                    let what = format!("{duration} s, lane {i}:\nCPU {a:?}\nGPU {b:?}");
                    assert_eq!(b.roc_declared_t.len(), cfg.roc_scales.len(), "{what}");
                    assert_eq!(
                        time_bits(&a.roc_declared_t),
                        time_bits(&b.roc_declared_t),
                        "{what}"
                    );
                    common::assert_short_horizon_agrees(a, b, &what);
                }
            }
        }
        eprintln!("{declared} shadow declarations on the CPU");
        assert!(declared > 0);
    }

    #[test]
    fn the_loop_bound_covers_the_shadows_on_a_software_adapter() {
        // as gpu_parity::the_loop_bound_holds_on_a_software_adapter, with the
        // most levels and a debounce that keeps their counts running: one
        // dispatch past the loop budget, where the lanes stop measures the
        // loop iterations a step takes, which the bound must cover (the lane
        // mapping: a vehicle-mapped lane cut short stores no step at all)
        let Some(b) = backend_or_skip("the_loop_bound_covers_the_shadows_on_a_software_adapter")
        else {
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
        let mut spec = crate::gpu_parity::coverage();
        spec.duration = 20.0;
        spec.noise.current_std_a = 0.05;
        spec.noise.speed_std_rad_s = 0.002;
        spec.thresholds.debounce = 6;
        let mut cfg = batch_config(&spec);
        let most = platoon::sim::platoon_sim::MAX_ROC_LEVELS - 1;
        cfg.roc_scales = RocSpec::new(most, 0.1, 10.0).unwrap().scales;
        let levels = cfg.roc_scales.len();
        let draws: Vec<RunDraw> = (0..2).map(|r| draw_run(&spec, r)).collect();
        let faults = draws.iter().map(|d| d.faults.len()).max().unwrap();
        let err = b
            .run_lanes(&cfg, &Lane::of_runs(&draws, &spec.policies))
            .unwrap_err()
            .to_string();
        let reached: u64 = err
            .split("stopped at step ")
            .nth(1)
            .and_then(|r| r.split(' ').next())
            .and_then(|r| r.parse().ok())
            .unwrap_or_else(|| panic!("{err}"));
        let budget = platoon::engine::gpu_backend::SOFTWARE_LOOP_BUDGET;
        let measured = budget as f64 / reached as f64;
        let n = spec.params.platoon.vehicles;
        let bound = platoon::engine::gpu_backend::loop_iterations_per_step(n, faults, true, levels);
        eprintln!(
            "{levels} levels: stopped at step {reached}: {measured:.1} loop iterations a step, \
             bound {bound}"
        );
        assert!(bound as f64 >= measured, "{bound} < {measured}: {err}");
    }

    #[test]
    fn a_gpu_campaign_gives_the_cpu_roc_csv_and_its_scale_one_is_the_acting_diagnoser() {
        if backend_or_skip(
            "a_gpu_campaign_gives_the_cpu_roc_csv_and_its_scale_one_is_the_acting_diagnoser",
        )
        .is_none()
        {
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let text = short_noise(16, 5.0, 2, ROC);
        let roc = run_campaign_on("gpu", dir.path(), "roc", &text, &[]);
        let plain = run_campaign_on(
            "gpu",
            dir.path(),
            "plain",
            &short_noise(16, 5.0, 2, ""),
            &[],
        );
        check_outputs(&roc, &plain);
        assert_eq!(json(&roc.join("summary.json"))["backend"]["kind"], "gpu");
        let cpu = run_campaign(dir.path(), "cpu", &text, &[]);
        let vehicle = run_campaign_on(
            "gpu",
            dir.path(),
            "vehicle",
            &text,
            &["--gpu-mapping", "vehicle"],
        );
        // (runs.csv's continuous columns differ in the last digits, as in
        // every CPU-GPU comparison; the declarations roc.csv is made of
        // agree here, and so do the files)
        for f in ["roc.csv", "roc.runs.csv"] {
            let want = std::fs::read_to_string(cpu.join(f)).unwrap();
            assert_eq!(std::fs::read_to_string(roc.join(f)).unwrap(), want, "{f}");
            assert_eq!(
                std::fs::read_to_string(vehicle.join(f)).unwrap(),
                want,
                "{f}"
            );
        }
        // --backend auto takes roc campaigns as any other
        let auto = run_campaign_on("auto", dir.path(), "auto", &text, &[]);
        assert_eq!(
            std::fs::read_to_string(auto.join("roc.csv")).unwrap(),
            std::fs::read_to_string(cpu.join("roc.csv")).unwrap()
        );
    }

    #[test]
    fn both_mappings_give_the_same_shadows_and_the_cpu_agrees_on_a_noisy_campaign() {
        let Some(base) = backend_or_skip(
            "both_mappings_give_the_same_shadows_and_the_cpu_agrees_on_a_noisy_campaign",
        ) else {
            return;
        };
        // noise, faults early enough to be declared and acted on, a
        // debounce that counts: every shadow path (counts up, reset, declared)
        let mut spec = crate::gpu_parity::coverage();
        spec.duration = 6.0;
        spec.noise.current_std_a = 0.05;
        spec.noise.speed_std_rad_s = 0.002;
        spec.thresholds.debounce = 3;
        if let Some(f) = spec.faults.as_mut() {
            f.onset_s = (0.3, 4.0);
        }
        let mut cfg = batch_config(&spec);
        cfg.roc_scales = scales();
        let draws: Vec<RunDraw> = (0..9).map(|r| draw_run(&spec, r)).collect();
        let lanes = Lane::of_runs(&draws, &spec.policies);
        let lane_m = base.run_lanes(&cfg, &lanes).expect("GPU lanes");
        let lane: Vec<String> = lane_m.iter().map(all_bits).collect();
        // tracking changes nothing else on the GPU
        let mut off = cfg.clone();
        off.roc_scales.clear();
        let plain = base.run_lanes(&off, &lanes).expect("GPU lanes");
        for (k, (a, b)) in lane_m.iter().zip(&plain).enumerate() {
            assert!(b.roc_declared_t.is_empty());
            let stripped = LaneMetrics {
                roc_declared_t: Vec::new(),
                ..a.clone()
            };
            assert_eq!(bits(&stripped), bits(b), "lane {k}");
        }
        // the vehicle mapping, with workgroups of one platoon and of several
        // with a chunk tail, and dispatches of a few steps
        let n = spec.params.platoon.vehicles as u32;
        for (wg, chunk, steps) in [(n, None, None), (2 * n + 1, Some(7), Some(7))] {
            let options = vehicle(GpuOptions {
                workgroup_size: wg,
                chunk_lanes: chunk,
                steps_per_dispatch: steps,
                ..GpuOptions::default()
            });
            let g = GpuBackend::new(false).unwrap().with_options(options);
            let got: Vec<String> = g
                .run_lanes(&cfg, &lanes)
                .unwrap()
                .iter()
                .map(all_bits)
                .collect();
            for (i, (a, b)) in lane.iter().zip(&got).enumerate() {
                assert_eq!(a, b, "lane {i}, {options:?}");
            }
        }
        // the CPU: each shadow declaration (lane, level, vehicle, wheel)
        // the same time, in all but 1 % (the parity tests' allowance for
        // outcome classes on noisy campaigns)
        let c = CpuBackend::new(None)
            .unwrap()
            .run_lanes(&cfg, &lanes)
            .unwrap();
        let (mut same, mut all) = (0usize, 0usize);
        for (a, b) in c.iter().zip(&lane_m) {
            let (a, b) = (time_bits(&a.roc_declared_t), time_bits(&b.roc_declared_t));
            for (x, y) in a
                .iter()
                .flatten()
                .flatten()
                .zip(b.iter().flatten().flatten())
            {
                all += 1;
                same += usize::from(x == y);
            }
        }
        let declared = shadows_declared(&c);
        eprintln!(
            "{same} of {all} shadow declarations agree bit for bit between CPU and GPU; \
             {declared} declared on the CPU, {} on the GPU",
            shadows_declared(&lane_m)
        );
        assert!(declared > 0 && declared < all);
        assert!(100 * (all - same) <= all, "{same} of {all}");
    }
}
