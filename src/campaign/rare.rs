//! Rare failures by importance sampling over a campaign's fault draws,
//! adapted by the cross-entropy method (docs/campaigns.md, "Rare failures").
//!
//! A fault scenario is a function of a fixed sequence of 32-bit words, one
//! per draw ([`Slot`]; `sampling::faults_from_words`): the nominal campaign
//! takes every word uniformly from its Philox stream. A [`Proposal`] is
//! another distribution over the same words: a categorical distribution over
//! the values of the fault count, the vehicle and the component (the words of
//! a value spread uniformly over the interval of words the nominal mapping
//! sends to it), and an exponential tilt `q(u) ~ exp(theta u)` of the
//! magnitude (per component) and onset words. Every other word stays
//! uniform. So a proposal's scenario is always one the campaign can draw, and
//! its likelihood ratio `p/q` is the product of per-word ratios, exact to the
//! rounding of their evaluation. The runs are drawn from the defensive
//! mixture `lambda p + (1 - lambda) q`, which bounds every weight by
//! `1/lambda`.

use super::metrics::{run_metrics, RunMetrics};
use super::rows::RareRow;
use super::runner::batch_config;
use super::sampling::{draw_plant, faults_from_words, Slot};
use super::spec::{CampaignSpec, CeSettings, FaultModel, RareEvent};
use crate::engine::{Backend, Lane, RunDraw};
use crate::faults::Fault;
use crate::mission::{Geometry, MissionCriteria, Outcome};
use crate::reconfig::Policy;
use crate::rng::{streams, u32_below, u32_to_uniform_f64, weighted_index_of, RunRng};
use std::sync::atomic::{AtomicBool, Ordering};

/// Words of a 32-bit draw.
const WORDS: f64 = 4_294_967_296.0;

/// A distribution over the words of one categorical draw: the probability of
/// each value, its words uniform over the interval of words that the
/// nominal mapping sends to it.
#[derive(Debug, Clone, PartialEq)]
pub struct Categorical {
    /// `[lo, hi)`: the words of each value (`hi` up to 2^32).
    intervals: Vec<(u64, u64)>,
    /// The proposal's probability of each value (0 where no word maps to it).
    pub probs: Vec<f64>,
}

impl Categorical {
    /// The nominal distribution of a draw of `values` values that maps a
    /// word by `map` (non-decreasing in the word).
    fn nominal(values: usize, map: impl Fn(u32) -> usize) -> Categorical {
        // the first word whose value is at least j, by bisection
        let first = |j: usize| -> u64 {
            let (mut lo, mut hi) = (0u64, 1u64 << 32);
            while lo < hi {
                let mid = (lo + hi) / 2;
                if map(mid as u32) >= j {
                    hi = mid;
                } else {
                    lo = mid + 1;
                }
            }
            lo
        };
        let starts: Vec<u64> = (0..values).map(first).chain([1u64 << 32]).collect();
        let intervals: Vec<(u64, u64)> = starts.windows(2).map(|w| (w[0], w[1])).collect();
        let probs = intervals
            .iter()
            .map(|&(lo, hi)| (hi - lo) as f64 / WORDS)
            .collect();
        Categorical { intervals, probs }
    }

    /// The nominal probability of value `j`.
    pub fn nominal_prob(&self, j: usize) -> f64 {
        let (lo, hi) = self.intervals[j];
        (hi - lo) as f64 / WORDS
    }

    fn value_of(&self, x: u32) -> usize {
        let x = u64::from(x);
        self.intervals
            .iter()
            .position(|&(lo, hi)| lo <= x && x < hi)
            .unwrap_or(0)
    }

    /// `ln(q(x) / p(x))` of word `x`.
    fn log_ratio(&self, x: u32) -> f64 {
        let j = self.value_of(x);
        (self.probs[j] / self.nominal_prob(j)).ln()
    }

    fn sample(&self, rng: &mut RunRng) -> u32 {
        let mut u = rng.uniform_f64() * self.probs.iter().sum::<f64>();
        let mut j = self.probs.len() - 1;
        for (i, &p) in self.probs.iter().enumerate() {
            if u < p {
                j = i;
                break;
            }
            u -= p;
        }
        // the last value with words, should rounding run past the end
        while self.probs[j] <= 0.0 && j > 0 {
            j -= 1;
        }
        let (lo, hi) = self.intervals[j];
        if hi - lo == 1 << 32 {
            return rng.next_u32();
        }
        (lo + u64::from(u32_below(rng.next_u32(), (hi - lo) as u32))) as u32
    }

    /// Cross-entropy update: the weighted frequencies of the elite values,
    /// smoothed with the current probabilities (`alpha` of the new).
    fn update(&self, counts: &[f64], alpha: f64) -> Categorical {
        let total: f64 = counts.iter().sum();
        if total <= 0.0 || !total.is_finite() {
            return self.clone();
        }
        let probs = self
            .probs
            .iter()
            .zip(counts)
            .map(|(&p, &c)| alpha * c / total + (1.0 - alpha) * p)
            .collect();
        Categorical {
            intervals: self.intervals.clone(),
            probs,
        }
    }
}

/// An exponential tilt of a uniform word: `u = x 2^-32` has density
/// proportional to `exp(theta u)` on `[0, 1)` (`theta = 0`: uniform).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tilt {
    pub theta: f64,
}

impl Tilt {
    /// Beyond this `|theta|` the tilt is held (its mean is then within
    /// 1e-9 of an end).
    const THETA_MAX: f64 = 1e9;

    /// `ln(q(x) / p(x))` of word `x`: the probability of its cell
    /// `[u, u + 2^-32)` under the tilt, times 2^32.
    pub fn log_ratio(&self, x: u32) -> f64 {
        let t = self.theta;
        if t.abs() < 1e-12 {
            return 0.0;
        }
        let u = u32_to_uniform_f64(x);
        let d = 1.0 / WORDS;
        let log_cell = if t > 0.0 {
            t * (u - 1.0) + (t * d).exp_m1().ln() - (-(-t).exp_m1()).ln()
        } else {
            t * u + (-(t * d).exp_m1()).ln() - (-t.exp_m1()).ln()
        };
        log_cell + WORDS.ln()
    }

    /// A word drawn from the tilt (three words of `rng`: a 53-bit uniform
    /// through the inverse distribution function).
    pub fn sample(&self, rng: &mut RunRng) -> u32 {
        let t = self.theta;
        let v = (f64::from(rng.next_u32() >> 5) * 67_108_864.0 + f64::from(rng.next_u32() >> 6))
            / 9_007_199_254_740_992.0;
        let u = if t.abs() < 1e-12 {
            v
        } else if t > 0.0 {
            1.0 + ((1.0 - v) * (-t).exp_m1()).ln_1p() / t
        } else {
            (v * t.exp_m1()).ln_1p() / t
        };
        (u * WORDS).floor().clamp(0.0, WORDS - 1.0) as u32
    }

