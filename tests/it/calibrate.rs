//! `campaign calibrate`: the false-alarm scale against a brute-force
//! recomputation from a recorded residual series and against the
//! decisions themselves, the calibrated rate on a fresh seed, tracking
//! changing nothing else, the bad inputs, and `--json` against the snippet.

use crate::common::{bits, platoon_in, tree};
use platoon::campaign::calibrate::false_alarm_scales;
use platoon::campaign::runner::batch_config;
use platoon::campaign::sampling::draw_run;
use platoon::campaign::CampaignSpec;
use platoon::engine::cpu::CpuBackend;
use platoon::engine::{Backend, Lane, RunDraw};
use platoon::reconfig::Policy;
use platoon::sim::platoon_sim::threshold_ratio;
use platoon::sim::PlatoonSim;
use std::path::Path;

/// `campaigns/noise.toml` on a short horizon (8 s, faults from 2 to 6 s):
/// noisy residuals, cheap runs.
fn short_noise(debounce: u32) -> String {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns/noise.toml"))
            .unwrap();
    text.replace("duration_s = 30.0", "duration_s = 8.0")
        .replace("onset_s = [5.0, 20.0]", "onset_s = [2.0, 6.0]")
        .replace("debounce = 2", &format!("debounce = {debounce}"))
}

fn spec_of(text: &str) -> CampaignSpec {
    CampaignSpec::parse(Path::new("short_noise.toml"), text).unwrap()
}

/// Fault-free run `r` of `spec` (its noise and spread), under policy none.
fn fault_free(spec: &CampaignSpec, r: u64) -> RunDraw {
    RunDraw {
        faults: Vec::new(),
        ..draw_run(spec, r)
    }
}

/// The run of `draw` under `policy` as a scenario (`PlatoonSim<f32>`, the
/// campaign's arithmetic), with `(r1, r2)` thresholds.
fn sim_of(spec: &CampaignSpec, draw: &RunDraw, th: (f64, f64)) -> PlatoonSim<f32> {
    let mut cfg = batch_config(spec);
    cfg.template.thresholds.r1 = th.0;
    cfg.template.thresholds.r2 = th.1;
    let lane = Lane::new(draw, Some(Policy::None));
    PlatoonSim::new(&cfg.lane_run_spec(&lane))
}

/// Steps `sim` to the horizon; the residuals of every diagnosis sample,
/// `[sample][vehicle][wheel]`.
fn record(sim: &mut PlatoonSim<f32>, steps: u64) -> Vec<Vec<[(f64, f64); 4]>> {
    let mut out = Vec::new();
    for _ in 0..steps {
        sim.step();
        if sim.is_diagnosis_sample() && !sim.diverged() {
            out.push(
                (0..sim.vehicles())
                    .map(|v| std::array::from_fn(|j| sim.residual(v, j)))
                    .collect(),
            );
        }
    }
    out
}

/// The false-alarm scale by its definition: the largest over wheels and
/// windows of `d` consecutive samples of the window's smallest ratio.
fn brute_force(series: &[Vec<[(f64, f64); 4]>], th: (f64, f64), d: usize) -> f64 {
    let n = series[0].len();
    let mut best = 0.0f64;
    for v in 0..n {
        for j in 0..4 {
            let q: Vec<f64> = series
                .iter()
                .map(|s| threshold_ratio(s[v][j].0, s[v][j].1, th.0, th.1))
                .collect();
            for w in q.windows(d) {
                best = best.max(w.iter().copied().fold(f64::INFINITY, f64::min));
            }
        }
    }
    best
}

fn any_declared(sim: &PlatoonSim<f32>) -> bool {
    (0..sim.vehicles()).any(|v| (0..4).any(|j| sim.declared_at(v, j).is_some()))
}

