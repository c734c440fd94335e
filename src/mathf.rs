//! Vectorisable single-precision `tanh`, `sin` and `cos`.
//!
//! The `f32` model calls these instead of libm, in the scalar path
//! (`PlatoonSim<f32>`) and in every lane of the SIMD kernel alike, so both
//! compute bit for bit the same numbers. They are straight-line code (range
//! reduction, a polynomial, selects), written once over [`MathOps`] so that
//! LLVM vectorises them across lanes, and so that `engine::flops::Counted`
//! counts the operations they really perform.
//!
//! Error bounds, checked by the tests below against `f64` libm:
//! - [`tanh`]: at most [`TANH_MAX_ULP`] units in the last place over all of
//!   `f32` (tested densely on `|x| <= 10` and at the extremes); exactly odd;
//!   `tanh(NaN)` is NaN.
//! - [`ln`] (Box-Muller's logarithm): at most [`LN_MAX_ULP`] ulp over the
//!   positive normals.
//! - [`sin_cos`]: absolute error at most [`SIN_COS_MAX_ABS`] for
//!   `|x| <= 8192` (Cody-Waite reduction by `pi/2` in three parts; beyond
//!   that the reduction loses accuracy, and headings never get there).
//!
//! The `f64` reference model keeps libm.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// Largest error of [`tanh`] in units in the last place (tested).
pub const TANH_MAX_ULP: u32 = 3;
/// Largest error of [`ln`] in units in the last place (tested).
pub const LN_MAX_ULP: u32 = 1;
/// Largest absolute error of [`sin_cos`] for `|x| <= 8192` (tested).
pub const SIN_COS_MAX_ABS: f32 = 1.2e-7;

/// The operations the functions below use: plain IEEE arithmetic plus exact
/// helpers (`floor`, `abs`, a power of two from an integral value, a select).
pub trait MathOps:
    Copy
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    fn k(x: f32) -> Self;
    fn floor_(self) -> Self;
    fn abs_(self) -> Self;
    /// `2^k` for `self = SHIFT + k` ([`SHIFT`]), `k` integral in `[-126, 127]`:
    /// the low mantissa bits of `self` hold `k + 127`, shifted into the
    /// exponent field (one integer shift).
    fn pow2_of_shifted(self) -> Self;
    /// `if cond { a } else { b }`.
    fn pick(cond: bool, a: Self, b: Self) -> Self;
    /// `|self|` with the sign of `sign`.
    fn with_sign_of(self, sign: Self) -> Self;
    /// `(m, e)` with `self = m 2^e`, `m` in `[0.5, 1)`, for a positive normal
    /// `self` (from the bits: a mask, an or, a shift and a conversion).
    fn frexp_(self) -> (Self, Self);
    /// `self * a + b` with one rounding.
    fn fma(self, a: Self, b: Self) -> Self;
    /// The correctly rounded square root (the IEEE operation).
    fn sqrt_(self) -> Self;
}

impl MathOps for f32 {
    #[inline(always)]
    fn k(x: f32) -> Self {
        x
    }
    #[inline(always)]
    fn floor_(self) -> Self {
        self.floor()
    }
    #[inline(always)]
    fn abs_(self) -> Self {
        self.abs()
    }
    #[inline(always)]
    fn pow2_of_shifted(self) -> Self {
        // bits of SHIFT + k = 0x4B00_0000 + k + 127; the shift drops the
        // 0x4B00_0000 (no float-to-int conversion, whose saturation would
        // not vectorise)
        f32::from_bits(self.to_bits() << 23)
    }
    #[inline(always)]
    fn pick(cond: bool, a: Self, b: Self) -> Self {
        if cond {
            a
        } else {
            b
        }
    }
    #[inline(always)]
    fn with_sign_of(self, sign: Self) -> Self {
        self.copysign(sign)
    }
    #[inline(always)]
    fn fma(self, a: Self, b: Self) -> Self {
        self.mul_add(a, b)
    }
    #[inline(always)]
    fn sqrt_(self) -> Self {
        self.sqrt()
    }
    #[inline(always)]
    fn frexp_(self) -> (Self, Self) {
        let bits = self.to_bits();
        let m = f32::from_bits((bits & 0x807F_FFFF) | 0x3F00_0000);
        (m, ((bits >> 23) & 0xFF) as i32 as f32 - 126.0)
    }
}