    /// The mean of `u` under tilt `theta`.
    pub fn mean(theta: f64) -> f64 {
        let t = theta.abs();
        let m = if t < 1e-6 {
            0.5 + t / 12.0
        } else {
            1.0 / (-(-t).exp_m1()) - 1.0 / t
        };
        if theta < 0.0 {
            1.0 - m
        } else {
            m
        }
    }

    /// The tilt whose mean is `m` (the cross-entropy solution for an
    /// exponential family: the elite's weighted mean), by bisection.
    pub fn fit(m: f64) -> Tilt {
        let m = m.clamp(1e-9, 1.0 - 1e-9);
        // bisect on asinh(theta), where the mean changes evenly
        let (mut lo, mut hi) = ((-Self::THETA_MAX).asinh(), Self::THETA_MAX.asinh());
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if Self::mean(mid.sinh()) < m {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Tilt {
            theta: (0.5 * (lo + hi)).sinh(),
        }
    }
}

/// A proposal over a fault model's words (module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct Proposal {
    pub count: Categorical,
    pub vehicle: Categorical,
    pub component: Categorical,
    /// Per component, in `Component::ALL` order.
    pub magnitude: [Tilt; 9],
    pub onset: Tilt,
    same_vehicle: bool,
    simultaneous: bool,
}

/// Which of a proposal's distributions a slot's word is drawn from.
enum Dist<'a> {
    Nominal,
    Categorical(&'a Categorical),
    Tilt(Tilt),
}

impl Proposal {
    /// The fault model's own distribution (every ratio 1).
    pub fn nominal(m: &FaultModel) -> Proposal {
        let (lo, hi) = m.per_platoon;
        let counts = (hi - lo + 1) as usize;
        let vehicles = m.vehicles.len();
        let weights = m.weights;
        Proposal {
            count: Categorical::nominal(counts, |x| u32_below(x, counts as u32) as usize),
            vehicle: Categorical::nominal(vehicles, |x| u32_below(x, vehicles as u32) as usize),
            component: Categorical::nominal(9, move |x| {
                weighted_index_of(x, &weights).unwrap_or(0)
            }),
            magnitude: [Tilt { theta: 0.0 }; 9],
            onset: Tilt { theta: 0.0 },
            same_vehicle: m.same_vehicle,
            simultaneous: m.simultaneous,
        }
    }

    /// Its adapted numbers as exact bit patterns: the three categorical
    /// distributions' probabilities, then the nine magnitude tilts and the
    /// onset tilt (what a resumed run reads back, [`Proposal::from_bits`]).
    pub fn to_bits(&self) -> Vec<u64> {
        let cats = [&self.count, &self.vehicle, &self.component];
        cats.iter()
            .flat_map(|c| c.probs.iter().copied())
            .chain(self.magnitude.iter().map(|t| t.theta))
            .chain([self.onset.theta])
            .map(f64::to_bits)
            .collect()
    }

    /// The proposal of `m` whose numbers are `bits` ([`Proposal::to_bits`]);
    /// `None` where their count does not fit `m`.
    pub fn from_bits(m: &FaultModel, bits: &[u64]) -> Option<Proposal> {
        let mut q = Proposal::nominal(m);
        let want = q.count.probs.len() + q.vehicle.probs.len() + q.component.probs.len() + 10;
        if bits.len() != want {
            return None;
        }
        let mut it = bits.iter().map(|&b| f64::from_bits(b));
        for c in [&mut q.count, &mut q.vehicle, &mut q.component] {
            for p in c.probs.iter_mut() {
                *p = it.next()?;
            }
        }
        for t in q.magnitude.iter_mut() {
            t.theta = it.next()?;
        }
        q.onset.theta = it.next()?;
        Some(q)
    }

    fn dist(&self, slot: Slot) -> Dist<'_> {
        match slot {
            Slot::Count => Dist::Categorical(&self.count),
            // a later fault's vehicle (or onset) that the first fault's
            // overrides stays nominal: its word is not used
            Slot::Vehicle(k) if !(self.same_vehicle && k > 0) => Dist::Categorical(&self.vehicle),
            Slot::Component(_) => Dist::Categorical(&self.component),
            Slot::Magnitude(_, c) => Dist::Tilt(self.magnitude[c]),
            Slot::Onset(k) if !(self.simultaneous && k > 0) => Dist::Tilt(self.onset),
            _ => Dist::Nominal,
        }
    }

    /// `ln(q/p)` of one slot's word.
    fn log_ratio(&self, slot: Slot, x: u32) -> f64 {
        match self.dist(slot) {
            Dist::Nominal => 0.0,
            Dist::Categorical(c) => c.log_ratio(x),
            Dist::Tilt(t) => t.log_ratio(x),
        }
    }

    fn sample(&self, slot: Slot, rng: &mut RunRng) -> u32 {
        match self.dist(slot) {
            Dist::Nominal => rng.next_u32(),
            Dist::Categorical(c) => c.sample(rng),
            Dist::Tilt(t) => t.sample(rng),
        }
    }
}

/// One importance-sampled fault scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Drawn {
    pub faults: Vec<Fault>,
    /// The word of each slot, in draw order.
    pub words: Vec<(Slot, u32)>,
    /// The likelihood ratio `p / (lambda p + (1 - lambda) q)` of the words.
    pub weight: f64,
}

/// Draws a fault scenario of `m` from the mixture `lambda p + (1 - lambda)
/// q` of the nominal `p` and the proposal `q`, with `rng`.
pub fn draw(m: &FaultModel, q: &Proposal, lambda: f64, rng: &mut RunRng) -> Drawn {
    let nominal = rng.uniform_f64() < lambda;
    let mut words = Vec::new();
    let faults = faults_from_words(m, |slot| {
        let x = if nominal {
            rng.next_u32()
        } else {
            q.sample(slot, rng)
        };
        words.push((slot, x));
        x
    });
    let log_q_over_p: f64 = words.iter().map(|&(s, x)| q.log_ratio(s, x)).sum();
    Drawn {
        faults,
        weight: 1.0 / (lambda + (1.0 - lambda) * log_q_over_p.exp()),
        words,
    }
}

/// [`draw`] for the runs `ids` of a campaign of seed `seed`, each from its
/// own `IMPORTANCE` stream.
pub fn draw_runs(m: &FaultModel, q: &Proposal, lambda: f64, seed: u64, ids: &[u64]) -> Vec<Drawn> {
    ids.iter()
        .map(|&id| {
            draw(
                m,
                q,
                lambda,
                &mut RunRng::new(seed, id, streams::IMPORTANCE),
            )
        })
        .collect()
}

