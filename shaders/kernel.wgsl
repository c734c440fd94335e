// The campaign kernel: one invocation per lane (one run draw under one
// policy, or the run's fault-free reference), mirroring the loop of
// src/sim/platoon_sim.rs (`PlatoonSim::step` and the functions it calls)
// function by function. Model (model.wgsl), fault injection (faults.wgsl),
// residuals and thresholds (fdi.wgsl) and the policy (policy.wgsl) all run
// here; the kernel writes per-lane metrics only, never trajectories.
//
// A dispatch advances every lane of a chunk by up to `dispatch.steps` steps:
// the lane state is loaded from `lane_states` into private memory, stepped,
// and stored back, so any number of dispatches gives the same result as one.
// Buffer layouts: src/engine/layout.rs.
//
// Loops: software adapters (llvmpipe/lavapipe) end every loop of an
// invocation once 65535 loop iterations have run in it, all loops together;
// the host bounds the iterations of one step (gpu_backend.rs,
// `loop_iterations_per_step`, which must follow the loops below) and keeps
// each dispatch within that budget there.

// @host-constants-begin kernel
// Vehicles per platoon: the one value baked into the source (it sizes the
// private arrays); everything else comes from the campaign buffer.
const NV: u32 = 4u;
// Invocations per workgroup (one lane each): GpuOptions::workgroup_size.
const WORKGROUP_SIZE: u32 = 64u;
// @host-constants-end

const NW: u32 = NV * 4u;
const NONE: u32 = 4294967295u;

// ---- buffers (src/engine/layout.rs) ----

// What every lane of a campaign shares: the run template's constants, as the
// Rust model rounds them, and times as step counts.
struct Campaign {
    vc: VehicleConsts,
    nominal: WheelDrive,
    law: Interdistance,
    thresholds: Thresholds,
    // Integration step [s], steps of a run, steps per diagnosis sample.
    dt: f32,
    total_steps: u32,
    steps_per_sample: u32,
    // The campaign seed's (low, high) words.
    seed_lo: u32,
    seed_hi: u32,
    // Sensor noise standard deviations: current [A], wheel speed [rad/s].
    noise_std_i: f32,
    noise_std_w: f32,
    // Extra steering of a removed vehicle's front wheels, with its cosine
    // and sine as the Rust model rounds them.
    alpha_e: f32,
    cos_alpha_e: f32,
    sin_alpha_e: f32,
    // Footprint and lane: half length, half width, half lane width, and the
    // squared sum of two footprints' circumradii.
    half_length: f32,
    half_width: f32,
    half_lane_width: f32,
    footprint_r2: f32,
    // The leader's voltage profile: lead_n points; U = lead_u[n] from step
    // lead_k[n] on.
    lead_n: u32,
    lead_k: array<u32, 8>,
    lead_u: array<f32, 8>,
    // Nominal k / rad: the feed-forward's back-EMF per unit of speed.
    k_over_rad: f32,
    // Lane keeping (1: on) and its gains k_y, k_theta and steering limit.
    lateral: u32,
    k_y: f32,
    k_theta: f32,
    max_steer: f32,
}

// What one lane simulates, written by the host.
struct LaneInput {
    run_lo: u32,
    run_hi: u32,
    policy: u32,
    // 1: sensor noise on.
    noise: u32,
    n_faults: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
    // The actual drive parameters, [vehicle * 4 + wheel].
    plant: array<WheelDrive, NW>,
    faults: array<Fault, MAX_FAULTS>,
}

struct VehicleState {
    split: SplitState,
    config: VehicleConfig,
    _pad0: u32,
    _pad1: u32,
}

struct WheelState {
    window: ArrWindow,
    decision: WheelDecision,
    // Step of the declaration (NONE: never).
    declared: u32,
    _pad0: u32,
    _pad1: u32,
}

// The lane's whole state between dispatches (PlatoonSim's fields that carry
// over from one step to the next).
struct LaneState {
    k: u32,
    diverged: u32,
    collision_k: u32,
    departure_k: u32,
    cases: u32,
    min_gap: f32,
    max_abs_y: f32,
    _pad0: u32,
    vehicles: array<VehicleState, NV>,
    wheels: array<WheelState, NW>,
}

