//! Philox4x32-10: the Random123 known answers in Rust, and the WGSL
//! implementation (`shaders/rng.wgsl`) run on the adapter and compared with
//! Rust bit for bit.
//!
//! The GPU tests fail when the environment variable `CI` is set and no
//! adapter opens (CI installs lavapipe); without `CI` they print a notice and
//! pass.

use platoon::rng::{self, streams, RunRng};

/// Random123 `tests/kat_vectors` (github.com/DEShawResearch/random123), the
/// three `philox4x32 10` lines: CTR[4] KEY[2] -> OUT[4].
const KAT: [([u32; 4], [u32; 2], [u32; 4]); 3] = [
    (
        [0x00000000, 0x00000000, 0x00000000, 0x00000000],
        [0x00000000, 0x00000000],
        [0x6627e8d5, 0xe169c58d, 0xbc57ac4c, 0x9b00dbd8],
    ),
    (
        [0xffffffff, 0xffffffff, 0xffffffff, 0xffffffff],
        [0xffffffff, 0xffffffff],
        [0x408f276d, 0x41c83b0e, 0xa20bc7c6, 0x6d5451fd],
    ),
    (
        [0x243f6a88, 0x85a308d3, 0x13198a2e, 0x03707344],
        [0xa4093822, 0x299f31d0],
        [0xd16cfe09, 0x94fdcceb, 0x5001e420, 0x24126ea1],
    ),
];

#[test]
fn rust_philox_known_answers() {
    for (ctr, key, out) in KAT {
        assert_eq!(
            rng::philox4x32_10(ctr, key),
            out,
            "ctr {ctr:08x?} key {key:08x?}"
        );
    }
}

#[test]
fn a_stream_is_the_philox_of_its_counters() {
    let (seed, run) = (0xdead_beef_0bad_f00d_u64, 41_u64);
    let mut r = RunRng::new(seed, run, streams::FAULTS);
    for block in 0..3 {
        let want = rng::philox4x32_10([block, streams::FAULTS, 41, 0], [0x0bad_f00d, 0xdead_beef]);
        assert_eq!(
            [r.next_u32(), r.next_u32(), r.next_u32(), r.next_u32()],
            want
        );
    }
}

#[cfg(feature = "gpu")]
mod gpu {
    use super::*;
    use platoon::engine::gpu::Gpu;
    use platoon::engine::wgsl;

    fn gpu_or_skip(test: &str) -> Option<Gpu> {
        crate::common::adapter_or_skip(test, || Gpu::new(false))
    }

    /// `RngTestParams` of `shaders/rng_test_kernel.wgsl`.
    #[repr(C)]
    #[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
    struct Params {
        n: u32,
        seed_lo: u32,
        seed_hi: u32,
        stream: u32,
        run_base_lo: u32,
        run_base_hi: u32,
        pad: [u32; 2],
    }

    /// Runs `entry` of the rng test kernel over `n` items and returns its
    /// 16 output words per item.
    fn run_kernel(gpu: &Gpu, entry: &str, input: &[u32], params: Params) -> Vec<u32> {
        let program = gpu
            .compile("rng_test", &[wgsl::RNG, wgsl::RNG_TEST_KERNEL])
            .unwrap();
        let kernel = gpu.kernel(&program, entry).unwrap();
        let n = params.n as usize;
        let inb = gpu.storage_buffer("in", input).unwrap();
        let outb = gpu.storage_buffer_zeroed("out", 64 * n as u64).unwrap();
        let pb = gpu.uniform_buffer("params", &params).unwrap();
        let grid = gpu.dispatch_size_1d(&kernel, n as u64).unwrap();
        gpu.dispatch(&kernel, &[&inb, &outb, &pb], grid).unwrap();
        gpu.read_buffer(&outb, 16 * n).unwrap()
    }

