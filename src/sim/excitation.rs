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

/// The first step at whose start a fault of onset `onset` acts: the
/// smallest `k` with `k dt >= onset` (a fault acts at a step whose start
/// time is at or after its onset).
fn onset_step(onset: f64, dt: f64) -> u64 {
    let mut k = (onset / dt).floor().max(0.0) as u64;
    while (k as f64) * dt < onset {
        k += 1;
    }
    while k > 0 && ((k - 1) as f64) * dt >= onset {
        k -= 1;
    }
    k
}

/// Steps `sim` up to step `until` (or its divergence), pushing
/// `(diagnosis sample index, r1, r2)` of each of `wheels` at every judged
/// diagnosis sample to `out[w]` (NaN residuals at a divergence; none for a
/// window across a command jump, `fdi::JUMP_MASK_V`). Inlined
/// into its callers, as the step itself, so that the FMA build below gets
/// fused multiply-adds as instructions.
#[inline(always)]
fn advance(
    sim: &mut PlatoonSim<f64>,
    until: u64,
    sps: u64,
    wheels: &[(usize, usize)],
    out: &mut [Vec<(u64, f64, f64)>],
) {
    while sim.step_count() < until {
        sim.step();
        let diverged = sim.diverged();
        if diverged || sim.is_diagnosis_sample() {
            let i = sim.step_count().div_ceil(sps);
            for (w, &(v, j)) in wheels.iter().enumerate() {
                // a window across a command jump is not judged: the
                // diagnoser's debounce runs over the samples around it
                if !diverged && sim.window_masked(v) {
                    continue;
                }
                let (r1, r2) = if diverged {
                    (f64::NAN, f64::NAN)
                } else {
                    sim.residual(v, j)
                };
                out[w].push((i, r1, r2));
            }
        }
        if diverged {
            break;
        }
    }
}

/// [`advance`] compiled for FMA hardware (the same bits: `mul_add` rounds
/// once either way; without it `f64::mul_add` is a libm call).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn advance_fma(
    sim: &mut PlatoonSim<f64>,
    until: u64,
    sps: u64,
    wheels: &[(usize, usize)],
    out: &mut [Vec<(u64, f64, f64)>],
) {
    advance(sim, until, sps, wheels, out)
}

fn run_to(
    sim: &mut PlatoonSim<f64>,
    until: u64,
    sps: u64,
    wheels: &[(usize, usize)],
    out: &mut [Vec<(u64, f64, f64)>],
) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
        // SAFETY: AVX2 and FMA were detected at run time.
        return unsafe { advance_fma(sim, until, sps, wheels, out) };
    }
    advance(sim, until, sps, wheels, out)
}

/// Each of `faults` (abrupt: their profiles are not looked at) alone on
/// `template`'s noise-free, nominal, policy-free run ([`Excitation`]), in
/// order. The fault-free twin is simulated once; each fault's run is the
/// twin's state at its onset with the fault injected there (the run a
/// fault of that onset gives, without its fault-free prefix), to the
/// horizon. Deterministic: `f64`, the same whatever the thread count.
pub fn excitations(template: &RunSpec, faults: &[Fault]) -> Vec<Excitation> {
    let th = template.thresholds;
    let twin_spec = bare(template);
    let total = twin_spec.total_steps();
    let sps = twin_spec.steps_per_sample();
    let mut wheels: Vec<(usize, usize)> = faults.iter().map(|f| (f.vehicle, f.wheel)).collect();
    wheels.sort_unstable();
    wheels.dedup();
    // the twin, with its state at the start of each onset's first step
    let mut starts: Vec<u64> = faults
        .iter()
        .map(|f| onset_step(f.onset_s, twin_spec.dt).min(total))
        .collect();
    starts.sort_unstable();
    starts.dedup();
    let mut twin = PlatoonSim::<f64>::new(&twin_spec);
    let mut free: Vec<Vec<(u64, f64, f64)>> = vec![Vec::new(); wheels.len()];
    let mut snapshots = Vec::with_capacity(starts.len());
    for &k in &starts {
        run_to(&mut twin, k, sps, &wheels, &mut free);
        snapshots.push(twin.clone());
    }
    run_to(&mut twin, total, sps, &wheels, &mut free);
    faults
        .par_iter()
        .map(|f| {
            let k = onset_step(f.onset_s, twin_spec.dt).min(total);
            let mut sim =
                snapshots[starts.binary_search(&k).expect("every onset's snapshot")].clone();
            let w = wheels
                .binary_search(&(f.vehicle, f.wheel))
                .expect("every fault's wheel is traced");
            if !sim.diverged() {
                sim.inject_fault(f.vehicle, f.wheel, f.component, f.sensor_mode, f.magnitude)
                    .expect("a campaign's fault: an existing wheel, a valid magnitude");
            }
            let mut run = [Vec::new()];
            run_to(&mut sim, total, sps, &[(f.vehicle, f.wheel)], &mut run);
            let run = &run[0];
            // the twin's sample i, where it has one: it is not judged across
            // a command jump of its own, and has none past a divergence
            let twin_at = |i: u64| {
                free[w]
                    .binary_search_by_key(&i, |s| s.0)
                    .ok()
                    .map(|p| (free[w][p].1, free[w][p].2))
            };
            let mut faulty = Debounced::new(th.debounce);
            let mut clean = Debounced::new(th.debounce);
            for (n, &(i, r1, r2)) in run.iter().enumerate() {
                if (i * sps) as f64 * twin_spec.dt < f.onset_s {
                    continue;
                }
                faulty.push(threshold_ratio(r1, r2, th.r1, th.r2), n);
                if let Some((c1, c2)) = twin_at(i) {
                    clean.push(threshold_ratio(c1, c2, th.r1, th.r2), n);
                }
            }
            let (residual, at_s) = match faulty.at {
                Some(n) => {
                    let (i, r1, r2) = run[n];
                    let q1 = threshold_ratio(r1, 0.0, th.r1, th.r2);
                    let q2 = threshold_ratio(0.0, r2, th.r1, th.r2);
                    (
                        if q2 > q1 { "r2" } else { "r1" },
                        (i * sps) as f64 * twin_spec.dt,
                    )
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
