//! Buffer layouts shared by the host and `shaders/kernel.wgsl`: what one
//! lane's input, state and output words hold, how the host fills them from a
//! [`Lane`], and how it turns the output back into [`LaneMetrics`].
//!
//! Every buffer is an array of 32-bit words (`u32`, or `f32` bits). The WGSL
//! structs are made of 4-byte scalars only, so their layout is plain
//! declaration order with no padding but the explicit `_pad` fields; the
//! sizes below are checked against naga's layout of the compiled kernel
//! (`gpu_backend::tests::sizes_match_the_wgsl_structs`).
//!
//! | WGSL struct   | words                         | holds                                   |
//! |---------------|-------------------------------|-----------------------------------------|
//! | `Campaign`    | 61                            | constants shared by all lanes           |
//! | `LaneInput`   | 8 + 20 n + 16 `MAX_FAULTS`     | run, policy, noise flag, plant, faults  |
//! | `Fault`       | 16                            | one fault, times as step counts         |
//! | `LaneState`   | 8 + 32 n + 64 n                | step, monitors, split states, ARR windows, decisions |
//! | `LaneOutput`  | 12 + 4 n                      | the lane's metrics                      |
//!
//! (`n` vehicles.) Times never travel as floats: the host converts each f64
//! instant into the first step `k` with `k dt >= t` (what the CPU's f64
//! comparisons at `t = k dt` give), and the kernel reports steps, which the
//! host multiplies by `dt` in f64 exactly as `PlatoonSim::time` does.

use super::{BatchConfig, Lane, LaneMetrics};
use crate::faults::{Component, Fault, Profile, SensorMode};
use crate::model::platoon::Interdistance;
use crate::model::vehicle::VehicleConsts;
use crate::model::wheel::WheelDrive;
use crate::{Error, Result};

/// Faults per lane the input buffer holds (`MAX_FAULTS` in faults.wgsl); a
/// campaign draws at most 16 per platoon.
pub const MAX_FAULTS: usize = 16;
/// Words of one `Fault`.
pub const FAULT_WORDS: usize = 16;
/// Words of one `WheelDrive` (`r_m, l_m, k, r_a, j_a`).
pub const WHEEL_DRIVE_WORDS: usize = 5;
/// Words before `LaneInput::plant`.
pub const LANE_INPUT_HEADER_WORDS: usize = 8;
/// Words of one `VehicleState`: split `hi[14]`, `lo[14]`, `freed`, `removed`, 2 pad.
pub const VEHICLE_STATE_WORDS: usize = 32;
/// Words of one `WheelState`: `ArrWindow` (11), decision (2), `declared`, 2 pad.
pub const WHEEL_STATE_WORDS: usize = 16;
/// Words before `LaneState::vehicles`.
pub const LANE_STATE_HEADER_WORDS: usize = 8;
/// Words before `LaneOutput::declared`.
pub const LANE_OUTPUT_HEADER_WORDS: usize = 12;
/// Words of the `Campaign` buffer.
pub const CAMPAIGN_WORDS: usize = 61;
/// Words of `VehicleConsts`.
pub const VEHICLE_CONSTS_WORDS: usize = 12;
/// Points of the leader's voltage profile the campaign buffer holds
/// (`LeadProfile::MAX_POINTS`).
pub const LEAD_POINTS: usize = 8;
/// Words of the `Dispatch` uniform.
pub const DISPATCH_WORDS: usize = 4;
/// "Never" for a step (`NONE` in the kernel).
pub const NEVER: u32 = u32::MAX;

