//! `Lanes<W>`: `W` platoons' values of one model variable, one per SIMD lane;
//! and `SoftLanes<W>`, the same for the baseline x86-64 build.
//!
//! Every operation is a loop over the lanes of scalar IEEE `f32` operations
//! (and of [`crate::mathf`] for `tanh`, `sin`, `cos`), so that, inlined into a
//! function compiled for AVX2 or AVX-512, LLVM turns it into vector
//! instructions, and each lane computes bit for bit what the scalar `f32`
//! model computes. Nothing here reassociates, and only `mul_add` fuses (as
//! `f32::mul_add` does in the scalar model).
//!
//! The two types differ only in how they fuse: [`Lanes`] with `f32::mul_add`
//! per lane (the FMA instruction in a function compiled for AVX2 or
//! AVX-512); [`SoftLanes`] with the `f64` emulation of [`super::soft_fma`],
//! for the baseline x86-64 build, where `f32::mul_add` is a library call
//! per lane (and `floor` another). The bits are the same. Both are a
//! [`LaneReal`], so the step loop never names the difference.

#![allow(clippy::needless_range_loop)] // index loops over lanes are what LLVM vectorises

use super::soft_fma::{self, Checked};
use crate::lane::{LaneReal, Mask};
use crate::real::Arith;
use crate::rng::{box_muller, philox4x32_10_lanes, u32_to_open_uniform_f32, u32_to_uniform_f32};
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// `W` lanes of `f32`, fused multiply-adds by `f32::mul_add`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
pub struct Lanes<const W: usize>(pub [f32; W]);

/// `W` lanes of `f32`, fused multiply-adds (and `floor`) emulated for the
/// baseline build ([`super::soft_fma`]): the bits of [`Lanes`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
pub struct SoftLanes<const W: usize>(pub [f32; W]);

/// What both lane types do alike: everything but `mul_add`, `tanh`,
/// `sin_cos`, `floor` and the noise's normals.
macro_rules! lane_type_common {
    ($T:ident) => {
        impl<const W: usize> Default for $T<W> {
            #[inline(always)]
            fn default() -> Self {
                $T([0.0; W])
            }
        }

        impl<const W: usize> $T<W> {
            #[inline(always)]
            pub fn splat(x: f32) -> Self {
                $T([x; W])
            }

            #[inline(always)]
            pub fn map(self, f: impl Fn(f32) -> f32) -> Self {
                let mut o = [0.0; W];
                for (o, &a) in o.iter_mut().zip(&self.0) {
                    *o = f(a);
                }
                $T(o)
            }

            #[inline(always)]
            pub fn zip(self, b: Self, f: impl Fn(f32, f32) -> f32) -> Self {
                let mut o = [0.0; W];
                for i in 0..W {
                    o[i] = f(self.0[i], b.0[i]);
                }
                $T(o)
            }

            /// `if m { a } else { b }` per lane.
            #[inline(always)]
            pub fn select(m: &[bool; W], a: Self, b: Self) -> Self {
                let mut o = [0.0; W];
                for i in 0..W {
                    o[i] = if m[i] { a.0[i] } else { b.0[i] };
                }
                $T(o)
            }

            #[inline(always)]
            fn sin_cos_per_lane(self) -> (Self, Self) {
                let (mut s, mut c) = ([0.0; W], [0.0; W]);
                for i in 0..W {
                    (s[i], c[i]) = crate::mathf::sin_cos(self.0[i]);
                }
                ($T(s), $T(c))
            }
        }

        lane_op!($T, Add, add, AddAssign, add_assign, +);
        lane_op!($T, Sub, sub, SubAssign, sub_assign, -);
        lane_op!($T, Mul, mul, MulAssign, mul_assign, *);

        impl<const W: usize> Div for $T<W> {
            type Output = Self;
            #[inline(always)]
            fn div(self, b: Self) -> Self {
                self.zip(b, |a, b| a / b)
            }
        }

        impl<const W: usize> Neg for $T<W> {
            type Output = Self;
            #[inline(always)]
            fn neg(self) -> Self {
                self.map(|a| -a)
            }
        }
    };
}

macro_rules! lane_op {
    ($T:ident, $tr:ident, $m:ident, $tra:ident, $ma:ident, $op:tt) => {
        impl<const W: usize> $tr for $T<W> {
            type Output = Self;
            #[inline(always)]
            fn $m(self, b: Self) -> Self {
                let mut o = [0.0; W];
                for i in 0..W {
                    o[i] = self.0[i] $op b.0[i];
                }
                $T(o)
            }
        }
        impl<const W: usize> $tra for $T<W> {
            #[inline(always)]
            fn $ma(&mut self, b: Self) {
                for i in 0..W {
                    self.0[i] = self.0[i] $op b.0[i];
                }
            }
        }
    };
}

