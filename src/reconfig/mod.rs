//! `S_r`: reconfiguration policies (docs/model.md, "Policies"; the paper's Fig. 8).
//!
//! A policy sees, for one vehicle, the set `W` of wheels declared faulty so
//! far and what was already done to the vehicle, and decides what to do now.
//! [`Policy`] is the closed set the batch kernel dispatches on (an integer on
//! the GPU); each variant is also a [`ReconfigurationPolicy`].

use crate::fdi::WheelSet;
use crate::model::vehicle::AXLE_PARTNER;
use serde::{Deserialize, Serialize};

/// What has been done to a vehicle so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct VehicleConfig {
    /// Wheels made free (`k = 0`, drive disconnected).
    pub freed: WheelSet,
    /// Taken out of the platoon (`U = 0`, extra steering `alpha_e`).
    pub removed: bool,
}

/// The paper's cases, plus the labels of the other policies' actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Case {
    /// One faulty wheel: free it and its axle partner.
    #[serde(rename = "I")]
    I,
    /// Two faulty wheels on one axle: free both.
    #[serde(rename = "II")]
    II,
    /// Anything else: remove the vehicle and re-link the platoon.
    #[serde(rename = "III")]
    III,
    /// `free-faulty-only`: free exactly the faulty wheels.
    #[serde(rename = "free")]
    Free,
    /// `remove-vehicle`: remove at the first faulty wheel.
    #[serde(rename = "remove")]
    Remove,
}

impl Case {
    pub fn label(self) -> &'static str {
        match self {
            Case::I => "I",
            Case::II => "II",
            Case::III => "III",
            Case::Free => "free",
            Case::Remove => "remove",
        }
    }
}

/// A policy's decision for one vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    Nothing,
    /// Free these wheels (in addition to those already free).
    Free {
        wheels: WheelSet,
        case: Case,
    },
    /// Remove the vehicle from the platoon.
    Remove {
        case: Case,
    },
}

/// A reconfiguration law.
pub trait ReconfigurationPolicy {
    /// The name used in campaign files and reports.
    fn name(&self) -> &'static str;
    /// Decides, from the declared-faulty wheels `faulty` and the current config.
    fn decide(&self, faulty: WheelSet, config: VehicleConfig) -> Action;
}

fn with_partners(w: WheelSet) -> WheelSet {
    let mut out = w;
    for (j, &partner) in AXLE_PARTNER.iter().enumerate() {
        if w.contains(j) {
            out.insert(partner);
        }
    }
    out
}

const FRONT: WheelSet = WheelSet(0b0011);
const REAR: WheelSet = WheelSet(0b1100);

/// The paper's strategy (Fig. 8): Cases I, II and III.
#[derive(Debug, Clone, Copy, Default)]
pub struct PaperStrategy;

impl ReconfigurationPolicy for PaperStrategy {
    fn name(&self) -> &'static str {
        "paper"
    }
    fn decide(&self, faulty: WheelSet, config: VehicleConfig) -> Action {
        if config.removed || faulty.is_empty() {
            return Action::Nothing;
        }
        // every wheel that is or would be handled must lie on one axle
        let one_axle = faulty.union(config.freed).is_subset(FRONT)
            || faulty.union(config.freed).is_subset(REAR);
        let new = faulty.minus(config.freed);
        if new.is_empty() {
            return Action::Nothing;
        }
        if one_axle {
            let case = if faulty.len() >= 2 { Case::II } else { Case::I };
            Action::Free {
                wheels: with_partners(new),
                case,
            }
        } else {
            Action::Remove { case: Case::III }
        }
    }
}

/// No reconfiguration: faults are detected and reported, nothing is done.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoReconfiguration;

impl ReconfigurationPolicy for NoReconfiguration {
    fn name(&self) -> &'static str {
        "none"
    }
    fn decide(&self, _: WheelSet, _: VehicleConfig) -> Action {
        Action::Nothing
    }
}

/// Free only the faulty wheels, never the axle partner, never remove.
#[derive(Debug, Clone, Copy, Default)]
pub struct FreeFaultyOnly;

impl ReconfigurationPolicy for FreeFaultyOnly {
    fn name(&self) -> &'static str {
        "free-faulty-only"
    }
    fn decide(&self, faulty: WheelSet, config: VehicleConfig) -> Action {
        let new = faulty.minus(config.freed);
        if config.removed || new.is_empty() {
            return Action::Nothing;
        }
        Action::Free {
            wheels: new,
            case: Case::Free,
        }
    }
}

