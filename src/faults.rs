//! Faults (docs/model.md, "Faults"): one component of one wheel of one vehicle,
//! from an onset time, with an abrupt, incipient or intermittent profile.
//! The diagnoser never sees these: it always uses nominal parameters.

use serde::{Deserialize, Serialize};

/// The most faults one platoon run carries: what a campaign may draw
/// (`faults.per_platoon`) and what the GPU backend's lane buffers hold
/// (`MAX_FAULTS` in shaders/faults.wgsl, checked by a test).
pub const MAX_FAULTS: usize = 16;

/// The faulty component; names as in the fault signature matrix (Table 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Component {
    /// Actuator: applied voltage `U = U_cmd (1 - d)`.
    #[serde(rename = "U_m")]
    Um,
    /// Winding resistance `R_m (1 + d)`.
    #[serde(rename = "R_m")]
    Rm,
    /// Current sensor (`D_f:i`): bias `+d` [A], gain `(1 + d)` or stuck-at.
    #[serde(rename = "D_f:i")]
    SensorI,
    /// Inductance `L_m (1 + d)`.
    #[serde(rename = "L_m")]
    Lm,
    /// Torque constant `k (1 - d)`, both GY directions.
    #[serde(rename = "k")]
    K,
    /// Speed sensor (`D_f:w`): bias `+d` [rad/s], gain `(1 + d)` or stuck-at.
    #[serde(rename = "D_f:w")]
    SensorW,
    /// Axle friction `R_a (1 + d)`.
    #[serde(rename = "R_a")]
    Ra,
    /// Axle inertia `J_a (1 + d)`.
    #[serde(rename = "J_a")]
    Ja,
    /// Extra load torque of `d` [N m] against the rotation (brake drag, tyre damage).
    #[serde(rename = "tau")]
    Tau,
}

impl Component {
    /// All components, in the order of the paper's Table 1.
    pub const ALL: [Component; 9] = [
        Component::Um,
        Component::Rm,
        Component::SensorI,
        Component::Lm,
        Component::K,
        Component::SensorW,
        Component::Ra,
        Component::Ja,
        Component::Tau,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Component::Um => "U_m",
            Component::Rm => "R_m",
            Component::SensorI => "D_f:i",
            Component::Lm => "L_m",
            Component::K => "k",
            Component::SensorW => "D_f:w",
            Component::Ra => "R_a",
            Component::Ja => "J_a",
            Component::Tau => "tau",
        }
    }

    /// The component's id in the kernels: its index in [`Component::ALL`]
    /// (`COMPONENT_*` in shaders/faults.wgsl, checked by a test).
    pub fn id(self) -> u32 {
        Component::ALL
            .iter()
            .position(|&c| c == self)
            .expect("every component is in ALL") as u32
    }

    pub fn from_name(s: &str) -> Option<Component> {
        Component::ALL.into_iter().find(|c| c.name() == s)
    }

    pub fn is_sensor(self) -> bool {
        matches!(self, Component::SensorI | Component::SensorW)
    }

    /// The physical range of a magnitude `d` of this component (for a
    /// sensor, in `mode`; a stuck sensor ignores `d`). See
    /// [`MagnitudeRange`] and `docs/campaigns.md`.
    pub fn magnitude_range(self, mode: SensorMode) -> MagnitudeRange {
        let relative = |lo: f64, lo_open: bool, why: &'static str| MagnitudeRange {
            lo,
            lo_open,
            hi: MAX_RELATIVE_MAGNITUDE,
            why,
        };
        match self {
            Component::Um => MagnitudeRange {
                lo: -1.0,
                lo_open: false,
                hi: 1.0,
                why: "U = U_cmd (1 - d) stays between 0 and 2 U_cmd",
            },
            Component::K => MagnitudeRange {
                lo: -1.0,
                lo_open: false,
                hi: 1.0,
                why: "k (1 - d) stays between 0 and 2 k",
            },
            Component::Rm => relative(-1.0, true, "R_m (1 + d) stays positive"),
            Component::Lm => relative(-1.0, true, "L_m (1 + d) stays positive"),
            Component::Ja => relative(-1.0, true, "J_a (1 + d) stays positive"),
            Component::Ra => relative(-1.0, false, "R_a (1 + d) stays non-negative"),
            Component::Tau => MagnitudeRange {
                lo: 0.0,
                lo_open: false,
                hi: MAX_TAU,
                why: "a load torque [N m] against the rotation",
            },
            Component::SensorI | Component::SensorW => match mode {
                SensorMode::Gain => relative(-1.0, false, "the gain 1 + d stays non-negative"),
                SensorMode::Bias | SensorMode::Stuck => MagnitudeRange {
                    lo: -MAX_SENSOR_BIAS,
                    lo_open: false,
                    hi: MAX_SENSOR_BIAS,
                    why: "a bias [A or rad/s]",
                },
            },
        }
    }
}

