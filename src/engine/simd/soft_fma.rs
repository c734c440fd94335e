//! Fused multiply-add for the baseline (SSE2) kernel, which has no FMA
//! instruction: vectorisable, and bit-identical to `f32::mul_add`; and
//! [`floor`], which SSE2 has no instruction for either.
//!
//! Without FMA hardware `f32::mul_add` is a library call per value (`fmaf`,
//! software on such CPUs), and every call spills the vector registers: the
//! baseline kernel spent about two thirds of its time in those calls
//! (`BENCHMARKS.md`). Here the multiply-add is computed in `f64` across the
//! lanes, with the rare inputs where that could round differently sent to
//! `f32::mul_add`:
//!
//! - `x a` of two `f32` is exact in `f64` (48 significant bits of 53), so
//!   `r = x a + b` in `f64` is the exact value rounded once, and `r as f32`
//!   rounds it a second time. Double rounding gives the correctly rounded
//!   `f32` unless `r` lies exactly halfway between two `f32` (its 29 bits
//!   below `f32` precision are `1000...0`) while the sum was inexact: the
//!   boundaries of `f32` rounding are such halfway points, and rounding to
//!   `f64` never moves a value across one, only onto it. An exact `r` is
//!   the sum itself and rounds once. Exactness is tested as in libm's
//!   `fmaf`: `r - x a == b` and `r - b == x a`. Of the two differences the
//!   one that subtracts the larger operand is exact (the lemma behind
//!   Fast2Sum), so an inexact `r` fails that comparison.
//! - Results in the `f32` subnormal range (fewer bits than 24, so another
//!   halfway pattern), and NaN or infinite results, also go to
//!   `f32::mul_add`. (For NaN this is caution: in every case the tests
//!   draw, the `f64` operations propagate the payload as the FMA does; the
//!   fallback makes that independent of which operand order LLVM emits.)
//!
//! [`fma`] returns the result and whether the lane needs that fallback; the
//! callers ([`super::lanes::SoftLanes`]) compute all lanes,
//! and recompute the whole vector with `f32::mul_add` in the rare case that
//! any lane needs it. [`Checked`] carries the flag through [`crate::mathf`]'s
//! functions, so `tanh` and `sin_cos` vectorise the same way.

use crate::mathf::MathOps;
use std::ops::{Add, Div, Mul, Neg, Sub};

/// `x a + b` rounded once, as `f32::mul_add` gives it, unless the flag is
/// set: then the value may differ and the caller must use `f32::mul_add`.
#[inline(always)]
pub fn fma(x: f32, a: f32, b: f32) -> (f32, bool) {
    let p = x as f64 * a as f64; // exact
    let c = b as f64;
    let r = p + c; // the one rounding to f64
    let bits = r.to_bits();
    // the 29 bits below f32 precision (of a normal f32 result) at exactly half
    let halfway = (bits as u32 & 0x1FFF_FFFF) == 0x1000_0000;
    let inexact = (r - p != c) | (r - c != p);
    // biased f64 exponent: 1..=896 is below 2^-126 (the f32 subnormals),
    // 0x7FF infinite or NaN; 0 is r = 0, exact
    let e = (bits >> 52) as u32 & 0x7FF;
    let unusual = (e.wrapping_sub(1) < 896) | (e == 0x7FF);
    (r as f32, (halfway & inexact) | unusual)
}

/// `x.floor()` without a rounding instruction (SSE2 has none, and
/// `f32::floor` is then a `floorf` call per lane): `|x| + 2^23 - 2^23`
/// rounds `|x| < 2^23` to an integer (exactly, in the default
/// round-to-nearest mode), the sign goes back on, and one is taken off
/// where that rounded up; larger `|x|`, infinities and NaN are their own
/// floor. The same bits as `f32::floor` (tested), with one difference in
/// `floorf`'s disfavour: under denormals-are-zero a negative subnormal is
/// `-0`, as the AVX2 and AVX-512 builds' rounding instruction gives it,
/// where `floorf`, working on the bits, gives `-1`.
#[inline(always)]
pub fn floor(x: f32) -> f32 {
    const TWO_23: f32 = 8_388_608.0;
    let a = x.abs();
    let t = ((a + TWO_23) - TWO_23).copysign(x);
    let f = if t > x { t - 1.0 } else { t };
    if a < TWO_23 {
        f
    } else {
        x
    }
}

/// An `f32` of [`crate::mathf`]'s functions evaluated with [`fma`], and
/// whether any multiply-add that led to it needs the fallback.
///
/// Every operation ors its operands' flags; constants have none, so LLVM
/// folds most of that away and what remains is an `or` per multiply-add.
#[derive(Clone, Copy, Debug)]
pub struct Checked {
    pub v: f32,
    pub fallback: bool,
}

impl Checked {
    #[inline(always)]
    pub fn new(v: f32) -> Self {
        Checked { v, fallback: false }
    }

    #[inline(always)]
    fn with(self, v: f32) -> Self {
        Checked {
            v,
            fallback: self.fallback,
        }
    }
}

