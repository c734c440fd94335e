use platoon::sim::*;
use platoon::sim::scenario::leader_distance;
fn main() {
    let args: Vec<f64> = std::env::args().skip(1).map(|a| a.parse().unwrap()).collect();
    let (k0, k1, r0, r1, n) = (args[0], args[1], args[2], args[3], args[4] as usize);
    for a in 0..n { for b in 0..n {
        let k = k0 + (k1-k0)*a as f64/((n-1).max(1)) as f64;
        let r = r0 + (r1-r0)*b as f64/((n-1).max(1)) as f64;
        let mut s = ScenarioSpec::seed(ScenarioName::Normal);
        s.run.params.vehicle.motor.k = k; s.run.params.vehicle.motor.r_m = r;
        let dn = leader_distance::<f64>(&s.run);
        let mut s2 = ScenarioSpec::seed(ScenarioName::Reconfigured);
        s2.run.params = s.run.params.clone();
        let dr = leader_distance::<f64>(&s2.run);
        println!("k {k:.4} R {r:.4} normal {dn:.2} reconf {dr:.2} ratio {:.4}", dr/dn);
    }}
}
