//! The mission `S_o` and its outcome (docs/model.md, "Outcome"): collision between
//! oriented footprints (removed vehicles included), lane departure of a
//! platoon member, progress against the fault-free run, vehicles removed.

use crate::real::Arith;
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
        not_above(dx * dx + dy * dy, reach * reach)
            && not_above(
                self.separation_with(self.theta.sin_cos(), o, o.theta.sin_cos()),
                0.0,
            )
    }

    /// How far apart `self` and `o` are along the separating axes (the
    /// four edge normals): the largest of `|d . n| - e_self(n) - e_o(n)`
    /// over them, with `d` the centres' offset and `e(n)` a footprint's
    /// half extent along `n` [m]. Positive: they are apart, by at least
    /// this much (exactly the bumper-to-bumper gap of two aligned
    /// footprints one behind the other; a lower bound of their distance
    /// otherwise); zero or negative: they overlap ([`Footprint::overlaps`]
    /// holds exactly then), and its opposite is the depth of the overlap
    /// (the shortest translation that separates them). Continuous in the
    /// poses.
    pub fn separation(&self, o: &Footprint) -> f64 {
        self.separation_with(self.theta.sin_cos(), o, o.theta.sin_cos())
    }

    /// [`Footprint::separation`] with each heading's `sin_cos` given (once
    /// per footprint, not once per pair); both footprints of one size.
    pub fn separation_with(&self, sa: (f64, f64), o: &Footprint, so: (f64, f64)) -> f64 {
        debug_assert!(self.half_length == o.half_length && self.half_width == o.half_width);
        separation_of(
            o.x - self.x,
            o.y - self.y,
            sa,
            so,
            self.half_length,
            self.half_width,
        )
    }
}

/// [`Footprint::separation`] of two footprints of half length `hl` and
/// half width `hw`, from the offset `(dx, dy)` of the second's centre from
/// the first's and each heading's `(sin, cos)`, in any [`Arith`]: `f64`
/// for [`Footprint`], the step loop's lanes (every lane's pair at once, in
/// the kernel's `f32`) and the WGSL kernel's `footprint_separation`, which
/// computes the same operations in the same order.
#[inline(always)]
pub fn separation_of<T: Arith>(dx: T, dy: T, sa: (T, T), sb: (T, T), hl: T, hw: T) -> T {
    /// A footprint's two edge normals from its heading's `(sin, cos)`.
    #[inline(always)]
    fn axes<T: Arith>((s, c): (T, T)) -> [(T, T); 2] {
        [(c, s), (-s, c)]
    }
    /// A footprint's half extent along the unit axis `(ax, ay)`.
    #[inline(always)]
    fn extent<T: Arith>((s, c): (T, T), (ax, ay): (T, T), hl: T, hw: T) -> T {
        hl * (c * ax + s * ay).abs() + hw * (-s * ax + c * ay).abs()
    }
    // below every gap (the WGSL kernel's F32_LOWEST: it has no infinity)
    let mut sep = T::c(f64::from(f32::MIN));
    let ([a0, a1], [b0, b1]) = (axes(sa), axes(sb));
    for axis in [a0, a1, b0, b1] {
        let gap = (dx * axis.0 + dy * axis.1).abs()
            - (extent(sa, axis, hl, hw) + extent(sb, axis, hl, hw));
        sep = sep.max_with(gap);
    }
    sep
}

/// `!(x > limit)`: true for a NaN `x` too, as the separating-axis test
/// has always read its comparisons (a NaN finds no separating axis).
#[allow(clippy::neg_cmp_op_on_partial_ord)]
pub fn not_above(x: f64, limit: f64) -> bool {
    !(x > limit)
}

/// The geometry the mission monitors need [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    pub length: f64,
    pub width: f64,
    pub lane_width: f64,
}

impl Geometry {
    /// How far inside the lane a vehicle at lateral offset `y` stays: the
    /// distance from its footprint's side to the lane's edge,
    /// `lane_width/2 - (|y| + width/2)` [m]; negative exactly when it
    /// departs the lane ([`Geometry::departs_lane`]). Non-increasing in
    /// `|y|`, so the margin of the largest `|y|` is the smallest margin.
    pub fn lane_margin(&self, y: f64) -> f64 {
        0.5 * self.lane_width - (y.abs() + 0.5 * self.width)
    }

    /// A vehicle at lateral offset `y` leaves the lane: its lane margin is
    /// below 0, `|Y| + width/2 > lane_width/2` (the same comparison: a
    /// difference of two floats is negative exactly when the first is the
    /// smaller; NaN departs neither way).
    pub fn departs_lane(&self, y: f64) -> bool {
        self.lane_margin(y) < 0.0
    }

