//! Which integration steps a run may use: the RK4 stability limit of its
//! parameter set ([`crate::model::stability`]), and the step up to which its
//! diagnoser is not fooled by the discretisation itself.
//!
//! The ARRs are integrals over a window, computed by the trapezoidal rule on
//! the sensor samples, one per integration step; their quadrature error
//! grows as `dt^2` and is largest in fast transients (the start-up, a step of
//! the leader's voltage), where it reads as a residual although nothing is
//! faulty: at `dt = 2 ms` the default platoon's start-up gives `r2 = 0.85 N m`
//! against a threshold of 0.5. So every run is checked before it starts: its
//! fault-free, noise-free twin (nominal plant, policy `none`, `f64`) is
//! simulated through its transients (the first second, and one second after
//! each step of the lead profile), and the largest `|r| / threshold` over all
//! vehicles, wheels and samples must stay at or below
//! [`DIAGNOSIS_MARGIN`]. A run above it is refused with the residual it
//! reaches and the largest step that passes (found by bisection), rather
//! than run into false alarms that a user would take for the design's.

use super::platoon_sim::{PlatoonSim, RunSpec};
use crate::model::stability::{step_limit, StepLimit};
use crate::reconfig::Policy;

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
}

/// The fault-free twin of `spec` through its transients: its worst residual.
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
    twin.duration = spec.duration.min(last_step + SETTLE_S);
    let th = spec.thresholds;
    let mut worst = FaultFreeResiduals {
        ratio: 0.0,
        residual: "r1",
        value: 0.0,
        threshold: th.r1,
        vehicle: 1,
        wheel: 1,
        t: 0.0,
    };
    let mut sim = PlatoonSim::<f64>::new(&twin);
    for _ in 0..twin.total_steps() {
        sim.step();
        if sim.diverged() {
            worst.ratio = f64::INFINITY;
            worst.t = sim.time();
            break;
        }
        if !sim.is_diagnosis_sample() {
            continue;
        }
        for v in 0..sim.vehicles() {
            for j in 0..4 {
                let (r1, r2) = sim.residual(v, j);
                for (name, r, t) in [("r1", r1, th.r1), ("r2", r2, th.r2)] {
                    let ratio = r.abs() / t;
                    if ratio > worst.ratio || ratio.is_nan() {
                        worst = FaultFreeResiduals {
                            ratio: if ratio.is_nan() { f64::INFINITY } else { ratio },
                            residual: name,
                            value: r,
                            threshold: t,
                            vehicle: v + 1,
                            wheel: j + 1,
                            t: sim.time(),
                        };
                    }
                }
            }
        }
    }
    worst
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
                "{dt} s: without any fault, the fault-free residual {} reaches {:.3} (threshold {}) \
                 on vehicle {} wheel {} at t = {:.3} s, and no step down to {:.2e} s brings it \
                 within {:.0} % of the threshold: the parameters, thresholds or lead profile make \
                 the diagnoser raise false alarms whatever the step",
                w.residual,
                w.value,
                w.threshold,
                w.vehicle,
                w.wheel,
                w.t,
                dt / 64.0,
                DIAGNOSIS_MARGIN * 100.0
            ),
            StepRefusal::Diagnosis { worst: w, largest } => format!(
                "{dt} s is too coarse for the diagnoser: without any fault, the trapezoidal ARR \
                 integrals alone give {} = {:.3} (threshold {}) on vehicle {} wheel {} at t = {:.3} s, \
                 more than {:.0} % of the threshold, so every run would raise false alarms; \
                 the largest step that keeps fault-free residuals within {:.0} % of their \
                 thresholds for these parameters, thresholds and lead profile is {:.6} s",
                w.residual,
                w.value,
                w.threshold,
                w.vehicle,
                w.wheel,
                w.t,
                DIAGNOSIS_MARGIN * 100.0,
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

/// The largest step (to about 1 %) up to the RK4 stability limit at which
/// `spec`'s fault-free residuals stay within [`DIAGNOSIS_MARGIN`] of their
/// thresholds, by bisection (the ratio grows with the step); 0 if none
/// down to a 64th of `spec.dt` passes (a parameter set whose residuals are
/// not a discretisation effect).
pub fn largest_diagnosable_step(spec: &RunSpec) -> f64 {
    let passes = |dt: f64| {
        let mut s = spec.clone();
        s.dt = dt;
        // the window keeps its length in seconds
        fault_free_residuals(&s).ratio <= DIAGNOSIS_MARGIN
    };
    let mut hi = step_limit(&spec.params).dt_max;
    if passes(hi) {
        return hi;
    }
    let mut lo = hi.min(spec.dt);
    for _ in 0..6 {
        if passes(lo) {
            break;
        }
        hi = lo;
        lo /= 2.0;
    }
    if !passes(lo) {
        return 0.0;
    }
    while hi / lo > 1.01 {
        let mid = (lo * hi).sqrt();
        if passes(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}
