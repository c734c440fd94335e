// S_m: the vehicle model, mirroring src/model/wheel.rs, src/model/vehicle.rs,
// src/model/platoon.rs and src/sim/integrator.rs function by function, in f32
// (the CPU backend's precision). Library file: no bindings, no entry point.
//
// The campaign's constants (VehicleConsts, the nominal WheelDrive, the
// Interdistance law) are passed as arguments, as in Rust: the kernel reads
// them from the campaign buffer, which the host fills with the exact f32
// values the Rust model rounds (`R::c(x)` = `x as f32`).
//
// The transcendental functions are our own (m_exp, m_tanh, m_sin_cos): WGSL
// leaves their accuracy loose (and `tanh` of a large argument is NaN on some
// drivers), while these are within a couple of ulp of the libm the Rust
// model calls, on every adapter.

// State indices (src/model/vehicle.rs).
const NS: u32 = 14u;
const I0: u32 = 0u;
const W0: u32 = 4u;
const VX: u32 = 8u;
const VY: u32 = 9u;
const YAW: u32 = 10u;
const X: u32 = 11u;
const Y: u32 = 12u;
const THETA: u32 = 13u;
// SplitState::QUANTUM = 2^-6 and its inverse (both exact).
const SPLIT_QUANTUM: f32 = 0.015625;
const SPLIT_INV_QUANTUM: f32 = 64.0;

// ---- transcendental functions (cephes single precision) ----

// exp(x) for |x| <= 88: Cody-Waite reduction x = n ln2 + r, a degree-7
// polynomial on |r| <= ln2 / 2, then 2^n (exact).
fn m_exp(x_in: f32) -> f32 {
    let x0 = clamp(x_in, -87.0, 88.0);
    let n = floor(1.44269504088896341 * x0 + 0.5);
    var x = x0 - n * 0.693359375;
    x = x - n * -2.12194440e-4;
    let z = x * x;
    let y = (((((1.9875691500e-4 * x + 1.3981999507e-3) * x + 8.3334519073e-3) * x
        + 4.1665795894e-2) * x + 1.6666665459e-1) * x + 5.0000001201e-1) * z + x + 1.0;
    return ldexp(y, i32(n));
}

// tanh(x): odd minimax polynomial below 0.625, 1 - 2 / (e^{2|x|} + 1) above;
// tanh rounds to +-1 in f32 beyond |x| = 9.01, so |x| is capped at 10 and the
// exponential never overflows.
fn m_tanh(x: f32) -> f32 {
    let a = abs(x);
    if (a < 0.625) {
        let z = x * x;
        return ((((-5.70498872745e-3 * z + 2.06390887954e-2) * z - 5.37397155531e-2) * z
            + 1.33314422036e-1) * z - 3.33332819422e-1) * z * x + x;
    }
    let e = m_exp(2.0 * min(a, 10.0));
    let t = 1.0 - 2.0 / (e + 1.0);
    return select(t, -t, x < 0.0);
}

// (sin x, cos x): reduction by pi/4 in three exact parts (lossless for
// |x| < 8192), then the cephes sine and cosine polynomials on [-pi/4, pi/4].
fn m_sin_cos(x: f32) -> vec2<f32> {
    let a = abs(x);
    var j = u32(a * 1.27323954473516);
    var y = f32(j);
    if ((j & 1u) == 1u) {
        j = j + 1u;
        y = y + 1.0;
    }
    j = j & 7u;
    let z = ((a - y * 0.78515625) - y * 2.4187564849853515625e-4) - y * 3.77489497744594108e-8;
    let zz = z * z;
    let sin_poly = ((-1.9515295891e-4 * zz + 8.3321608736e-3) * zz - 1.6666654611e-1) * zz * z + z;
    let cos_poly = ((2.443315711809948e-5 * zz - 1.388731625493765e-3) * zz + 4.166664568298827e-2)
        * zz * zz - 0.5 * zz + 1.0;
    let swap = j == 1u || j == 2u || j == 5u || j == 6u;
    var s = select(sin_poly, cos_poly, swap);
    var c = select(cos_poly, sin_poly, swap);
    if (j >= 4u) {
        s = -s;
    }
    if (j >= 2u && j <= 5u) {
        c = -c;
    }
    if (x < 0.0) {
        s = -s;
    }
    return vec2<f32>(s, c);
}

// ---- L1: one wheel drive (src/model/wheel.rs) ----

struct WheelDrive {
    r_m: f32,
    l_m: f32,
    k: f32,
    r_a: f32,
    j_a: f32,
}

// (x_s, y_s): longitudinal and lateral slip speed at wheel (px, py).
fn wheel_slip(px: f32, py: f32, cos_a: f32, sin_a: f32, rad: f32, vx: f32, vy: f32,
              r_yaw: f32, w: f32) -> vec2<f32> {
    // velocity of the wheel centre, body frame
    // (not fused, as in Rust: the slip cancels)
    let v_wx = vx - r_yaw * py;
    let v_wy = vy + r_yaw * px;
    // wheel frame
    let x_w = v_wx * cos_a + v_wy * sin_a;
    let y_w = -v_wx * sin_a + v_wy * cos_a;
    return vec2<f32>(rad * w - x_w, -y_w);
}

