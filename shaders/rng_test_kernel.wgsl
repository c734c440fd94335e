// Test kernel for shaders/rng.wgsl (compiled after it; used by tests/it/philox.rs,
// which mirrors each output word in Rust and demands bit-for-bit equality).

struct RngTestParams {
    n: u32,
    seed_lo: u32,
    seed_hi: u32,
    stream: u32,
    run_base_lo: u32,
    run_base_hi: u32,
    _pad0: u32,
    _pad1: u32,
}

// philox_cases: 8 words per case: ctr[4], key[2], a, b.
@group(0) @binding(0) var<storage, read> rng_test_in: array<u32>;
// philox_cases: 16 words per case; run_streams: 16 words per run (see below).
@group(0) @binding(1) var<storage, read_write> rng_test_out: array<u32>;
@group(0) @binding(2) var<uniform> rng_test_params: RngTestParams;

const RNG_TEST_WG: u32 = 64u;

// Global index of a 1D problem spread over a 2D grid (gpu::dispatch_size_1d).
fn rng_test_index(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * RNG_TEST_WG;
}

@compute @workgroup_size(64)
fn philox_cases(@builtin(global_invocation_id) gid: vec3<u32>,
                @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = rng_test_index(gid, nwg);
    if (i >= rng_test_params.n) {
        return;
    }
    let b = 8u * i;
    let ctr = vec4<u32>(rng_test_in[b], rng_test_in[b + 1u], rng_test_in[b + 2u], rng_test_in[b + 3u]);
    let key = vec2<u32>(rng_test_in[b + 4u], rng_test_in[b + 5u]);
    let x = rng_test_in[b + 6u];
    let y = rng_test_in[b + 7u];
    let o = 16u * i;
    let block = philox4x32_10(ctr, key);
    let one_round = philox4x32_round(ctr, key);
    let hl = mulhilo(x, y);
    for (var k = 0u; k < 4u; k = k + 1u) {
        rng_test_out[o + k] = block[k];
        rng_test_out[o + 4u + k] = bitcast<u32>(u32_to_uniform_f32(block[k]));
        rng_test_out[o + 12u + k] = one_round[k];
    }
    rng_test_out[o + 8u] = hl.x;
    rng_test_out[o + 9u] = hl.y;
    rng_test_out[o + 10u] = bitcast<u32>(u32_to_open_uniform_f32(x));
    rng_test_out[o + 11u] = u32_below(x, y);
}

// One RunRng per run index run_base + i; 16 words per run:
// 4 x next_u32, 3 x uniform_f32, 2 x open_uniform_f32, 2 x below(7),
// 2 x normal_f32 (2 words each), 2 x uniform_range_f32(-1, 3), words drawn.
@compute @workgroup_size(64)
fn run_streams(@builtin(global_invocation_id) gid: vec3<u32>,
               @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = rng_test_index(gid, nwg);
    if (i >= rng_test_params.n) {
        return;
    }
    let lo = rng_test_params.run_base_lo + i;
    let carry = select(0u, 1u, lo < i);
    let run = vec2<u32>(lo, rng_test_params.run_base_hi + carry);
    let seed = vec2<u32>(rng_test_params.seed_lo, rng_test_params.seed_hi);
    var rng = run_rng_new(seed, run, rng_test_params.stream);
    let o = 16u * i;
    for (var k = 0u; k < 4u; k = k + 1u) {
        rng_test_out[o + k] = run_rng_next_u32(&rng);
    }
    for (var k = 4u; k < 7u; k = k + 1u) {
        rng_test_out[o + k] = bitcast<u32>(run_rng_uniform_f32(&rng));
    }
    rng_test_out[o + 7u] = bitcast<u32>(run_rng_open_uniform_f32(&rng));
    rng_test_out[o + 8u] = bitcast<u32>(run_rng_open_uniform_f32(&rng));
    rng_test_out[o + 9u] = run_rng_below(&rng, 7u);
    rng_test_out[o + 10u] = run_rng_below(&rng, 7u);
    rng_test_out[o + 11u] = bitcast<u32>(run_rng_normal_f32(&rng));
    rng_test_out[o + 12u] = bitcast<u32>(run_rng_normal_f32(&rng));
    rng_test_out[o + 13u] = bitcast<u32>(run_rng_uniform_range_f32(&rng, -1.0, 3.0));
    rng_test_out[o + 14u] = bitcast<u32>(run_rng_uniform_range_f32(&rng, -1.0, 3.0));
    // Words drawn: 4 + 3 + 2 + 2 + 4 + 2 = 17, so the stream is in its 5th block.
    rng_test_out[o + 15u] = rng.ctr.x * 4u - (4u - rng.next);
}
