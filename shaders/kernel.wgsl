// The campaign kernel: one invocation per lane (one run draw under one
// policy, or the run's fault-free reference), mirroring the loop of
// src/sim/platoon_sim.rs (`PlatoonSim::step` and the functions it calls)
// function by function. Model (model.wgsl), fault injection (faults.wgsl),
// residuals and thresholds (fdi.wgsl) and the policy (policy.wgsl) all run
// here; the kernel writes per-lane metrics only, never trajectories.
//
// A dispatch advances every lane of a chunk by up to `dispatch.steps` steps,
// the lane state staying in `lane_states`, so any number of dispatches gives
// the same result as one. Buffer layouts: src/engine/layout.rs.
//
// Two mappings share the per-vehicle functions below:
// - `run_lanes`, one invocation per lane: the lane's scalars in private
//   memory, its vehicles and wheels in `lane_states` (a dynamic index into
//   a storage buffer), each vehicle's step in function variables;
// - `run_vehicles`, one invocation per vehicle, the platoons of a workgroup
//   side by side (VEHICLE_LANES of them): a vehicle's whole state in function
//   variables for the dispatch, what the others need of it in workgroup
//   memory, one barrier per step.
// Register-resident by construction: no function or private array is
// indexed by a non-constant (loops over the 4 wheels and the 14 states are
// marked `// @unroll` and written out when the kernel is baked,
// wgsl::unroll_loops; the test `engine::wgsl::tests::the_kernels_are_register_resident`
// checks the compiled SPIR-V).
//
// Loops: software adapters (llvmpipe/lavapipe) end every loop of an
// invocation once 65535 loop iterations have run in it, all loops together;
// the host bounds the iterations of one step (gpu_backend.rs,
// `loop_iterations_per_step`, which must follow the loops below) and keeps
// each dispatch within that budget there.

// @host-constants-begin kernel
// Vehicles per platoon: the one value baked into the source (it sizes the
// buffers' arrays and the workgroup); everything else comes from the
// campaign buffer.
const NV: u32 = 4u;
// Invocations per workgroup (run_lanes: one lane each; run_vehicles: whole
// platoons, VEHICLE_LANES of them): GpuOptions::workgroup_size.
const WORKGROUP_SIZE: u32 = 64u;
// Threshold ROC levels (engine::BatchConfig::roc_scales; 0: none, and the
// shadow diagnosers fold away).
const ROC_LEVELS: u32 = 0u;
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
    // Integration step [s], steps of a run, steps per diagnosis sample.
    dt: f32,
    total_steps: u32,
    steps_per_sample: u32,
    // The campaign seed's (low, high) words.
    seed_lo: u32,
    seed_hi: u32,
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
    // The range sensor's reach [m] and the vehicle width (model::platoon::sees).
    range: f32,
    width: f32,
    // The command change above which a diagnosis window is not judged [V]
    // (fdi::JUMP_MASK_V).
    jump_mask: f32,
    // The first step whose diagnosis sample the string monitors watch
    // (RunSpec::string_from as engine::layout::first_step_at gives it).
    string_from_k: u32,
}

// What one lane simulates, written by the host.
struct LaneInput {
    run_lo: u32,
    run_hi: u32,
    policy: u32,
    // 1: sensor noise on.
    noise: u32,
    n_faults: u32,
    // The lane's residual thresholds (rounded down by the host as the CPU's
    // `at_most`) and sensor noise standard deviations (current [A], wheel
    // speed [rad/s]): per lane, so that the points of a sweep share a launch.
    thresholds: Thresholds,
    noise_std_i: f32,
    noise_std_w: f32,
    _pad0: u32,
    _pad1: u32,
    // The actual drive parameters, [vehicle * 4 + wheel].
    plant: array<WheelDrive, NW>,
    faults: array<Fault, MAX_FAULTS>,
}

// What the string monitors saw of a vehicle while a member
// (mission::VehicleString, in f32): the peak spacing error [m] (0: it
// followed nobody), the smallest and largest X speed [m/s], the smallest
// time to collision [s].
struct StringWatch {
    peak_error: f32,
    min_xd: f32,
    max_xd: f32,
    min_ttc: f32,
}

struct VehicleState {
    split: SplitState,
    config: VehicleConfig,
    // The command of the last step: what the vehicle broadcasts, its
    // follower's feed-forward (Platoons::u_cmd).
    u_cmd: f32,
    // run_lanes' scratch within a step: the step's command, and what the
    // vehicle offers a follower before it (feed-forward, X speed).
    u_next: f32,
    offer_ff: f32,
    offer_xd: f32,
    // 1: the command jumped within the current diagnosis window (it is not
    // judged: Platoons::jumped).
    jumped: u32,
    _pad1: u32,
    string: StringWatch,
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
    min_separation: f32,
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
    min_separation: f32,
    declared: array<u32, NW>,
    // Each vehicle's final X (split hi, lo): the distances it travelled.
    x_hi: array<f32, NV>,
    x_lo: array<f32, NV>,
    // Each vehicle's string monitors.
    string: array<StringWatch, NV>,
}

