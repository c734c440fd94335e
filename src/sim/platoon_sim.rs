//! Platoons through time: the whole `S_o = f(S_m, S_c, S_r)` loop, written
//! once.
//!
//! [`Platoons<L>`] steps `L::WIDTH` runs of one template together, one per
//! lane of the number type `L` ([`LaneReal`]). The scalar simulator
//! [`PlatoonSim<R>`] is the one-lane case (`f64`, `f32`, the counting
//! float), with the accessors the scenarios record and the energy audit;
//! the SIMD kernel (`engine::simd::kernel::Batch`) is the same loop over
//! `Lanes<W>`. What differs between lanes (plant, faults, policy,
//! reconfigurations, noise: [`LaneInputs`]) is data, masks and per-lane
//! factors; the discrete part runs per lane in the [`Supervisor`].
//!
//! Each step (integer counter `k`, `t = k dt`):
//! 1. fault effects at `t`;
//! 2. commanded voltages: each vehicle's interdistance law towards the
//!    vehicle its range sensor saw at the end of the previous step
//!    ([`crate::model::platoon::sees`]), with that vehicle's previous
//!    command as the feed-forward, or the leader's profile where it saw
//!    nobody;
//! 3. one RK4 step per vehicle (voltages, parameters and steering held);
//! 4. sensor samples (with sensor faults) fed to each wheel's ARR window;
//! 5. every diagnosis period: residuals, coherence vectors, decisions, the
//!    policy's actions (effective from the next step);
//! 6. the range sensors on the new state (who follows whom at the next step),
//!    and every diagnosis period the mission monitors.
//!
//! What observes the loop without acting on it rides on it as a
//! [`StepObserver`] (`sim::observer`), the argument of [`Platoons::step`]:
//! the energy audit around each vehicle's RK4 step ([`PlatoonSim`]), and at
//! each vehicle's diagnosis sample the threshold ROC's shadow diagnosers
//! (`sim::roc_shadows`) and the false-alarm scale (`sim::false_alarm`),
//! carried by `sim::riders::DiagnosisRiders`. With `()` the step compiles
//! to the loop without them; an observer reads, it never writes what the
//! model or the acting diagnoser reads, so the bits are the same with it.
//!
//! The vehicles are independent within a step (every command is set before
//! any vehicle moves), so a vehicle's sensors are sampled right after its
//! own RK4 step. Nothing in [`Platoons::step`] allocates once the run has
//! started except the push of a (rare) event record.
//!
//! Where the loop skips work, it is work that would change nothing (and so
//! the bits are those of the plain loop; `tests/it/simd_parity.rs`): a lane's
//! fault effects are re-evaluated only from [`Fault::next_change`] on, a
//! vehicle's fault- and configuration-dependent inputs only when those
//! changed (`inputs_stale`), the `tau` faults are asked once per step
//! ([`VehicleInputs::tau_wheels`]), and a lane's supervisor is called only
//! where a residual is out of its thresholds or a debounce count runs
//! ([`Supervisor::counting`]). Loops over the 14 states and the 4 wheels
//! are written out (`each_state!`, `each_wheel!`: as loops, LLVM vectorises
//! them across states or wheels with gathers), and no lane structure is
//! copied by value in the step (LLVM turns such copies into `memcpy` calls).

use super::energy::{vehicle_energy, vehicle_power, EnergyAudit, PowerFlows};
pub use super::false_alarm::{threshold_ratio, MAX_TRACKED_DEBOUNCE};
use super::integrator::rk4_step_split;
pub use super::observer::StepObserver;
use super::observer::{Diagnosis, LaneRecord};
use super::riders::DiagnosisRiders;
pub use super::roc_shadows::MAX_ROC_LEVELS;
use super::supervisor::Supervisor;
use crate::faults::{Component, Fault, SensorMode, WheelFaultEffect};
use crate::fdi::residuals::estimated_tyre_force;
use crate::fdi::{ArrWindow, Measurement, Thresholds};
use crate::lane::{any, or_assign, LaneReal, Mask};
use crate::mission::{not_above, separation_of, MissionRecord};
use crate::model::platoon::{
    feed_forward, follower_voltage, in_lane, lane_keeping_steer, sees, Interdistance,
    LateralControl, LateralGains, LeadProfile,
};
use crate::model::vehicle::{
    vehicle_derivatives_with, x_speed, SplitState, VehicleConsts, VehicleInputs, I0, NS, THETA, VX,
    VY, W0, X, Y, YAW,
};
use crate::model::wheel::WheelDrive;
use crate::model::{MotorParams, Params};
use crate::real::{at_most, Arith, Real};
use crate::reconfig::{Policy, VehicleConfig};
use crate::rng::{box_muller, philox4x32_10, seed_key, stream_counter, streams, RngReal};
use crate::Invalid;

/// Everything that defines one platoon run.
#[derive(Debug, Clone)]
pub struct RunSpec {
    /// Nominal parameters (the diagnoser's model, and the plant's unless `plant` is set).
    pub params: Params,
    /// Actual wheel-drive parameters per vehicle and wheel (manufacturing spread).
    pub plant: Option<Vec<[MotorParams; 4]>>,
    /// Integration step [s].
    pub dt: f64,
    /// Diagnosis (residual window) period [s]; rounded to a whole number of steps.
    pub diag_period: f64,
    pub duration: f64,
    pub thresholds: Thresholds,
    pub policy: Policy,
    pub lead: LeadProfile,
    pub faults: Vec<Fault>,
    /// White Gaussian sensor noise, drawn from the run's Philox stream.
    pub noise: Option<SensorNoise>,
    /// Lane keeping of the platoon members (`None`: open-loop steering, the
    /// paper's figures).
    pub lateral: Option<LateralControl>,
    /// The time from which the string monitors watch [s] (0: the whole
    /// run; a later time leaves the start from rest and the initial gaps
    /// out of the string-stability figures).
    pub string_from: f64,
}

/// Sensor noise of one run: standard deviations and the keys of its stream.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorNoise {
    /// Current sensors [A].
    pub current_std: f64,
    /// Wheel-speed sensors [rad/s].
    pub speed_std: f64,
    pub seed: u64,
    pub run: u64,
}

/// Philox block of the noise of wheel `j` of vehicle `v` after step `k`:
/// `((k * n + v) * 4 + j)`; its four words give the current's and the speed's
/// normal draws (Box-Muller, two words each). Mirrored by `noise_block` in WGSL.
#[inline(always)]
pub fn noise_block(k: u64, n: usize, v: usize, j: usize) -> u32 {
    ((k * n as u64 + v as u64) * 4 + j as u64) as u32
}

/// `(n_i, n_w)`: the two standard normal draws of a noise block.
#[inline(always)]
pub fn noise_normals<R: RngReal>(seed: u64, run: u64, block: u32) -> (R, R) {
    let w = philox4x32_10(
        stream_counter(run, streams::SENSOR_NOISE, block),
        seed_key(seed),
    );
    (
        box_muller(R::open_uniform_from_u32(w[0]), R::uniform_from_u32(w[1])),
        box_muller(R::open_uniform_from_u32(w[2]), R::uniform_from_u32(w[3])),
    )
}

/// The whole number of steps of `dt` nearest to `duration` (as `f64`:
/// `duration / dt` rounded): a run's horizon, a diagnosis period. The one
/// place where a time becomes a step count.
#[inline]
pub fn steps_of(duration: f64, dt: f64) -> f64 {
    (duration / dt).round()
}

impl RunSpec {
    /// Steps per diagnosis sample.
    pub fn steps_per_sample(&self) -> u64 {
        (steps_of(self.diag_period, self.dt) as u64).max(1)
    }
    /// Total number of steps.
    pub fn total_steps(&self) -> u64 {
        steps_of(self.duration, self.dt) as u64
    }
}

/// What differs between the runs a [`Platoons`] steps together: one run's
/// draws under one policy. Built once per lane, by [`RunSpec::lane_inputs`]
/// for a scenario and by `engine::BatchConfig::lane_inputs` for a campaign's
/// lane (which the CPU batch steps and the GPU layout encodes); borrowed, not
/// cloned.
#[derive(Debug, Clone, Copy)]
pub struct LaneInputs<'a> {
    /// Actual drive parameters per vehicle and wheel (`None`: the nominal ones).
    pub plant: Option<&'a [[MotorParams; 4]]>,
    pub faults: &'a [Fault],
    pub policy: Policy,
    /// Sensor noise; `None` where there is none (both deviations zero).
    pub noise: Option<SensorNoise>,
    pub thresholds: Thresholds,
}