/// The cross-entropy update of `q` from elite scenarios and their weights:
/// each adapted distribution moves to the elite's weighted frequencies
/// (categorical) or weighted mean (tilt), `alpha` of the way.
pub fn update(q: &Proposal, elite: &[&Drawn], alpha: f64) -> Proposal {
    let mut count = vec![0.0; q.count.probs.len()];
    let mut vehicle = vec![0.0; q.vehicle.probs.len()];
    let mut component = vec![0.0; 9];
    let mut magnitude = [(0.0, 0.0); 9];
    let mut onset = (0.0, 0.0);
    for d in elite {
        let w = d.weight;
        if !w.is_finite() || w <= 0.0 {
            continue;
        }
        for &(slot, x) in &d.words {
            let u = u32_to_uniform_f64(x);
            match (slot, q.dist(slot)) {
                (Slot::Count, Dist::Categorical(c)) => count[c.value_of(x)] += w,
                (Slot::Vehicle(_), Dist::Categorical(c)) => vehicle[c.value_of(x)] += w,
                (Slot::Component(_), Dist::Categorical(c)) => component[c.value_of(x)] += w,
                (Slot::Magnitude(_, c), _) => {
                    magnitude[c].0 += w * u;
                    magnitude[c].1 += w;
                }
                (Slot::Onset(_), Dist::Tilt(_)) => {
                    onset.0 += w * u;
                    onset.1 += w;
                }
                _ => {}
            }
        }
    }
    let tilt = |old: Tilt, (sum, n): (f64, f64)| {
        if n > 0.0 {
            Tilt {
                theta: alpha * Tilt::fit(sum / n).theta + (1.0 - alpha) * old.theta,
            }
        } else {
            old
        }
    };
    Proposal {
        count: q.count.update(&count, alpha),
        vehicle: q.vehicle.update(&vehicle, alpha),
        component: q.component.update(&component, alpha),
        magnitude: std::array::from_fn(|c| tilt(q.magnitude[c], magnitude[c])),
        onset: tilt(q.onset, onset),
        same_vehicle: q.same_vehicle,
        simultaneous: q.simultaneous,
    }
}

/// One adaptation stage: its level (the `rho` quantile of its scores, at
/// least 0), its runs, and how many reached the event (score `<= 0`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stage {
    pub level: f64,
    pub runs: u64,
    pub hits: u64,
}

/// The `q` quantile (lower, type 1) of `xs`, NaN treated as below all.
pub(crate) fn lower_quantile(xs: &[f64], q: f64) -> f64 {
    let mut v: Vec<f64> = xs
        .iter()
        .map(|&x| if x.is_nan() { f64::NEG_INFINITY } else { x })
        .collect();
    v.sort_by(f64::total_cmp);
    let k = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    v[k]
}

/// Adapts a proposal toward the event `score <= 0` (NaN counts as the
/// event): stage `s` draws `stage_runs` scenarios with `rng_of(s, i)`,
/// scores them with `score` (one per scenario, lower is closer to the
/// event; it is told the stage), takes the elite at or below the stage's
/// level and updates; it stops at the first stage whose level is 0 (the event itself is the
/// elite) or after `max_stages`. Returns the final proposal and the stages.
pub fn adapt(
    m: &FaultModel,
    settings: &CeSettings,
    mut rng_of: impl FnMut(u32, u64) -> RunRng,
    mut score: impl FnMut(u32, &[Drawn]) -> crate::Result<Vec<f64>>,
) -> crate::Result<(Proposal, Vec<Stage>)> {
    let mut q = Proposal::nominal(m);
    let mut stages = Vec::new();
    for s in 0..settings.max_stages {
        let drawn: Vec<Drawn> = (0..settings.stage_runs)
            .map(|i| draw(m, &q, settings.lambda, &mut rng_of(s, i)))
            .collect();
        let scores = score(s, &drawn)?;
        let level = lower_quantile(&scores, settings.rho).max(0.0);
        let below = |x: f64| x.is_nan() || x <= level;
        let elite: Vec<&Drawn> = drawn
            .iter()
            .zip(&scores)
            .filter(|(_, &x)| below(x))
            .map(|(d, _)| d)
            .collect();
        stages.push(Stage {
            level,
            runs: settings.stage_runs,
            hits: scores.iter().filter(|&&x| x.is_nan() || x <= 0.0).count() as u64,
        });
        q = update(&q, &elite, settings.alpha);
        if level <= 0.0 || stalled(&stages) {
            break;
        }
    }
    Ok((q, stages))
}

/// Stages after which the adaptation stops when its level has not gone
/// down ([`stalled`]).
pub const STALL_STAGES: usize = 3;

/// Whether the last [`STALL_STAGES`] stages' levels did not go below the
/// level before them: the score has no slope the elite can follow (ties
/// at the level, e.g. a margin every run keeps from its start), and more
/// stages would only spend runs.
pub fn stalled(stages: &[Stage]) -> bool {
    stages.len() > STALL_STAGES
        && stages[stages.len() - STALL_STAGES..]
            .iter()
            .all(|s| s.level >= stages[stages.len() - STALL_STAGES - 1].level)
}

/// Why the adaptation did not reach the event (`None`: its last level is
/// 0), for the result's warnings.
pub fn adaptation_warning(stages: &[Stage]) -> Option<String> {
    let last = stages.last()?;
    (last.level > 0.0).then(|| {
        format!(
            "the adaptation stopped after {} stages at level {} above 0{}: the proposal may \
             miss the ways to fail, and the estimates (with their intervals) are then too low",
            stages.len(),
            last.level,
            if stalled(stages) {
                format!(
                    " (the level did not go down in the last {STALL_STAGES} stages: the score \
                     has no slope toward the event, e.g. a margin every run keeps from its start)"
                )
            } else {
                " (max_stages reached)".to_string()
            }
        )
    })
}

/// An importance-sampling estimate of a probability from the weighted
/// indicators of its runs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Estimate {
    pub estimate: f64,
    pub std_error: f64,
    /// The 95 % normal interval, clipped at 0.
    pub ci_low: f64,
    pub ci_high: f64,
    /// `std_error / estimate` (NaN for an estimate of 0).
    pub relative_error: f64,
    /// Runs that reached the event.
    pub hits: u64,
    /// The effective sample size of the hits' weights, `(sum w)^2 / sum w^2`.
    pub ess: f64,
    pub runs: u64,
}

/// Running sums of weighted indicators `y = hit w` (or of a paired
/// difference of two, `y` in `{-w, 0, w}`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sums {
    n: u64,
    hits: u64,
    s1: f64,
    s2: f64,
    /// Sums of `|y|` and `y^2` over the hits (their effective sample size).
    w1: f64,
    w2: f64,
}