/// `Campaign` fields.
pub mod campaign {
    pub const VC: usize = 0;
    pub const NOMINAL: usize = 12;
    pub const LAW: usize = 17;
    pub const THRESHOLDS: usize = 22;
    pub const DT: usize = 25;
    pub const TOTAL_STEPS: usize = 26;
    pub const STEPS_PER_SAMPLE: usize = 27;
    pub const SEED_LO: usize = 28;
    pub const SEED_HI: usize = 29;
    pub const NOISE_STD_I: usize = 30;
    pub const NOISE_STD_W: usize = 31;
    pub const ALPHA_E: usize = 32;
    pub const COS_ALPHA_E: usize = 33;
    pub const SIN_ALPHA_E: usize = 34;
    pub const HALF_LENGTH: usize = 35;
    pub const HALF_WIDTH: usize = 36;
    pub const HALF_LANE_WIDTH: usize = 37;
    pub const FOOTPRINT_R2: usize = 38;
    pub const LEAD_N: usize = 39;
    pub const LEAD_K: usize = 40;
    pub const LEAD_U: usize = 48;
    pub const K_OVER_RAD: usize = 56;
    pub const LATERAL: usize = 57;
    pub const K_Y: usize = 58;
    pub const K_THETA: usize = 59;
    pub const MAX_STEER: usize = 60;
}

/// `LaneInput` header fields.
pub mod input {
    pub const RUN_LO: usize = 0;
    pub const RUN_HI: usize = 1;
    pub const POLICY: usize = 2;
    pub const NOISE: usize = 3;
    pub const N_FAULTS: usize = 4;
}

/// `LaneState` header fields.
pub mod state {
    pub const K: usize = 0;
    pub const DIVERGED: usize = 1;
    pub const COLLISION_K: usize = 2;
    pub const DEPARTURE_K: usize = 3;
    pub const CASES: usize = 4;
    pub const MIN_GAP: usize = 5;
    pub const MAX_ABS_Y: usize = 6;
    /// `hi[X]` within a `VehicleState` (`X` = 11).
    pub const HI_X: usize = 11;
    /// `WheelState::declared` within a `WheelState`.
    pub const DECLARED: usize = 13;
}

/// `LaneOutput` fields.
pub mod output {
    pub const LEADER: usize = 0;
    pub const LEADER_X_HI: usize = 1;
    pub const LEADER_X_LO: usize = 2;
    pub const FLAGS: usize = 3;
    pub const VEHICLES_REMOVED: usize = 4;
    pub const WHEELS_FREED: usize = 5;
    pub const CASES: usize = 6;
    pub const STEPS: usize = 7;
    pub const COLLISION_K: usize = 8;
    pub const DEPARTURE_K: usize = 9;
    pub const MIN_GAP: usize = 10;
    pub const MAX_ABS_Y: usize = 11;
    pub const FLAG_COLLISION: u32 = 1;
    pub const FLAG_DEPARTURE: u32 = 2;
    pub const FLAG_DIVERGED: u32 = 4;
}

/// `Fault` fields.
pub mod fault {
    pub const VEHICLE: usize = 0;
    pub const WHEEL: usize = 1;
    pub const COMPONENT: usize = 2;
    pub const SENSOR_MODE: usize = 3;
    pub const PROFILE: usize = 4;
    pub const K_ON: usize = 5;
    pub const FULL: usize = 6;
    pub const MAGNITUDE: usize = 7;
    pub const RAMP_OFF: usize = 8;
    pub const RAMP_S: usize = 9;
    pub const E0: usize = 10;
    pub const PERIOD: usize = 12;
    pub const DUTY: usize = 14;
    pub const PROFILE_ABRUPT: u32 = 0;
    pub const PROFILE_INCIPIENT: u32 = 1;
    pub const PROFILE_INTERMITTENT: u32 = 2;
    pub const PROFILE_NEVER: u32 = 3;
}

/// Words of one `LaneInput` for `n` vehicles.
pub fn lane_input_words(n: usize) -> usize {
    LANE_INPUT_HEADER_WORDS + 4 * n * WHEEL_DRIVE_WORDS + MAX_FAULTS * FAULT_WORDS
}

/// Words of one `LaneState` for `n` vehicles.
pub fn lane_state_words(n: usize) -> usize {
    LANE_STATE_HEADER_WORDS + n * VEHICLE_STATE_WORDS + 4 * n * WHEEL_STATE_WORDS
}

/// Words of one `LaneOutput` for `n` vehicles.
pub fn lane_output_words(n: usize) -> usize {
    LANE_OUTPUT_HEADER_WORDS + 4 * n
}

/// Bytes the three per-lane buffers take for one lane (the largest binding
/// decides how many lanes a chunk may hold).
pub fn max_lane_binding_bytes(n: usize) -> u64 {
    4 * lane_input_words(n)
        .max(lane_state_words(n))
        .max(lane_output_words(n)) as u64
}

