//! Whether a campaign's own operating profile and thresholds can reveal
//! each fault component it injects, beside the fault signature matrix's
//! structural answer (docs/campaigns.md, "Revealed here: what the campaign's profile can detect").
//!
//! For every component the campaign draws, a few representative faults are
//! simulated noise-free on the campaign's template ([`sim::excitation`]:
//! nominal plant, the campaign's lead profile, step, horizon, thresholds,
//! debounce and lane keeping, policy `none`): abrupt, at the end of the
//! campaign's magnitude range with the larger `|d|`, in each sensor mode
//! the campaign draws, at its earliest and latest onset, on the first
//! candidate wheel of its first candidate vehicle (the leader when vehicle
//! 1 is a candidate: it sees the lead profile first-hand). Each gives
//! the largest threshold scale at which the fault's wheel is declared at
//! or after the onset ([`sim::excitation::Excitation`]); a component is
//! *revealed* when one of its faults exceeds 1 (the diagnoser, noise-free,
//! would detect it at the campaign's thresholds). The figures depend on the
//! campaign file only (not on the run count, seed, backend, chunking or
//! shard), so a merge recomputes exactly those of the unsharded run.
//!
//! [`sim::excitation`]: crate::sim::excitation

use super::spec::CampaignSpec;
use crate::faults::{Component, Fault, Profile, SensorMode};
use crate::reconfig::Policy;
use crate::sim::excitation::excitations;
use serde::Serialize;
use std::collections::BTreeMap;

/// One simulated fault.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExcitationCase {
    /// 1-based.
    pub vehicle: usize,
    /// 1-based.
    pub wheel: usize,
    /// `bias`, `gain` or `stuck` for a sensor, `null` otherwise.
    pub sensor_mode: Option<&'static str>,
    pub magnitude: f64,
    pub onset_s: f64,
    /// Largest threshold scale at which the wheel is declared at or after
    /// the onset (`null` in JSON: the run diverged).
    pub peak_ratio: f64,
    /// The residual that dominates at the peak, `r1` or `r2`.
    pub residual: &'static str,
    /// When the peak is reached [s].
    pub at_s: f64,
    /// The fault-free twin's figure over the same samples of the same wheel.
    pub fault_free_ratio: f64,
}

/// One onset's figures: the largest over the cases with that onset.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OnsetExcitation {
    pub onset_s: f64,
    pub peak_ratio: f64,
    pub fault_free_ratio: f64,
}

/// One component's figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ComponentExcitation {
    /// The largest `peak_ratio` of its cases.
    pub peak_ratio: f64,
    /// The largest `fault_free_ratio` of its cases.
    pub fault_free_ratio: f64,
    /// `peak_ratio > 1`: some simulated fault is detected noise-free.
    pub revealed: bool,
    /// Cases with `peak_ratio > 1`, of `cases.len()`.
    pub revealed_cases: usize,
    /// "yes" (revealed at every simulated onset), "partly" (at some) or "no".
    pub verdict: &'static str,
    /// Per simulated onset (earliest first).
    pub by_onset: Vec<OnsetExcitation>,
    pub cases: Vec<ExcitationCase>,
}

impl ComponentExcitation {
    /// [`ComponentExcitation::verdict`].
    pub fn verdict(&self) -> &'static str {
        self.verdict
    }

    /// The figures against both thresholds scaled by `s` (a threshold ROC's
    /// level): the ratios over `s` and the verdict they give; at `s = 1`
    /// exactly the component's own.
    pub fn at_scale(&self, s: f64) -> ScaledExcitation {
        let above = |r: f64| r / s > 1.0;
        ScaledExcitation {
            peak_ratio: self.peak_ratio / s,
            fault_free_ratio: self.fault_free_ratio / s,
            revealed: above(self.peak_ratio),
            verdict: if self.by_onset.iter().all(|o| above(o.peak_ratio)) {
                "yes"
            } else if above(self.peak_ratio) {
                "partly"
            } else {
                "no"
            },
        }
    }
}

/// A component's figures beside a coverage entry (`excitation`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScaledExcitation {
    pub peak_ratio: f64,
    pub fault_free_ratio: f64,
    pub revealed: bool,
    pub verdict: &'static str,
}

/// The figures of every component the campaign injects, in
/// [`Component::ALL`] order (by name in JSON).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Detectability {
    pub components: BTreeMap<&'static str, ComponentExcitation>,
}