impl PartialEq for Checked {
    #[inline(always)]
    fn eq(&self, o: &Self) -> bool {
        self.v == o.v
    }
}

impl PartialOrd for Checked {
    #[inline(always)]
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        self.v.partial_cmp(&o.v)
    }
}

macro_rules! checked_op {
    ($tr:ident, $m:ident, $op:tt) => {
        impl $tr for Checked {
            type Output = Self;
            #[inline(always)]
            fn $m(self, b: Self) -> Self {
                Checked {
                    v: self.v $op b.v,
                    fallback: self.fallback | b.fallback,
                }
            }
        }
    };
}
checked_op!(Add, add, +);
checked_op!(Sub, sub, -);
checked_op!(Mul, mul, *);
checked_op!(Div, div, /);

impl Neg for Checked {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.with(-self.v)
    }
}

impl MathOps for Checked {
    #[inline(always)]
    fn k(x: f32) -> Self {
        Checked::new(x)
    }
    #[inline(always)]
    fn floor_(self) -> Self {
        self.with(floor(self.v))
    }
    #[inline(always)]
    fn abs_(self) -> Self {
        self.with(self.v.abs_())
    }
    #[inline(always)]
    fn pow2_of_shifted(self) -> Self {
        self.with(self.v.pow2_of_shifted())
    }
    #[inline(always)]
    fn pick(cond: bool, a: Self, b: Self) -> Self {
        Checked {
            v: f32::pick(cond, a.v, b.v),
            fallback: a.fallback | b.fallback,
        }
    }
    #[inline(always)]
    fn with_sign_of(self, sign: Self) -> Self {
        Checked {
            v: self.v.with_sign_of(sign.v),
            fallback: self.fallback | sign.fallback,
        }
    }
    #[inline(always)]
    fn frexp_(self) -> (Self, Self) {
        let (m, e) = self.v.frexp_();
        (self.with(m), self.with(e))
    }
    #[inline(always)]
    fn sqrt_(self) -> Self {
        self.with(self.v.sqrt())
    }
    #[inline(always)]
    fn fma(self, a: Self, b: Self) -> Self {
        let (v, fallback) = fma(self.v, a.v, b.v);
        Checked {
            v,
            fallback: self.fallback | a.fallback | b.fallback | fallback,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::simd::FlushDenormals;
    use crate::rng::RunRng;

    /// The emulation with its fallback, as the lanes use it.
    fn emulated(x: f32, a: f32, b: f32) -> f32 {
        match fma(x, a, b) {
            (v, false) => v,
            (_, true) => x.mul_add(a, b),
        }
    }

    /// Bit for bit, NaN payloads included (the fallback computes NaN
    /// results with `f32::mul_add` itself).
    fn same(got: f32, want: f32) -> bool {
        got.to_bits() == want.to_bits()
    }

    /// Every 7th `f32` (all binades, both signs, NaNs), the neighbours of
    /// integers and of `2^23`, and the specials, against `f32::floor`; and
    /// under denormals-are-zero, subnormals give a signed zero.
    #[test]
    fn floor_is_the_floor() {
        let check = |x: f32| {
            let x = std::hint::black_box(x);
            let (got, want) = (floor(x), x.floor());
            assert!(
                got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                "floor({x:e}) = {want:e}, soft {got:e}"
            );
        };
        for b in (0..=u32::MAX).step_by(7) {
            check(f32::from_bits(b));
        }
        for n in -70_000i32..70_000 {
            for base in [n as f32, n as f32 * 128.0 + 8_388_608.0 - 70_000.0 * 128.0] {
                for d in [-2i32, -1, 0, 1, 2] {
                    check(f32::from_bits((base.to_bits() as i32 + d) as u32));
                    check(-f32::from_bits((base.to_bits() as i32 + d) as u32));
                }
            }
        }
        for x in [
            0.0,
            -0.0,
            0.5,
            -0.5,
            1e-45,
            -1e-45,
            f32::INFINITY,
            -f32::INFINITY,
            f32::MAX,
            f32::MIN,
        ] {
            check(x);
        }
        let _daz = FlushDenormals::new();
        for b in [1u32, 0x40_0000, 0x7F_FFFF] {
            let x = std::hint::black_box(f32::from_bits(b)); // not folded at compile time
            assert_eq!(floor(x).to_bits(), 0.0f32.to_bits());
            assert_eq!(floor(-x).to_bits(), (-0.0f32).to_bits());
        }
        check(-1.5);
        check(2.5);
    }

    /// The double-rounding case the halfway test exists for:
    /// `x a = 2^-24 - 2^-70` (from `(1 + 2^-23)(1 - 2^-23) 2^-24`) plus
    /// `b = 1 + 2^-23`. The sum is just below halfway between `1 + 2^-23` and
    /// `1 + 2^-22`, so rounds down; rounded to `f64` first it lands on the
    /// halfway point, which ties to the even `1 + 2^-22`.
    #[test]
    fn a_halfway_sum_goes_to_the_fallback() {
        let x = (1.0 + f32::EPSILON) * 2f32.powi(-12);
        let a = (1.0 - f32::EPSILON) * 2f32.powi(-12);
        let b = 1.0 + f32::EPSILON;
        let (v, fallback) = fma(x, a, b);
        assert!(fallback, "the halfway case was not flagged");
        assert_eq!(v, 1.0 + 2.0 * f32::EPSILON, "double rounding, as expected");
        assert_eq!(x.mul_add(a, b), b);
        assert_eq!(emulated(x, a, b), b);
        // exact halfway sums round once, without the fallback
        let (v, fallback) = fma(1.0, 1.0, f32::EPSILON / 2.0);
        assert!(!fallback);
        assert_eq!(v, 1.0);
    }

    /// Random bit patterns (every class: normals, subnormals, zeros,
    /// infinities, NaNs), cancelling sums, small mantissas (exact sums,
    /// halfway points), and sums built to land on an `f32` halfway point
    /// once rounded to `f64`, in the normal and in the subnormal range;
    /// with and without flush-to-zero. The draws must include cases where
    /// the `f64` value alone would be wrong, or the test proves nothing.
    #[test]
    fn equals_the_fused_multiply_add_bit_for_bit() {
        let mut rng = RunRng::new(0x5eed, 0, 0);
        let mut needed = 0usize;
        let mut check = |x: f32, a: f32, b: f32| {
            // not folded at compile time, where flush-to-zero is unknown
            let (x, a, b) = std::hint::black_box((x, a, b));
            let want = x.mul_add(a, b);
            let got = emulated(x, a, b);
            assert!(
                same(got, want),
                "fma({x:e}, {a:e}, {b:e}) = {want:e}, emulated {got:e}"
            );
            needed += !same(fma(x, a, b).0, want) as usize;
        };
        // an f32 of a small integer mantissa and a moderate exponent
        let small = |w: u32| ((w % 4096) as f32 - 2048.0) * 2f32.powi((w >> 12) as i32 % 24 - 12);
        // (x, a) with x a = 2^(e - 1) (1 - k^2 2^-46): half a unit of an
        // f32 of exponent e + 23, less a tail far below f64 precision
        let half_unit = |e: i32, k: u32, neg: bool| {
            let d = k as f32 * f32::EPSILON;
            let x = (1.0 + d) * 2f32.powi((e - 1) / 2);
            let a = (1.0 - d) * 2f32.powi(e - 1 - (e - 1) / 2);
            (if neg { -x } else { x }, a)
        };
        let mut draws = |check: &mut dyn FnMut(f32, f32, f32)| {
            for _ in 0..1_000_000 {
                let (x, a, b) = (
                    f32::from_bits(rng.next_u32()),
                    f32::from_bits(rng.next_u32()),
                    f32::from_bits(rng.next_u32()),
                );
                check(x, a, b);
                // b near -x a: cancellation, few significant bits left
                let k = rng.next_u32() % 64;
                check(x, a, f32::from_bits((-(x * a)).to_bits() ^ k));
                // small mantissas: exact sums and halfway points
                let w = rng.next_u32();
                check(small(w), small(w.rotate_left(11)), small(w.rotate_left(22)));
                // results near and below 2^-126
                let t = f32::from_bits((w & 0x807F_FFFF) | 0x0080_0000);
                check(t, 0.5 + small(w.rotate_left(5)).abs() * 1e-4, -t * 0.499);
                // b plus half its unit, less a tail: f64 rounds onto the
                // halfway point, f32 must not
                let b = f32::from_bits((w & 0x807F_FFFF) | (((w >> 23) % 200 + 28) << 23));
                let e = ((b.to_bits() >> 23) & 0xFF) as i32 - 127 - 23;
                let (x, a) = half_unit(e, 1 + (w >> 8) % 255, w & 1 == 1);
                check(x, a, b);
                // the same with a subnormal b: half of 2^-149
                let n = (w >> 9) | 1; // odd, so ties to even round up
                let (x, a) = half_unit(-149, 1 + w % 255, w & 2 == 2);
                check(x, a, f32::from_bits(n | (w & 0x8000_0000)));
            }
        };
        draws(&mut check);
        {
            let _ftz = FlushDenormals::new();
            draws(&mut check);
            // a subnormal operand counts as zero, as in the hardware
            check(1e-40, 2f32.powi(100), 0.0);
            check(2f32.powi(100), 1.0, -1e-40);
        }
        for s in [
            0.0,
            -0.0,
            f32::INFINITY,
            -f32::INFINITY,
            f32::NAN,
            f32::MAX,
            f32::MIN_POSITIVE,
        ] {
            for t in [
                0.0,
                -0.0,
                1.0,
                -1.0,
                f32::INFINITY,
                f32::NAN,
                f32::MAX,
                1e-40,
            ] {
                check(s, t, s);
                check(s, t, t);
                check(t, s, -s);
            }
        }
        eprintln!("soft_fma: the fallback was needed {needed} times");
        assert!(
            needed > 100_000,
            "the f64 value alone was wrong only {needed} times: the draws miss the cases they are for"
        );
    }
}