struct Dispatch {
    lanes: u32,
    steps: u32,
    // The step every lane not diverged starts this dispatch at (the steps
    // of the dispatches before it).
    k0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> dispatch: Dispatch;
@group(0) @binding(1) var<storage, read> campaign: Campaign;
@group(0) @binding(2) var<storage, read> lane_inputs: array<LaneInput>;
@group(0) @binding(3) var<storage, read_write> lane_states: array<LaneState>;
@group(0) @binding(4) var<storage, read_write> lane_outputs: array<LaneOutput>;
// The threshold ROC's shadow diagnosers (layout.rs, `roc_*`), per lane
// ROC_LANE_WORDS words: [0, ROC_LEVELS) the levels' r1 thresholds and
// [ROC_LEVELS, 2 ROC_LEVELS) their r2 thresholds (f32 bits, the lane's
// thresholds times the scale rounded down by the host as the CPU's
// `at_most(t s)`), then per wheel (vehicle * 4 + wheel) ROC_WHEEL_WORDS
// words: the count of declared levels, a debounce count per level, a
// declaration step per level (NONE: never). One word when off.
@group(0) @binding(5) var<storage, read_write> roc: array<u32>;
const ROC_WHEEL_WORDS: u32 = 1u + 2u * ROC_LEVELS;
const ROC_LANE_WORDS: u32 = 2u * ROC_LEVELS + NW * ROC_WHEEL_WORDS;

// ---- per-vehicle functions (both mappings) ----

fn lead_voltage(k: u32) -> f32 {
    var u = campaign.lead_u[0];
    if (campaign.lead_n > 1u && k >= campaign.lead_k[1]) { u = campaign.lead_u[1]; }
    if (campaign.lead_n > 2u && k >= campaign.lead_k[2]) { u = campaign.lead_u[2]; }
    if (campaign.lead_n > 3u && k >= campaign.lead_k[3]) { u = campaign.lead_u[3]; }
    if (campaign.lead_n > 4u && k >= campaign.lead_k[4]) { u = campaign.lead_u[4]; }
    if (campaign.lead_n > 5u && k >= campaign.lead_k[5]) { u = campaign.lead_u[5]; }
    if (campaign.lead_n > 6u && k >= campaign.lead_k[6]) { u = campaign.lead_u[6]; }
    if (campaign.lead_n > 7u && k >= campaign.lead_k[7]) { u = campaign.lead_u[7]; }
    return u;
}

// Whether a vehicle at lateral offset y is in the lane for the followers'
// range sensors: some of its footprint is on the lane (model::platoon::in_lane).
fn in_lane(y: f32) -> bool {
    return abs(y) - campaign.half_width < campaign.half_lane_width;
}

// A vehicle leaves the lane when |Y| + width/2 > lane_width/2.
fn departs_lane(y: f32) -> bool {
    return abs(y) + campaign.half_width > campaign.half_lane_width;
}

// Whether a vehicle's forward range sensor sees another one at X gap `gap`
// (centre to centre, the other's X minus its own) and lateral offset dy: it
// is ahead within reach, and both are platoon members in the lane (members)
// or the other is in the vehicle's own path (model::platoon::sees).
fn sees(gap: f32, dy: f32, members: bool) -> bool {
    return gap > 0.0 && gap <= campaign.range && (members || abs(dy) < campaign.width);
}

// What a vehicle's range sensor finds of the others before a step, and a
// follower's command needs of it: v (NONE: nobody seen, the vehicle drives
// on the leader's profile), the X gap, the feed-forward it offers and its X
// speed (Platoons::sense, Platoons::command_voltages).
struct Sight {
    v: u32,
    gap: f32,
    ff: f32,
    xd: f32,
}

fn no_sight() -> Sight {
    return Sight(NONE, 0.0, 0.0, 0.0);
}

// What a vehicle shows the others' range sensors before a step: split X,
// lateral offset, X speed, the feed-forward it offers a follower (its last
// command as a four-wheel voltage where it is a platoon member in the lane,
// else the back-EMF voltage of its speed), flags (bit 0 removed, bit 1 a
// member in the lane).
struct PreStep {
    x_hi: f32,
    x_lo: f32,
    y: f32,
    xd: f32,
    ff: f32,
    flags: u32,
}

// PreStep of a vehicle from its state (x: its value) and last command.
fn pre_step(s: ptr<function, SplitState>, x: ptr<function, array<f32, 14>>,
            config: VehicleConfig, u_cmd: f32) -> PreStep {
    let removed = config.removed != 0u;
    let xd = x_speed(*x);
    let member = !removed && in_lane((*x)[Y]);
    let freed = countOneBits(config.freed);
    var v2v = u_cmd;
    if (freed != 0u) {
        v2v = feed_forward(u_cmd, 0.25 * f32(freed), campaign.k_over_rad, xd);
    }
    let ff = select(campaign.k_over_rad * xd, v2v, member);
    return PreStep((*s).hi[X], (*s).lo[X], (*x)[Y], xd, ff,
                   select(0u, 1u, removed) | select(0u, 2u, member));
}

// The sight of a vehicle (me) once vehicle a (q) is looked at: the nearest
// seen so far, the first in platoon order on a tie.
fn sight_update(s: Sight, a: u32, me: PreStep, q: PreStep) -> Sight {
    let gap = (q.x_hi - me.x_hi) + (q.x_lo - me.x_lo);
    let members = (q.flags & 2u) != 0u && (me.flags & 2u) != 0u;
    if (sees(gap, q.y - me.y, members) && (s.v == NONE || gap < s.gap)) {
        return Sight(a, gap, q.ff, q.xd);
    }
    return s;
}

// A vehicle's commanded voltage at step k (command_voltages), from what its
// range sensor sees and its own X speed xd before the step.
fn vehicle_command(k: u32, removed: bool, s: Sight, xd: f32) -> f32 {
    if (removed) {
        return 0.0;
    }
    if (s.v == NONE) {
        return lead_voltage(k);
    }
    let u = follower_voltage(campaign.law, s.ff, s.gap, s.xd, xd);
    // a follower brakes to a standstill but never drives backwards
    if (u < 0.0 && xd <= 0.0) {
        return 0.0;
    }
    return u;
}

// The fault effects on vehicle v's four wheels at step k (apply_faults),
// faults applied in their order.
fn vehicle_effects(lane: u32, v: u32, k: u32) -> array<WheelFaultEffect, 4> {
    var e: array<WheelFaultEffect, 4>;
    for (var j = 0u; j < 4u; j = j + 1u) { // @unroll
        e[j] = wheel_fault_effect_default();
    }
    let n_faults = min(lane_inputs[lane].n_faults, MAX_FAULTS);
    for (var n = 0u; n < n_faults; n = n + 1u) {
        let f = lane_inputs[lane].faults[n];
        if (f.vehicle == v && f.wheel < 4u) {
            let sev = fault_severity(f, k, campaign.dt);
            for (var j = 0u; j < 4u; j = j + 1u) { // @unroll
                if (f.wheel == j) {
                    var ej = e[j];
                    wheel_fault_effect_apply(&ej, f, sev);
                    e[j] = ej;
                }
            }
        }
    }
    return e;
}

// The plant inputs of vehicle v over a step (x: its state before it), and
// the voltage commanded to each wheel (cmds).
fn vehicle_inputs(lane: u32, v: u32, config: VehicleConfig, u_cmd: f32,
                  x: ptr<function, array<f32, 14>>,
                  effects: ptr<function, array<WheelFaultEffect, 4>>,
                  cmds: ptr<function, vec4<f32>>) -> VehicleInputs {
    let removed = config.removed != 0u;
    var inp: VehicleInputs;
    // lane keeping of a member's front wheels: (alpha, cos, sin)
    let keep = campaign.lateral != 0u && !removed;
    var lk = vec3<f32>(0.0, 1.0, 0.0);
    if (keep) {
        let a = lane_keeping_steer(campaign.k_y, campaign.k_theta, campaign.max_steer, (*x)[Y],
                                   (*x)[THETA]);
        let sc = m_sin_cos(a);
        lk = vec3<f32>(a, sc.y, sc.x);
    }
    for (var j = 0u; j < 4u; j = j + 1u) { // @unroll
        let e = (*effects)[j];
        let base = lane_inputs[lane].plant[v * 4u + j];
        let freed = ((config.freed >> j) & 1u) != 0u;
        inp.drive[j] = WheelDrive(base.r_m * e.r_m_factor, base.l_m * e.l_m_factor,
                                  select(base.k * e.k_factor, 0.0, freed),
                                  base.r_a * e.r_a_factor, base.j_a * e.j_a_factor);
        // a freed wheel's drive is disconnected: nothing is commanded to it
        let cmd = select(u_cmd, 0.0, freed);
        (*cmds)[j] = cmd;
        inp.u[j] = cmd * e.u_factor;
        inp.tau_f[j] = e.tau_extra;
        let steer = removed && j < 2u;
        inp.alpha[j] = select(0.0, campaign.alpha_e, steer);
        inp.cos_alpha[j] = select(1.0, campaign.cos_alpha_e, steer);
        inp.sin_alpha[j] = select(0.0, campaign.sin_alpha_e, steer);
        if (keep && j < 2u) {
            inp.alpha[j] = lk.x;
            inp.cos_alpha[j] = lk.y;
            inp.sin_alpha[j] = lk.z;
        }
    }
    return inp;
}

// Vehicle v's sensor samples after a step (k: the step count after it; x:
// its state after it), fed to its wheels' ARR windows.
fn sample_vehicle(lane: u32, v: u32, k: u32, x: ptr<function, array<f32, 14>>,
                  inp: ptr<function, VehicleInputs>,
                  effects: ptr<function, array<WheelFaultEffect, 4>>, cmds: vec4<f32>,
                  wheels: ptr<function, array<WheelState, 4>>) {
    let seed = vec2<u32>(campaign.seed_lo, campaign.seed_hi);
    let run = vec2<u32>(lane_inputs[lane].run_lo, lane_inputs[lane].run_hi);
    let noise = lane_inputs[lane].noise != 0u;
    for (var j = 0u; j < 4u; j = j + 1u) { // @unroll
        let e = (*effects)[j];
        var win = (*wheels)[j].window;
        let held = win.last;
        var i = sensor_measure(e.i_bias, e.i_gain_factor, e.i_stuck, (*x)[I0 + j], held.i);
        var wm = sensor_measure(e.w_bias, e.w_gain_factor, e.w_stuck, (*x)[W0 + j], held.w);
        if (noise) {
            let z = noise_normals(seed, run, noise_block(k, NV, v, j));
            if (!e.i_stuck) {
                i = i + lane_inputs[lane].noise_std_i * z.x;
            }
            if (!e.w_stuck) {
                wm = wm + lane_inputs[lane].noise_std_w * z.y;
            }
        }
        let f_l = estimated_tyre_force(campaign.vc.fmax, campaign.vc.c_x, wheel_px(campaign.vc, j),
                                       wheel_py(campaign.vc, j), (*inp).cos_alpha[j],
                                       (*inp).sin_alpha[j], campaign.vc.rad, (*x)[VX], (*x)[VY],
                                       (*x)[YAW], wm);
        arr_window_accumulate(&win, campaign.dt, cmds[j], Measurement(i, wm, f_l));
        (*wheels)[j].window = win;
    }
}

// Vehicle v's integration step from step k under command u and its sensor
// samples: x holds its state's value before the step and after it.
fn vehicle_step(lane: u32, v: u32, k: u32, u: f32, st: ptr<function, VehicleState>,
                x: ptr<function, array<f32, 14>>, wheels: ptr<function, array<WheelState, 4>>) {
    var effects = vehicle_effects(lane, v, k);
    var cmds = vec4<f32>(0.0);
    var inp = vehicle_inputs(lane, v, (*st).config, u, x, &effects, &cmds);
    var s = (*st).split;
    rk4_step_split(&s, campaign.dt, campaign.vc, &inp);
    (*st).split = s;
    *x = split_value(&s);
    sample_vehicle(lane, v, k + 1u, x, &inp, &effects, cmds, wheels);
}

// Whether any of a vehicle's state values is NaN or infinite.
fn any_not_finite(x: ptr<function, array<f32, 14>>) -> bool {
    var bad = false;
    for (var n = 0u; n < NS; n = n + 1u) { // @unroll
        bad = bad || !is_finite((*x)[n]);
    }
    return bad;
}

// The shadow diagnosers of wheel j of vehicle v of a lane at step k
// (sim::roc_shadows::RocShadows, a diagnosis observer of Platoons): residuals r, seen before the acting decision.
// The declared levels are a prefix (the thresholds grow with the level):
// the levels incoherent now from the first undeclared one count up, the
// counts above them reset, and the levels from the first undeclared one
// whose count reached the debounce are declared. Loops over the levels
// index storage memory (loop_iterations_per_step counts them).
fn shadow_diagnose(lane: u32, v: u32, j: u32, k: u32, r: vec2<f32>) {
    if (ROC_LEVELS == 0u) {
        return;
    }
    let base = lane * ROC_LANE_WORDS;
    let w = base + 2u * ROC_LEVELS + (v * 4u + j) * ROC_WHEEL_WORDS;
    var upto = roc[w];
    if (upto >= ROC_LEVELS) {
        return;
    }
    let counts = w + 1u;
    let declared = counts + ROC_LEVELS;
    var incoherent = true;
    for (var i = upto; i < ROC_LEVELS; i = i + 1u) {
        let c = roc[counts + i];
        if (incoherent) {
            let th = Thresholds(bitcast<f32>(roc[base + i]), bitcast<f32>(roc[base + ROC_LEVELS + i]),
                                1u);
            let cv = coherence_evaluate(r.x, r.y, th);
            incoherent = cv.x || cv.y;
        }
        if (incoherent) {
            roc[counts + i] = c + 1u;
        } else {
            if (c == 0u) {
                break;
            }
            roc[counts + i] = 0u;
        }
    }
    let d = max(lane_inputs[lane].thresholds.debounce, 1u);
    for (; upto < ROC_LEVELS; upto = upto + 1u) {
        if (roc[counts + upto] < d) {
            break;
        }
        roc[declared + upto] = k;
    }
    roc[w] = upto;
}

// One diagnosis sample of vehicle v at step k: its wheels' residuals,
// decisions and, on a new declaration, the policy (reconfigure). Returns the
// case bits of what was done. A window across a jump of the vehicle's
// command (jumped) is evaluated but not judged: the decisions and the
// shadow diagnosers hold.
fn diagnose_vehicle(lane: u32, v: u32, k: u32, config: ptr<function, VehicleConfig>,
                    jumped: bool, wheels: ptr<function, array<WheelState, 4>>) -> u32 {
    let removed = (*config).removed != 0u;
    var newly = false;
    for (var j = 0u; j < 4u; j = j + 1u) { // @unroll
        let freed = (((*config).freed >> j) & 1u) != 0u;
        var model = campaign.nominal;
        if (freed) {
            model.k = 0.0;
        }
        let win = (*wheels)[j].window;
        let r = arr_window_residuals(win, model, campaign.vc.rad);
        (*wheels)[j].window = arr_window_open(win.last);
        // freed wheels, removed vehicles and windows across a jump are masked
        if (!(removed || freed || jumped)) {
            shadow_diagnose(lane, v, j, k, r);
            let cv = coherence_evaluate(r.x, r.y, lane_inputs[lane].thresholds);
            var decision = (*wheels)[j].decision;
            if (wheel_decision_update(&decision, cv, lane_inputs[lane].thresholds.debounce)) {
                newly = true;
                (*wheels)[j].declared = k;
            }
            (*wheels)[j].decision = decision;
        }
    }
    if (!newly) {
        return 0u;
    }
    var faulty = 0u;
    for (var j = 0u; j < 4u; j = j + 1u) { // @unroll
        if ((*wheels)[j].decision.faulty != 0u) {
            faulty = faulty | (1u << j);
        }
    }
    let a = policy_decide(lane_inputs[lane].policy, faulty, *config);
    if (a.kind == ACTION_FREE) {
        (*config).freed = (*config).freed | a.wheels;
        return a.case_bit;
    } else if (a.kind == ACTION_REMOVE) {
        (*config).removed = 1u;
        return a.case_bit;
    }
    return 0u;
}

// Extent of footprint (sin, cos) = sc along an axis (Footprint::overlaps).
fn footprint_extent(sc: vec2<f32>, axis: vec2<f32>) -> f32 {
    return campaign.half_length * abs(sc.y * axis.x + sc.x * axis.y)
        + campaign.half_width * abs(-sc.x * axis.x + sc.y * axis.y);
}

// The X speed of a state's value as the string monitors watch it
// (Platoons::watch_string): subnormal speeds as 0
// (mission::SUBNORMAL_SPEED_M_S, the smallest normal f32).
fn watched_speed(x: array<f32, 14>) -> f32 {
    let xd = x_speed(x);
    return select(xd, 0.0, abs(xd) < 1.17549435e-38);
}

// Where a vehicle is, as the mission monitors see it after a step: split X
// and Y, the heading's value, removed (0 or 1), and the X speed of its
// state's value (watched_speed, which the caller gives).
struct Pose {
    x_hi: f32,
    x_lo: f32,
    y_hi: f32,
    y_lo: f32,
    theta: f32,
    removed: u32,
    xd: f32,
}

fn pose_of(s: ptr<function, SplitState>, removed: u32, xd: f32) -> Pose {
    return Pose((*s).hi[X], (*s).lo[X], (*s).hi[Y], (*s).lo[Y], (*s).hi[THETA] + (*s).lo[THETA],
                removed, xd);
}

// The lowest finite f32: below every gap a pose can give (WGSL has no
// infinite literal).
const F32_LOWEST: f32 = -3.40282347e38;

// The separation of the oriented footprints of vehicles at poses a and b
// (mission::Footprint::separation): the largest gap along the four edge
// normals, at most 0 exactly when they overlap.
fn footprint_separation(a: Pose, b: Pose) -> f32 {
    let dx = (b.x_hi - a.x_hi) + (b.x_lo - a.x_lo);
    let dy = (b.y_hi - a.y_hi) + (b.y_lo - a.y_lo);
    let ta = m_sin_cos(a.theta);
    let tb = m_sin_cos(b.theta);
    let axes = array<vec2<f32>, 4>(vec2<f32>(ta.y, ta.x), vec2<f32>(-ta.x, ta.y),
                                   vec2<f32>(tb.y, tb.x), vec2<f32>(-tb.x, tb.y));
    var sep = F32_LOWEST;
    for (var n = 0u; n < 4u; n = n + 1u) { // @unroll
        let gap = abs(dx * axes[n].x + dy * axes[n].y)
            - (footprint_extent(ta, axes[n]) + footprint_extent(tb, axes[n]));
        sep = select(sep, gap, gap > sep);
    }
    return sep;
}

// Whether the bounding circles of the footprints at poses a and b touch
// (the quick rejection of mission::Footprint::overlaps_within).
fn within_reach(a: Pose, b: Pose) -> bool {
    let dx = (b.x_hi - a.x_hi) + (b.x_lo - a.x_lo);
    let dy = (b.y_hi - a.y_hi) + (b.y_lo - a.y_lo);
    return !(dx * dx + dy * dy > campaign.footprint_r2);
}

// The collision monitor over one pair a < b of a lane at step k
// (Supervisor::watch_mission): the collision margin, and the first
// collision while none was seen (mission::Footprint::overlaps, removed
// vehicles included).
fn watch_pair(h: ptr<function, LaneHead>, k: u32, pa: Pose, pb: Pose) {
    let sep = footprint_separation(pa, pb);
    (*h).min_separation = select((*h).min_separation, sep, sep < (*h).min_separation);
    if ((*h).collision_k == NONE && within_reach(pa, pb) && !(sep > 0.0)) {
        (*h).collision_k = k;
    }
}

// The lane's scalars (LaneState's head): step, divergence, monitors, cases.
struct LaneHead {
    k: u32,
    diverged: u32,
    collision_k: u32,
    departure_k: u32,
    cases: u32,
    min_gap: f32,
    max_abs_y: f32,
    min_separation: f32,
}

fn load_head(i: u32) -> LaneHead {
    return LaneHead(lane_states[i].k, lane_states[i].diverged, lane_states[i].collision_k,
                    lane_states[i].departure_k, lane_states[i].cases, lane_states[i].min_gap,
                    lane_states[i].max_abs_y, lane_states[i].min_separation);
}

fn store_head(i: u32, h: LaneHead) {
    lane_states[i].k = h.k;
    lane_states[i].diverged = h.diverged;
    lane_states[i].collision_k = h.collision_k;
    lane_states[i].departure_k = h.departure_k;
    lane_states[i].cases = h.cases;
    lane_states[i].min_gap = h.min_gap;
    lane_states[i].max_abs_y = h.max_abs_y;
    lane_states[i].min_separation = h.min_separation;
}

// What a vehicle at pose p shows the others' range sensors (PreStep without
// the feed-forward, which the monitors do not need).
fn pose_pre(p: Pose) -> PreStep {
    let y = p.y_hi + p.y_lo;
    let member = p.removed == 0u && in_lane(y);
    return PreStep(p.x_hi, p.x_lo, y, p.xd, 0.0,
                   select(0u, 1u, p.removed != 0u) | select(0u, 2u, member));
}

// The monitors of one member (not removed) at pose p (watch_mission's
// member loop), with s what its range sensor sees after the step.
fn watch_member(h: ptr<function, LaneHead>, k: u32, p: Pose, s: Sight) {
    let y = p.y_hi + p.y_lo;
    let ay = abs(y);
    (*h).max_abs_y = select((*h).max_abs_y, ay, ay > (*h).max_abs_y);
    if ((*h).departure_k == NONE && departs_lane(y)) {
        (*h).departure_k = k;
    }
    // the gap it keeps to the vehicle it follows
    if (s.v != NONE) {
        (*h).min_gap = select((*h).min_gap, s.gap, s.gap < (*h).min_gap);
    }
}

// The string monitors of one member (not removed) at pose p
// (Platoons::watch_string), with s what its range sensor sees after the
// step: its X speed and, where it follows a vehicle, its spacing error and
// time to collision (the bumper gap over the closing speed where it closes
// in).
fn watch_string(w: ptr<function, StringWatch>, p: Pose, s: Sight) {
    (*w).min_xd = select((*w).min_xd, p.xd, p.xd < (*w).min_xd);
    (*w).max_xd = select((*w).max_xd, p.xd, p.xd > (*w).max_xd);
    if (s.v != NONE) {
        let e = abs(s.gap - campaign.law.s_ref);
        (*w).peak_error = select((*w).peak_error, e, e > (*w).peak_error);
        let closing = p.xd - s.xd;
        if (closing > 0.0) {
            let ttc = max(s.gap - 2.0 * campaign.half_length, 0.0) / closing;
            (*w).min_ttc = select((*w).min_ttc, ttc, ttc < (*w).min_ttc);
        }
    }
}

// The lane's metrics (engine::LaneMetrics before the host's f64 conversions)
// but the per-wheel declarations, which each vehicle writes.
struct OutputHead {
    leader: u32,
    leader_x_hi: f32,
    leader_x_lo: f32,
    vehicles_removed: u32,
    wheels_freed: u32,
}

fn output_head_new() -> OutputHead {
    return OutputHead(NONE, 0.0, 0.0, 0u, 0u);
}

// Counts vehicle v (in order) into the output head.
fn output_count(o: ptr<function, OutputHead>, v: u32, config: VehicleConfig, x_hi: f32,
                x_lo: f32) {
    if (config.removed != 0u) {
        (*o).vehicles_removed = (*o).vehicles_removed + 1u;
    } else if ((*o).leader == NONE) {
        (*o).leader = v;
        (*o).leader_x_hi = x_hi;
        (*o).leader_x_lo = x_lo;
    }
    (*o).wheels_freed = (*o).wheels_freed + countOneBits(config.freed);
}

fn write_output_head(i: u32, h: LaneHead, o: OutputHead) {
    lane_outputs[i].leader = o.leader;
    lane_outputs[i].leader_x_hi = o.leader_x_hi;
    lane_outputs[i].leader_x_lo = o.leader_x_lo;
    lane_outputs[i].flags = select(0u, 1u, h.collision_k != NONE)
        | select(0u, 2u, h.departure_k != NONE) | select(0u, 4u, h.diverged != 0u);
    lane_outputs[i].vehicles_removed = o.vehicles_removed;
    lane_outputs[i].wheels_freed = o.wheels_freed;
    lane_outputs[i].cases = h.cases;
    lane_outputs[i].steps = h.k;
    lane_outputs[i].collision_k = h.collision_k;
    lane_outputs[i].departure_k = h.departure_k;
    lane_outputs[i].min_gap = h.min_gap;
    lane_outputs[i].max_abs_y = h.max_abs_y;
    lane_outputs[i].min_separation = h.min_separation;
}

fn load_wheels(i: u32, v: u32) -> array<WheelState, 4> {
    var w: array<WheelState, 4>;
    for (var j = 0u; j < 4u; j = j + 1u) { // @unroll
        w[j] = lane_states[i].wheels[v * 4u + j];
    }
    return w;
}

fn store_wheels(i: u32, v: u32, w: ptr<function, array<WheelState, 4>>) {
    for (var j = 0u; j < 4u; j = j + 1u) { // @unroll
        lane_states[i].wheels[v * 4u + j] = (*w)[j];
    }
}

// ---- run_lanes: one invocation per lane ----

// This invocation's lane and its scalars; its vehicles and wheels stay in
// lane_states[lane].
var<private> lane: u32;
var<private> head: LaneHead;

fn lane_pose(v: u32) -> Pose {
    var s = lane_states[lane].vehicles[v].split;
    return pose_of(&s, lane_states[lane].vehicles[v].config.removed,
                   lane_states[lane].vehicles[v].offer_xd);
}

// What vehicle v of this lane shows the range sensors before a step, from
// its state and the offer lane_step wrote.
fn lane_sensed(v: u32) -> PreStep {
    let hi = lane_states[lane].vehicles[v].split.hi;
    let lo = lane_states[lane].vehicles[v].split.lo;
    let removed = lane_states[lane].vehicles[v].config.removed != 0u;
    let y = hi[Y] + lo[Y];
    let member = !removed && in_lane(y);
    return PreStep(hi[X], lo[X], y, lane_states[lane].vehicles[v].offer_xd,
                   lane_states[lane].vehicles[v].offer_ff,
                   select(0u, 1u, removed) | select(0u, 2u, member));
}

fn watch_mission(k: u32) {
    var h = head;
    // each vehicle's watched X speed after the step, once, where lane_pose
    // reads it (the next step sets its offer from the state again)
    for (var v = 0u; v < NV; v = v + 1u) {
        var s = lane_states[lane].vehicles[v].split;
        lane_states[lane].vehicles[v].offer_xd = watched_speed(split_value(&s));
    }
    for (var a = 0u; a < NV; a = a + 1u) {
        let pa = lane_pose(a);
        for (var b = a + 1u; b < NV; b = b + 1u) {
            watch_pair(&h, k, pa, lane_pose(b));
        }
    }
    for (var v = 0u; v < NV; v = v + 1u) {
        let p = lane_pose(v);
        if (p.removed == 0u) {
            let me = pose_pre(p);
            var sight = no_sight();
            for (var a = 0u; a < NV; a = a + 1u) {
                if (a != v) {
                    sight = sight_update(sight, a, me, pose_pre(lane_pose(a)));
                }
            }
            watch_member(&h, k, p, sight);
            if (k >= campaign.string_from_k) {
                var w = lane_states[lane].vehicles[v].string;
                watch_string(&w, p, sight);
                lane_states[lane].vehicles[v].string = w;
            }
        }
    }
    head = h;
}

// One integration step (PlatoonSim::step). Every command is set from the
// state before the step (what each range sensor sees, the feed-forward the
// vehicle seen offers from its last command); then the vehicles, independent
// within the step, are moved and sampled in turn.
fn lane_step() {
    if (head.diverged != 0u) {
        return;
    }
    let k = head.k;
    // what each vehicle offers a follower
    for (var v = 0u; v < NV; v = v + 1u) {
        var st = lane_states[lane].vehicles[v];
        var s = st.split;
        var x = split_value(&s);
        let q = pre_step(&s, &x, st.config, st.u_cmd);
        lane_states[lane].vehicles[v].offer_ff = q.ff;
        lane_states[lane].vehicles[v].offer_xd = q.xd;
    }
    // the commands
    for (var v = 0u; v < NV; v = v + 1u) {
        let me = lane_sensed(v);
        var sight = no_sight();
        for (var a = 0u; a < NV; a = a + 1u) {
            if (a != v) {
                sight = sight_update(sight, a, me, lane_sensed(a));
            }
        }
        let removed = lane_states[lane].vehicles[v].config.removed != 0u;
        let u = vehicle_command(k, removed, sight, me.xd);
        lane_states[lane].vehicles[v].u_next = u;
        if (abs(u - lane_states[lane].vehicles[v].u_cmd) > campaign.jump_mask) {
            lane_states[lane].vehicles[v].jumped = 1u;
        }
    }
    for (var v = 0u; v < NV; v = v + 1u) {
        var st = lane_states[lane].vehicles[v];
        var s = st.split;
        var x = split_value(&s);
        st.u_cmd = st.u_next;
        var wheels = load_wheels(lane, v);
        vehicle_step(lane, v, k, st.u_cmd, &st, &x, &wheels);
        lane_states[lane].vehicles[v].split = st.split;
        lane_states[lane].vehicles[v].u_cmd = st.u_cmd;
        store_wheels(lane, v, &wheels);
    }
    head.k = k + 1u;
    if (head.k % max(campaign.steps_per_sample, 1u) == 0u) {
        for (var v = 0u; v < NV; v = v + 1u) {
            var s = lane_states[lane].vehicles[v].split;
            var x = split_value(&s);
            if (any_not_finite(&x)) {
                head.diverged = 1u;
                return;
            }
        }
        for (var v = 0u; v < NV; v = v + 1u) {
            var config = lane_states[lane].vehicles[v].config;
            var wheels = load_wheels(lane, v);
            let jumped = lane_states[lane].vehicles[v].jumped != 0u;
            lane_states[lane].vehicles[v].jumped = 0u;
            head.cases = head.cases | diagnose_vehicle(lane, v, head.k, &config, jumped, &wheels);
            lane_states[lane].vehicles[v].config = config;
            store_wheels(lane, v, &wheels);
        }
        watch_mission(head.k);
    }
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn run_lanes(@builtin(global_invocation_id) gid: vec3<u32>,
             @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * WORKGROUP_SIZE;
    if (i >= dispatch.lanes) {
        return;
    }
    lane = i;
    head = load_head(i);
    let end = min(head.k + min(dispatch.steps, campaign.total_steps), campaign.total_steps);
    while (head.k < end && head.diverged == 0u) {
        lane_step();
    }
    store_head(i, head);
    var o = output_head_new();
    for (var v = 0u; v < NV; v = v + 1u) {
        output_count(&o, v, lane_states[i].vehicles[v].config,
                     lane_states[i].vehicles[v].split.hi[X], lane_states[i].vehicles[v].split.lo[X]);
        lane_outputs[i].x_hi[v] = lane_states[i].vehicles[v].split.hi[X];
        lane_outputs[i].x_lo[v] = lane_states[i].vehicles[v].split.lo[X];
        lane_outputs[i].string[v] = lane_states[i].vehicles[v].string;
        for (var j = 0u; j < 4u; j = j + 1u) { // @unroll
            lane_outputs[i].declared[v * 4u + j] = lane_states[i].wheels[v * 4u + j].declared;
        }
    }
    write_output_head(i, head, o);
}

// ---- run_vehicles: one invocation per vehicle ----

// Platoons per workgroup: the workgroup is VEHICLE_LANES whole platoons.
const VEHICLE_LANES: u32 = max(1u, WORKGROUP_SIZE / NV);
const WG_VEHICLES: u32 = VEHICLE_LANES * NV;

// Double-buffered by step parity: one barrier per step orders every write
// of a step after every read of the step before.
var<workgroup> wg_pre: array<array<PreStep, WG_VEHICLES>, 2>;
// At a diagnosis sample: a state value is not finite; at the end of a
// dispatch: case bits | freed wheels << 8.
var<workgroup> wg_word: array<u32, WG_VEHICLES>;
// At a diagnosis sample (after it) and at the end of a dispatch: the poses.
var<workgroup> wg_pose: array<Pose, WG_VEHICLES>;

// watch_mission over the lane's poses in wg_pose[base..base + NV].
fn watch_mission_wg(h: ptr<function, LaneHead>, base: u32, k: u32) {
    for (var a = 0u; a < NV; a = a + 1u) {
        let pa = wg_pose[base + a];
        for (var b = a + 1u; b < NV; b = b + 1u) {
            watch_pair(h, k, pa, wg_pose[base + b]);
        }
    }
    for (var v = 0u; v < NV; v = v + 1u) {
        let p = wg_pose[base + v];
        if (p.removed == 0u) {
            let me = pose_pre(p);
            var sight = no_sight();
            for (var a = 0u; a < NV; a = a + 1u) {
                if (a != v) {
                    sight = sight_update(sight, a, me, pose_pre(wg_pose[base + a]));
                }
            }
            watch_member(h, k, p, sight);
        }
    }
}

// Every invocation runs every step of the dispatch and reaches every
// barrier (a lane past the chunk's end or diverged only skips the work):
// the barriers stay in uniform control flow.
@compute @workgroup_size(WG_VEHICLES)
fn run_vehicles(@builtin(local_invocation_index) li: u32,
                @builtin(workgroup_id) wid: vec3<u32>,
                @builtin(num_workgroups) nwg: vec3<u32>) {
    let slot = li / NV;
    let v = li % NV;
    let base = slot * NV;
    let i = (wid.x + wid.y * nwg.x) * VEHICLE_LANES + slot;
    let valid = i < dispatch.lanes;
    var h: LaneHead;
    var st: VehicleState;
    var wheels: array<WheelState, 4>;
    if (valid) {
        h = load_head(i);
        st = lane_states[i].vehicles[v];
        wheels = load_wheels(i, v);
    } else {
        h.diverged = 1u;
    }
    var cases = 0u;
    let sps = max(campaign.steps_per_sample, 1u);
    for (var t = 0u; t < dispatch.steps; t = t + 1u) {
        let live = h.diverged == 0u && h.k < campaign.total_steps;
        let k = h.k;
        let parity = t & 1u;
        var s = st.split;
        var x = split_value(&s);
        let removed = st.config.removed != 0u;
        let me = pre_step(&s, &x, st.config, st.u_cmd);
        wg_pre[parity][li] = me;
        workgroupBarrier();
        if (live) {
            // what its range sensor sees of the others before the step
            var sight = no_sight();
            for (var a = 0u; a < NV; a = a + 1u) {
                if (a != v) {
                    sight = sight_update(sight, a, me, wg_pre[parity][base + a]);
                }
            }
            let u = vehicle_command(k, removed, sight, me.xd);
            if (abs(u - st.u_cmd) > campaign.jump_mask) {
                st.jumped = 1u;
            }
            st.u_cmd = u;
            vehicle_step(i, v, k, st.u_cmd, &st, &x, &wheels);
            h.k = k + 1u;
        }
        // a diagnosis sample: the same step for every live lane
        if ((dispatch.k0 + t + 1u) % sps == 0u) {
            wg_word[li] = select(0u, 1u, live && any_not_finite(&x));
            workgroupBarrier();
            var bad = false;
            for (var a = 0u; a < NV; a = a + 1u) {
                bad = bad || wg_word[base + a] != 0u;
            }
            let diagnosed = live && !bad;
            if (live && bad) {
                h.diverged = 1u;
            }
            if (diagnosed) {
                var config = st.config;
                cases = cases | diagnose_vehicle(i, v, h.k, &config, st.jumped != 0u, &wheels);
                st.config = config;
                st.jumped = 0u;
            }
            var after = st.split;
            wg_pose[li] = pose_of(&after, st.config.removed, watched_speed(split_value(&after)));
            workgroupBarrier();
            if (diagnosed && v == 0u) {
                watch_mission_wg(&h, base, h.k);
            }
            // each member its own string monitors
            if (diagnosed && st.config.removed == 0u && h.k >= campaign.string_from_k) {
                let p = wg_pose[li];
                let me = pose_pre(p);
                var sight = no_sight();
                for (var a = 0u; a < NV; a = a + 1u) {
                    if (a != v) {
                        sight = sight_update(sight, a, me, pose_pre(wg_pose[base + a]));
                    }
                }
                var w = st.string;
                watch_string(&w, p, sight);
                st.string = w;
            }
        }
    }
    // the lane's results: every vehicle its own, the first one the lane's
    workgroupBarrier();
    var last = st.split;
    // (the speed is not read at the end)
    wg_pose[li] = pose_of(&last, st.config.removed, 0.0);
    wg_word[li] = cases | (st.config.freed << 8u);
    if (valid) {
        lane_states[i].vehicles[v] = st;
        store_wheels(i, v, &wheels);
        for (var j = 0u; j < 4u; j = j + 1u) { // @unroll
            lane_outputs[i].declared[v * 4u + j] = wheels[j].declared;
        }
        lane_outputs[i].x_hi[v] = st.split.hi[X];
        lane_outputs[i].x_lo[v] = st.split.lo[X];
        lane_outputs[i].string[v] = st.string;
    }
    workgroupBarrier();
    if (valid && v == 0u) {
        var o = output_head_new();
        for (var a = 0u; a < NV; a = a + 1u) {
            let q = wg_pose[base + a];
            let word = wg_word[base + a];
            h.cases = h.cases | (word & 255u);
            output_count(&o, a, VehicleConfig(word >> 8u, q.removed), q.x_hi, q.x_lo);
        }
        store_head(i, h);
        write_output_head(i, h, o);
    }
}