impl RunSpec {
    /// This run's [`LaneInputs`].
    pub fn lane_inputs(&self) -> LaneInputs<'_> {
        LaneInputs {
            plant: self.plant.as_deref(),
            faults: &self.faults,
            policy: self.policy,
            noise: self.noise,
            thresholds: self.thresholds,
        }
        .without_silent_noise()
    }
}

impl LaneInputs<'_> {
    /// `noise` only where it makes some (a zero deviation draws nothing).
    pub fn without_silent_noise(mut self) -> Self {
        self.noise = self
            .noise
            .filter(|z| z.current_std > 0.0 || z.speed_std > 0.0);
        self
    }
}

/// What the active faults do to one wheel, per lane (identity when healthy).
#[derive(Clone, Copy)]
struct WheelFactors<L: LaneReal> {
    r_m: L,
    l_m: L,
    k: L,
    r_a: L,
    j_a: L,
    u: L,
    tau: L,
    /// `1 + gain` and bias of the current and speed sensors.
    i_gain1: L,
    i_bias: L,
    i_stuck: Mask<L>,
    w_gain1: L,
    w_bias: L,
    w_stuck: Mask<L>,
}

impl<L: LaneReal> WheelFactors<L> {
    fn identity() -> Self {
        let (one, zero) = (L::c(1.0), L::c(0.0));
        WheelFactors {
            r_m: one,
            l_m: one,
            k: one,
            r_a: one,
            j_a: one,
            u: one,
            tau: zero,
            i_gain1: one,
            i_bias: zero,
            i_stuck: L::per_lane(|_| false),
            w_gain1: one,
            w_bias: zero,
            w_stuck: L::per_lane(|_| false),
        }
    }

    /// Lane `l` takes the effect `e` (each factor rounded once, `R::c`).
    fn set_lane(&mut self, l: usize, e: &WheelFaultEffect) {
        let c = <L::Elem as Arith>::c;
        self.r_m.set_lane(l, c(e.r_m_factor));
        self.l_m.set_lane(l, c(e.l_m_factor));
        self.k.set_lane(l, c(e.k_factor));
        self.r_a.set_lane(l, c(e.r_a_factor));
        self.j_a.set_lane(l, c(e.j_a_factor));
        self.u.set_lane(l, c(e.u_factor));
        self.tau.set_lane(l, c(e.tau_extra));
        self.i_gain1.set_lane(l, c(1.0 + e.sensor_i.gain));
        self.i_bias.set_lane(l, c(e.sensor_i.bias));
        self.i_stuck[l] = e.sensor_i.stuck;
        self.w_gain1.set_lane(l, c(1.0 + e.sensor_w.gain));
        self.w_bias.set_lane(l, c(e.sensor_w.bias));
        self.w_stuck[l] = e.sensor_w.stuck;
    }
}

/// The sensor noise of each lane ([`SensorNoise`]); lanes without noise
/// are off (and draw from key 0, unused).
#[derive(Clone)]
struct NoiseLanes<L: LaneReal> {
    on: Mask<L>,
    /// Philox key (`seed_key`) and the run's counter words (`stream_counter`).
    key: [L::Arr<u32>; 2],
    run: [L::Arr<u32>; 2],
    current_std: L,
    speed_std: L,
}

impl<L: LaneReal> NoiseLanes<L> {
    fn new(noise: impl Fn(usize) -> Option<SensorNoise>) -> Self {
        let mut z = NoiseLanes {
            on: L::per_lane(|_| false),
            key: [L::per_lane(|_| 0); 2],
            run: [L::per_lane(|_| 0); 2],
            current_std: L::c(0.0),
            speed_std: L::c(0.0),
        };
        for l in 0..L::WIDTH {
            if let Some(n) = noise(l) {
                let key = seed_key(n.seed);
                let ctr = stream_counter(n.run, streams::SENSOR_NOISE, 0);
                z.on[l] = true;
                (z.key[0][l], z.key[1][l]) = (key[0], key[1]);
                (z.run[0][l], z.run[1][l]) = (ctr[2], ctr[3]);
                z.current_std.set_lane(l, L::Elem::c(n.current_std));
                z.speed_std.set_lane(l, L::Elem::c(n.speed_std));
            }
        }
        z
    }
}

/// What the string monitors saw of one vehicle in every lane
/// (`mission::VehicleString` in the kernel's precision, [`Platoons::watch_string`]).
#[derive(Clone, Copy)]
struct StringLanes<L> {
    peak_error: L,
    min_speed: L,
    max_speed: L,
    min_ttc: L,
}

impl<L: LaneReal> StringLanes<L> {
    fn new() -> Self {
        let w = crate::mission::VehicleString::default();
        StringLanes {
            peak_error: L::c(w.peak_error),
            min_speed: L::c(w.min_speed),
            max_speed: L::c(w.max_speed),
            min_ttc: L::c(w.min_ttc),
        }
    }

    fn lane(&self, l: usize) -> crate::mission::VehicleString {
        crate::mission::VehicleString {
            peak_error: self.peak_error.lane_f64(l),
            min_speed: self.min_speed.lane_f64(l),
            max_speed: self.max_speed.lane_f64(l),
            min_ttc: self.min_ttc.lane_f64(l),
        }
    }
}

/// The smaller of `a` and `b` as the WGSL kernel's `select(a, b, b < a)`
/// reads it (`b` where it is smaller, else `a`): [`Arith::max_with`] of the
/// negations, which are exact.
#[inline(always)]
fn min_with<R: Arith>(a: R, b: R) -> R {
    -((-a).max_with(-b))
}

/// `L::WIDTH` platoon runs of one template, stepped together, one per lane.
#[derive(Clone)]
pub struct Platoons<L: LaneReal> {
    n: usize,
    dt: L,
    dt64: f64,
    steps_per_sample: u64,
    total_steps: u64,
    step: u64,
    consts: VehicleConsts<L>,
    law: Interdistance<L>,
    /// Nominal `k / rad` (the feed-forward's back-EMF per unit of speed).
    k_over_rad: L,
    /// `width / 2`, `lane_width / 2`: the lane predicate's constants.
    half_width: L::Elem,
    half_lane_width: L::Elem,
    /// `length / 2` and the square of the footprints' reach
    /// (`Geometry::reach`): the collision monitor's constants.
    half_length: L::Elem,
    footprint_r2: L::Elem,
    /// The range sensor's reach and the vehicle width ([`sees`]).
    range: L::Elem,
    width: L::Elem,
    lateral: Option<LateralGains<L>>,
    /// The diagnoser's wheel drive.
    nominal: WheelDrive<L::Elem>,
    lead: LeadProfile,
    /// [`RunSpec::string_from`].
    string_from: f64,
    /// The string monitors, by vehicle.
    string: Vec<StringLanes<L>>,
    /// `alpha_e` and its `(sin, cos)`, once: the inputs select them.
    alpha_e: L::Elem,
    sin_cos_alpha_e: (L::Elem, L::Elem),
    /// The integrated state, exact as `hi + lo`.
    split: Vec<SplitState<L>>,
    /// `hi + lo` rounded: what the derivatives, controllers and sensors see.
    state: Vec<[L; NS]>,
    x0: Vec<f64>,
    plant: Vec<[WheelDrive<L>; 4]>,
    freed: Vec<[Mask<L>; 4]>,
    removed: Vec<Mask<L>>,
    /// Freed wheels over 4, per vehicle and lane (the feed-forward's `missing`).
    missing: Vec<L>,
    factors: Vec<[WheelFactors<L>; 4]>,
    /// The command of the step (until the next step's commands are set:
    /// what the vehicle broadcast, the feed-forward of whoever follows it).
    u_cmd: Vec<L>,
    /// Per vehicle and lane, as its range sensor saw the state at the end
    /// of the last step ([`Platoons::sense`]): the vehicle it follows
    /// ([`NO_TARGET`]: none), its X gap to it (`inf` where none), and
    /// whether each vehicle is a platoon member in the lane.
    target: Vec<L::Arr<u8>>,
    target_gap: Vec<L>,
    member: Vec<Mask<L>>,
    /// Per vehicle and lane: its command jumped by more than
    /// [`crate::fdi::JUMP_MASK_V`] within the current diagnosis window
    /// (the window is not judged), and whether the last sample's was.
    jumped: Vec<Mask<L>>,
    masked: Vec<Mask<L>>,
    /// Per vehicle, this step: the feed-forward it offers its follower and
    /// its X speed before the step (scratch of `command_voltages`).
    offer: Vec<(L, L)>,
    wheel_u_cmd: Vec<[L; 4]>,
    inputs: Vec<VehicleInputs<L>>,
    /// Whether a vehicle's faults or configuration changed since its inputs
    /// were last derived from them.
    inputs_stale: Vec<bool>,
    held: Vec<[(L, L); 4]>,
    windows: Vec<[ArrWindow<L>; 4]>,
    /// `(r1, r2)` per wheel at the last diagnosis sample.
    residuals: Vec<[(L, L); 4]>,
    sup: Vec<Supervisor>,
    faults: Vec<Vec<Fault>>,
    /// Distinct `(vehicle, wheel)` with a fault, per lane.
    fault_wheels: Vec<Vec<(usize, usize)>>,
    /// Per lane, the time from which its fault effects must be evaluated
    /// again ([`Fault::next_change`]); until then they are unchanged.
    faults_next: L::Arr<f64>,
    /// Each lane's thresholds of `|r1|` and `|r2|`, rounded down to the
    /// lane precision ([`at_most`]): a residual within them is within the
    /// lane's `f64` thresholds.
    th_r1: L,
    th_r2: L,
    /// [`Supervisor::counting`] per vehicle and lane, as of its last call
    /// (only `diagnose_vehicle(v, ..)` changes what it depends on).
    counting: Vec<Mask<L>>,
    noise: NoiseLanes<L>,
    any_noise: bool,
    /// Lanes whose state went non-finite (at a diagnosis sample); their
    /// supervisors and monitors stop there.
    diverged: Mask<L>,
}

