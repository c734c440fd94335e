//! L1: one wheel drive, from the bond graph of the paper's Fig. 4(b).
//!
//! Electrical part: `L_m di/dt = U - R_m i - k w`;
//! mechanical part: `J_a dw/dt = k i - R_a w - tau`, `tau = rad F_l (+ tau_f)`;
//! tyre: slip R-elements `R_x`, `R_y` with friction-limited forces.
//! These functions are mirrored one-to-one by `shaders/model.wgsl`.

use crate::real::Arith;

/// Effective parameters of one wheel drive for the plant (after faults and
/// reconfiguration) or for the diagnoser (nominal, after reconfiguration).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WheelDrive<R> {
    pub r_m: R,
    pub l_m: R,
    pub k: R,
    pub r_a: R,
    pub j_a: R,
}

impl<R: Arith> WheelDrive<R> {
    pub fn from_params(m: &crate::model::MotorParams) -> Self {
        WheelDrive {
            r_m: R::c(m.r_m),
            l_m: R::c(m.l_m),
            k: R::c(m.k),
            r_a: R::c(m.r_a),
            j_a: R::c(m.j_a),
        }
    }
}

/// Slip speeds at wheel `(px, py)` with steering `alpha` (docs/model.md, "Tyre slip"):
/// returns `(x_s, y_s)`, longitudinal and lateral slip speed [m/s].
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn wheel_slip<R: Arith>(
    px: R,
    py: R,
    cos_a: R,
    sin_a: R,
    rad: R,
    vx: R,
    vy: R,
    r_yaw: R,
    w: R,
) -> (R, R) {
    // No fused multiply-add here: `rad w - x_w` cancels when the tyre rolls
    // (slip ~1e-3 of the speeds), which amplifies any rounding difference a
    // thousandfold, and a GPU whose `fma` is not fused (lavapipe's results
    // did not change when the WGSL used `fma`) would then disagree with the
    // CPU by 1e-4 of the tyre force.
    // velocity of the wheel centre, body frame
    let v_wx = vx - r_yaw * py;
    let v_wy = vy + r_yaw * px;
    // wheel frame
    let x_w = v_wx * cos_a + v_wy * sin_a;
    let y_w = -v_wx * sin_a + v_wy * cos_a;
    (rad * w - x_w, -y_w)
}

/// Friction-limited slip R-element: `F = Fmax tanh(C slip / Fmax)`, with
/// `c_over_fmax = C / Fmax` precomputed.
#[inline(always)]
pub fn tyre_force<R: Arith>(fmax: R, c_over_fmax: R, slip: R) -> R {
    fmax * (c_over_fmax * slip).tanh()
}

/// Smooth sign used by the extra load torque of a `tau` fault (rad/s scale 1).
#[inline(always)]
pub fn drag_sign<R: Arith>(w: R) -> R {
    w.tanh()
}

/// Wheel state derivatives `(di/dt, dw/dt)` from the two 1-junctions of Fig. 4(b).
///
/// `u` is the applied voltage, `f_l` the tyre's longitudinal force, `tau_f`
/// an extra load torque (fault), already signed against the rotation;
/// `inv_l_m = 1 / L_m`, `inv_j_a = 1 / J_a` of `d`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn wheel_derivatives<R: Arith>(
    d: &WheelDrive<R>,
    inv_l_m: R,
    inv_j_a: R,
    u: R,
    i: R,
    w: R,
    rad: R,
    f_l: R,
    tau_f: R,
) -> (R, R) {
    // L_m di/dt = U - R_m i - k w
    let di = (-d.k).mul_add(w, (-d.r_m).mul_add(i, u)) * inv_l_m;
    // J_a dw/dt = k i - R_a w - rad F_l - tau_f
    let dw = ((-rad).mul_add(f_l, (-d.r_a).mul_add(w, d.k * i)) - tau_f) * inv_j_a;
    (di, dw)
}