lane_type_common!(Lanes);
lane_type_common!(SoftLanes);

/// The [`Arith`] methods both lane types share (inside an `impl Arith`).
macro_rules! arith_common {
    ($T:ident) => {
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
            $T(o)
        }
        #[inline(always)]
        fn c(x: f64) -> Self {
            $T::splat(x as f32)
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
            $T(o)
        }
        #[inline(always)]
        fn max_with(self, o: Self) -> Self {
            let mut r = [0.0; W];
            for i in 0..W {
                r[i] = if o.0[i] > self.0[i] {
                    o.0[i]
                } else {
                    self.0[i]
                };
            }
            $T(r)
        }
    };
}

/// The [`LaneReal`] methods both lane types share (inside an `impl LaneReal`).
macro_rules! lane_real_common {
    ($T:ident) => {
        const WIDTH: usize = W;
        type Elem = f32;
        type Arr<T: Copy> = [T; W];
        #[inline(always)]
        fn per_lane<T: Copy>(mut f: impl FnMut(usize) -> T) -> [T; W] {
            // `std::array::from_fn` is left out of line in the kernel's
            // build (13 % of a bench's kernel samples); this loop inlines, calling
            // `f` once per lane in order, as it does
            let mut out = [f(0); W];
            for (l, x) in out.iter_mut().enumerate().skip(1) {
                *x = f(l);
            }
            out
        }
        #[inline(always)]
        fn splat(x: f32) -> Self {
            $T::splat(x)
        }
        #[inline(always)]
        fn select(m: &Mask<Self>, a: Self, b: Self) -> Self {
            $T::select(m, a, b)
        }
        #[inline(always)]
        fn lane(&self, l: usize) -> f32 {
            self.0[l]
        }
        #[inline(always)]
        fn set_lane(&mut self, l: usize, x: f32) {
            self.0[l] = x;
        }
    };
}

impl<const W: usize> Arith for Lanes<W> {
    arith_common!(Lanes);
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        let mut o = [0.0; W];
        for i in 0..W {
            o[i] = self.0[i].mul_add(a.0[i], b.0[i]);
        }
        Lanes(o)
    }
    #[inline(always)]
    fn tanh(self) -> Self {
        self.map(crate::mathf::tanh)
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        self.sin_cos_per_lane()
    }
    #[inline(always)]
    fn floor(self) -> Self {
        self.map(f32::floor)
    }
}

impl<const W: usize> LaneReal for Lanes<W> {
    lane_real_common!(Lanes);
    #[inline(always)]
    fn normals(ctr: &[[u32; W]; 4], key: &[[u32; W]; 2]) -> (Self, Self) {
        let (ni, nw) = normals(&philox4x32_10_lanes(*ctr, *key));
        (Lanes(ni), Lanes(nw))
    }
}

/// The per-lane `f32` forms, the fallback of the emulated ones (out of
/// line: rare, and large once inlined).
impl<const W: usize> SoftLanes<W> {
    #[cold]
    #[inline(never)]
    fn mul_add_per_lane(self, a: Self, b: Self) -> Self {
        let mut o = [0.0; W];
        for i in 0..W {
            o[i] = self.0[i].mul_add(a.0[i], b.0[i]);
        }
        SoftLanes(o)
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
}

impl<const W: usize> Arith for SoftLanes<W> {
    arith_common!(SoftLanes);
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        let mut o = [0.0; W];
        let mut fallback = false;
        for i in 0..W {
            let (v, f) = soft_fma::fma(self.0[i], a.0[i], b.0[i]);
            o[i] = v;
            fallback |= f;
        }
        if fallback {
            return self.mul_add_per_lane(a, b);
        }
        SoftLanes(o)
    }
    #[inline(always)]
    fn tanh(self) -> Self {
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
        SoftLanes(o)
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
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
        (SoftLanes(s), SoftLanes(c))
    }
    #[inline(always)]
    fn floor(self) -> Self {
        self.map(soft_fma::floor)
    }
}

impl<const W: usize> LaneReal for SoftLanes<W> {
    lane_real_common!(SoftLanes);
    #[inline(always)]
    fn normals(ctr: &[[u32; W]; 4], key: &[[u32; W]; 2]) -> (Self, Self) {
        let (ni, nw) = normals_checked(&philox4x32_10_lanes(*ctr, *key));
        (SoftLanes(ni), SoftLanes(nw))
    }
}

