//! The SIMD batch kernel: `W` platoon runs stepped together, one per lane.
//!
//! This is `sim::PlatoonSim<f32>::step` in struct-of-arrays form, written with
//! the same model functions (instantiated on [`Lanes`]) in the same order,
//! so that every lane reproduces the scalar run bit for bit (tested in
//! `tests/simd_parity.rs`). What differs per lane (plant parameters, faults,
//! policy, reconfigurations, noise) is data: masks and per-lane factors.
//! The discrete part (decisions, policy, monitors) runs per lane in the shared
//! [`Supervisor`] once per diagnosis period.

use super::lanes::{Lanes, Mask};
use super::soft_fma::Checked;
use crate::engine::{BatchConfig, Lane, LaneMetrics};
use crate::faults::{Fault, WheelFaultEffect};
use crate::fdi::residuals::estimated_tyre_force;
use crate::fdi::{ArrWindow, Measurement};
use crate::model::platoon::{
    feed_forward, follower_voltage, in_lane, lane_keeping_steer, Interdistance, LateralGains,
    LeadProfile,
};
use crate::model::vehicle::{
    vehicle_derivatives_with, x_speed, SplitState, VehicleConsts, VehicleInputs, I0, NS, THETA, VX,
    VY, W0, X, Y, YAW,
};
use crate::model::wheel::WheelDrive;
use crate::real::Arith;
use crate::rng::{
    box_muller, philox4x32_10_lanes, seed_key, stream_counter, streams, u32_to_open_uniform_f32,
    u32_to_uniform_f32,
};
use crate::sim::integrator::rk4_step_split;
use crate::sim::platoon_sim::{noise_block, SensorNoise};
use crate::sim::supervisor::{Geometry, Supervisor};

/// What the active faults do to one wheel, per lane (identity when healthy).
#[derive(Clone, Copy)]
struct WheelFactors<const W: usize, const S: bool> {
    r_m: Lanes<W, S>,
    l_m: Lanes<W, S>,
    k: Lanes<W, S>,
    r_a: Lanes<W, S>,
    j_a: Lanes<W, S>,
    u: Lanes<W, S>,
    tau: Lanes<W, S>,
    /// `1 + gain` and bias of the current and speed sensors.
    i_gain1: Lanes<W, S>,
    i_bias: Lanes<W, S>,
    i_stuck: Mask<W>,
    w_gain1: Lanes<W, S>,
    w_bias: Lanes<W, S>,
    w_stuck: Mask<W>,
}

impl<const W: usize, const S: bool> WheelFactors<W, S> {
    fn identity() -> Self {
        let one = Lanes::splat(1.0);
        let zero = Lanes::splat(0.0);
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
            i_stuck: [false; W],
            w_gain1: one,
            w_bias: zero,
            w_stuck: [false; W],
        }
    }

    /// Lane `l` takes the effect `e` (the conversions of the scalar path).
    fn set_lane(&mut self, l: usize, e: &WheelFaultEffect) {
        self.r_m.0[l] = e.r_m_factor as f32;
        self.l_m.0[l] = e.l_m_factor as f32;
        self.k.0[l] = e.k_factor as f32;
        self.r_a.0[l] = e.r_a_factor as f32;
        self.j_a.0[l] = e.j_a_factor as f32;
        self.u.0[l] = e.u_factor as f32;
        self.tau.0[l] = e.tau_extra as f32;
        self.i_gain1.0[l] = (1.0 + e.sensor_i.gain) as f32;
        self.i_bias.0[l] = e.sensor_i.bias as f32;
        self.i_stuck[l] = e.sensor_i.stuck;
        self.w_gain1.0[l] = (1.0 + e.sensor_w.gain) as f32;
        self.w_bias.0[l] = e.sensor_w.bias as f32;
        self.w_stuck[l] = e.sensor_w.stuck;
    }
}

