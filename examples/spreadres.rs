use platoon::campaign::{CampaignSpec, sampling::draw_run};
use platoon::sim::{PlatoonSim};
fn main() {
    let spec = CampaignSpec::load(std::path::Path::new(&std::env::args().nth(1).unwrap())).unwrap();
    let mut mx = [0.0f64; 2]; let mut mx_late = [0.0f64;2];
    for run in 0..spec.runs {
        let d = draw_run(&spec, run);
        let mut rs = spec.run_template(platoon::reconfig::Policy::None);
        rs.plant = Some(d.plant.clone());
        rs.noise = Some(platoon::sim::SensorNoise{current_std: spec.noise.current_std_a, speed_std: spec.noise.speed_std_rad_s, seed: spec.seed, run});
        let mut sim = PlatoonSim::<f64>::new(&rs);
        for _ in 0..rs.total_steps() { sim.step(); if sim.is_diagnosis_sample() { for v in 0..sim.vehicles() { for j in 0..4 { let (a,b)=sim.residual(v,j); mx[0]=mx[0].max(a.abs()); mx[1]=mx[1].max(b.abs()); if sim.time()>1.0 { mx_late[0]=mx_late[0].max(a.abs()); mx_late[1]=mx_late[1].max(b.abs()); } } } } }
    }
    println!("max |r1|,|r2| all {:?} after 1 s {:?}", mx, mx_late);
}
