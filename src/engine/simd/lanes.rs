//! `Lanes<W>`: `W` platoons' values of one model variable, one per SIMD lane.
//!
//! Every operation is a loop over the lanes of scalar IEEE `f32` operations
//! (and of [`crate::mathf`] for `tanh`, `sin`, `cos`), so that, inlined into a
//! function compiled for AVX2 or AVX-512, LLVM turns it into vector
//! instructions, and each lane computes bit for bit what the scalar `f32`
//! model computes. Nothing here reassociates, and only `mul_add` fuses (as
//! `f32::mul_add` does in the scalar model).

#![allow(clippy::needless_range_loop)] // index loops over lanes are what LLVM vectorises

use crate::real::Arith;
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
pub struct Lanes<const W: usize>(pub [f32; W]);

/// One boolean per lane.
pub type Mask<const W: usize> = [bool; W];

impl<const W: usize> Default for Lanes<W> {
    #[inline(always)]
    fn default() -> Self {
        Lanes([0.0; W])
    }
}

impl<const W: usize> Lanes<W> {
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

macro_rules! lane_op {
    ($tr:ident, $m:ident, $tra:ident, $ma:ident, $op:tt) => {
        impl<const W: usize> $tr for Lanes<W> {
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
        impl<const W: usize> $tra for Lanes<W> {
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

impl<const W: usize> Div for Lanes<W> {
    type Output = Self;
    #[inline(always)]
    fn div(self, b: Self) -> Self {
        self.zip(b, |a, b| a / b)
    }
}

impl<const W: usize> Neg for Lanes<W> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(|a| -a)
    }
}

impl<const W: usize> Arith for Lanes<W> {
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        let mut o = [0.0; W];
        for i in 0..W {
            o[i] = self.0[i].mul_add(a.0[i], b.0[i]);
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
        self.map(crate::mathf::tanh)
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        let (mut s, mut c) = ([0.0; W], [0.0; W]);
        for i in 0..W {
            (s[i], c[i]) = crate::mathf::sin_cos(self.0[i]);
        }
        (Lanes(s), Lanes(c))
    }
    #[inline(always)]
    fn floor(self) -> Self {
        self.map(f32::floor)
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

    #[test]
    fn every_lane_is_the_scalar_function() {
        let xs: [f32; 16] = std::array::from_fn(|i| (i as f32 - 7.5) * 0.37);
        let l = Lanes(xs);
        let (s, c) = l.sin_cos();
        for i in 0..16 {
            assert_eq!(l.tanh().0[i].to_bits(), crate::mathf::tanh(xs[i]).to_bits());
            let (se, ce) = crate::mathf::sin_cos(xs[i]);
            assert_eq!(
                (s.0[i].to_bits(), c.0[i].to_bits()),
                (se.to_bits(), ce.to_bits())
            );
            assert_eq!((l / l.abs()).0[i], xs[i] / xs[i].abs());
        }
        let m: Mask<16> = std::array::from_fn(|i| i % 3 == 0);
        let sel = Lanes::select(&m, l, -l);
        for i in 0..16 {
            assert_eq!(sel.0[i], if i % 3 == 0 { xs[i] } else { -xs[i] });
        }
    }
}
