//! Every shipped campaign (campaigns/*.toml) answers its own question: its
//! fault-free twins succeed (at most `TWIN_FAILURE_SHARE` of them fail, the
//! share above which `campaign run` warns), and its policies differ where
//! its description (the comment at its top, docs/campaigns.md) says they
//! do. Each runs with fewer runs than shipped, the same physics.

use crate::common::*;
use platoon::campaign::summary::{PolicySummary, TWIN_FAILURE_SHARE};
use platoon::reconfig::ReconfigurationPolicy;

/// The shipped files and the runs each is checked on.
const SHIPPED: [(&str, u64); 7] = [
    ("campaigns/quick.toml", 24),
    ("campaigns/paper.toml", 24),
    ("campaigns/coverage.toml", 48),
    ("campaigns/policies.toml", 60),
    ("campaigns/noise.toml", 40),
    ("campaigns/rare.toml", 40),
    ("campaigns/string.toml", 2),
];

fn of<'a>(e: &'a Evaluated, p: &str) -> &'a PolicySummary {
    &e.policies
        .iter()
        .find(|(q, _)| q.name() == p)
        .unwrap_or_else(|| panic!("no policy {p}"))
        .1
}

/// `a`'s attributable failure rate is below `b`'s: the paired 95 %
/// interval of the difference lies below 0.
fn fails_less(e: &Evaluated, a: &str, b: &str) {
    let d = of(e, a).attributable_vs[b];
    assert!(
        d.ci_high < 0.0,
        "{}: {a} should fail less than {b} (attributable failures): {d:?}",
        e.spec.name
    );
}

fn evaluated(path: &str, runs: u64) -> Evaluated {
    let mut spec = load(path);
    spec.runs = runs;
    let e = evaluate(spec);
    let t = e.policies[0].1.twins;
    assert!(
        t.failed_share <= TWIN_FAILURE_SHARE,
        "{path}: its fault-free twins fail: {t:?}"
    );
    let (lateral, spread) = (
        e.spec.lateral.is_some(),
        e.spec.spread != Default::default(),
    );
    assert_eq!(t.warning(lateral, spread), None, "{path}");
    for (p, s) in &e.policies {
        eprintln!(
            "{path}: {:<16} success {:.3}, attributable failure {}/{}, mean progress {:.4}",
            p.name(),
            s.success.rate,
            s.attributable_failure.k,
            s.attributable_failure.n,
            s.progress_ratio.mean
        );
    }
    e
}

#[test]
fn every_shipped_campaign_is_checked() {
    let mut files: Vec<String> =
        std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/campaigns"))
            .unwrap()
            .map(|e| format!("campaigns/{}", e.unwrap().file_name().to_string_lossy()))
            .filter(|f| f.ends_with(".toml"))
            .collect();
    files.sort();
    let mut checked: Vec<String> = SHIPPED.iter().map(|(f, _)| f.to_string()).collect();
    checked.sort();
    assert_eq!(files, checked, "a shipped campaign without its check here");
}

/// quick.toml, coverage.toml and noise.toml make no claim about the
/// policies (one fault per run, detection and coverage): their twins
/// succeed.
#[test]
fn quick_coverage_and_noise_have_twins_that_succeed() {
    for (f, runs) in [SHIPPED[0], SHIPPED[2], SHIPPED[4]] {
        evaluated(f, runs);
    }
}

/// policies.toml: open loop, removing the vehicle is the best policy, the
/// paper's beats doing nothing, freeing only the faulty wheel is little
/// better than doing nothing (docs/campaigns.md).
#[test]
fn policies_toml_ranks_remove_vehicle_first_open_loop() {
    let (f, runs) = SHIPPED[3];
    let e = evaluated(f, runs);
    fails_less(&e, "remove-vehicle", "none");
    fails_less(&e, "remove-vehicle", "free-faulty-only");
    fails_less(&e, "remove-vehicle", "paper");
    fails_less(&e, "paper", "none");
    fails_less(&e, "paper", "free-faulty-only");
}

