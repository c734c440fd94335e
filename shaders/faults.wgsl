// Faults (docs/model.md, "Faults"), mirroring src/faults.rs: severity profiles,
// effects on the plant's wheel parameters and on the sensors. Library file.
//
// Time is the integer step counter. The host turns each fault's f64 onset,
// ramp and period into step counts and fixed-point step fractions (see
// `Fault` below and src/engine/layout.rs), so that a fault switches on and
// off at exactly the steps at which the CPU's f64 `Fault::severity` does.

// Faults per lane the buffers hold (`faults::MAX_FAULTS`, what a campaign
// draws at most per platoon). These constants are defined in Rust
// (src/faults.rs, src/engine/layout.rs); a test checks them here
// (`engine::layout::tests::the_wgsl_fault_constants_are_the_rust_ones`).
const MAX_FAULTS: u32 = 16u;

// Component ids: `Component::id`, the order of `Component::ALL` (the paper's Table 1).
const COMPONENT_U_M: u32 = 0u;
const COMPONENT_R_M: u32 = 1u;
const COMPONENT_SENSOR_I: u32 = 2u;
const COMPONENT_L_M: u32 = 3u;
const COMPONENT_K: u32 = 4u;
const COMPONENT_SENSOR_W: u32 = 5u;
const COMPONENT_R_A: u32 = 6u;
const COMPONENT_J_A: u32 = 7u;
const COMPONENT_TAU: u32 = 8u;

const SENSOR_BIAS: u32 = 0u;
const SENSOR_GAIN: u32 = 1u;
const SENSOR_STUCK: u32 = 2u;

const PROFILE_ABRUPT: u32 = 0u;
const PROFILE_INCIPIENT: u32 = 1u;
const PROFILE_INTERMITTENT: u32 = 2u;
// Never active (an intermittent fault of period 0, say).
const PROFILE_NEVER: u32 = 3u;

// One injected fault, as laid out by the host (`layout::GpuFault`).
// Fixed-point step counts are vec2-like pairs (whole steps, 2^-32 steps).
struct Fault {
    vehicle: u32,
    wheel: u32,
    component: u32,
    sensor_mode: u32,
    profile: u32,
    // First step k with k dt >= onset_s (f64, as the CPU compares).
    k_on: u32,
    // The effect at severity 1, rounded once from f64 as the CPU does:
    // 1 - d (U_m, k), 1 + d (R_m, L_m, R_a, J_a, gain), d (tau, bias).
    full: f32,
    magnitude: f32,
    // Incipient: k_on dt - onset_s [s] and the ramp duration [s].
    ramp_off: f32,
    ramp_s: f32,
    // Intermittent: (k_on dt - onset_s) / dt, period / dt, duty period / dt.
    e0_int: u32,
    e0_frac: u32,
    p_int: u32,
    p_frac: u32,
    d_int: u32,
    d_frac: u32,
}

// ---- 64-bit fixed-point step counts as (whole, fraction) u32 pairs ----

fn fx_less(a: vec2<u32>, b: vec2<u32>) -> bool {
    return a.x < b.x || (a.x == b.x && a.y < b.y);
}

fn fx_sub(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    let borrow = select(0u, 1u, a.y < b.y);
    return vec2<u32>(a.x - b.x - borrow, a.y - b.y);
}

// m * p (wrapping; the callers keep it below 2^32 whole steps).
fn fx_mul_u32(p: vec2<u32>, m: u32) -> vec2<u32> {
    let lo = mulhilo(m, p.y);
    return vec2<u32>(m * p.x + lo.x, lo.y);
}

fn fx_to_f32(a: vec2<u32>) -> f32 {
    return f32(a.x) + f32(a.y) * 2.3283064365386963e-10;
}

// The intermittent profile's "on" test `fract(since / period) < duty`, in
// exact fixed point: since = (n + e0) dt, so the phase times the period is
// (n + e0) mod P steps, compared with D = duty P steps.
fn intermittent_on(f: Fault, n: u32) -> bool {
    let xs = vec2<u32>(n + f.e0_int, f.e0_frac);
    let p = vec2<u32>(f.p_int, f.p_frac);
    let d = vec2<u32>(f.d_int, f.d_frac);
    // an estimate of floor(xs / p), then corrected exactly
    var m = u32(max(floor(fx_to_f32(xs) / fx_to_f32(p)), 0.0));
    var mp = fx_mul_u32(p, m);
    for (var it = 0u; it < 8u && m > 0u && fx_less(xs, mp); it = it + 1u) {
        m = m - 1u;
        mp = fx_sub(mp, p);
    }
    var r = fx_sub(xs, mp);
    for (var it = 0u; it < 8u && !fx_less(r, p); it = it + 1u) {
        r = fx_sub(r, p);
    }
    return fx_less(r, d);
}