impl Sums {
    /// Adds a run: `y` its weighted value, `hit` whether it counts as one.
    pub fn push(&mut self, y: f64, hit: bool) {
        self.n += 1;
        self.s1 += y;
        self.s2 += y * y;
        if hit {
            self.hits += 1;
            self.w1 += y.abs();
            self.w2 += y * y;
        }
    }

    /// The mean of `y`, its standard error, the 95 % normal interval
    /// (its lower end at least `floor`), and the hits' effective sample size.
    pub fn estimate(&self, floor: f64) -> Estimate {
        let nf = self.n as f64;
        let mean = if self.n > 0 { self.s1 / nf } else { f64::NAN };
        let var = if self.n > 1 {
            ((self.s2 - nf * mean * mean) / (nf - 1.0)).max(0.0)
        } else {
            f64::NAN
        };
        let se = (var / nf).sqrt();
        Estimate {
            estimate: mean,
            std_error: se,
            ci_low: (mean - 1.96 * se).max(floor),
            ci_high: mean + 1.96 * se,
            relative_error: if mean > 0.0 { se / mean } else { f64::NAN },
            hits: self.hits,
            ess: if self.w2 > 0.0 {
                self.w1 * self.w1 / self.w2
            } else {
                0.0
            },
            runs: self.n,
        }
    }
}

/// The estimate of `P(event)` from runs' `(hit, weight)`: the mean of
/// `hit w`, its standard error and normal interval.
pub fn estimate(runs: impl Iterator<Item = (bool, f64)>) -> Estimate {
    let mut sums = Sums::default();
    for (hit, w) in runs {
        sums.push(if hit { w } else { 0.0 }, hit);
    }
    sums.estimate(0.0)
}

/// Below this many hits, or this effective sample size, an estimate is
/// not to be trusted: its standard error is itself too uncertain.
pub const MIN_HITS: u64 = 30;

/// Why an estimate is not to be trusted (`None`: it is), with `target` the
/// relative error asked for.
pub fn distrust(e: &Estimate, target: f64) -> Option<String> {
    if e.hits == 0 {
        Some(format!(
            "no run of {} reached the event: the estimate 0 says only that the event is rare \
             under the adapted proposal; raise max_runs or check the event can happen",
            e.runs
        ))
    } else if e.hits < MIN_HITS || e.ess < MIN_HITS as f64 {
        Some(format!(
            "{} hits with an effective sample size of {:.1} (fewer than {MIN_HITS}): a few \
             heavy weights carry the estimate, its standard error is unreliable",
            e.hits, e.ess
        ))
    } else if e.relative_error > target || e.relative_error.is_nan() {
        Some(format!(
            "relative error {:.3} above the target {target} (max_runs reached)",
            e.relative_error
        ))
    } else {
        None
    }
}

/// The score of a row toward `event` (at or below 0: the event; NaN
/// counts as it): the event's severity margin, and for `failed` the
/// smallest of the three margins, each over its scale (the vehicle's
/// length, the lane's room `(lane_width - width)/2`, `min_progress`).
/// A diverged row is never the event.
pub fn score(event: RareEvent, row: &RunMetrics, g: &Geometry, c: &MissionCriteria) -> f64 {
    if row.outcome == Outcome::Diverged {
        return f64::INFINITY;
    }
    let m = &row.margins;
    match event {
        RareEvent::Collision => m.collision_m,
        RareEvent::LaneDeparture => m.lane_m,
        RareEvent::Failed => {
            if m.progress.is_nan() {
                return f64::NAN;
            }
            let room = 0.5 * (g.lane_width - g.width);
            (m.collision_m / g.length)
                .min(m.lane_m / room)
                .min(m.progress / c.min_progress.max(1e-9))
        }
    }
}

/// Whether a row is the event.
pub fn hit(event: RareEvent, row: &RunMetrics) -> bool {
    match event {
        RareEvent::Collision => row.collision,
        RareEvent::LaneDeparture => row.lane_departure,
        RareEvent::Failed => row.outcome == Outcome::Failed,
    }
}

/// One point of an estimate's convergence: after `simulations` runs (the
/// adaptation's included).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ConvergencePoint {
    pub simulations: u64,
    pub estimate: f64,
    pub ci_low: f64,
    pub ci_high: f64,
}

/// A policy's estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyRare {
    pub policy: Policy,
    pub estimate: Estimate,
    /// Why not to trust it (`None`: trusted).
    pub warning: Option<String>,
    pub convergence: Vec<ConvergencePoint>,
    /// Final-stage runs of this policy that diverged (never the event).
    pub diverged: u64,
}

/// The paired difference of two policies' probabilities on common draws.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairedRare {
    pub a: Policy,
    pub b: Policy,
    /// `P_a - P_b` with its standard error and interval (`hits`: runs
    /// where exactly one of the two reached the event).
    pub difference: Estimate,
}

/// What a rare-failure campaign found.
#[derive(Debug, Clone)]
pub struct RareResult {
    pub event: RareEvent,
    /// The relative error asked for.
    pub target: f64,
    pub stages: Vec<Stage>,
    /// Why the adaptation did not reach the event ([`adaptation_warning`]).
    pub adaptation_warning: Option<String>,
    pub proposal: Proposal,
    pub policies: Vec<PolicyRare>,
    pub paired: Vec<PairedRare>,
    /// Runs simulated, the adaptation's included (each run is one lane
    /// per policy and its fault-free twin).
    pub simulations: u64,
    /// The final stage's runs.
    pub final_runs: u64,
    /// The shard `(k, n)` this process ran (`None`: the whole campaign, or
    /// a merge of its shards).
    pub shard: Option<(u64, u64)>,
    /// The final runs it ran: `0..final_runs`, or a shard's slice of
    /// `0..max_runs`.
    pub final_range: std::ops::Range<u64>,
    /// How many processes ran the adaptation: 1, or a merge's shard count
    /// (each shard repeats it; `simulations` counts it once, as the
    /// estimator's cost).
    pub adaptations: u64,
    /// The backend's kind (`cpu`, `gpu`) and adapter; of a merge, `gpu`
    /// only if every shard's was, and each adapter once, joined by ` | `.
    pub backend_kind: String,
    pub adapter: String,
    pub seconds: f64,
}

impl RareResult {
    /// What its final runs are, in words: "" for a whole campaign; a
    /// shard's slice, or the number of shards merged.
    pub fn scope(&self) -> String {
        match (self.shard, self.adaptations) {
            (Some((k, n)), _) => format!(
                " of shard {k}/{n} (final runs {}..{}; campaign merge of the {n} shards gives the campaign's estimate)",
                self.final_range.start, self.final_range.end
            ),
            (None, a) if a > 1 => format!(
                " merged from {a} shards (each repeated the adaptation: {} simulations spent)",
                self.simulations_spent()
            ),
            _ => String::new(),
        }
    }

