//! The float type the model is generic over: `f64` is the reference, `f32` is
//! what the WGSL kernel mirrors.

use num_traits::{Float, FloatConst};
use std::fmt::{Debug, Display};
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// What the model's equations need: arithmetic, the constants, `tanh`,
/// `sin`/`cos`, `floor`, `abs` and a clamp. Implemented by the scalar floats
/// and by the SIMD lanes of the CPU kernel (`engine::simd::Lanes`), so the
/// model functions are written once for the reference, the scalar and the
/// vector paths.
///
/// `f64` uses libm; `f32` uses [`crate::mathf`] (bit-identical between the
/// scalar path and every SIMD lane, error bounds stated there).
pub trait Arith:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + Default
    + Send
    + Sync
    + 'static
{
    /// Converts a constant (parameters are stored in `f64`).
    fn c(x: f64) -> Self;
    fn tanh(self) -> Self;
    fn sin_cos(self) -> (Self, Self);
    #[inline(always)]
    fn sin(self) -> Self {
        self.sin_cos().0
    }
    #[inline(always)]
    fn cos(self) -> Self {
        self.sin_cos().1
    }
    fn floor(self) -> Self;
    fn abs(self) -> Self;
    /// `self` limited to `[lo, hi]` as `self.max(lo).min(hi)` of `f32`/`f64`.
    fn clamp_to(self, lo: Self, hi: Self) -> Self;
    /// The larger of `self` and `o` as the WGSL kernel's `select(self, o,
    /// o > self)` reads it: `o` where it is greater, else `self` (a NaN `o`
    /// keeps `self`).
    fn max_with(self, o: Self) -> Self;
    /// `self * a + b` with one rounding (a fused multiply-add; the SIMD
    /// levels with FMA hardware use the instruction, the others libm's `fma`,
    /// which rounds the same).
    fn mul_add(self, a: Self, b: Self) -> Self;
    /// Whether any value (any lane) is non-zero.
    fn any_nonzero(self) -> bool;
    /// `v` where `self` is non-zero, `+0` elsewhere.
    fn where_nonzero(self, v: Self) -> Self;
}

/// What `f32` and `f64` do alike.
macro_rules! scalar_arith_common {
    ($t:ty) => {
        #[inline(always)]
        fn mul_add(self, a: Self, b: Self) -> Self {
            <$t>::mul_add(self, a, b)
        }
        #[inline(always)]
        fn any_nonzero(self) -> bool {
            self != 0.0
        }
        #[inline(always)]
        fn where_nonzero(self, v: Self) -> Self {
            if self != 0.0 {
                v
            } else {
                0.0
            }
        }
        #[inline(always)]
        fn floor(self) -> Self {
            <$t>::floor(self)
        }
        #[inline(always)]
        fn abs(self) -> Self {
            <$t>::abs(self)
        }
        #[inline(always)]
        fn clamp_to(self, lo: Self, hi: Self) -> Self {
            self.max(lo).min(hi)
        }
        #[inline(always)]
        fn max_with(self, o: Self) -> Self {
            if o > self {
                o
            } else {
                self
            }
        }
    };
}

impl Arith for f64 {
    scalar_arith_common!(f64);
    #[inline(always)]
    fn c(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn tanh(self) -> Self {
        f64::tanh(self)
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        f64::sin_cos(self)
    }
    #[inline(always)]
    fn sin(self) -> Self {
        f64::sin(self)
    }
    #[inline(always)]
    fn cos(self) -> Self {
        f64::cos(self)
    }
}

impl Arith for f32 {
    scalar_arith_common!(f32);
    #[inline(always)]
    fn c(x: f64) -> Self {
        x as f32
    }
    #[inline(always)]
    fn tanh(self) -> Self {
        crate::mathf::tanh(self)
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        crate::mathf::sin_cos(self)
    }
}

/// A scalar float of the model: [`Arith`] plus everything of `num_traits::Float`.
/// Where both name a method (`tanh`, `sin`, `cos`, `sin_cos`, `floor`, `abs`),
/// model code calls the [`Arith`] one (`Arith::tanh(x)`).
pub trait Real:
    Arith
    + Float
    + FloatConst
    + AddAssign
    + SubAssign
    + MulAssign
    + Debug
    + Display
    + Default
    + Send
    + Sync
    + 'static
{
    fn f64(self) -> f64;
    /// Name used in reports (`"f32"` / `"f64"`).
    const NAME: &'static str;
}

impl Real for f64 {
    #[inline(always)]
    fn f64(self) -> f64 {
        self
    }
    const NAME: &'static str = "f64";
}

impl Real for f32 {
    #[inline(always)]
    fn f64(self) -> f64 {
        self as f64
    }
    const NAME: &'static str = "f32";
}

/// The largest `T` not above `x` (NaN for NaN): a `T` value `r` is within
/// `x` in `f64` exactly when `r <= at_most(x)` in `T`. The one rounding of
/// every threshold the diagnosers compare in a narrower precision: the
/// acting diagnoser's and the ROC's, on the CPU and for the GPU's buffers.
/// (`T::c` rounds to nearest; only a narrower `T` can land above, and then
/// one step down is the answer.)
pub fn at_most<T: Real>(x: f64) -> T {
    let y = T::c(x);
    if y.f64() > x {
        T::c(f64::from((x as f32).next_down()))
    } else {
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn at_most_rounds_down_in_narrow_types_only() {
        for x in [0.1, 0.3, 1.0 / 3.0, 2.5, 1e-3, 7.77e5] {
            let y: f32 = at_most(x);
            assert!(y as f64 <= x && (y.next_up() as f64) > x, "{x}");
            assert_eq!(at_most::<f64>(x), x);
        }
        assert!(at_most::<f32>(f64::NAN).is_nan());
    }

    /// Over random `f64` bit patterns (every sign, exponent and special)
    /// and the edges: `at_most::<f32>(x)` is the largest `f32` not above
    /// `x`, and exactly `x` where `x` is an `f32`.
    #[test]
    fn at_most_is_the_largest_f32_not_above() {
        let check = |x: f64| {
            let y: f32 = at_most(x);
            if x.is_nan() {
                assert!(y.is_nan(), "{x:e}");
                return;
            }
            assert!(f64::from(y) <= x, "{x:e}: {y:e} above");
            // nothing between: the next f32 up is above x
            if y != f32::INFINITY {
                assert!(f64::from(y.next_up()) > x, "{x:e}: {y:e} not the largest");
            }
            if f64::from(x as f32) == x {
                assert_eq!(y.to_bits(), (x as f32).to_bits(), "{x:e} is an f32");
            }
        };
        let mut s = 0x853c_49e6_748f_ea9bu64;
        for _ in 0..200_000 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            check(f64::from_bits(s));
            // and values of f32 magnitude, where the rounding matters
            let m = f64::from_bits(s) % 1e6;
            check(m);
            check(f64::from(m as f32));
        }
        let f = |x: f32| f64::from(x);
        for x in [
            0.0,
            -0.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f(f32::MAX),
            f(f32::MAX) * (1.0 + f64::EPSILON),
            -f(f32::MAX) * (1.0 + f64::EPSILON),
            f(f32::MIN_POSITIVE),
            f(f32::from_bits(1)),
            f(f32::from_bits(1)) / 3.0,
            -f(f32::from_bits(1)) / 3.0,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
            1.0 + f64::EPSILON,
            1.0 - f64::EPSILON,
        ] {
            check(x);
        }
    }
}