// The lane's metrics (engine::LaneMetrics before the host's f64 conversions).
struct LaneOutput {
    leader: u32,
    leader_x_hi: f32,
    leader_x_lo: f32,
    // bit 0 collision, bit 1 lane departure, bit 2 diverged
    flags: u32,
    vehicles_removed: u32,
    wheels_freed: u32,
    cases: u32,
    steps: u32,
    collision_k: u32,
    departure_k: u32,
    min_gap: f32,
    max_abs_y: f32,
    declared: array<u32, NW>,
}

struct Dispatch {
    lanes: u32,
    steps: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> dispatch: Dispatch;
@group(0) @binding(1) var<storage, read> campaign: Campaign;
@group(0) @binding(2) var<storage, read> lane_inputs: array<LaneInput>;
@group(0) @binding(3) var<storage, read_write> lane_states: array<LaneState>;
@group(0) @binding(4) var<storage, read_write> lane_outputs: array<LaneOutput>;

// ---- the lane in private memory (PlatoonSim's fields) ----

var<private> cp: Campaign;
// This invocation's lane: its input is read where needed, its state lives
// in `sim` during the dispatch.
var<private> lane: u32;
var<private> sim: LaneState;
// hi + lo rounded: what the derivatives, controllers and sensors see.
var<private> state: array<array<f32, 14>, NV>;
var<private> effects: array<WheelFaultEffect, NW>;
var<private> u_cmd: array<f32, NV>;
var<private> wheel_u_cmd: array<f32, NW>;
var<private> inputs: array<VehicleInputs, NV>;

fn is_freed(v: u32, j: u32) -> bool {
    return ((sim.vehicles[v].config.freed >> j) & 1u) != 0u;
}

fn is_removed(v: u32) -> bool {
    return sim.vehicles[v].config.removed != 0u;
}

// U_lead(t) at t = k dt (LeadProfile::voltage), unrolled (no loop).
fn lead_voltage(k: u32) -> f32 {
    var u = cp.lead_u[0];
    if (cp.lead_n > 1u && k >= cp.lead_k[1]) { u = cp.lead_u[1]; }
    if (cp.lead_n > 2u && k >= cp.lead_k[2]) { u = cp.lead_u[2]; }
    if (cp.lead_n > 3u && k >= cp.lead_k[3]) { u = cp.lead_u[3]; }
    if (cp.lead_n > 4u && k >= cp.lead_k[4]) { u = cp.lead_u[4]; }
    if (cp.lead_n > 5u && k >= cp.lead_k[5]) { u = cp.lead_u[5]; }
    if (cp.lead_n > 6u && k >= cp.lead_k[6]) { u = cp.lead_u[6]; }
    if (cp.lead_n > 7u && k >= cp.lead_k[7]) { u = cp.lead_u[7]; }
    return u;
}

// X gap between vehicles a (ahead) and b, exact in the split representation.
fn gap(a: u32, b: u32) -> f32 {
    let sa = sim.vehicles[a].split;
    let sb = sim.vehicles[b].split;
    return (sa.hi[X] - sb.hi[X]) + (sa.lo[X] - sb.lo[X]);
}

fn apply_faults(k: u32) {
    for (var w = 0u; w < NW; w = w + 1u) {
        effects[w] = wheel_fault_effect_default();
    }
    let n_faults = min(lane_inputs[lane].n_faults, MAX_FAULTS);
    for (var n = 0u; n < n_faults; n = n + 1u) {
        let f = lane_inputs[lane].faults[n];
        if (f.vehicle < NV && f.wheel < 4u) {
            let w = f.vehicle * 4u + f.wheel;
            var e = effects[w];
            wheel_fault_effect_apply(&e, f, fault_severity(f, k, cp.dt));
            effects[w] = e;
        }
    }
}

// Whether a vehicle at lateral offset y is in the lane for the followers'
// range sensors: some of its footprint is on the lane (model::platoon::in_lane).
fn in_lane(y: f32) -> bool {
    return abs(y) - cp.half_width < cp.half_lane_width;
}

// A follower's predecessor is the last member before it that is in the lane;
// with none it drives on the leader's profile.
fn command_voltages(k: u32) {
    var pred = NONE;
    for (var v = 0u; v < NV; v = v + 1u) {
        if (is_removed(v)) {
            u_cmd[v] = 0.0;
            continue;
        }
        if (pred == NONE) {
            u_cmd[v] = lead_voltage(k);
        } else {
            let p_xd = x_speed(state[pred]);
            let freed = countOneBits(sim.vehicles[pred].config.freed);
            var ff = u_cmd[pred];
            if (freed != 0u) {
                ff = feed_forward(u_cmd[pred], 0.25 * f32(freed), cp.k_over_rad, p_xd);
            }
            u_cmd[v] = follower_voltage(cp.law, ff, gap(pred, v), p_xd, x_speed(state[v]));
        }
        if (in_lane(state[v][Y])) {
            pred = v;
        }
    }
}

fn vehicle_inputs(v: u32) -> VehicleInputs {
    let removed = is_removed(v);
    var inp: VehicleInputs;
    // lane keeping of a member's front wheels: (alpha, cos, sin)
    let keep = cp.lateral != 0u && !removed;
    var lk = vec3<f32>(0.0, 1.0, 0.0);
    if (keep) {
        let a = lane_keeping_steer(cp.k_y, cp.k_theta, cp.max_steer, state[v][Y], state[v][THETA]);
        let sc = m_sin_cos(a);
        lk = vec3<f32>(a, sc.y, sc.x);
    }
    for (var j = 0u; j < 4u; j = j + 1u) {
        let w = v * 4u + j;
        let e = effects[w];
        let base = lane_inputs[lane].plant[w];
        let freed = is_freed(v, j);
        inp.drive[j] = WheelDrive(base.r_m * e.r_m_factor, base.l_m * e.l_m_factor,
                                  select(base.k * e.k_factor, 0.0, freed),
                                  base.r_a * e.r_a_factor, base.j_a * e.j_a_factor);
        // a freed wheel's drive is disconnected: nothing is commanded to it
        let cmd = select(u_cmd[v], 0.0, freed);
        wheel_u_cmd[w] = cmd;
        inp.u[j] = cmd * e.u_factor;
        inp.tau_f[j] = e.tau_extra;
        let steer = removed && j < 2u;
        inp.alpha[j] = select(0.0, cp.alpha_e, steer);
        inp.cos_alpha[j] = select(1.0, cp.cos_alpha_e, steer);
        inp.sin_alpha[j] = select(0.0, cp.sin_alpha_e, steer);
        if (keep && j < 2u) {
            inp.alpha[j] = lk.x;
            inp.cos_alpha[j] = lk.y;
            inp.sin_alpha[j] = lk.z;
        }
    }
    return inp;
}

// Sensor samples after a step (k: the step count after it), fed to the ARR windows.
fn sample_sensors(k: u32) {
    let seed = vec2<u32>(cp.seed_lo, cp.seed_hi);
    let run = vec2<u32>(lane_inputs[lane].run_lo, lane_inputs[lane].run_hi);
    let noise = lane_inputs[lane].noise != 0u;
    for (var v = 0u; v < NV; v = v + 1u) {
        var s = state[v];
        for (var j = 0u; j < 4u; j = j + 1u) {
            let w = v * 4u + j;
            let e = effects[w];
            var win = sim.wheels[w].window;
            let held = win.last;
            var i = sensor_measure(e.i_bias, e.i_gain_factor, e.i_stuck, s[I0 + j], held.i);
            var wm = sensor_measure(e.w_bias, e.w_gain_factor, e.w_stuck, s[W0 + j], held.w);
            if (noise) {
                let z = noise_normals(seed, run, noise_block(k, NV, v, j));
                if (!e.i_stuck) {
                    i = i + cp.noise_std_i * z.x;
                }
                if (!e.w_stuck) {
                    wm = wm + cp.noise_std_w * z.y;
                }
            }
            let f_l = estimated_tyre_force(cp.vc.fmax, cp.vc.c_x, wheel_px(cp.vc, j), wheel_py(cp.vc, j),
                                           inputs[v].cos_alpha[j], inputs[v].sin_alpha[j], cp.vc.rad,
                                           s[VX], s[VY], s[YAW], wm);
            arr_window_accumulate(&win, cp.dt, wheel_u_cmd[w], Measurement(i, wm, f_l));
            sim.wheels[w].window = win;
        }
    }
}

fn reconfigure(v: u32) {
    var faulty = 0u;
    for (var j = 0u; j < 4u; j = j + 1u) {
        if (sim.wheels[v * 4u + j].decision.faulty != 0u) {
            faulty = faulty | (1u << j);
        }
    }
    let a = policy_decide(lane_inputs[lane].policy, faulty, sim.vehicles[v].config);
    if (a.kind == ACTION_FREE) {
        sim.vehicles[v].config.freed = sim.vehicles[v].config.freed | a.wheels;
        sim.cases = sim.cases | a.case_bit;
    } else if (a.kind == ACTION_REMOVE) {
        sim.vehicles[v].config.removed = 1u;
        sim.cases = sim.cases | a.case_bit;
    }
}

fn diagnose(k: u32) {
    for (var v = 0u; v < NV; v = v + 1u) {
        let removed = is_removed(v);
        var newly = false;
        for (var j = 0u; j < 4u; j = j + 1u) {
            let w = v * 4u + j;
            let freed = is_freed(v, j);
            var model = cp.nominal;
            if (freed) {
                model.k = 0.0;
            }
            let win = sim.wheels[w].window;
            let r = arr_window_residuals(win, model, cp.vc.rad);
            sim.wheels[w].window = arr_window_open(win.last);
            // freed wheels and removed vehicles are masked
            if (removed || freed) {
                continue;
            }
            let cv = coherence_evaluate(r.x, r.y, cp.thresholds);
            var decision = sim.wheels[w].decision;
            if (wheel_decision_update(&decision, cv, cp.thresholds.debounce)) {
                newly = true;
                sim.wheels[w].declared = k;
            }
            sim.wheels[w].decision = decision;
        }
        if (newly) {
            reconfigure(v);
        }
    }
}

// Extent of footprint (sin, cos) = sc along an axis (Footprint::overlaps).
fn footprint_extent(sc: vec2<f32>, axis: vec2<f32>) -> f32 {
    return cp.half_length * abs(sc.y * axis.x + sc.x * axis.y)
        + cp.half_width * abs(-sc.x * axis.x + sc.y * axis.y);
}

// Separating-axis test of the oriented footprints of vehicles a and b
// (mission::Footprint::overlaps), removed vehicles included.
fn footprints_overlap(a: u32, b: u32) -> bool {
    let sa = sim.vehicles[a].split;
    let sb = sim.vehicles[b].split;
    let dx = (sb.hi[X] - sa.hi[X]) + (sb.lo[X] - sa.lo[X]);
    let dy = (sb.hi[Y] - sa.hi[Y]) + (sb.lo[Y] - sa.lo[Y]);
    if (dx * dx + dy * dy > cp.footprint_r2) {
        return false;
    }
    let ta = m_sin_cos(state[a][THETA]);
    let tb = m_sin_cos(state[b][THETA]);
    let axes = array<vec2<f32>, 4>(vec2<f32>(ta.y, ta.x), vec2<f32>(-ta.x, ta.y),
                                   vec2<f32>(tb.y, tb.x), vec2<f32>(-tb.x, tb.y));
    for (var n = 0u; n < 4u; n = n + 1u) {
        let axis = axes[n];
        let dist = abs(dx * axis.x + dy * axis.y);
        if (dist > footprint_extent(ta, axis) + footprint_extent(tb, axis)) {
            return false;
        }
    }
    return true;
}

// A vehicle leaves the lane when |Y| + width/2 > lane_width/2.
fn departs_lane(y: f32) -> bool {
    return abs(y) + cp.half_width > cp.half_lane_width;
}

fn watch_mission(k: u32) {
    if (sim.collision_k == NONE) {
        for (var a = 0u; a < NV && sim.collision_k == NONE; a = a + 1u) {
            for (var b = a + 1u; b < NV; b = b + 1u) {
                if (footprints_overlap(a, b)) {
                    sim.collision_k = k;
                    break;
                }
            }
        }
    }
    var prev = NONE;
    for (var v = 0u; v < NV; v = v + 1u) {
        if (is_removed(v)) {
            continue;
        }
        let y = sim.vehicles[v].split.hi[Y] + sim.vehicles[v].split.lo[Y];
        let ay = abs(y);
        sim.max_abs_y = select(sim.max_abs_y, ay, ay > sim.max_abs_y);
        if (sim.departure_k == NONE && departs_lane(y)) {
            sim.departure_k = k;
        }
        // the gap a follower keeps: to its predecessor
        if (prev != NONE) {
            let g = gap(prev, v);
            sim.min_gap = select(sim.min_gap, g, g < sim.min_gap);
        }
        if (in_lane(state[v][Y])) {
            prev = v;
        }
    }
}

// One integration step (PlatoonSim::step).
fn step() {
    if (sim.diverged != 0u) {
        return;
    }
    let k = sim.k;
    apply_faults(k);
    command_voltages(k);
    for (var v = 0u; v < NV; v = v + 1u) {
        inputs[v] = vehicle_inputs(v);
        var inp = inputs[v];
        var s = sim.vehicles[v].split;
        rk4_step_split(&s, cp.dt, cp.vc, &inp);
        sim.vehicles[v].split = s;
        state[v] = split_value(&s);
    }
    sim.k = k + 1u;
    sample_sensors(sim.k);
    if (sim.k % max(cp.steps_per_sample, 1u) == 0u) {
        for (var v = 0u; v < NV; v = v + 1u) {
            for (var n = 0u; n < NS; n = n + 1u) {
                if (!is_finite(state[v][n])) {
                    sim.diverged = 1u;
                    return;
                }
            }
        }
        diagnose(sim.k);
        watch_mission(sim.k);
    }
}

fn write_output(i: u32) {
    var out: LaneOutput;
    out.leader = NONE;
    out.leader_x_hi = 0.0;
    out.leader_x_lo = 0.0;
    out.vehicles_removed = 0u;
    out.wheels_freed = 0u;
    for (var v = 0u; v < NV; v = v + 1u) {
        if (is_removed(v)) {
            out.vehicles_removed = out.vehicles_removed + 1u;
        } else if (out.leader == NONE) {
            out.leader = v;
            out.leader_x_hi = sim.vehicles[v].split.hi[X];
            out.leader_x_lo = sim.vehicles[v].split.lo[X];
        }
        out.wheels_freed = out.wheels_freed + countOneBits(sim.vehicles[v].config.freed);
    }
    out.flags = select(0u, 1u, sim.collision_k != NONE) | select(0u, 2u, sim.departure_k != NONE)
        | select(0u, 4u, sim.diverged != 0u);
    out.cases = sim.cases;
    out.steps = sim.k;
    out.collision_k = sim.collision_k;
    out.departure_k = sim.departure_k;
    out.min_gap = sim.min_gap;
    out.max_abs_y = sim.max_abs_y;
    for (var w = 0u; w < NW; w = w + 1u) {
        out.declared[w] = sim.wheels[w].declared;
    }
    lane_outputs[i] = out;
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn run_lanes(@builtin(global_invocation_id) gid: vec3<u32>,
             @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * WORKGROUP_SIZE;
    if (i >= dispatch.lanes) {
        return;
    }
    cp = campaign;
    lane = i;
    sim = lane_states[i];
    for (var v = 0u; v < NV; v = v + 1u) {
        var s = sim.vehicles[v].split;
        state[v] = split_value(&s);
    }
    let end = min(sim.k + min(dispatch.steps, cp.total_steps), cp.total_steps);
    while (sim.k < end && sim.diverged == 0u) {
        step();
    }
    lane_states[i] = sim;
    write_output(i);
}