/// A vehicle whose range sensor sees nobody ([`Platoons::sense`]).
pub const NO_TARGET: u8 = u8::MAX;

/// The lanes where `|r1| <= th1` and `|r2| <= th2` (false for NaN, as it
/// must be: a NaN residual is incoherent).
#[inline(always)]
fn within_thresholds<L: LaneReal>(r1: L, r2: L, th1: L, th2: L) -> Mask<L> {
    L::per_lane(|l| {
        (num_traits::Float::abs(r1.lane(l)) <= th1.lane(l))
            & (num_traits::Float::abs(r2.lane(l)) <= th2.lane(l))
    })
}

/// `a[l] = x` where `m[l]`.
#[inline(always)]
fn set_where<L: LaneReal, T: Copy>(a: &mut L::Arr<T>, m: &Mask<L>, x: T) {
    for l in 0..L::WIDTH {
        if m[l] {
            a[l] = x;
        }
    }
}

/// Lane `l` of `drive` takes `d`.
fn set_drive_lane<L: LaneReal>(drive: &mut WheelDrive<L>, l: usize, d: &WheelDrive<L::Elem>) {
    drive.r_m.set_lane(l, d.r_m);
    drive.l_m.set_lane(l, d.l_m);
    drive.k.set_lane(l, d.k);
    drive.r_a.set_lane(l, d.r_a);
    drive.j_a.set_lane(l, d.j_a);
}

/// The lanes where `x` is not finite.
#[inline(always)]
fn non_finite<L: LaneReal>(x: &L) -> Mask<L> {
    L::per_lane(|l| !num_traits::Float::is_finite(x.lane(l)))
}

/// Bytes of the per-vehicle arrays a vehicle-step reads and writes, per
/// lane (all of it L1/L2-resident).
pub fn bytes_per_vehicle_step<L: LaneReal>() -> usize {
    use std::mem::size_of;
    let per_vehicle = size_of::<SplitState<L>>()
        + size_of::<[L; NS]>()
        + size_of::<[WheelDrive<L>; 4]>()
        + size_of::<[Mask<L>; 4]>()
        + size_of::<Mask<L>>()
        + size_of::<[WheelFactors<L>; 4]>()
        + size_of::<L>()
        + size_of::<[L; 4]>()
        + size_of::<VehicleInputs<L>>()
        + size_of::<[(L, L); 4]>()
        + size_of::<[ArrWindow<L>; 4]>();
    per_vehicle / L::WIDTH
}

impl<L: LaneReal> Platoons<L> {
    /// `lanes` (1 to `L::WIDTH`) of `template` (its parameters, step,
    /// horizon, leader profile and lane keeping); lanes past the last
    /// repeat it.
    pub fn new(template: &RunSpec, lanes: &[LaneInputs]) -> Self {
        assert!(
            !lanes.is_empty() && lanes.len() <= L::WIDTH,
            "1 to {} lanes",
            L::WIDTH
        );
        let lane = |l: usize| lanes[l.min(lanes.len() - 1)].without_silent_noise();
        let p = &template.params;
        let n = p.platoon.vehicles;
        let nominal = WheelDrive::<L>::from_params(&p.vehicle.motor);
        let mut plant = vec![[nominal; 4]; n];
        for l in 0..L::WIDTH {
            if let Some(pl) = lane(l).plant {
                for (v, wheels) in pl.iter().enumerate().take(n) {
                    for (j, m) in wheels.iter().enumerate() {
                        let d = WheelDrive::<L::Elem>::from_params(m);
                        set_drive_lane(&mut plant[v][j], l, &d);
                    }
                }
            }
        }
        let zero = L::c(0.0);
        let mut split = Vec::with_capacity(n);
        let mut x0 = vec![0.0; n];
        let mut x = 0.0;
        for (v, x0v) in x0.iter_mut().enumerate() {
            if v > 0 {
                x -= p.platoon.initial_gaps[v - 1];
            }
            *x0v = x;
            let mut s = SplitState::new(&[zero; NS]);
            s.hi[X] = L::c(x);
            s.fold();
            split.push(s);
        }
        let state = split.iter().map(|s| s.value()).collect();
        let zero_inputs = VehicleInputs::straight(nominal, zero);
        let geometry = p.geometry();
        let faults: Vec<Vec<Fault>> = (0..L::WIDTH)
            .map(|l| {
                lane(l)
                    .faults
                    .iter()
                    .filter(|f| f.vehicle < n && f.wheel < 4)
                    .copied()
                    .collect()
            })
            .collect();
        let fault_wheels = faults
            .iter()
            .map(|fs| {
                let mut w: Vec<(usize, usize)> = fs.iter().map(|f| (f.vehicle, f.wheel)).collect();
                w.sort_unstable();
                w.dedup();
                w
            })
            .collect();
        let threshold = |r: fn(&Thresholds) -> f64| {
            crate::lane::lanes::<L>(|l| at_most(r(&lane(l).thresholds)))
        };
        let alpha_e = L::Elem::c(p.platoon.alpha_e);
        let mut p = Platoons {
            n,
            dt: L::c(template.dt),
            dt64: template.dt,
            steps_per_sample: template.steps_per_sample(),
            total_steps: template.total_steps(),
            step: 0,
            consts: VehicleConsts::from_params(&p.vehicle),
            law: Interdistance::from_params(&p.platoon),
            k_over_rad: L::c(p.vehicle.motor.k / p.vehicle.wheel_radius),
            half_width: L::Elem::c(0.5 * p.vehicle.width),
            half_lane_width: L::Elem::c(0.5 * p.platoon.lane_width),
            half_length: L::Elem::c(0.5 * p.vehicle.length),
            footprint_r2: L::Elem::c(geometry.reach() * geometry.reach()),
            range: L::Elem::c(p.platoon.range),
            width: L::Elem::c(p.vehicle.width),
            lateral: template.lateral.as_ref().map(LateralGains::from_control),
            nominal: WheelDrive::from_params(&p.vehicle.motor),
            lead: template.lead,
            string_from: template.string_from,
            string: vec![StringLanes::new(); n],
            alpha_e,
            sin_cos_alpha_e: Arith::sin_cos(alpha_e),
            split,
            state,
            x0,
            plant,
            freed: vec![[L::per_lane(|_| false); 4]; n],
            removed: vec![L::per_lane(|_| false); n],
            missing: vec![zero; n],
            factors: vec![[WheelFactors::identity(); 4]; n],
            u_cmd: vec![zero; n],
            target: vec![L::per_lane(|_| NO_TARGET); n],
            target_gap: vec![L::c(f64::INFINITY); n],
            member: vec![L::per_lane(|_| false); n],
            jumped: vec![L::per_lane(|_| false); n],
            masked: vec![L::per_lane(|_| false); n],
            offer: vec![(zero, zero); n],
            wheel_u_cmd: vec![[zero; 4]; n],
            inputs: vec![zero_inputs; n],
            inputs_stale: vec![true; n],
            held: vec![[(zero, zero); 4]; n],
            windows: vec![[ArrWindow::open(Measurement::default()); 4]; n],
            residuals: vec![[(zero, zero); 4]; n],
            sup: (0..L::WIDTH)
                .map(|l| Supervisor::new(n, lane(l).thresholds, lane(l).policy, geometry))
                .collect(),
            any_noise: (0..L::WIDTH).any(|l| lane(l).noise.is_some()),
            noise: NoiseLanes::new(|l| lane(l).noise),
            faults,
            fault_wheels,
            faults_next: L::per_lane(|_| 0.0),
            counting: vec![L::per_lane(|_| false); n],
            th_r1: threshold(|t| t.r1),
            th_r2: threshold(|t| t.r2),
            diverged: L::per_lane(|_| false),
        };
        p.sense();
        p
    }