    /// The footprint of a vehicle of this geometry at `(x, y)`, heading
    /// `theta`.
    pub fn footprint(&self, x: f64, y: f64, theta: f64) -> Footprint {
        Footprint {
            x,
            y,
            theta,
            half_length: 0.5 * self.length,
            half_width: 0.5 * self.width,
        }
    }

    /// [`Footprint::reach`] of two footprints of this geometry: beyond this
    /// centre distance they cannot overlap (the collision monitors' quick
    /// rejection, on the CPU and in the WGSL kernel).
    pub fn reach(&self) -> f64 {
        let f = self.footprint(0.0, 0.0, 0.0);
        f.reach(&f)
    }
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

/// A run's severity margins: how close it came to a collision, a lane
/// departure and too little progress. Each is below 0 exactly when the run
/// failed that way, but the collision margin, at or below 0 exactly then
/// (touching footprints collide; a vehicle on the lane's edge is in it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Margins {
    /// Smallest separation of two footprints at a diagnosis sample
    /// (`sim::supervisor::Monitor::min_separation`) [m]; `<= 0`: a collision.
    pub collision_m: f64,
    /// Smallest distance from a member's side to the lane's edge,
    /// `lane_width/2 - (max_abs_y + width/2)` [m]; `< 0`: a lane departure.
    pub lane_m: f64,
    /// `progress_ratio - min_progress` [-]; `< 0` (or NaN): too little
    /// progress.
    pub progress: f64,
}

impl Margins {
    /// The margins of a run whose monitors saw `min_separation` (the
    /// smallest [`Footprint::separation`]) and `max_abs_y` (the largest
    /// `|Y|` of a member), with the progress ratio `progress_ratio`.
    pub fn new(
        min_separation: f64,
        max_abs_y: f64,
        progress_ratio: f64,
        geometry: &Geometry,
        criteria: &MissionCriteria,
    ) -> Margins {
        Margins {
            collision_m: min_separation,
            lane_m: geometry.lane_margin(max_abs_y),
            progress: progress_ratio - criteria.min_progress,
        }
    }
}

/// What the string monitors saw of one vehicle while it was a platoon
/// member (not removed), at the diagnosis samples from the run's
/// `string_from` time on (`sim::Platoons::watch_string`): values of the
/// working precision, so that the CPU and the GPU agree where their
/// trajectories do.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct VehicleString {
    /// Largest `|s - s_ref|` of its gap `s` to the vehicle it follows [m];
    /// 0 where it followed nobody.
    pub peak_error: f64,
    /// Smallest and largest X speed [m/s]; `inf` and `-inf` where never
    /// watched.
    pub min_speed: f64,
    pub max_speed: f64,
    /// Smallest time to collision with the vehicle it follows, its bumper
    /// gap `s - length` (at least 0) over the closing speed, where it
    /// closes in [s]; `inf` where it never did.
    pub min_ttc: f64,
}

impl Default for VehicleString {
    fn default() -> Self {
        VehicleString {
            peak_error: 0.0,
            min_speed: f64::INFINITY,
            max_speed: f64::NEG_INFINITY,
            min_ttc: f64::INFINITY,
        }
    }
}

/// The X speeds the string monitors count as 0 are those below this in
/// magnitude [m/s]: the subnormal range of `f32`, which SIMD units and GPUs
/// may flush to zero (a vehicle at rest can carry such a speed), so that
/// every path watches the same speeds.
pub const SUBNORMAL_SPEED_M_S: f64 = f32::MIN_POSITIVE as f64;

/// The peak spacing error below which a vehicle is no denominator of the
/// spacing-error amplification [m]. The kernel resolves a gap to a unit in
/// the last place of `f32` (4.8e-7 m at the reference gap of 5 m), so a
/// ratio of errors of at least 1 mm is resolved within 5e-4; below, the
/// ratio is mostly rounding.
pub const AMPLIFICATION_FLOOR_M: f64 = 1e-3;