#[test]
fn the_scale_is_the_window_statistic_and_the_alarm_boundary() {
    for debounce in [1, 3, 7] {
        let spec = spec_of(&short_noise(debounce));
        let th = (spec.thresholds.r1, spec.thresholds.r2);
        let steps = batch_config(&spec).template.total_steps();
        let backend = CpuBackend::new(Some(1)).unwrap();
        let kernel = false_alarm_scales(&spec, &backend, 0..6).unwrap();
        for r in 0..6 {
            let draw = fault_free(&spec, r);
            let mut sim = sim_of(&spec, &draw, th);
            sim.track_false_alarm_scale().unwrap();
            let series = record(&mut sim, steps);
            assert!(series.len() > 500, "{} samples", series.len());
            let s = sim.false_alarm_scale();
            let expected = brute_force(&series, th, debounce as usize);
            assert_eq!(
                s.to_bits(),
                expected.to_bits(),
                "run {r}, debounce {debounce}"
            );
            // the SIMD kernel of the CPU backend gives the same bits
            assert_eq!(kernel[r as usize].to_bits(), s.to_bits(), "run {r}");
            assert!(s > 0.0 && s.is_finite(), "run {r}: {s}");
            // the decisions themselves: an alarm just below the scale, none
            // at it (thresholds `s t` rounded up, as calibrate prints them)
            for (scale, alarm) in [(s * (1.0 - 1e-9), true), (s, false)] {
                let t = ((scale * th.0).next_up(), (scale * th.1).next_up());
                let mut sim = sim_of(&spec, &draw, t);
                record(&mut sim, steps);
                assert_eq!(
                    any_declared(&sim),
                    alarm,
                    "run {r}, debounce {debounce}, scale {scale} (s_run {s})"
                );
            }
        }
    }
}

#[test]
fn tracking_changes_no_other_metric() {
    let spec = spec_of(&short_noise(2));
    let draws: Vec<RunDraw> = (0..24).map(|r| draw_run(&spec, r)).collect();
    let lanes = Lane::of_runs(&draws, &spec.policies);
    let backend = CpuBackend::new(Some(1)).unwrap();
    let mut cfg = batch_config(&spec);
    let off = backend.run_lanes(&cfg, &lanes).unwrap();
    cfg.track_false_alarm_scale = true;
    let on = backend.run_lanes(&cfg, &lanes).unwrap();
    assert!(off
        .iter()
        .any(|m| m.declared_t.iter().flatten().any(|t| !t.is_nan())));
    for (a, b) in off.iter().zip(&on) {
        assert!(a.false_alarm_scale.is_nan(), "not tracked: NaN");
        assert!(!b.false_alarm_scale.is_nan(), "tracked");
        // every other field, by its bits
        let mut b = b.clone();
        b.false_alarm_scale = a.false_alarm_scale;
        assert_eq!(bits(a), bits(&b));
    }
}

fn write_short(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

#[test]
fn the_calibrated_rate_holds_on_a_fresh_seed_and_json_matches_toml() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_short(dir.path(), "short.toml", &short_noise(2));
    let args = [
        "campaign",
        "calibrate",
        &file,
        "--false-alarm-rate",
        "0.05",
        "--runs",
        "1000",
        "--seed",
        "11",
    ];
    let before = tree(dir.path());
    let toml_out = platoon_in(dir.path(), &args, &[], None);
    assert!(
        toml_out.status.success(),
        "{}",
        String::from_utf8_lossy(&toml_out.stderr)
    );
    let mut json_args = args.to_vec();
    json_args.push("--json");
    let json_out = platoon_in(dir.path(), &json_args, &[], None);
    assert!(
        json_out.status.success(),
        "{}",
        String::from_utf8_lossy(&json_out.stderr)
    );
    assert_eq!(tree(dir.path()), before, "calibrate writes nothing");

    // the snippet is valid TOML and says what the JSON says
    let text = String::from_utf8(toml_out.stdout).unwrap();
    let snippet: toml::Table = toml::from_str(&text).unwrap();
    let fdi = snippet["fdi"].as_table().unwrap();
    let j: serde_json::Value = serde_json::from_slice(&json_out.stdout).unwrap();
    assert_eq!(fdi["r1"].as_float().unwrap(), j["r1"].as_f64().unwrap());
    assert_eq!(fdi["r2"].as_float().unwrap(), j["r2"].as_f64().unwrap());
    assert_eq!(fdi["debounce"].as_integer().unwrap(), 2);
    assert_eq!(j["debounce"], 2);
    assert_eq!(j["runs"], 1000);
    let k = j["false_alarms"].as_u64().unwrap();
    assert!(text.contains(&format!("false alarms {k}/1000")), "{text}");
    let (lo, hi, ub) = (
        j["ci_low"].as_f64().unwrap(),
        j["ci_high"].as_f64().unwrap(),
        j["upper_bound"].as_f64().unwrap(),
    );
    assert!(
        ub <= 0.05 && lo <= j["rate"].as_f64().unwrap() && ub <= hi,
        "{j}"
    );
    assert!(text.contains(&format!("{ub:?} <= 0.05")), "{text}");
    // the file's campaign with those thresholds, per policy, in both forms
    for p in ["paper", "none"] {
        let d = &j["detection"]["policies"][p]["detection"];
        assert!(d["injected"].as_u64().unwrap() > 100, "{d}");
        let line = format!("# {p}: detected {}/{} faults", d["detected"], d["injected"]);
        assert!(text.contains(&line), "{line} in {text}");
    }

    // a fresh seed: the achieved rate at the scale lies in the stated interval
    let scale = j["scale"].as_f64().unwrap();
    let mut spec = spec_of(&short_noise(2));
    spec.seed = 12345;
    let fresh = false_alarm_scales(&spec, &CpuBackend::new(None).unwrap(), 0..4000).unwrap();
    let alarms = fresh.iter().filter(|&&s| s > scale).count();
    let rate = alarms as f64 / fresh.len() as f64;
    assert!(
        lo <= rate && rate <= hi,
        "fresh seed: {alarms}/4000 = {rate} outside [{lo}, {hi}]"
    );
    // and the printed thresholds give exactly those alarms in a campaign
    // run's decisions (policy none, no faults), on a few fresh runs
    let (t1, t2) = (j["r1"].as_f64().unwrap(), j["r2"].as_f64().unwrap());
    let steps = batch_config(&spec).template.total_steps();
    for r in 0..40 {
        let mut sim = sim_of(&spec, &fault_free(&spec, r), (t1, t2));
        record(&mut sim, steps);
        assert_eq!(any_declared(&sim), fresh[r as usize] > scale, "run {r}");
    }
}

