//! The two ARRs of each wheel (the paper's equations (5) and (6)), evaluated
//! in integral form over a diagnosis window `[t0, t0 + T]` from sampled
//! measurements only:
//!
//! - ARR1: `r1 = (1/T) [ int U_cmd - R_m int i - L_m (i(t0+T) - i(t0)) - k int w ]`
//! - ARR2: `r2 = (1/T) [ k int i - R_a int w - J_a (w(t0+T) - w(t0)) - rad int F_l ]`
//!
//! The integral form avoids differentiating measured signals; integrals are
//! trapezoidal over the sensor samples (one per integration step), `U_cmd` is
//! held over each step (it is what the controller commanded). `F_l` is the tyre
//! model evaluated on the measured wheel speed and body velocity. Nothing here
//! reads the simulator's derivatives. Mirrored by `shaders/fdi.wgsl`.

use crate::model::wheel::{tyre_force, wheel_slip, WheelDrive};
use crate::real::Arith;

/// One sensor sample of one wheel, with what the diagnoser knows besides.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Measurement<R> {
    /// Measured current [A].
    pub i: R,
    /// Measured wheel speed [rad/s].
    pub w: R,
    /// Longitudinal tyre force from the tyre model on measured signals [N].
    pub f_l: R,
}

/// Tyre force the diagnoser attributes to wheel `(px, py)`: `F_l(x_s)` from the
/// measured wheel speed and the inertial sensor's `vx, vy, r`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn estimated_tyre_force<R: Arith>(
    fmax: R,
    c_x_over_fmax: R,
    px: R,
    py: R,
    cos_a: R,
    sin_a: R,
    rad: R,
    vx: R,
    vy: R,
    r_yaw: R,
    w_meas: R,
) -> R {
    let (xs, _) = wheel_slip(px, py, cos_a, sin_a, rad, vx, vy, r_yaw, w_meas);
    tyre_force(fmax, c_x_over_fmax, xs)
}

/// Running integrals of one wheel over the current diagnosis window.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ArrWindow<R> {
    pub int_u: R,
    pub int_i: R,
    pub int_w: R,
    pub int_fl: R,
    /// Sample at the window start.
    pub start: Measurement<R>,
    /// Latest sample.
    pub last: Measurement<R>,
    /// Window length so far [s].
    pub span: R,
}

impl<R: Arith> ArrWindow<R> {
    /// Opens a window at sample `m`.
    pub fn open(m: Measurement<R>) -> Self {
        ArrWindow {
            start: m,
            last: m,
            ..Default::default()
        }
    }

    /// Opens the next window at the latest sample, in place
    /// (`*self = ArrWindow::open(self.last)`).
    #[inline(always)]
    pub fn reopen(&mut self) {
        let zero = R::default();
        self.int_u = zero;
        self.int_i = zero;
        self.int_w = zero;
        self.int_fl = zero;
        self.start = self.last;
        self.span = zero;
    }

    /// Adds one step of length `dt`: `u_cmd` held over it, `m` the new sample.
    #[inline(always)]
    pub fn accumulate(&mut self, dt: R, u_cmd: R, m: Measurement<R>) {
        let h = dt * R::c(0.5);
        self.int_u = dt.mul_add(u_cmd, self.int_u);
        self.int_i = h.mul_add(self.last.i + m.i, self.int_i);
        self.int_w = h.mul_add(self.last.w + m.w, self.int_w);
        self.int_fl = h.mul_add(self.last.f_l + m.f_l, self.int_fl);
        self.last = m;
        self.span += dt;
    }

    /// `(r1, r2)` over the window with the diagnoser's model `d` (nominal
    /// parameters, `k = 0` for a freed wheel) and wheel radius `rad`.
    #[inline(always)]
    pub fn residuals(&self, d: &WheelDrive<R>, rad: R) -> (R, R) {
        let inv_t = R::c(1.0) / self.span;
        // ARR1: U - R_m i - L_m di/dt - k w = 0
        let r1 = (self.int_u
            - d.r_m * self.int_i
            - d.l_m * (self.last.i - self.start.i)
            - d.k * self.int_w)
            * inv_t;
        // ARR2: k i - R_a w - J_a dw/dt - tau = 0, tau = rad F_l
        let r2 = (d.k * self.int_i
            - d.r_a * self.int_w
            - d.j_a * (self.last.w - self.start.w)
            - rad * self.int_fl)
            * inv_t;
        (r1, r2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reopen_is_open_at_the_last_sample() {
        let m0 = Measurement {
            i: 1.0f32,
            w: 2.0,
            f_l: 3.0,
        };
        let mut w = ArrWindow::open(m0);
        for k in 1..5 {
            let m = Measurement {
                i: k as f32,
                w: 0.5 * k as f32,
                f_l: -(k as f32),
            };
            w.accumulate(1e-3, 60.0, m);
        }
        let mut r = w;
        r.reopen();
        assert_eq!(r, ArrWindow::open(w.last));
    }
}