impl Detectability {
    pub fn get(&self, component: &str) -> Option<&ComponentExcitation> {
        self.components.get(component)
    }
}

/// The faults simulated for `c`, with their sensor modes' names.
fn cases_of(spec: &CampaignSpec, c: Component) -> Vec<(Fault, Option<&'static str>)> {
    let Some(m) = &spec.faults else {
        return Vec::new();
    };
    let k = c.id() as usize;
    let (lo, hi) = m.magnitude[k];
    let magnitude = if lo.abs() > hi.abs() { lo } else { hi };
    let modes: Vec<(SensorMode, Option<&'static str>)> = if c.is_sensor() {
        SensorMode::ALL
            .iter()
            .zip(["bias", "gain", "stuck"])
            .filter(|(mode, _)| m.sensor_modes[mode.id() as usize] > 0.0)
            .map(|(&mode, name)| (mode, Some(name)))
            .collect()
    } else {
        vec![(SensorMode::Bias, None)]
    };
    let mut onsets = vec![m.onset_s.0, m.onset_s.1];
    onsets.dedup();
    let (vehicle, wheel) = (m.vehicles[0], m.wheels[0]);
    let mut out = Vec::new();
    for &(mode, name) in &modes {
        for &onset_s in &onsets {
            out.push((
                Fault {
                    vehicle,
                    wheel,
                    component: c,
                    sensor_mode: mode,
                    profile: Profile::Abrupt,
                    magnitude,
                    onset_s,
                },
                name,
            ));
        }
    }
    out
}

/// The campaign's figures (of a sweep: of its point 0); `None` without
/// faults.
pub fn detectability(spec: &CampaignSpec) -> Option<Detectability> {
    of_point(&spec.point_specs().swap_remove(0))
}

/// The figures of point 0 (of a plain campaign: its own) and of a sweep's
/// every point (empty for a plain campaign); points whose template and
/// simulated faults are the same (that differ in noise, spread, mission
/// criteria or fault weights that keep the same components) share one
/// computation.
pub fn of_campaign(spec: &CampaignSpec) -> (Option<Detectability>, Vec<Option<Detectability>>) {
    if spec.sweep.is_none() {
        return (of_point(spec), Vec::new());
    }
    let mut memo: Vec<(String, Option<Detectability>)> = Vec::new();
    let all: Vec<Option<Detectability>> = spec
        .point_specs()
        .iter()
        .map(|p| {
            let cases: Vec<_> = Component::ALL
                .into_iter()
                .filter(|c| {
                    p.faults
                        .as_ref()
                        .is_some_and(|m| m.weights[c.id() as usize] > 0.0)
                })
                .map(|c| cases_of(p, c))
                .collect();
            let key = format!("{:?}|{cases:?}", p.run_template(Policy::None));
            if let Some((_, d)) = memo.iter().find(|(k, _)| *k == key) {
                return d.clone();
            }
            let d = of_point(p);
            memo.push((key, d.clone()));
            d
        })
        .collect();
    (all[0].clone(), all)
}