/// Largest relative magnitude of a parameter or sensor-gain fault: the
/// parameter at most 101 times its nominal value.
pub const MAX_RELATIVE_MAGNITUDE: f64 = 100.0;
/// Largest absolute sensor bias [A for `D_f:i`, rad/s for `D_f:w`].
pub const MAX_SENSOR_BIAS: f64 = 1000.0;
/// Largest extra load torque of a `tau` fault [N m] (the nominal motor's
/// stall torque is about 70 N m).
pub const MAX_TAU: f64 = 1000.0;

/// Where a fault magnitude `d` keeps the faulty quantity physical:
/// `lo <= d <= hi` (`lo < d` when `lo_open`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagnitudeRange {
    pub lo: f64,
    pub lo_open: bool,
    pub hi: f64,
    /// What the range keeps true, for messages.
    pub why: &'static str,
}

impl MagnitudeRange {
    pub fn contains(&self, d: f64) -> bool {
        d.is_finite()
            && (if self.lo_open {
                d > self.lo
            } else {
                d >= self.lo
            })
            && d <= self.hi
    }
}

impl std::fmt::Display for MagnitudeRange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let open = if self.lo_open { "(" } else { "[" };
        write!(f, "{open}{}, {}]", self.lo, self.hi)
    }
}

/// How a sensor fault corrupts the measurement (the plant stays healthy).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SensorMode {
    #[default]
    Bias,
    Gain,
    /// Holds the value measured when the fault became active.
    Stuck,
}

impl SensorMode {
    /// All modes, in the order of their ids.
    pub const ALL: [SensorMode; 3] = [SensorMode::Bias, SensorMode::Gain, SensorMode::Stuck];

    /// The mode's id in the kernels (`SENSOR_*` in shaders/faults.wgsl,
    /// checked by a test).
    pub fn id(self) -> u32 {
        match self {
            SensorMode::Bias => 0,
            SensorMode::Gain => 1,
            SensorMode::Stuck => 2,
        }
    }
}

/// Time profile of a fault's severity `s(t)` in `[0, 1]`; the effect is `d s(t)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Profile {
    /// Step at onset.
    Abrupt,
    /// Linear ramp from 0 at onset to 1 after `ramp_s`.
    Incipient { ramp_s: f64 },
    /// On for `duty * period_s` at the start of every period after onset.
    Intermittent { period_s: f64, duty: f64 },
}

impl Profile {
    pub fn name(&self) -> &'static str {
        match self {
            Profile::Abrupt => "abrupt",
            Profile::Incipient { .. } => "incipient",
            Profile::Intermittent { .. } => "intermittent",
        }
    }
}

/// One injected fault. `vehicle` and `wheel` are 0-based here (reports add 1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Fault {
    pub vehicle: usize,
    pub wheel: usize,
    pub component: Component,
    #[serde(default)]
    pub sensor_mode: SensorMode,
    pub profile: Profile,
    /// `d`: relative for parameters and gains, absolute for biases [A, rad/s] and `tau` [N m].
    pub magnitude: f64,
    pub onset_s: f64,
}

impl Fault {
    /// The seed's fault: leader, front-left wheel, 60 V -> 25 V at 10 s.
    pub fn paper() -> Fault {
        Fault {
            vehicle: 0,
            wheel: 0,
            component: Component::Um,
            sensor_mode: SensorMode::Bias,
            profile: Profile::Abrupt,
            magnitude: 1.0 - 25.0 / 60.0,
            onset_s: 10.0,
        }
    }

    /// Severity `s(t)` in `[0, 1]`.
    #[inline]
    pub fn severity(&self, t: f64) -> f64 {
        if t < self.onset_s {
            return 0.0;
        }
        let since = t - self.onset_s;
        match self.profile {
            Profile::Abrupt => 1.0,
            Profile::Incipient { ramp_s } => {
                if ramp_s <= 0.0 {
                    1.0
                } else {
                    (since / ramp_s).min(1.0)
                }
            }
            Profile::Intermittent { period_s, duty } => {
                let phase = (since / period_s).fract();
                if phase < duty {
                    1.0
                } else {
                    0.0
                }
            }
        }
    }

    /// The first instant from `t` on at which [`Fault::severity`] may differ
    /// from `severity(t)`: it is constant on `[t, next_change(t))`. `t`
    /// itself where it may change at once (a ramp under way, an intermittent
    /// fault), so that a caller re-evaluating at every later step is exact.
    pub fn next_change(&self, t: f64) -> f64 {
        if t < self.onset_s {
            return self.onset_s;
        }
        match self.profile {
            Profile::Abrupt => f64::INFINITY,
            // the ramp is monotone in t: once at 1, it stays there
            Profile::Incipient { .. } if self.severity(t) == 1.0 => f64::INFINITY,
            Profile::Incipient { .. } | Profile::Intermittent { .. } => t,
        }
    }
}