    /// Each lane's thresholds (what its diagnosis observers scale:
    /// [`DiagnosisRiders`]).
    pub fn lane_thresholds(&self) -> Vec<Thresholds> {
        self.sup.iter().map(|s| s.thresholds()).collect()
    }

    /// Runtime control: lane `l`'s leader drives on `u` [V] from the next
    /// step on (its lead profile is replaced by the constant `u`).
    pub fn set_lead_voltage(&mut self, u: f64) {
        self.lead = LeadProfile::constant(u);
    }

    /// Runtime control: lane `l` takes `fault` (its `onset_s` is when it
    /// acts), effective from the next step at or after the onset.
    pub fn add_fault(&mut self, l: usize, fault: Fault) {
        self.faults[l].push(fault);
        let w = &mut self.fault_wheels[l];
        if !w.contains(&(fault.vehicle, fault.wheel)) {
            w.push((fault.vehicle, fault.wheel));
            w.sort_unstable();
        }
        // re-evaluated at the next step
        self.faults_next[l] = f64::NEG_INFINITY;
    }

    /// Runtime control: lane `l` drops every fault of wheel `wheel` of
    /// vehicle `vehicle`; the wheel is healthy again from the next step.
    pub fn clear_faults(&mut self, l: usize, vehicle: usize, wheel: usize) {
        self.faults[l].retain(|f| !(f.vehicle == vehicle && f.wheel == wheel));
        // the wheel stays in `fault_wheels`: its factors go back to identity
        self.faults_next[l] = f64::NEG_INFINITY;
    }

    pub fn vehicles(&self) -> usize {
        self.n
    }
    pub fn step_count(&self) -> u64 {
        self.step
    }
    /// Steps to the template's horizon.
    pub fn total_steps(&self) -> u64 {
        self.total_steps
    }
    /// `t = k dt` from the integer step counter.
    pub fn time(&self) -> f64 {
        self.step as f64 * self.dt64
    }
    /// Lane `l`'s decisions, reconfigurations and monitors so far.
    pub fn supervisor(&self, l: usize) -> &Supervisor {
        &self.sup[l]
    }
    /// Whether lane `l` diverged (its state went non-finite).
    pub fn diverged(&self, l: usize) -> bool {
        self.diverged[l]
    }
    /// State `k` of vehicle `v` in lane `l`, exact (`hi + lo` in `f64`).
    pub fn exact(&self, v: usize, k: usize, l: usize) -> f64 {
        self.split[v].hi[k].lane_f64(l) + self.split[v].lo[k].lane_f64(l)
    }
    /// Initial X of vehicle `v`.
    pub fn x_start(&self, v: usize) -> f64 {
        self.x0[v]
    }
    /// Distance travelled by lane `l`'s current leader (0 without one).
    pub fn leader_distance(&self, l: usize) -> f64 {
        self.sup[l]
            .leader()
            .map(|ld| self.exact(ld, X, l) - self.x0[ld])
            .unwrap_or(0.0)
    }

    /// One step of every lane, `observer` around each vehicle's RK4 step
    /// and its diagnosis samples (`()`: nothing); true when a lane diverged
    /// at this step.
    #[inline(always)]
    pub fn step(&mut self, observer: &mut impl StepObserver<L>) -> bool {
        let t = self.time();
        self.apply_faults(t);
        self.command_voltages(t);
        let dt = self.dt;
        for v in 0..self.n {
            self.update_inputs(v);
            let (consts, inp) = (&self.consts, &self.inputs[v]);
            observer.before(consts, inp, &self.state[v]);
            let tau_on = inp.tau_wheels();
            rk4_step_split(
                &mut self.split[v],
                dt,
                #[inline(always)]
                |s| vehicle_derivatives_with(consts, inp, tau_on, s),
            );
            self.state[v] = self.split[v].value();
            observer.after(consts, inp, &self.state[v]);
            // the sensors of the step's end, while the out-of-order core
            // still overlaps them with the next vehicle's stages
            self.sample_sensors(v, self.step + 1);
        }
        self.step += 1;
        let mut newly_diverged = false;
        let sample = self.step.is_multiple_of(self.steps_per_sample);
        if sample {
            newly_diverged = self.check_divergence();
            if newly_diverged && (0..L::WIDTH).all(|l| self.diverged[l]) {
                return true;
            }
            self.diagnose(self.time(), observer);
        }
        self.sense();
        if sample {
            self.watch_mission(self.time());
        }
        newly_diverged
    }

    #[inline(never)]
    fn apply_faults(&mut self, t: f64) {
        for l in 0..L::WIDTH {
            // the lane's factors are those of an earlier step until then
            if t < self.faults_next[l] {
                continue;
            }
            self.faults_next[l] = self.faults[l]
                .iter()
                .map(|f| f.next_change(t))
                .fold(f64::INFINITY, f64::min);
            for &(v, j) in &self.fault_wheels[l] {
                let mut e = WheelFaultEffect::default();
                for f in self.faults[l]
                    .iter()
                    .filter(|f| f.vehicle == v && f.wheel == j)
                {
                    e.apply(f, f.severity(t));
                }
                self.factors[v][j].set_lane(l, &e);
                self.inputs_stale[v] = true;
            }
        }
    }

    /// What each vehicle's forward range sensor sees on the current
    /// (sampled) state: the nearest vehicle it [`sees`], its X gap (exact in
    /// the split representation) and who is a platoon member in the lane;
    /// into `target`, `target_gap`, `member`. Called once the step's
    /// policy actions are applied, for the next step's commands and this
    /// step's monitors.
    #[inline(always)]
    fn sense(&mut self) {
        let (hw, hlw) = (self.half_width, self.half_lane_width);
        for u in 0..self.n {
            let (removed, y) = (&self.removed[u], &self.state[u][Y]);
            self.member[u] = L::per_lane(|l| !removed[l] && in_lane(y.lane(l), hw, hlw));
        }
        let (range, width) = (self.range, self.width);
        for v in 0..self.n {
            let (sv, yv, own) = (&self.split[v], self.state[v][Y], self.member[v]);
            let mut best = L::c(f64::INFINITY);
            let mut target = L::per_lane(|_| NO_TARGET);
            for u in 0..self.n {
                if u == v {
                    continue;
                }
                let su = &self.split[u];
                let gap = (su.hi[X] - sv.hi[X]) + (su.lo[X] - sv.lo[X]);
                let dy = self.state[u][Y] - yv;
                let member = &self.member[u];
                // the nearest so far; on a tie the first in platoon order
                let seen: Mask<L> = L::per_lane(|l| {
                    let g = gap.lane(l);
                    sees(g, dy.lane(l), member[l] & own[l], range, width) & (g < best.lane(l))
                });
                best = L::select(&seen, gap, best);
                set_where::<L, u8>(&mut target, &seen, u as u8);
            }
            self.target[v] = target;
            self.target_gap[v] = best;
        }
    }

