//! Counter-based random numbers: Philox4x32-10 (Salmon, Moraes, Dror & Shaw,
//! "Parallel random numbers: as easy as 1, 2, 3", SC'11; the Random123
//! library), mirrored function by function in `shaders/rng.wgsl`.
//!
//! A counter-based generator has no sequential state to share: the `k`-th
//! block of a stream is `philox4x32_10(counter(k), key)`. That is what makes a
//! run's draws depend only on (campaign seed, run index), whatever the thread
//! count, batch size, shard or backend (docs/model.md, "Determinism").
//!
//! # Counter layout of a [`RunRng`] stream
//!
//! | word     | holds                                               |
//! |----------|-----------------------------------------------------|
//! | `key[0]` | campaign seed, low 32 bits                          |
//! | `key[1]` | campaign seed, high 32 bits                         |
//! | `ctr[0]` | block counter: 0, 1, 2, ... (4 words per block)     |
//! | `ctr[1]` | stream id (one per purpose, see [`streams`])        |
//! | `ctr[2]` | run index, low 32 bits                              |
//! | `ctr[3]` | run index, high 32 bits                             |
//!
//! Each block gives four `u32` words, consumed in order `out[0]..out[3]`.
//! A (seed, run, stream) triple thus has `2^32` blocks, `2^34` words, before
//! the block counter wraps and the stream repeats.
//!
//! # Word budget per draw (identical on every path)
//!
//! Every draw consumes a fixed number of words, the same in `f32` and `f64`,
//! so the CPU `f64` path, the CPU `f32` path and the WGSL kernel draw the
//! same faults and the same noise samples (to the precision of each type):
//!
//! | draw                    | words | value                                         |
//! |-------------------------|-------|-----------------------------------------------|
//! | `next_u32`              | 1     | the word                                      |
//! | `uniform_f32`           | 1     | `(x >> 8) * 2^-24`, in `[0, 1)`, exact         |
//! | `uniform_f64`           | 1     | `x * 2^-32`, in `[0, 1)`, exact                |
//! | `uniform_range*(lo, hi)`| 1     | `lo + (hi - lo) * u`                           |
//! | `below(n)`              | 1     | `(x * n) >> 32`, in `0..n` (Lemire, no retry)  |
//! | `normal_f32/f64`        | 2     | Box-Muller, cosine branch only                 |
//!
//! `uniform_f32` and `uniform_f64` of the same word differ by less than
//! `2^-24`. Bit-for-bit agreement between Rust and WGSL is guaranteed for the
//! words, `uniform_f32`, `open_uniform_f32` and `below`; derived values that
//! go through `log`/`cos` or a possibly fused multiply-add (`normal_f32`,
//! `uniform_range_f32`) agree only to a few ulp.

use crate::real::Real;

/// Philox4x32 round multipliers (Random123 `PHILOX_M4x32_0/1`).
pub const PHILOX_M4X32_0: u32 = 0xD251_1F53;
pub const PHILOX_M4X32_1: u32 = 0xCD9E_8D57;
/// Weyl key increments (golden ratio and sqrt(3) - 1, Random123 `PHILOX_W32_0/1`).
pub const PHILOX_W32_0: u32 = 0x9E37_79B9;
pub const PHILOX_W32_1: u32 = 0xBB67_AE85;

/// Stream ids: one per purpose, so that e.g. adding a noise draw never shifts
/// the faults drawn for the same run. The ids are a namespace the caller owns;
/// these are the ones the engine uses.
pub mod streams {
    /// Manufacturing spread of the platoon's parameters.
    pub const PARAMETERS: u32 = 1;
    /// The fault scenario: how many faults, where, which profile, magnitude, onset.
    pub const FAULTS: u32 = 2;
    /// Sensor noise along the run.
    pub const SENSOR_NOISE: u32 = 3;
    /// An importance-sampling proposal's words (`campaign::rare`).
    pub const IMPORTANCE: u32 = 4;
    /// First id free for other purposes.
    pub const USER: u32 = 16;
}