#[allow(clippy::excessive_precision)] // exact decimal expansions of the f32 values
const LN2_HI: f32 = 0.693_145_751_953_125; // 16 significant bits: k * LN2_HI is exact
#[allow(clippy::excessive_precision)]
const LN2_LO: f32 = 1.428_606_765_330_187e-6;
const INV_LN2: f32 = std::f32::consts::LOG2_E;

/// `2^23 + 127`: `fma(z, c, SHIFT) = SHIFT + round(z c)` (to nearest, in the
/// unit place of `[2^23, 2^24)`) for `|z c| < 2^22`, with the integer in the
/// low mantissa bits; `that - SHIFT` is the rounded value, exactly.
pub const SHIFT: f32 = 8_388_608.0 + 127.0;

/// `tanh(x)`, within [`TANH_MAX_ULP`] ulp.
///
/// `tanh|x| = E / (E + 2)` with `E = expm1(2|x|)`; `expm1` by the reduction
/// `2|x| = k ln2 + r`, `k = round(2|x| / ln2)` (by [`SHIFT`], which also
/// gives `2^k`), `|r| <= ln2 / 2`, and the degree-8 Taylor polynomial of
/// `expm1(r)` (truncation below 1.5e-8 relative), `E = 2^k p + (2^k - 1)`,
/// which is exact cancellation-free for `k = 0` (small `x`). `|x|` is clamped
/// at 9, where `tanh` is 1 in `f32`.
///
/// Everything is computed at half scale, `r / 2`, `E / 2` and
/// `tanh = (E/2) / (E/2 + 1)`, with the polynomial's coefficients scaled
/// by powers of two: scaling by 2 commutes with rounding, so this gives the
/// bits of the full-scale evaluation (tested on every 61st `f32`, and on
/// all of them under `--ignored`) without its
/// `2|x|` (one addition fewer; the `2^k - 1` becomes a fused `2^k/2 - 1/2`).
#[inline(always)]
pub fn tanh<T: MathOps>(x: T) -> T {
    let a = x.abs_();
    // NaN > 9 is false: NaN goes through and comes out NaN
    let a = T::pick(a > T::k(9.0), T::k(9.0), a);
    // SHIFT + round(2|x| / ln2)
    let shifted = a.fma(T::k(2.0 * INV_LN2), T::k(SHIFT));
    let kk = shifted - T::k(SHIFT);
    // r / 2
    let rh = kk.fma(T::k(-0.5 * LN2_LO), kk.fma(T::k(-0.5 * LN2_HI), a));
    // 2^(n-1) times the Horner value p_n of the Taylor coefficients
    // 1/n!, ..., 1/8! in r: the same roundings, scaled
    let p = T::k(128.0 / 40320.0);
    let p = p.fma(rh, T::k(64.0 / 5040.0));
    let p = p.fma(rh, T::k(32.0 / 720.0));
    let p = p.fma(rh, T::k(16.0 / 120.0));
    let p = p.fma(rh, T::k(8.0 / 24.0));
    let p = p.fma(rh, T::k(4.0 / 6.0));
    let p = p.fma(rh, T::k(1.0));
    // expm1(r) / 2 = r/2 + (r/2)^2 (2 p_2)
    let p = (rh * rh).fma(p, rh);
    let two_k = shifted.pow2_of_shifted();
    // E / 2 = 2^k expm1(r) / 2 + (2^k / 2 - 1/2)
    let e = two_k.fma(p, two_k.fma(T::k(0.5), T::k(-0.5)));
    (e / (e + T::k(1.0))).with_sign_of(x)
}

