//! Model parameters: a RobuCar-class vehicle, its four wheel drives, and the
//! platoon's interdistance law. Every value is SI. The paper does not publish
//! its values; these were chosen (and are documented in `docs/parameters.md`)
//! so that the seed's three scenarios show the reported behaviour.

use crate::Invalid;
use serde::{Deserialize, Serialize};

/// Parameters of one wheel drive (L1): DC motor, axle, wheel.
/// All are referred to the wheel (gear ratio folded in).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorParams {
    /// Winding resistance `R_m` [ohm].
    pub r_m: f64,
    /// Winding inductance `L_m` (the paper's `I_m`) [H].
    pub l_m: f64,
    /// Torque / back-EMF constant `k` (GY modulus) [N m / A = V s / rad].
    pub k: f64,
    /// Axle viscous friction `R_a` [N m s / rad].
    pub r_a: f64,
    /// Axle + wheel inertia `J_a` (the paper's `I_a`) [kg m^2].
    pub j_a: f64,
}

/// Parameters of the vehicle body and tyres (L1/L2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleParams {
    /// Mass `m` [kg].
    pub mass: f64,
    /// Yaw moment of inertia `J` [kg m^2].
    pub yaw_inertia: f64,
    /// Distance from the centre of mass to the front axle `a` [m].
    pub a: f64,
    /// Distance from the centre of mass to the rear axle `b` [m].
    pub b: f64,
    /// Half track `c` [m].
    pub c: f64,
    /// Footprint length [m].
    pub length: f64,
    /// Footprint width [m].
    pub width: f64,
    /// Wheel radius `rad` [m].
    pub wheel_radius: f64,
    /// Tyre-road friction coefficient `mu` [-].
    pub mu: f64,
    /// Gravity `g` [m/s^2].
    pub g: f64,
    /// Longitudinal slip R-element `C_x`: force per longitudinal slip speed [N s/m].
    pub c_x: f64,
    /// Lateral slip R-element `C_y`: force per lateral slip speed [N s/m].
    pub c_y: f64,
    /// Rolling-resistance coefficient `c_rr` [-].
    pub c_rr: f64,
    /// Aerodynamic coefficient `c_aero` = 1/2 rho C_d A [kg/m].
    pub c_aero: f64,
    /// Speed scale of the smooth rolling resistance `tanh(vx / v_eps)` [m/s].
    pub v_eps: f64,
    /// Wheel drives (the same nominal values for the four wheels).
    pub motor: MotorParams,
}

/// The platoon (L2): size, interdistance law, leader's drive and road.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlatoonParams {
    /// Number of vehicles `n`.
    pub vehicles: usize,
    /// Reference interdistance `s_ref`, centre to centre [m].
    pub s_ref: f64,
    /// Virtual spring `K_s` [V/m].
    pub k_s: f64,
    /// Virtual dashpot `B_s` [V s/m].
    pub b_s: f64,
    /// Lowest follower voltage `U_min` [V] (negative: the drives can brake actively).
    pub u_min: f64,
    /// Highest follower voltage `U_max` (the supply) [V].
    pub u_max: f64,
    /// Leader's cruise voltage `U_lead` [V].
    pub u_lead: f64,
    /// Initial centre-to-centre gaps `X_v - X_{v+1}`, one per follower [m].
    pub initial_gaps: Vec<f64>,
    /// Lane width [m].
    pub lane_width: f64,
    /// Extra steering angle `alpha_e` of a vehicle leaving the platoon (front wheels) [rad].
    pub alpha_e: f64,
    /// Reach of each vehicle's forward range sensor [m]: the largest X gap
    /// (centre to centre) at which it sees a vehicle ahead
    /// (`model::platoon::sees`).
    #[serde(default = "default_range")]
    pub range: f64,
}

/// The range sensor's default reach [m]: a long-range automotive radar's.
fn default_range() -> f64 {
    150.0
}

/// How far from its default (either way) a parameter may be set: beyond it
/// the value is taken for a typo or a unit slip, not for a vehicle.
pub const PLAUSIBLE_FACTOR: f64 = 1e3;

