use platoon::sim::*;
fn main() {
    for name in ScenarioName::ALL {
        let spec = ScenarioSpec::seed(name);
        let t0 = std::time::Instant::now();
        let r = run_scenario::<f64>(&spec).unwrap();
        println!("== {} ({:.2}s) outcome {:?} ref {:.2}", name.name(), t0.elapsed().as_secs_f64(), r.outcome, r.reference_distance);
        println!("final_x {:?}", r.final_x);
        println!("mission {:?}", r.mission);
        println!("monitor {:?}", r.monitor);
        println!("max residual {:?}", r.max_residual);
        println!("detections {:?}", &r.detections[..r.detections.len().min(6)]);
        println!("reconf {:?}", r.reconfigurations);
        if let Some(e) = r.energy { println!("energy imbalance {:.3e} supplied {:.0}", e.relative_imbalance(), e.supplied); }
        let ts = &r.timeseries;
        for g in ["gap1","gap2","gap3","veh1.Y","veh1.vx"] {
            let c = ts.column(g).unwrap();
            let mn = c.iter().cloned().fold(f64::INFINITY, f64::min);
            let mx = c.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            println!("{g}: start {:.3} min {:.3} max {:.3} end {:.3} @10s {:.3}", c[0], mn, mx, c[c.len()-1], c[1000.min(c.len()-1)]);
        }
    }
}
