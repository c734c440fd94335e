//! Buffer layouts shared by the host and `shaders/kernel.wgsl`: the WGSL
//! structs as `#[repr(C)]` [`bytemuck::Pod`] structs, how the host fills
//! them from a [`Lane`], and how it turns the output back into
//! [`LaneMetrics`].
//!
//! The WGSL structs are made of 4-byte scalars (and arrays and structs of
//! them) only, so their layout is declaration order with no padding but the
//! explicit `_pad` fields, which is what `#[repr(C)]` gives the mirrors
//! below (and `Pod` proves there is no other padding). Every mirror names
//! its WGSL struct and lists its members (name, byte offset, WGSL type);
//! `tests::structs_match_the_compiled_kernel` checks those lists against
//! naga's layout of the compiled kernel for several platoon sizes.
//!
//! | WGSL struct   | host side                                       | holds                                   |
//! |---------------|-------------------------------------------------|-----------------------------------------|
//! | `Campaign`    | [`GpuCampaign`]                                 | constants shared by all lanes           |
//! | `LaneInput`   | [`GpuLaneInputHead`], `4 n` [`GpuWheelDrive`], [`MAX_FAULTS`] [`GpuFault`] | run, policy, noise flag, plant, faults |
//! | `LaneState`   | [`GpuLaneStateHead`], `n` [`GpuVehicleState`], `4 n` [`GpuWheelState`] | step, monitors, split states, ARR windows, decisions |
//! | `LaneOutput`  | [`GpuLaneOutputHead`], `4 n` declaration steps, `n` final X (`hi`, then `n` `lo`) | the lane's metrics                      |
//! | `Dispatch`    | [`GpuDispatch`]                                 | lanes and steps of one dispatch         |
//!
//! (`n` vehicles; the platoon size is baked into the kernel, so the three
//! lane structs end in arrays whose length the host knows only at run time:
//! their fixed heads are structs here, their arrays follow them in the
//! buffer's words.) Times never travel as floats: the host converts each f64
//! instant into the first step `k` with `k dt >= t` (what the CPU's f64
//! comparisons at `t = k dt` give), and the kernel reports steps, which the
//! host multiplies by `dt` in f64 exactly as `PlatoonSim::time` does.

use super::{BatchConfig, Lane, LaneMetrics};
use crate::faults::{Component, Fault, Profile, SensorMode};
use crate::model::platoon::Interdistance;
use crate::model::vehicle::VehicleConsts;
use crate::model::wheel::WheelDrive;
use crate::real::at_most;
use crate::{Error, GpuFailure, Result};
use bytemuck::{Pod, Zeroable};
use std::mem::size_of;

pub use crate::faults::MAX_FAULTS;

/// The WGSL type of a host-side value: `f32`, `u32`, `array<T, N>` or a
/// struct's WGSL name.
pub trait WgslType {
    fn wgsl_type() -> String;
}

impl WgslType for f32 {
    fn wgsl_type() -> String {
        "f32".into()
    }
}

impl WgslType for u32 {
    fn wgsl_type() -> String {
        "u32".into()
    }
}

impl<T: WgslType, const N: usize> WgslType for [T; N] {
    fn wgsl_type() -> String {
        format!("array<{}, {N}>", T::wgsl_type())
    }
}

/// One member of a WGSL struct: its name, byte offset and WGSL type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Member {
    pub name: String,
    pub offset: usize,
    pub ty: String,
}

/// A host-side mirror of a WGSL struct.
pub trait WgslStruct: Pod + WgslType {
    /// The struct's name in the shaders.
    const WGSL_NAME: &'static str;
    /// Its members in declaration order.
    fn members() -> Vec<Member>;
}

/// 32-bit words of `T`.
pub const fn words_of<T>() -> usize {
    size_of::<T>() / 4
}