    /// The runs simulated by all processes together: `simulations`, plus
    /// the adaptation again for every shard after the first.
    pub fn simulations_spent(&self) -> u64 {
        let adaptation: u64 = self.stages.iter().map(|s| s.runs).sum();
        self.simulations + adaptation * self.adaptations.saturating_sub(1)
    }
}

/// The id of run `i` of adaptation stage `s` (its noise and spread streams,
/// and its proposal words): apart from the final stage's `0, 1, ...`.
fn stage_run_id(s: u32, i: u64) -> u64 {
    ((u64::from(s) + 1) << 40) | i
}

/// The smaller of two scores, NaN (the event) below every number.
fn lower(a: f64, b: f64) -> f64 {
    if b.is_nan() || b < a {
        b
    } else {
        a
    }
}

/// Where a `[rare]` run keeps its adaptation: in its staging folder for a
/// resume, then in its output (a replay redraws a final run from it, a
/// merge compares the shards').
pub const ADAPTED_FILE: &str = "rare_adapted.json";

/// The adaptation `q`, `stages` as exact bit patterns (the content of
/// [`ADAPTED_FILE`]).
pub fn adapted_json(q: &Proposal, stages: &[Stage]) -> serde_json::Value {
    serde_json::json!({
        "proposal_bits": q.to_bits(),
        "stages": stages.iter().map(|s| serde_json::json!({
            "level_bits": s.level.to_bits(), "runs": s.runs, "hits": s.hits,
        })).collect::<Vec<_>>(),
    })
}

/// The adaptation of `m` that [`adapted_json`] wrote, or `None` where `v`
/// is not one.
pub fn adapted_from_json(m: &FaultModel, v: &serde_json::Value) -> Option<(Proposal, Vec<Stage>)> {
    let bits: Vec<u64> = v["proposal_bits"]
        .as_array()?
        .iter()
        .map(|b| b.as_u64())
        .collect::<Option<_>>()?;
    let q = Proposal::from_bits(m, &bits)?;
    let stages = v["stages"]
        .as_array()?
        .iter()
        .map(|s| {
            Some(Stage {
                level: f64::from_bits(s["level_bits"].as_u64()?),
                runs: s["runs"].as_u64()?,
                hits: s["hits"].as_u64()?,
            })
        })
        .collect::<Option<Vec<_>>>()?;
    Some((q, stages))
}

/// Where a `[rare]` campaign keeps what an interrupted process leaves to
/// the next (`jobs` keeps it in the output's staging folder): the
/// adaptation once it is complete, and each complete chunk of the final
/// stage. A resumed run reads them back instead of computing them, so it
/// gives the rows and the estimate of an uninterrupted one.
pub trait RareStore {
    /// The adaptation an earlier process completed (its proposal of `m`
    /// and its stages), if it kept one.
    fn adapted(&mut self, m: &FaultModel) -> crate::Result<Option<(Proposal, Vec<Stage>)>>;
    /// Keeps the completed adaptation.
    fn keep_adapted(&mut self, q: &Proposal, stages: &[Stage]) -> crate::Result<()>;
    /// The rows of the final stage's chunk of runs `start..start + n` (run
    /// by run, one per policy in the campaign's order) that an earlier
    /// process completed, if it kept them.
    fn chunk(&mut self, start: u64, n: u64) -> crate::Result<Option<Vec<RareRow>>>;
    /// Keeps a computed chunk's rows, each with its run's faults, before
    /// the next chunk starts.
    fn keep_chunk(&mut self, start: u64, rows: &[(RareRow, &[Fault])]) -> crate::Result<()>;
    /// What an interruption's message says about what was kept.
    fn interrupted(&self) -> String;
}

/// A [`RareStore`] that keeps nothing (a run in memory).
pub struct NoStore;

impl RareStore for NoStore {
    fn adapted(&mut self, _: &FaultModel) -> crate::Result<Option<(Proposal, Vec<Stage>)>> {
        Ok(None)
    }
    fn keep_adapted(&mut self, _: &Proposal, _: &[Stage]) -> crate::Result<()> {
        Ok(())
    }
    fn chunk(&mut self, _: u64, _: u64) -> crate::Result<Option<Vec<RareRow>>> {
        Ok(None)
    }
    fn keep_chunk(&mut self, _: u64, _: &[(RareRow, &[Fault])]) -> crate::Result<()> {
        Ok(())
    }
    fn interrupted(&self) -> String {
        "interrupted: nothing was kept".into()
    }
}

/// Simulates the scenarios `drawn` as the runs `ids` of `spec` (each run's
/// plant drawn as run `id`'s, its faults those drawn) on `backend`: per
/// run, one row per policy of the campaign, against the run's own
/// fault-free twin.
pub(crate) fn simulate_drawn(
    spec: &CampaignSpec,
    backend: &dyn Backend,
    drawn: &[Drawn],
    ids: &[u64],
) -> crate::Result<Vec<Vec<RunMetrics>>> {
    let cfg = batch_config(spec);
    let geometry = spec.params.geometry();
    let draws: Vec<RunDraw> = drawn
        .iter()
        .zip(ids)
        .map(|(d, &id)| RunDraw {
            run: id,
            plant: draw_plant(spec, id),
            faults: d.faults.clone(),
        })
        .collect();
    let lanes = Lane::of_runs(&draws, &spec.policies);
    let metrics = backend.run_lanes(&cfg, &lanes)?;
    let per_run = spec.policies.len() + 1;
    Ok(draws
        .iter()
        .enumerate()
        .map(|(k, d)| {
            let lane = &metrics[k * per_run..(k + 1) * per_run];
            spec.policies
                .iter()
                .enumerate()
                .map(|(i, &p)| run_metrics(d, p, &lane[i + 1], &lane[0], &spec.criteria, &geometry))
                .collect()
        })
        .collect())
}

/// The final stage's figures as its rows come in, run by run in run order:
/// each policy's weighted sums, its diverged runs, the paired sums of every
/// two policies, and each policy's convergence points. [`run_rare`] and the
/// merge of a sharded run ([`reduce_rows`]) both reduce through it, so the
/// merged shards give the unsharded run's estimates bit for bit.
#[derive(Debug, Clone)]
pub struct Reduction {
    np: usize,
    sums: Vec<Sums>,
    diverged: Vec<u64>,
    pair_sums: Vec<Sums>,
    convergence: Vec<Vec<ConvergencePoint>>,
}