/// The first step `k >= 0` with `k dt >= t` (`(k as f64) * dt`, as the CPU
/// computes `t`); [`NEVER`] beyond `u32` steps.
pub fn first_step_at(t: f64, dt: f64) -> u32 {
    if t.is_nan() {
        return NEVER;
    }
    if t <= 0.0 {
        return 0;
    }
    let guess = (t / dt).ceil();
    if guess.is_nan() || guess >= f64::from(u32::MAX) {
        return NEVER;
    }
    let mut k = guess as u64;
    while k > 0 && ((k - 1) as f64) * dt >= t {
        k -= 1;
    }
    while (k as f64) * dt < t {
        k += 1;
    }
    u32::try_from(k).unwrap_or(NEVER)
}

/// `x >= 0` steps as 32.32 fixed point (whole steps, 2^-32 steps), saturating.
fn fixed_steps(x: f64) -> [u32; 2] {
    if x.is_nan() || x <= 0.0 {
        return [0, 0];
    }
    if x >= 4_294_967_296.0 {
        return [u32::MAX, u32::MAX];
    }
    let whole = x.floor();
    let frac = ((x - whole) * 4_294_967_296.0)
        .floor()
        .min(f64::from(u32::MAX));
    [whole as u32, frac as u32]
}

/// The largest `f32` not above `x`: for an `f32` value `r`, `r <= x` in f64
/// exactly when `r <= round_down_f32(x)` in f32.
pub fn round_down_f32(x: f64) -> f32 {
    if x >= f64::from(f32::MAX) {
        return f32::MAX;
    }
    let y = x as f32;
    if f64::from(y) <= x {
        return y;
    }
    // y > x: the next f32 below y
    if y > 0.0 {
        f32::from_bits(y.to_bits() - 1)
    } else if y == 0.0 {
        -f32::from_bits(1)
    } else {
        f32::from_bits(y.to_bits() + 1)
    }
}

/// The words of `VehicleConsts` (the Rust model's `f32` values).
pub fn encode_vehicle_consts(vc: &VehicleConsts<f32>) -> [u32; VEHICLE_CONSTS_WORDS] {
    [
        vc.mass,
        vc.yaw_inertia,
        vc.px[0],
        -vc.px[2],
        vc.py[0],
        vc.rad,
        vc.fmax,
        vc.c_x,
        vc.c_y,
        vc.f_roll,
        vc.c_aero,
        vc.v_eps,
    ]
    .map(f32::to_bits)
}

