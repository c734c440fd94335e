//! L2: the interdistance model between vehicles (the paper's Fig. 5).
//!
//! A follower keeps its gap to its predecessor through a virtual
//! spring-dashpot realised by its own motors:
//! `U_self = clamp(U_pred_cmd + K_s (s - s_ref) + B_s (Xdot_pred - Xdot_self), U_min, U_max)`.
//! The information bond is one-way: the follower never acts on its predecessor.
//!
//! The vehicle a follower keeps its gap to is what its forward range sensor
//! sees ([`sees`]): the nearest vehicle ahead of it in `X`, within the
//! sensor's reach, that is, as the follower itself, a platoon member
//! [`in_lane`] or, whatever it is, in the follower's own path (a removed
//! vehicle still in front of it, a member that left the lane in front of
//! it). A vehicle that sees nobody
//! drives on the leader's profile, as the leader does. `U_pred_cmd` is that
//! vehicle's command as broadcast over the vehicle-to-vehicle link at the
//! previous step, as a four-wheel voltage ([`feed_forward`]); a vehicle that
//! is not a platoon member broadcasts nothing, and is followed with the
//! back-EMF voltage of its speed, `k/rad Xdot_pred`, in its place.
//! Optionally, every member steers its front wheels to keep the lane
//! ([`LateralControl`]).

use crate::Invalid;

/// Constants of the interdistance law in the working precision.
#[derive(Debug, Clone, Copy)]
pub struct Interdistance<R> {
    pub s_ref: R,
    pub k_s: R,
    pub b_s: R,
    pub u_min: R,
    pub u_max: R,
}

impl<R: crate::real::Arith> Interdistance<R> {
    pub fn from_params(p: &crate::model::PlatoonParams) -> Self {
        Interdistance {
            s_ref: R::c(p.s_ref),
            k_s: R::c(p.k_s),
            b_s: R::c(p.b_s),
            u_min: R::c(p.u_min),
            u_max: R::c(p.u_max),
        }
    }
}

/// The follower's commanded voltage (the paper's `U^{i+1} = f(U^{i-1})`).
#[inline(always)]
pub fn follower_voltage<R: crate::real::Arith>(
    law: &Interdistance<R>,
    u_pred_cmd: R,
    gap: R,
    xdot_pred: R,
    xdot_self: R,
) -> R {
    let u = law.b_s.mul_add(
        xdot_pred - xdot_self,
        law.k_s.mul_add(gap - law.s_ref, u_pred_cmd),
    );
    u.clamp_to(law.u_min, law.u_max)
}

/// Whether a vehicle at lateral offset `y` is in the lane, for the
/// followers' range sensors: some of its footprint is on the lane,
/// `|Y| - width/2 < lane_width/2`, evaluated in the working precision on the
/// sampled (rounded) state, with `half_width` and `half_lane_width` the
/// constants rounded once (`R::c(0.5 * width)`, as the SIMD kernel and the
/// WGSL kernel's `in_lane` do). A vehicle is lost to its follower only once
/// it has left the lane entirely (a follower that let go of a vehicle still
/// half in its lane would drive into it); the mission's lane-departure
/// monitor (`mission::Geometry::departs_lane`) fires earlier, as soon as any of it
/// crosses the lane's edge.
#[inline(always)]
pub fn in_lane<R: crate::real::Arith + PartialOrd>(
    y: R,
    half_width: R,
    half_lane_width: R,
) -> bool {
    y.abs() - half_width < half_lane_width
}

/// Whether a vehicle's forward range sensor sees another one: the other is
/// ahead in `X` (`gap = X_other - X_self > 0`, centre to centre) within
/// the sensor's reach `range`, and either both are platoon members in the
/// lane (`members`: neither removed, both [`in_lane`]: the sensor looks
/// along the lane) or the other, whatever it is, is in the vehicle's own
/// path, the two footprints overlapping across the road (`|Y_other -
/// Y_self| < width`). Evaluated in the working precision on the sampled
/// state; a NaN is seen by nobody. Of the vehicles a sensor sees, the
/// nearest (the smallest gap; the first in platoon order on a tie) is
/// followed.
#[inline(always)]
pub fn sees<R: crate::real::Arith + PartialOrd>(
    gap: R,
    dy: R,
    members: bool,
    range: R,
    width: R,
) -> bool {
    gap > R::c(0.0) && gap <= range && (members || dy.abs() < width)
}