// Friction-limited slip R-element: F = Fmax tanh(C slip / Fmax).
fn tyre_force(fmax: f32, c: f32, slip: f32) -> f32 {
    return fmax * m_tanh(c * slip / fmax);
}

// Smooth sign of the extra load torque of a `tau` fault.
fn drag_sign(w: f32) -> f32 {
    return m_tanh(w);
}

// (di/dt, dw/dt) from the two 1-junctions of Fig. 4(b).
fn wheel_derivatives(d: WheelDrive, u: f32, i: f32, w: f32, rad: f32, f_l: f32,
                     tau_f: f32) -> vec2<f32> {
    // L_m di/dt = U - R_m i - k w
    let di = fma(-d.k, w, fma(-d.r_m, i, u)) / d.l_m;
    // J_a dw/dt = k i - R_a w - rad F_l - tau_f
    let dw = (fma(-rad, f_l, fma(-d.r_a, w, d.k * i)) - tau_f) / d.j_a;
    return vec2<f32>(di, dw);
}

// ---- L1/L2: the vehicle body (src/model/vehicle.rs) ----

// Geometry and tyre constants of a vehicle (VehicleConsts; the wheel
// positions px, py derive from a, b, c).
struct VehicleConsts {
    mass: f32,
    yaw_inertia: f32,
    a: f32,
    b: f32,
    c: f32,
    rad: f32,
    // Fmax = mu m g / 4
    fmax: f32,
    c_x: f32,
    c_y: f32,
    // c_rr m g
    f_roll: f32,
    c_aero: f32,
    v_eps: f32,
}

// Wheel positions in the body frame: (a, c), (a, -c), (-b, c), (-b, -c).
fn wheel_px(vc: VehicleConsts, j: u32) -> f32 {
    return select(-vc.b, vc.a, j < 2u);
}

fn wheel_py(vc: VehicleConsts, j: u32) -> f32 {
    return select(-vc.c, vc.c, (j & 1u) == 0u);
}

struct VehicleInputs {
    drive: array<WheelDrive, 4>,
    u: array<f32, 4>,
    tau_f: array<f32, 4>,
    alpha: array<f32, 4>,
    cos_alpha: array<f32, 4>,
    sin_alpha: array<f32, 4>,
}

// Rolling plus aerodynamic resistance, smooth through zero speed.
fn resistance(vc: VehicleConsts, vx: f32) -> f32 {
    return fma(vc.f_roll, m_tanh(vx / vc.v_eps), vc.c_aero * vx * abs(vx));
}

// Tyre forces of the wheel at (px, py), steered by (cos_a, sin_a), turning
// at w, on a body moving at (vx, vy, r_yaw): (F_l, F_c, x_s, y_s). Scalars,
// not the wheel's index: every index into an array stays in the caller's
// written-out loop.
fn wheel_tyre(vc: VehicleConsts, px: f32, py: f32, cos_a: f32, sin_a: f32, vx: f32, vy: f32,
              r_yaw: f32, w: f32) -> vec4<f32> {
    let slip = wheel_slip(px, py, cos_a, sin_a, vc.rad, vx, vy, r_yaw, w);
    return vec4<f32>(tyre_force(vc.fmax, vc.c_x, slip.x), tyre_force(vc.fmax, vc.c_y, slip.y),
                     slip.x, slip.y);
}

// Right-hand side of the 14 vehicle equations (docs/model.md).
fn vehicle_derivatives(vc: VehicleConsts, inp: ptr<function, VehicleInputs>,
                       s: ptr<function, array<f32, 14>>) -> array<f32, 14> {
    var ds: array<f32, 14>;
    var fx = 0.0;
    var fy = 0.0;
    var mz = 0.0;
    for (var j = 0u; j < 4u; j = j + 1u) { // @unroll
        let tyre = wheel_tyre(vc, wheel_px(vc, j), wheel_py(vc, j), (*inp).cos_alpha[j],
                              (*inp).sin_alpha[j], (*s)[VX], (*s)[VY], (*s)[YAW], (*s)[W0 + j]);
        let f_l = tyre.x;
        let f_c = tyre.y;
        let w = (*s)[W0 + j];
        let tau_f = (*inp).tau_f[j] * drag_sign(w);
        let d = wheel_derivatives((*inp).drive[j], (*inp).u[j], (*s)[I0 + j], w, vc.rad, f_l, tau_f);
        ds[I0 + j] = d.x;
        ds[W0 + j] = d.y;
        // wheel frame -> body frame
        let ca = (*inp).cos_alpha[j];
        let sa = (*inp).sin_alpha[j];
        let f_xj = fma(f_l, ca, -(f_c * sa));
        let f_yj = fma(f_l, sa, f_c * ca);
        fx = fx + f_xj;
        fy = fy + f_yj;
        mz = fma(wheel_px(vc, j), f_yj, fma(-wheel_py(vc, j), f_xj, mz));
    }
    let vx = (*s)[VX];
    let vy = (*s)[VY];
    let r = (*s)[YAW];
    // m (dvx/dt - vy r) = sum F_x - F_res ;  m (dvy/dt + vx r) = sum F_y ;  J dr/dt = sum M
    ds[VX] = fma(fx - resistance(vc, vx), 1.0 / vc.mass, vy * r);
    ds[VY] = fma(fy, 1.0 / vc.mass, -(vx * r));
    ds[YAW] = mz / vc.yaw_inertia;
    let sc = m_sin_cos((*s)[THETA]);
    let st = sc.x;
    let ct = sc.y;
    ds[X] = fma(vx, ct, -(vy * st));
    ds[Y] = fma(vx, st, vy * ct);
    ds[THETA] = r;
    return ds;
}

