use platoon::sim::*;
fn main() {
    let r = run_scenario::<f64>(&ScenarioSpec::seed(ScenarioName::Normal)).unwrap();
    let ts = &r.timeseries;
    for v in 1..=4 { for j in 1..=4 { for q in ["r1","r2"] {
        let c = ts.column(&format!("veh{v}.wheel{j}.{q}")).unwrap();
        let (k, m) = c.iter().enumerate().fold((0,0.0f64), |(bk,bm),(k,x)| if x.abs()>bm {(k,x.abs())} else {(bk,bm)});
        let late = c.iter().skip(100).fold(0.0f64, |m,x| m.max(x.abs()));
        println!("veh{v} w{j} {q}: max {m:.4} at t={:.2}; max after 1s {late:.5}", ts.rows[k][0]);
    }}}
}
