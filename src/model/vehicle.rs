//! L1/L2: the vehicle body of the paper's Fig. 4(a) with its four wheels.
//!
//! State (14 per vehicle): currents `i_1..i_4`, wheel speeds `w_1..w_4`, body
//! velocities `vx, vy, r` (body frame) and pose `X, Y, theta` (road frame).
//! Every state is kept as an exact coarse part plus a small remainder so that
//! `f32` keeps centimetre accuracy over kilometres (see [`SplitState`]).

use super::wheel::{drag_sign, tyre_force, wheel_derivatives, wheel_slip, WheelDrive};
use crate::real::Arith;

/// Number of states of one vehicle.
pub const NS: usize = 14;
/// Index of `i_j` (j = 0..4).
pub const I0: usize = 0;
/// Index of `w_j` (j = 0..4).
pub const W0: usize = 4;
pub const VX: usize = 8;
pub const VY: usize = 9;
pub const YAW: usize = 10;
pub const X: usize = 11;
pub const Y: usize = 12;
pub const THETA: usize = 13;

/// Runs `$body` with `$n` = 0, 1, ..., `NS - 1`, written out.
///
/// For the loops over the state in the integrator's hot path: written as a
/// `for` loop over `[Lanes; NS]`, LLVM unrolls the inner loop over the lanes
/// and then vectorises the loop over the states, with gathers and scatters
/// (4x slower); written out, each statement vectorises along the lanes.
#[macro_export]
macro_rules! each_state {
    ($n:ident => $body:expr) => {
        $crate::each_state!(@ $n, $body; 0 1 2 3 4 5 6 7 8 9 10 11 12 13)
    };
    (@ $n:ident, $body:expr; $($i:literal)*) => {{
        const _: () = assert!($crate::model::vehicle::NS == 14);
        $( { let $n: usize = $i; $body; } )*
    }};
}

/// Runs `$body` with `$j` = 0, 1, 2, 3 (the wheels), written out.
///
/// For the same reason as [`each_state!`]: a `for j in 0..4` over lane
/// vectors gets vectorised along the wheels, with 4-wide gathers and
/// scatters, instead of along the lanes.
#[macro_export]
macro_rules! each_wheel {
    ($j:ident => $body:expr) => {
        $crate::each_wheel!(@ $j, $body; 0 1 2 3)
    };
    (@ $j:ident, $body:expr; $($i:literal)*) => {{
        $( { let $j: usize = $i; $body; } )*
    }};
}

/// Axle partner of each wheel (0-based): 1<->2, 3<->4 in the paper's numbering.
pub const AXLE_PARTNER: [usize; 4] = [1, 0, 3, 2];

/// Geometry and tyre constants of a vehicle, in the working precision.
#[derive(Debug, Clone, Copy)]
pub struct VehicleConsts<R> {
    pub mass: R,
    pub yaw_inertia: R,
    /// Wheel positions in the body frame: `(a, c), (a, -c), (-b, c), (-b, -c)`.
    pub px: [R; 4],
    pub py: [R; 4],
    pub rad: R,
    /// `Fmax = mu m g / 4`.
    pub fmax: R,
    pub c_x: R,
    pub c_y: R,
    /// `c_rr m g`.
    pub f_roll: R,
    pub c_aero: R,
    pub v_eps: R,
    /// Reciprocals and ratios, rounded once from `f64`: the step multiplies
    /// where the equations divide by a constant.
    pub inv_mass: R,
    pub inv_yaw_inertia: R,
    /// `C_x / Fmax`, `C_y / Fmax`.
    pub c_x_over_fmax: R,
    pub c_y_over_fmax: R,
    pub inv_v_eps: R,
}

impl<R: Arith> VehicleConsts<R> {
    pub fn from_params(v: &crate::model::VehicleParams) -> Self {
        let c = R::c;
        VehicleConsts {
            mass: c(v.mass),
            yaw_inertia: c(v.yaw_inertia),
            px: [c(v.a), c(v.a), c(-v.b), c(-v.b)],
            py: [c(v.c), c(-v.c), c(v.c), c(-v.c)],
            rad: c(v.wheel_radius),
            fmax: c(v.mu * v.mass * v.g / 4.0),
            c_x: c(v.c_x),
            c_y: c(v.c_y),
            f_roll: c(v.c_rr * v.mass * v.g),
            c_aero: c(v.c_aero),
            v_eps: c(v.v_eps),
            inv_mass: c(1.0 / v.mass),
            inv_yaw_inertia: c(1.0 / v.yaw_inertia),
            c_x_over_fmax: c(v.c_x / (v.mu * v.mass * v.g / 4.0)),
            c_y_over_fmax: c(v.c_y / (v.mu * v.mass * v.g / 4.0)),
            inv_v_eps: c(1.0 / v.v_eps),
        }
    }
}

