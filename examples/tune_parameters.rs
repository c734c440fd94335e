//! How the drive's `k` and `R_m` were chosen (docs/parameters.md): a grid of
//! the normal leader's 60 s distance and the Case I leader's, to match the
//! paper's 375 m and 339 m.
//!
//!     cargo run --release --example tune_parameters -- K_LO K_HI R_LO R_HI N

use platoon::sim::scenario::leader_distance;
use platoon::sim::{ScenarioName, ScenarioSpec};

fn main() {
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let [k0, k1, r0, r1, n] = args[..] else {
        eprintln!("usage: tune_parameters K_LO K_HI R_LO R_HI N");
        std::process::exit(2);
    };
    let n = n.max(1.0) as usize;
    let at = |lo: f64, hi: f64, i: usize| lo + (hi - lo) * i as f64 / (n - 1).max(1) as f64;
    for a in 0..n {
        for b in 0..n {
            let (k, r) = (at(k0, k1, a), at(r0, r1, b));
            let mut normal = ScenarioSpec::seed(ScenarioName::Normal);
            normal.run.params.vehicle.motor.k = k;
            normal.run.params.vehicle.motor.r_m = r;
            let mut reconf = ScenarioSpec::seed(ScenarioName::Reconfigured);
            reconf.run.params = normal.run.params.clone();
            let dn = leader_distance::<f64>(&normal.run);
            let dr = leader_distance::<f64>(&reconf.run);
            println!(
                "k {k:.4} R_m {r:.4}: normal {dn:.2} m, Case I {dr:.2} m, ratio {:.4}",
                dr / dn
            );
        }
    }
}