/// The figures of `spec`, a campaign without a `[sweep]` (or one point).
fn of_point(spec: &CampaignSpec) -> Option<Detectability> {
    let m = spec.faults.as_ref()?;
    let comps: Vec<Component> = Component::ALL
        .into_iter()
        .filter(|c| m.weights[c.id() as usize] > 0.0)
        .collect();
    let cases: Vec<(Component, Fault, Option<&'static str>)> = comps
        .iter()
        .flat_map(|&c| cases_of(spec, c).into_iter().map(move |(f, n)| (c, f, n)))
        .collect();
    let faults: Vec<Fault> = cases.iter().map(|(_, f, _)| *f).collect();
    let figures = excitations(&spec.run_template(Policy::None), &faults);
    let mut components = BTreeMap::new();
    for c in comps {
        let cs: Vec<ExcitationCase> = cases
            .iter()
            .zip(&figures)
            .filter(|((cc, _, _), _)| *cc == c)
            .map(|((_, f, mode), e)| ExcitationCase {
                vehicle: f.vehicle + 1,
                wheel: f.wheel + 1,
                sensor_mode: *mode,
                magnitude: f.magnitude,
                onset_s: f.onset_s,
                peak_ratio: e.peak_ratio,
                residual: e.residual,
                at_s: e.at_s,
                fault_free_ratio: e.fault_free_ratio,
            })
            .collect();
        let peak_ratio = cs.iter().map(|e| e.peak_ratio).fold(0.0, f64::max);
        let fault_free_ratio = cs.iter().map(|e| e.fault_free_ratio).fold(0.0, f64::max);
        let mut onsets: Vec<f64> = cs.iter().map(|e| e.onset_s).collect();
        onsets.sort_by(f64::total_cmp);
        onsets.dedup();
        let by_onset: Vec<OnsetExcitation> = onsets
            .into_iter()
            .map(|onset_s| {
                let at = || cs.iter().filter(move |e| e.onset_s == onset_s);
                OnsetExcitation {
                    onset_s,
                    peak_ratio: at().map(|e| e.peak_ratio).fold(0.0, f64::max),
                    fault_free_ratio: at().map(|e| e.fault_free_ratio).fold(0.0, f64::max),
                }
            })
            .collect();
        let verdict = if by_onset.iter().all(|o| o.peak_ratio > 1.0) {
            "yes"
        } else if peak_ratio > 1.0 {
            "partly"
        } else {
            "no"
        };
        components.insert(
            c.name(),
            ComponentExcitation {
                peak_ratio,
                fault_free_ratio,
                revealed: peak_ratio > 1.0,
                verdict,
                revealed_cases: cs.iter().filter(|e| e.peak_ratio > 1.0).count(),
                by_onset,
                cases: cs,
            },
        );
    }
    Some(Detectability { components })
}

/// A ratio to a few significant digits ("diverged" for `inf`).
fn ratio(r: f64) -> String {
    if r.is_infinite() {
        "diverged".to_string()
    } else if r >= 100.0 {
        format!("{r:.0}")
    } else if r >= 0.01 {
        format!("{r:.3}")
    } else {
        format!("{r:.1e}")
    }
}

/// The CLI's and the report's cell: the verdict and the peak per onset,
/// e.g. "no (peak/threshold 0.0082 at onset 5 s, 0.0031 at 20 s)".
pub fn describe(e: &ComponentExcitation) -> String {
    let per: Vec<String> = e
        .by_onset
        .iter()
        .enumerate()
        .map(|(k, o)| {
            let at = if k == 0 { "at onset" } else { "at" };
            format!("{} {at} {} s", ratio(o.peak_ratio), o.onset_s)
        })
        .collect();
    format!("{} (peak/threshold {})", e.verdict(), per.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detect_cases_take_the_larger_magnitude_each_drawn_mode_and_both_onsets() {
        let text = "[campaign]\nname = \"d\"\nruns = 1\nseed = 1\nduration_s = 2.0\npolicies = [\"none\"]\n\
            [faults]\nper_platoon = [1, 1]\nvehicles = [2, 3]\nwheels = [4]\nonset_s = [0.5, 1.5]\n\
            [faults.components]\nU_m = 1.0\n\"D_f:w\" = 1.0\nk = 0.0\n\
            [faults.magnitude]\nU_m = [-0.9, 0.5]\n\"D_f:w\" = [0.5, 2.0]\n\
            [faults.sensor_modes]\nbias = 1.0\nstuck = 1.0\n";
        let spec = CampaignSpec::parse(std::path::Path::new("d.toml"), text).unwrap();
        let u = cases_of(&spec, Component::Um);
        assert_eq!(u.len(), 2);
        for (f, mode) in &u {
            assert_eq!((f.vehicle, f.wheel, f.magnitude, *mode), (1, 3, -0.9, None));
            assert_eq!(f.profile, Profile::Abrupt);
        }
        assert_eq!((u[0].0.onset_s, u[1].0.onset_s), (0.5, 1.5));
        let w = cases_of(&spec, Component::SensorW);
        let modes: Vec<_> = w.iter().map(|(_, m)| m.unwrap()).collect();
        assert_eq!(modes, ["bias", "bias", "stuck", "stuck"]);
        let d = detectability(&spec).unwrap();
        // k has no weight: not injected, not simulated
        assert_eq!(
            d.components.keys().copied().collect::<Vec<_>>(),
            ["D_f:w", "U_m"]
        );
        let e = d.get("U_m").unwrap();
        assert_eq!(e.by_onset.len(), 2);
        assert!(e.revealed && e.verdict() == "yes", "{e:?}");
        assert!(
            describe(e).starts_with("yes (peak/threshold "),
            "{}",
            describe(e)
        );
    }
}
