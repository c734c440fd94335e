//! One platoon through time: the whole `S_o = f(S_m, S_c, S_r)` loop.
//!
//! Each step (integer counter `k`, `t = k dt`):
//! 1. fault effects at `t`;
//! 2. commanded voltages: the leader's profile, then each follower's
//!    interdistance law from the sampled state of its predecessor in the platoon;
//! 3. one RK4 step per vehicle (voltages, parameters and steering held);
//! 4. sensor samples (with sensor faults) fed to each wheel's ARR window;
//! 5. every diagnosis period: residuals, coherence vectors, decisions, the
//!    policy's actions (effective from the next step), and the mission monitors.
//!
//! Nothing in [`PlatoonSim::step`] allocates once the run has started except
//! the push of a (rare) event record. The batch kernel mirrors this loop.

use super::energy::{vehicle_energy, vehicle_power, EnergyAudit};
use super::integrator::rk4_step_split;
use super::supervisor::{Geometry, Supervisor};
use crate::faults::{Fault, WheelFaultEffect};
use crate::fdi::residuals::estimated_tyre_force;
use crate::fdi::{ArrWindow, Measurement, Thresholds};
use crate::mission::MissionRecord;
use crate::model::platoon::{
    feed_forward, follower_voltage, in_lane, lane_keeping_steer, Interdistance, LateralControl,
    LateralGains, LeadProfile,
};
use crate::model::vehicle::{
    vehicle_derivatives_with, x_speed, SplitState, VehicleConsts, VehicleInputs, I0, NS, THETA, VX,
    VY, W0, X, Y, YAW,
};
use crate::model::wheel::WheelDrive;
use crate::model::{MotorParams, Params};
use crate::real::Arith;
use crate::reconfig::{Policy, VehicleConfig};
use crate::rng::{box_muller, philox4x32_10, seed_key, stream_counter, streams, RngReal};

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

/// X gap between vehicles `a` (ahead) and `b`, exact in the split representation.
#[inline(always)]
pub fn gap<R: crate::real::Arith>(a: &SplitState<R>, b: &SplitState<R>) -> R {
    (a.hi[X] - b.hi[X]) + (a.lo[X] - b.lo[X])
}

impl RunSpec {
    /// Steps per diagnosis sample.
    pub fn steps_per_sample(&self) -> u64 {
        ((self.diag_period / self.dt).round() as u64).max(1)
    }
    /// Total number of steps.
    pub fn total_steps(&self) -> u64 {
        (self.duration / self.dt).round() as u64
    }
}

pub struct PlatoonSim<R: RngReal> {
    n: usize,
    dt: R,
    dt64: f64,
    steps_per_sample: u64,
    step: u64,
    consts: VehicleConsts<R>,
    law: Interdistance<R>,
    /// Nominal `k / rad` (the feed-forward's back-EMF per unit of speed).
    k_over_rad: R,
    /// `R::c(width / 2)`, `R::c(lane_width / 2)`: the lane predicate's constants.
    half_width: R,
    half_lane_width: R,
    lateral: Option<LateralGains<R>>,
    nominal: WheelDrive<R>,
    plant: Vec<[WheelDrive<R>; 4]>,
    lead: LeadProfile,
    faults: Vec<Fault>,
    alpha_e: R,
    /// `(sin, cos)` of `alpha_e`, once: the inputs select them, as the SIMD
    /// kernel does (evaluating them per wheel and step cost 312 FLOP per
    /// vehicle-step, which the kernel never spent).
    sin_cos_alpha_e: (R, R),
    /// The integrated state, exact as `hi + lo`.
    split: Vec<SplitState<R>>,
    /// `hi + lo` rounded: what the derivatives, controllers and sensors see.
    state: Vec<[R; NS]>,
    x0: Vec<f64>,
    u_cmd: Vec<R>,
    wheel_u_cmd: Vec<[R; 4]>,
    inputs: Vec<VehicleInputs<R>>,
    effects: Vec<[WheelFaultEffect; 4]>,
    /// Whether a vehicle's fault effects or configuration changed since its
    /// inputs were last derived from them.
    inputs_stale: Vec<bool>,
    held: Vec<[(R, R); 4]>,
    windows: Vec<[ArrWindow<R>; 4]>,
    residuals: Vec<[[R; 2]; 4]>,
    sup: Supervisor,
    noise: Option<SensorNoise>,
    diverged: bool,
    audit: Option<EnergyAudit>,
}