/// The `Campaign` buffer of a batch: every constant as the `f32` the Rust
/// model rounds (`R::c(x)`, i.e. `x as f32`, or the `f32` structs it builds),
/// thresholds rounded down ([`round_down_f32`]), times as steps.
pub fn encode_campaign(cfg: &BatchConfig, total_steps: u32) -> [u32; CAMPAIGN_WORDS] {
    use campaign::*;
    let spec = &cfg.template;
    let p = &spec.params;
    let mut w = [0u32; CAMPAIGN_WORDS];
    let vc = VehicleConsts::<f32>::from_params(&p.vehicle);
    let d = WheelDrive::<f32>::from_params(&p.vehicle.motor);
    let law = Interdistance::<f32>::from_params(&p.platoon);
    let alpha_e = p.platoon.alpha_e as f32;
    let r = 2.0 * (0.5 * p.vehicle.length).hypot(0.5 * p.vehicle.width);
    for (k, x) in [d.r_m, d.l_m, d.k, d.r_a, d.j_a].into_iter().enumerate() {
        w[NOMINAL + k] = f32::to_bits(x);
    }
    for (k, x) in [law.s_ref, law.k_s, law.b_s, law.u_min, law.u_max]
        .into_iter()
        .enumerate()
    {
        w[LAW + k] = f32::to_bits(x);
    }
    w[THRESHOLDS] = f32::to_bits(round_down_f32(spec.thresholds.r1));
    w[THRESHOLDS + 1] = f32::to_bits(round_down_f32(spec.thresholds.r2));
    w[DT] = f32::to_bits(spec.dt as f32);
    w[NOISE_STD_I] = f32::to_bits(cfg.noise_std.0 as f32);
    w[NOISE_STD_W] = f32::to_bits(cfg.noise_std.1 as f32);
    w[ALPHA_E] = f32::to_bits(alpha_e);
    w[COS_ALPHA_E] = f32::to_bits(alpha_e.cos());
    w[SIN_ALPHA_E] = f32::to_bits(alpha_e.sin());
    w[HALF_LENGTH] = f32::to_bits((0.5 * p.vehicle.length) as f32);
    w[HALF_WIDTH] = f32::to_bits((0.5 * p.vehicle.width) as f32);
    w[HALF_LANE_WIDTH] = f32::to_bits((0.5 * p.platoon.lane_width) as f32);
    w[FOOTPRINT_R2] = f32::to_bits((r * r) as f32);
    let points: Vec<(f64, f64)> = spec.lead.points().collect();
    for k in 0..LEAD_POINTS {
        let (t, u) = points.get(k).copied().unwrap_or((f64::INFINITY, 0.0));
        w[LEAD_U + k] = f32::to_bits(u as f32);
        w[LEAD_K + k] = if k == 0 { 0 } else { first_step_at(t, spec.dt) };
    }
    w[VC..VC + VEHICLE_CONSTS_WORDS].copy_from_slice(&encode_vehicle_consts(&vc));
    w[THRESHOLDS + 2] = spec.thresholds.debounce.max(1);
    w[TOTAL_STEPS] = total_steps;
    w[STEPS_PER_SAMPLE] = u32::try_from(spec.steps_per_sample()).unwrap_or(u32::MAX);
    w[SEED_LO] = cfg.seed as u32;
    w[SEED_HI] = (cfg.seed >> 32) as u32;
    w[LEAD_N] = points.len().min(LEAD_POINTS) as u32;
    w[K_OVER_RAD] = f32::to_bits((p.vehicle.motor.k / p.vehicle.wheel_radius) as f32);
    if let Some(lat) = &spec.lateral {
        w[LATERAL] = 1;
        w[K_Y] = f32::to_bits(lat.k_y as f32);
        w[K_THETA] = f32::to_bits(lat.k_theta as f32);
        w[MAX_STEER] = f32::to_bits(lat.max_steer as f32);
    }
    w
}

fn component_id(c: Component) -> u32 {
    Component::ALL.iter().position(|&x| x == c).unwrap_or(0) as u32
}

fn sensor_mode_id(m: SensorMode) -> u32 {
    match m {
        SensorMode::Bias => 0,
        SensorMode::Gain => 1,
        SensorMode::Stuck => 2,
    }
}

/// The 16 words of one `Fault` for a run of step `dt`.
pub fn encode_fault(f: &Fault, dt: f64) -> Result<[u32; FAULT_WORDS]> {
    use fault::*;
    let mut w = [0u32; FAULT_WORDS];
    let m = f.magnitude;
    let k_on = first_step_at(f.onset_s, dt);
    // the effect at severity 1, rounded once from f64 (WheelFaultEffect::apply
    // composes in f64, the model rounds with `R::c`)
    let full = match f.component {
        Component::Um | Component::K => 1.0 - m,
        Component::Rm | Component::Lm | Component::Ra | Component::Ja => 1.0 + m,
        Component::Tau => m,
        Component::SensorI | Component::SensorW => match f.sensor_mode {
            SensorMode::Bias => m,
            SensorMode::Gain => 1.0 + m,
            SensorMode::Stuck => 0.0,
        },
    };
    w[VEHICLE] = u32::try_from(f.vehicle).unwrap_or(u32::MAX);
    w[WHEEL] = u32::try_from(f.wheel).unwrap_or(u32::MAX);
    w[COMPONENT] = component_id(f.component);
    w[SENSOR_MODE] = sensor_mode_id(f.sensor_mode);
    w[K_ON] = k_on;
    w[FULL] = (full as f32).to_bits();
    w[MAGNITUDE] = (m as f32).to_bits();
    // since = k dt - onset = (k - k_on) dt + (k_on dt - onset)
    let off = (f64::from(k_on) * dt - f.onset_s).max(0.0);
    w[PROFILE] = match f.profile {
        Profile::Abrupt => PROFILE_ABRUPT,
        Profile::Incipient { ramp_s } => {
            if ramp_s <= 0.0 {
                PROFILE_ABRUPT
            } else {
                w[RAMP_OFF] = (off as f32).to_bits();
                w[RAMP_S] = (ramp_s as f32).to_bits();
                PROFILE_INCIPIENT
            }
        }
        Profile::Intermittent { period_s, duty } => {
            if !period_s.is_finite() || period_s < 0.0 {
                return Err(Error::Other(format!(
                    "an intermittent fault with a period of {period_s} s: the GPU backend \
                     needs a period of zero or more"
                )));
            }
            if period_s == 0.0 {
                // since / 0 is inf or NaN, whose fract is never below the duty
                PROFILE_NEVER
            } else {
                // fract(since / period) < duty  <=>  (n + e0) mod P < duty P, in steps
                let period = period_s / dt;
                let e0 = fixed_steps(off / dt);
                let p = fixed_steps(period);
                let p = if p == [0, 0] { [0, 1] } else { p };
                let d = fixed_steps(duty * period);
                w[E0..E0 + 2].copy_from_slice(&e0);
                w[PERIOD..PERIOD + 2].copy_from_slice(&p);
                w[DUTY..DUTY + 2].copy_from_slice(&d);
                PROFILE_INTERMITTENT
            }
        }
    };
    Ok(w)
}

