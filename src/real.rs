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
