//! `Lanes<W>`: `W` platoons' values of one model variable, one per SIMD lane.
//!
//! Every operation is a loop over the lanes of scalar IEEE `f32` operations
//! (and of [`crate::mathf`] for `tanh`, `sin`, `cos`), so that, inlined into a
//! function compiled for AVX2 or AVX-512, LLVM turns it into vector
//! instructions, and each lane computes bit for bit what the scalar `f32`
//! model computes. Nothing here reassociates, and only `mul_add` fuses (as
//! `f32::mul_add` does in the scalar model).
//!
//! `S` says how: `false`, with `f32::mul_add` per lane (the FMA instruction
//! in a function compiled for AVX2 or AVX-512); `true`, with the `f64`
//! emulation of [`super::soft_fma`], for the baseline x86-64 build, where
//! `f32::mul_add` is a library call per lane. The bits are the same.

#![allow(clippy::needless_range_loop)] // index loops over lanes are what LLVM vectorises

use super::soft_fma::{self, Checked};
use crate::real::Arith;
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
pub struct Lanes<const W: usize, const S: bool = false>(pub [f32; W]);

/// One boolean per lane.
pub type Mask<const W: usize> = [bool; W];

impl<const W: usize, const S: bool> Default for Lanes<W, S> {
    #[inline(always)]
    fn default() -> Self {
        Lanes([0.0; W])
    }
}

impl<const W: usize, const S: bool> Lanes<W, S> {
    #[inline(always)]
    pub fn splat(x: f32) -> Self {
        Lanes([x; W])
    }

    #[inline(always)]
    pub fn map(self, f: impl Fn(f32) -> f32) -> Self {
        let mut o = [0.0; W];
        for (o, &a) in o.iter_mut().zip(&self.0) {
            *o = f(a);
        }
        Lanes(o)
    }

    #[inline(always)]
    pub fn zip(self, b: Self, f: impl Fn(f32, f32) -> f32) -> Self {
        let mut o = [0.0; W];
        for i in 0..W {
            o[i] = f(self.0[i], b.0[i]);
        }
        Lanes(o)
    }

    /// `if m { a } else { b }` per lane.
    #[inline(always)]
    pub fn select(m: &Mask<W>, a: Self, b: Self) -> Self {
        let mut o = [0.0; W];
        for i in 0..W {
            o[i] = if m[i] { a.0[i] } else { b.0[i] };
        }
        Lanes(o)
    }
}

/// The per-lane `f32` forms: the `S = false` code, and the fallback of
/// `S = true` (out of line: rare, and large once inlined).
impl<const W: usize, const S: bool> Lanes<W, S> {
    #[cold]
    #[inline(never)]
    fn mul_add_per_lane(self, a: Self, b: Self) -> Self {
        let mut o = [0.0; W];
        for i in 0..W {
            o[i] = self.0[i].mul_add(a.0[i], b.0[i]);
        }
        Lanes(o)
    }

    #[cold]
    #[inline(never)]
    fn tanh_per_lane(self) -> Self {
        self.map(crate::mathf::tanh)
    }

    #[cold]
    #[inline(never)]
    fn sin_cos_fallback(self) -> (Self, Self) {
        self.sin_cos_per_lane()
    }

    #[inline(always)]
    fn sin_cos_per_lane(self) -> (Self, Self) {
        let (mut s, mut c) = ([0.0; W], [0.0; W]);
        for i in 0..W {
            (s[i], c[i]) = crate::mathf::sin_cos(self.0[i]);
        }
        (Lanes(s), Lanes(c))
    }
}

macro_rules! lane_op {
    ($tr:ident, $m:ident, $tra:ident, $ma:ident, $op:tt) => {
        impl<const W: usize, const S: bool> $tr for Lanes<W, S> {
            type Output = Self;
            #[inline(always)]
            fn $m(self, b: Self) -> Self {
                let mut o = [0.0; W];
                for i in 0..W {
                    o[i] = self.0[i] $op b.0[i];
                }
                Lanes(o)
            }
        }
        impl<const W: usize, const S: bool> $tra for Lanes<W, S> {
            #[inline(always)]
            fn $ma(&mut self, b: Self) {
                for i in 0..W {
                    self.0[i] = self.0[i] $op b.0[i];
                }
            }
        }
    };
}
lane_op!(Add, add, AddAssign, add_assign, +);
lane_op!(Sub, sub, SubAssign, sub_assign, -);
lane_op!(Mul, mul, MulAssign, mul_assign, *);

impl<const W: usize, const S: bool> Div for Lanes<W, S> {
    type Output = Self;
    #[inline(always)]
    fn div(self, b: Self) -> Self {
        self.zip(b, |a, b| a / b)
    }
}

impl<const W: usize, const S: bool> Neg for Lanes<W, S> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(|a| -a)
    }
}