// Speed of a vehicle along the road's X axis.
fn x_speed(s: array<f32, 14>) -> f32 {
    let sc = m_sin_cos(s[THETA]);
    return fma(s[VX], sc.y, -(s[VY] * sc.x));
}

// ---- the split state (SplitState in src/model/vehicle.rs) ----

struct SplitState {
    hi: array<f32, 14>,
    lo: array<f32, 14>,
}

// hi + lo, rounded.
fn split_value(s: ptr<function, SplitState>) -> array<f32, 14> {
    var out = (*s).hi;
    for (var n = 0u; n < NS; n = n + 1u) { // @unroll
        out[n] = out[n] + (*s).lo[n];
    }
    return out;
}

// Moves whole quanta from lo to hi (floor and powers of two: exact).
fn split_fold(s: ptr<function, SplitState>) {
    for (var n = 0u; n < NS; n = n + 1u) { // @unroll
        let whole = floor((*s).lo[n] * SPLIT_INV_QUANTUM) * SPLIT_QUANTUM;
        (*s).hi[n] = (*s).hi[n] + whole;
        (*s).lo[n] = (*s).lo[n] - whole;
    }
}

// RK4 on the split state (src/sim/integrator.rs, rk4_step_split), with
// f = vehicle_derivatives under the inputs held over the step: stages at
// hi + (lo + h k), the increment added to lo only, then whole quanta folded.
// The four stages share one call site (the compiler inlines every call).
// Register-resident: the stage index selects what a stage's derivatives
// update and never indexes an array; of the four stage derivatives only k1
// and k2 + k3 are kept (lo + dt/6 (fma(2, k2 + k3, k1) + k4), as in Rust),
// and the loops over the 14 states are written out at bake time.
fn rk4_step_split(s: ptr<function, SplitState>, dt: f32, vc: VehicleConsts,
                  inp: ptr<function, VehicleInputs>) {
    let half = dt * 0.5;
    let sixth = dt / 6.0;
    var k1: array<f32, 14>;
    var k23: array<f32, 14>;
    var x = split_value(s);
    for (var stage = 0u; stage < 4u; stage = stage + 1u) {
        let d = vehicle_derivatives(vc, inp, &x);
        if (stage == 3u) {
            for (var n = 0u; n < NS; n = n + 1u) { // @unroll
                (*s).lo[n] = fma(sixth, fma(2.0, k23[n], k1[n]) + d[n], (*s).lo[n]);
            }
        } else {
            if (stage == 0u) {
                k1 = d;
            } else if (stage == 1u) {
                k23 = d;
            } else {
                for (var n = 0u; n < NS; n = n + 1u) { // @unroll
                    k23[n] = k23[n] + d[n];
                }
            }
            let h = select(half, dt, stage == 2u);
            for (var n = 0u; n < NS; n = n + 1u) { // @unroll
                x[n] = (*s).hi[n] + fma(h, d[n], (*s).lo[n]);
            }
        }
    }
    split_fold(s);
}

// ---- L2: the interdistance law (src/model/platoon.rs) ----

// Constants of the interdistance law.
struct Interdistance {
    s_ref: f32,
    k_s: f32,
    b_s: f32,
    u_min: f32,
    u_max: f32,
}

// The follower's commanded voltage U^{i+1} = f(U^{i-1}).
fn follower_voltage(law: Interdistance, u_pred_cmd: f32, gap: f32, xdot_pred: f32,
                    xdot_self: f32) -> f32 {
    let u = fma(law.b_s, xdot_pred - xdot_self, fma(law.k_s, gap - law.s_ref, u_pred_cmd));
    return min(max(u, law.u_min), law.u_max);
}

// The predecessor's command as a four-wheel voltage (feed_forward): with
// `missing` = freed / 4 of its wheels freed.
fn feed_forward(u_pred_cmd: f32, missing: f32, k_over_rad: f32, xdot_pred: f32) -> f32 {
    return fma(missing, k_over_rad * xdot_pred - u_pred_cmd, u_pred_cmd);
}

// The lane-keeping steering angle of the front wheels (lane_keeping_steer).
fn lane_keeping_steer(k_y: f32, k_theta: f32, max_steer: f32, y: f32, theta: f32) -> f32 {
    return min(max(-fma(k_y, y, k_theta * theta), -max_steer), max_steer);
}