/// The sensor noise of each lane (`SensorNoise`), along the lanes; lanes
/// without noise are off (and draw from key 0, unused).
struct NoiseLanes<const W: usize, const S: bool> {
    on: Mask<W>,
    /// Philox key (`seed_key`) and the run's counter words (`stream_counter`).
    key: [[u32; W]; 2],
    run: [[u32; W]; 2],
    current_std: Lanes<W, S>,
    speed_std: Lanes<W, S>,
}

impl<const W: usize, const S: bool> NoiseLanes<W, S> {
    fn new(noise: &[Option<SensorNoise>]) -> Self {
        let mut z = NoiseLanes {
            on: [false; W],
            key: [[0; W]; 2],
            run: [[0; W]; 2],
            current_std: Lanes::splat(0.0),
            speed_std: Lanes::splat(0.0),
        };
        for (l, n) in noise.iter().enumerate() {
            if let Some(n) = n {
                let key = seed_key(n.seed);
                let ctr = stream_counter(n.run, streams::SENSOR_NOISE, 0);
                z.on[l] = true;
                (z.key[0][l], z.key[1][l]) = (key[0], key[1]);
                (z.run[0][l], z.run[1][l]) = (ctr[2], ctr[3]);
                z.current_std.0[l] = n.current_std as f32;
                z.speed_std.0[l] = n.speed_std as f32;
            }
        }
        z
    }
}

/// The two standard normals per lane of one noise block (current, speed):
/// `noise_normals` along the lanes, in `f32` (the same bits).
#[inline(always)]
#[allow(clippy::needless_range_loop)] // index loops over lanes are what LLVM vectorises
fn normals<const W: usize>(words: &[[u32; W]; 4]) -> ([f32; W], [f32; W]) {
    let (mut ni, mut nw) = ([0.0; W], [0.0; W]);
    for l in 0..W {
        ni[l] = box_muller(
            u32_to_open_uniform_f32(words[0][l]),
            u32_to_uniform_f32(words[1][l]),
        );
        nw[l] = box_muller(
            u32_to_open_uniform_f32(words[2][l]),
            u32_to_uniform_f32(words[3][l]),
        );
    }
    (ni, nw)
}

/// [`normals`] with the emulated multiply-adds of the baseline build
/// (`S = true`, [`super::soft_fma`]), and its `f32` form for the rare block that
/// needs the fallback.
#[inline(always)]
#[allow(clippy::needless_range_loop)]
fn normals_checked<const W: usize>(words: &[[u32; W]; 4]) -> ([f32; W], [f32; W]) {
    let (mut ni, mut nw) = ([0.0; W], [0.0; W]);
    let mut fallback = false;
    for l in 0..W {
        let x = box_muller(
            Checked::new(u32_to_open_uniform_f32(words[0][l])),
            Checked::new(u32_to_uniform_f32(words[1][l])),
        );
        let y = box_muller(
            Checked::new(u32_to_open_uniform_f32(words[2][l])),
            Checked::new(u32_to_uniform_f32(words[3][l])),
        );
        (ni[l], nw[l]) = (x.v, y.v);
        fallback |= x.fallback | y.fallback;
    }
    if fallback {
        return normals_fallback(words);
    }
    (ni, nw)
}

#[cold]
#[inline(never)]
fn normals_fallback<const W: usize>(words: &[[u32; W]; 4]) -> ([f32; W], [f32; W]) {
    normals(words)
}

