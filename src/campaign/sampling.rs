//! The random draws of run `r`: manufacturing spread and faults, from the
//! run's own Philox streams keyed by (campaign seed, `r`). Every draw consumes
//! a fixed number of words whatever its value, so a run's draws do not depend
//! on the backend, the batch, the thread count or the shard.

use super::spec::{CampaignSpec, FaultModel};
use crate::engine::RunDraw;
use crate::faults::{Component, Fault, Profile, SensorMode};
use crate::model::MotorParams;
use crate::rng::{streams, u32_below, u32_to_uniform_f64, weighted_index_of, RunRng};

/// `1 + s z` with `z` standard normal truncated to `[-3, 3]` (two words).
fn spread_factor(rng: &mut RunRng, s: f64) -> f64 {
    1.0 + s * rng.normal_f64().clamp(-3.0, 3.0)
}

/// Draws run `run` of `spec`.
pub fn draw_run(spec: &CampaignSpec, run: u64) -> RunDraw {
    let faults = match &spec.faults {
        Some(m) => draw_faults(m, spec.seed, run),
        None => Vec::new(),
    };
    RunDraw {
        run,
        plant: draw_plant(spec, run),
        faults,
    }
}

/// The actual drive parameters of run `run` of `spec` (its manufacturing
/// spread), per vehicle and wheel.
pub fn draw_plant(spec: &CampaignSpec, run: u64) -> Vec<[MotorParams; 4]> {
    let n = spec.params.platoon.vehicles;
    let nominal = spec.params.vehicle.motor;
    let sp = spec.spread;
    let mut rng = RunRng::new(spec.seed, run, streams::PARAMETERS);
    (0..n)
        .map(|_| {
            std::array::from_fn(|_| MotorParams {
                r_m: nominal.r_m * spread_factor(&mut rng, sp.r_m),
                l_m: nominal.l_m * spread_factor(&mut rng, sp.l_m),
                k: nominal.k * spread_factor(&mut rng, sp.k),
                r_a: nominal.r_a * spread_factor(&mut rng, sp.r_a),
                j_a: nominal.j_a * spread_factor(&mut rng, sp.j_a),
            })
        })
        .collect()
}

fn draw_faults(m: &FaultModel, seed: u64, run: u64) -> Vec<Fault> {
    let mut rng = RunRng::new(seed, run, streams::FAULTS);
    faults_from_words(m, |_| rng.next_u32())
}

/// Which draw of a fault scenario a word is for: the fault count, then for
/// each fault `k` (0-based) its draws in this order, one word each (the
/// nominal campaign takes them in turn from the run's `FAULTS` stream; an
/// importance-sampling proposal, `campaign::rare`, chooses them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slot {
    Count,
    Vehicle(usize),
    Wheel(usize),
    Component(usize),
    /// The magnitude of fault `k`, whose component (index in
    /// `Component::ALL`) is known by then.
    Magnitude(usize, usize),
    Onset(usize),
    Profile(usize),
    Ramp(usize),
    Period(usize),
    Duty(usize),
    SensorMode(usize),
    /// Kept free for a future per-fault draw.
    Spare(usize),
}

/// The faults of fault model `m` from the words `word` gives for each
/// [`Slot`], asked in a fixed order (11 per fault after the count): the
/// mapping from words to faults, the same for every source of words.
pub fn faults_from_words(m: &FaultModel, mut word: impl FnMut(Slot) -> u32) -> Vec<Fault> {
    let (lo, hi) = m.per_platoon;
    let count = lo + u32_below(word(Slot::Count), hi - lo + 1);
    let mut out: Vec<Fault> = Vec::with_capacity(count as usize);
    for k in 0..count as usize {
        // fixed budget: 11 words per fault
        let v_draw = u32_below(word(Slot::Vehicle(k)), m.vehicles.len() as u32) as usize;
        let w_draw = u32_to_uniform_f64(word(Slot::Wheel(k)));
        let c_draw = weighted_index_of(word(Slot::Component(k)), &m.weights).unwrap_or(0);
        let mag_u = u32_to_uniform_f64(word(Slot::Magnitude(k, c_draw)));
        let onset_u = u32_to_uniform_f64(word(Slot::Onset(k)));
        let p_draw = weighted_index_of(word(Slot::Profile(k)), &m.profiles.weights).unwrap_or(0);
        let ramp_u = u32_to_uniform_f64(word(Slot::Ramp(k)));
        let period_u = u32_to_uniform_f64(word(Slot::Period(k)));
        let duty_u = u32_to_uniform_f64(word(Slot::Duty(k)));
        let s_draw = weighted_index_of(word(Slot::SensorMode(k)), &m.sensor_modes).unwrap_or(0);
        // one word kept free for a future per-fault draw, so that adding it
        // will not shift the draws of later faults
        word(Slot::Spare(k));

        let vehicle = if m.same_vehicle && k > 0 {
            out[0].vehicle
        } else {
            m.vehicles[v_draw]
        };
        let mut candidates: Vec<usize> = m.wheels.clone();
        if m.distinct_wheels {
            let used: Vec<usize> = out
                .iter()
                .filter(|f| f.vehicle == vehicle)
                .map(|f| f.wheel)
                .collect();
            let free: Vec<usize> = candidates
                .iter()
                .copied()
                .filter(|w| !used.contains(w))
                .collect();
            if !free.is_empty() {
                candidates = free;
            }
        }
        let wheel =
            candidates[((w_draw * candidates.len() as f64) as usize).min(candidates.len() - 1)];
        let component = Component::ALL[c_draw];
        let (a, b) = m.magnitude[c_draw];
        let lerp = |(a, b): (f64, f64), u: f64| a + (b - a) * u;
        let onset_s = if m.simultaneous && k > 0 {
            out[0].onset_s
        } else {
            lerp(m.onset_s, onset_u)
        };
        let profile = match p_draw {
            0 => Profile::Abrupt,
            1 => Profile::Incipient {
                ramp_s: lerp(m.profiles.incipient_ramp_s, ramp_u),
            },
            _ => Profile::Intermittent {
                period_s: lerp(m.profiles.intermittent_period_s, period_u),
                duty: lerp(m.profiles.intermittent_duty, duty_u),
            },
        };
        let sensor_mode = [SensorMode::Bias, SensorMode::Gain, SensorMode::Stuck][s_draw];
        out.push(Fault {
            vehicle,
            wheel,
            component,
            sensor_mode: if component.is_sensor() {
                sensor_mode
            } else {
                SensorMode::Bias
            },
            profile,
            magnitude: a + (b - a) * mag_u,
            onset_s,
        });
    }
    out
}