/// `(hi, lo)` words of the 64-bit product `a * b`.
#[inline(always)]
pub fn mulhilo(a: u32, b: u32) -> (u32, u32) {
    let p = u64::from(a) * u64::from(b);
    ((p >> 32) as u32, p as u32)
}

/// One Philox4x32 S-box round.
#[inline(always)]
pub fn philox4x32_round(ctr: [u32; 4], key: [u32; 2]) -> [u32; 4] {
    let (hi0, lo0) = mulhilo(PHILOX_M4X32_0, ctr[0]);
    let (hi1, lo1) = mulhilo(PHILOX_M4X32_1, ctr[2]);
    [hi1 ^ ctr[1] ^ key[0], lo1, hi0 ^ ctr[3] ^ key[1], lo0]
}

/// The Weyl key schedule between rounds.
#[inline(always)]
pub fn philox4x32_bumpkey(key: [u32; 2]) -> [u32; 2] {
    [
        key[0].wrapping_add(PHILOX_W32_0),
        key[1].wrapping_add(PHILOX_W32_1),
    ]
}

/// Philox4x32 with `rounds` rounds (Random123 `philox4x32_R`); the engine
/// uses 10, the known-answer tests also check 7.
#[inline(always)]
pub fn philox4x32_r(rounds: u32, ctr: [u32; 4], key: [u32; 2]) -> [u32; 4] {
    let mut ctr = ctr;
    let mut key = key;
    for r in 0..rounds {
        if r > 0 {
            key = philox4x32_bumpkey(key);
        }
        ctr = philox4x32_round(ctr, key);
    }
    ctr
}

/// Philox4x32-10: the block for counter `ctr` under key `key`.
#[inline]
pub fn philox4x32_10(ctr: [u32; 4], key: [u32; 2]) -> [u32; 4] {
    philox4x32_r(10, ctr, key)
}

/// [`philox4x32_10`] of `W` counters under `W` keys at once, word by word
/// along the lanes (`ctr[word][lane]`): straight-line loops over the lanes
/// that LLVM vectorises (the 32x32->64-bit products as `vpmuludq`). Each
/// lane's block is bit for bit the scalar one (tested).
#[inline(always)]
#[allow(clippy::needless_range_loop)] // index loops over lanes are what LLVM vectorises
pub fn philox4x32_10_lanes<const W: usize>(
    ctr: [[u32; W]; 4],
    key: [[u32; W]; 2],
) -> [[u32; W]; 4] {
    let (mut c, mut k) = (ctr, key);
    for r in 0..10 {
        if r > 0 {
            for l in 0..W {
                k[0][l] = k[0][l].wrapping_add(PHILOX_W32_0);
                k[1][l] = k[1][l].wrapping_add(PHILOX_W32_1);
            }
        }
        let mut o = [[0u32; W]; 4];
        for l in 0..W {
            let (hi0, lo0) = mulhilo(PHILOX_M4X32_0, c[0][l]);
            let (hi1, lo1) = mulhilo(PHILOX_M4X32_1, c[2][l]);
            o[0][l] = hi1 ^ c[1][l] ^ k[0][l];
            o[1][l] = lo1;
            o[2][l] = hi0 ^ c[3][l] ^ k[1][l];
            o[3][l] = lo0;
        }
        c = o;
    }
    c
}