    /// Each vehicle's commanded voltage: the interdistance law towards the
    /// vehicle its range sensor sees ([`Self::sense`]), cut to zero where it
    /// is negative at a standstill (a follower brakes to rest, it never
    /// backs up to open its gap), or the leader's profile where it sees
    /// nobody; zero on a removed vehicle. The
    /// feed-forward is what the vehicle followed broadcast at the previous
    /// step (its command as a four-wheel voltage, [`feed_forward`]) where
    /// it is a platoon member in the lane, else the back-EMF voltage of its
    /// speed, `k/rad Xdot`.
    #[inline(always)]
    fn command_voltages(&mut self, t: f64) {
        let zero = L::c(0.0);
        let lead = L::c(self.lead.voltage(t));
        for u in 0..self.n {
            let xd = x_speed(&self.state[u]);
            let (pu, pm) = (self.u_cmd[u], self.missing[u]);
            // the command itself where none of its wheels is freed
            let none_freed: Mask<L> = L::per_lane(|l| pm.lane(l) == L::Elem::c(0.0));
            let v2v = L::select(&none_freed, pu, feed_forward(pu, pm, self.k_over_rad, xd));
            let ff = L::select(&self.member[u], v2v, self.k_over_rad * xd);
            self.offer[u] = (ff, xd);
        }
        for v in 0..self.n {
            let target = &self.target[v];
            let (mut ff, mut p_xd) = (zero, zero);
            for (u, &(ff_u, xd_u)) in self.offer.iter().enumerate() {
                let is: Mask<L> = L::per_lane(|l| target[l] == u as u8);
                ff = L::select(&is, ff_u, ff);
                p_xd = L::select(&is, xd_u, p_xd);
            }
            let own_xd = self.offer[v].1;
            let follow = follower_voltage(&self.law, ff, self.target_gap[v], p_xd, own_xd);
            // a follower brakes to a standstill but never drives backwards
            let backwards: Mask<L> = L::per_lane(|l| {
                follow.lane(l) < L::Elem::c(0.0) && own_xd.lane(l) <= L::Elem::c(0.0)
            });
            let follow = L::select(&backwards, zero, follow);
            let sees_one: Mask<L> = L::per_lane(|l| target[l] != NO_TARGET);
            let u = L::select(&sees_one, follow, lead);
            let u = L::select(&self.removed[v], zero, u);
            // a jump of the command: the window is not judged
            let change = (u - self.u_cmd[v]).abs();
            let jump: Mask<L> =
                L::per_lane(|l| change.lane(l) > L::Elem::c(crate::fdi::JUMP_MASK_V));
            or_assign::<L>(&mut self.jumped[v], &jump);
            self.u_cmd[v] = u;
        }
    }

    /// Sets `self.inputs[v]` for this step, in place: a copy of the inputs
    /// (48 lane vectors) costs LLVM a `memcpy`.
    #[inline(always)]
    fn update_inputs(&mut self, v: usize) {
        let (zero, one) = (L::c(0.0), L::c(1.0));
        let inp = &mut self.inputs[v];
        let removed = &self.removed[v];
        let (se, ce) = self.sin_cos_alpha_e;
        // what depends on the faults and the configuration only, when they
        // changed: the plant with the fault factors (`k = 0` on a freed
        // wheel), the drag, and the front wheels of a removed vehicle
        // steered to `alpha_e`
        if self.inputs_stale[v] {
            self.inputs_stale[v] = false;
            crate::each_wheel!(j => {
                let f = &self.factors[v][j];
                let base = &self.plant[v][j];
                inp.drive[j] = WheelDrive {
                    r_m: base.r_m * f.r_m,
                    l_m: base.l_m * f.l_m,
                    k: L::select(&self.freed[v][j], zero, base.k * f.k),
                    r_a: base.r_a * f.r_a,
                    j_a: base.j_a * f.j_a,
                };
                inp.tau_f[j] = f.tau;
                if j < 2 {
                    inp.alpha[j] = L::select(removed, L::splat(self.alpha_e), zero);
                    inp.cos_alpha[j] = L::select(removed, L::splat(ce), one);
                    inp.sin_alpha[j] = L::select(removed, L::splat(se), zero);
                } else {
                    inp.alpha[j] = zero;
                    inp.cos_alpha[j] = one;
                    inp.sin_alpha[j] = zero;
                }
            });
            inp.update_reciprocals();
        }
        // lane keeping: the front wheels' steering from the sampled Y and
        // theta, every step; a removed vehicle's lanes keep alpha_e
        if let Some(g) = &self.lateral {
            let s = &self.state[v];
            let alpha = lane_keeping_steer(g, s[Y], s[THETA]);
            let (sin_a, cos_a) = Arith::sin_cos(alpha);
            for j in 0..2 {
                inp.alpha[j] = L::select(removed, L::splat(self.alpha_e), alpha);
                inp.cos_alpha[j] = L::select(removed, L::splat(ce), cos_a);
                inp.sin_alpha[j] = L::select(removed, L::splat(se), sin_a);
            }
        }
        // a freed wheel's drive is disconnected: nothing is commanded to it
        crate::each_wheel!(j => {
            let cmd = L::select(&self.freed[v][j], zero, self.u_cmd[v]);
            self.wheel_u_cmd[v][j] = cmd;
            inp.u[j] = cmd * self.factors[v][j].u;
        });
    }

    /// Vehicle `v`'s sensor samples (with sensor faults and noise) at the
    /// end of step `step` (counted from 1), into its ARR windows.
    #[inline(always)]
    fn sample_sensors(&mut self, v: usize, step: u64) {
        let c = &self.consts;
        let s = &self.state[v];
        crate::each_wheel!(j => {
            let f = &self.factors[v][j];
            let (held_i, held_w) = self.held[v][j];
            let i = L::select(&f.i_stuck, held_i, s[I0 + j] * f.i_gain1 + f.i_bias);
            let w = L::select(&f.w_stuck, held_w, s[W0 + j] * f.w_gain1 + f.w_bias);
            // by value, not through `&mut`: that kept `i` and `w` in memory
            let (i, w) = if self.any_noise {
                self.add_noise(step, v, j, i, w)
            } else {
                (i, w)
            };
            self.held[v][j] = (i, w);
            let inp = &self.inputs[v];
            let f_l = estimated_tyre_force(
                c.fmax,
                c.c_x_over_fmax,
                c.px[j],
                c.py[j],
                inp.cos_alpha[j],
                inp.sin_alpha[j],
                c.rad,
                s[VX],
                s[VY],
                s[YAW],
                w,
            );
            self.windows[v][j].accumulate(
                self.dt,
                self.wheel_u_cmd[v][j],
                Measurement { i, w, f_l },
            );
        });
    }

    /// `(i, w)` with sensor noise where a lane has it and the sensor is not
    /// stuck, each lane from its own Philox stream, every lane at once
    /// ([`LaneReal::normals`]).
    #[inline(always)]
    fn add_noise(&self, step: u64, v: usize, j: usize, i: L, w: L) -> (L, L) {
        let z = &self.noise;
        let block = noise_block(step, self.n, v, j);
        let ctr = [
            L::per_lane(|_| block),
            L::per_lane(|_| streams::SENSOR_NOISE),
            z.run[0],
            z.run[1],
        ];
        let (ni, nw) = L::normals(&ctr, &z.key);
        let f = &self.factors[v][j];
        let noisy_i: Mask<L> = L::per_lane(|l| z.on[l] && !f.i_stuck[l]);
        let noisy_w: Mask<L> = L::per_lane(|l| z.on[l] && !f.w_stuck[l]);
        (
            L::select(&noisy_i, i + z.current_std * ni, i),
            L::select(&noisy_w, w + z.speed_std * nw, w),
        )
    }

    /// Marks the lanes with a non-finite state as diverged; true when a
    /// lane newly did.
    #[inline(always)]
    fn check_divergence(&mut self) -> bool {
        let mut bad: Mask<L> = L::per_lane(|_| false);
        for s in &self.state {
            for x in s {
                or_assign::<L>(&mut bad, &non_finite(x));
            }
        }
        let diverged = &self.diverged;
        let newly = any::<L>(&L::per_lane(|l| bad[l] & !diverged[l]));
        or_assign::<L>(&mut self.diverged, &bad);
        newly
    }

    /// The residuals of every wheel (a freed wheel's with `k = 0`), along
    /// the lanes, then the decisions per lane ([`Self::decide`]), each
    /// vehicle's sample shown to `observer` before and after them.
    #[inline(always)]
    fn diagnose(&mut self, t: f64, observer: &mut impl StepObserver<L>) {
        let zero = L::c(0.0);
        let nom = self.nominal;
        for v in 0..self.n {
            // lanes whose diagnosed wheels' residuals are all within the
            // thresholds (a freed wheel's, a removed vehicle's are not diagnosed)
            let mut within: Mask<L> = L::per_lane(|_| true);
            crate::each_wheel!(j => {
                let model = WheelDrive {
                    r_m: L::splat(nom.r_m),
                    l_m: L::splat(nom.l_m),
                    k: L::select(&self.freed[v][j], zero, L::splat(nom.k)),
                    r_a: L::splat(nom.r_a),
                    j_a: L::splat(nom.j_a),
                };
                let (r1, r2) = self.windows[v][j].residuals(&model, self.consts.rad);
                self.residuals[v][j] = (r1, r2);
                self.windows[v][j].reopen();
                let ok = within_thresholds(r1, r2, self.th_r1, self.th_r2);
                let freed = &self.freed[v][j];
                for l in 0..L::WIDTH {
                    within[l] &= freed[l] | ok[l];
                }
            });
            // a window across a command jump is not judged: as if the
            // sample were not there (the debounce counts hold)
            self.masked[v] = self.jumped[v];
            self.jumped[v] = L::per_lane(|_| false);
            or_assign::<L>(&mut within, &self.removed[v]);
            observer.diagnosis(&self.diagnosis_of(v, t));
            self.decide(v, &within, t);
            observer.decided(&self.diagnosis_of(v, t));
        }
    }