impl<R: RngReal> PlatoonSim<R> {
    pub fn new(spec: &RunSpec) -> Self {
        let p = &spec.params;
        let n = p.platoon.vehicles;
        let consts = VehicleConsts::from_params(&p.vehicle);
        let nominal = WheelDrive::from_params(&p.vehicle.motor);
        let plant = match &spec.plant {
            Some(v) => v
                .iter()
                .map(|w| w.map(|m| WheelDrive::from_params(&m)))
                .collect(),
            None => vec![[nominal; 4]; n],
        };
        let mut split = Vec::with_capacity(n);
        let mut x0 = vec![0.0; n];
        let mut x = 0.0;
        for (v, x0v) in x0.iter_mut().enumerate() {
            if v > 0 {
                x -= p.platoon.initial_gaps[v - 1];
            }
            *x0v = x;
            let mut s = SplitState::new(&[R::zero(); NS]);
            s.hi[X] = R::c(x);
            s.fold();
            split.push(s);
        }
        let state = split.iter().map(|s| s.value()).collect();
        let zero_inputs = VehicleInputs {
            drive: [nominal; 4],
            u: [R::zero(); 4],
            tau_f: [R::zero(); 4],
            alpha: [R::zero(); 4],
            cos_alpha: [R::one(); 4],
            sin_alpha: [R::zero(); 4],
            inv_l_m: [R::one() / nominal.l_m; 4],
            inv_j_a: [R::one() / nominal.j_a; 4],
        };
        let m0 = Measurement::default();
        PlatoonSim {
            n,
            dt: R::c(spec.dt),
            dt64: spec.dt,
            steps_per_sample: spec.steps_per_sample(),
            step: 0,
            consts,
            law: Interdistance::from_params(&p.platoon),
            k_over_rad: R::c(p.vehicle.motor.k / p.vehicle.wheel_radius),
            half_width: R::c(0.5 * p.vehicle.width),
            half_lane_width: R::c(0.5 * p.platoon.lane_width),
            lateral: spec.lateral.as_ref().map(LateralGains::from_control),
            nominal,
            plant,
            lead: spec.lead,
            faults: spec.faults.clone(),
            alpha_e: R::c(p.platoon.alpha_e),
            sin_cos_alpha_e: Arith::sin_cos(R::c(p.platoon.alpha_e)),
            split,
            state,
            x0,
            u_cmd: vec![R::zero(); n],
            wheel_u_cmd: vec![[R::zero(); 4]; n],
            inputs: vec![zero_inputs; n],
            effects: vec![[WheelFaultEffect::default(); 4]; n],
            inputs_stale: vec![true; n],
            held: vec![[(R::zero(), R::zero()); 4]; n],
            windows: vec![[ArrWindow::open(m0); 4]; n],
            residuals: vec![[[R::zero(); 2]; 4]; n],
            noise: spec
                .noise
                .filter(|z| z.current_std > 0.0 || z.speed_std > 0.0),
            sup: Supervisor::new(
                n,
                spec.thresholds,
                spec.policy,
                Geometry {
                    length: p.vehicle.length,
                    width: p.vehicle.width,
                    lane_width: p.platoon.lane_width,
                },
            ),
            diverged: false,
            audit: None,
        }
    }

    /// Turns on the power-balance bookkeeping (scenario runs only).
    pub fn enable_energy_audit(&mut self) {
        let mut a = EnergyAudit::default();
        for v in 0..self.n {
            let (k, m) = vehicle_energy(&self.consts, &self.inputs[v], &self.state[v]);
            a.kinetic_start += k;
            a.magnetic_start += m;
        }
        self.audit = Some(a);
    }