/// `[0, 1)` from the top 24 bits: exact in `f32`, the same bits as WGSL's
/// `u32_to_uniform_f32`.
#[inline(always)]
pub fn u32_to_uniform_f32(x: u32) -> f32 {
    (x >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// `(0, 1]` from the top 24 bits, for logarithms (`-ln u` is finite).
#[inline(always)]
pub fn u32_to_open_uniform_f32(x: u32) -> f32 {
    ((x >> 8) + 1) as f32 * (1.0 / 16_777_216.0)
}

/// `[0, 1)` from all 32 bits, exact in `f64`.
#[inline(always)]
pub fn u32_to_uniform_f64(x: u32) -> f64 {
    f64::from(x) * (1.0 / 4_294_967_296.0)
}

/// `(0, 1]` from all 32 bits.
#[inline(always)]
pub fn u32_to_open_uniform_f64(x: u32) -> f64 {
    (f64::from(x) + 1.0) * (1.0 / 4_294_967_296.0)
}

/// `0..n` from one word: the high word of `x * n` (Lemire's multiply-shift,
/// without the rejection step: the bias, `n / 2^32`, is far below what a
/// campaign can resolve).
#[inline(always)]
pub fn u32_below(x: u32, n: u32) -> u32 {
    mulhilo(x, n).0
}

/// Box-Muller, cosine branch: `sqrt(-2 ln u1) cos(pi (2 u2 - 1))`. The angle
/// is kept in `[-pi, pi)`, where WGSL's `cos` has its tightest error bound.
/// `ln` and `cos` are [`BoxMullerOps`]': libm in `f64`, [`crate::mathf`] in
/// `f32` (so that the SIMD kernel draws the same noise along its lanes).
#[inline(always)]
pub fn box_muller<R: BoxMullerOps>(u1: R, u2: R) -> R {
    let (one, two, pi) = R::one_two_pi();
    (-two * u1.ln_()).sqrt_() * (pi * (two * u2 - one)).cos_()
}

/// What [`box_muller`] computes with: every [`RngReal`], and the baseline
/// SIMD kernel's flagged `f32` (`engine::simd::soft_fma::Checked`).
pub trait BoxMullerOps:
    Copy + std::ops::Mul<Output = Self> + std::ops::Sub<Output = Self> + std::ops::Neg<Output = Self>
{
    /// `1`, `2` and `pi` in this precision.
    fn one_two_pi() -> (Self, Self, Self);
    /// The logarithm of [`box_muller`].
    fn ln_(self) -> Self;
    /// The cosine of [`box_muller`].
    fn cos_(self) -> Self;
    fn sqrt_(self) -> Self;
}

/// Converting a word to a float of the model's precision, so generic model
/// code draws what the matching WGSL or CPU path draws.
pub trait RngReal: Real + BoxMullerOps {
    /// `[0, 1)`.
    fn uniform_from_u32(x: u32) -> Self;
    /// `(0, 1]`.
    fn open_uniform_from_u32(x: u32) -> Self;
}

impl RngReal for f32 {
    #[inline(always)]
    fn uniform_from_u32(x: u32) -> Self {
        u32_to_uniform_f32(x)
    }
    #[inline(always)]
    fn open_uniform_from_u32(x: u32) -> Self {
        u32_to_open_uniform_f32(x)
    }
}

/// The `f32` code: [`crate::mathf`]'s `ln` and `cos`, for `f32` and for
/// the other [`crate::mathf::MathOps`] types (the counting float, the
/// baseline kernel's `Checked`), so that they compute the same operations.
impl<T: crate::mathf::MathOps> BoxMullerOps for T {
    #[inline(always)]
    fn one_two_pi() -> (Self, Self, Self) {
        (T::k(1.0), T::k(2.0), T::k(std::f32::consts::PI))
    }
    #[inline(always)]
    fn ln_(self) -> Self {
        crate::mathf::ln(self)
    }
    #[inline(always)]
    fn cos_(self) -> Self {
        crate::mathf::sin_cos(self).1
    }
    #[inline(always)]
    fn sqrt_(self) -> Self {
        crate::mathf::MathOps::sqrt_(self)
    }
}

impl RngReal for f64 {
    #[inline(always)]
    fn uniform_from_u32(x: u32) -> Self {
        u32_to_uniform_f64(x)
    }
    #[inline(always)]
    fn open_uniform_from_u32(x: u32) -> Self {
        u32_to_open_uniform_f64(x)
    }
}

impl BoxMullerOps for f64 {
    #[inline(always)]
    fn one_two_pi() -> (Self, Self, Self) {
        (1.0, 2.0, std::f64::consts::PI)
    }
    #[inline(always)]
    fn ln_(self) -> Self {
        self.ln()
    }
    #[inline(always)]
    fn cos_(self) -> Self {
        self.cos()
    }
    #[inline(always)]
    fn sqrt_(self) -> Self {
        self.sqrt()
    }
}

/// The Philox key of a campaign seed: `[low, high]` 32-bit halves.
#[inline]
pub fn seed_key(seed: u64) -> [u32; 2] {
    [seed as u32, (seed >> 32) as u32]
}

/// The counter of block `block` of stream `stream` of run `run` (layout in the
/// module documentation).
#[inline]
pub fn stream_counter(run: u64, stream: u32, block: u32) -> [u32; 4] {
    [block, stream, run as u32, (run >> 32) as u32]
}

/// Word `index` of stream (`seed`, `run`, `stream`), without a generator: the
/// same value the `index`-th `next_u32` of `RunRng::new(seed, run, stream)`
/// returns (for `index < 2^34`).
#[inline]
pub fn stream_word(seed: u64, run: u64, stream: u32, index: u64) -> u32 {
    let block = philox4x32_10(
        stream_counter(run, stream, (index >> 2) as u32),
        seed_key(seed),
    );
    block[(index & 3) as usize]
}

/// The random stream of one purpose (`stream`) of one run (`run`) of a
/// campaign (`seed`). Cheap to create; mirrors `RunRng` in `shaders/rng.wgsl`.
#[derive(Debug, Clone)]
pub struct RunRng {
    key: [u32; 2],
    ctr: [u32; 4],
    block: [u32; 4],
    /// Index in `block` of the next word; 4 = block used up.
    next: u32,
}

impl RunRng {
    pub fn new(seed: u64, run: u64, stream: u32) -> Self {
        RunRng {
            key: seed_key(seed),
            ctr: stream_counter(run, stream, 0),
            block: [0; 4],
            next: 4,
        }
    }

    /// Words drawn so far.
    pub fn words_drawn(&self) -> u64 {
        u64::from(self.ctr[0]) * 4 - u64::from(4 - self.next)
    }

    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        if self.next == 4 {
            self.block = philox4x32_10(self.ctr, self.key);
            self.ctr[0] = self.ctr[0].wrapping_add(1);
            self.next = 0;
        }
        let x = self.block[self.next as usize];
        self.next += 1;
        x
    }

    /// `[0, 1)` in the precision `R` (one word).
    #[inline]
    pub fn uniform<R: RngReal>(&mut self) -> R {
        R::uniform_from_u32(self.next_u32())
    }

    /// `[lo, hi)` in the precision `R` (one word).
    #[inline]
    pub fn uniform_range_real<R: RngReal>(&mut self, lo: R, hi: R) -> R {
        let u: R = self.uniform();
        lo + (hi - lo) * u
    }

    /// Standard normal in the precision `R` (two words: `u1` then `u2`).
    #[inline]
    pub fn normal<R: RngReal>(&mut self) -> R {
        let u1 = R::open_uniform_from_u32(self.next_u32());
        let u2 = R::uniform_from_u32(self.next_u32());
        box_muller(u1, u2)
    }

    /// `[0, 1)`, 32-bit resolution.
    #[inline]
    pub fn uniform_f64(&mut self) -> f64 {
        self.uniform()
    }

    /// `[0, 1)`, 24-bit resolution, the same bits as WGSL `run_rng_uniform_f32`.
    #[inline]
    pub fn uniform_f32(&mut self) -> f32 {
        self.uniform()
    }

    /// `(0, 1]`, the same bits as WGSL `run_rng_open_uniform_f32`.
    #[inline]
    pub fn open_uniform_f32(&mut self) -> f32 {
        u32_to_open_uniform_f32(self.next_u32())
    }

    /// `[lo, hi)` in `f64`.
    #[inline]
    pub fn uniform_range(&mut self, lo: f64, hi: f64) -> f64 {
        self.uniform_range_real(lo, hi)
    }

    /// `[lo, hi)` in `f32`, as WGSL `run_rng_uniform_range_f32`.
    #[inline]
    pub fn uniform_range_f32(&mut self, lo: f32, hi: f32) -> f32 {
        self.uniform_range_real(lo, hi)
    }

    /// Standard normal in `f64`.
    #[inline]
    pub fn normal_f64(&mut self) -> f64 {
        self.normal()
    }

    /// Standard normal in `f32`, as WGSL `run_rng_normal_f32`.
    #[inline]
    pub fn normal_f32(&mut self) -> f32 {
        self.normal()
    }

    /// Uniform integer in `0..n` (one word); `n = 0` gives 0.
    #[inline]
    pub fn below(&mut self, n: u32) -> u32 {
        u32_below(self.next_u32(), n)
    }

    /// Index drawn with probability proportional to `weights` (one word).
    /// `None` when no weight is positive.
    pub fn weighted_index(&mut self, weights: &[f64]) -> Option<usize> {
        weighted_index_of(self.next_u32(), weights)
    }
}

/// The index [`RunRng::weighted_index`] draws from the word `x`: `i` with
/// probability `weights[i] / sum` (positive weights only; `None` when
/// none is), non-decreasing in `x`.
pub fn weighted_index_of(x: u32, weights: &[f64]) -> Option<usize> {
    let total: f64 = weights.iter().filter(|w| **w > 0.0).sum();
    let u = u32_to_uniform_f64(x);
    if total <= 0.0 || !total.is_finite() {
        return None;
    }
    let target = u * total;
    let mut acc = 0.0;
    let mut last = None;
    for (i, w) in weights.iter().enumerate() {
        if *w > 0.0 {
            acc += w;
            last = Some(i);
            if target < acc {
                return Some(i);
            }
        }
    }
    last
}

#[cfg(test)]
mod tests {
    use super::*;

    /// (rounds, ctr, key, out)
    type Kat = (u32, [u32; 4], [u32; 2], [u32; 4]);

    /// Random123 `tests/kat_vectors` (DEShawResearch/random123): the
    /// `philox4x32 7` and `philox4x32 10` lines, columns CTR[4] KEY[2] OUT[4].
    const KAT: [Kat; 6] = [
        (
            7,
            [0, 0, 0, 0],
            [0, 0],
            [0x5f6fb709, 0x0d893f64, 0x4f121f81, 0x4f730a48],
        ),
        (
            7,
            [u32::MAX; 4],
            [u32::MAX; 2],
            [0x5207ddc2, 0x45165e59, 0x4d8ee751, 0x8c52f662],
        ),
        (
            7,
            [0x243f6a88, 0x85a308d3, 0x13198a2e, 0x03707344],
            [0xa4093822, 0x299f31d0],
            [0x4dfccaba, 0x190a87f0, 0xc47362ba, 0xb6b5242a],
        ),
        (
            10,
            [0, 0, 0, 0],
            [0, 0],
            [0x6627e8d5, 0xe169c58d, 0xbc57ac4c, 0x9b00dbd8],
        ),
        (
            10,
            [u32::MAX; 4],
            [u32::MAX; 2],
            [0x408f276d, 0x41c83b0e, 0xa20bc7c6, 0x6d5451fd],
        ),
        (
            10,
            [0x243f6a88, 0x85a308d3, 0x13198a2e, 0x03707344],
            [0xa4093822, 0x299f31d0],
            [0xd16cfe09, 0x94fdcceb, 0x5001e420, 0x24126ea1],
        ),
    ];

    #[test]
    fn philox_along_lanes_is_the_scalar_block() {
        let mut g = RunRng::new(3, 1, 0);
        for _ in 0..50 {
            let ctr: [[u32; 32]; 4] =
                std::array::from_fn(|_| std::array::from_fn(|_| g.next_u32()));
            let key: [[u32; 32]; 2] =
                std::array::from_fn(|_| std::array::from_fn(|_| g.next_u32()));
            let out = philox4x32_10_lanes(ctr, key);
            for l in 0..32 {
                let want = philox4x32_10(
                    [ctr[0][l], ctr[1][l], ctr[2][l], ctr[3][l]],
                    [key[0][l], key[1][l]],
                );
                assert_eq!(
                    [out[0][l], out[1][l], out[2][l], out[3][l]],
                    want,
                    "lane {l}"
                );
            }
        }
    }

    #[test]
    fn philox_known_answers() {
        for (rounds, ctr, key, out) in KAT {
            assert_eq!(philox4x32_r(rounds, ctr, key), out, "rounds {rounds}");
            if rounds == 10 {
                assert_eq!(philox4x32_10(ctr, key), out);
            }
        }
    }

    #[test]
    fn stream_words_follow_the_counter_layout() {
        let (seed, run, stream) = (0x0123_4567_89ab_cdef_u64, 0xfedc_ba98_0000_0005_u64, 7);
        let mut rng = RunRng::new(seed, run, stream);
        for block in 0..5u32 {
            let want = philox4x32_10(
                [block, stream, 0x0000_0005, 0xfedc_ba98],
                [0x89ab_cdef, 0x0123_4567],
            );
            for w in want {
                assert_eq!(rng.next_u32(), w);
            }
        }
        assert_eq!(rng.words_drawn(), 20);
        for i in 0..40 {
            assert_eq!(
                stream_word(seed, run, stream, i),
                RunRng::new(seed, run, stream).nth_word(i)
            );
        }
    }

    impl RunRng {
        fn nth_word(mut self, i: u64) -> u32 {
            for _ in 0..i {
                self.next_u32();
            }
            self.next_u32()
        }
    }

    #[test]
    fn streams_runs_and_seeds_are_distinct() {
        let first = |seed, run, stream| RunRng::new(seed, run, stream).next_u32();
        let base = first(1, 2, 3);
        assert_ne!(base, first(2, 2, 3));
        assert_ne!(base, first(1, 3, 3));
        assert_ne!(base, first(1, 2, 4));
        assert_ne!(first(1 << 32, 0, 0), first(1, 0, 0));
        assert_ne!(first(0, 1 << 32, 0), first(0, 1, 0));
    }

    #[test]
    fn uniform_conversions_are_exact_and_in_range() {
        assert_eq!(u32_to_uniform_f32(0), 0.0);
        assert_eq!(u32_to_uniform_f32(u32::MAX), 1.0 - f32::EPSILON / 2.0);
        assert_eq!(u32_to_uniform_f32(0x8000_0000), 0.5);
        assert_eq!(u32_to_open_uniform_f32(u32::MAX), 1.0);
        assert_eq!(u32_to_open_uniform_f32(0), 1.0 / 16_777_216.0);
        assert_eq!(u32_to_uniform_f64(u32::MAX), 1.0 - 1.0 / 4_294_967_296.0);
        assert_eq!(u32_to_open_uniform_f64(0), 1.0 / 4_294_967_296.0);
        let mut rng = RunRng::new(9, 9, 9);
        for _ in 0..10_000 {
            let x = rng.next_u32();
            let (a, b) = (u32_to_uniform_f32(x), u32_to_uniform_f64(x));
            assert!((0.0..1.0).contains(&a) && (0.0..1.0).contains(&b));
            assert!((f64::from(a) - b).abs() < 1.0 / 16_777_216.0);
        }
    }

    #[test]
    fn f32_and_f64_draws_consume_the_same_words() {
        let mut a = RunRng::new(5, 6, 7);
        let mut b = a.clone();
        for _ in 0..1000 {
            let (x, y) = (a.normal_f32(), b.normal_f64());
            assert!((f64::from(x) - y).abs() < 1e-4 * (1.0 + y.abs()), "{x} {y}");
            let (x, y) = (a.uniform_range_f32(-2.0, 3.0), b.uniform_range(-2.0, 3.0));
            assert!((f64::from(x) - y).abs() < 1e-5);
            assert_eq!(a.below(13), b.below(13));
        }
        assert_eq!(a.words_drawn(), b.words_drawn());
        assert_eq!(a.words_drawn(), 4000);
    }

    #[test]
    fn moments_are_right() {
        // 200k draws: standard errors are ~0.0006 (uniform mean), ~0.0022
        // (normal mean), ~0.0032 (normal variance); the bounds are ~5 sigma.
        let n = 200_000;
        let mut rng = RunRng::new(2024, 1, streams::SENSOR_NOISE);
        let (mut su, mut sn, mut sn2, mut tail) = (0.0, 0.0, 0.0, 0usize);
        for _ in 0..n {
            su += rng.uniform_f64();
            let z = rng.normal_f64();
            sn += z;
            sn2 += z * z;
            if z.abs() > 1.959_964 {
                tail += 1;
            }
        }
        let nf = n as f64;
        assert!((su / nf - 0.5).abs() < 0.003, "uniform mean {}", su / nf);
        assert!((sn / nf).abs() < 0.011, "normal mean {}", sn / nf);
        assert!(
            (sn2 / nf - 1.0).abs() < 0.016,
            "normal variance {}",
            sn2 / nf
        );
        // P(|z| > 1.96) = 0.05, standard error 0.00049.
        assert!(
            (tail as f64 / nf - 0.05).abs() < 0.0025,
            "tail {}",
            tail as f64 / nf
        );
    }

    #[test]
    fn below_and_weighted_index_cover_their_range() {
        let mut rng = RunRng::new(3, 0, streams::FAULTS);
        let mut counts = [0usize; 5];
        for _ in 0..50_000 {
            counts[rng.below(5) as usize] += 1;
        }
        for c in counts {
            assert!((c as f64 - 10_000.0).abs() < 500.0, "{counts:?}");
        }
        assert_eq!(u32_below(u32::MAX, 5), 4);
        assert_eq!(u32_below(0, 5), 0);
        assert_eq!(rng.below(0), 0);

        let weights = [0.0, 1.0, 0.0, 3.0];
        let mut counts = [0usize; 4];
        for _ in 0..40_000 {
            counts[rng.weighted_index(&weights).unwrap()] += 1;
        }
        assert_eq!(counts[0] + counts[2], 0);
        assert!(
            (counts[3] as f64 / 40_000.0 - 0.75).abs() < 0.01,
            "{counts:?}"
        );
        assert_eq!(rng.weighted_index(&[0.0, -1.0]), None);
    }

    /// The WGSL `mulhilo` builds the high word from 16-bit limbs; this is the
    /// same arithmetic in Rust, checked against the 64-bit product (the GPU
    /// test in `tests/it/philox.rs` checks the shader itself).
    fn mulhilo_limbs(a: u32, b: u32) -> (u32, u32) {
        let (a0, a1) = (a & 0xffff, a >> 16);
        let (b0, b1) = (b & 0xffff, b >> 16);
        let (ll, lh, hl, hh) = (a0 * b0, a0 * b1, a1 * b0, a1 * b1);
        let mid = (ll >> 16) + (lh & 0xffff) + (hl & 0xffff);
        let hi = hh
            .wrapping_add(lh >> 16)
            .wrapping_add(hl >> 16)
            .wrapping_add(mid >> 16);
        (hi, a.wrapping_mul(b))
    }

    #[test]
    fn limb_mulhilo_matches_the_64_bit_product() {
        let edge = [0, 1, 0xffff, 0x1_0000, 0x8000_0000, u32::MAX - 1, u32::MAX];
        for a in edge {
            for b in edge {
                assert_eq!(mulhilo_limbs(a, b), mulhilo(a, b), "{a:#x} {b:#x}");
            }
        }
        let mut rng = RunRng::new(11, 0, 0);
        for _ in 0..100_000 {
            let (a, b) = (rng.next_u32(), rng.next_u32());
            assert_eq!(mulhilo_limbs(a, b), mulhilo(a, b), "{a:#x} {b:#x}");
        }
    }
}