/// Fills `out` (one `LaneInput`, [`lane_input_words`] long) for `lane`.
pub fn encode_lane_input(cfg: &BatchConfig, lane: &Lane, out: &mut [u32]) -> Result<()> {
    let n = cfg.template.params.platoon.vehicles;
    debug_assert_eq!(out.len(), lane_input_words(n));
    out.fill(0);
    let draw = lane.draw;
    if draw.plant.len() != n {
        return Err(Error::Other(format!(
            "run {}: {} vehicles of drive parameters for a platoon of {n}",
            draw.run,
            draw.plant.len()
        )));
    }
    out[input::RUN_LO] = draw.run as u32;
    out[input::RUN_HI] = (draw.run >> 32) as u32;
    // what the CPU batch steps too (the reference lane: no faults, no
    // noise, policy `none`)
    let inputs = cfg.lane_inputs(lane);
    out[input::POLICY] = inputs.policy.id();
    out[input::NOISE] = u32::from(inputs.noise.is_some());
    if inputs.faults.len() > MAX_FAULTS {
        return Err(Error::Other(format!(
            "run {}: {} faults, the GPU backend holds at most {MAX_FAULTS} per platoon",
            draw.run,
            inputs.faults.len()
        )));
    }
    out[input::N_FAULTS] = inputs.faults.len() as u32;
    let base = LANE_INPUT_HEADER_WORDS + 4 * n * WHEEL_DRIVE_WORDS;
    for (k, f) in inputs.faults.iter().enumerate() {
        let at = base + k * FAULT_WORDS;
        out[at..at + FAULT_WORDS].copy_from_slice(&encode_fault(f, cfg.template.dt)?);
    }
    for (v, wheels) in inputs.plant.unwrap_or_default().iter().enumerate() {
        for (j, m) in wheels.iter().enumerate() {
            let d = WheelDrive::<f32>::from_params(m);
            let at = LANE_INPUT_HEADER_WORDS + (4 * v + j) * WHEEL_DRIVE_WORDS;
            out[at..at + WHEEL_DRIVE_WORDS]
                .copy_from_slice(&[d.r_m, d.l_m, d.k, d.r_a, d.j_a].map(f32::to_bits));
        }
    }
    Ok(())
}

/// Initial X of each vehicle, as `PlatoonSim::new` places them (f64).
pub fn initial_positions(cfg: &BatchConfig) -> Vec<f64> {
    let p = &cfg.template.params.platoon;
    let mut x = 0.0;
    (0..p.vehicles)
        .map(|v| {
            if v > 0 {
                x -= p.initial_gaps[v - 1];
            }
            x
        })
        .collect()
}