/// The two standard normals per lane of one noise block (current, speed):
/// `noise_normals` along the lanes, in `f32` (the same bits).
#[inline(always)]
#[allow(clippy::needless_range_loop)] // index loops over lanes are what LLVM vectorises
fn normals<const W: usize>(words: &[[u32; W]; 4]) -> ([f32; W], [f32; W]) {
    let (mut ni, mut nw) = ([0.0; W], [0.0; W]);
    for l in 0..W {
        ni[l] = box_muller(
            u32_to_open_uniform_f32(words[0][l]),
            u32_to_uniform_f32(words[1][l]),
        );
        nw[l] = box_muller(
            u32_to_open_uniform_f32(words[2][l]),
            u32_to_uniform_f32(words[3][l]),
        );
    }
    (ni, nw)
}

/// [`normals`] with the emulated multiply-adds of the baseline build
/// ([`SoftLanes`], [`super::soft_fma`]), and its `f32` form for the rare block that
/// needs the fallback.
#[inline(always)]
#[allow(clippy::needless_range_loop)]
fn normals_checked<const W: usize>(words: &[[u32; W]; 4]) -> ([f32; W], [f32; W]) {
    let (mut ni, mut nw) = ([0.0; W], [0.0; W]);
    let mut fallback = false;
    for l in 0..W {
        let x = box_muller(
            Checked::new(u32_to_open_uniform_f32(words[0][l])),
            Checked::new(u32_to_uniform_f32(words[1][l])),
        );
        let y = box_muller(
            Checked::new(u32_to_open_uniform_f32(words[2][l])),
            Checked::new(u32_to_uniform_f32(words[3][l])),
        );
        (ni[l], nw[l]) = (x.v, y.v);
        fallback |= x.fallback | y.fallback;
    }
    if fallback {
        return normals_fallback(words);
    }
    (ni, nw)
}

