//! The mission `S_o` and its outcome (docs/model.md, "Outcome"): collision between
//! oriented footprints (removed vehicles included), lane departure of a
//! platoon member, progress against the fault-free run, vehicles removed.

use serde::{Deserialize, Serialize};

/// An oriented rectangle: centre, heading, half length and half width.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub half_length: f64,
    pub half_width: f64,
}

impl Footprint {
    /// Centre distance beyond which `self` and `o` cannot overlap: the sum
    /// of their bounding circles' radii, widened by 1e-9 so that no rounding
    /// of the square roots rejects a pair the separating-axis test accepts.
    pub fn reach(&self, o: &Footprint) -> f64 {
        let radius =
            |f: &Footprint| (f.half_length * f.half_length + f.half_width * f.half_width).sqrt();
        (radius(self) + radius(o)) * (1.0 + 1e-9)
    }

    /// Separating-axis test of two oriented rectangles.
    pub fn overlaps(&self, o: &Footprint) -> bool {
        self.overlaps_within(o, self.reach(o))
    }

    /// [`Footprint::overlaps`] with `reach = self.reach(o)` given (one value
    /// for every pair of one geometry): a quick rejection by the bounding
    /// circles, then the separating-axis test.
    pub fn overlaps_within(&self, o: &Footprint, reach: f64) -> bool {
        let (dx, dy) = (o.x - self.x, o.y - self.y);
        if dx * dx + dy * dy > reach * reach {
            return false;
        }
        // each heading's sine and cosine once (not once per axis and extent)
        let (sa, so) = (self.theta.sin_cos(), o.theta.sin_cos());
        let axes = |(s, c): (f64, f64)| [(c, s), (-s, c)];
        let extent = |f: &Footprint, (s, c): (f64, f64), (ax, ay): (f64, f64)| {
            f.half_length * (c * ax + s * ay).abs() + f.half_width * (-s * ax + c * ay).abs()
        };
        for axis in axes(sa).into_iter().chain(axes(so)) {
            let dist = (dx * axis.0 + dy * axis.1).abs();
            if dist > extent(self, sa, axis) + extent(o, so, axis) {
                return false;
            }
        }
        true
    }
}

/// A vehicle leaves the lane when `|Y| + width/2 > lane_width/2`.
pub fn departs_lane(y: f64, width: f64, lane_width: f64) -> bool {
    y.abs() + 0.5 * width > 0.5 * lane_width
}

/// Mission criteria of a campaign or scenario.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MissionCriteria {
    /// Below this progress ratio the mission has failed.
    pub min_progress: f64,
    /// At or above this progress ratio (and nothing reconfigured) a run is nominal.
    pub nominal_progress: f64,
}

impl Default for MissionCriteria {
    fn default() -> Self {
        MissionCriteria {
            min_progress: 0.75,
            nominal_progress: 0.99,
        }
    }
}

/// The outcome class of a run, in the spirit of fault-injection campaigns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// No observable effect on the mission.
    Nominal,
    /// Mission met with reduced performance, a reconfiguration or a vehicle removed.
    Degraded,
    /// Collision, lane departure of a platoon member, or too little progress.
    Failed,
    /// The state turned non-finite; never averaged into any figure.
    Diverged,
}

impl Outcome {
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Nominal => "nominal",
            Outcome::Degraded => "degraded",
            Outcome::Failed => "failed",
            Outcome::Diverged => "diverged",
        }
    }
}

/// What a run's monitors saw, enough to classify it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MissionRecord {
    pub collision: bool,
    pub lane_departure: bool,
    pub progress_ratio: f64,
    pub vehicles_removed: u32,
    pub wheels_freed: u32,
    pub diverged: bool,
}

impl MissionRecord {
    pub fn classify(&self, c: &MissionCriteria) -> Outcome {
        if self.diverged {
            Outcome::Diverged
        } else if self.collision
            || self.lane_departure
            || self.progress_ratio.is_nan()
            || self.progress_ratio < c.min_progress
        {
            Outcome::Failed
        } else if self.vehicles_removed > 0
            || self.wheels_freed > 0
            || self.progress_ratio < c.nominal_progress
        {
            Outcome::Degraded
        } else {
            Outcome::Nominal
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fp(x: f64, y: f64, theta: f64) -> Footprint {
        Footprint {
            x,
            y,
            theta,
            half_length: 0.95,
            half_width: 0.6,
        }
    }

    #[test]
    fn aligned_rectangles() {
        assert!(fp(0.0, 0.0, 0.0).overlaps(&fp(1.8, 0.0, 0.0)));
        assert!(!fp(0.0, 0.0, 0.0).overlaps(&fp(1.95, 0.0, 0.0)));
        assert!(!fp(0.0, 0.0, 0.0).overlaps(&fp(0.0, 1.25, 0.0)));
    }

    #[test]
    fn rotated_rectangles() {
        // rotated 90 degrees: its half length now lies along y
        assert!(fp(0.0, 0.0, 0.0).overlaps(&fp(1.5, 0.0, std::f64::consts::FRAC_PI_2)));
        assert!(!fp(0.0, 0.0, 0.0).overlaps(&fp(1.6, 0.0, std::f64::consts::FRAC_PI_2)));
        // corner to corner at 45 degrees: the bounding circles overlap, the boxes do not
        assert!(!fp(0.0, 0.0, 0.0).overlaps(&fp(1.8, 1.2, std::f64::consts::FRAC_PI_4)));
    }

    #[test]
    fn classification() {
        let c = MissionCriteria::default();
        let mut r = MissionRecord {
            progress_ratio: 1.0,
            ..Default::default()
        };
        assert_eq!(r.classify(&c), Outcome::Nominal);
        r.wheels_freed = 2;
        r.progress_ratio = 0.9;
        assert_eq!(r.classify(&c), Outcome::Degraded);
        r.collision = true;
        assert_eq!(r.classify(&c), Outcome::Failed);
        r.collision = false;
        r.progress_ratio = f64::NAN;
        assert_eq!(r.classify(&c), Outcome::Failed);
        r.diverged = true;
        assert_eq!(r.classify(&c), Outcome::Diverged);
    }
}