/// A `#[repr(C)]` `Pod` struct mirroring a WGSL struct, with its member list.
macro_rules! wgsl_struct {
    ($(#[$m:meta])* $name:ident = $wgsl:literal {
        $($(#[$fm:meta])* $f:ident : $t:ty),* $(,)?
    }) => {
        $(#[$m])*
        #[repr(C)]
        #[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
        pub struct $name {
            $($(#[$fm])* pub $f: $t),*
        }
        impl WgslType for $name {
            fn wgsl_type() -> String {
                $wgsl.into()
            }
        }
        impl WgslStruct for $name {
            const WGSL_NAME: &'static str = $wgsl;
            fn members() -> Vec<Member> {
                vec![$(Member {
                    name: stringify!($f).into(),
                    offset: std::mem::offset_of!($name, $f),
                    ty: <$t as WgslType>::wgsl_type(),
                }),*]
            }
        }
    };
}

wgsl_struct! {
    /// `VehicleConsts` (model.wgsl): the Rust model's `VehicleConsts<f32>`.
    GpuVehicleConsts = "VehicleConsts" {
        mass: f32,
        yaw_inertia: f32,
        a: f32,
        b: f32,
        c: f32,
        rad: f32,
        fmax: f32,
        c_x: f32,
        c_y: f32,
        f_roll: f32,
        c_aero: f32,
        v_eps: f32,
    }
}

wgsl_struct! {
    /// `WheelDrive` (model.wgsl): one wheel's drive parameters.
    GpuWheelDrive = "WheelDrive" {
        r_m: f32,
        l_m: f32,
        k: f32,
        r_a: f32,
        j_a: f32,
    }
}

wgsl_struct! {
    /// `Interdistance` (model.wgsl): the interdistance law.
    GpuInterdistance = "Interdistance" {
        s_ref: f32,
        k_s: f32,
        b_s: f32,
        u_min: f32,
        u_max: f32,
    }
}

wgsl_struct! {
    /// `Thresholds` (fdi.wgsl).
    GpuThresholds = "Thresholds" {
        r1: f32,
        r2: f32,
        debounce: u32,
    }
}

/// Points of the leader's voltage profile the campaign buffer holds
/// (`LeadProfile::MAX_POINTS`).
pub const LEAD_POINTS: usize = 8;

wgsl_struct! {
    /// `Campaign` (kernel.wgsl): the constants shared by every lane.
    GpuCampaign = "Campaign" {
        vc: GpuVehicleConsts,
        nominal: GpuWheelDrive,
        law: GpuInterdistance,
        dt: f32,
        total_steps: u32,
        steps_per_sample: u32,
        seed_lo: u32,
        seed_hi: u32,
        alpha_e: f32,
        cos_alpha_e: f32,
        sin_alpha_e: f32,
        half_length: f32,
        half_width: f32,
        half_lane_width: f32,
        footprint_r2: f32,
        lead_n: u32,
        lead_k: [u32; LEAD_POINTS],
        lead_u: [f32; LEAD_POINTS],
        k_over_rad: f32,
        lateral: u32,
        k_y: f32,
        k_theta: f32,
        max_steer: f32,
        range: f32,
        width: f32,
        jump_mask: f32,
        string_from_k: u32,
    }
}

wgsl_struct! {
    /// `Fault` (faults.wgsl): one fault, times as step counts and 32.32
    /// fixed-point step fractions (whole steps, 2^-32 steps).
    GpuFault = "Fault" {
        vehicle: u32,
        wheel: u32,
        component: u32,
        sensor_mode: u32,
        profile: u32,
        k_on: u32,
        full: f32,
        magnitude: f32,
        ramp_off: f32,
        ramp_s: f32,
        e0_int: u32,
        e0_frac: u32,
        p_int: u32,
        p_frac: u32,
        d_int: u32,
        d_frac: u32,
    }
}

wgsl_struct! {
    /// The fixed head of `LaneInput` (kernel.wgsl); `plant` (`4 n`
    /// [`GpuWheelDrive`]) and `faults` ([`MAX_FAULTS`] [`GpuFault`]) follow.
    GpuLaneInputHead = "LaneInput" {
        run_lo: u32,
        run_hi: u32,
        policy: u32,
        noise: u32,
        n_faults: u32,
        thresholds: GpuThresholds,
        noise_std_i: f32,
        noise_std_w: f32,
        _pad0: u32,
        _pad1: u32,
    }
}

wgsl_struct! {
    /// `StringWatch` (kernel.wgsl): `mission::VehicleString` in `f32`.
    GpuStringWatch = "StringWatch" {
        peak_error: f32,
        min_xd: f32,
        max_xd: f32,
        min_ttc: f32,
    }
}

wgsl_struct! {
    /// `SplitState` (model.wgsl).
    GpuSplitState = "SplitState" {
        hi: [f32; 14],
        lo: [f32; 14],
    }
}

wgsl_struct! {
    /// `VehicleConfig` (policy.wgsl).
    GpuVehicleConfig = "VehicleConfig" {
        freed: u32,
        removed: u32,
    }
}

wgsl_struct! {
    /// `VehicleState` (kernel.wgsl).
    GpuVehicleState = "VehicleState" {
        split: GpuSplitState,
        config: GpuVehicleConfig,
        u_cmd: f32,
        u_next: f32,
        offer_ff: f32,
        offer_xd: f32,
        jumped: u32,
        _pad1: u32,
        string: GpuStringWatch,
    }
}

wgsl_struct! {
    /// `Measurement` (fdi.wgsl).
    GpuMeasurement = "Measurement" {
        i: f32,
        w: f32,
        f_l: f32,
    }
}

wgsl_struct! {
    /// `ArrWindow` (fdi.wgsl).
    GpuArrWindow = "ArrWindow" {
        int_u: f32,
        int_i: f32,
        int_w: f32,
        int_fl: f32,
        start: GpuMeasurement,
        last: GpuMeasurement,
        span: f32,
    }
}

wgsl_struct! {
    /// `WheelDecision` (fdi.wgsl).
    GpuWheelDecision = "WheelDecision" {
        consecutive: u32,
        faulty: u32,
    }
}

wgsl_struct! {
    /// `WheelState` (kernel.wgsl); `declared` is a step ([`NEVER`]: never).
    GpuWheelState = "WheelState" {
        window: GpuArrWindow,
        decision: GpuWheelDecision,
        declared: u32,
        _pad0: u32,
        _pad1: u32,
    }
}

wgsl_struct! {
    /// The fixed head of `LaneState` (kernel.wgsl); `vehicles` (`n`
    /// [`GpuVehicleState`]) and `wheels` (`4 n` [`GpuWheelState`]) follow.
    GpuLaneStateHead = "LaneState" {
        k: u32,
        diverged: u32,
        collision_k: u32,
        departure_k: u32,
        cases: u32,
        min_gap: f32,
        max_abs_y: f32,
        min_separation: f32,
    }
}

wgsl_struct! {
    /// The fixed head of `LaneOutput` (kernel.wgsl); `declared` (`4 n`
    /// steps, [`NEVER`]: never) follows, then each vehicle's final `X`,
    /// `x_hi` (`n` f32) and `x_lo` (`n` f32). `flags`: [`flags`].
    GpuLaneOutputHead = "LaneOutput" {
        leader: u32,
        leader_x_hi: f32,
        leader_x_lo: f32,
        flags: u32,
        vehicles_removed: u32,
        wheels_freed: u32,
        cases: u32,
        steps: u32,
        collision_k: u32,
        departure_k: u32,
        min_gap: f32,
        max_abs_y: f32,
        min_separation: f32,
    }
}

wgsl_struct! {
    /// `Dispatch` (kernel.wgsl): the uniform of one dispatch.
    GpuDispatch = "Dispatch" {
        lanes: u32,
        steps: u32,
        k0: u32,
        _pad1: u32,
    }
}

/// Bits of [`GpuLaneOutputHead::flags`].
pub mod flags {
    pub const COLLISION: u32 = 1;
    pub const DEPARTURE: u32 = 2;
    pub const DIVERGED: u32 = 4;
}

/// [`GpuFault::profile`] values (`PROFILE_*` in faults.wgsl).
pub mod profile {
    pub const ABRUPT: u32 = 0;
    pub const INCIPIENT: u32 = 1;
    pub const INTERMITTENT: u32 = 2;
    /// Never active (an intermittent fault of period 0).
    pub const NEVER: u32 = 3;
}

/// Words of one [`GpuFault`].
pub const FAULT_WORDS: usize = words_of::<GpuFault>();
/// Words of [`GpuVehicleConsts`].
pub const VEHICLE_CONSTS_WORDS: usize = words_of::<GpuVehicleConsts>();
/// "Never" for a step (`NONE` in the kernel).
pub const NEVER: u32 = u32::MAX;

/// A member that is an array of `len` `T` at word `word`.
fn array_member<T: WgslType>(name: &str, word: usize, len: usize) -> Member {
    Member {
        name: name.into(),
        offset: 4 * word,
        ty: format!("array<{}, {len}>", T::wgsl_type()),
    }
}

/// Words of `LaneInput::plant` for `n` vehicles.
fn plant_words(n: usize) -> usize {
    4 * n * words_of::<GpuWheelDrive>()
}

/// Words of one `LaneInput` for `n` vehicles.
pub fn lane_input_words(n: usize) -> usize {
    words_of::<GpuLaneInputHead>() + plant_words(n) + MAX_FAULTS * FAULT_WORDS
}

/// The members of `LaneInput` for `n` vehicles.
pub fn lane_input_members(n: usize) -> Vec<Member> {
    let head = words_of::<GpuLaneInputHead>();
    let mut m = GpuLaneInputHead::members();
    m.push(array_member::<GpuWheelDrive>("plant", head, 4 * n));
    m.push(array_member::<GpuFault>(
        "faults",
        head + plant_words(n),
        MAX_FAULTS,
    ));
    m
}

/// Words of `LaneState::vehicles` for `n` vehicles.
fn vehicles_words(n: usize) -> usize {
    n * words_of::<GpuVehicleState>()
}

/// Words of one `LaneState` for `n` vehicles.
pub fn lane_state_words(n: usize) -> usize {
    words_of::<GpuLaneStateHead>() + vehicles_words(n) + 4 * n * words_of::<GpuWheelState>()
}

/// The members of `LaneState` for `n` vehicles.
pub fn lane_state_members(n: usize) -> Vec<Member> {
    let head = words_of::<GpuLaneStateHead>();
    let mut m = GpuLaneStateHead::members();
    m.push(array_member::<GpuVehicleState>("vehicles", head, n));
    m.push(array_member::<GpuWheelState>(
        "wheels",
        head + vehicles_words(n),
        4 * n,
    ));
    m
}

/// Words of one `LaneOutput` for `n` vehicles.
pub fn lane_output_words(n: usize) -> usize {
    words_of::<GpuLaneOutputHead>() + 4 * n + 2 * n + n * words_of::<GpuStringWatch>()
}

/// The members of `LaneOutput` for `n` vehicles.
pub fn lane_output_members(n: usize) -> Vec<Member> {
    let mut m = GpuLaneOutputHead::members();
    m.push(array_member::<u32>(
        "declared",
        words_of::<GpuLaneOutputHead>(),
        4 * n,
    ));
    let x = words_of::<GpuLaneOutputHead>() + 4 * n;
    m.push(array_member::<f32>("x_hi", x, n));
    m.push(array_member::<f32>("x_lo", x + n, n));
    m.push(array_member::<GpuStringWatch>("string", x + 2 * n, n));
    m
}

/// Bytes the three per-lane buffers take for one lane (the largest binding
/// decides how many lanes a chunk may hold).
pub fn max_lane_binding_bytes(n: usize) -> u64 {
    4 * lane_input_words(n)
        .max(lane_state_words(n))
        .max(lane_output_words(n)) as u64
}

/// `words` (a whole number of `T`) as `T`s.
fn view_mut<T: Pod>(words: &mut [u32]) -> &mut [T] {
    bytemuck::cast_slice_mut(words)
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

/// The [`GpuVehicleConsts`] of the Rust model's `f32` values.
pub fn vehicle_consts(vc: &VehicleConsts<f32>) -> GpuVehicleConsts {
    GpuVehicleConsts {
        mass: vc.mass,
        yaw_inertia: vc.yaw_inertia,
        a: vc.px[0],
        b: -vc.px[2],
        c: vc.py[0],
        rad: vc.rad,
        fmax: vc.fmax,
        c_x: vc.c_x,
        c_y: vc.c_y,
        f_roll: vc.f_roll,
        c_aero: vc.c_aero,
        v_eps: vc.v_eps,
    }
}

/// The words of `VehicleConsts` (the Rust model's `f32` values).
pub fn encode_vehicle_consts(vc: &VehicleConsts<f32>) -> [u32; VEHICLE_CONSTS_WORDS] {
    bytemuck::cast(vehicle_consts(vc))
}

fn wheel_drive(d: &WheelDrive<f32>) -> GpuWheelDrive {
    GpuWheelDrive {
        r_m: d.r_m,
        l_m: d.l_m,
        k: d.k,
        r_a: d.r_a,
        j_a: d.j_a,
    }
}

/// Thresholds as the kernel compares with them: each rounded down
/// ([`at_most`], as the CPU's), the debounce at least 1.
pub fn gpu_thresholds(t: &crate::fdi::Thresholds) -> GpuThresholds {
    GpuThresholds {
        r1: at_most(t.r1),
        r2: at_most(t.r2),
        debounce: t.debounce.max(1),
    }
}

/// The `Campaign` buffer of a batch: every constant as the `f32` the Rust
/// model rounds (`R::c(x)`, i.e. `x as f32`, or the `f32` structs it builds),
/// times as steps (the thresholds and the noise are each lane's own:
/// [`GpuLaneInputHead`]).
pub fn encode_campaign(cfg: &BatchConfig, total_steps: u32) -> GpuCampaign {
    let spec = &cfg.template;
    let p = &spec.params;
    let vc = VehicleConsts::<f32>::from_params(&p.vehicle);
    let d = WheelDrive::<f32>::from_params(&p.vehicle.motor);
    let law = Interdistance::<f32>::from_params(&p.platoon);
    let alpha_e = p.platoon.alpha_e as f32;
    let r = p.geometry().reach();
    let points: Vec<(f64, f64)> = spec.lead.points().collect();
    let mut lead_k = [0u32; LEAD_POINTS];
    let mut lead_u = [0f32; LEAD_POINTS];
    for k in 0..LEAD_POINTS {
        let (t, u) = points.get(k).copied().unwrap_or((f64::INFINITY, 0.0));
        lead_u[k] = u as f32;
        lead_k[k] = if k == 0 { 0 } else { first_step_at(t, spec.dt) };
    }
    let lat = spec.lateral.as_ref();
    GpuCampaign {
        vc: vehicle_consts(&vc),
        nominal: wheel_drive(&d),
        law: GpuInterdistance {
            s_ref: law.s_ref,
            k_s: law.k_s,
            b_s: law.b_s,
            u_min: law.u_min,
            u_max: law.u_max,
        },
        dt: spec.dt as f32,
        total_steps,
        steps_per_sample: u32::try_from(spec.steps_per_sample()).unwrap_or(u32::MAX),
        seed_lo: cfg.seed as u32,
        seed_hi: (cfg.seed >> 32) as u32,
        alpha_e,
        cos_alpha_e: alpha_e.cos(),
        sin_alpha_e: alpha_e.sin(),
        half_length: (0.5 * p.vehicle.length) as f32,
        half_width: (0.5 * p.vehicle.width) as f32,
        half_lane_width: (0.5 * p.platoon.lane_width) as f32,
        footprint_r2: (r * r) as f32,
        lead_n: points.len().min(LEAD_POINTS) as u32,
        lead_k,
        lead_u,
        k_over_rad: (p.vehicle.motor.k / p.vehicle.wheel_radius) as f32,
        lateral: u32::from(lat.is_some()),
        k_y: lat.map_or(0.0, |l| l.k_y as f32),
        k_theta: lat.map_or(0.0, |l| l.k_theta as f32),
        max_steer: lat.map_or(0.0, |l| l.max_steer as f32),
        range: p.platoon.range as f32,
        width: p.vehicle.width as f32,
        jump_mask: crate::fdi::JUMP_MASK_V as f32,
        string_from_k: first_step_at(spec.string_from, spec.dt),
    }
}

/// The [`GpuFault`] of one fault for a run of step `dt`.
pub fn gpu_fault(f: &Fault, dt: f64) -> Result<GpuFault> {
    let mut g = GpuFault::zeroed();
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
    g.vehicle = u32::try_from(f.vehicle).unwrap_or(u32::MAX);
    g.wheel = u32::try_from(f.wheel).unwrap_or(u32::MAX);
    g.component = f.component.id();
    g.sensor_mode = f.sensor_mode.id();
    g.k_on = k_on;
    g.full = full as f32;
    g.magnitude = m as f32;
    // since = k dt - onset = (k - k_on) dt + (k_on dt - onset)
    let off = (f64::from(k_on) * dt - f.onset_s).max(0.0);
    g.profile = match f.profile {
        Profile::Abrupt => profile::ABRUPT,
        Profile::Incipient { ramp_s } => {
            if ramp_s <= 0.0 {
                profile::ABRUPT
            } else {
                g.ramp_off = off as f32;
                g.ramp_s = ramp_s as f32;
                profile::INCIPIENT
            }
        }
        Profile::Intermittent { period_s, duty } => {
            if !period_s.is_finite() || period_s < 0.0 {
                return Err(Error::gpu(
                    GpuFailure::Batch,
                    format!(
                        "an intermittent fault with a period of {period_s} s: the GPU backend \
                     needs a period of zero or more"
                    ),
                ));
            }
            if period_s == 0.0 {
                // since / 0 is inf or NaN, whose fract is never below the duty
                profile::NEVER
            } else {
                // fract(since / period) < duty  <=>  (n + e0) mod P < duty P, in steps
                let period = period_s / dt;
                let e0 = fixed_steps(off / dt);
                let p = fixed_steps(period);
                let p = if p == [0, 0] { [0, 1] } else { p };
                let d = fixed_steps(duty * period);
                [g.e0_int, g.e0_frac] = e0;
                [g.p_int, g.p_frac] = p;
                [g.d_int, g.d_frac] = d;
                profile::INTERMITTENT
            }
        }
    };
    Ok(g)
}

/// The 16 words of one `Fault` for a run of step `dt`.
pub fn encode_fault(f: &Fault, dt: f64) -> Result<[u32; FAULT_WORDS]> {
    gpu_fault(f, dt).map(bytemuck::cast)
}

/// Fills `out` (one `LaneInput`, [`lane_input_words`] long) for `lane`.
pub fn encode_lane_input(cfg: &BatchConfig, lane: &Lane, out: &mut [u32]) -> Result<()> {
    let n = cfg.template.params.platoon.vehicles;
    debug_assert_eq!(out.len(), lane_input_words(n));
    out.fill(0);
    let draw = lane.draw;
    if draw.plant.len() != n {
        return Err(Error::gpu(
            GpuFailure::Batch,
            format!(
                "run {}: {} vehicles of drive parameters for a platoon of {n}",
                draw.run,
                draw.plant.len()
            ),
        ));
    }
    let (head, rest) = out.split_at_mut(words_of::<GpuLaneInputHead>());
    let (plant, faults) = rest.split_at_mut(plant_words(n));
    let head = &mut view_mut::<GpuLaneInputHead>(head)[0];
    head.run_lo = draw.run as u32;
    head.run_hi = (draw.run >> 32) as u32;
    // what the CPU batch steps too (the reference lane: no faults, no
    // noise, policy `none`)
    let inputs = cfg.lane_inputs(lane);
    head.policy = inputs.policy.id();
    head.noise = u32::from(inputs.noise.is_some());
    if inputs.faults.len() > MAX_FAULTS {
        return Err(Error::gpu(
            GpuFailure::Batch,
            format!(
                "run {}: {} faults, the GPU backend holds at most {MAX_FAULTS} per platoon",
                draw.run,
                inputs.faults.len()
            ),
        ));
    }
    head.n_faults = inputs.faults.len() as u32;
    head.thresholds = gpu_thresholds(&inputs.thresholds);
    if let Some(z) = inputs.noise {
        head.noise_std_i = z.current_std as f32;
        head.noise_std_w = z.speed_std as f32;
    }
    for (f, slot) in inputs.faults.iter().zip(view_mut::<GpuFault>(faults)) {
        *slot = gpu_fault(f, cfg.template.dt)?;
    }
    let plant = view_mut::<GpuWheelDrive>(plant);
    for (v, wheels) in inputs.plant.unwrap_or_default().iter().enumerate() {
        for (j, m) in wheels.iter().enumerate() {
            plant[4 * v + j] = wheel_drive(&WheelDrive::<f32>::from_params(m));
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
    let (head, rest) = out.split_at_mut(words_of::<GpuLaneStateHead>());
    let (vehicles, wheels) = rest.split_at_mut(vehicles_words(n));
    let head = &mut view_mut::<GpuLaneStateHead>(head)[0];
    head.collision_k = NEVER;
    head.departure_k = NEVER;
    head.min_gap = f32::INFINITY;
    head.max_abs_y = 0.0;
    head.min_separation = f32::INFINITY;
    for (v, &x) in view_mut::<GpuVehicleState>(vehicles).iter_mut().zip(x0) {
        v.split.hi[crate::model::vehicle::X] = x as f32;
        let w = crate::mission::VehicleString::default();
        v.string = GpuStringWatch {
            peak_error: w.peak_error as f32,
            min_xd: w.min_speed as f32,
            max_xd: w.max_speed as f32,
            min_ttc: w.min_ttc as f32,
        };
    }
    for w in view_mut::<GpuWheelState>(wheels) {
        w.declared = NEVER;
    }
}

// ---- the threshold ROC's shadow diagnosers (`roc` in kernel.wgsl) ----

/// Words of the head of a lane's part of the `roc` buffer for `levels`
/// levels: the levels' `r1` thresholds, then their `r2` thresholds, as
/// `f32` bits.
pub fn roc_head_words(levels: usize) -> usize {
    2 * levels
}

/// Words of one wheel's shadow state (`ROC_WHEEL_WORDS`): the count of
/// declared levels, a debounce count per level, a declaration step per
/// level ([`NEVER`]: never).
pub fn roc_wheel_words(levels: usize) -> usize {
    1 + 2 * levels
}

/// Words of one lane's part for `n` vehicles (`ROC_LANE_WORDS`): its head,
/// then its `4 n` wheels.
pub fn roc_lane_words(n: usize, levels: usize) -> usize {
    roc_head_words(levels) + 4 * n * roc_wheel_words(levels)
}

/// Words of the `roc` buffer of `lanes` lanes: at least one (a binding is
/// never empty; the kernel reads nothing of it without levels).
pub fn roc_words(n: usize, levels: usize, lanes: usize) -> usize {
    if levels == 0 {
        1
    } else {
        (lanes * roc_lane_words(n, levels)).max(1)
    }
}

/// The `roc` buffer at step 0 of lanes with thresholds `lanes` (each
/// lane's, `BatchConfig::lane_inputs`) at threshold `scales`: per lane its
/// head (each level's thresholds, the lane's `t` times the scale `s`,
/// rounded down to `f32` exactly as the CPU's `at_most(t s)` in
/// `sim::roc_shadows::RocShadows::new`), then every wheel with no level declared, no
/// count running and no declaration.
pub fn initial_roc(scales: &[f64], n: usize, lanes: &[crate::fdi::Thresholds]) -> Vec<u32> {
    let levels = scales.len();
    let mut out = vec![0u32; roc_words(n, levels, lanes.len())];
    if levels == 0 {
        return out;
    }
    for (th, words) in lanes
        .iter()
        .zip(out.chunks_exact_mut(roc_lane_words(n, levels)))
    {
        for (i, &s) in scales.iter().enumerate() {
            words[i] = at_most::<f32>(th.r1 * s).to_bits();
            words[levels + i] = at_most::<f32>(th.r2 * s).to_bits();
        }
        for wheel in words[roc_head_words(levels)..].chunks_exact_mut(roc_wheel_words(levels)) {
            wheel[1 + levels..].fill(NEVER);
        }
    }
    out
}

/// One lane's shadow declaration times from its part of the `roc` buffer:
/// `[level][vehicle][wheel]`, NaN for never, as
/// `LaneMetrics::roc_declared_t` (`t = k dt`).
pub fn decode_roc_lane(words: &[u32], n: usize, levels: usize, dt: f64) -> Vec<Vec<[f64; 4]>> {
    let ww = roc_wheel_words(levels);
    let words = &words[roc_head_words(levels)..];
    (0..levels)
        .map(|i| {
            (0..n)
                .map(|v| {
                    std::array::from_fn(|j| step_time(words[(4 * v + j) * ww + 1 + levels + i], dt))
                })
                .collect()
        })
        .collect()
}

/// The fixed head of one `LaneOutput`'s words.
pub fn lane_output_head(words: &[u32]) -> GpuLaneOutputHead {
    bytemuck::cast_slice::<u32, GpuLaneOutputHead>(&words[..words_of::<GpuLaneOutputHead>()])[0]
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
    let n = x0.len();
    let o = lane_output_head(words);
    let declared = &words[words_of::<GpuLaneOutputHead>()..];
    let final_x = &declared[4 * n..];
    let string: &[GpuStringWatch] =
        bytemuck::cast_slice(&final_x[2 * n..2 * n + n * words_of::<GpuStringWatch>()]);
    let distances: Vec<f64> = (0..n)
        .map(|v| {
            let (hi, lo) = (f32::from_bits(final_x[v]), f32::from_bits(final_x[n + v]));
            (f64::from(hi) + f64::from(lo)) - x0[v]
        })
        .collect();
    let leader = Some(o.leader as usize).filter(|&l| l < n);
    let leader_distance = match leader {
        Some(l) => (f64::from(o.leader_x_hi) + f64::from(o.leader_x_lo)) - x0[l],
        None => 0.0,
    };
    LaneMetrics {
        leader_distance,
        leader,
        distances,
        collision: o.flags & flags::COLLISION != 0,
        lane_departure: o.flags & flags::DEPARTURE != 0,
        diverged: o.flags & flags::DIVERGED != 0,
        vehicles_removed: o.vehicles_removed,
        wheels_freed: o.wheels_freed,
        cases: o.cases,
        min_gap: f64::from(o.min_gap),
        max_abs_y: f64::from(o.max_abs_y),
        min_separation: f64::from(o.min_separation),
        string: string[..n]
            .iter()
            .map(|w| crate::mission::VehicleString {
                peak_error: f64::from(w.peak_error),
                min_speed: f64::from(w.min_xd),
                max_speed: f64::from(w.max_xd),
                min_ttc: f64::from(w.min_ttc),
            })
            .collect(),
        collision_t: step_time(o.collision_k, dt),
        departure_t: step_time(o.departure_k, dt),
        declared_t: (0..n)
            .map(|v| std::array::from_fn(|j| step_time(declared[4 * v + j], dt)))
            .collect(),
        false_alarm_scale: f64::NAN,
        roc_declared_t: Vec::new(),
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
    fn fixed_point_steps() {
        assert_eq!(fixed_steps(0.0), [0, 0]);
        assert_eq!(fixed_steps(-1.0), [0, 0]);
        assert_eq!(fixed_steps(2.5), [2, 1 << 31]);
        assert_eq!(fixed_steps(1e12), [u32::MAX, u32::MAX]);
    }

    use crate::engine::wgsl::{self, KernelSource};
    use crate::model::{Params, MAX_VEHICLES};
    use crate::sim::RunSpec;

    fn config(params: Params) -> BatchConfig {
        BatchConfig {
            template: RunSpec {
                params,
                plant: None,
                dt: 1e-3,
                diag_period: 0.01,
                duration: 30.0,
                thresholds: Default::default(),
                policy: crate::reconfig::Policy::None,
                lead: crate::model::platoon::LeadProfile::steps(&[(0.0, 60.0), (12.5, 30.0)])
                    .unwrap(),
                faults: Vec::new(),
                noise: None,
                lateral: None,
                string_from: 0.0,
            },
            seed: 0x1234_5678_9abc_def0,
            noise_std: (0.1, 0.05),
            track_false_alarm_scale: false,
            roc_scales: Vec::new(),
        }
    }

    /// A naga type written as [`WgslType`] writes it.
    fn naga_type(m: &naga::Module, ty: naga::Handle<naga::Type>) -> String {
        let t = &m.types[ty];
        match &t.inner {
            naga::TypeInner::Scalar(naga::Scalar {
                kind: naga::ScalarKind::Float,
                width: 4,
            }) => "f32".into(),
            naga::TypeInner::Scalar(naga::Scalar {
                kind: naga::ScalarKind::Uint,
                width: 4,
            }) => "u32".into(),
            naga::TypeInner::Array {
                base,
                size: naga::ArraySize::Constant(len),
                ..
            } => format!("array<{}, {len}>", naga_type(m, *base)),
            naga::TypeInner::Struct { .. } => t.name.clone().unwrap_or_default(),
            other => format!("{other:?}"),
        }
    }

    /// The members and byte size of the WGSL struct `name` in `m`.
    fn naga_struct(m: &naga::Module, name: &str) -> (Vec<Member>, usize) {
        let (_, ty) = m
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("no struct {name}"));
        match &ty.inner {
            naga::TypeInner::Struct { members, span } => (
                members
                    .iter()
                    .map(|mb| Member {
                        name: mb.name.clone().unwrap_or_default(),
                        offset: mb.offset as usize,
                        ty: naga_type(m, mb.ty),
                    })
                    .collect(),
                *span as usize,
            ),
            other => panic!("{name}: {other:?}"),
        }
    }

    fn check<T: WgslStruct>(m: &naga::Module) {
        let (members, span) = naga_struct(m, T::WGSL_NAME);
        assert_eq!(T::members(), members, "{}", T::WGSL_NAME);
        assert_eq!(size_of::<T>(), span, "{}", T::WGSL_NAME);
    }

    #[test]
    fn structs_match_the_compiled_kernel() {
        for n in [1usize, 4, 7, MAX_VEHICLES] {
            let m = wgsl::validate(&KernelSource::campaign(n).unwrap().files())
                .unwrap()
                .module;
            check::<GpuVehicleConsts>(&m);
            check::<GpuWheelDrive>(&m);
            check::<GpuInterdistance>(&m);
            check::<GpuThresholds>(&m);
            check::<GpuCampaign>(&m);
            check::<GpuFault>(&m);
            check::<GpuSplitState>(&m);
            check::<GpuVehicleConfig>(&m);
            check::<GpuVehicleState>(&m);
            check::<GpuMeasurement>(&m);
            check::<GpuArrWindow>(&m);
            check::<GpuWheelDecision>(&m);
            check::<GpuWheelState>(&m);
            check::<GpuDispatch>(&m);
            for (name, members, words) in [
                ("LaneInput", lane_input_members(n), lane_input_words(n)),
                ("LaneState", lane_state_members(n), lane_state_words(n)),
                ("LaneOutput", lane_output_members(n), lane_output_words(n)),
            ] {
                let (want, span) = naga_struct(&m, name);
                assert_eq!(members, want, "{name} (n = {n})");
                assert_eq!(4 * words, span, "{name} (n = {n})");
            }
        }
    }

    #[test]
    fn a_layout_mismatch_is_caught() {
        // the check compares names, offsets and types: a member list that
        // differs in any of them is told apart
        let m = wgsl::validate(&KernelSource::campaign(4).unwrap().files())
            .unwrap()
            .module;
        let (want, _) = naga_struct(&m, "Fault");
        let mut swapped = GpuFault::members();
        swapped.swap(6, 7);
        assert_ne!(swapped, want);
        let mut retyped = GpuFault::members();
        retyped[6].ty = "u32".into();
        assert_ne!(retyped, want);
        let mut shifted = lane_input_members(4);
        shifted.last_mut().unwrap().offset += 4;
        assert_ne!(shifted, naga_struct(&m, "LaneInput").0);
        assert_ne!(lane_state_members(3), naga_struct(&m, "LaneState").0);
    }

    /// The `u32` value of the WGSL constant `name` in `m`.
    /// The `roc` buffer's layout is the kernel's (`ROC_WHEEL_WORDS`), its
    /// head holds each level's thresholds as the CPU's `at_most(t s)`, and
    /// every wheel starts with nothing declared.
    #[test]
    fn the_roc_buffer_follows_the_kernel() {
        for levels in [0usize, 2, 16, crate::sim::platoon_sim::MAX_ROC_LEVELS] {
            let m = wgsl::validate(&KernelSource::campaign_roc(3, 64, levels).unwrap().files())
                .unwrap()
                .module;
            assert_eq!(wgsl_u32(&m, "ROC_LEVELS") as usize, levels);
            assert_eq!(
                wgsl_u32(&m, "ROC_WHEEL_WORDS") as usize,
                roc_wheel_words(levels)
            );
        }
        let n = 3;
        let scales = [0.1, 1.0, 7.7];
        let t = crate::fdi::Thresholds {
            r1: 0.3,
            r2: 1.0 / 3.0,
            ..Default::default()
        };
        let u = crate::fdi::Thresholds { r1: 2.5, ..t };
        let words = initial_roc(&scales, n, &[t, u]);
        assert_eq!(words.len(), roc_words(n, 3, 2));
        let lanes: Vec<&[u32]> = words.chunks_exact(roc_lane_words(n, 3)).collect();
        assert_eq!(lanes.len(), 2);
        for (lane, th) in lanes.iter().zip([t, u]) {
            for (i, &s) in scales.iter().enumerate() {
                let t1 = f32::from_bits(lane[i]);
                let t2 = f32::from_bits(lane[3 + i]);
                assert_eq!(t1, at_most::<f32>(th.r1 * s));
                assert_eq!(t2, at_most::<f32>(th.r2 * s));
                assert!(f64::from(t1) <= th.r1 * s && f64::from(t1.next_up()) > th.r1 * s);
            }
            let t = decode_roc_lane(lane, n, 3, 0.01);
            assert_eq!((t.len(), t[0].len()), (3, n));
            assert!(t.iter().flatten().flatten().all(|x| x.is_nan()));
            for w in lane[roc_head_words(3)..].chunks_exact(roc_wheel_words(3)) {
                assert_eq!(&w[..4], &[0, 0, 0, 0]);
            }
        }
        // a declaration step k decodes as k dt, at its level, vehicle and wheel
        let mut lane = lanes[0].to_vec();
        lane[roc_head_words(3) + (4 + 2) * roc_wheel_words(3) + 1 + 3 + 1] = 250;
        let t = decode_roc_lane(&lane, n, 3, 0.01);
        assert_eq!(t[1][1][2], 250.0 * 0.01);
        assert_eq!(
            t.iter().flatten().flatten().filter(|x| !x.is_nan()).count(),
            1
        );
        assert_eq!(roc_words(n, 0, 100), 1);
    }

    fn wgsl_u32(m: &naga::Module, name: &str) -> u32 {
        let (_, c) = m
            .constants
            .iter()
            .find(|(_, c)| c.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("no constant {name}"));
        match m.global_expressions[c.init] {
            naga::Expression::Literal(naga::Literal::U32(x)) => x,
            ref other => panic!("{name}: {other:?}"),
        }
    }

    #[test]
    fn the_wgsl_fault_constants_are_the_rust_ones() {
        let m = wgsl::validate(&KernelSource::campaign(4).unwrap().files())
            .unwrap()
            .module;
        assert_eq!(wgsl_u32(&m, "MAX_FAULTS") as usize, MAX_FAULTS);
        assert_eq!(wgsl_u32(&m, "NONE"), NEVER);
        let component = |c: Component| match c {
            Component::Um => "COMPONENT_U_M",
            Component::Rm => "COMPONENT_R_M",
            Component::SensorI => "COMPONENT_SENSOR_I",
            Component::Lm => "COMPONENT_L_M",
            Component::K => "COMPONENT_K",
            Component::SensorW => "COMPONENT_SENSOR_W",
            Component::Ra => "COMPONENT_R_A",
            Component::Ja => "COMPONENT_J_A",
            Component::Tau => "COMPONENT_TAU",
        };
        for c in Component::ALL {
            assert_eq!(wgsl_u32(&m, component(c)), c.id(), "{}", component(c));
        }
        // and the shaders name no component the Rust enum lacks
        let declared = m
            .constants
            .iter()
            .filter(|(_, c)| {
                c.name
                    .as_deref()
                    .is_some_and(|n| n.starts_with("COMPONENT_"))
            })
            .count();
        assert_eq!(declared, Component::ALL.len());
        for (mode, name) in
            SensorMode::ALL
                .into_iter()
                .zip(["SENSOR_BIAS", "SENSOR_GAIN", "SENSOR_STUCK"])
        {
            assert_eq!(wgsl_u32(&m, name), mode.id(), "{name}");
        }
        for (id, name) in [
            (profile::ABRUPT, "PROFILE_ABRUPT"),
            (profile::INCIPIENT, "PROFILE_INCIPIENT"),
            (profile::INTERMITTENT, "PROFILE_INTERMITTENT"),
            (profile::NEVER, "PROFILE_NEVER"),
        ] {
            assert_eq!(wgsl_u32(&m, name), id, "{name}");
        }
    }

    #[test]
    fn the_campaign_buffer_holds_the_rust_f32_values() {
        let mut params = Params::default();
        params.vehicle.mass = 351.123_456_789;
        let cfg = config(params);
        let c = encode_campaign(&cfg, 30_000);
        assert_eq!(c.vc.mass, 351.123_456_789_f64 as f32);
        assert_eq!(c.vc.fmax, (0.8 * 351.123_456_789 * 9.81 / 4.0) as f32);
        assert_eq!(c.dt, 1e-3f32);
        assert_eq!(c.total_steps, 30_000);
        assert_eq!(c.steps_per_sample, 10);
        assert_eq!((c.seed_lo, c.seed_hi), (0x9abc_def0, 0x1234_5678));
        assert_eq!(c.lead_n, 2);
        assert_eq!(&c.lead_k[..3], &[0, 12_500, NEVER]);
        assert_eq!((c.lead_u[0], c.lead_u[1]), (60.0, 30.0));
        assert_eq!(c.cos_alpha_e, 0.1f32.cos());
    }

    #[test]
    fn lane_buffers_hold_their_fields_where_the_structs_say() {
        let mut cfg = config(Params::default());
        let n = cfg.template.params.platoon.vehicles;
        let mut plant = vec![[cfg.template.params.vehicle.motor; 4]; n];
        plant[1][2].j_a *= 1.25;
        let draw = crate::engine::RunDraw {
            run: 0x0000_0007_0000_0003,
            plant,
            faults: vec![Fault {
                vehicle: 1,
                wheel: 2,
                component: Component::Tau,
                sensor_mode: SensorMode::Bias,
                profile: Profile::Abrupt,
                magnitude: 3.5,
                onset_s: 2.0,
            }],
        };
        cfg.noise_std = (0.0, 0.0);
        let lane = Lane::new(&draw, Some(crate::reconfig::Policy::Paper));
        let mut w = vec![0u32; lane_input_words(n)];
        encode_lane_input(&cfg, &lane, &mut w).unwrap();
        // word offsets and sizes from naga's reflection, not from the Rust structs
        let m = wgsl::validate(&KernelSource::campaign(n).unwrap().files())
            .unwrap()
            .module;
        let at = |st: &str, member: &str| {
            naga_struct(&m, st)
                .0
                .iter()
                .find(|x| x.name == member)
                .unwrap_or_else(|| panic!("{st}.{member}"))
                .offset
                / 4
        };
        let words = |st: &str| naga_struct(&m, st).1 / 4;
        assert_eq!(w[at("LaneInput", "run_lo")], 3);
        assert_eq!(w[at("LaneInput", "run_hi")], 7);
        assert_eq!(
            w[at("LaneInput", "policy")],
            crate::reconfig::Policy::Paper.id()
        );
        assert_eq!(w[at("LaneInput", "noise")], 0);
        assert_eq!(w[at("LaneInput", "n_faults")], 1);
        // the batch's thresholds, and a lane's own settings (a sweep point)
        let th = at("LaneInput", "thresholds");
        assert_eq!(
            f32::from_bits(w[th]),
            at_most::<f32>(cfg.template.thresholds.r1)
        );
        assert_eq!(w[th + 2], cfg.template.thresholds.debounce.max(1));
        let mut own = lane;
        let mut t = cfg.template.thresholds;
        t.r1 = 0.3;
        t.r2 = 1.0 / 3.0;
        t.debounce = 4;
        own.settings = Some(crate::engine::LaneSettings {
            thresholds: t,
            noise_std: (0.25, 0.125),
        });
        let mut o = vec![0u32; lane_input_words(n)];
        encode_lane_input(&cfg, &own, &mut o).unwrap();
        assert_eq!(f32::from_bits(o[th]), at_most::<f32>(0.3));
        assert_eq!(f32::from_bits(o[th + 1]), at_most::<f32>(1.0 / 3.0));
        assert_eq!(o[th + 2], 4);
        assert_eq!(o[at("LaneInput", "noise")], 1);
        assert_eq!(f32::from_bits(o[at("LaneInput", "noise_std_i")]), 0.25);
        assert_eq!(f32::from_bits(o[at("LaneInput", "noise_std_w")]), 0.125);
        let f = at("LaneInput", "faults");
        assert_eq!(w[f + at("Fault", "component")], Component::Tau.id());
        assert_eq!(w[f + at("Fault", "wheel")], 2);
        assert_eq!(f32::from_bits(w[f + at("Fault", "full")]), 3.5);
        assert_eq!(w[f + at("Fault", "k_on")], 2000);
        assert_eq!(
            w[f + words("Fault") + at("Fault", "k_on")],
            0,
            "one fault only"
        );
        let j_a = |v: usize, j: usize| {
            let k = at("LaneInput", "plant") + (4 * v + j) * words("WheelDrive");
            f32::from_bits(w[k + at("WheelDrive", "j_a")])
        };
        let d = WheelDrive::<f32>::from_params(&draw.plant[1][2]);
        assert_eq!(j_a(1, 2), d.j_a);
        assert_ne!(j_a(1, 1), d.j_a);
        let x0 = initial_positions(&cfg);
        let mut s = vec![0u32; lane_state_words(n)];
        initial_lane_state(&x0, &mut s);
        assert_eq!(s[at("LaneState", "collision_k")], NEVER);
        assert_eq!(s[at("LaneState", "departure_k")], NEVER);
        assert_eq!(f32::from_bits(s[at("LaneState", "min_gap")]), f32::INFINITY);
        let hi_x = |v: usize| {
            let k = at("LaneState", "vehicles") + v * words("VehicleState");
            f32::from_bits(s[k + at("VehicleState", "split") + at("SplitState", "hi") + 11])
        };
        assert_eq!(hi_x(1), x0[1] as f32);
        assert!(x0[1] != 0.0);
        let declared = |wheel: usize| {
            s[at("LaneState", "wheels")
                + wheel * words("WheelState")
                + at("WheelState", "declared")]
        };
        assert!((0..4 * n).all(|k| declared(k) == NEVER));
    }
}