    /// Vehicle `v`'s diagnosis sample at `t`, for the observers.
    #[inline(always)]
    fn diagnosis_of(&self, v: usize, t: f64) -> Diagnosis<'_, L> {
        Diagnosis {
            v,
            t,
            residuals: &self.residuals[v],
            freed: &self.freed[v],
            removed: &self.removed[v],
            masked: &self.masked[v],
            diverged: &self.diverged,
        }
    }

    /// Feeds vehicle `v`'s residuals to each lane's supervisor and applies
    /// what its policy decides. A lane whose residuals are all within the
    /// thresholds and whose wheels have no debounce count running is
    /// skipped: [`Supervisor::diagnose_vehicle`] would change nothing there.
    #[inline(never)]
    fn decide(&mut self, v: usize, within: &Mask<L>, t: f64) {
        for l in 0..L::WIDTH {
            if self.diverged[l] || self.masked[v][l] || (within[l] && !self.counting[v][l]) {
                continue;
            }
            let r = &self.residuals[v];
            let res: [(f64, f64); 4] =
                std::array::from_fn(|j| (r[j].0.lane_f64(l), r[j].1.lane_f64(l)));
            let changed = self.sup[l].diagnose_vehicle(v, &res, t);
            self.counting[v][l] = self.sup[l].counting(v);
            if changed {
                self.take_config(l, v);
            }
        }
    }

    /// Lane `l`'s plant and masks take vehicle `v`'s configuration from its
    /// supervisor (effective from the next step).
    fn take_config(&mut self, l: usize, v: usize) {
        let cfg = self.sup[l].config(v);
        for j in 0..4 {
            self.freed[v][j][l] = cfg.freed.contains(j);
        }
        self.removed[v][l] = cfg.removed;
        self.missing[v].set_lane(l, L::Elem::c(0.25 * cfg.freed.len() as f64));
        self.inputs_stale[v] = true;
    }

    /// Runtime control: lane `l`'s vehicle `v` takes the reconfiguration
    /// `cfg` (added to what was done to it) from the next step on, as if
    /// its policy had decided it, without a declaration or a record
    /// (`sim::step_check` makes every command jump a policy can cause).
    pub fn impose_config(&mut self, l: usize, v: usize, cfg: VehicleConfig) {
        self.sup[l].impose_config(v, cfg);
        self.counting[v][l] = self.sup[l].counting(v);
        self.take_config(l, v);
        // who is a member changed: the next step's sight with it
        self.sense();
    }

    /// The mission monitors at the sample `t`: every pair's footprint
    /// separation and bounding-circle test in the lanes (the kernel's
    /// precision, the WGSL kernel's `watch_pair`), then each lane's
    /// supervisor takes its pairs and its members.
    #[inline(never)]
    fn watch_mission(&mut self, t: f64) {
        let (split, state) = (&self.split, &self.state);
        let (hl, hw) = (L::splat(self.half_length), L::splat(self.half_width));
        let reach2 = self.footprint_r2;
        let mut headings = [(L::c(0.0), L::c(1.0)); crate::model::MAX_VEHICLES];
        for (v, h) in headings[..self.n].iter_mut().enumerate() {
            *h = state[v][THETA].sin_cos();
        }
        for a in 0..self.n {
            for b in a + 1..self.n {
                // the offset of b from a, exact to one rounding of each part
                let d = |k: usize| {
                    (split[b].hi[k] - split[a].hi[k]) + (split[b].lo[k] - split[a].lo[k])
                };
                let (dx, dy) = (d(X), d(Y));
                let sep = separation_of(dx, dy, headings[a], headings[b], hl, hw);
                let r2 = dx * dx + dy * dy;
                for l in 0..L::WIDTH {
                    if !self.diverged[l] {
                        let near = not_above(r2.lane_f64(l), reach2.f64());
                        self.sup[l].watch_pair(t, a, b, sep.lane_f64(l), near);
                    }
                }
            }
        }
        if t >= self.string_from {
            self.watch_string();
        }
        let (split, target, gap, diverged) =
            (&self.split, &self.target, &self.target_gap, &self.diverged);
        for (l, sup) in self.sup.iter_mut().enumerate() {
            if diverged[l] {
                continue;
            }
            sup.watch_members(
                t,
                |v| split[v].hi[Y].lane_f64(l) + split[v].lo[Y].lane_f64(l),
                // the X gap to the vehicle it follows at the next step, as
                // its command takes it
                |v| (target[v][l] != NO_TARGET).then(|| gap[v].lane(l).f64()),
            );
        }
    }

    /// The string monitors in the lanes (the WGSL kernel's `watch_string`):
    /// each member's (not removed) X speed and, where it follows a vehicle
    /// ([`Self::sense`]), its spacing error `|s - s_ref|` and, where it
    /// closes in, its time to collision, the bumper gap `max(s - length, 0)`
    /// over the closing speed; kept per vehicle in the lanes (maxima and
    /// minima as the WGSL kernel's `select`s take them).
    #[inline(never)]
    fn watch_string(&mut self) {
        let zero = L::c(0.0);
        // subnormal speeds as 0 (`mission::SUBNORMAL_SPEED_M_S`)
        let floor = L::Elem::c(crate::mission::SUBNORMAL_SPEED_M_S);
        let mut speeds = [zero; crate::model::MAX_VEHICLES];
        for (v, xd) in speeds[..self.n].iter_mut().enumerate() {
            let x = x_speed(&self.state[v]);
            let tiny: Mask<L> = L::per_lane(|l| x.lane(l).abs() < floor);
            *xd = L::select(&tiny, zero, x);
        }
        let length = L::splat(self.half_length + self.half_length);
        for v in 0..self.n {
            let target = &self.target[v];
            let mut p_xd = zero;
            for (u, &xd_u) in speeds[..self.n].iter().enumerate() {
                let is: Mask<L> = L::per_lane(|l| target[l] == u as u8);
                p_xd = L::select(&is, xd_u, p_xd);
            }
            let (xd, gap) = (speeds[v], self.target_gap[v]);
            let error = (gap - self.law.s_ref).abs();
            let closing = xd - p_xd;
            let ttc = (gap - length).max_with(zero) / closing;
            let (diverged, removed) = (&self.diverged, &self.removed[v]);
            let watched: Mask<L> = L::per_lane(|l| !diverged[l] && !removed[l]);
            let follows: Mask<L> = L::per_lane(|l| watched[l] && target[l] != NO_TARGET);
            let closes: Mask<L> = L::per_lane(|l| follows[l] && closing.lane(l) > L::Elem::c(0.0));
            let w = &mut self.string[v];
            w.min_speed = L::select(&watched, min_with(w.min_speed, xd), w.min_speed);
            w.max_speed = L::select(&watched, w.max_speed.max_with(xd), w.max_speed);
            w.peak_error = L::select(&follows, w.peak_error.max_with(error), w.peak_error);
            w.min_ttc = L::select(&closes, min_with(w.min_ttc, ttc), w.min_ttc);
        }
    }

    /// What lane `l`'s string monitors saw of each vehicle.
    pub fn string(&self, l: usize) -> Vec<crate::mission::VehicleString> {
        self.string.iter().map(|w| w.lane(l)).collect()
    }
}

/// The energy audit as a [`StepObserver`]: the power flows before and
/// after each vehicle's step, integrated by the trapezoidal rule.
#[derive(Clone)]
struct Audit {
    sum: EnergyAudit,
    before: PowerFlows,
    dt: f64,
}

