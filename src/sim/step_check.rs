//! Which integration steps a run may use: the RK4 stability limit of its
//! parameter set ([`crate::model::stability`]), and the step up to which its
//! diagnoser is not fooled by the discretisation itself.
//!
//! The ARRs are integrals over a window, computed by the trapezoidal rule on
//! the sensor samples, one per integration step; their quadrature error
//! grows as `dt^2` and is largest in fast transients. Across a jump of the
//! command itself (the start from rest, a step of the lead profile, a
//! follower that starts or stops seeing a vehicle, a feed-forward that
//! changes with a reconfiguration ahead) the diagnoser does not judge the
//! window ([`crate::fdi::JUMP_MASK_V`]); what this check bounds is what
//! remains: the windows after such a jump, and the transients a
//! reconfiguration causes without a jump. So every run is checked before it
//! starts: its fault-free, noise-free twin (nominal plant, policy `none`,
//! `f64`) is simulated through its transients, in two runs: the start-up and
//! one second past each step of the lead profile; and, for a platoon, the
//! leader's front axle freed at 2 s and the leader removed at 4 s (every
//! command jump a policy causes: the followers' feed-forward changes, the
//! next one follows a removed vehicle, then nobody), to 8 s. The largest
//! `|r| / threshold` over every vehicle, wheel and judged sample must stay
//! at or below [`DIAGNOSIS_MARGIN`]. A run above it is refused with the
//! residual it reaches, where and when, and the largest step that passes,
//! rather than run into false alarms that a user would take for the
//! design's.

use super::platoon_sim::{PlatoonSim, RunSpec};
use crate::fdi::WheelSet;
use crate::model::stability::{step_limit, StepLimit};
use crate::reconfig::{Policy, VehicleConfig};

/// Largest share of a threshold the fault-free residuals may reach from the
/// discretisation alone.
pub const DIAGNOSIS_MARGIN: f64 = 0.5;

/// How far past a transient the check simulates [s].
const SETTLE_S: f64 = 1.0;

/// The worst fault-free residual of a run, relative to its threshold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultFreeResiduals {
    /// Largest `|r| / threshold`.
    pub ratio: f64,
    /// "r1" or "r2".
    pub residual: &'static str,
    pub value: f64,
    pub threshold: f64,
    /// 1-based.
    pub vehicle: usize,
    /// 1-based.
    pub wheel: usize,
    pub t: f64,
    /// Which transient: "start-up and lead profile" or "reconfigurations".
    pub phase: &'static str,
}

/// When the reconfiguration run frees the leader's front axle and removes
/// the leader, and where it ends [s].
const FREE_AT_S: f64 = 2.0;
const REMOVE_AT_S: f64 = 4.0;
const ACTIONS_END_S: f64 = 8.0;

/// The fault-free twin of `spec` through its transients: its worst judged
/// residual (the windows across a command jump are not judged).
pub fn fault_free_residuals(spec: &RunSpec) -> FaultFreeResiduals {
    let mut twin = spec.clone();
    twin.faults.clear();
    twin.noise = None;
    twin.plant = None;
    twin.policy = Policy::None;
    let last_step = spec
        .lead
        .points()
        .map(|(t, _)| t)
        .filter(|&t| t < spec.duration)
        .fold(0.0, f64::max);
    let th = spec.thresholds;
    let mut worst = FaultFreeResiduals {
        ratio: 0.0,
        residual: "r1",
        value: 0.0,
        threshold: th.r1,
        vehicle: 1,
        wheel: 1,
        t: 0.0,
        phase: "start-up and lead profile",
    };
    let mut profile = twin.clone();
    profile.duration = spec.duration.min(last_step + SETTLE_S);
    scan(&profile, &[], "start-up and lead profile", &mut worst);
    if spec.params.platoon.vehicles > 1 && spec.duration > FREE_AT_S {
        let mut actions = twin;
        actions.duration = spec.duration.min(ACTIONS_END_S);
        let front = VehicleConfig {
            freed: WheelSet(0b0011),
            removed: false,
        };
        let out = VehicleConfig {
            freed: WheelSet::EMPTY,
            removed: true,
        };
        scan(
            &actions,
            &[(FREE_AT_S, front), (REMOVE_AT_S, out)],
            "reconfigurations",
            &mut worst,
        );
    }
    worst
}

/// Runs `twin`, the leader taking each of `actions` (time, configuration)
/// at the first step at or after its time, into `worst`.
fn scan(
    twin: &RunSpec,
    actions: &[(f64, VehicleConfig)],
    phase: &'static str,
    worst: &mut FaultFreeResiduals,
) {
    let th = twin.thresholds;
    let mut sim = PlatoonSim::<f64>::new(twin);
    let mut next = 0;
    for _ in 0..twin.total_steps() {
        while next < actions.len() && sim.time() >= actions[next].0 - 0.5 * twin.dt {
            sim.impose_config(0, actions[next].1);
            next += 1;
        }
        let before: Vec<VehicleConfig> = (0..sim.vehicles()).map(|v| sim.config(v)).collect();
        sim.step();
        if sim.diverged() {
            worst.ratio = f64::INFINITY;
            worst.t = sim.time();
            worst.phase = phase;
            return;
        }
        if !sim.is_diagnosis_sample() {
            continue;
        }
        for (v, cfg) in before.iter().enumerate() {
            if cfg.removed || sim.window_masked(v) {
                continue;
            }
            for j in (0..4).filter(|&j| !cfg.freed.contains(j)) {
                let (r1, r2) = sim.residual(v, j);
                for (name, r, t) in [("r1", r1, th.r1), ("r2", r2, th.r2)] {
                    let ratio = r.abs() / t;
                    if ratio > worst.ratio || ratio.is_nan() {
                        *worst = FaultFreeResiduals {
                            ratio: if ratio.is_nan() { f64::INFINITY } else { ratio },
                            residual: name,
                            value: r,
                            threshold: t,
                            vehicle: v + 1,
                            wheel: j + 1,
                            t: sim.time(),
                            phase,
                        };
                    }
                }
            }
        }
    }
}

