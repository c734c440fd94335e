use platoon::sim::*;
fn main() {
    for name in ScenarioName::ALL {
        let s = ScenarioSpec::seed(name);
        let a = run_scenario::<f64>(&s).unwrap();
        let b = run_scenario::<f32>(&s).unwrap();
        let dx: Vec<f64> = a.final_x.iter().zip(&b.final_x).map(|(x,y)| (x-y).abs()).collect();
        println!("{}: dX {:?} det64 {:?} det32 {:?} out {:?}/{:?}", name.name(), dx, a.detections.iter().map(|d|d.t).collect::<Vec<_>>(), b.detections.iter().map(|d|d.t).collect::<Vec<_>>(), a.outcome, b.outcome);
    }
}
