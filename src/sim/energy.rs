//! Power balance of the bond graph: a check that catches sign and frame errors.
//!
//! Supplied electrical power `sum U i` must equal the winding (`R_m i^2`),
//! axle (`R_a w^2`), slip (`F_l x_s + F_c y_s`), fault-drag and road-resistance
//! (`F_res vx`) losses plus the rate of change of kinetic
//! (`m (vx^2 + vy^2)/2 + J r^2/2 + sum J_a w^2/2`) and magnetic (`sum L_m i^2 / 2`) energy.

use crate::model::vehicle::{
    resistance, wheel_tyre, VehicleConsts, VehicleInputs, I0, NS, VX, VY, W0, YAW,
};
use crate::model::wheel::drag_sign;
use crate::real::Real;
use serde::Serialize;

/// Instantaneous power flows of one vehicle [W].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PowerFlows {
    pub supplied: f64,
    pub winding: f64,
    pub axle: f64,
    pub slip: f64,
    pub drag: f64,
    pub road: f64,
}

impl PowerFlows {
    fn add_scaled(&mut self, o: &PowerFlows, h: f64) {
        self.supplied += h * o.supplied;
        self.winding += h * o.winding;
        self.axle += h * o.axle;
        self.slip += h * o.slip;
        self.drag += h * o.drag;
        self.road += h * o.road;
    }
}

pub fn vehicle_power<R: Real>(
    vc: &VehicleConsts<R>,
    inp: &VehicleInputs<R>,
    s: &[R; NS],
) -> PowerFlows {
    let mut p = PowerFlows::default();
    for j in 0..4 {
        let (i, w) = (s[I0 + j].f64(), s[W0 + j].f64());
        let (f_l, f_c, xs, ys) = wheel_tyre(vc, inp, s, j);
        p.supplied += inp.u[j].f64() * i;
        p.winding += inp.drive[j].r_m.f64() * i * i;
        p.axle += inp.drive[j].r_a.f64() * w * w;
        p.slip += (f_l * xs + f_c * ys).f64();
        p.drag += (inp.tau_f[j] * drag_sign(s[W0 + j])).f64() * w;
    }
    p.road = (resistance(vc, s[VX]) * s[VX]).f64();
    p
}

/// Stored energy of one vehicle [J]: (kinetic, magnetic).
pub fn vehicle_energy<R: Real>(
    vc: &VehicleConsts<R>,
    inp: &VehicleInputs<R>,
    s: &[R; NS],
) -> (f64, f64) {
    let m = vc.mass.f64();
    let (vx, vy, r) = (s[VX].f64(), s[VY].f64(), s[YAW].f64());
    let mut kin = 0.5 * m * (vx * vx + vy * vy) + 0.5 * vc.yaw_inertia.f64() * r * r;
    let mut mag = 0.0;
    for j in 0..4 {
        let (i, w) = (s[I0 + j].f64(), s[W0 + j].f64());
        kin += 0.5 * inp.drive[j].j_a.f64() * w * w;
        mag += 0.5 * inp.drive[j].l_m.f64() * i * i;
    }
    (kin, mag)
}

/// Energies integrated over a run (trapezoidal in the step), summed over vehicles [J].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct EnergyAudit {
    /// The integrals of the power flows [J].
    pub energy: PowerFlows,
    pub kinetic_start: f64,
    pub kinetic_end: f64,
    pub magnetic_start: f64,
    pub magnetic_end: f64,
}

impl EnergyAudit {
    /// Adds one step: `before`/`after` are the flows at its two ends.
    pub fn add_step(&mut self, before: &PowerFlows, after: &PowerFlows, dt: f64) {
        self.energy.add_scaled(before, 0.5 * dt);
        self.energy.add_scaled(after, 0.5 * dt);
    }

    /// Losses plus the change of stored energy [J].
    pub fn accounted(&self) -> f64 {
        let e = &self.energy;
        e.winding
            + e.axle
            + e.slip
            + e.drag
            + e.road
            + (self.kinetic_end - self.kinetic_start)
            + (self.magnetic_end - self.magnetic_start)
    }

    /// `(supplied - accounted) / supplied`.
    pub fn relative_imbalance(&self) -> f64 {
        (self.energy.supplied - self.accounted()) / self.energy.supplied
    }
}