/// The predecessor's command as the voltage that drives four wheels the way
/// its command drives its own: with `missing = freed / 4` of its wheels
/// freed, `U_pred + missing (k/rad Xdot_pred - U_pred)`, so that at equal
/// speed the follower's four motors deliver the torque of the
/// predecessor's driven ones (`(4 - freed)(U_pred - k w) = 4 (U_ff - k w)`,
/// `w = Xdot_pred / rad`, tyre slip neglected). `k_over_rad` is the nominal
/// `k / rad` [V s/m]. With no wheel freed it is `U_pred` itself (bit for bit).
#[inline(always)]
pub fn feed_forward<R: crate::real::Arith>(
    u_pred_cmd: R,
    missing: R,
    k_over_rad: R,
    xdot_pred: R,
) -> R {
    missing.mul_add(k_over_rad * xdot_pred - u_pred_cmd, u_pred_cmd)
}

/// The optional lane keeping of every platoon member (off by default): the
/// front wheels steer by `alpha = clamp(-(k_y Y + k_theta theta), -max_steer,
/// max_steer)` from the sampled lateral offset `Y` and heading `theta`. A
/// removed vehicle does not keep the lane (it steers `alpha_e` out of it).
/// Defaults: a critically damped lateral mode of about 1.2 rad/s at the
/// cruise speed (bicycle model: `Y'' = v^2/(a+b) alpha`; 6 m/s, `a + b` =
/// 1.2 m), saturated at `alpha_e`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LateralControl {
    /// Gain on the lateral offset [rad/m].
    pub k_y: f64,
    /// Gain on the heading [rad/rad].
    pub k_theta: f64,
    /// Steering limit [rad].
    pub max_steer: f64,
}

impl Default for LateralControl {
    fn default() -> Self {
        LateralControl {
            k_y: 0.05,
            k_theta: 0.5,
            max_steer: 0.1,
        }
    }
}

impl LateralControl {
    /// Checks the gains; the message names the key.
    pub fn validate(&self) -> Result<(), Invalid> {
        for (name, x) in [("k_y", self.k_y), ("k_theta", self.k_theta)] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(Invalid::new(
                    name,
                    format!("{name} must be a non-negative number, got {x}"),
                ));
            }
        }
        let m = self.max_steer;
        if !(m.is_finite() && m > 0.0 && m < std::f64::consts::FRAC_PI_2) {
            return Err(Invalid::new(
                "max_steer",
                format!("max_steer must be a number of radians in (0, pi/2), got {m}"),
            ));
        }
        Ok(())
    }
}

/// [`LateralControl`] in the working precision.
#[derive(Debug, Clone, Copy)]
pub struct LateralGains<R> {
    pub k_y: R,
    pub k_theta: R,
    pub max_steer: R,
}

impl<R: crate::real::Arith> LateralGains<R> {
    pub fn from_control(c: &LateralControl) -> Self {
        LateralGains {
            k_y: R::c(c.k_y),
            k_theta: R::c(c.k_theta),
            max_steer: R::c(c.max_steer),
        }
    }
}

/// The lane-keeping steering angle of the front wheels [rad].
#[inline(always)]
pub fn lane_keeping_steer<R: crate::real::Arith>(g: &LateralGains<R>, y: R, theta: R) -> R {
    (-g.k_y.mul_add(y, g.k_theta * theta)).clamp_to(-g.max_steer, g.max_steer)
}

/// The leader's voltage profile `U_lead(t)`: piecewise constant, at most
/// [`LeadProfile::MAX_POINTS`] breakpoints, so that it is `Copy` and the step
/// allocates nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeadProfile {
    n: usize,
    t: [f64; Self::MAX_POINTS],
    u: [f64; Self::MAX_POINTS],
}

impl LeadProfile {
    pub const MAX_POINTS: usize = 8;

    /// Constant voltage from t = 0.
    pub fn constant(u: f64) -> Self {
        Self::steps(&[(0.0, u)]).expect("one point")
    }

    /// `(t_k, U_k)`: `U(t) = U_k` for `t_k <= t < t_{k+1}`; times increasing, first at 0.
    pub fn steps(points: &[(f64, f64)]) -> Result<Self, Invalid> {
        let invalid = |m: String| Invalid::new("lead.profile", m);
        if points.is_empty() || points.len() > Self::MAX_POINTS {
            return Err(invalid(format!(
                "a lead profile needs 1 to {} points",
                Self::MAX_POINTS
            )));
        }
        if points[0].0 != 0.0 {
            return Err(invalid("a lead profile starts at t = 0".into()));
        }
        if points
            .windows(2)
            .any(|w| w[1].0.is_nan() || w[1].0 <= w[0].0)
        {
            return Err(invalid("lead profile times must increase".into()));
        }
        let mut p = LeadProfile {
            n: points.len(),
            t: [0.0; Self::MAX_POINTS],
            u: [0.0; Self::MAX_POINTS],
        };
        for (k, &(t, u)) in points.iter().enumerate() {
            p.t[k] = t;
            p.u[k] = u;
        }
        Ok(p)
    }

    /// `U_lead(t)`.
    #[inline(always)]
    pub fn voltage(&self, t: f64) -> f64 {
        let mut u = self.u[0];
        for k in 1..self.n {
            if t >= self.t[k] {
                u = self.u[k];
            }
        }
        u
    }