/// `ln x` for a positive normal `x`, within [`LN_MAX_ULP`] ulp (tested
/// exhaustively on the uniforms `k / 2^24` the sensor noise draws, and
/// densely over all positive normals); `ln 1 = 0` exactly.
///
/// Cephes' `logf`: `x = m 2^e` with `m` in `[sqrt(1/2), sqrt(2))`, `f = m - 1`
/// (exact), `ln(1 + f) = f - f^2/2 + f^3 P(f)` with Cephes' degree-8 `P`, and
/// `e ln 2` in two parts. Zero, negative, subnormal, infinite and NaN
/// arguments are outside its domain (the noise never draws them).
#[inline(always)]
pub fn ln<T: MathOps>(x: T) -> T {
    let (m, e) = x.frexp_();
    let small = m < T::k(std::f32::consts::FRAC_1_SQRT_2);
    let e = T::pick(small, e - T::k(1.0), e);
    let f = T::pick(small, m + m - T::k(1.0), m - T::k(1.0));
    let z = f * f;
    let p = T::k(7.037_683_6e-2);
    let p = p.fma(f, T::k(-1.151_461e-1));
    let p = p.fma(f, T::k(1.167_699_84e-1));
    let p = p.fma(f, T::k(-1.242_014_1e-1));
    let p = p.fma(f, T::k(1.424_932_3e-1));
    let p = p.fma(f, T::k(-1.666_805_8e-1));
    let p = p.fma(f, T::k(2.000_071_4e-1));
    let p = p.fma(f, T::k(-2.499_999_4e-1));
    let p = p.fma(f, T::k(3.333_333e-1));
    let y = f * z * p;
    let y = e.fma(T::k(-2.121_944_4e-4), y);
    let y = z.fma(T::k(-0.5), y);
    e.fma(T::k(0.693_359_4), f + y)
}

// pi/2 in three parts (Cephes' pi/4 split, doubled): k * P1 and k * P2 are
// exact for |k| < 2^13.
#[allow(clippy::excessive_precision)]
const P1: f32 = 1.570_312_5;
#[allow(clippy::excessive_precision)]
const P2: f32 = 4.837_512_969_970_703e-4;
#[allow(clippy::excessive_precision)]
const P3: f32 = 7.549_789_954_891_882e-8;

