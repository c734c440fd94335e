//! Floating-point operation count of the kernel, counted from the code: the
//! `f32` model run with [`Counted`], a float that tallies every operation it
//! performs. Transcendental functions count at an instruction cost:
//!
//! | op | cost |
//! |---|---|
//! | `+ - * neg abs min max floor` and comparisons-free selects | 1 |
//! | `mul_add` | 2 |
//! | `/`, `recip`, `sqrt` | 4 |
//! | `exp`, `ln`, `sin`, `cos` (of `num_traits::Float`) | 8 |
//! | `sin_cos` (of `num_traits::Float`) | 12 |
//! | `tanh` (of `num_traits::Float`) | 10 |
//! | `atan2`, `powf`, others | 16 |
//!
//! The model calls `tanh`, `sin` and `cos` through [`crate::real::Arith`],
//! and the sensor noise's Box-Muller its `ln` and `cos` through
//! [`crate::rng::RngReal`], which on `Counted` run the code of
//! [`crate::mathf`] and so count the operations they really perform (`tanh`
//! 35, `sin_cos` 39); the fixed costs above are for the `Float` methods,
//! which the kernel no longer calls. Only
//! arithmetic in the working precision is counted; the `f64` bookkeeping of
//! the CPU host (reports, monitors) is not.

use num_traits::{Float, FloatConst, Num, NumCast, One, ToPrimitive, Zero};
use std::cell::Cell;
use std::fmt;
use std::num::FpCategory;
use std::ops::{
    Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Rem, RemAssign, Sub, SubAssign,
};

thread_local! {
    static FLOPS: Cell<u64> = const { Cell::new(0) };
}

#[inline(always)]
fn tally(n: u64) {
    FLOPS.with(|c| c.set(c.get() + n));
}

/// Operations counted on this thread so far.
pub fn counted() -> u64 {
    FLOPS.with(|c| c.get())
}

/// Resets this thread's count.
pub fn reset() {
    FLOPS.with(|c| c.set(0));
}

/// An `f32` that counts its operations.
#[derive(Debug, Clone, Copy, Default, PartialEq, PartialOrd)]
pub struct Counted(pub f32);