    pub fn points(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        (0..self.n).map(|k| (self.t[k], self.u[k]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::Geometry;

    /// Over a sweep of offsets: symmetric, lost only beyond `(lane + width)/2`
    /// (within the rounding), and consistent with the departure monitor: a
    /// vehicle wholly in the lane is tracked, one that is not tracked has
    /// departed.
    #[test]
    fn in_lane_is_some_of_the_footprint_on_the_lane() {
        let (w, lw) = (1.2, 3.5);
        let g = Geometry {
            length: 4.0,
            width: w,
            lane_width: lw,
        };
        let edge = 0.5 * (lw + w);
        for k in -60_000..=60_000 {
            let y = k as f64 * 1e-4;
            let a = in_lane(y, 0.5 * w, 0.5 * lw);
            assert_eq!(a, in_lane(-y, 0.5 * w, 0.5 * lw), "{y}");
            if (y.abs() - edge).abs() > 1e-9 {
                assert_eq!(a, y.abs() < edge, "{y}");
            }
            // f32 agrees but within its rounding of the edge
            if (y.abs() - edge).abs() > 1e-6 {
                let a32 = in_lane(y as f32, (0.5 * w) as f32, (0.5 * lw) as f32);
                assert_eq!(a, a32, "f32 {y}");
            }
            if !g.departs_lane(y) {
                assert!(a, "{y}: wholly in the lane but lost");
            }
            if !a {
                assert!(g.departs_lane(y), "{y}");
            }
        }
        assert!(!in_lane(f64::NAN, 0.6, 1.75));
    }

    #[test]
    fn feed_forward_is_the_predecessors_effective_drive() {
        let k_over_rad = 2.4 / 0.3;
        let mut rng = crate::rng::RunRng::new(3, 0, 0);
        for _ in 0..10_000 {
            let u = 144.0 * rng.uniform_f64() - 72.0;
            let xd = 10.0 * rng.uniform_f64();
            // no wheel freed: the command itself, bit for bit
            assert_eq!(feed_forward(u, 0.0, k_over_rad, xd).to_bits(), u.to_bits());
            let (u32_, xd32) = (u as f32, xd as f32);
            assert_eq!(
                feed_forward(u32_, 0.0, k_over_rad as f32, xd32).to_bits(),
                u32_.to_bits()
            );
            // driven wheels x (U - k w) equal at the same speed
            for freed in 1..=4 {
                let ff = feed_forward(u, 0.25 * freed as f64, k_over_rad, xd);
                let bemf = k_over_rad * xd;
                let lhs = (4 - freed) as f64 * (u - bemf);
                let rhs = 4.0 * (ff - bemf);
                assert!((lhs - rhs).abs() < 1e-12 * (1.0 + lhs.abs()), "{lhs} {rhs}");
            }
        }
    }

    #[test]
    fn lane_keeping_steers_back_to_the_centre_and_saturates() {
        let c = LateralControl::default();
        let g = LateralGains::<f64>::from_control(&c);
        assert_eq!(lane_keeping_steer(&g, 0.0, 0.0), 0.0);
        for k in -500..=500 {
            let y = k as f64 * 0.02;
            for theta in [-0.3, -0.01, 0.0, 0.01, 0.3] {
                let a = lane_keeping_steer(&g, y, theta);
                assert!(a.abs() <= c.max_steer, "{y} {theta}: {a}");
                let raw = -(c.k_y * y + c.k_theta * theta);
                if raw.abs() < c.max_steer {
                    assert!((a - raw).abs() < 1e-15, "{y} {theta}");
                } else {
                    assert_eq!(a, c.max_steer.copysign(raw), "{y} {theta}");
                }
            }
        }
        // left of the centre (Y > 0), heading straight: steer right (alpha < 0)
        assert!(lane_keeping_steer(&g, 0.5, 0.0) < 0.0);
    }

    #[test]
    fn lateral_gains_are_validated() {
        assert!(LateralControl::default().validate().is_ok());
        let bad = [
            (f64::NAN, 0.5, 0.1, "k_y"),
            (-0.1, 0.5, 0.1, "k_y"),
            (0.05, f64::INFINITY, 0.1, "k_theta"),
            (0.05, -1.0, 0.1, "k_theta"),
            (0.05, 0.5, 0.0, "max_steer"),
            (0.05, 0.5, -0.1, "max_steer"),
            (0.05, 0.5, 1.6, "max_steer"),
            (0.05, 0.5, f64::NAN, "max_steer"),
        ];
        for (k_y, k_theta, max_steer, key) in bad {
            let e = LateralControl {
                k_y,
                k_theta,
                max_steer,
            }
            .validate()
            .unwrap_err();
            assert!(e.message.starts_with(key), "{e}");
            assert_eq!(e.key, key);
        }
    }
}