    /// The power balance so far (stored energies at the current state).
    pub fn energy_audit(&self) -> Option<EnergyAudit> {
        let mut a = self.audit?;
        for v in 0..self.n {
            let (k, m) = vehicle_energy(&self.consts, &self.inputs[v], &self.state[v]);
            a.kinetic_end += k;
            a.magnetic_end += m;
        }
        Some(a)
    }

    pub fn vehicles(&self) -> usize {
        self.n
    }
    pub fn step_count(&self) -> u64 {
        self.step
    }
    /// `t = k dt` from the integer step counter.
    pub fn time(&self) -> f64 {
        self.step as f64 * self.dt64
    }
    pub fn is_diagnosis_sample(&self) -> bool {
        self.step.is_multiple_of(self.steps_per_sample)
    }
    pub fn diverged(&self) -> bool {
        self.diverged
    }
    pub fn state(&self, v: usize) -> &[R; NS] {
        &self.state[v]
    }
    pub fn x(&self, v: usize) -> f64 {
        self.split[v].exact(X)
    }
    pub fn y(&self, v: usize) -> f64 {
        self.split[v].exact(Y)
    }
    pub fn x_start(&self, v: usize) -> f64 {
        self.x0[v]
    }
    pub fn xdot(&self, v: usize) -> f64 {
        x_speed(&self.state[v]).f64()
    }
    pub fn in_platoon(&self, v: usize) -> bool {
        !self.sup.config(v).removed
    }
    /// Whether vehicle `v` is in the lane ([`in_lane`] on its sampled state).
    pub fn in_lane(&self, v: usize) -> bool {
        in_lane(self.state[v][Y], self.half_width, self.half_lane_width)
    }
    /// The member vehicle `v` follows at the next step: the nearest platoon
    /// member before it that is in the lane; `None` when it drives on the
    /// leader's profile (or is removed).
    pub fn predecessor(&self, v: usize) -> Option<usize> {
        if self.sup.config(v).removed {
            return None;
        }
        (0..v)
            .rev()
            .find(|&p| !self.sup.config(p).removed && self.in_lane(p))
    }
    pub fn config(&self, v: usize) -> VehicleConfig {
        self.sup.config(v)
    }
    /// Applied voltage of wheel `j` during the last step.
    pub fn applied_voltage(&self, v: usize, j: usize) -> f64 {
        self.inputs[v].u[j].f64()
    }
    /// `(r1, r2)` of wheel `j` at the last diagnosis sample.
    pub fn residual(&self, v: usize, j: usize) -> (f64, f64) {
        (self.residuals[v][j][0].f64(), self.residuals[v][j][1].f64())
    }
    /// The current platoon leader (first member), if any.
    pub fn leader(&self) -> Option<usize> {
        self.sup.leader()
    }

