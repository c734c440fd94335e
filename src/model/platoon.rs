//! L2: the interdistance model between vehicles (the paper's Fig. 5).
//!
//! A follower keeps its gap to its predecessor through a virtual
//! spring-dashpot realised by its own motors:
//! `U_self = clamp(U_pred_cmd + K_s (s - s_ref) + B_s (Xdot_pred - Xdot_self), U_min, U_max)`.
//! The information bond is one-way: the follower never acts on its predecessor.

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
    pub fn steps(points: &[(f64, f64)]) -> Result<Self, String> {
        if points.is_empty() || points.len() > Self::MAX_POINTS {
            return Err(format!(
                "a lead profile needs 1 to {} points",
                Self::MAX_POINTS
            ));
        }
        if points[0].0 != 0.0 {
            return Err("a lead profile starts at t = 0".into());
        }
        if points
            .windows(2)
            .any(|w| w[1].0.is_nan() || w[1].0 <= w[0].0)
        {
            return Err("lead profile times must increase".into());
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