// Severity s(k) in [0, 1] (Fault::severity at t = k dt).
fn fault_severity(f: Fault, k: u32, dt: f32) -> f32 {
    if (k < f.k_on) {
        return 0.0;
    }
    let n = k - f.k_on;
    switch f.profile {
        case PROFILE_ABRUPT: {
            return 1.0;
        }
        case PROFILE_INCIPIENT: {
            return min((f32(n) * dt + f.ramp_off) / f.ramp_s, 1.0);
        }
        case PROFILE_INTERMITTENT: {
            return select(0.0, 1.0, intermittent_on(f, n));
        }
        default: {
            return 0.0;
        }
    }
}

// What the active faults do to one wheel at one instant (identity when
// healthy). The sensor gains are kept as factors 1 + gain.
struct WheelFaultEffect {
    u_factor: f32,
    r_m_factor: f32,
    l_m_factor: f32,
    k_factor: f32,
    r_a_factor: f32,
    j_a_factor: f32,
    tau_extra: f32,
    i_bias: f32,
    i_gain_factor: f32,
    i_stuck: bool,
    w_bias: f32,
    w_gain_factor: f32,
    w_stuck: bool,
}

fn wheel_fault_effect_default() -> WheelFaultEffect {
    return WheelFaultEffect(1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 1.0, false, 0.0, 1.0, false);
}

// Adds the effect of fault f at severity s (WheelFaultEffect::apply).
fn wheel_fault_effect_apply(e: ptr<function, WheelFaultEffect>, f: Fault, s: f32) {
    if (s <= 0.0) {
        return;
    }
    let whole = s >= 1.0;
    let d = f.magnitude * s;
    let minus = select(1.0 - d, f.full, whole);
    let plus = select(1.0 + d, f.full, whole);
    let add = select(d, f.full, whole);
    // a gain accumulates d (1 + d1 + d2): its factor grows by plus - 1,
    // exact for plus = f32(1 + d) >= 0.5
    let gain = plus - 1.0;
    switch f.component {
        case COMPONENT_U_M: {
            (*e).u_factor = (*e).u_factor * minus;
        }
        case COMPONENT_R_M: {
            (*e).r_m_factor = (*e).r_m_factor * plus;
        }
        case COMPONENT_L_M: {
            (*e).l_m_factor = (*e).l_m_factor * plus;
        }
        case COMPONENT_K: {
            (*e).k_factor = (*e).k_factor * minus;
        }
        case COMPONENT_R_A: {
            (*e).r_a_factor = (*e).r_a_factor * plus;
        }
        case COMPONENT_J_A: {
            (*e).j_a_factor = (*e).j_a_factor * plus;
        }
        case COMPONENT_TAU: {
            (*e).tau_extra = (*e).tau_extra + add;
        }
        case COMPONENT_SENSOR_I: {
            if (f.sensor_mode == SENSOR_BIAS) {
                (*e).i_bias = (*e).i_bias + add;
            } else if (f.sensor_mode == SENSOR_GAIN) {
                (*e).i_gain_factor = (*e).i_gain_factor + gain;
            } else {
                (*e).i_stuck = true;
            }
        }
        case COMPONENT_SENSOR_W: {
            if (f.sensor_mode == SENSOR_BIAS) {
                (*e).w_bias = (*e).w_bias + add;
            } else if (f.sensor_mode == SENSOR_GAIN) {
                (*e).w_gain_factor = (*e).w_gain_factor + gain;
            } else {
                (*e).w_stuck = true;
            }
        }
        default: {}
    }
}

// The measured value of `truth` (SensorEffect::measure); `held` is the value
// frozen at stuck onset.
fn sensor_measure(bias: f32, gain_factor: f32, stuck: bool, truth: f32, held: f32) -> f32 {
    if (stuck) {
        return held;
    }
    return truth * gain_factor + bias;
}