/// Remove a vehicle as soon as any of its wheels is faulty.
#[derive(Debug, Clone, Copy, Default)]
pub struct RemoveVehicle;

impl ReconfigurationPolicy for RemoveVehicle {
    fn name(&self) -> &'static str {
        "remove-vehicle"
    }
    fn decide(&self, faulty: WheelSet, config: VehicleConfig) -> Action {
        if config.removed || faulty.is_empty() {
            return Action::Nothing;
        }
        Action::Remove { case: Case::Remove }
    }
}

/// The policies the engine knows, by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Policy {
    #[serde(rename = "paper")]
    Paper,
    #[serde(rename = "none")]
    None,
    #[serde(rename = "free-faulty-only")]
    FreeFaultyOnly,
    #[serde(rename = "remove-vehicle")]
    RemoveVehicle,
}

impl Policy {
    pub const ALL: [Policy; 4] = [
        Policy::Paper,
        Policy::None,
        Policy::FreeFaultyOnly,
        Policy::RemoveVehicle,
    ];

    pub fn from_name(s: &str) -> Option<Policy> {
        Policy::ALL.into_iter().find(|p| p.name() == s)
    }

    /// Integer id used by the batch kernel.
    pub fn id(self) -> u32 {
        self as u32
    }
}

impl ReconfigurationPolicy for Policy {
    fn name(&self) -> &'static str {
        match self {
            Policy::Paper => PaperStrategy.name(),
            Policy::None => NoReconfiguration.name(),
            Policy::FreeFaultyOnly => FreeFaultyOnly.name(),
            Policy::RemoveVehicle => RemoveVehicle.name(),
        }
    }
    fn decide(&self, faulty: WheelSet, config: VehicleConfig) -> Action {
        match self {
            Policy::Paper => PaperStrategy.decide(faulty, config),
            Policy::None => NoReconfiguration.decide(faulty, config),
            Policy::FreeFaultyOnly => FreeFaultyOnly.decide(faulty, config),
            Policy::RemoveVehicle => RemoveVehicle.decide(faulty, config),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ws(wheels: &[usize]) -> WheelSet {
        let mut s = WheelSet::EMPTY;
        for &j in wheels {
            s.insert(j - 1);
        }
        s
    }

    #[test]
    fn paper_cases() {
        let p = PaperStrategy;
        let fresh = VehicleConfig::default();
        assert_eq!(
            p.decide(ws(&[1]), fresh),
            Action::Free {
                wheels: ws(&[1, 2]),
                case: Case::I
            }
        );
        assert_eq!(
            p.decide(ws(&[4]), fresh),
            Action::Free {
                wheels: ws(&[3, 4]),
                case: Case::I
            }
        );
        assert_eq!(
            p.decide(ws(&[3, 4]), fresh),
            Action::Free {
                wheels: ws(&[3, 4]),
                case: Case::II
            }
        );
        assert_eq!(
            p.decide(ws(&[1, 3]), fresh),
            Action::Remove { case: Case::III }
        );
        assert_eq!(
            p.decide(ws(&[1, 2, 3]), fresh),
            Action::Remove { case: Case::III }
        );
        // a new fault on the other axle after Case I
        let after_i = VehicleConfig {
            freed: ws(&[1, 2]),
            removed: false,
        };
        assert_eq!(
            p.decide(ws(&[1, 4]), after_i),
            Action::Remove { case: Case::III }
        );
        assert_eq!(p.decide(ws(&[1]), after_i), Action::Nothing);
    }

    #[test]
    fn other_policies() {
        let fresh = VehicleConfig::default();
        assert_eq!(Policy::None.decide(ws(&[1]), fresh), Action::Nothing);
        assert_eq!(
            Policy::FreeFaultyOnly.decide(ws(&[1, 3]), fresh),
            Action::Free {
                wheels: ws(&[1, 3]),
                case: Case::Free
            }
        );
        assert_eq!(
            Policy::RemoveVehicle.decide(ws(&[2]), fresh),
            Action::Remove { case: Case::Remove }
        );
        for p in Policy::ALL {
            assert_eq!(Policy::from_name(p.name()), Some(p));
        }
    }
}