/// A run's string-stability and safety figures, from what its string
/// monitors saw of each vehicle (in platoon order).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StringMetrics {
    /// Largest peak spacing error of a follower [m] (0 without one).
    pub max_spacing_error_m: f64,
    /// Largest ratio of a vehicle's peak spacing error to the one of the
    /// vehicle before it in platoon order, over the vehicles whose
    /// predecessor's error reached [`AMPLIFICATION_FLOOR_M`]; NaN where
    /// none did. Above 1: the error grows down the platoon.
    pub amplification: f64,
    /// Smallest time to collision of a follower [s]; `inf` where no
    /// follower closed in on the vehicle it followed.
    pub min_ttc_s: f64,
    /// How far the last vehicle's speed fell below the lowest speed of the
    /// first (the leader's) [m/s], at least 0; NaN with one vehicle or
    /// where either was never watched.
    pub undershoot_m_s: f64,
    /// How far the last vehicle's speed rose above the highest speed of
    /// the first [m/s], at least 0; NaN as `undershoot_m_s`.
    pub overshoot_m_s: f64,
}

impl StringMetrics {
    /// The figures of one run from its vehicles' watches.
    pub fn of(w: &[VehicleString]) -> StringMetrics {
        let max_spacing_error_m = w.iter().map(|v| v.peak_error).fold(0.0, f64::max);
        let amplification = w
            .windows(2)
            .filter(|p| p[0].peak_error >= AMPLIFICATION_FLOOR_M)
            .map(|p| p[1].peak_error / p[0].peak_error)
            .fold(f64::NAN, f64::max);
        let min_ttc_s = w.iter().map(|v| v.min_ttc).fold(f64::INFINITY, f64::min);
        let (undershoot_m_s, overshoot_m_s) = match (w.first(), w.last()) {
            (Some(lead), Some(last))
                if w.len() > 1 && lead.min_speed.is_finite() && last.min_speed.is_finite() =>
            {
                (
                    (lead.min_speed - last.min_speed).max(0.0),
                    (last.max_speed - lead.max_speed).max(0.0),
                )
            }
            _ => (f64::NAN, f64::NAN),
        };
        StringMetrics {
            max_spacing_error_m,
            amplification,
            min_ttc_s,
            undershoot_m_s,
            overshoot_m_s,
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

    /// The distance between two separated rectangles: the least distance
    /// from a corner of one to an edge of the other.
    fn distance(a: &Footprint, b: &Footprint) -> f64 {
        let corners = |f: &Footprint| {
            let (s, c) = f.theta.sin_cos();
            [(1.0, 1.0), (1.0, -1.0), (-1.0, -1.0), (-1.0, 1.0)].map(|(i, j)| {
                (
                    f.x + i * f.half_length * c - j * f.half_width * s,
                    f.y + i * f.half_length * s + j * f.half_width * c,
                )
            })
        };
        let to_segment = |p: (f64, f64), a: (f64, f64), b: (f64, f64)| {
            let (vx, vy) = (b.0 - a.0, b.1 - a.1);
            let t = (((p.0 - a.0) * vx + (p.1 - a.1) * vy) / (vx * vx + vy * vy)).clamp(0.0, 1.0);
            ((p.0 - a.0 - t * vx).powi(2) + (p.1 - a.1 - t * vy).powi(2)).sqrt()
        };
        let one_way = |p: &Footprint, q: &Footprint| {
            let (cp, cq) = (corners(p), corners(q));
            cp.iter()
                .flat_map(|&x| (0..4).map(move |e| (x, e)))
                .map(|(x, e)| to_segment(x, cq[e], cq[(e + 1) % 4]))
                .fold(f64::INFINITY, f64::min)
        };
        one_way(a, b).min(one_way(b, a))
    }

    #[test]
    fn separation_is_the_gap_of_aligned_footprints() {
        // one behind the other: the bumper-to-bumper gap; side by side: the
        // gap between their sides; overlapping: minus the depth
        let a = fp(0.0, 0.0, 0.0);
        assert!((a.separation(&fp(2.5, 0.0, 0.0)) - 0.6).abs() < 1e-12);
        assert!((a.separation(&fp(-2.5, 0.0, 0.0)) - 0.6).abs() < 1e-12);
        assert!((a.separation(&fp(0.3, 1.5, 0.0)) - 0.3).abs() < 1e-12);
        assert!((a.separation(&fp(1.5, 0.0, 0.0)) + 0.4).abs() < 1e-12);
        assert!((a.separation(&a) + 1.2).abs() < 1e-12);
    }

    /// Over random pairs of poses: the separation is positive exactly when
    /// the separating-axis test finds no overlap, symmetric, and at most
    /// the distance between separated footprints.
    #[test]
    fn separation_agrees_with_the_overlap_test_and_bounds_the_distance() {
        let mut rng = crate::rng::RunRng::new(11, 0, 0);
        let mut u = |lo: f64, hi: f64| lo + (hi - lo) * rng.uniform_f64();
        let (mut apart, mut overlapping) = (0, 0);
        for _ in 0..20_000 {
            let a = fp(u(-1.0, 1.0), u(-1.0, 1.0), u(-3.2, 3.2));
            let b = fp(u(-4.0, 4.0), u(-3.0, 3.0), u(-3.2, 3.2));
            let s = a.separation(&b);
            assert_eq!(s.to_bits(), b.separation(&a).to_bits(), "{a:?} {b:?}");
            assert_eq!(not_above(s, 0.0), a.overlaps(&b), "{a:?} {b:?}: {s}");
            if s > 0.0 {
                apart += 1;
                let d = distance(&a, &b);
                assert!(s <= d + 1e-12, "{a:?} {b:?}: separation {s} > distance {d}");
            } else {
                overlapping += 1;
            }
        }
        // both sides of the boundary were exercised
        assert!(
            apart > 1000 && overlapping > 1000,
            "{apart} apart, {overlapping} overlapping"
        );
    }

    #[test]
    fn lane_margin_is_negative_exactly_when_the_vehicle_departs() {
        for g in [
            Geometry {
                length: 4.0,
                width: 1.2,
                lane_width: 3.5,
            },
            Geometry {
                length: 4.0,
                width: 1.8,
                lane_width: 3.5,
            },
        ] {
            for y in [
                f64::NAN,
                f64::INFINITY,
                f64::NEG_INFINITY,
                0.0,
                -0.0,
                1.15,
                -1.15,
            ] {
                assert_eq!(
                    g.departs_lane(y),
                    y.abs() + 0.5 * g.width > 0.5 * g.lane_width,
                    "{y}"
                );
            }
        }
        let g = Geometry {
            length: 4.0,
            width: 1.8,
            lane_width: 3.5,
        };
        assert!((g.lane_margin(0.0) - 0.85).abs() < 1e-15);
        assert!((g.lane_margin(-0.5) - 0.35).abs() < 1e-15);
        let mut rng = crate::rng::RunRng::new(12, 0, 0);
        for k in 0..20_000 {
            // around the edge at 0.85 m, and ulps of it
            let y = if k % 2 == 0 {
                0.85 + 0.01 * (rng.uniform_f64() - 0.5)
            } else {
                f64::from_bits(0.85f64.to_bits() + (k % 7) as u64 - 3)
            };
            let y = if k % 3 == 0 { -y } else { y };
            // the monitor's rule, written as docs/model.md states it
            assert_eq!(
                g.departs_lane(y),
                y.abs() + 0.5 * g.width > 0.5 * g.lane_width,
                "{y}"
            );
            assert_eq!(g.departs_lane(y), g.lane_margin(y) < 0.0, "{y}");
        }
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
    /// The figures follow their definitions: the amplification skips a
    /// predecessor below the floor, and is NaN where every one is; the
    /// speed excursions are against the first vehicle's range.
    #[test]
    fn string_metrics_follow_their_definitions() {
        let v = |e: f64, lo: f64, hi: f64, ttc: f64| VehicleString {
            peak_error: e,
            min_speed: lo,
            max_speed: hi,
            min_ttc: ttc,
        };
        let m = StringMetrics::of(&[
            v(0.0, 3.0, 6.0, f64::INFINITY),
            v(0.5, 2.9, 6.1, 4.0),
            v(0.0005, 2.8, 6.0, 9.0),
            v(0.4, 2.5, 6.3, 2.0),
        ]);
        assert_eq!(m.max_spacing_error_m, 0.5);
        // 0.0005/0.5 = 0.001; 0.4/0.0005 is not counted (below the floor)
        assert_eq!(m.amplification, 0.0005 / 0.5);
        assert_eq!(m.min_ttc_s, 2.0);
        assert!((m.undershoot_m_s - 0.5).abs() < 1e-12);
        assert!((m.overshoot_m_s - 0.3).abs() < 1e-12);
        let flat = StringMetrics::of(&[v(0.0, 6.0, 6.0, f64::INFINITY); 3]);
        assert!(flat.amplification.is_nan());
        assert_eq!((flat.undershoot_m_s, flat.overshoot_m_s), (0.0, 0.0));
        let one = StringMetrics::of(&[VehicleString::default()]);
        assert!(one.undershoot_m_s.is_nan() && one.amplification.is_nan());
        assert_eq!(one.min_ttc_s, f64::INFINITY);
        let unseen = StringMetrics::of(&[VehicleString::default(); 2]);
        assert!(unseen.undershoot_m_s.is_nan());
    }
}