/// What the active faults do to one wheel at one instant (identity when healthy).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WheelFaultEffect {
    pub u_factor: f64,
    pub r_m_factor: f64,
    pub l_m_factor: f64,
    pub k_factor: f64,
    pub r_a_factor: f64,
    pub j_a_factor: f64,
    pub tau_extra: f64,
    pub sensor_i: SensorEffect,
    pub sensor_w: SensorEffect,
}

/// Corruption of one measurement.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorEffect {
    pub bias: f64,
    pub gain: f64,
    pub stuck: bool,
}

impl Default for WheelFaultEffect {
    fn default() -> Self {
        WheelFaultEffect {
            u_factor: 1.0,
            r_m_factor: 1.0,
            l_m_factor: 1.0,
            k_factor: 1.0,
            r_a_factor: 1.0,
            j_a_factor: 1.0,
            tau_extra: 0.0,
            sensor_i: SensorEffect::default(),
            sensor_w: SensorEffect::default(),
        }
    }
}

impl WheelFaultEffect {
    /// Adds the effect of `fault` at severity `s` (faults on one wheel compose).
    pub fn apply(&mut self, fault: &Fault, s: f64) {
        if s <= 0.0 {
            return;
        }
        let d = fault.magnitude * s;
        match fault.component {
            Component::Um => self.u_factor *= 1.0 - d,
            Component::Rm => self.r_m_factor *= 1.0 + d,
            Component::Lm => self.l_m_factor *= 1.0 + d,
            Component::K => self.k_factor *= 1.0 - d,
            Component::Ra => self.r_a_factor *= 1.0 + d,
            Component::Ja => self.j_a_factor *= 1.0 + d,
            Component::Tau => self.tau_extra += d,
            Component::SensorI => apply_sensor(&mut self.sensor_i, fault.sensor_mode, d),
            Component::SensorW => apply_sensor(&mut self.sensor_w, fault.sensor_mode, d),
        }
    }
}

fn apply_sensor(e: &mut SensorEffect, mode: SensorMode, d: f64) {
    match mode {
        SensorMode::Bias => e.bias += d,
        SensorMode::Gain => e.gain += d,
        SensorMode::Stuck => e.stuck = true,
    }
}

impl SensorEffect {
    /// The measured value of `truth`; `held` is the value frozen at stuck onset.
    #[inline]
    pub fn measure<R: crate::real::Real>(&self, truth: R, held: R) -> R {
        if self.stuck {
            held
        } else {
            truth * R::c(1.0 + self.gain) + R::c(self.bias)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profiles() {
        let mut f = Fault::paper();
        assert_eq!(f.severity(9.999), 0.0);
        assert_eq!(f.severity(10.0), 1.0);
        f.profile = Profile::Incipient { ramp_s: 4.0 };
        assert!((f.severity(11.0) - 0.25).abs() < 1e-12);
        assert_eq!(f.severity(20.0), 1.0);
        f.profile = Profile::Intermittent {
            period_s: 2.0,
            duty: 0.25,
        };
        assert_eq!(f.severity(10.4), 1.0);
        assert_eq!(f.severity(10.6), 0.0);
        assert_eq!(f.severity(12.1), 1.0);
    }

    #[test]
    fn severity_is_constant_until_next_change() {
        let profiles = [
            Profile::Abrupt,
            Profile::Incipient { ramp_s: 0.0 },
            Profile::Incipient { ramp_s: 0.3 },
            Profile::Intermittent {
                period_s: 0.2,
                duty: 0.5,
            },
        ];
        for profile in profiles {
            let f = Fault {
                profile,
                onset_s: 0.25,
                ..Fault::paper()
            };
            // the steps of a run with dt = 1 ms
            let ts: Vec<f64> = (0..2000).map(|k| k as f64 * 1e-3).collect();
            let mut settled = 0;
            for (a, &t) in ts.iter().enumerate() {
                let next = f.next_change(t);
                assert!(next >= t, "{profile:?} at {t}");
                for &u in ts[a..].iter().take_while(|&&u| u < next) {
                    assert_eq!(f.severity(u), f.severity(t), "{profile:?}: {t} -> {u}");
                }
                settled += (next == f64::INFINITY) as usize;
            }
            // abrupt and ramped faults settle (from the onset, from the ramp's end)
            let expect = match profile {
                Profile::Intermittent { .. } => 0,
                Profile::Incipient { ramp_s } => 2000 - 250 - (ramp_s * 1e3).round() as usize,
                Profile::Abrupt => 1750,
            };
            assert!(
                settled.abs_diff(expect) <= 1,
                "{profile:?}: {settled} vs {expect}"
            );
        }
    }

    #[test]
    fn paper_fault_gives_25_volts() {
        let mut e = WheelFaultEffect::default();
        e.apply(&Fault::paper(), 1.0);
        assert!((60.0 * e.u_factor - 25.0).abs() < 1e-9);
    }

    #[test]
    fn names_round_trip() {
        for c in Component::ALL {
            assert_eq!(Component::from_name(c.name()), Some(c));
        }
    }
}