/// Inputs that are held constant over one integration step.
#[derive(Debug, Clone, Copy)]
pub struct VehicleInputs<R> {
    /// Effective plant parameters per wheel (faults and freed wheels applied).
    pub drive: [WheelDrive<R>; 4],
    /// Applied voltage per wheel [V].
    pub u: [R; 4],
    /// Extra load torque magnitude per wheel (`tau` fault) [N m].
    pub tau_f: [R; 4],
    /// Steering angle per wheel [rad], with its cosine and sine.
    pub alpha: [R; 4],
    pub cos_alpha: [R; 4],
    pub sin_alpha: [R; 4],
    /// `1 / L_m` and `1 / J_a` of `drive`, once per step instead of per stage.
    pub inv_l_m: [R; 4],
    pub inv_j_a: [R; 4],
}

impl<R: Arith> VehicleInputs<R> {
    /// Every wheel with the parameters `drive` and the voltage `u`, no
    /// extra load torque, the wheels straight; the reciprocals set.
    pub fn straight(drive: WheelDrive<R>, u: R) -> Self {
        let (zero, one) = (R::c(0.0), R::c(1.0));
        let mut inp = VehicleInputs {
            drive: [drive; 4],
            u: [u; 4],
            tau_f: [zero; 4],
            alpha: [zero; 4],
            cos_alpha: [one; 4],
            sin_alpha: [zero; 4],
            inv_l_m: [zero; 4],
            inv_j_a: [zero; 4],
        };
        inp.update_reciprocals();
        inp
    }

    /// Which wheels have an extra load torque (`tau_f` non-zero in some
    /// lane): [`vehicle_derivatives_with`] evaluates its `tanh` only there.
    /// Constant over a step, so a step asks once, not in every RK4 stage.
    #[inline(always)]
    pub fn tau_wheels(&self) -> [bool; 4] {
        std::array::from_fn(|j| self.tau_f[j].any_nonzero())
    }

    /// Sets `inv_l_m` and `inv_j_a` from `drive`.
    #[inline(always)]
    pub fn update_reciprocals(&mut self) {
        crate::each_wheel!(j => {
            self.inv_l_m[j] = R::c(1.0) / self.drive[j].l_m;
            self.inv_j_a[j] = R::c(1.0) / self.drive[j].j_a;
        });
    }
}

/// Rolling plus aerodynamic resistance, smooth through zero speed.
#[inline(always)]
pub fn resistance<R: Arith>(vc: &VehicleConsts<R>, vx: R) -> R {
    vc.f_roll
        .mul_add((vx * vc.inv_v_eps).tanh(), vc.c_aero * vx * vx.abs())
}

/// Tyre forces of wheel `j`: `(F_l, F_c, x_s, y_s)`.
#[inline(always)]
pub fn wheel_tyre<R: Arith>(
    vc: &VehicleConsts<R>,
    inp: &VehicleInputs<R>,
    s: &[R; NS],
    j: usize,
) -> (R, R, R, R) {
    let (xs, ys) = wheel_slip(
        vc.px[j],
        vc.py[j],
        inp.cos_alpha[j],
        inp.sin_alpha[j],
        vc.rad,
        s[VX],
        s[VY],
        s[YAW],
        s[W0 + j],
    );
    (
        tyre_force(vc.fmax, vc.c_x_over_fmax, xs),
        tyre_force(vc.fmax, vc.c_y_over_fmax, ys),
        xs,
        ys,
    )
}

/// Right-hand side of the 14 vehicle equations (docs/model.md).
#[inline(always)]
pub fn vehicle_derivatives<R: Arith>(
    vc: &VehicleConsts<R>,
    inp: &VehicleInputs<R>,
    s: &[R; NS],
) -> [R; NS] {
    vehicle_derivatives_with(vc, inp, inp.tau_wheels(), s)
}