impl Reduction {
    /// An empty reduction of `np` policies.
    pub fn new(np: usize) -> Reduction {
        Reduction {
            np,
            sums: vec![Sums::default(); np],
            diverged: vec![0; np],
            pair_sums: vec![Sums::default(); np * np],
            convergence: vec![Vec::new(); np],
        }
    }

    /// Adds one run's rows, one per policy in the campaign's order.
    pub fn push_run(&mut self, r: &[RareRow]) {
        let np = self.np;
        debug_assert_eq!(r.len(), np);
        for (k, x) in r.iter().enumerate() {
            self.sums[k].push(if x.hit { x.weight } else { 0.0 }, x.hit);
            self.diverged[k] += (x.outcome == Outcome::Diverged) as u64;
            for (j, o) in r.iter().enumerate().skip(k + 1) {
                let y = (f64::from(u8::from(x.hit)) - f64::from(u8::from(o.hit))) * x.weight;
                self.pair_sums[k * np + j].push(y, x.hit != o.hit);
            }
        }
    }

    /// Records each policy's estimate after `simulations` runs; returns
    /// whether every one met `target` (at least [`MIN_HITS`] hits and a
    /// relative error at most `target`).
    pub fn point(&mut self, simulations: u64, target: f64) -> bool {
        let mut all_met = true;
        for (k, s) in self.sums.iter().enumerate() {
            let e = s.estimate(0.0);
            self.convergence[k].push(ConvergencePoint {
                simulations,
                estimate: e.estimate,
                ci_low: e.ci_low,
                ci_high: e.ci_high,
            });
            all_met &= e.hits >= MIN_HITS && e.relative_error <= target;
        }
        all_met
    }

    /// Each policy's estimate and the paired differences, for `policies`
    /// (the campaign's, in its order) and the relative error `target`.
    pub fn finish(
        mut self,
        policies: &[Policy],
        target: f64,
    ) -> (Vec<PolicyRare>, Vec<PairedRare>) {
        let np = self.np;
        let per_policy = policies
            .iter()
            .enumerate()
            .map(|(k, &policy)| {
                let estimate = self.sums[k].estimate(0.0);
                PolicyRare {
                    policy,
                    warning: distrust(&estimate, target),
                    estimate,
                    convergence: std::mem::take(&mut self.convergence[k]),
                    diverged: self.diverged[k],
                }
            })
            .collect();
        let mut paired = Vec::new();
        for a in 0..np {
            for b in a + 1..np {
                paired.push(PairedRare {
                    a: policies[a],
                    b: policies[b],
                    difference: self.pair_sums[a * np + b].estimate(f64::NEG_INFINITY),
                });
            }
        }
        (per_policy, paired)
    }
}

/// The final stage of `spec`'s `[rare]` campaign reduced from `rows`: every
/// final run `0..max_runs` in run order, one row per policy (a sharded
/// run's shards concatenated), with the convergence points at the chunk
/// ends an unsharded run records. `stages` and `proposal` are the shards'
/// common adaptation; `shards` the number of processes that each ran it,
/// on the backend of kind and adapter `backend`. The result is that of an
/// unsharded run whose early stop did not fire.
pub fn reduce_rows(
    spec: &CampaignSpec,
    stages: Vec<Stage>,
    proposal: Proposal,
    rows: &[RareRow],
    shards: u64,
    (backend_kind, adapter): (String, String),
    seconds: f64,
) -> crate::Result<RareResult> {
    let Some(rare) = spec.rare.as_ref() else {
        return Err(crate::Error::usage("not a [rare] campaign".to_string()));
    };
    let np = spec.policies.len();
    if rows.len() as u64 != rare.max_runs * np as u64 {
        return Err(crate::Error::usage(format!(
            "{} rows of a [rare] campaign of {} runs x {np} policies",
            rows.len(),
            rare.max_runs
        )));
    }
    let adaptation: u64 = stages.iter().map(|s| s.runs).sum();
    let mut red = Reduction::new(np);
    let mut done = 0u64;
    for chunk in rows.chunks(rare.chunk_runs() as usize * np) {
        for r in chunk.chunks(np) {
            red.push_run(r);
        }
        done += (chunk.len() / np) as u64;
        red.point(adaptation + done, rare.relative_error);
    }
    let (policies, paired) = red.finish(&spec.policies, rare.relative_error);
    Ok(RareResult {
        event: rare.event,
        target: rare.relative_error,
        adaptation_warning: adaptation_warning(&stages),
        stages,
        proposal,
        policies,
        paired,
        simulations: adaptation + done,
        final_runs: done,
        shard: None,
        final_range: 0..done,
        adaptations: shards,
        backend_kind,
        adapter,
        seconds,
    })
}

/// Runs a `[rare]` campaign on `backend`: the cross-entropy adaptation
/// toward the event of its `policy` (or of any of its policies), then the
/// final stage in chunks of `stage_runs` until every policy's relative
/// error is at most the target (with at least [`MIN_HITS`] hits) or
/// `max_runs` ran. `store` keeps the adaptation and each chunk's rows (with
/// its runs' faults), and gives back what an earlier process kept;
/// `progress` hears the final stage's runs done of `max_runs` and how many
/// of them were read back; `cancel` stops it between stages and chunks
/// ([`crate::Error::Interrupted`]).
pub fn run_rare(
    spec: &CampaignSpec,
    backend: &dyn Backend,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(u64, u64, u64),
    store: &mut dyn RareStore,
) -> crate::Result<RareResult> {
    run_rare_shard(spec, None, backend, cancel, progress, store)
}

