use platoon::sim::*;
fn main() {
    let s = ScenarioSpec::seed(ScenarioName::Normal);
    let a = run_scenario::<f64>(&s).unwrap();
    let b = run_scenario::<f32>(&s).unwrap();
    let xa = a.timeseries.column("veh1.X").unwrap(); let xb = b.timeseries.column("veh1.X").unwrap();
    let va = a.timeseries.column("veh1.vx").unwrap(); let vb = b.timeseries.column("veh1.vx").unwrap();
    let wa = a.timeseries.column("veh1.wheel1.w").unwrap(); let wb = b.timeseries.column("veh1.wheel1.w").unwrap();
    for k in [1, 10, 100, 300, 500, 1000, 2000, 3000, 4000, 5000, 6000] {
        println!("t {:.2} dX {:.3e} dvx {:.3e} dw {:.3e} vx {:.6}", a.timeseries.rows[k][0], xb[k]-xa[k], vb[k]-va[k], wb[k]-wa[k], va[k]);
    }
}