/// paper.toml: the seed's fault across the manufacturing spread, with lane
/// keeping (open loop the spread alone takes every twin out of the lane):
/// every policy keeps the lane, and they differ in progress: removing the
/// leader least behind, then freeing only its faulty wheel, then the
/// paper's Case I, and doing nothing last.
#[test]
fn paper_toml_twins_keep_the_lane_and_the_policies_differ_in_progress() {
    let (f, runs) = SHIPPED[1];
    let e = evaluated(f, runs);
    for (p, s) in &e.policies {
        assert_eq!(s.attributable_failure.k, 0, "{}", p.name());
    }
    let order = ["remove-vehicle", "free-faulty-only", "paper", "none"];
    for w in order.windows(2) {
        // run by run on the same draws: the first ahead of the second
        let (a, b) = (
            e.spec
                .policies
                .iter()
                .position(|p| p.name() == w[0])
                .unwrap(),
            e.spec
                .policies
                .iter()
                .position(|p| p.name() == w[1])
                .unwrap(),
        );
        for rows in &e.rows {
            assert!(
                rows[a].progress_ratio > rows[b].progress_ratio + 0.01,
                "run {}: {} {} against {} {}",
                rows[a].run,
                w[0],
                rows[a].progress_ratio,
                w[1],
                rows[b].progress_ratio
            );
        }
    }
}

/// rare.toml: its plain runs' twins succeed; its failure under `paper` is
/// rare (none in the plain runs checked), yet the cross-entropy adaptation
/// reaches it (its last stage's level is 0) and the final stage finds it
/// (a positive estimate for `paper`), on a budget cut to a few thousand
/// runs. (Its estimate against plain Monte Carlo: BENCHMARKS.md.)
#[test]
fn rare_toml_reaches_the_rare_failure_of_paper() {
    let (f, runs) = SHIPPED[5];
    let e = evaluated(f, runs);
    assert_eq!(of(&e, "paper").outcomes["failed"], 0, "not rare");
    let mut spec = e.spec.clone();
    let rare = spec.rare.as_mut().expect("rare.toml has [rare]");
    rare.ce.stage_runs = 500;
    rare.max_runs = 1000;
    let backend = platoon::engine::cpu::CpuBackend::new(None).unwrap();
    let cancel = std::sync::atomic::AtomicBool::new(false);
    let r = platoon::campaign::rare::run_rare(
        &spec,
        &backend,
        &cancel,
        &mut |_, _, _| {},
        &mut platoon::campaign::rare::NoStore,
    )
    .unwrap();
    eprintln!("{:?}", r.stages);
    assert_eq!(r.stages.last().unwrap().level, 0.0, "{:?}", r.stages);
    let paper = &r.policies[0];
    assert_eq!(paper.policy.name(), "paper");
    assert!(
        paper.estimate.hits > 0 && paper.estimate.estimate > 0.0,
        "{paper:?}"
    );
}

/// string.toml measures how the lead manoeuvre travels down a fault-free
/// platoon: every run is nominal, the leader follows nobody (no spacing
/// error), every follower's error reaches the amplification's floor (so
/// the amplification is defined), nobody closes in to a collision; its
/// figures are printed, not held to a verdict (docs/model.md, string
/// stability: what the default law does is a finding, not a target).
#[test]
fn string_toml_measures_the_lead_manoeuvre_down_the_platoon() {
    let e = evaluated("campaigns/string.toml", 2);
    let s = of(&e, "paper");
    assert_eq!(s.outcomes["nominal"], 2, "{:?}", s.outcomes);
    let st = &s.string;
    let by_vehicle = &st.spacing_error_by_vehicle_m;
    assert_eq!(by_vehicle.len(), 8);
    assert_eq!(by_vehicle[0], 0.0, "the leader follows nobody");
    assert!(
        by_vehicle[1..]
            .iter()
            .all(|&e| e >= platoon::mission::AMPLIFICATION_FLOOR_M),
        "{by_vehicle:?}"
    );
    assert_eq!(st.amplification.distribution.n, 2, "{st:?}");
    assert!(st.min_ttc_s.extreme > 0.0, "{st:?}");
    eprintln!(
        "string.toml: peak spacing error by vehicle {by_vehicle:?} m; amplification {:.4} \
         (runs above 1: {}); min TTC {:.3} s; last vehicle undershoot {:.4} m/s, overshoot \
         {:.4} m/s",
        st.amplification.extreme,
        st.amplified_runs,
        st.min_ttc_s.extreme,
        st.speed_undershoot_m_s.extreme,
        st.speed_overshoot_m_s.extreme
    );
}