impl<const W: usize, const S: bool> Arith for Lanes<W, S> {
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        let mut o = [0.0; W];
        if S {
            let mut fallback = false;
            for i in 0..W {
                let (v, f) = soft_fma::fma(self.0[i], a.0[i], b.0[i]);
                o[i] = v;
                fallback |= f;
            }
            if fallback {
                return self.mul_add_per_lane(a, b);
            }
        } else {
            for i in 0..W {
                o[i] = self.0[i].mul_add(a.0[i], b.0[i]);
            }
        }
        Lanes(o)
    }
    #[inline(always)]
    fn any_nonzero(self) -> bool {
        let mut any = false;
        for x in self.0 {
            any |= x != 0.0;
        }
        any
    }
    #[inline(always)]
    fn where_nonzero(self, v: Self) -> Self {
        let mut o = [0.0; W];
        for i in 0..W {
            o[i] = if self.0[i] != 0.0 { v.0[i] } else { 0.0 };
        }
        Lanes(o)
    }
    #[inline(always)]
    fn c(x: f64) -> Self {
        Lanes::splat(x as f32)
    }
    #[inline(always)]
    fn tanh(self) -> Self {
        if S {
            let mut o = [0.0; W];
            let mut fallback = false;
            for i in 0..W {
                let t = crate::mathf::tanh(Checked::new(self.0[i]));
                o[i] = t.v;
                fallback |= t.fallback;
            }
            if fallback {
                return self.tanh_per_lane();
            }
            Lanes(o)
        } else {
            self.map(crate::mathf::tanh)
        }
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        if S {
            let (mut s, mut c) = ([0.0; W], [0.0; W]);
            let mut fallback = false;
            for i in 0..W {
                let (si, ci) = crate::mathf::sin_cos(Checked::new(self.0[i]));
                (s[i], c[i]) = (si.v, ci.v);
                fallback |= si.fallback | ci.fallback;
            }
            if fallback {
                return self.sin_cos_fallback();
            }
            (Lanes(s), Lanes(c))
        } else {
            self.sin_cos_per_lane()
        }
    }
    #[inline(always)]
    fn floor(self) -> Self {
        if S {
            self.map(soft_fma::floor)
        } else {
            self.map(f32::floor)
        }
    }
    #[inline(always)]
    fn abs(self) -> Self {
        self.map(f32::abs)
    }
    #[inline(always)]
    fn clamp_to(self, lo: Self, hi: Self) -> Self {
        let mut o = [0.0; W];
        for i in 0..W {
            o[i] = self.0[i].max(lo.0[i]).min(hi.0[i]);
        }
        Lanes(o)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both forms of every operation, `S = false` and the emulated `S = true`.
    fn every_lane_is_the_scalar_function_with<const S: bool>() {
        let xs: [f32; 16] = std::array::from_fn(|i| (i as f32 - 7.5) * 0.37);
        let l = Lanes::<16, S>(xs);
        let (s, c) = l.sin_cos();
        let fma = l.mul_add(l, Lanes::splat(0.1));
        for i in 0..16 {
            assert_eq!(l.tanh().0[i].to_bits(), crate::mathf::tanh(xs[i]).to_bits());
            let (se, ce) = crate::mathf::sin_cos(xs[i]);
            assert_eq!(
                (s.0[i].to_bits(), c.0[i].to_bits()),
                (se.to_bits(), ce.to_bits())
            );
            assert_eq!(fma.0[i].to_bits(), xs[i].mul_add(xs[i], 0.1).to_bits());
            assert_eq!((l / l.abs()).0[i], xs[i] / xs[i].abs());
        }
        let m: Mask<16> = std::array::from_fn(|i| i % 3 == 0);
        let sel = Lanes::select(&m, l, -l);
        for i in 0..16 {
            assert_eq!(sel.0[i], if i % 3 == 0 { xs[i] } else { -xs[i] });
        }
    }

    #[test]
    fn every_lane_is_the_scalar_function() {
        every_lane_is_the_scalar_function_with::<false>();
        every_lane_is_the_scalar_function_with::<true>();
    }

    /// The emulated forms' fallbacks: a lane that needs `f32::mul_add`
    /// (a subnormal result, a NaN) among ordinary ones gives every lane's
    /// scalar bits.
    #[test]
    fn the_emulated_forms_fall_back_per_vector() {
        let mut xs: [f32; 16] = std::array::from_fn(|i| (i as f32 - 7.5) * 0.41);
        xs[5] = 3e-39; // tanh: a subnormal reduced argument (without flushing)
        xs[9] = f32::NAN;
        let l = Lanes::<16, true>(xs);
        let (t, (s, c)) = (l.tanh(), l.sin_cos());
        let fma = l.mul_add(Lanes::splat(1e-3), Lanes::splat(-1e-41));
        for i in 0..16 {
            let want = [
                crate::mathf::tanh(xs[i]),
                crate::mathf::sin_cos(xs[i]).0,
                crate::mathf::sin_cos(xs[i]).1,
                xs[i].mul_add(1e-3, -1e-41),
            ];
            for (got, want) in [t.0[i], s.0[i], c.0[i], fma.0[i]].into_iter().zip(want) {
                assert!(
                    got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                    "lane {i}: {got:e} against {want:e}"
                );
            }
        }
    }
}