#[cold]
#[inline(never)]
fn normals_fallback<const W: usize>(words: &[[u32; W]; 4]) -> ([f32; W], [f32; W]) {
    normals(words)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both lane types, [`Lanes`] and the emulated [`SoftLanes`].
    macro_rules! every_lane_is_the_scalar_function_with {
        ($T:ident) => {{
            let xs: [f32; 16] = std::array::from_fn(|i| (i as f32 - 7.5) * 0.37);
            let l = $T::<16>(xs);
            let (s, c) = l.sin_cos();
            let fma = l.mul_add(l, $T::splat(0.1));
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
            let m: [bool; 16] = std::array::from_fn(|i| i % 3 == 0);
            let sel = $T::select(&m, l, -l);
            for i in 0..16 {
                assert_eq!(sel.0[i], if i % 3 == 0 { xs[i] } else { -xs[i] });
            }
            // max_with: the scalar rule in every lane, a NaN argument kept out
            let mut ys: [f32; 16] = std::array::from_fn(|i| (8.0 - i as f32) * 0.29);
            ys[3] = f32::NAN;
            let mut zs = xs;
            zs[9] = f32::NAN;
            let mx = $T::<16>(zs).max_with($T::<16>(ys));
            for i in 0..16 {
                assert_eq!(mx.0[i].to_bits(), zs[i].max_with(ys[i]).to_bits(), "{i}");
            }
            assert_eq!(mx.0[3], zs[3]);
            assert!(mx.0[9].is_nan());
        }};
    }

    /// `mission::separation_of` in the lanes (the step loop's collision
    /// monitor) is the scalar `f32` function in every lane, bit for bit,
    /// and within `f32` rounding of `Footprint::separation` in `f64`.
    #[test]
    fn lane_separations_are_the_scalar_separations() {
        use crate::mission::{separation_of, Footprint};
        let mut rng = crate::rng::RunRng::new(13, 0, 0);
        let (hl, hw) = (2.0f32, 0.9f32);
        let mut worst = 0.0f64;
        for _ in 0..500 {
            let mut u = |s: f64| (s * (rng.uniform_f64() - 0.5)) as f32;
            let dx: [f32; 16] = std::array::from_fn(|_| u(30.0));
            let dy: [f32; 16] = std::array::from_fn(|_| u(6.0));
            let ta: [f32; 16] = std::array::from_fn(|_| u(1.0));
            let tb: [f32; 16] = std::array::from_fn(|_| u(7.0));
            let sc = |t: [f32; 16]| {
                let (s, c) = Lanes::<16>(t).sin_cos();
                (s, c)
            };
            let sep = separation_of(
                Lanes(dx),
                Lanes(dy),
                sc(ta),
                sc(tb),
                Lanes::splat(hl),
                Lanes::splat(hw),
            );
            for i in 0..16 {
                let one = separation_of(
                    dx[i],
                    dy[i],
                    crate::mathf::sin_cos(ta[i]),
                    crate::mathf::sin_cos(tb[i]),
                    hl,
                    hw,
                );
                assert_eq!(sep.0[i].to_bits(), one.to_bits(), "lane {i}");
                let fp = |x: f32, y: f32, t: f32| Footprint {
                    x: f64::from(x),
                    y: f64::from(y),
                    theta: f64::from(t),
                    half_length: f64::from(hl),
                    half_width: f64::from(hw),
                };
                let exact = fp(0.0, 0.0, ta[i]).separation(&fp(dx[i], dy[i], tb[i]));
                worst = worst.max((f64::from(one) - exact).abs());
            }
        }
        // offsets up to 15 m: a few f32 ulps of them
        assert!(worst < 2e-5, "{worst}");
    }

    #[test]
    fn every_lane_is_the_scalar_function() {
        every_lane_is_the_scalar_function_with!(Lanes);
        every_lane_is_the_scalar_function_with!(SoftLanes);
    }

    /// The emulated forms' fallbacks: a lane that needs `f32::mul_add`
    /// (a subnormal result, a NaN) among ordinary ones gives every lane's
    /// scalar bits.
    #[test]
    fn the_emulated_forms_fall_back_per_vector() {
        let mut xs: [f32; 16] = std::array::from_fn(|i| (i as f32 - 7.5) * 0.41);
        xs[5] = 3e-39; // tanh: a subnormal reduced argument (without flushing)
        xs[9] = f32::NAN;
        let l = SoftLanes::<16>(xs);
        let (t, (s, c)) = (l.tanh(), l.sin_cos());
        let fma = l.mul_add(SoftLanes::splat(1e-3), SoftLanes::splat(-1e-41));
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

    /// Both lane types' `normals` are the one-lane `f32` ones, lane by
    /// lane, each lane under its own key and run.
    #[test]
    fn lane_normals_are_the_scalar_normals() {
        let mut rng = crate::rng::RunRng::new(11, 0, 0);
        for _ in 0..200 {
            let ctr: [[u32; 16]; 4] =
                std::array::from_fn(|_| std::array::from_fn(|_| rng.next_u32()));
            let key: [[u32; 16]; 2] =
                std::array::from_fn(|_| std::array::from_fn(|_| rng.next_u32()));
            let (a, b) = Lanes::<16>::normals(&ctr, &key);
            let (c, d) = SoftLanes::<16>::normals(&ctr, &key);
            for l in 0..16 {
                let (x, y) = <f32 as LaneReal>::normals(&ctr.map(|w| [w[l]]), &key.map(|k| [k[l]]));
                assert_eq!(
                    (a.0[l].to_bits(), b.0[l].to_bits()),
                    (x.to_bits(), y.to_bits())
                );
                assert_eq!(
                    (c.0[l].to_bits(), d.0[l].to_bits()),
                    (x.to_bits(), y.to_bits())
                );
            }
        }
    }

    /// The baseline build's noise (emulated multiply-adds) draws the bits
    /// of the `f32` one, on 200,000 lanes of Philox words. The comparison
    /// is of the emulated values: blocks that take the fallback (none
    /// here) compute `normals` itself.
    #[test]
    fn checked_normals_are_the_f32_normals() {
        let mut rng = crate::rng::RunRng::new(7, 0, 0);
        let mut fallbacks = 0;
        for _ in 0..12_500 {
            let words: [[u32; 16]; 4] =
                std::array::from_fn(|_| std::array::from_fn(|_| rng.next_u32()));
            let (a, b) = normals_checked(&words);
            let (c, d) = normals(&words);
            for l in 0..16 {
                assert_eq!(a[l].to_bits(), c[l].to_bits(), "current, lane {l}");
                assert_eq!(b[l].to_bits(), d[l].to_bits(), "speed, lane {l}");
            }
            let flagged = (0..16).any(|l| {
                let bm = |k: usize| {
                    box_muller(
                        Checked::new(u32_to_open_uniform_f32(words[k][l])),
                        Checked::new(u32_to_uniform_f32(words[k + 1][l])),
                    )
                    .fallback
                };
                bm(0) || bm(2)
            });
            fallbacks += flagged as usize;
        }
        eprintln!("normals: {fallbacks} of 12500 blocks took the fallback");
        assert!(fallbacks < 12_500, "every block took the fallback");
    }
}