#[test]
fn bad_inputs_exit_2_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let good = write_short(dir.path(), "good.toml", &short_noise(2));
    let long = write_short(dir.path(), "long.toml", &short_noise(65));
    let broken = write_short(
        dir.path(),
        "broken.toml",
        &short_noise(2).replace("runs = 200", "runs = \"many\""),
    );
    let base = |file: &str, extra: &[&str]| -> Vec<String> {
        ["campaign", "calibrate", file]
            .iter()
            .chain(extra)
            .map(|s| s.to_string())
            .collect()
    };
    let rate = ["--false-alarm-rate", "0.05"];
    let with =
        |more: &[&'static str]| -> Vec<&'static str> { rate.iter().chain(more).copied().collect() };
    let cases: Vec<(Vec<String>, &str)> = vec![
        (base(&good, &[]), "--false-alarm-rate"),
        (
            base(&good, &["--false-alarm-rate", "0"]),
            "--false-alarm-rate",
        ),
        (
            base(&good, &["--false-alarm-rate", "1"]),
            "--false-alarm-rate",
        ),
        (
            base(&good, &["--false-alarm-rate", "-0.01"]),
            "--false-alarm-rate",
        ),
        (
            base(&good, &["--false-alarm-rate", "1.5"]),
            "--false-alarm-rate",
        ),
        (
            base(&good, &["--false-alarm-rate", "nan"]),
            "--false-alarm-rate",
        ),
        (
            base(&good, &["--false-alarm-rate", "inf"]),
            "--false-alarm-rate",
        ),
        (
            base(&good, &["--false-alarm-rate", "often"]),
            "--false-alarm-rate",
        ),
        (base(&good, &with(&["--confidence", "0.5"])), "--confidence"),
        (base(&good, &with(&["--confidence", "1"])), "--confidence"),
        (base(&good, &with(&["--confidence", "0.2"])), "--confidence"),
        (
            base(&good, &with(&["--confidence", "-0.95"])),
            "--confidence",
        ),
        (base(&good, &with(&["--confidence", "x"])), "--confidence"),
        (base(&good, &with(&["--runs", "0"])), "--runs"),
        (base(&good, &with(&["--runs", "-3"])), "--runs"),
        // too few runs for the target: even no false alarm is not enough
        (base(&good, &with(&["--runs", "20"])), "--runs 20"),
        (base(&good, &with(&["--seed", "-1"])), "--seed"),
        (base(&good, &with(&["--threads", "0"])), "--threads"),
        (base(&long, &rate), "long.toml:42:12: fdi.debounce = 65"),
        (base(&broken, &rate), "broken.toml:9:"),
        (base("missing.toml", &rate), "missing.toml:1:1"),
    ];
    let before = tree(dir.path());
    for (args, expect) in &cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = platoon_in(dir.path(), &args, &[], None);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(expect),
            "{args:?}: {err:?} should name {expect:?}"
        );
        assert!(out.stdout.is_empty(), "{args:?}: nothing on stdout");
        assert_eq!(tree(dir.path()), before, "{args:?} wrote something");
    }
}
