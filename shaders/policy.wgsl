// S_r: the reconfiguration policies, mirroring src/reconfig/mod.rs (the
// paper's Fig. 8 and the three policies compared with it). Library file.
//
// Wheel sets are bit sets (bit j for wheel j, 0-based), as WheelSet.

// Policy::id().
const POLICY_PAPER: u32 = 0u;
const POLICY_NONE: u32 = 1u;
const POLICY_FREE_FAULTY_ONLY: u32 = 2u;
const POLICY_REMOVE_VEHICLE: u32 = 3u;

const ACTION_NOTHING: u32 = 0u;
const ACTION_FREE: u32 = 1u;
const ACTION_REMOVE: u32 = 2u;

// Case bits (LaneMetrics::case_bit).
const CASE_I: u32 = 1u;
const CASE_II: u32 = 2u;
const CASE_III: u32 = 4u;
const CASE_FREE: u32 = 8u;
const CASE_REMOVE: u32 = 16u;

const WHEELS_FRONT: u32 = 3u;
const WHEELS_REAR: u32 = 12u;

// What has been done to a vehicle so far (VehicleConfig; removed: 0 or 1).
struct VehicleConfig {
    freed: u32,
    removed: u32,
}

// A policy's decision for one vehicle: kind, wheels to free, case bit.
struct Action {
    kind: u32,
    wheels: u32,
    case_bit: u32,
}

fn action_nothing() -> Action {
    return Action(ACTION_NOTHING, 0u, 0u);
}

fn is_subset(a: u32, b: u32) -> bool {
    return (a & ~b) == 0u;
}

// The wheels and their axle partners (1<->2, 3<->4).
fn with_partners(w: u32) -> u32 {
    return w | ((w & 5u) << 1u) | ((w & 10u) >> 1u);
}

// The paper's strategy: Cases I, II and III.
fn paper_decide(faulty: u32, config: VehicleConfig) -> Action {
    if (config.removed != 0u || faulty == 0u) {
        return action_nothing();
    }
    // every wheel that is or would be handled must lie on one axle
    let handled = faulty | config.freed;
    let one_axle = is_subset(handled, WHEELS_FRONT) || is_subset(handled, WHEELS_REAR);
    let new_wheels = faulty & ~config.freed;
    if (new_wheels == 0u) {
        return action_nothing();
    }
    if (one_axle) {
        let case_bit = select(CASE_I, CASE_II, countOneBits(faulty) >= 2u);
        return Action(ACTION_FREE, with_partners(new_wheels), case_bit);
    }
    return Action(ACTION_REMOVE, 0u, CASE_III);
}

// No reconfiguration: faults are detected and reported, nothing is done.
fn none_decide(faulty: u32, config: VehicleConfig) -> Action {
    return action_nothing();
}

// Free only the faulty wheels, never the axle partner, never remove.
fn free_faulty_only_decide(faulty: u32, config: VehicleConfig) -> Action {
    let new_wheels = faulty & ~config.freed;
    if (config.removed != 0u || new_wheels == 0u) {
        return action_nothing();
    }
    return Action(ACTION_FREE, new_wheels, CASE_FREE);
}

// Remove a vehicle as soon as any of its wheels is faulty.
fn remove_vehicle_decide(faulty: u32, config: VehicleConfig) -> Action {
    if (config.removed != 0u || faulty == 0u) {
        return action_nothing();
    }
    return Action(ACTION_REMOVE, 0u, CASE_REMOVE);
}

// Policy::decide.
fn policy_decide(policy: u32, faulty: u32, config: VehicleConfig) -> Action {
    switch policy {
        case POLICY_PAPER: {
            return paper_decide(faulty, config);
        }
        case POLICY_FREE_FAULTY_ONLY: {
            return free_faulty_only_decide(faulty, config);
        }
        case POLICY_REMOVE_VEHICLE: {
            return remove_vehicle_decide(faulty, config);
        }
        default: {
            return none_decide(faulty, config);
        }
    }
}