impl fmt::Display for Counted {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

macro_rules! binop {
    ($tr:ident, $m:ident, $tra:ident, $ma:ident, $op:tt, $cost:expr) => {
        impl $tr for Counted {
            type Output = Counted;
            #[inline(always)]
            fn $m(self, o: Counted) -> Counted {
                tally($cost);
                Counted(self.0 $op o.0)
            }
        }
        impl $tra for Counted {
            #[inline(always)]
            fn $ma(&mut self, o: Counted) {
                tally($cost);
                self.0 = self.0 $op o.0;
            }
        }
    };
}
binop!(Add, add, AddAssign, add_assign, +, 1);
binop!(Sub, sub, SubAssign, sub_assign, -, 1);
binop!(Mul, mul, MulAssign, mul_assign, *, 1);
binop!(Div, div, DivAssign, div_assign, /, 4);
binop!(Rem, rem, RemAssign, rem_assign, %, 4);

impl Neg for Counted {
    type Output = Counted;
    fn neg(self) -> Counted {
        tally(1);
        Counted(-self.0)
    }
}

impl Zero for Counted {
    fn zero() -> Self {
        Counted(0.0)
    }
    fn is_zero(&self) -> bool {
        self.0 == 0.0
    }
}

impl One for Counted {
    fn one() -> Self {
        Counted(1.0)
    }
}

impl Num for Counted {
    type FromStrRadixErr = <f32 as Num>::FromStrRadixErr;
    fn from_str_radix(s: &str, r: u32) -> Result<Self, Self::FromStrRadixErr> {
        f32::from_str_radix(s, r).map(Counted)
    }
}

impl ToPrimitive for Counted {
    fn to_i64(&self) -> Option<i64> {
        self.0.to_i64()
    }
    fn to_u64(&self) -> Option<u64> {
        self.0.to_u64()
    }
    fn to_f64(&self) -> Option<f64> {
        Some(self.0 as f64)
    }
    fn to_f32(&self) -> Option<f32> {
        Some(self.0)
    }
}

impl NumCast for Counted {
    fn from<T: ToPrimitive>(n: T) -> Option<Self> {
        n.to_f32().map(Counted)
    }
}

macro_rules! unary {
    ($($m:ident: $cost:expr),* $(,)?) => {
        $(
            #[inline(always)]
            fn $m(self) -> Self {
                tally($cost);
                Counted(self.0.$m())
            }
        )*
    };
}

macro_rules! predicate {
    ($($m:ident),* $(,)?) => {
        $(
            #[inline(always)]
            fn $m(self) -> bool {
                self.0.$m()
            }
        )*
    };
}

impl Float for Counted {
    fn nan() -> Self {
        Counted(f32::NAN)
    }
    fn infinity() -> Self {
        Counted(f32::INFINITY)
    }
    fn neg_infinity() -> Self {
        Counted(f32::NEG_INFINITY)
    }
    fn neg_zero() -> Self {
        Counted(-0.0)
    }
    fn min_value() -> Self {
        Counted(f32::MIN)
    }
    fn min_positive_value() -> Self {
        Counted(f32::MIN_POSITIVE)
    }
    fn max_value() -> Self {
        Counted(f32::MAX)
    }
    fn epsilon() -> Self {
        Counted(f32::EPSILON)
    }
    predicate!(
        is_nan,
        is_infinite,
        is_finite,
        is_normal,
        is_sign_positive,
        is_sign_negative
    );
    fn classify(self) -> FpCategory {
        self.0.classify()
    }
    unary!(
        floor: 1, ceil: 1, round: 1, trunc: 1, fract: 2, abs: 1, signum: 1, recip: 4, sqrt: 4,
        exp: 8, exp2: 8, ln: 8, log2: 8, log10: 8, cbrt: 16, sin: 8, cos: 8, tan: 16, asin: 16,
        acos: 16, atan: 16, exp_m1: 8, ln_1p: 8, sinh: 16, cosh: 16, tanh: 10, asinh: 16,
        acosh: 16, atanh: 16,
    );
    fn mul_add(self, a: Self, b: Self) -> Self {
        tally(2);
        Counted(self.0.mul_add(a.0, b.0))
    }
    fn powi(self, n: i32) -> Self {
        tally(n.unsigned_abs().max(1) as u64);
        Counted(self.0.powi(n))
    }
    fn powf(self, n: Self) -> Self {
        tally(16);
        Counted(self.0.powf(n.0))
    }
    fn log(self, b: Self) -> Self {
        tally(16);
        Counted(self.0.log(b.0))
    }
    fn max(self, o: Self) -> Self {
        tally(1);
        Counted(self.0.max(o.0))
    }
    fn min(self, o: Self) -> Self {
        tally(1);
        Counted(self.0.min(o.0))
    }
    #[allow(deprecated)]
    fn abs_sub(self, o: Self) -> Self {
        tally(1);
        Counted((self.0 - o.0).max(0.0))
    }
    fn hypot(self, o: Self) -> Self {
        tally(8);
        Counted(self.0.hypot(o.0))
    }
    fn atan2(self, o: Self) -> Self {
        tally(16);
        Counted(self.0.atan2(o.0))
    }
    fn sin_cos(self) -> (Self, Self) {
        tally(12);
        let (s, c) = self.0.sin_cos();
        (Counted(s), Counted(c))
    }
    fn integer_decode(self) -> (u64, i16, i8) {
        self.0.integer_decode()
    }
}

macro_rules! consts {
    ($($m:ident),* $(,)?) => {
        $(fn $m() -> Self { Counted(f32::$m()) })*
    };
}

impl FloatConst for Counted {
    consts!(
        E,
        FRAC_1_PI,
        FRAC_1_SQRT_2,
        FRAC_2_PI,
        FRAC_2_SQRT_PI,
        FRAC_PI_2,
        FRAC_PI_3,
        FRAC_PI_4,
        FRAC_PI_6,
        FRAC_PI_8,
        LN_10,
        LN_2,
        LOG10_E,
        LOG2_E,
        PI,
        SQRT_2,
    );
}

impl crate::mathf::MathOps for Counted {
    fn k(x: f32) -> Self {
        Counted(x)
    }
    fn sqrt_(self) -> Self {
        Float::sqrt(self)
    }
    fn floor_(self) -> Self {
        tally(1);
        Counted(self.0.floor())
    }
    fn abs_(self) -> Self {
        tally(1);
        Counted(self.0.abs())
    }
    fn pow2_of_shifted(self) -> Self {
        // one integer shift
        tally(1);
        Counted(self.0.pow2_of_shifted())
    }
    fn pick(cond: bool, a: Self, b: Self) -> Self {
        tally(1);
        if cond {
            a
        } else {
            b
        }
    }
    fn with_sign_of(self, sign: Self) -> Self {
        tally(1);
        Counted(self.0.copysign(sign.0))
    }
    fn fma(self, a: Self, b: Self) -> Self {
        tally(2);
        Counted(self.0.mul_add(a.0, b.0))
    }
    fn frexp_(self) -> (Self, Self) {
        // a mask, an or, a shift, a conversion, a subtraction
        tally(5);
        let (m, e) = self.0.frexp_();
        (Counted(m), Counted(e))
    }
}

/// The model's functions on `Counted` run the same [`crate::mathf`] code as
/// on `f32`, so `tanh`, `sin` and `cos` count the operations they perform.
impl crate::real::Arith for Counted {
    fn mul_add(self, a: Self, b: Self) -> Self {
        crate::mathf::MathOps::fma(self, a, b)
    }
    fn any_nonzero(self) -> bool {
        self.0 != 0.0
    }
    fn where_nonzero(self, v: Self) -> Self {
        tally(1);
        if self.0 != 0.0 {
            v
        } else {
            Counted(0.0)
        }
    }
    fn c(x: f64) -> Self {
        Counted(x as f32)
    }
    fn tanh(self) -> Self {
        crate::mathf::tanh(self)
    }
    fn sin_cos(self) -> (Self, Self) {
        crate::mathf::sin_cos(self)
    }
    fn floor(self) -> Self {
        crate::mathf::MathOps::floor_(self)
    }
    fn abs(self) -> Self {
        crate::mathf::MathOps::abs_(self)
    }
    fn clamp_to(self, lo: Self, hi: Self) -> Self {
        tally(2);
        Counted(self.0.max(lo.0).min(hi.0))
    }
    fn max_with(self, o: Self) -> Self {
        tally(1);
        if o.0 > self.0 {
            o
        } else {
            self
        }
    }
}

impl crate::real::Real for Counted {
    fn f64(self) -> f64 {
        self.0 as f64
    }
    const NAME: &'static str = "f32 (counted)";
}

impl crate::rng::RngReal for Counted {
    fn uniform_from_u32(x: u32) -> Self {
        Counted(crate::rng::u32_to_uniform_f32(x))
    }
    fn open_uniform_from_u32(x: u32) -> Self {
        Counted(crate::rng::u32_to_open_uniform_f32(x))
    }
}

/// Floating-point operations per vehicle-step of the kernel on `spec`,
/// measured over `steps` steps (diagnosis, policy and monitors amortised).
pub fn flops_per_vehicle_step(
    template: &crate::sim::RunSpec,
    lane: crate::sim::LaneInputs,
    steps: u64,
) -> f64 {
    let mut sim = crate::sim::PlatoonSim::<Counted>::with_lane(template, lane);
    reset();
    for _ in 0..steps {
        sim.step();
    }
    counted() as f64 / (steps as f64 * sim.vehicles() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_what_it_computes() {
        reset();
        let a = Counted(2.0);
        let b = Counted(3.0);
        let c = a * b + a / b; // 1 + 4 + 1
        assert_eq!(counted(), 6);
        assert!((c.0 - (6.0 + 2.0 / 3.0)).abs() < 1e-6);
        let _ = c.tanh();
        assert_eq!(counted(), 16);
    }

    #[test]
    fn transcendentals_count_what_mathf_does() {
        // BENCHMARKS.md quotes these two figures
        use crate::real::Arith;
        reset();
        let _ = Arith::tanh(Counted(0.3));
        assert_eq!(counted(), 35);
        reset();
        let _ = Arith::sin_cos(Counted(0.3));
        assert_eq!(counted(), 39);
    }

    #[test]
    fn the_kernel_costs_hundreds_of_flops_per_vehicle_step() {
        let spec = crate::sim::ScenarioSpec::seed(crate::sim::ScenarioName::Normal).run;
        let f = flops_per_vehicle_step(&spec, spec.lane_inputs(), 200);
        // four RK4 stages of four wheels and a body, plus sensors and ARRs
        assert!(f > 500.0 && f < 5000.0, "{f}");
    }
}