/// Fills `out` (one `LaneState`) with the state of a lane at step 0.
pub fn initial_lane_state(x0: &[f64], out: &mut [u32]) {
    let n = x0.len();
    debug_assert_eq!(out.len(), lane_state_words(n));
    out.fill(0);
    out[state::COLLISION_K] = NEVER;
    out[state::DEPARTURE_K] = NEVER;
    out[state::MIN_GAP] = f32::INFINITY.to_bits();
    out[state::MAX_ABS_Y] = 0f32.to_bits();
    for (v, &x) in x0.iter().enumerate() {
        out[LANE_STATE_HEADER_WORDS + v * VEHICLE_STATE_WORDS + state::HI_X] = (x as f32).to_bits();
    }
    let wheels = LANE_STATE_HEADER_WORDS + n * VEHICLE_STATE_WORDS;
    for w in 0..4 * n {
        out[wheels + w * WHEEL_STATE_WORDS + state::DECLARED] = NEVER;
    }
}

fn step_time(k: u32, dt: f64) -> f64 {
    if k == NEVER {
        f64::NAN
    } else {
        f64::from(k) * dt
    }
}

/// The metrics of one `LaneOutput`, with the CPU backend's f64 arithmetic
/// (`x(l) - x_start(l)`, `t = k dt`).
pub fn decode_lane_output(words: &[u32], x0: &[f64], dt: f64) -> LaneMetrics {
    use output::*;
    let n = x0.len();
    let f = |i: usize| f32::from_bits(words[i]);
    let leader = words[LEADER] as usize;
    let leader_distance = if leader < n {
        (f64::from(f(LEADER_X_HI)) + f64::from(f(LEADER_X_LO))) - x0[leader]
    } else {
        0.0
    };
    let flags = words[FLAGS];
    LaneMetrics {
        leader_distance,
        collision: flags & FLAG_COLLISION != 0,
        lane_departure: flags & FLAG_DEPARTURE != 0,
        diverged: flags & FLAG_DIVERGED != 0,
        vehicles_removed: words[VEHICLES_REMOVED],
        wheels_freed: words[WHEELS_FREED],
        cases: words[CASES],
        min_gap: f64::from(f(MIN_GAP)),
        max_abs_y: f64::from(f(MAX_ABS_Y)),
        collision_t: step_time(words[COLLISION_K], dt),
        departure_t: step_time(words[DEPARTURE_K], dt),
        declared_t: (0..n)
            .map(|v| {
                std::array::from_fn(|j| step_time(words[LANE_OUTPUT_HEADER_WORDS + 4 * v + j], dt))
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_steps_follow_the_f64_comparison() {
        for dt in [1e-3, 1e-4, 0.01, 0.003, 1.0 / 3.0] {
            for &t in &[
                0.0, -1.0, 1e-9, 0.1, 0.3, 1.0, 2.5, 10.0, 17.123_456, 29.999,
            ] {
                let k = first_step_at(t, dt);
                assert!(f64::from(k) * dt >= t, "dt {dt} t {t} k {k}");
                if k > 0 {
                    assert!(f64::from(k - 1) * dt < t, "dt {dt} t {t} k {k}");
                }
            }
        }
        assert_eq!(first_step_at(1e30, 1e-3), NEVER);
        assert_eq!(first_step_at(f64::NAN, 1e-3), NEVER);
    }

    #[test]
    fn thresholds_round_down() {
        for x in [1.0, 0.5, 0.1, 0.3, 1e-7, 123.456, 2.0f64.sqrt(), -0.1] {
            let y = round_down_f32(x);
            assert!(f64::from(y) <= x, "{x} {y}");
            let up = if y >= 0.0 {
                f32::from_bits(y.to_bits() + 1)
            } else {
                f32::from_bits(y.to_bits() - 1)
            };
            assert!(f64::from(up) > x, "{x} {y} {up}");
        }
    }

    #[test]
    fn fixed_point_steps() {
        assert_eq!(fixed_steps(0.0), [0, 0]);
        assert_eq!(fixed_steps(-1.0), [0, 0]);
        assert_eq!(fixed_steps(2.5), [2, 1 << 31]);
        assert_eq!(fixed_steps(1e12), [u32::MAX, u32::MAX]);
    }
}