/// Largest voltage magnitude of the drives' limits and the lead voltage [V].
pub const MAX_VOLTAGE: f64 = 1000.0;

/// Largest initial gap [m].
pub const MAX_GAP: f64 = 10_000.0;

/// Every parameter of one run.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    pub vehicle: VehicleParams,
    pub platoon: PlatoonParams,
}

impl Default for MotorParams {
    fn default() -> Self {
        MotorParams {
            r_m: 2.08,
            l_m: 0.010,
            k: 2.40,
            r_a: 0.05,
            j_a: 0.5,
        }
    }
}

impl Default for VehicleParams {
    fn default() -> Self {
        let (mass, length, width) = (350.0, 1.9, 1.2);
        VehicleParams {
            mass,
            // uniform slab of the footprint: m (l^2 + w^2) / 12
            yaw_inertia: mass * (length * length + width * width) / 12.0,
            a: 0.6,
            b: 0.6,
            c: 0.5,
            length,
            width,
            wheel_radius: 0.3,
            mu: 0.8,
            g: 9.81,
            c_x: 3000.0,
            c_y: 1000.0,
            c_rr: 0.02,
            c_aero: 0.72,
            v_eps: 0.1,
            motor: MotorParams::default(),
        }
    }
}

impl Default for PlatoonParams {
    fn default() -> Self {
        PlatoonParams {
            vehicles: 4,
            s_ref: 5.0,
            k_s: 8.0,
            b_s: 2.0,
            u_min: -72.0,
            u_max: 72.0,
            u_lead: 60.0,
            initial_gaps: vec![7.0, 3.5, 6.5],
            lane_width: 3.5,
            alpha_e: 0.1,
            range: default_range(),
        }
    }
}

impl Params {
    /// What the mission monitors need of the vehicles and the lane.
    pub fn geometry(&self) -> crate::mission::Geometry {
        crate::mission::Geometry {
            length: self.vehicle.length,
            width: self.vehicle.width,
            lane_width: self.platoon.lane_width,
        }
    }

