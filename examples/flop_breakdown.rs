//! FLOPs of the kernel's parts, from the counting float (BENCHMARKS.md).
use platoon::engine::flops::{counted, reset, Counted};
use platoon::model::vehicle::{vehicle_derivatives, VehicleConsts, VehicleInputs, NS};
use platoon::model::wheel::WheelDrive;
use platoon::real::Arith;

fn main() {
    let p = platoon::model::Params::default();
    let vc = VehicleConsts::<Counted>::from_params(&p.vehicle);
    let d = WheelDrive::<Counted>::from_params(&p.vehicle.motor);
    let inp = VehicleInputs {
        drive: [d; 4],
        u: [Counted::c(60.0); 4],
        tau_f: [Counted::c(0.0); 4],
        alpha: [Counted::c(0.0); 4],
        cos_alpha: [Counted::c(1.0); 4],
        sin_alpha: [Counted::c(0.0); 4],
        inv_l_m: [Counted::c(1.0) / d.l_m; 4],
        inv_j_a: [Counted::c(1.0) / d.j_a; 4],
    };
    let mut s = [Counted::c(0.1); NS];
    s[8] = Counted::c(6.0);
    reset();
    let _ = vehicle_derivatives(&vc, &inp, &s);
    let der = counted();
    let spec = platoon::sim::ScenarioSpec::seed(platoon::sim::ScenarioName::Normal).run;
    let total = platoon::engine::flops::flops_per_vehicle_step(&spec, spec.lane_inputs(), 1000);
    println!(
        "vehicle_derivatives: {der} FLOP; x4 RK4 stages = {}; whole step per vehicle: {total:.0}",
        4 * der
    );
}
