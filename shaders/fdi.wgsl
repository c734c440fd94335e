// S_c: fault detection, mirroring src/fdi/residuals.rs (ARR1/ARR2 in
// integral form from sampled measurements), src/fdi/coherence.rs
// (thresholds, coherence vector, debounced latched decision) and the sensor
// noise of src/sim/platoon_sim.rs (noise_block, noise_normals). Library file.

// streams::SENSOR_NOISE in src/rng.rs.
const STREAM_SENSOR_NOISE: u32 = 3u;

// One sensor sample of one wheel, with the diagnoser's tyre force.
struct Measurement {
    i: f32,
    w: f32,
    f_l: f32,
}

// Tyre force the diagnoser attributes to wheel (px, py): F_l(x_s) from the
// measured wheel speed and the inertial sensor's vx, vy, r.
fn estimated_tyre_force(fmax: f32, c_x: f32, px: f32, py: f32, cos_a: f32, sin_a: f32, rad: f32,
                        vx: f32, vy: f32, r_yaw: f32, w_meas: f32) -> f32 {
    let slip = wheel_slip(px, py, cos_a, sin_a, rad, vx, vy, r_yaw, w_meas);
    return tyre_force(fmax, c_x, slip.x);
}

// Running integrals of one wheel over the current diagnosis window.
struct ArrWindow {
    int_u: f32,
    int_i: f32,
    int_w: f32,
    int_fl: f32,
    start: Measurement,
    last: Measurement,
    span: f32,
}

fn arr_window_open(m: Measurement) -> ArrWindow {
    return ArrWindow(0.0, 0.0, 0.0, 0.0, m, m, 0.0);
}

// Adds one step of length dt: u_cmd held over it, m the new sample
// (trapezoidal integrals).
fn arr_window_accumulate(win: ptr<function, ArrWindow>, dt: f32, u_cmd: f32, m: Measurement) {
    let h = dt * 0.5;
    (*win).int_u = fma(dt, u_cmd, (*win).int_u);
    (*win).int_i = fma(h, (*win).last.i + m.i, (*win).int_i);
    (*win).int_w = fma(h, (*win).last.w + m.w, (*win).int_w);
    (*win).int_fl = fma(h, (*win).last.f_l + m.f_l, (*win).int_fl);
    (*win).last = m;
    (*win).span = (*win).span + dt;
}

// (r1, r2) over the window with the diagnoser's model d (nominal, k = 0 on
// a freed wheel) and wheel radius rad.
fn arr_window_residuals(win: ArrWindow, d: WheelDrive, rad: f32) -> vec2<f32> {
    let inv_t = 1.0 / win.span;
    // ARR1: U - R_m i - L_m di/dt - k w = 0
    let r1 = (win.int_u - d.r_m * win.int_i - d.l_m * (win.last.i - win.start.i) - d.k * win.int_w)
        * inv_t;
    // ARR2: k i - R_a w - J_a dw/dt - tau = 0, tau = rad F_l
    let r2 = (d.k * win.int_i - d.r_a * win.int_w - d.j_a * (win.last.w - win.start.w)
        - rad * win.int_fl) * inv_t;
    return vec2<f32>(r1, r2);
}

// Not NaN and not infinite, from the bits (a compiler may assume that
// floats are finite, never that bits are).
fn is_finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

// Residual thresholds (Thresholds). The host gives, for each f64 threshold,
// the largest f32 not above it: for an f32 residual r, |r| <= r1 here exactly
// when the CPU's f64 test |r| <= r1 holds. debounce is at least 1.
struct Thresholds {
    r1: f32,
    r2: f32,
    debounce: u32,
}

// The coherence vector [bit(r1), bit(r2)]: a bit is 1 while |r| exceeds its
// threshold; a non-finite residual is incoherent too.
fn coherence_evaluate(r1: f32, r2: f32, th: Thresholds) -> vec2<bool> {
    return vec2<bool>(!is_finite(r1) || !(abs(r1) <= th.r1), !is_finite(r2) || !(abs(r2) <= th.r2));
}

// Debounced, latched decision "this wheel is faulty" (faulty: 0 or 1).
struct WheelDecision {
    consecutive: u32,
    faulty: u32,
}

// Feeds one sample; true when the wheel is declared faulty now.
fn wheel_decision_update(d: ptr<function, WheelDecision>, cv: vec2<bool>, debounce: u32) -> bool {
    if ((*d).faulty != 0u) {
        return false;
    }
    if (cv.x || cv.y) {
        (*d).consecutive = (*d).consecutive + 1u;
    } else {
        (*d).consecutive = 0u;
    }
    if ((*d).consecutive >= max(debounce, 1u)) {
        (*d).faulty = 1u;
        return true;
    }
    return false;
}

// Philox block of the noise of wheel j of vehicle v after step k (of n
// vehicles): ((k n + v) 4 + j), wrapping like the CPU's `as u32`.
fn noise_block(k: u32, n: u32, v: u32, j: u32) -> u32 {
    return (k * n + v) * 4u + j;
}

// (n_i, n_w): the two standard normal draws of a noise block (Box-Muller on
// two words each).
fn noise_normals(seed: vec2<u32>, run: vec2<u32>, block: u32) -> vec2<f32> {
    let w = philox4x32_10(stream_counter(run, STREAM_SENSOR_NOISE, block), seed_key(seed));
    return vec2<f32>(box_muller(u32_to_open_uniform_f32(w.x), u32_to_uniform_f32(w.y)),
                     box_muller(u32_to_open_uniform_f32(w.z), u32_to_uniform_f32(w.w)));
}
