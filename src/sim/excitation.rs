//! How far a fault drives its wheel's residuals past their thresholds over
//! a run's own operating profile: the quantitative side of "monitorable".
//!
//! The fault signature matrix says whether a fault enters a residual at
//! all; whether it enters it enough depends on what the run does. `L_m`
//! and `J_a` enter only through `L_m di/dt` and `J_a dw/dt`, which a
//! cruise hardly excites: monitorable in the structure, invisible to the
//! diagnoser at the campaign's thresholds. So, as [`super::step_check`]
//! does for the fault-free twin, each fault is simulated noise-free
//! (nominal plant, policy `none`, `f64`) over the template's horizon, and
//! the largest threshold scale at which its own wheel would be declared
//! faulty at or after its onset is recorded: over every run of `debounce`
//! consecutive diagnosis samples (all at or after the onset), the smallest
//! `q = max(|r1| / t1, |r2| / t2)` of the run, and of those the largest
//! ([`Excitation::peak_ratio`]). With the template's thresholds, the wheel
//! is declared (the fault detected, noise-free) exactly when it is above 1.
//! The fault-free twin's figure over the same samples of the same wheel is
//! its contrast: the discretisation error alone.

use super::platoon_sim::{threshold_ratio, PlatoonSim, RunSpec};
use crate::faults::Fault;
use crate::reconfig::Policy;
use rayon::prelude::*;
use std::collections::VecDeque;

/// One fault's figure over a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Excitation {
    /// The largest threshold scale at which the fault's wheel is declared
    /// faulty at or after the onset (debounced as the template's diagnoser;
    /// `inf` for a run that diverged, 0 when no sample follows the onset).
    pub peak_ratio: f64,
    /// The residual that dominates `q` at the sample where the peak ends
    /// ("r1" or "r2").
    pub residual: &'static str,
    /// That sample's time [s] (NaN when no sample follows the onset).
    pub at_s: f64,
    /// The same figure for the fault-free twin over the same samples of the
    /// same wheel.
    pub fault_free_ratio: f64,
}

/// The `debounce`-window maximum of a stream of `q`: the largest over every
/// `d` consecutive values of their smallest, and where it ended.
struct Debounced {
    d: usize,
    last: VecDeque<f64>,
    best: f64,
    at: Option<usize>,
}

impl Debounced {
    fn new(debounce: u32) -> Self {
        let d = debounce.max(1) as usize;
        Debounced {
            d,
            last: VecDeque::with_capacity(d),
            best: 0.0,
            at: None,
        }
    }
    fn push(&mut self, q: f64, index: usize) {
        if self.last.len() == self.d {
            self.last.pop_front();
        }
        self.last.push_back(q);
        if self.last.len() == self.d {
            let m = self.last.iter().copied().fold(f64::INFINITY, f64::min);
            if m > self.best || self.at.is_none() {
                self.best = m;
                self.at = Some(index);
            }
        }
    }
}

/// The run of `template` made noise-free, fault-free, on its nominal plant
/// and without a policy: what [`excitations`] simulates each fault on.
fn bare(template: &RunSpec) -> RunSpec {
    let mut s = template.clone();
    s.faults.clear();
    s.noise = None;
    s.plant = None;
    s.policy = Policy::None;
    s
}

/// `(r1, r2)` of wheel `(v, j)` at every diagnosis sample of `spec`'s run
/// (the sample's time with it); stops at a divergence, whose sample has
/// NaN residuals.
fn trace(spec: &RunSpec, v: usize, j: usize) -> Vec<(f64, f64, f64)> {
    let mut sim = PlatoonSim::<f64>::new(spec);
    let mut out = Vec::with_capacity((spec.total_steps() / spec.steps_per_sample()) as usize);
    for _ in 0..spec.total_steps() {
        sim.step();
        if sim.diverged() {
            out.push((sim.time(), f64::NAN, f64::NAN));
            break;
        }
        if sim.is_diagnosis_sample() {
            let (r1, r2) = sim.residual(v, j);
            out.push((sim.time(), r1, r2));
        }
    }
    out
}

/// Each of `faults` alone on `template`'s noise-free, nominal, policy-free
/// run ([`Excitation`]), in order. Deterministic: `f64`, the same whatever
/// the thread count. The fault-free twin is simulated once.
pub fn excitations(template: &RunSpec, faults: &[Fault]) -> Vec<Excitation> {
    let th = template.thresholds;
    let twin_spec = bare(template);
    let mut wheels: Vec<(usize, usize)> = faults.iter().map(|f| (f.vehicle, f.wheel)).collect();
    wheels.sort_unstable();
    wheels.dedup();
    let twin = {
        let mut sim = PlatoonSim::<f64>::new(&twin_spec);
        let mut out: Vec<Vec<(f64, f64)>> = vec![Vec::new(); wheels.len()];
        for _ in 0..twin_spec.total_steps() {
            sim.step();
            if sim.is_diagnosis_sample() || sim.diverged() {
                for (k, &(v, j)) in wheels.iter().enumerate() {
                    let (r1, r2) = if sim.diverged() {
                        (f64::NAN, f64::NAN)
                    } else {
                        sim.residual(v, j)
                    };
                    out[k].push((r1, r2));
                }
            }
            if sim.diverged() {
                break;
            }
        }
        out
    };
    faults
        .par_iter()
        .map(|f| {
            let mut spec = twin_spec.clone();
            spec.faults = vec![*f];
            let run = trace(&spec, f.vehicle, f.wheel);
            let free = &twin[wheels
                .binary_search(&(f.vehicle, f.wheel))
                .expect("every fault's wheel is traced")];
            let mut faulty = Debounced::new(th.debounce);
            let mut clean = Debounced::new(th.debounce);
            for (i, &(t, r1, r2)) in run.iter().enumerate() {
                if t < f.onset_s {
                    continue;
                }
                faulty.push(threshold_ratio(r1, r2, th.r1, th.r2), i);
                let (c1, c2) = free.get(i).copied().unwrap_or((f64::NAN, f64::NAN));
                clean.push(threshold_ratio(c1, c2, th.r1, th.r2), i);
            }
            let (residual, at_s) = match faulty.at {
                Some(i) => {
                    let (t, r1, r2) = run[i];
                    let q1 = threshold_ratio(r1, 0.0, th.r1, th.r2);
                    let q2 = threshold_ratio(0.0, r2, th.r1, th.r2);
                    (if q2 > q1 { "r2" } else { "r1" }, t)
                }
                None => ("r1", f64::NAN),
            };
            Excitation {
                peak_ratio: faulty.best,
                residual,
                at_s,
                fault_free_ratio: clean.best,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn debounced_is_the_largest_window_minimum() {
        let mut d = Debounced::new(2);
        for (i, q) in [0.1, 3.0, 0.2, 2.0, 1.5, 0.1].into_iter().enumerate() {
            d.push(q, i);
        }
        assert_eq!(d.best, 1.5);
        assert_eq!(d.at, Some(4));
        let mut d = Debounced::new(1);
        for (i, q) in [0.1, 3.0, 0.2].into_iter().enumerate() {
            d.push(q, i);
        }
        assert_eq!((d.best, d.at), (3.0, Some(1)));
    }
}