    /// Decisions, reconfigurations and monitors so far.
    pub fn supervisor(&self) -> &Supervisor {
        &self.sup
    }
    /// Platoon members in order, leader first.
    pub fn members(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.n).filter(|&v| !self.sup.config(v).removed)
    }

    #[inline(always)]
    fn gap(&self, a: usize, b: usize) -> R {
        gap(&self.split[a], &self.split[b])
    }

    /// The mission record so far (progress against a reference leader distance).
    pub fn mission_record(&self, reference_distance: f64) -> MissionRecord {
        let progress = match self.leader() {
            Some(l) => (self.x(l) - self.x0[l]) / reference_distance,
            None => 0.0,
        };
        MissionRecord {
            collision: self.sup.monitor.collision.is_some(),
            lane_departure: self.sup.monitor.lane_departure.is_some(),
            progress_ratio: progress,
            vehicles_removed: (0..self.n).filter(|&v| self.sup.config(v).removed).count() as u32,
            wheels_freed: (0..self.n).map(|v| self.sup.config(v).freed.len()).sum(),
            diverged: self.diverged,
        }
    }

    /// Advances one integration step. Inlined, like the parts of the step
    /// below, so that a caller compiled for FMA hardware (the CPU backend's
    /// scalar kernel) gets fused multiply-adds as instructions.
    #[inline(always)]
    pub fn step(&mut self) {
        if self.diverged {
            return;
        }
        let t = self.time();
        self.apply_faults(t);
        self.command_voltages(t);
        let dt = self.dt;
        for v in 0..self.n {
            self.inputs[v] = self.vehicle_inputs(v);
            let inp = self.inputs[v];
            let before = self
                .audit
                .map(|_| vehicle_power(&self.consts, &inp, &self.state[v]));
            let consts = self.consts;
            let tau_on = inp.tau_wheels();
            rk4_step_split(
                &mut self.split[v],
                dt,
                #[inline(always)]
                |s| vehicle_derivatives_with(&consts, &inp, tau_on, s),
            );
            self.state[v] = self.split[v].value();
            if let (Some(a), Some(b)) = (self.audit.as_mut(), before) {
                let after = vehicle_power(&consts, &inp, &self.state[v]);
                a.add_step(&b, &after, self.dt64);
            }
        }
        self.step += 1;
        self.sample_sensors();
        if self.is_diagnosis_sample() {
            let t_now = self.time();
            if self.state.iter().flatten().any(|x| !x.is_finite()) {
                self.diverged = true;
                return;
            }
            self.diagnose(t_now);
            self.watch_mission(t_now);
        }
    }

    fn apply_faults(&mut self, t: f64) {
        for v in 0..self.n {
            let mut e = [WheelFaultEffect::default(); 4];
            for f in self.faults.iter().filter(|f| f.vehicle == v && f.wheel < 4) {
                e[f.wheel].apply(f, f.severity(t));
            }
            if e != self.effects[v] {
                self.effects[v] = e;
                self.inputs_stale[v] = true;
            }
        }
    }

    #[inline(always)]
    fn command_voltages(&mut self, t: f64) {
        // the predecessor (the last member so far that is in the lane) and
        // its X speed, each vehicle's computed once (as the SIMD kernel does)
        let mut pred: Option<(usize, R)> = None;
        for v in 0..self.n {
            let cfg = self.sup.config(v);
            if cfg.removed {
                self.u_cmd[v] = R::zero();
                continue;
            }
            let xd = x_speed(&self.state[v]);
            self.u_cmd[v] = match pred {
                None => R::c(self.lead.voltage(t)),
                Some((p, p_xd)) => {
                    let freed = self.sup.config(p).freed.len();
                    let ff = if freed == 0 {
                        self.u_cmd[p]
                    } else {
                        feed_forward(
                            self.u_cmd[p],
                            R::c(0.25 * freed as f64),
                            self.k_over_rad,
                            p_xd,
                        )
                    };
                    follower_voltage(&self.law, ff, self.gap(p, v), p_xd, xd)
                }
            };
            if self.in_lane(v) {
                pred = Some((v, xd));
            }
        }
    }

    #[inline(always)]
    fn vehicle_inputs(&mut self, v: usize) -> VehicleInputs<R> {
        let cfg = self.sup.config(v);
        let mut inp = self.inputs[v];
        // what depends on the faults and the configuration only, when they
        // changed (as in the SIMD kernel, whose work the FLOP count counts)
        if self.inputs_stale[v] {
            self.inputs_stale[v] = false;
            for j in 0..4 {
                let e = &self.effects[v][j];
                let base = self.plant[v][j];
                inp.drive[j] = WheelDrive {
                    r_m: base.r_m * R::c(e.r_m_factor),
                    l_m: base.l_m * R::c(e.l_m_factor),
                    k: if cfg.freed.contains(j) {
                        R::zero()
                    } else {
                        base.k * R::c(e.k_factor)
                    },
                    r_a: base.r_a * R::c(e.r_a_factor),
                    j_a: base.j_a * R::c(e.j_a_factor),
                };
                inp.tau_f[j] = R::c(e.tau_extra);
                // steered: the front wheels of a removed vehicle
                let (alpha, (sin_a, cos_a)) = if cfg.removed && j < 2 {
                    (self.alpha_e, self.sin_cos_alpha_e)
                } else {
                    (R::zero(), (R::zero(), R::one()))
                };
                inp.alpha[j] = alpha;
                inp.cos_alpha[j] = cos_a;
                inp.sin_alpha[j] = sin_a;
            }
            inp.update_reciprocals();
        }
        // lane keeping: the front wheels' steering from the sampled Y and
        // theta, every step (a removed vehicle keeps alpha_e)
        if let (Some(g), false) = (&self.lateral, cfg.removed) {
            let s = &self.state[v];
            let alpha = lane_keeping_steer(g, s[Y], s[THETA]);
            let (sin_a, cos_a) = Arith::sin_cos(alpha);
            for j in 0..2 {
                inp.alpha[j] = alpha;
                inp.cos_alpha[j] = cos_a;
                inp.sin_alpha[j] = sin_a;
            }
        }
        for j in 0..4 {
            // a freed wheel's drive is disconnected: nothing is commanded to it
            let cmd = if cfg.freed.contains(j) {
                R::zero()
            } else {
                self.u_cmd[v]
            };
            self.wheel_u_cmd[v][j] = cmd;
            inp.u[j] = cmd * R::c(self.effects[v][j].u_factor);
        }
        inp
    }

    /// Sensor samples after a step, fed to the ARR windows.
    #[inline(always)]
    fn sample_sensors(&mut self) {
        let c = self.consts;
        for v in 0..self.n {
            let s = self.state[v];
            for j in 0..4 {
                let e = self.effects[v][j];
                let (held_i, held_w) = self.held[v][j];
                let mut i = e.sensor_i.measure(s[I0 + j], held_i);
                let mut w = e.sensor_w.measure(s[W0 + j], held_w);
                if let Some(z) = self.noise {
                    let (ni, nw) =
                        noise_normals::<R>(z.seed, z.run, noise_block(self.step, self.n, v, j));
                    if !e.sensor_i.stuck {
                        i += R::c(z.current_std) * ni;
                    }
                    if !e.sensor_w.stuck {
                        w += R::c(z.speed_std) * nw;
                    }
                }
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
            }
        }
    }

    fn diagnose(&mut self, t: f64) {
        for v in 0..self.n {
            let cfg = self.sup.config(v);
            let mut res = [(0.0, 0.0); 4];
            for (j, rj) in res.iter_mut().enumerate() {
                let mut model = self.nominal;
                if cfg.freed.contains(j) {
                    model.k = R::zero();
                }
                let (r1, r2) = self.windows[v][j].residuals(&model, self.consts.rad);
                self.residuals[v][j] = [r1, r2];
                self.windows[v][j].reopen();
                *rj = (r1.f64(), r2.f64());
            }
            if self.sup.diagnose_vehicle(v, &res, t) {
                self.inputs_stale[v] = true;
            }
        }
    }

    fn watch_mission(&mut self, t: f64) {
        let (split, state) = (&self.split, &self.state);
        let (hw, hlw) = (self.half_width, self.half_lane_width);
        self.sup.watch_mission(
            t,
            |v| (split[v].exact(X), split[v].exact(Y), state[v][THETA].f64()),
            |v| in_lane(state[v][Y], hw, hlw),
            |a, b| gap(&split[a], &split[b]).f64(),
        );
    }

    /// When wheel `j` of vehicle `v` was declared faulty, if it was.
    pub fn declared_at(&self, v: usize, j: usize) -> Option<f64> {
        self.sup.declared_at(v, j)
    }

    /// Body velocities `(vx, vy, r)` and heading of vehicle `v`.
    pub fn body(&self, v: usize) -> (f64, f64, f64, f64) {
        let s = &self.state[v];
        (s[VX].f64(), s[VY].f64(), s[YAW].f64(), s[THETA].f64())
    }
}
