// Test entry points for tests/it/gpu_parity.rs: each evaluates one function of
// the library files (model.wgsl, faults.wgsl, fdi.wgsl) on cases written by
// the test, which compares the words with the Rust functions they mirror.
// Compiled after the library files.

struct ParityParams {
    n: u32,
    dt: f32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> parity: ParityParams;
@group(0) @binding(1) var<storage, read> parity_in: array<u32>;
@group(0) @binding(2) var<storage, read_write> parity_out: array<u32>;
@group(0) @binding(3) var<storage, read> parity_vc: VehicleConsts;

const PARITY_WG: u32 = 64u;

fn parity_index(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * PARITY_WG;
}

fn in_f32(i: u32) -> f32 {
    return bitcast<f32>(parity_in[i]);
}

// 54 words per case: VehicleInputs (drive[4] as r_m, l_m, k, r_a, j_a; u[4];
// tau_f[4]; alpha[4]; cos_alpha[4]; sin_alpha[4]) then the state (14).
// Out: the 14 derivatives.
@compute @workgroup_size(64)
fn derivative_cases(@builtin(global_invocation_id) gid: vec3<u32>,
                    @builtin(num_workgroups) nwg: vec3<u32>) {
    let c = parity_index(gid, nwg);
    if (c >= parity.n) {
        return;
    }
    let b = 54u * c;
    var inp: VehicleInputs;
    for (var j = 0u; j < 4u; j = j + 1u) {
        let d = b + 5u * j;
        inp.drive[j] = WheelDrive(in_f32(d), in_f32(d + 1u), in_f32(d + 2u), in_f32(d + 3u), in_f32(d + 4u));
        inp.u[j] = in_f32(b + 20u + j);
        inp.tau_f[j] = in_f32(b + 24u + j);
        inp.alpha[j] = in_f32(b + 28u + j);
        inp.cos_alpha[j] = in_f32(b + 32u + j);
        inp.sin_alpha[j] = in_f32(b + 36u + j);
    }
    var s: array<f32, 14>;
    for (var n = 0u; n < NS; n = n + 1u) {
        s[n] = in_f32(b + 40u + n);
    }
    var ds = vehicle_derivatives(parity_vc, &inp, &s);
    for (var n = 0u; n < NS; n = n + 1u) {
        parity_out[14u * c + n] = bitcast<u32>(ds[n]);
    }
}

// 8 words per case: seed (lo, hi), run (lo, hi), block, 3 pad.
// Out, 2 words: noise_normals.
@compute @workgroup_size(64)
fn noise_cases(@builtin(global_invocation_id) gid: vec3<u32>,
               @builtin(num_workgroups) nwg: vec3<u32>) {
    let c = parity_index(gid, nwg);
    if (c >= parity.n) {
        return;
    }
    let b = 8u * c;
    let z = noise_normals(vec2<u32>(parity_in[b], parity_in[b + 1u]),
                          vec2<u32>(parity_in[b + 2u], parity_in[b + 3u]), parity_in[b + 4u]);
    parity_out[2u * c] = bitcast<u32>(z.x);
    parity_out[2u * c + 1u] = bitcast<u32>(z.y);
}

// 1 word per case: x. Out, 4 words: m_tanh(x), m_sin_cos(x), m_exp(x).
@compute @workgroup_size(64)
fn math_cases(@builtin(global_invocation_id) gid: vec3<u32>,
              @builtin(num_workgroups) nwg: vec3<u32>) {
    let c = parity_index(gid, nwg);
    if (c >= parity.n) {
        return;
    }
    let x = in_f32(c);
    let sc = m_sin_cos(x);
    parity_out[4u * c] = bitcast<u32>(m_tanh(x));
    parity_out[4u * c + 1u] = bitcast<u32>(sc.x);
    parity_out[4u * c + 2u] = bitcast<u32>(sc.y);
    parity_out[4u * c + 3u] = bitcast<u32>(m_exp(x));
}

// 20 words per case: a Fault (16), the step k, 3 pad.
// Out, 1 word: fault_severity(fault, k, parity.dt).
@compute @workgroup_size(64)
fn severity_cases(@builtin(global_invocation_id) gid: vec3<u32>,
                  @builtin(num_workgroups) nwg: vec3<u32>) {
    let c = parity_index(gid, nwg);
    if (c >= parity.n) {
        return;
    }
    let b = 20u * c;
    let f = Fault(parity_in[b], parity_in[b + 1u], parity_in[b + 2u], parity_in[b + 3u],
                  parity_in[b + 4u], parity_in[b + 5u], in_f32(b + 6u), in_f32(b + 7u),
                  in_f32(b + 8u), in_f32(b + 9u), parity_in[b + 10u], parity_in[b + 11u],
                  parity_in[b + 12u], parity_in[b + 13u], parity_in[b + 14u], parity_in[b + 15u]);
    parity_out[c] = bitcast<u32>(fault_severity(f, parity_in[b + 16u], parity.dt));
}