/// [`vehicle_derivatives`] with `tau_on = inp.tau_wheels()` given, for an
/// integrator that evaluates several stages with the same inputs (on 32
/// lanes the test is a compare and a mask reduction per wheel: made in
/// every stage, about 9 % of the micro-ops on the 512-bit arithmetic ports
/// of the SIMD kernel's vehicle loop, in llvm-mca's model of it).
#[inline(always)]
pub fn vehicle_derivatives_with<R: Arith>(
    vc: &VehicleConsts<R>,
    inp: &VehicleInputs<R>,
    tau_on: [bool; 4],
    s: &[R; NS],
) -> [R; NS] {
    debug_assert_eq!(tau_on, inp.tau_wheels());
    let mut ds = [R::c(0.0); NS];
    let (mut fx, mut fy, mut mz) = (R::c(0.0), R::c(0.0), R::c(0.0));
    crate::each_wheel!(j => {
        let (f_l, f_c, _, _) = wheel_tyre(vc, inp, s, j);
        let w = s[W0 + j];
        // the extra torque of a `tau` fault: its tanh only where there is one
        let tau_f = if tau_on[j] {
            inp.tau_f[j].where_nonzero(inp.tau_f[j] * drag_sign(w))
        } else {
            R::c(0.0)
        };
        let (di, dw) = wheel_derivatives(
            &inp.drive[j],
            inp.inv_l_m[j],
            inp.inv_j_a[j],
            inp.u[j],
            s[I0 + j],
            w,
            vc.rad,
            f_l,
            tau_f,
        );
        ds[I0 + j] = di;
        ds[W0 + j] = dw;
        // wheel frame -> body frame
        let (ca, sa) = (inp.cos_alpha[j], inp.sin_alpha[j]);
        let f_xj = f_l.mul_add(ca, -(f_c * sa));
        let f_yj = f_l.mul_add(sa, f_c * ca);
        fx += f_xj;
        fy += f_yj;
        mz = vc.px[j].mul_add(f_yj, (-vc.py[j]).mul_add(f_xj, mz));
    });
    let (vx, vy, r) = (s[VX], s[VY], s[YAW]);
    // m (dvx/dt - vy r) = sum F_x - F_res ;  m (dvy/dt + vx r) = sum F_y ;  J dr/dt = sum M
    ds[VX] = (fx - resistance(vc, vx)).mul_add(vc.inv_mass, vy * r);
    ds[VY] = fy.mul_add(vc.inv_mass, -(vx * r));
    ds[YAW] = mz * vc.inv_yaw_inertia;
    let (st, ct) = s[THETA].sin_cos();
    ds[X] = vx.mul_add(ct, -(vy * st));
    ds[Y] = vx.mul_add(st, vy * ct);
    ds[THETA] = r;
    ds
}

/// A state kept as `hi + lo` so that `f32` neither stagnates nor drifts.
///
/// A slow mode integrated with a small step adds increments far below the
/// state's own rounding unit (speed 6.5 m/s, `dt / tau_v ~ 4e-4`): plain `f32`
/// stops moving once `(v_inf - v) dt / tau_v < ulp(v) / 2`, a 7e-4 m/s bias,
/// and positions lose centimetres over kilometres. Here `hi` holds exact
/// multiples of [`SplitState::QUANTUM`] and the increments go into the small
/// remainder `lo`; [`SplitState::fold`] moves whole quanta with `floor`, which
/// is exact and which no compiler may reassociate away (unlike Kahan
/// summation). For `f64` the same code is merely harmless.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplitState<R> {
    pub hi: [R; NS],
    pub lo: [R; NS],
}

impl<R: Arith> SplitState<R> {
    /// `2^-6`: `hi` stays exact in `f32` up to `2^18` (262 km, 262144 A, ...).
    pub const QUANTUM: f64 = 1.0 / 64.0;

    pub fn new(s: &[R; NS]) -> Self {
        let mut out = SplitState {
            hi: [R::c(0.0); NS],
            lo: *s,
        };
        out.fold();
        out
    }

    /// The state, rounded to the working precision.
    #[inline(always)]
    pub fn value(&self) -> [R; NS] {
        let mut s = self.hi;
        crate::each_state!(n => s[n] += self.lo[n]);
        s
    }

    /// Moves whole quanta from `lo` to `hi`.
    #[inline(always)]
    pub fn fold(&mut self) {
        let q = R::c(Self::QUANTUM);
        let inv_q = R::c(1.0 / Self::QUANTUM);
        crate::each_state!(n => {
            let whole = (self.lo[n] * inv_q).floor() * q;
            self.hi[n] += whole;
            self.lo[n] -= whole;
        });
    }
}

impl<R: crate::real::Real> SplitState<R> {
    /// Entry `n` in `f64`, without rounding.
    pub fn exact(&self, n: usize) -> f64 {
        self.hi[n].f64() + self.lo[n].f64()
    }
}

/// Speed of a vehicle along the road's X axis [m/s].
#[inline(always)]
pub fn x_speed<R: Arith>(s: &[R; NS]) -> R {
    // one sin_cos, not a sin and a cos (the counted FLOPs are what runs)
    let (st, ct) = s[THETA].sin_cos();
    s[VX].mul_add(ct, -(s[VY] * st))
}