    #[test]
    fn wgsl_philox_matches_rust_bit_for_bit() {
        let Some(gpu) = gpu_or_skip("wgsl_philox_matches_rust_bit_for_bit") else {
            return;
        };
        eprintln!("adapter: {:?}", gpu.info());
        // The KAT inputs, edge cases of the limb multiplication, then random
        // (ctr, key, a, b) drawn from the Rust generator itself.
        let mut cases: Vec<[u32; 8]> = KAT
            .iter()
            .map(|(c, k, _)| [c[0], c[1], c[2], c[3], k[0], k[1], c[0], k[0]])
            .collect();
        let edge = [0, 1, 0xffff, 0x1_0000, 0x8000_0000, 0xffff_fffe, u32::MAX];
        for a in edge {
            for b in edge {
                cases.push([a, b, a ^ b, !a, b, a, a, b]);
            }
        }
        let mut r = RunRng::new(20_240_601, 0, streams::USER);
        while cases.len() < 8192 {
            let mut c = [0u32; 8];
            c.iter_mut().for_each(|w| *w = r.next_u32());
            cases.push(c);
        }
        let input: Vec<u32> = cases.iter().flatten().copied().collect();
        let params = Params {
            n: cases.len() as u32,
            seed_lo: 0,
            seed_hi: 0,
            stream: 0,
            run_base_lo: 0,
            run_base_hi: 0,
            pad: [0; 2],
        };
        let out = run_kernel(&gpu, "philox_cases", &input, params);

        for (i, (c, kat)) in cases.iter().zip(KAT.iter()).enumerate() {
            assert_eq!(out[16 * i..16 * i + 4], kat.2, "GPU KAT {i}");
            assert_eq!(c[..4], kat.0);
        }
        let mut mismatches = Vec::new();
        for (i, c) in cases.iter().enumerate() {
            let ctr = [c[0], c[1], c[2], c[3]];
            let key = [c[4], c[5]];
            let (a, b) = (c[6], c[7]);
            let block = rng::philox4x32_10(ctr, key);
            let round = rng::philox4x32_round(ctr, key);
            let (hi, lo) = rng::mulhilo(a, b);
            let mut want = [0u32; 16];
            want[..4].copy_from_slice(&block);
            for k in 0..4 {
                want[4 + k] = rng::u32_to_uniform_f32(block[k]).to_bits();
                want[12 + k] = round[k];
            }
            want[8] = hi;
            want[9] = lo;
            want[10] = rng::u32_to_open_uniform_f32(a).to_bits();
            want[11] = rng::u32_below(a, b);
            let got = &out[16 * i..16 * i + 16];
            if got != want {
                mismatches.push(format!(
                    "case {i} {c:08x?}: GPU {got:08x?} Rust {want:08x?}"
                ));
            }
        }
        assert!(
            mismatches.is_empty(),
            "{} of {} cases differ; first:\n{}",
            mismatches.len(),
            cases.len(),
            mismatches[..mismatches.len().min(5)].join("\n")
        );
    }

    #[test]
    fn wgsl_run_streams_match_rust() {
        let Some(gpu) = gpu_or_skip("wgsl_run_streams_match_rust") else {
            return;
        };
        let seed = 0x0123_4567_89ab_cdef_u64;
        // Runs straddle 2^32, so the high word of the run index is exercised.
        let run_base = (1u64 << 32) - 300;
        let n = 1000u32;
        let params = Params {
            n,
            seed_lo: seed as u32,
            seed_hi: (seed >> 32) as u32,
            stream: streams::SENSOR_NOISE,
            run_base_lo: run_base as u32,
            run_base_hi: (run_base >> 32) as u32,
            pad: [0; 2],
        };
        let out = run_kernel(&gpu, "run_streams", &[0u32; 4], params);
        let mut worst_normal = 0f32;
        for i in 0..n as usize {
            let run = run_base + i as u64;
            let mut r = RunRng::new(seed, run, streams::SENSOR_NOISE);
            let got = &out[16 * i..16 * i + 16];
            let mut exact = Vec::new();
            for _ in 0..4 {
                exact.push(r.next_u32());
            }
            for _ in 0..3 {
                exact.push(r.uniform_f32().to_bits());
            }
            for _ in 0..2 {
                exact.push(r.open_uniform_f32().to_bits());
            }
            for _ in 0..2 {
                exact.push(r.below(7));
            }
            assert_eq!(got[..11], exact[..], "run {run}: exact words");
            for &bits in &got[11..13] {
                let want = r.normal_f32();
                let g = f32::from_bits(bits);
                // WGSL bounds cos on [-pi, pi] to 2^-11 absolute; with
                // |sqrt(-2 ln u1)| <= 5.8 that is 3e-3. Real drivers do far better.
                let err = (g - want).abs();
                worst_normal = worst_normal.max(err);
                assert!(err <= 3e-3, "run {run}: normal GPU {g} Rust {want}");
            }
            for &bits in &got[13..15] {
                let want = r.uniform_range_f32(-1.0, 3.0);
                let g = f32::from_bits(bits);
                assert!(
                    (g - want).abs() <= 4.0 * f32::EPSILON,
                    "run {run}: {g} vs {want}"
                );
            }
            assert_eq!(got[15], 17, "run {run}: words drawn");
            assert_eq!(r.words_drawn(), 17);
        }
        eprintln!("worst |GPU - Rust| normal_f32: {worst_normal:e}");
    }
}
