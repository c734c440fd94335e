#![cfg(feature = "gpu")]
use platoon::campaign::{runner::batch_config, sampling::draw_run, CampaignSpec};
use platoon::engine::{cpu::run_lane, Lane};
use std::path::Path;

#[test]
fn tmp_cpu_speed() {
    let spec = CampaignSpec::load(Path::new("campaigns/coverage.toml")).unwrap();
    let cfg = batch_config(&spec);
    let d = draw_run(&spec, 0);
    let t = std::time::Instant::now();
    let lane = Lane {
        draw: &d,
        policy: Some(platoon::reconfig::Policy::Paper),
    };
    let m = run_lane(&cfg, &lane);
    let s = t.elapsed().as_secs_f64();
    eprintln!("{m:?} {s} s, {} veh-steps/s", 4.0 * 30000.0 / s);
}
