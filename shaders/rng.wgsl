// Counter-based random numbers: Philox4x32-10 (Salmon et al., SC'11;
// Random123). Library file: no bindings, no entry point; a kernel is compiled
// from this file concatenated with the others (src/engine/wgsl.rs).
//
// Mirrors src/rng.rs function by function; the counter layout, the word budget
// of each draw and the conversions are documented there. Seeds and run indices
// are u64 on the host; WGSL has no 64-bit integers, so they travel as
// vec2<u32>(low, high).

const PHILOX_M4X32_0: u32 = 0xD2511F53u;
const PHILOX_M4X32_1: u32 = 0xCD9E8D57u;
const PHILOX_W32_0: u32 = 0x9E3779B9u;
const PHILOX_W32_1: u32 = 0xBB67AE85u;
const RNG_PI: f32 = 3.14159265358979323846;
// 2^-24
const RNG_INV_2_24: f32 = 5.9604644775390625e-8;

// (hi, lo) words of the 64-bit product a * b. The high word is built from
// 16-bit limbs: a = a1 2^16 + a0, b = b1 2^16 + b0, every partial product
// fits in 32 bits and `mid` (< 3 * 2^16) carries into the high word.
fn mulhilo(a: u32, b: u32) -> vec2<u32> {
    let a0 = a & 0xffffu;
    let a1 = a >> 16u;
    let b0 = b & 0xffffu;
    let b1 = b >> 16u;
    let ll = a0 * b0;
    let lh = a0 * b1;
    let hl = a1 * b0;
    let hh = a1 * b1;
    let mid = (ll >> 16u) + (lh & 0xffffu) + (hl & 0xffffu);
    let hi = hh + (lh >> 16u) + (hl >> 16u) + (mid >> 16u);
    return vec2<u32>(hi, a * b);
}

fn philox4x32_round(ctr: vec4<u32>, key: vec2<u32>) -> vec4<u32> {
    let p0 = mulhilo(PHILOX_M4X32_0, ctr.x);
    let p1 = mulhilo(PHILOX_M4X32_1, ctr.z);
    return vec4<u32>(p1.x ^ ctr.y ^ key.x, p1.y, p0.x ^ ctr.w ^ key.y, p0.y);
}

fn philox4x32_bumpkey(key: vec2<u32>) -> vec2<u32> {
    return key + vec2<u32>(PHILOX_W32_0, PHILOX_W32_1);
}

fn philox4x32_10(ctr_in: vec4<u32>, key_in: vec2<u32>) -> vec4<u32> {
    var ctr = philox4x32_round(ctr_in, key_in);
    var key = key_in;
    for (var r = 1u; r < 10u; r = r + 1u) {
        key = philox4x32_bumpkey(key);
        ctr = philox4x32_round(ctr, key);
    }
    return ctr;
}

// [0, 1) from the top 24 bits; exact, bit-identical to Rust u32_to_uniform_f32.
fn u32_to_uniform_f32(x: u32) -> f32 {
    return f32(x >> 8u) * RNG_INV_2_24;
}

// (0, 1] from the top 24 bits.
fn u32_to_open_uniform_f32(x: u32) -> f32 {
    return f32((x >> 8u) + 1u) * RNG_INV_2_24;
}

// 0..n: the high word of x * n.
fn u32_below(x: u32, n: u32) -> u32 {
    return mulhilo(x, n).x;
}

// sqrt(-2 ln u1) cos(pi (2 u2 - 1)); the angle stays in [-pi, pi).
fn box_muller(u1: f32, u2: f32) -> f32 {
    return sqrt(-2.0 * log(u1)) * cos(RNG_PI * (2.0 * u2 - 1.0));
}

// Counter layout (src/rng.rs): ctr = (block, stream, run.lo, run.hi),
// key = (seed.lo, seed.hi).
fn seed_key(seed: vec2<u32>) -> vec2<u32> {
    return seed;
}

fn stream_counter(run: vec2<u32>, stream: u32, block: u32) -> vec4<u32> {
    return vec4<u32>(block, stream, run.x, run.y);
}

struct RunRng {
    key: vec2<u32>,
    ctr: vec4<u32>,
    block: vec4<u32>,
    // Index in `block` of the next word; 4 = block used up.
    next: u32,
}

fn run_rng_new(seed: vec2<u32>, run: vec2<u32>, stream: u32) -> RunRng {
    return RunRng(seed_key(seed), stream_counter(run, stream, 0u), vec4<u32>(0u), 4u);
}

fn run_rng_next_u32(rng: ptr<function, RunRng>) -> u32 {
    if ((*rng).next == 4u) {
        (*rng).block = philox4x32_10((*rng).ctr, (*rng).key);
        (*rng).ctr.x = (*rng).ctr.x + 1u;
        (*rng).next = 0u;
    }
    let x = (*rng).block[(*rng).next];
    (*rng).next = (*rng).next + 1u;
    return x;
}

fn run_rng_uniform_f32(rng: ptr<function, RunRng>) -> f32 {
    return u32_to_uniform_f32(run_rng_next_u32(rng));
}

fn run_rng_open_uniform_f32(rng: ptr<function, RunRng>) -> f32 {
    return u32_to_open_uniform_f32(run_rng_next_u32(rng));
}

fn run_rng_uniform_range_f32(rng: ptr<function, RunRng>, lo: f32, hi: f32) -> f32 {
    return lo + (hi - lo) * run_rng_uniform_f32(rng);
}

// Two words: u1 then u2, as in Rust RunRng::normal.
fn run_rng_normal_f32(rng: ptr<function, RunRng>) -> f32 {
    let u1 = u32_to_open_uniform_f32(run_rng_next_u32(rng));
    let u2 = u32_to_uniform_f32(run_rng_next_u32(rng));
    return box_muller(u1, u2);
}

fn run_rng_below(rng: ptr<function, RunRng>, n: u32) -> u32 {
    return u32_below(run_rng_next_u32(rng), n);
}