/// Why a step was refused.
#[derive(Debug, Clone, PartialEq)]
pub enum StepRefusal {
    /// Above the RK4 stability limit.
    Unstable(StepLimit),
    /// Stable, but the fault-free residuals exceed [`DIAGNOSIS_MARGIN`] of a
    /// threshold; `largest` is the largest step that passes.
    Diagnosis {
        worst: FaultFreeResiduals,
        largest: f64,
    },
}

impl StepRefusal {
    /// The reason in words, for a message that names the step's flag or key.
    pub fn explain(&self, dt: f64) -> String {
        match self {
            StepRefusal::Unstable(l) => format!(
                "{dt} s is above the RK4 stability limit {:.4} s of this parameter set \
                 (eigenvalue {:.0}{:+.0}i 1/s of the linearised vehicle, {})",
                l.dt_max, l.eigenvalue.re, l.eigenvalue.im, l.point
            ),
            StepRefusal::Diagnosis { worst: w, largest } if *largest == 0.0 => format!(
                "{dt} s: without any fault, the residual {} of the fault-free twin reaches {:.3} \
                 ({:.0} % of its threshold {}, above the {:.0} % the check allows) on vehicle {} \
                 wheel {} at t = {:.3} s ({}), and no step down to a 64th of the RK4 limit brings \
                 it within {:.0} %: the parameters, thresholds or lead profile, not the step, \
                 make the residuals large",
                w.residual,
                w.value,
                100.0 * w.ratio,
                w.threshold,
                DIAGNOSIS_MARGIN * 100.0,
                w.vehicle,
                w.wheel,
                w.t,
                w.phase,
                DIAGNOSIS_MARGIN * 100.0
            ),
            StepRefusal::Diagnosis { worst: w, largest } => format!(
                "{dt} s is too coarse for the diagnoser: without any fault, the trapezoidal ARR \
                 integrals alone give the fault-free twin {} = {:.3} ({:.0} % of its threshold {}, \
                 above the {:.0} % the check allows, so that noise or a fault's onset could turn \
                 it into false alarms) on vehicle {} wheel {} at t = {:.3} s ({}); the largest step \
                 that keeps the fault-free residuals within {:.0} % of their thresholds for these \
                 parameters, thresholds and lead profile is {} s",
                w.residual,
                w.value,
                100.0 * w.ratio,
                w.threshold,
                DIAGNOSIS_MARGIN * 100.0,
                w.vehicle,
                w.wheel,
                w.t,
                w.phase,
                DIAGNOSIS_MARGIN * 100.0,
                largest
            ),
        }
    }
}

/// Checks `spec.dt`: stable for RK4, and fine enough for the diagnoser.
pub fn check_step(spec: &RunSpec) -> Result<(), StepRefusal> {
    let limit = step_limit(&spec.params);
    if spec.dt > limit.dt_max {
        return Err(StepRefusal::Unstable(limit));
    }
    let worst = fault_free_residuals(spec);
    if worst.ratio <= DIAGNOSIS_MARGIN {
        return Ok(());
    }
    Err(StepRefusal::Diagnosis {
        worst,
        largest: largest_diagnosable_step(spec),
    })
}

/// The largest step up to the RK4 stability limit at which `spec`'s
/// fault-free residuals stay within [`DIAGNOSIS_MARGIN`] of their
/// thresholds, to three significant digits (rounded down, and checked), by
/// bisection between a 64th of the limit and the limit (the ratio grows
/// with the step): it depends on the parameters, thresholds, lead profile
/// and horizon, never on `spec.dt`. 0 if a 64th of the limit does not pass
/// (a parameter set whose residuals are not a discretisation effect).
pub fn largest_diagnosable_step(spec: &RunSpec) -> f64 {
    let passes = |dt: f64| {
        let mut s = spec.clone();
        s.dt = dt;
        // the window keeps its length in seconds
        fault_free_residuals(&s).ratio <= DIAGNOSIS_MARGIN
    };
    let top = step_limit(&spec.params).dt_max;
    if passes(top) {
        return top;
    }
    let (mut lo, mut hi) = (top / 64.0, top);
    if !passes(lo) {
        return 0.0;
    }
    while hi / lo > 1.0005 {
        let mid = (lo * hi).sqrt();
        if passes(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    // three significant digits, down, to one that passes
    let unit = 10f64.powf(lo.log10().floor() - 2.0);
    let mut k = (lo / unit).floor();
    while k > 100.0 && !passes(k * unit) {
        k -= 1.0;
    }
    let r = k * unit;
    // `k * unit` in shortest form (0.00219, not 0.0021900000000000001)
    format!("{r:.3e}").parse().unwrap_or(r)
}