    /// Checks physical sanity; the message names the offending parameter.
    pub fn validate(&self) -> Result<(), Invalid> {
        let v = &self.vehicle;
        let m = &v.motor;
        let positive = [
            ("vehicle.mass", v.mass),
            ("vehicle.yaw_inertia", v.yaw_inertia),
            ("vehicle.a", v.a),
            ("vehicle.b", v.b),
            ("vehicle.c", v.c),
            ("vehicle.length", v.length),
            ("vehicle.width", v.width),
            ("vehicle.wheel_radius", v.wheel_radius),
            ("vehicle.mu", v.mu),
            ("vehicle.g", v.g),
            ("vehicle.c_x", v.c_x),
            ("vehicle.c_y", v.c_y),
            ("vehicle.v_eps", v.v_eps),
            ("vehicle.motor.r_m", m.r_m),
            ("vehicle.motor.l_m", m.l_m),
            ("vehicle.motor.k", m.k),
            ("vehicle.motor.j_a", m.j_a),
            ("platoon.s_ref", self.platoon.s_ref),
            ("platoon.lane_width", self.platoon.lane_width),
            ("platoon.range", self.platoon.range),
        ];
        // the defaults, for the plausible range of each value
        let d = Params::default();
        let named = |p: &Params| -> serde_json::Value { serde_json::to_value(p).expect("params") };
        let defaults = named(&d);
        let default_of = |name: &str| -> f64 {
            let mut v = &defaults;
            for part in name.split('.') {
                v = &v[part];
            }
            v.as_f64().unwrap_or(f64::NAN)
        };
        let plausible = |name: &str, x: f64| -> Result<(), Invalid> {
            let def = default_of(name);
            let (lo, hi) = (def / PLAUSIBLE_FACTOR, def * PLAUSIBLE_FACTOR);
            if x > hi || (x > 0.0 && x < lo) {
                return Err(Invalid::new(
                    name,
                    format!(
                        "{name} {x} is outside the plausible range [{lo:e}, {hi:e}] \
                         ({PLAUSIBLE_FACTOR:e} times the default {def} either way)"
                    ),
                ));
            }
            Ok(())
        };
        for (name, x) in positive {
            if !(x.is_finite() && x > 0.0) {
                return Err(Invalid::new(
                    name,
                    format!("{name} must be a positive number, got {x}"),
                ));
            }
            plausible(name, x)?;
        }
        for (name, x) in [
            ("vehicle.c_rr", v.c_rr),
            ("vehicle.c_aero", v.c_aero),
            ("vehicle.motor.r_a", m.r_a),
            ("platoon.k_s", self.platoon.k_s),
            ("platoon.b_s", self.platoon.b_s),
        ] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(Invalid::new(
                    name,
                    format!("{name} must be a non-negative number, got {x}"),
                ));
            }
            plausible(name, x)?;
        }
        for (name, x) in [
            ("platoon.u_min", self.platoon.u_min),
            ("platoon.u_max", self.platoon.u_max),
            ("platoon.u_lead", self.platoon.u_lead),
        ] {
            if !(x.is_finite() && x.abs() <= MAX_VOLTAGE) {
                return Err(Invalid::new(
                    name,
                    format!(
                        "{name} must be a voltage between -{MAX_VOLTAGE} and {MAX_VOLTAGE} V, got {x}"
                    ),
                ));
            }
        }
        let a = self.platoon.alpha_e;
        if !(a.is_finite() && a.abs() < std::f64::consts::FRAC_PI_2) {
            return Err(Invalid::new(
                "platoon.alpha_e",
                format!("platoon.alpha_e must be a steering angle in (-pi/2, pi/2) rad, got {a}"),
            ));
        }
        let p = &self.platoon;
        if p.vehicles == 0 || p.vehicles > crate::model::MAX_VEHICLES {
            return Err(Invalid::new(
                "platoon.vehicles",
                format!(
                    "platoon.vehicles must be between 1 and {}, got {}",
                    crate::model::MAX_VEHICLES,
                    p.vehicles
                ),
            ));
        }
        if p.initial_gaps.len() != p.vehicles - 1 {
            return Err(Invalid::new(
                "platoon.initial_gaps",
                format!(
                    "platoon.initial_gaps needs one gap per follower ({}), got {}",
                    p.vehicles - 1,
                    p.initial_gaps.len()
                ),
            ));
        }
        if let Some(g) = p
            .initial_gaps
            .iter()
            .find(|g| !(g.is_finite() && **g > v.length && **g <= MAX_GAP))
        {
            return Err(Invalid::new(
                "platoon.initial_gaps",
                format!(
                "platoon.initial_gaps: every gap must exceed the vehicle length {} m and be at most {MAX_GAP} m, got {g}",
                v.length),
            ));
        }
        if p.range <= p.s_ref {
            return Err(Invalid::new(
                "platoon.range",
                format!(
                "platoon.range ({} m) must exceed platoon.s_ref ({} m): a follower must see the vehicle it keeps its gap to",
                p.range, p.s_ref),
            ));
        }
        if p.u_min.is_nan() || p.u_max.is_nan() || p.u_min >= p.u_max {
            return Err(Invalid::new(
                "platoon.u_min",
                format!(
                    "platoon.u_min ({}) must be below platoon.u_max ({})",
                    p.u_min, p.u_max
                ),
            ));
        }
        Ok(())
    }

    /// Every parameter by its dotted name, SI units, for `summary.json`.
    pub fn named(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("params serialise")
    }

    /// Largest eigenvalue modulus of the linearised vehicle model over its
    /// operating points [1/s] (see [`crate::model::stability`]).
    pub fn fastest_rate(&self) -> f64 {
        crate::model::stability::step_limit(self).fastest_rate
    }

    /// Largest stable RK4 step for this parameter set [s]: the eigenvalues of
    /// the linearised vehicle model against RK4's stability region.
    pub fn rk4_stability_limit(&self) -> f64 {
        crate::model::stability::step_limit(self).dt_max
    }
}