/// `W` runs of one batch configuration, stepped together; `S` chooses how
/// [`Lanes`] compute `mul_add` (`true`: the `f64` emulation of the baseline
/// build, see [`super::soft_fma`]; the same bits either way).
pub struct Batch<const W: usize, const S: bool> {
    n: usize,
    /// Lanes that carry a real run (the rest repeat the last one).
    active: usize,
    dt: Lanes<W, S>,
    dt64: f64,
    steps_per_sample: u64,
    total_steps: u64,
    step: u64,
    consts: VehicleConsts<Lanes<W, S>>,
    law: Interdistance<Lanes<W, S>>,
    /// `PlatoonSim`'s `k_over_rad`, `half_width`, `half_lane_width`, `lateral`.
    k_over_rad: Lanes<W, S>,
    half_width: f32,
    half_lane_width: f32,
    lateral: Option<LateralGains<Lanes<W, S>>>,
    nominal: WheelDrive<f32>,
    lead: LeadProfile,
    alpha_e: f32,
    sin_cos_alpha_e: (f32, f32),
    split: Vec<SplitState<Lanes<W, S>>>,
    state: Vec<[Lanes<W, S>; NS]>,
    x0: Vec<f64>,
    plant: Vec<[WheelDrive<Lanes<W, S>>; 4]>,
    freed: Vec<[Mask<W>; 4]>,
    removed: Vec<Mask<W>>,
    /// Freed wheels over 4, per vehicle and lane (the feed-forward's `missing`).
    missing: Vec<Lanes<W, S>>,
    factors: Vec<[WheelFactors<W, S>; 4]>,
    u_cmd: Vec<Lanes<W, S>>,
    wheel_u_cmd: Vec<[Lanes<W, S>; 4]>,
    inputs: Vec<VehicleInputs<Lanes<W, S>>>,
    /// Whether a vehicle's faults or configuration changed since its inputs
    /// were last derived from them.
    inputs_stale: Vec<bool>,
    held: Vec<[(Lanes<W, S>, Lanes<W, S>); 4]>,
    windows: Vec<[ArrWindow<Lanes<W, S>>; 4]>,
    sup: Vec<Supervisor>,
    faults: Vec<Vec<Fault>>,
    /// Distinct `(vehicle, wheel)` with a fault, per lane.
    fault_wheels: Vec<Vec<(usize, usize)>>,
    /// Per lane, the time from which its fault effects must be evaluated
    /// again ([`Fault::next_change`]); until then they are unchanged.
    faults_next: [f64; W],
    /// Each lane's thresholds of `|r1|` and `|r2|`, rounded down to `f32`:
    /// a residual within them is within the lane's `f64` thresholds.
    th_r1: Lanes<W, S>,
    th_r2: Lanes<W, S>,
    /// [`Supervisor::counting`] per vehicle and lane, as of its last call
    /// (only `diagnose_vehicle(v, ..)` changes what it depends on).
    counting: Vec<Mask<W>>,
    noise: NoiseLanes<W, S>,
    any_noise: bool,
    /// Metrics of lanes that diverged, taken when they did.
    finished: Vec<Option<LaneMetrics>>,
}

/// The largest `f32` not above `x` (NaN for NaN).
fn f32_at_most(x: f64) -> f32 {
    let y = x as f32;
    if y as f64 > x {
        y.next_down()
    } else {
        y
    }
}

/// Bytes of the per-vehicle arrays a step reads and writes, per lane: the
/// state a vehicle-step touches (all of it L1/L2-resident).
pub fn bytes_per_vehicle_step<const W: usize>() -> usize {
    use std::mem::size_of;
    let per_vehicle = size_of::<SplitState<Lanes<W>>>()
        + size_of::<[Lanes<W>; NS]>()
        + size_of::<[WheelDrive<Lanes<W>>; 4]>()
        + size_of::<[Mask<W>; 4]>()
        + size_of::<Mask<W>>()
        + size_of::<[WheelFactors<W, false>; 4]>()
        + size_of::<Lanes<W>>()
        + size_of::<[Lanes<W>; 4]>()
        + size_of::<VehicleInputs<Lanes<W>>>()
        + size_of::<[(Lanes<W>, Lanes<W>); 4]>()
        + size_of::<[ArrWindow<Lanes<W>>; 4]>();
    per_vehicle / W
}