/// `(sin x, cos x)`, within [`SIN_COS_MAX_ABS`] for `|x| <= 8192`.
///
/// `x = k pi/2 + r`, `|r| <= pi/4`; Taylor polynomials of degree 9 (sin) and
/// 10 (cos) on `r` (truncation below 2.5e-9), then the quadrant `k mod 4`
/// picks and signs them.
#[inline(always)]
pub fn sin_cos<T: MathOps>(x: T) -> (T, T) {
    let kk = x.fma(T::k(std::f32::consts::FRAC_2_PI), T::k(0.5)).floor_();
    let r = kk.fma(T::k(-P3), kk.fma(T::k(-P2), kk.fma(T::k(-P1), x)));
    let r2 = r * r;
    let s = T::k(1.0 / 362_880.0);
    let s = s.fma(r2, T::k(-1.0 / 5040.0));
    let s = s.fma(r2, T::k(1.0 / 120.0));
    let s = s.fma(r2, T::k(-1.0 / 6.0));
    let s = (r * r2).fma(s, r);
    let c = T::k(-1.0 / 3_628_800.0);
    let c = c.fma(r2, T::k(1.0 / 40320.0));
    let c = c.fma(r2, T::k(-1.0 / 720.0));
    let c = c.fma(r2, T::k(1.0 / 24.0));
    let c = c.fma(r2, T::k(-0.5));
    let c = r2.fma(c, T::k(1.0));
    // quadrant q = k mod 4, exactly, in floats
    let q = kk - T::k(4.0) * (kk * T::k(0.25)).floor_();
    let odd = (q == T::k(1.0)) | (q == T::k(3.0));
    let sin_neg = q >= T::k(2.0);
    let cos_neg = (q == T::k(1.0)) | (q == T::k(2.0));
    let (sv, cv) = (T::pick(odd, c, s), T::pick(odd, s, c));
    (T::pick(sin_neg, -sv, sv), T::pick(cos_neg, -cv, cv))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance in units in the last place between `a` and the `f64` value `b`.
    fn ulp_err(a: f32, b: f64) -> f64 {
        let bf = b as f32;
        let ulp = if bf == 0.0 {
            f32::from_bits(1) as f64
        } else {
            let u = f32::from_bits(bf.abs().to_bits() + 1) as f64 - bf.abs() as f64;
            u.max(f32::MIN_POSITIVE as f64 * f32::EPSILON as f64)
        };
        (a as f64 - b).abs() / ulp
    }

    /// The largest error in ulp seen so far, and where.
    struct Worst(f64, f32);

    impl Worst {
        fn see(&mut self, x: f32, got: f32, want: f64) {
            let e = ulp_err(got, want);
            if e > self.0 {
                *self = Worst(e, x);
            }
        }

        fn assert_within(&self, name: &str, bound_ulp: u32) {
            eprintln!("{name}: worst {} ulp at x = {}", self.0, self.1);
            assert!(
                self.0 <= bound_ulp as f64,
                "{name}: {} ulp at x = {}",
                self.0,
                self.1
            );
        }
    }

    #[test]
    fn tanh_within_its_bound() {
        let mut worst = Worst(0.0, 0.0);
        let mut check = |x: f32| {
            worst.see(x, tanh(x), (x as f64).tanh());
            assert_eq!(tanh(-x).to_bits(), (-tanh(x)).to_bits(), "odd at {x}");
        };
        // dense on [-10, 10]
        let n = 2_000_000;
        for i in 0..=n {
            check(-10.0 + 20.0 * i as f32 / n as f32);
        }
        // every binade from tiny to huge
        for e in -140..=127 {
            for m in [1.0f32, 1.1, 1.3, 1.5, 1.7, 1.9, 1.999] {
                let x = m * 2f32.powi(e);
                if x.is_finite() {
                    check(x);
                }
            }
        }
        check(f32::MAX);
        check(f32::MIN_POSITIVE);
        worst.assert_within("tanh", TANH_MAX_ULP);
        assert!(tanh(f32::NAN).is_nan());
        assert_eq!(tanh(f32::INFINITY), 1.0);
        assert_eq!(tanh(f32::NEG_INFINITY), -1.0);
        assert_eq!(tanh(0.0f32).to_bits(), 0.0f32.to_bits());
        assert_eq!(tanh(-0.0f32).to_bits(), (-0.0f32).to_bits());
    }

    /// [`tanh`] as first written, at full scale (`2|x|`, `r`, `E`,
    /// `E / (E + 2)`): the half-scale version must give its bits.
    fn full_scale_tanh(x: f32) -> f32 {
        let a = x.abs();
        let a = if a > 9.0 { 9.0 } else { a };
        let y = a + a;
        let shifted = y.mul_add(INV_LN2, SHIFT);
        let kk = shifted - SHIFT;
        let r = kk.mul_add(-LN2_LO, kk.mul_add(-LN2_HI, y));
        let mut p: f32 = 1.0 / 40320.0;
        for c in [
            1.0 / 5040.0,
            1.0 / 720.0,
            1.0 / 120.0,
            1.0 / 24.0,
            1.0 / 6.0,
            0.5,
        ] {
            p = p.mul_add(r, c);
        }
        let p = (r * r).mul_add(p, r);
        let two_k = shifted.pow2_of_shifted();
        let e = two_k.mul_add(p, two_k - 1.0);
        (e / (e + 2.0)).copysign(x)
    }

    fn tanh_is_full_scale_on(bits: impl Iterator<Item = u32>) {
        let mut differ = 0u64;
        for b in bits {
            let x = f32::from_bits(b);
            let (half, full) = (tanh(x), full_scale_tanh(x));
            if half.to_bits() != full.to_bits() && !(half.is_nan() && full.is_nan()) {
                eprintln!("tanh({x:e}) = {half:e}, full scale {full:e}");
                differ += 1;
            }
        }
        assert_eq!(differ, 0);
    }

    #[test]
    fn half_scale_tanh_has_the_bits_of_full_scale() {
        // every 61st f32 (every binade, both signs, NaNs), the zeros, the
        // infinities and the smallest subnormals
        let special = [0, 1, 0x7F80_0000, 0x8000_0000, 0x8000_0001, 0xFF80_0000];
        tanh_is_full_scale_on((0..=u32::MAX).step_by(61).chain(special));
    }

    /// Every `f32` (5 minutes in release; passed when the half scale was
    /// introduced): `cargo test --release -- --ignored half_scale`.
    #[test]
    #[ignore]
    fn half_scale_tanh_has_the_bits_of_full_scale_everywhere() {
        tanh_is_full_scale_on(0..=u32::MAX);
    }

    #[test]
    fn ln_within_its_bound() {
        let mut worst = Worst(0.0, 0.0);
        let mut check = |x: f32| worst.see(x, ln(x), (x as f64).ln());
        // every open uniform the noise draws: k / 2^24, k = 1..=2^24
        for k in 1..=(1u32 << 24) {
            check(k as f32 * (1.0 / 16_777_216.0));
        }
        // every binade of the positive normals, densely
        for e in -126..=127 {
            for i in 0..4096 {
                check((1.0 + i as f32 / 4096.0) * 2f32.powi(e));
            }
        }
        check(f32::MAX);
        worst.assert_within("ln", LN_MAX_ULP);
        assert_eq!(ln(1.0f32), 0.0);
    }

    #[test]
    fn sin_cos_within_its_bound() {
        let mut worst = 0.0f64;
        let n = 4_000_000;
        for i in 0..=n {
            // dense near the origin, then out to 8192
            let t = i as f64 / n as f64;
            for x in [(t - 0.5) * 20.0, (t - 0.5) * 2.0 * 8192.0] {
                let xf = x as f32;
                let (s, c) = sin_cos(xf);
                let (se, ce) = (xf as f64).sin_cos();
                worst = worst.max((s as f64 - se).abs()).max((c as f64 - ce).abs());
            }
        }
        eprintln!("sin_cos: worst abs error {worst:e}");
        assert!(
            worst <= SIN_COS_MAX_ABS as f64,
            "sin_cos: abs error {worst:e}"
        );
        // exact where it must be
        assert_eq!(sin_cos(0.0f32), (0.0, 1.0));
        let (s, c) = sin_cos(f32::NAN);
        assert!(s.is_nan() && c.is_nan());
    }

    #[test]
    fn pow2_of_shifted_is_exact_over_its_range() {
        for k in -126..=127 {
            let shifted = k as f32 + SHIFT;
            assert_eq!(shifted - SHIFT, k as f32);
            assert_eq!(shifted.pow2_of_shifted(), 2f32.powi(k), "2^{k}");
        }
        // the rounding of the reduction: to nearest
        for (z, k) in [
            (0.49f32, 0.0f32),
            (0.51, 1.0),
            (2.49, 2.0),
            (2.51, 3.0),
            (25.9, 26.0),
        ] {
            assert_eq!(z.mul_add(1.0, SHIFT) - SHIFT, k, "{z}");
        }
    }

    #[test]
    fn small_angles_keep_relative_accuracy() {
        // sin x ~ x for the small steering and heading angles of the model
        for e in -30..-3 {
            let x = 1.3 * 2f32.powi(e);
            let (s, c) = sin_cos(x);
            assert!(ulp_err(s, (x as f64).sin()) <= 1.0, "sin {x}");
            assert!(ulp_err(c, (x as f64).cos()) <= 1.0, "cos {x}");
        }
    }
}