impl<R: RngReal> StepObserver<R> for Audit {
    #[inline(always)]
    fn before(&mut self, c: &VehicleConsts<R>, inp: &VehicleInputs<R>, s: &[R; NS]) {
        self.before = vehicle_power(c, inp, s);
    }
    #[inline(always)]
    fn after(&mut self, c: &VehicleConsts<R>, inp: &VehicleInputs<R>, s: &[R; NS]) {
        let after = vehicle_power(c, inp, s);
        self.sum.add_step(&self.before, &after, self.dt);
    }
}

/// One platoon through time: [`Platoons`] of one lane (`f64`, `f32` or the
/// counting float), with what a scenario records of it, the optional
/// energy audit and the optional diagnosis observers.
#[derive(Clone)]
pub struct PlatoonSim<R: RngReal> {
    p: Platoons<R>,
    audit: Option<Audit>,
    riders: DiagnosisRiders<R>,
}

impl<R: RngReal> PlatoonSim<R> {
    pub fn new(spec: &RunSpec) -> Self {
        Self::with_lane(spec, spec.lane_inputs())
    }

    /// The run of `template` with `lane`'s draws and policy.
    pub fn with_lane(template: &RunSpec, lane: LaneInputs) -> Self {
        PlatoonSim {
            p: Platoons::new(template, &[lane]),
            audit: None,
            riders: DiagnosisRiders::default(),
        }
    }

    /// Turns on the power-balance bookkeeping (scenario runs only).
    pub fn enable_energy_audit(&mut self) {
        let mut a = EnergyAudit::default();
        for v in 0..self.p.n {
            let (k, m) = vehicle_energy(&self.p.consts, &self.p.inputs[v], &self.p.state[v]);
            a.kinetic_start += k;
            a.magnetic_start += m;
        }
        self.audit = Some(Audit {
            sum: a,
            before: PowerFlows::default(),
            dt: self.p.dt64,
        });
    }

    /// The power balance so far (stored energies at the current state).
    pub fn energy_audit(&self) -> Option<EnergyAudit> {
        let mut a = self.audit.as_ref()?.sum;
        for v in 0..self.p.n {
            let (k, m) = vehicle_energy(&self.p.consts, &self.p.inputs[v], &self.p.state[v]);
            a.kinetic_end += k;
            a.magnetic_end += m;
        }
        Some(a)
    }

    pub fn vehicles(&self) -> usize {
        self.p.n
    }
    pub fn step_count(&self) -> u64 {
        self.p.step
    }
    /// `t = k dt` from the integer step counter.
    pub fn time(&self) -> f64 {
        self.p.time()
    }
    pub fn is_diagnosis_sample(&self) -> bool {
        self.p.step.is_multiple_of(self.p.steps_per_sample)
    }
    pub fn diverged(&self) -> bool {
        self.p.diverged[0]
    }
    pub fn state(&self, v: usize) -> &[R; NS] {
        &self.p.state[v]
    }
    pub fn x(&self, v: usize) -> f64 {
        self.p.split[v].exact(X)
    }
    pub fn y(&self, v: usize) -> f64 {
        self.p.split[v].exact(Y)
    }
    pub fn x_start(&self, v: usize) -> f64 {
        self.p.x0[v]
    }
    pub fn xdot(&self, v: usize) -> f64 {
        x_speed(&self.p.state[v]).f64()
    }
    pub fn in_platoon(&self, v: usize) -> bool {
        !self.config(v).removed
    }
    /// Whether vehicle `v` is in the lane ([`in_lane`] on its sampled state).
    pub fn in_lane(&self, v: usize) -> bool {
        in_lane(
            self.p.state[v][Y],
            self.p.half_width,
            self.p.half_lane_width,
        )
    }
    /// The vehicle `v` follows at the next step: what its range sensor sees
    /// on the current state (`model::platoon::sees`); `None` when it drives
    /// on the leader's profile (or is removed).
    pub fn predecessor(&self, v: usize) -> Option<usize> {
        let t = self.p.target[v][0];
        (!self.config(v).removed && t != NO_TARGET).then_some(t as usize)
    }
    pub fn config(&self, v: usize) -> VehicleConfig {
        self.supervisor().config(v)
    }
    /// Applied voltage of wheel `j` during the last step.
    pub fn applied_voltage(&self, v: usize, j: usize) -> f64 {
        self.p.inputs[v].u[j].f64()
    }
    /// Tracks the run's false-alarm scale from now on (call it before the
    /// first step; [`super::false_alarm::FalseAlarmScale`]). Off by
    /// default: the step then does nothing more. A debounce above
    /// [`MAX_TRACKED_DEBOUNCE`] is refused.
    pub fn track_false_alarm_scale(&mut self) -> Result<(), Invalid> {
        self.riders
            .track_false_alarm_scale(&self.p.lane_thresholds(), self.p.n)
    }
    /// The run's false-alarm scale so far (NaN where it is not tracked).
    pub fn false_alarm_scale(&self) -> f64 {
        self.riders.false_alarm_scale(0)
    }
    /// Runs shadow diagnosers at threshold `scales` (ascending, the run's
    /// `r1` and `r2` thresholds times the scale;
    /// [`super::roc_shadows::RocShadows`]) from now on (call it before the
    /// first step). Off by default. At most [`MAX_ROC_LEVELS`] scales,
    /// ascending, finite, positive.
    pub fn track_roc(&mut self, scales: &[f64]) -> Result<(), Invalid> {
        self.riders
            .track_roc(&self.p.lane_thresholds(), self.p.n, scales)
    }
    /// The shadow declaration times, `[level][vehicle][wheel]` (NaN: never;
    /// empty where no ROC is tracked).
    pub fn roc_declared_t(&self) -> Vec<Vec<[f64; 4]>> {
        self.riders.roc_declared_t(0)
    }
    /// `(r1, r2)` of wheel `j` at the last diagnosis sample.
    pub fn residual(&self, v: usize, j: usize) -> (f64, f64) {
        let (r1, r2) = self.p.residuals[v][j];
        (r1.f64(), r2.f64())
    }
    /// Whether vehicle `v`'s last diagnosis window was not judged: its
    /// command jumped within it ([`crate::fdi::JUMP_MASK_V`]).
    pub fn window_masked(&self, v: usize) -> bool {
        self.p.masked[v][0]
    }
    /// Runtime control: vehicle `v` takes the reconfiguration `cfg`
    /// ([`Platoons::impose_config`]).
    pub fn impose_config(&mut self, v: usize, cfg: VehicleConfig) {
        self.p.impose_config(0, v, cfg);
    }
    /// The current platoon leader (first member), if any.
    pub fn leader(&self) -> Option<usize> {
        self.supervisor().leader()
    }