/// [`run_rare`] as shard `shard = (k, n)` of the campaign (`None`: all of
/// it): the same adaptation, then the shard's slice of the final stage's
/// `max_runs` runs ([`super::runner::shard_range`]), all of them (an early
/// stop would depend on the other shards' runs); `progress` hears the
/// slice's runs. `campaign merge` of the `n` shards ([`reduce_rows`]) gives
/// the estimates of an unsharded run that ran all `max_runs`.
pub fn run_rare_shard(
    spec: &CampaignSpec,
    shard: Option<(u64, u64)>,
    backend: &dyn Backend,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(u64, u64, u64),
    store: &mut dyn RareStore,
) -> crate::Result<RareResult> {
    let t0 = std::time::Instant::now();
    let (Some(rare), Some(m)) = (spec.rare.as_ref(), spec.faults.as_ref()) else {
        return Err(crate::Error::usage(
            "a rare-failure campaign needs [rare] and [faults]".to_string(),
        ));
    };
    let geometry = spec.params.geometry();
    let interrupted = |store: &dyn RareStore| crate::Error::Interrupted(store.interrupted());
    let simulate = |drawn: &[Drawn], ids: &[u64]| simulate_drawn(spec, backend, drawn, ids);
    let kept = store.adapted(m)?;
    let (proposal, stages) = match kept {
        Some(k) => k,
        None => {
            let mut stopped = false;
            let adapted = adapt(
                m,
                &rare.ce,
                |s, i| RunRng::new(spec.seed, stage_run_id(s, i), streams::IMPORTANCE),
                |s, drawn| {
                    if cancel.load(Ordering::Relaxed) {
                        stopped = true;
                        return Err(crate::Error::Interrupted(String::new()));
                    }
                    let ids: Vec<u64> = (0..drawn.len() as u64)
                        .map(|i| stage_run_id(s, i))
                        .collect();
                    let rows = simulate(drawn, &ids)?;
                    let of = |x: &RunMetrics| score(rare.event, x, &geometry, &spec.criteria);
                    Ok(rows
                        .iter()
                        .map(|r| match rare.adapt_for {
                            Some(k) => of(&r[k]),
                            None => r.iter().map(of).fold(f64::INFINITY, lower),
                        })
                        .collect())
                },
            );
            if stopped {
                return Err(interrupted(store));
            }
            let (q, stages) = adapted?;
            store.keep_adapted(&q, &stages)?;
            (q, stages)
        }
    };
    let mut simulations: u64 = stages.iter().map(|s| s.runs).sum();
    let np = spec.policies.len();
    let mut red = Reduction::new(np);
    // a shard runs its slice of all max_runs final runs: the early stop
    // would depend on the other shards' runs
    let range = super::runner::shard_range(rare.max_runs, shard);
    let (mut done, mut resumed) = (range.start, 0u64);
    let chunk = rare.chunk_runs();
    while done < range.end {
        if cancel.load(Ordering::Relaxed) {
            return Err(interrupted(store));
        }
        let n = chunk.min(range.end - done);
        let rows: Vec<RareRow> = match store.chunk(done, n)? {
            Some(rows) => {
                resumed += n;
                rows
            }
            None => {
                let ids: Vec<u64> = (done..done + n).collect();
                let drawn = draw_runs(m, &proposal, rare.ce.lambda, spec.seed, &ids);
                let metrics = simulate(&drawn, &ids)?;
                let mut kept = Vec::with_capacity(metrics.len() * np);
                for ((d, &id), r) in drawn.iter().zip(&ids).zip(&metrics) {
                    for x in r {
                        let row = RareRow {
                            run: id,
                            policy: x.policy,
                            hit: hit(rare.event, x),
                            weight: d.weight,
                            outcome: x.outcome,
                            margins: x.margins,
                        };
                        kept.push((row, d.faults.as_slice()));
                    }
                }
                store.keep_chunk(done, &kept)?;
                kept.into_iter().map(|(r, _)| r).collect()
            }
        };
        if rows.len() as u64 != n * np as u64 {
            return Err(crate::Error::Other(format!(
                "a [rare] chunk of {n} runs has {} rows, not {}",
                rows.len(),
                n * np as u64
            )));
        }
        simulations += n;
        done += n;
        // run by run, its rows in the campaign's policy order
        for r in rows.chunks(np) {
            red.push_run(r);
        }
        let all_met = red.point(simulations, rare.relative_error);
        progress(done - range.start, range.end - range.start, resumed);
        if all_met && shard.is_none() {
            break;
        }
    }
    let (policies, paired) = red.finish(&spec.policies, rare.relative_error);
    Ok(RareResult {
        event: rare.event,
        target: rare.relative_error,
        adaptation_warning: adaptation_warning(&stages),
        stages,
        proposal,
        policies,
        paired,
        simulations,
        final_runs: done - range.start,
        shard,
        final_range: range.start..done,
        adaptations: 1,
        backend_kind: backend.kind().to_string(),
        adapter: backend.adapter(),
        seconds: t0.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::faults::Component;

    #[test]
    fn categorical_intervals_are_the_nominal_mappings() {
        // five values of u32_below: every word maps into its own interval
        let c = Categorical::nominal(5, |x| u32_below(x, 5) as usize);
        let mut rng = RunRng::new(1, 0, 0);
        for _ in 0..10_000 {
            let x = rng.next_u32();
            assert_eq!(c.value_of(x), u32_below(x, 5) as usize);
        }
        let total: u64 = c.intervals.iter().map(|(lo, hi)| hi - lo).sum();
        assert_eq!(total, 1 << 32);
        // weights with a zero: no word for it
        let w = [1.0, 0.0, 3.0];
        let c = Categorical::nominal(3, |x| weighted_index_of(x, &w).unwrap());
        assert_eq!(c.nominal_prob(1), 0.0);
        assert!((c.nominal_prob(2) - 0.75).abs() < 1e-9);
    }

    #[test]
    fn a_tilt_is_a_distribution_over_words_and_fits_its_mean() {
        for theta in [-5e6, -30.0, -1.0, 0.0, 0.3, 7.0, 2e4, 8e8] {
            let t = Tilt { theta };
            // the fitted tilt of its own mean is itself
            let back = Tilt::fit(Tilt::mean(theta)).theta;
            assert!(
                (back - theta).abs() <= 1e-6 * theta.abs().max(1.0),
                "{theta}: {back}"
            );
            // sampled words: their mean matches, and E_q[p/q] = 1
            let mut rng = RunRng::new(2, 0, 0);
            let n = 20_000;
            let (mut mean, mut ratio) = (0.0, 0.0);
            for _ in 0..n {
                let x = t.sample(&mut rng);
                mean += u32_to_uniform_f64(x);
                ratio += (-t.log_ratio(x)).exp();
            }
            let (mean, ratio) = (mean / n as f64, ratio / n as f64);
            let sd = (1.0 / 12.0f64).sqrt() / (n as f64).sqrt();
            assert!(
                (mean - Tilt::mean(theta)).abs() < 5.0 * sd,
                "{theta}: mean {mean}"
            );
            // p/q is unbounded where q is small: only a loose check for
            // strong tilts, whose ratios are heavy-tailed
            if theta.abs() <= 7.0 {
                assert!((ratio - 1.0).abs() < 0.05, "{theta}: E[p/q] {ratio}");
            }
        }
    }

    /// A fault model of one fault on one of four vehicles, any of the nine
    /// components (equal weights), magnitudes in [0, 1].
    fn model() -> FaultModel {
        FaultModel {
            per_platoon: (1, 1),
            vehicles: vec![0, 1, 2, 3],
            wheels: vec![0, 1, 2, 3],
            onset_s: (0.0, 10.0),
            distinct_wheels: true,
            same_vehicle: false,
            simultaneous: false,
            weights: [1.0; 9],
            magnitude: [(0.0, 1.0); 9],
            profiles: super::super::spec::ProfileModel {
                weights: [1.0, 0.0, 0.0],
                incipient_ramp_s: (1.0, 1.0),
                intermittent_period_s: (1.0, 1.0),
                intermittent_duty: (0.5, 0.5),
            },
            sensor_modes: [1.0, 1.0, 1.0],
        }
    }

    /// The event: a `U_m` fault on vehicle 2 whose magnitude word is at
    /// least `k`; its exact probability under the nominal draws.
    fn known_event(m: &FaultModel, tail: f64) -> (u32, f64) {
        let q = Proposal::nominal(m);
        let k = ((1.0 - tail) * WORDS) as u64;
        let p = q.component.nominal_prob(0) * q.vehicle.nominal_prob(1) * ((1u64 << 32) - k) as f64
            / WORDS;
        (k as u32, p)
    }

    fn known_score(d: &Drawn, k: u32) -> f64 {
        d.faults
            .iter()
            .zip(
                d.words
                    .iter()
                    .filter(|(s, _)| matches!(s, Slot::Magnitude(..))),
            )
            .map(|(f, &(_, x))| {
                let rest = (1.0 - u32_to_uniform_f64(x)) - (1.0 - u32_to_uniform_f64(k));
                if f.component == Component::ALL[0] && f.vehicle == 1 {
                    rest
                } else {
                    // a wrong component or vehicle: farther than any right one
                    1.0 + rest
                }
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// The known-answer case: over 50 seeds, estimates of an event at 1e-4
    /// and at 1e-6 are unbiased within their standard errors and the 95 %
    /// intervals cover the truth in at least 90 % of the seeds.
    #[test]
    fn known_answer_estimates_are_unbiased_and_cover() {
        let m = model();
        for target in [1e-4, 1e-6] {
            let (k, truth) = known_event(&m, target * 36.0);
            assert!((truth / target - 1.0).abs() < 0.01, "{truth}");
            let settings = CeSettings::default();
            let (mut covered, mut z_sum, mut sims, mut re) = (0, 0.0, 0u64, 0.0);
            let seeds = 50;
            for seed in 0..seeds {
                let (q, stages) = adapt(
                    &m,
                    &settings,
                    |s, i| RunRng::new(seed, (u64::from(s) << 40) | i, 100),
                    |_, ds| Ok(ds.iter().map(|d| known_score(d, k)).collect()),
                )
                .unwrap();
                let n = 2000u64;
                let e = estimate((0..n).map(|i| {
                    let d = draw(&m, &q, settings.lambda, &mut RunRng::new(seed, i, 101));
                    (known_score(&d, k) <= 0.0, d.weight)
                }));
                sims += stages.iter().map(|s| s.runs).sum::<u64>() + n;
                covered += (e.ci_low <= truth && truth <= e.ci_high) as u32;
                z_sum += (e.estimate - truth) / e.std_error;
                re += e.relative_error;
                assert!(e.relative_error < 0.2, "{target} seed {seed}: {e:?}");
            }
            let z_mean = z_sum / seeds as f64;
            eprintln!(
                "p = {truth:.3e}: {covered}/{seeds} intervals cover, mean z {z_mean:.3}, \
                 {} simulations per estimate, mean relative error {:.3}",
                sims / seeds,
                re / seeds as f64
            );
            assert!(covered >= 45, "{target}: {covered} of {seeds} cover");
            // the mean of 50 standardised errors: within 3 of its standard
            // error 1/sqrt(50) when unbiased
            assert!(
                z_mean.abs() < 3.0 / (seeds as f64).sqrt(),
                "{target}: {z_mean}"
            );
        }
    }

    /// A score every scenario ties on (no slope toward the event): the
    /// adaptation stops after the stall stages, not `max_stages`, and says
    /// why; a score with a slope is not taken for a stall.
    #[test]
    fn a_score_without_slope_stops_the_adaptation_and_says_so() {
        let m = model();
        let settings = CeSettings {
            stage_runs: 100,
            max_stages: 10,
            ..CeSettings::default()
        };
        let rng = |s: u32, i: u64| RunRng::new(5, (u64::from(s) << 40) | i, 102);
        let (_, stages) = adapt(&m, &settings, rng, |_, ds| Ok(vec![1.6; ds.len()])).unwrap();
        assert_eq!(stages.len(), STALL_STAGES + 1, "{stages:?}");
        let w = adaptation_warning(&stages).expect("a warning");
        assert!(w.contains("no slope"), "{w}");
        let (k, _) = known_event(&m, 1e-4 * 36.0);
        let (_, stages) = adapt(&m, &settings, rng, |_, ds| {
            Ok(ds.iter().map(|d| known_score(d, k)).collect())
        })
        .unwrap();
        assert_eq!(stages.last().unwrap().level, 0.0, "{stages:?}");
        assert_eq!(adaptation_warning(&stages), None);
    }

    /// A kept adaptation reads back to the same proposal, bit for bit: the
    /// same words and weights for every draw.
    #[test]
    fn a_proposal_reads_back_from_its_bits() {
        let m = model();
        let (k, _) = known_event(&m, 1e-4 * 36.0);
        let settings = CeSettings {
            stage_runs: 200,
            ..CeSettings::default()
        };
        let (q, _) = adapt(
            &m,
            &settings,
            |s, i| RunRng::new(9, (u64::from(s) << 40) | i, 103),
            |_, ds| Ok(ds.iter().map(|d| known_score(d, k)).collect()),
        )
        .unwrap();
        assert_ne!(q, Proposal::nominal(&m), "the adaptation moved it");
        let back = Proposal::from_bits(&m, &q.to_bits()).unwrap();
        assert_eq!(back, q);
        for i in 0..100 {
            let a = draw(&m, &q, 0.1, &mut RunRng::new(4, i, 7));
            let b = draw(&m, &back, 0.1, &mut RunRng::new(4, i, 7));
            assert_eq!((a.words, a.weight.to_bits()), (b.words, b.weight.to_bits()));
        }
        let bits = q.to_bits();
        assert!(Proposal::from_bits(&m, &bits[1..]).is_none());
        assert!(Proposal::from_bits(&m, &[bits.clone(), vec![0]].concat()).is_none());
    }

    #[test]
    fn the_nominal_proposal_draws_the_campaigns_faults_with_weight_one() {
        let m = model();
        let q = Proposal::nominal(&m);
        for i in 0..200 {
            // lambda 0: every word from the proposal, which is the nominal
            let d = draw(&m, &q, 0.0, &mut RunRng::new(3, i, 7));
            assert!((d.weight - 1.0).abs() < 1e-12, "{}", d.weight);
            let words: Vec<u32> = d.words.iter().map(|w| w.1).collect();
            let mut it = words.iter();
            assert_eq!(faults_from_words(&m, |_| *it.next().unwrap()), d.faults);
        }
    }
}