impl<const W: usize, const S: bool> Batch<W, S> {
    /// A batch of `lanes` (1 to `W`) of `cfg`.
    pub fn new(cfg: &BatchConfig, lanes: &[Lane]) -> Self {
        assert!(!lanes.is_empty() && lanes.len() <= W, "1 to {W} lanes");
        let specs: Vec<_> = (0..W)
            .map(|l| cfg.lane_spec(&lanes[l.min(lanes.len() - 1)]))
            .collect();
        let spec = &specs[0];
        let p = &spec.params;
        let n = p.platoon.vehicles;
        let nominal32 = WheelDrive::<f32>::from_params(&p.vehicle.motor);
        let nominal = WheelDrive::<Lanes<W, S>>::from_params(&p.vehicle.motor);
        let mut plant = vec![[nominal; 4]; n];
        for (l, s) in specs.iter().enumerate() {
            if let Some(pl) = &s.plant {
                for (v, wheels) in pl.iter().enumerate().take(n) {
                    for (j, m) in wheels.iter().enumerate() {
                        let d = WheelDrive::<f32>::from_params(m);
                        let pv = &mut plant[v][j];
                        pv.r_m.0[l] = d.r_m;
                        pv.l_m.0[l] = d.l_m;
                        pv.k.0[l] = d.k;
                        pv.r_a.0[l] = d.r_a;
                        pv.j_a.0[l] = d.j_a;
                    }
                }
            }
        }
        let zero = Lanes::<W, S>::splat(0.0);
        let mut split = Vec::with_capacity(n);
        let mut x0 = vec![0.0; n];
        let mut x = 0.0;
        for (v, x0v) in x0.iter_mut().enumerate() {
            if v > 0 {
                x -= p.platoon.initial_gaps[v - 1];
            }
            *x0v = x;
            let mut s = SplitState::new(&[zero; NS]);
            s.hi[X] = Lanes::c(x);
            s.fold();
            split.push(s);
        }
        let state = split.iter().map(|s| s.value()).collect();
        let zero_inputs = VehicleInputs {
            drive: [nominal; 4],
            u: [zero; 4],
            tau_f: [zero; 4],
            alpha: [zero; 4],
            cos_alpha: [Lanes::splat(1.0); 4],
            sin_alpha: [zero; 4],
            inv_l_m: [Lanes::splat(1.0) / nominal.l_m; 4],
            inv_j_a: [Lanes::splat(1.0) / nominal.j_a; 4],
        };
        let geometry = Geometry {
            length: p.vehicle.length,
            width: p.vehicle.width,
            lane_width: p.platoon.lane_width,
        };
        let faults: Vec<Vec<Fault>> = specs
            .iter()
            .map(|s| {
                s.faults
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
        let noise: Vec<_> = specs
            .iter()
            .map(|s| s.noise.filter(|z| z.current_std > 0.0 || z.speed_std > 0.0))
            .collect();
        let alpha_e = p.platoon.alpha_e as f32;
        Batch {
            n,
            active: lanes.len(),
            dt: Lanes::c(spec.dt),
            dt64: spec.dt,
            steps_per_sample: spec.steps_per_sample(),
            total_steps: spec.total_steps(),
            step: 0,
            consts: VehicleConsts::from_params(&p.vehicle),
            law: Interdistance::from_params(&p.platoon),
            k_over_rad: Lanes::c(p.vehicle.motor.k / p.vehicle.wheel_radius),
            half_width: (0.5 * p.vehicle.width) as f32,
            half_lane_width: (0.5 * p.platoon.lane_width) as f32,
            lateral: spec.lateral.as_ref().map(LateralGains::from_control),
            nominal: nominal32,
            lead: spec.lead,
            alpha_e,
            sin_cos_alpha_e: crate::mathf::sin_cos(alpha_e),
            split,
            state,
            x0,
            plant,
            freed: vec![[[false; W]; 4]; n],
            removed: vec![[false; W]; n],
            missing: vec![zero; n],
            factors: vec![[WheelFactors::identity(); 4]; n],
            u_cmd: vec![zero; n],
            wheel_u_cmd: vec![[zero; 4]; n],
            inputs: vec![zero_inputs; n],
            inputs_stale: vec![true; n],
            held: vec![[(zero, zero); 4]; n],
            windows: vec![[ArrWindow::open(Measurement::default()); 4]; n],
            sup: specs
                .iter()
                .map(|s| Supervisor::new(n, s.thresholds, s.policy, geometry))
                .collect(),
            any_noise: noise.iter().any(|z| z.is_some()),
            noise: NoiseLanes::new(&noise),
            faults,
            fault_wheels,
            faults_next: [0.0; W],
            counting: vec![[false; W]; n],
            th_r1: Lanes(std::array::from_fn(|l| f32_at_most(specs[l].thresholds.r1))),
            th_r2: Lanes(std::array::from_fn(|l| f32_at_most(specs[l].thresholds.r2))),
            finished: vec![None; W],
        }
    }

    /// Runs every lane to the horizon; the metrics of the real lanes.
    #[inline(always)]
    pub fn run(mut self) -> Vec<LaneMetrics> {
        // the kernel sets its own floating-point mode: no caller can forget it
        let _ftz = super::FlushDenormals::new();
        for _ in 0..self.total_steps {
            self.step();
            if self.finished[..self.active].iter().all(|f| f.is_some()) {
                break;
            }
        }
        (0..self.active)
            .map(|l| {
                self.finished[l]
                    .take()
                    .unwrap_or_else(|| self.metrics(l, false))
            })
            .collect()
    }

    /// One step of every lane (`PlatoonSim::step`).
    #[inline(always)]
    pub fn step(&mut self) {
        let t = self.step as f64 * self.dt64;
        self.apply_faults(t);
        self.command_voltages(t);
        let dt = self.dt;
        for v in 0..self.n {
            self.update_inputs(v);
            let (consts, inp) = (&self.consts, &self.inputs[v]);
            let tau_on = inp.tau_wheels();
            rk4_step_split(
                &mut self.split[v],
                dt,
                #[inline(always)]
                |s| vehicle_derivatives_with(consts, inp, tau_on, s),
            );
            self.state[v] = self.split[v].value();
            // the sensors of the step's end, while the out-of-order core
            // still overlaps them with the next vehicle's stages
            self.sample_sensors(v, self.step + 1);
        }
        self.step += 1;
        if self.step.is_multiple_of(self.steps_per_sample) {
            let t_now = self.step as f64 * self.dt64;
            self.check_divergence();
            self.diagnose(t_now);
            self.watch_mission(t_now);
        }
    }

    #[inline(never)]
    fn apply_faults(&mut self, t: f64) {
        for l in 0..W {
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

    #[inline(always)]
    fn command_voltages(&mut self, t: f64) {
        let zero = Lanes::splat(0.0);
        let lead = Lanes::c(self.lead.voltage(t));
        let mut has_pred = [false; W];
        let (mut pu, mut p_hi, mut p_lo, mut p_xd, mut pm) = (zero, zero, zero, zero, zero);
        for v in 0..self.n {
            let xd = x_speed(&self.state[v]);
            let sp = &self.split[v];
            let gap = (p_hi - sp.hi[X]) + (p_lo - sp.lo[X]);
            // the predecessor's command itself where none of its wheels is freed
            let none_freed: Mask<W> = std::array::from_fn(|l| pm.0[l] == 0.0);
            let ff = Lanes::select(&none_freed, pu, feed_forward(pu, pm, self.k_over_rad, p_xd));
            let follow = follower_voltage(&self.law, ff, gap, p_xd, xd);
            let u = Lanes::select(&has_pred, follow, lead);
            let removed = self.removed[v];
            let u = Lanes::select(&removed, zero, u);
            self.u_cmd[v] = u;
            // the next vehicles' predecessor: a member in the lane
            let y = &self.state[v][Y];
            let (hw, hlw) = (self.half_width, self.half_lane_width);
            let member: Mask<W> = std::array::from_fn(|l| !removed[l] && in_lane(y.0[l], hw, hlw));
            pu = Lanes::select(&member, u, pu);
            p_hi = Lanes::select(&member, sp.hi[X], p_hi);
            p_lo = Lanes::select(&member, sp.lo[X], p_lo);
            p_xd = Lanes::select(&member, xd, p_xd);
            pm = Lanes::select(&member, self.missing[v], pm);
            for l in 0..W {
                has_pred[l] |= member[l];
            }
        }
    }

    /// Sets `self.inputs[v]` for this step, in place: a copy of the inputs
    /// (48 lane vectors) costs LLVM a `memcpy`.
    #[inline(always)]
    fn update_inputs(&mut self, v: usize) {
        let zero = Lanes::splat(0.0);
        let one = Lanes::splat(1.0);
        let inp = &mut self.inputs[v];
        let removed = &self.removed[v];
        // what depends on the faults and the configuration only, when they
        // changed (the scalar path does the same, see `PlatoonSim`)
        if self.inputs_stale[v] {
            self.inputs_stale[v] = false;
            crate::each_wheel!(j => {
                let f = &self.factors[v][j];
                let base = &self.plant[v][j];
                inp.drive[j] = WheelDrive {
                    r_m: base.r_m * f.r_m,
                    l_m: base.l_m * f.l_m,
                    k: Lanes::select(&self.freed[v][j], zero, base.k * f.k),
                    r_a: base.r_a * f.r_a,
                    j_a: base.j_a * f.j_a,
                };
                inp.tau_f[j] = f.tau;
                if j < 2 {
                    let (s, c) = self.sin_cos_alpha_e;
                    inp.alpha[j] = Lanes::select(removed, Lanes::splat(self.alpha_e), zero);
                    inp.cos_alpha[j] = Lanes::select(removed, Lanes::splat(c), one);
                    inp.sin_alpha[j] = Lanes::select(removed, Lanes::splat(s), zero);
                } else {
                    inp.alpha[j] = zero;
                    inp.cos_alpha[j] = one;
                    inp.sin_alpha[j] = zero;
                }
            });
            inp.update_reciprocals();
        }
        // lane keeping (`PlatoonSim::vehicle_inputs`): every step, along the
        // lanes; a removed vehicle's lanes keep alpha_e
        if let Some(g) = &self.lateral {
            let s = &self.state[v];
            let alpha = lane_keeping_steer(g, s[Y], s[THETA]);
            let (sin_a, cos_a) = alpha.sin_cos();
            let (se, ce) = self.sin_cos_alpha_e;
            for j in 0..2 {
                inp.alpha[j] = Lanes::select(removed, Lanes::splat(self.alpha_e), alpha);
                inp.cos_alpha[j] = Lanes::select(removed, Lanes::splat(ce), cos_a);
                inp.sin_alpha[j] = Lanes::select(removed, Lanes::splat(se), sin_a);
            }
        }
        crate::each_wheel!(j => {
            let cmd = Lanes::select(&self.freed[v][j], zero, self.u_cmd[v]);
            self.wheel_u_cmd[v][j] = cmd;
            inp.u[j] = cmd * self.factors[v][j].u;
        });
    }

    /// Vehicle `v`'s sensor samples at the end of step `step` (counted from
    /// 1), into its ARR windows.
    #[inline(always)]
    fn sample_sensors(&mut self, v: usize, step: u64) {
        let c = &self.consts;
        let s = &self.state[v];
        crate::each_wheel!(j => {
            let f = &self.factors[v][j];
            let (held_i, held_w) = self.held[v][j];
            let i = Lanes::select(&f.i_stuck, held_i, s[I0 + j] * f.i_gain1 + f.i_bias);
            let w = Lanes::select(&f.w_stuck, held_w, s[W0 + j] * f.w_gain1 + f.w_bias);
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

    /// `(i, w)` with sensor noise, each lane from its own Philox stream,
    /// drawn for every lane at once: `noise_normals` along the lanes (the
    /// same bits).
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // index loops over lanes are what LLVM vectorises
    fn add_noise(
        &self,
        step: u64,
        v: usize,
        j: usize,
        mut i: Lanes<W, S>,
        mut w: Lanes<W, S>,
    ) -> (Lanes<W, S>, Lanes<W, S>) {
        let z = &self.noise;
        let block = noise_block(step, self.n, v, j);
        let ctr = [[block; W], [streams::SENSOR_NOISE; W], z.run[0], z.run[1]];
        let words = philox4x32_10_lanes(ctr, z.key);
        let (ni, nw) = if S {
            normals_checked(&words)
        } else {
            normals(&words)
        };
        let f = &self.factors[v][j];
        for l in 0..W {
            let (ni, nw) = (
                i.0[l] + z.current_std.0[l] * ni[l],
                w.0[l] + z.speed_std.0[l] * nw[l],
            );
            if z.on[l] && !f.i_stuck[l] {
                i.0[l] = ni;
            }
            if z.on[l] && !f.w_stuck[l] {
                w.0[l] = nw;
            }
        }
        (i, w)
    }

    /// Lanes with a non-finite state, found along the lanes (in the kernel's
    /// instruction set); their metrics are taken in [`Self::finish_diverged`].
    #[inline(always)]
    fn check_divergence(&mut self) {
        let mut bad = [false; W];
        for s in &self.state {
            for x in s {
                for (b, x) in bad.iter_mut().zip(&x.0) {
                    *b |= !x.is_finite();
                }
            }
        }
        if bad.iter().any(|&b| b) {
            self.finish_diverged(&bad);
        }
    }

    #[inline(never)]
    fn finish_diverged(&mut self, bad: &Mask<W>) {
        for (l, &bad) in bad.iter().enumerate() {
            if bad && self.finished[l].is_none() {
                self.finished[l] = Some(self.metrics(l, true));
            }
        }
    }

    /// The residuals of every wheel, along the lanes, then the decisions
    /// per lane ([`Self::decide`]).
    #[inline(always)]
    fn diagnose(&mut self, t: f64) {
        let zero = Lanes::splat(0.0);
        let nom = self.nominal;
        for v in 0..self.n {
            let mut r = [(zero, zero); 4];
            // lanes whose diagnosed wheels' residuals are all within the
            // thresholds (a freed wheel's, a removed vehicle's are not diagnosed)
            let mut within = [true; W];
            crate::each_wheel!(j => {
                let model = WheelDrive {
                    r_m: Lanes::splat(nom.r_m),
                    l_m: Lanes::splat(nom.l_m),
                    k: Lanes::select(&self.freed[v][j], zero, Lanes::splat(nom.k)),
                    r_a: Lanes::splat(nom.r_a),
                    j_a: Lanes::splat(nom.j_a),
                };
                r[j] = self.windows[v][j].residuals(&model, self.consts.rad);
                self.windows[v][j].reopen();
                let (r1, r2) = r[j];
                let th = self.th_r1.0.iter().zip(&self.th_r2.0);
                let wheel = r1.0.iter().zip(&r2.0).zip(&self.freed[v][j]);
                for ((w, ((r1, r2), freed)), (t1, t2)) in within.iter_mut().zip(wheel).zip(th) {
                    // false for NaN, as it must be
                    *w &= *freed | ((r1.abs() <= *t1) & (r2.abs() <= *t2));
                }
            });
            for (w, removed) in within.iter_mut().zip(&self.removed[v]) {
                *w |= *removed;
            }
            self.decide(v, &r, &within, t);
        }
    }

    /// Feeds vehicle `v`'s residuals to each lane's supervisor and applies
    /// what its policy decides. A lane whose residuals are all within the
    /// thresholds and whose wheels have no debounce count running is
    /// skipped: [`Supervisor::diagnose_vehicle`] would change nothing there.
    #[inline(never)]
    fn decide(&mut self, v: usize, r: &[(Lanes<W, S>, Lanes<W, S>); 4], within: &Mask<W>, t: f64) {
        for (l, &within) in within.iter().enumerate() {
            if self.finished[l].is_some() || (within && !self.counting[v][l]) {
                continue;
            }
            let res: [(f64, f64); 4] =
                std::array::from_fn(|j| (r[j].0 .0[l] as f64, r[j].1 .0[l] as f64));
            let changed = self.sup[l].diagnose_vehicle(v, &res, t);
            self.counting[v][l] = self.sup[l].counting(v);
            if changed {
                let cfg = self.sup[l].config(v);
                for j in 0..4 {
                    self.freed[v][j][l] = cfg.freed.contains(j);
                }
                self.removed[v][l] = cfg.removed;
                self.missing[v].0[l] = 0.25 * cfg.freed.len() as f32;
                self.inputs_stale[v] = true;
            }
        }
    }

    fn exact(&self, v: usize, n: usize, l: usize) -> f64 {
        self.split[v].hi[n].0[l] as f64 + self.split[v].lo[n].0[l] as f64
    }

    #[inline(never)]
    fn watch_mission(&mut self, t: f64) {
        for l in 0..W {
            if self.finished[l].is_some() {
                continue;
            }
            let (split, state) = (&self.split, &self.state);
            let (hw, hlw) = (self.half_width, self.half_lane_width);
            let exact =
                |v: usize, n: usize| split[v].hi[n].0[l] as f64 + split[v].lo[n].0[l] as f64;
            self.sup[l].watch_mission(
                t,
                |v| (exact(v, X), exact(v, Y), state[v][THETA].0[l] as f64),
                |v| in_lane(state[v][Y].0[l], hw, hlw),
                // `platoon_sim::gap` on lane `l` alone (on `Lanes` it would
                // compute every lane for each one)
                |a, b| {
                    let (pa, pb) = (&split[a], &split[b]);
                    ((pa.hi[X].0[l] - pb.hi[X].0[l]) + (pa.lo[X].0[l] - pb.lo[X].0[l])) as f64
                },
            );
        }
    }

    fn metrics(&self, l: usize, diverged: bool) -> LaneMetrics {
        let sup = &self.sup[l];
        let leader_distance = sup
            .leader()
            .map(|ld| self.exact(ld, X, l) - self.x0[ld])
            .unwrap_or(0.0);
        LaneMetrics::from_supervisor(sup, self.n, leader_distance, diverged)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The baseline build's noise (emulated multiply-adds) draws the bits
    /// of the `f32` one, on 200,000 lanes of Philox words. The comparison
    /// is of the emulated values: blocks that take the fallback (none
    /// here) compute `normals` itself.
    #[test]
    fn checked_normals_are_the_f32_normals() {
        let mut rng = crate::rng::RunRng::new(7, 0, 0);
        let mut fallbacks = 0;
        for _ in 0..12_500 {
            let words: [[u32; 16]; 4] =
                std::array::from_fn(|_| std::array::from_fn(|_| rng.next_u32()));
            let (a, b) = normals_checked(&words);
            let (c, d) = normals(&words);
            for l in 0..16 {
                assert_eq!(a[l].to_bits(), c[l].to_bits(), "current, lane {l}");
                assert_eq!(b[l].to_bits(), d[l].to_bits(), "speed, lane {l}");
            }
            let flagged = (0..16).any(|l| {
                let bm = |k: usize| {
                    box_muller(
                        Checked::new(u32_to_open_uniform_f32(words[k][l])),
                        Checked::new(u32_to_uniform_f32(words[k + 1][l])),
                    )
                    .fallback
                };
                bm(0) || bm(2)
            });
            fallbacks += flagged as usize;
        }
        eprintln!("normals: {fallbacks} of 12500 blocks took the fallback");
        assert!(fallbacks < 12_500, "every block took the fallback");
    }
}