    /// Decisions, reconfigurations and monitors so far.
    pub fn supervisor(&self) -> &Supervisor {
        self.p.supervisor(0)
    }
    /// What the string monitors saw of each vehicle.
    pub fn string(&self) -> Vec<crate::mission::VehicleString> {
        self.p.string(0)
    }
    /// Platoon members in order, leader first.
    pub fn members(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.p.n).filter(|&v| !self.config(v).removed)
    }

    /// The mission record so far (progress against a reference leader distance).
    pub fn mission_record(&self, reference_distance: f64) -> MissionRecord {
        let progress = match self.leader() {
            Some(l) => (self.x(l) - self.p.x0[l]) / reference_distance,
            None => 0.0,
        };
        let sup = self.supervisor();
        MissionRecord {
            collision: sup.monitor.collision.is_some(),
            lane_departure: sup.monitor.lane_departure.is_some(),
            progress_ratio: progress,
            vehicles_removed: (0..self.p.n).filter(|&v| sup.config(v).removed).count() as u32,
            wheels_freed: (0..self.p.n).map(|v| sup.config(v).freed.len()).sum(),
            diverged: self.diverged(),
        }
    }

    /// Advances one integration step (nothing once diverged). Inlined, like
    /// the parts of the step, so that a caller compiled for FMA hardware
    /// (the CPU backend's scalar kernel) gets fused multiply-adds as
    /// instructions.
    #[inline(always)]
    pub fn step(&mut self) {
        if !self.diverged() {
            self.p.step(&mut (&mut self.audit, &mut self.riders));
        }
    }

    /// Runtime control (the FMU, the live mode): the leader's voltage
    /// command is `u` [V] from the next step on, in place of its lead
    /// profile. A finite `u` within the drives' limit
    /// ([`crate::model::params::MAX_VOLTAGE`]) or an error saying what is wrong.
    pub fn set_lead_voltage(&mut self, u: f64) -> Result<(), Invalid> {
        let max = crate::model::params::MAX_VOLTAGE;
        if !(u.is_finite() && u.abs() <= max) {
            return Err(Invalid::new(
                "voltage",
                format!(
                    "a leader voltage must be a finite number of volts within +-{max} V, got {u}"
                ),
            ));
        }
        self.p.set_lead_voltage(u);
        Ok(())
    }

    /// Runtime control: the `stop` scenario's stop, now: the leader's
    /// voltage command goes to 0 V from the next step on.
    pub fn request_stop(&mut self) {
        self.p.set_lead_voltage(0.0);
    }

    /// Runtime control: an abrupt fault of `component` (`mode` for a
    /// sensor) with magnitude `d` on wheel `wheel` of vehicle `vehicle`
    /// (both 0-based), acting from the next step on (its onset is the
    /// current time). An error, and nothing changed, for a vehicle or wheel
    /// that does not exist or a magnitude outside the component's range.
    pub fn inject_fault(
        &mut self,
        vehicle: usize,
        wheel: usize,
        component: Component,
        mode: SensorMode,
        d: f64,
    ) -> Result<(), Invalid> {
        self.check_wheel(vehicle, wheel)?;
        let range = component.magnitude_range(mode);
        if !range.contains(d) {
            return Err(Invalid::new(
                "magnitude",
                format!(
                    "a {} fault's magnitude must be in {range} ({}), got {d}",
                    component.name(),
                    range.why
                ),
            ));
        }
        let fault = Fault {
            vehicle,
            wheel,
            component,
            sensor_mode: mode,
            profile: crate::faults::Profile::Abrupt,
            magnitude: d,
            onset_s: self.time(),
        };
        self.p.add_fault(0, fault);
        Ok(())
    }

    /// Runtime control: every fault of wheel `wheel` of vehicle `vehicle`
    /// (0-based) ends; the wheel is healthy from the next step on (what the
    /// diagnoser declared and the policy did stays).
    pub fn clear_fault(&mut self, vehicle: usize, wheel: usize) -> Result<(), Invalid> {
        self.check_wheel(vehicle, wheel)?;
        self.p.clear_faults(0, vehicle, wheel);
        Ok(())
    }

    fn check_wheel(&self, vehicle: usize, wheel: usize) -> Result<(), Invalid> {
        if vehicle >= self.p.n {
            return Err(Invalid::new(
                "vehicle",
                format!(
                    "vehicle {vehicle} (0-based) does not exist: the platoon has {} vehicles",
                    self.p.n
                ),
            ));
        }
        if wheel >= 4 {
            return Err(Invalid::new(
                "wheel",
                format!("wheel {wheel} (0-based) does not exist: 0 to 3"),
            ));
        }
        Ok(())
    }

    /// When wheel `j` of vehicle `v` was declared faulty, if it was.
    pub fn declared_at(&self, v: usize, j: usize) -> Option<f64> {
        self.supervisor().declared_at(v, j)
    }

    /// Body velocities `(vx, vy, r)` and heading of vehicle `v`.
    pub fn body(&self, v: usize) -> (f64, f64, f64, f64) {
        let s = &self.p.state[v];
        (s[VX].f64(), s[VY].f64(), s[YAW].f64(), s[THETA].f64())
    }
}

#[cfg(test)]
mod control_tests {
    use super::*;
    use crate::sim::scenario::{ScenarioName, ScenarioSpec};

    fn spec(name: ScenarioName, duration: f64) -> RunSpec {
        let mut r = ScenarioSpec::seed(name).run;
        r.duration = duration;
        r
    }

    /// Every bit of the final state of every vehicle.
    fn bits(sim: &PlatoonSim<f64>) -> Vec<u64> {
        (0..sim.vehicles())
            .flat_map(|v| sim.state(v).iter().map(|x| x.to_bits()).collect::<Vec<_>>())
            .chain((0..sim.vehicles()).map(|v| sim.x(v).to_bits()))
            .collect()
    }

    /// Runs `spec` for `steps`, calling `control` before each step `k`.
    fn run(
        spec: &RunSpec,
        steps: u64,
        mut control: impl FnMut(u64, &mut PlatoonSim<f64>),
    ) -> PlatoonSim<f64> {
        let mut sim = PlatoonSim::<f64>::new(spec);
        for k in 0..steps {
            control(k, &mut sim);
            sim.step();
        }
        sim
    }

    #[test]
    fn request_stop_is_the_stop_profile() {
        // the stop scenario's leader profile, stopping at 2 s, against the
        // normal one told to stop before the step at 2 s
        for stop_step in [1u64, 2000, 2001] {
            let mut offline = spec(ScenarioName::Stop, 4.0);
            let u = offline.params.platoon.u_lead;
            let t_stop = stop_step as f64 * offline.dt;
            offline.lead = LeadProfile::steps(&[(0.0, u), (t_stop, 0.0)]).unwrap();
            let a = run(&offline, 4000, |_, _| {});
            let b = run(&spec(ScenarioName::Stop, 4.0), 4000, |k, s| {
                if k == 0 {
                    // the live start: cruising, not stopping at 55 s
                    s.set_lead_voltage(u).unwrap();
                }
                if k == stop_step {
                    s.request_stop();
                }
            });
            assert_eq!(bits(&a), bits(&b), "stop at step {stop_step}");
            assert_eq!(b.applied_voltage(0, 0), 0.0);
        }
    }

    #[test]
    fn injected_fault_is_the_scheduled_fault() {
        // the faulty and reconfigured scenarios' fault at 1 s, scheduled or
        // injected before the step at 1 s: the same bits, the same decisions
        for name in [ScenarioName::Faulty, ScenarioName::Reconfigured] {
            let mut offline = spec(name, 3.0);
            offline.faults[0].onset_s = 1.0;
            let a = run(&offline, 3000, |_, _| {});
            let mut live = spec(name, 3.0);
            let f = live.faults.pop().unwrap();
            assert!(live.faults.is_empty());
            let b = run(&live, 3000, |k, s| {
                if k == 1000 {
                    s.inject_fault(f.vehicle, f.wheel, f.component, f.sensor_mode, f.magnitude)
                        .unwrap();
                }
            });
            assert_eq!(bits(&a), bits(&b), "{name:?}");
            assert!(
                !a.supervisor().declarations.is_empty(),
                "{name:?}: the fault is seen"
            );
            assert_eq!(a.supervisor().declarations, b.supervisor().declarations);
            assert_eq!(
                a.supervisor().reconfigurations,
                b.supervisor().reconfigurations
            );
        }
    }

    #[test]
    fn cleared_fault_ends() {
        let live = spec(ScenarioName::Faulty, 2.0);
        let d = Fault::paper().magnitude;
        let mut seen = Vec::new();
        run(&live, 2000, |k, s| {
            if k == 500 {
                s.inject_fault(0, 0, Component::Um, SensorMode::Bias, d)
                    .unwrap();
            }
            if k == 1000 {
                s.clear_fault(0, 0).unwrap();
            }
            if k == 501 || k == 1001 {
                seen.push((s.applied_voltage(0, 0), s.applied_voltage(0, 1)));
            }
        });
        let (faulty, healthy) = seen[0];
        assert!((faulty / healthy - 25.0 / 60.0).abs() < 1e-12, "{seen:?}");
        assert_eq!(seen[1].0, seen[1].1, "healthy again after the clear");
    }

    #[test]
    fn bad_controls_are_refused_and_change_nothing() {
        let s = spec(ScenarioName::Normal, 1.0);
        let untouched = run(&s, 300, |_, _| {});
        let refused = run(&s, 300, |k, sim| {
            if k != 100 {
                return;
            }
            for u in [f64::NAN, f64::INFINITY, -1001.0, 1e4] {
                assert!(sim.set_lead_voltage(u).is_err(), "{u}");
            }
            for (v, j) in [(4, 0), (0, 4), (usize::MAX, 0), (0, usize::MAX)] {
                let e = sim.inject_fault(v, j, Component::Um, SensorMode::Bias, 0.5);
                assert!(e.is_err(), "({v}, {j})");
                assert!(sim.clear_fault(v, j).is_err(), "({v}, {j})");
            }
            for c in Component::ALL {
                for mode in SensorMode::ALL {
                    let r = c.magnitude_range(mode);
                    for d in [f64::NAN, f64::INFINITY, r.hi * 1.5 + 1.0, r.lo - 1.0] {
                        assert!(
                            sim.inject_fault(0, 0, c, mode, d).is_err(),
                            "{} {mode:?} {d}",
                            c.name()
                        );
                    }
                }
            }
        });
        assert_eq!(bits(&untouched), bits(&refused));
    }
}
